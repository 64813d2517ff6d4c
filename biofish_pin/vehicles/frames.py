r"""NED/FRD ↔ z-up/FLU: parameters and states of the marine-robotics conventions in ours.

Fossen's textbook, his Python Vehicle Simulator (PVS) and ArduSub write a vehicle in
north-east-down (NED) world axes and forward-right-down (FRD) body axes. This project, like
gz-sim and ROS (REP 103), uses a z-up world and forward-left-up (FLU) body axes. Both body
conventions share the forward axis; the map between them is the rotation by π about it,

.. math::  T = \operatorname{diag}(1, -1, -1) = T^{-1} = T^T,

on every 3-vector, and :math:`T_6 = \operatorname{diag}(T, T)` on a twist or a wrench (both
halves are vectors under a proper rotation). So

* a body velocity :math:`\nu_{FLU} = T_6\,\nu_{FRD}`, a wrench likewise;
* a 6×6 body matrix (added mass, damping, rigid-body inertia):
  :math:`M_{FLU} = T_6\,M_{FRD}\,T_6`, which keeps it symmetric positive (semi)definite and
  the kinetic energy :math:`\tfrac12\nu^T M \nu`;
* a diagonal coefficient vector is unchanged (:math:`T_6 D T_6 = D` for diagonal D);
* a world position :math:`p_{up} = T\,p_{NED}` (north → x, east → −y, down → −z), and a
  world-from-body rotation :math:`R_{up} = T\,R_{NED}\,T`;
* the Euler angles: roll and the rotation's x axis are shared, pitch and yaw change sign
  (:func:`rpy_from_ned`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .._validation import as_matrix, as_vector
from ..exceptions import InvalidParameterError

#: The map between NED/FRD and z-up/FLU 3-vectors (its own inverse).
T3 = np.diag([1.0, -1.0, -1.0])
#: The same on twists and wrenches (linear, then angular).
T6 = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def vector_from_ned(v: ArrayLike) -> np.ndarray:
    """A 3-vector (world NED or body FRD) in z-up/FLU axes; also the inverse map."""
    return T3 @ as_vector("v", v, 3)


def twist_from_frd(nu: ArrayLike) -> np.ndarray:
    """A body twist (u, v, w, p, q, r) [m/s, rad/s] or wrench [N, N·m] from FRD to FLU."""
    return T6 @ as_vector("nu", nu, 6)


def matrix_from_frd(M: ArrayLike) -> np.ndarray:
    """A 6×6 body matrix (added mass [kg, kg·m, kg·m²], damping, inertia) from FRD to FLU."""
    return T6 @ as_matrix("M", M, (6, 6)) @ T6


def rotation_from_ned(R: ArrayLike) -> np.ndarray:
    """A world-from-body rotation NED←FRD as z-up←FLU: :math:`T R T`."""
    R = as_matrix("R", R, (3, 3))
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise InvalidParameterError("R", R.tolist(), "a rotation matrix")
    return T3 @ R @ T3


def rpy_from_ned(rpy: ArrayLike) -> np.ndarray:
    """Fossen's ZYX Euler angles (φ, θ, ψ) [rad] in NED/FRD as ours in z-up/FLU:
    (φ, −θ, −ψ) (the same rotation :func:`rotation_from_ned` gives)."""
    phi, theta, psi = as_vector("rpy", rpy, 3)
    return np.array([phi, -theta, -psi])


def pose_from_ned(position: ArrayLike, rpy: ArrayLike) -> pin.SE3:
    """A vehicle pose given in NED (position [m], Fossen's φ, θ, ψ [rad]) as our base's
    world placement (z-up world, FLU body)."""
    p = vector_from_ned(position)
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy_from_ned(rpy)), p)
