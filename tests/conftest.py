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
    """A random configuration within the joint limits and a random velocity (any vehicle:
    the floating base first, free-flyer or Euler, then its joints)."""
    import pinocchio as pin

    q = pin.randomConfiguration(model)
    free = model.nq == model.nv + 1
    base = 7 if free else 6
    q[:3] = rng.uniform(-1, 1, 3)
    if free:
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
    else:
        q[3:6] = rng.uniform([-np.pi, -1.2, -np.pi], [np.pi, 1.2, np.pi])
    lo, hi = model.lowerPositionLimit[base:], model.upperPositionLimit[base:]
    q[base:] = rng.uniform(lo, hi)
    v = v_scale * rng.normal(size=model.nv)
    return q, v


def assert_compiled_matches(plant, rng, count=20, rtol=1e-10, broken_term=0):
    """The compiled twin of ``plant`` gives its accelerations to ``rtol`` at ``count`` random
    states, torques and times (any vehicle); ``broken_term`` breaks one compiled term."""
    from biofish_pin.sim.backends import compiled

    model = plant.model
    cp = compiled.compiled_plant(plant, broken_term=broken_term)
    for _ in range(count):
        q, v = random_state(model, rng)
        tau, t = rng.normal(size=model.nv), float(rng.uniform(0, 5))
        a = plant.forward_dynamics(q, v, tau, t)
        np.testing.assert_allclose(
            cp.forward_dynamics(q, v, tau, t), a, rtol=rtol, atol=rtol * np.abs(a).max()
        )
