r"""Actuators whose force depends on the flow past them: the common part of fins and propellers.

A :class:`FlowModel` sits at a fixed pose on the floating base (``position`` [m] in the base
frame, a unit ``axis``: the direction its allocated output pushes). Before each plant step the
actuator hands it the base's twist :math:`\nu` and its twist relative to the water
:math:`\nu_r` (Fossen's body-fixed velocities, :meth:`set_flow`); its output range
(:attr:`min_output`, :attr:`max_output`) and the command of a given output follow the flow. The
allocated output is a force along ``axis`` (a fin's lift, a propeller's net thrust), so its
column in the actuator matrix is the constant :math:`[a; p \times a]`; the generalized force the
model makes is its whole :meth:`wrench`, side forces included (a fin's induced drag, a
propeller's shaft torque), which the allocator does not ask for.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_vector
from ..exceptions import InvalidParameterError
from .thrusters import ThrustModel


def unit_vector(name: str, value: ArrayLike) -> np.ndarray:
    """``value`` as a unit 3-vector, or a typed error naming it."""
    x = as_vector(name, value, 3).astype(float)
    norm = float(np.linalg.norm(x))
    if not np.isfinite(x).all() or norm == 0.0:
        raise InvalidParameterError(name, value, "a finite non-zero 3-vector")
    return x / norm


class FlowModel(ThrustModel):
    """An actuator on the floating base whose force depends on the flow (module docstring).

    Args:
        position: where it acts, in the base frame [m].
        axis: the direction of its allocated output, in the base frame (normalised).

    Attributes:
        nu, nu_r: the base's twist and its twist relative to the water last handed over
            ([m/s], [rad/s]).
    """

    flow_dependent = True

    def __init__(self, position: ArrayLike, axis: ArrayLike) -> None:
        self.position = as_vector("position", position, 3).astype(float).copy()
        if not np.isfinite(self.position).all():
            raise InvalidParameterError("position", position, "a finite point [m]")
        self.axis = unit_vector("axis", axis)
        self.nu = np.zeros(6)
        self.nu_r = np.zeros(6)

    def set_flow(self, nu: np.ndarray, nu_r: np.ndarray) -> None:
        """The base's twist and its twist relative to the water, ``(6,)`` each (linear [m/s]
        then angular [rad/s], in the base frame); updates the output range."""
        self.nu, self.nu_r = nu, nu_r
        self.update_range()

    @abstractmethod
    def update_range(self) -> None:
        """Set :attr:`min_output` and :attr:`max_output` for the flow last handed over."""

    @abstractmethod
    def wrench(self) -> np.ndarray:
        """The base wrench ``(6,)`` it makes now (force [N] then moment [N·m] about the base
        origin, in the base frame)."""

    def point_wrench(self, force: np.ndarray) -> np.ndarray:
        """The base wrench of ``force`` [N] acting at :attr:`position`."""
        return np.r_[force, np.cross(self.position, force)]
