"""NED/FRD ↔ z-up/FLU (biofish_pin.vehicles.frames) against the rotation it is."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biofish_pin.exceptions import DimensionError, InvalidParameterError
from biofish_pin.vehicles import frames


def _rpy_matrix_ned(phi, theta, psi):
    """Fossen's Rzyx (eq. 2.18), written out: body FRD → world NED."""
    c, s = np.cos, np.sin
    return np.array(
        [
            [
                c(psi) * c(theta),
                -s(psi) * c(phi) + c(psi) * s(theta) * s(phi),
                s(psi) * s(phi) + c(psi) * c(phi) * s(theta),
            ],
            [
                s(psi) * c(theta),
                c(psi) * c(phi) + s(phi) * s(theta) * s(psi),
                -c(psi) * s(phi) + s(theta) * s(psi) * c(phi),
            ],
            [-s(theta), c(theta) * s(phi), c(theta) * c(phi)],
        ]
    )


def test_t_is_a_proper_rotation_and_its_own_inverse():
    T = frames.T3
    np.testing.assert_array_equal(T @ T, np.eye(3))
    assert np.linalg.det(T) == 1.0
    np.testing.assert_array_equal(frames.T6 @ frames.T6, np.eye(6))


def test_the_euler_angles_map_to_the_same_rotation(rng):
    for _ in range(50):
        rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        R_ned = _rpy_matrix_ned(*rpy)
        ours = pin.rpy.rpyToMatrix(*frames.rpy_from_ned(rpy))
        np.testing.assert_allclose(ours, frames.rotation_from_ned(R_ned), atol=1e-14)


def test_a_point_of_the_body_lands_in_the_same_place(rng):
    """A body point r (FRD) of a vehicle at p, Θ (NED) is at p + R r in NED; in ours the same
    point is T(p + R r), reached through the converted pose and the converted r."""
    for _ in range(20):
        p, rpy, r = rng.normal(size=3), rng.uniform(-1, 1, 3), rng.normal(size=3)
        world_ned = p + _rpy_matrix_ned(*rpy) @ r
        pose = frames.pose_from_ned(p, rpy)
        np.testing.assert_allclose(
            pose.act(frames.vector_from_ned(r)), frames.vector_from_ned(world_ned), atol=1e-13
        )


def test_a_body_matrix_keeps_the_kinetic_energy_and_definiteness(rng):
    A = rng.normal(size=(6, 6))
    M = A @ A.T
    M_flu = frames.matrix_from_frd(M)
    for _ in range(10):
        nu = rng.normal(size=6)
        nu_flu = frames.twist_from_frd(nu)
        assert nu_flu @ M_flu @ nu_flu == pytest.approx(nu @ M @ nu, rel=1e-13)
        # a wrench M ν maps like a twist: the law holds in either frame
        np.testing.assert_allclose(M_flu @ nu_flu, frames.twist_from_frd(M @ nu), atol=1e-12)
    assert np.linalg.eigvalsh(M_flu).min() > 0
    D = np.diag(rng.uniform(0, 5, 6))
    np.testing.assert_array_equal(frames.matrix_from_frd(D), D)  # diagonal: unchanged


def test_bad_input_is_named():
    with pytest.raises(DimensionError, match="nu"):
        frames.twist_from_frd(np.zeros(5))
    with pytest.raises(InvalidParameterError, match="rotation"):
        frames.rotation_from_ned(2 * np.eye(3))
    with pytest.raises(InvalidParameterError, match="finite"):
        frames.vector_from_ned([0.0, np.nan, 1.0])
