"""Water currents: the water's velocity in the world frame [m/s].

A current is not a force by itself: damping, added mass and Lighthill thrust
act on the vehicle's velocity *relative to the water*, which
:class:`~biofish_pin.hydro.context.FluidContext` computes from the current.
The water is taken as irrotational and spatially uniform (Fossen's model).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_vector, check_positive


class Current:
    """Base class: a spatially uniform current, possibly varying in time."""

    def velocity(self, t: float) -> np.ndarray:
        """Water velocity in the world frame at time ``t`` [m/s], shape ``(3,)``."""
        raise NotImplementedError

    def acceleration(self, t: float) -> np.ndarray:
        """Time derivative of :meth:`velocity` [m/s²], shape ``(3,)``."""
        raise NotImplementedError

    def scaled(self, s: float) -> Current:
        """Currents are not model parameters: the nominal model sees the same water."""
        return self

    def is_still(self, t: float) -> bool:
        """True when the water is at rest at ``t`` (velocity and acceleration zero)."""
        return not (self.velocity(t).any() or self.acceleration(t).any())


class UniformCurrent(Current):
    """A constant current of world-frame velocity ``velocity`` [m/s]."""

    def __init__(self, velocity: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self._v = as_vector("velocity", velocity, 3)
        self._zero = np.zeros(3)
        self._still = not self._v.any()

    def is_still(self, t: float) -> bool:
        return self._still

    def velocity(self, t: float) -> np.ndarray:
        return self._v

    def acceleration(self, t: float) -> np.ndarray:
        return self._zero

    def __repr__(self) -> str:
        return f"UniformCurrent(velocity={self._v.tolist()})"


class TimeVaryingCurrent(Current):
    """A current given by a function of time.

    Args:
        velocity: ``t [s] -> (3,)`` world-frame velocity [m/s].
        acceleration: its derivative ``t -> (3,)`` [m/s²]; when omitted, a
            central difference with step ``dt`` is used.
        dt: difference step [s].
    """

    def __init__(
        self,
        velocity: Callable[[float], np.ndarray],
        acceleration: Callable[[float], np.ndarray] | None = None,
        dt: float = 1e-5,
    ) -> None:
        self._f = velocity
        self._df = acceleration
        self._dt = check_positive("dt", dt)

    def velocity(self, t: float) -> np.ndarray:
        return as_vector("current velocity", self._f(t), 3)

    def acceleration(self, t: float) -> np.ndarray:
        if self._df is not None:
            return as_vector("current acceleration", self._df(t), 3)
        h = self._dt
        return (self.velocity(t + h) - self.velocity(t - h)) / (2.0 * h)


class SinusoidalCurrent(TimeVaryingCurrent):
    """``mean + amplitude · sin(2π f t)`` per axis [m/s] (a tidal or wave-induced flow)."""

    def __init__(
        self,
        mean: ArrayLike = (0.0, 0.0, 0.0),
        amplitude: ArrayLike = (0.0, 0.0, 0.0),
        frequency: float = 0.1,
    ) -> None:
        mean = as_vector("mean", mean, 3)
        amp = as_vector("amplitude", amplitude, 3)
        w = 2.0 * np.pi * check_positive("frequency", frequency)
        self.mean, self.amplitude, self.omega = mean, amp, w  # [m/s], [m/s], [rad/s]
        super().__init__(lambda t: mean + amp * np.sin(w * t), lambda t: amp * w * np.cos(w * t))
