"""Shared fixtures: the fish loaded once per session from the repository URDF."""

from __future__ import annotations

import numpy as np
import pytest

import biofish_pin as bf


@pytest.fixture(scope="session")
def fish_ff():
    """The 0.5 m fish with a free-flyer head."""
    return bf.load("freeflyer")


@pytest.fixture(scope="session")
def fish_euler():
    """The 0.5 m fish in the paper's Euler coordinates."""
    return bf.load("euler")


@pytest.fixture(params=["freeflyer", "euler"])
def fish(request):
    """The fish with each root in turn."""
    return bf.load(request.param)


@pytest.fixture
def rng():
    """A seeded generator, fresh for each test."""
    return np.random.default_rng(20261213)


def random_state(model, rng, v_scale=1.0):
    """A random configuration within the tail joint limits and a random velocity."""
    import pinocchio as pin

    q = pin.randomConfiguration(model)
    q[: model.nq - 2] = 0.0
    if model.nq == 9:
        q[:3] = rng.uniform(-1, 1, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
    else:
        q[:3] = rng.uniform(-1, 1, 3)
        q[3:6] = rng.uniform([-np.pi, -1.2, -np.pi], [np.pi, 1.2, np.pi])
    lo, hi = model.lowerPositionLimit[-2:], model.upperPositionLimit[-2:]
    q[-2:] = rng.uniform(lo, hi)
    v = v_scale * rng.normal(size=model.nv)
    return q, v
