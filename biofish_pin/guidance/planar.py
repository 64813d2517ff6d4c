r"""Planar paths and line-of-sight guidance (Fossen, *Handbook of Marine Craft Hydrodynamics
and Motion Control*, 2011, §10.3).

A path is a curve :math:`p(s)` in the horizontal plane (world x, y) [m].  At the closest point
:math:`p(s^*)` with tangent angle :math:`\chi_p`, the cross-track error is

.. math::  e = -(x - x_p)\sin\chi_p + (y - y_p)\cos\chi_p \quad [\text{m}]

(positive to the left of the path), and lookahead-based LOS steering asks for the course

.. math::  \chi_d = \chi_p - \arctan(e / \Delta)

with the lookahead distance :math:`\Delta` [m].  For a straight line this makes
:math:`e = 0` globally asymptotically stable for a vehicle that follows :math:`\chi_d`.

A vehicle that holds the course but drifts (sideslip in a turn, a current) keeps a steady
cross-track error under plain LOS: :math:`e = \Delta\,c/\sqrt{U^2 - c^2}` for a cross
drift c at speed U.  Integral LOS (Børhaug, Pavlov & Pettersen, "Integral LOS control for
path following of underactuated marine surface vessels in the presence of constant ocean
currents", IEEE CDC 2008) removes it:

.. math::  \chi_d = \chi_p - \arctan\frac{e + \sigma y_{int}}{\Delta}, \qquad
           \dot y_{int} = \frac{\Delta\, e}{\Delta^2 + (e + \sigma y_{int})^2}

with :math:`\sigma \ge 0` (``integral_gain``; 0 is plain LOS).  The integral grows slowly
while the error is large (the denominator), which keeps it from winding up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import as_vector, check_finite, check_positive
from ..exceptions import InvalidParameterError


def wrap(angle: float) -> float:
    """``angle`` in (−π, π] [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PathPoint:
    """The closest path point: parameter ``s``, position ``p`` [m], tangent angle ``chi`` [rad],
    signed cross-track error ``e`` [m] (positive: the vehicle is left of the path)."""

    s: float
    p: np.ndarray
    chi: float
    e: float


class Path:
    """Base class: a curve ``point(s)`` with tangent ``tangent(s)``, parameter ``s`` in
    ``[0, period)`` for closed curves (``period`` None for open ones)."""

    period: float | None = None
    name = "path"

    def point(self, s: float) -> np.ndarray:
        """The path's point :math:`p(s)` ``(2,)`` [m] at parameter ``s``."""
        raise NotImplementedError

    def tangent(self, s: float) -> np.ndarray:
        """The derivative :math:`dp/ds` ``(2,)`` [m per unit of s] at ``s``."""
        raise NotImplementedError

    def closest(self, xy: np.ndarray, s_guess: float) -> PathPoint:
        """The closest point near ``s_guess`` (Newton on the squared distance, from the guess)."""
        s = s_guess
        for _ in range(20):
            d = self.point(s) - xy
            t = self.tangent(s)
            h = 1e-6 * (1.0 if self.period is None else self.period)
            dt = (self.tangent(s + h) - self.tangent(s - h)) / (2 * h)
            g = d @ t
            H = t @ t + d @ dt
            step = -g / H if H > 1e-12 else -g / max(t @ t, 1e-12)
            s += step
            if abs(step) < 1e-10:
                break
        return self._at(xy, s)

    def _at(self, xy: np.ndarray, s: float) -> PathPoint:
        p, t = self.point(s), self.tangent(s)
        chi = math.atan2(t[1], t[0])
        e = -(xy[0] - p[0]) * math.sin(chi) + (xy[1] - p[1]) * math.cos(chi)
        return PathPoint(s, p, chi, e)

    def second(self, s: float) -> np.ndarray:
        """d²p/ds² (numerical unless a subclass knows it)."""
        h = 1e-5
        return (self.tangent(s + h) - self.tangent(s - h)) / (2 * h)

    def curvature(self, s: float) -> float:
        """Signed curvature at ``s`` [1/m] (positive: turning left, counter-clockwise)."""
        t, a = self.tangent(s), self.second(s)
        return float((t[0] * a[1] - t[1] * a[0]) / max(np.linalg.norm(t) ** 3, 1e-300))

    def length(self) -> float:
        """Length of one lap (closed) [m], or inf."""
        if self.period is None:
            return math.inf
        ss = np.linspace(0.0, self.period, 2001)
        pts = np.array([self.point(s) for s in ss])
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


class StraightLine(Path):
    """The line through ``start`` [m] with direction ``heading`` [rad] (s: arc length [m])."""

    name = "line"

    def __init__(self, start: tuple[float, float] = (0.0, 0.0), heading: float = 0.0) -> None:
        self.start = as_vector("start", start, 2)
        self.heading = check_finite("heading", heading)
        self._t = np.array([math.cos(self.heading), math.sin(self.heading)])

    def point(self, s: float) -> np.ndarray:
        return self.start + s * self._t

    def tangent(self, s: float) -> np.ndarray:
        return self._t

    def curvature(self, s: float) -> float:
        return 0.0

    def closest(self, xy: np.ndarray, s_guess: float) -> PathPoint:
        return self._at(xy, float((xy - self.start) @ self._t))


class Circle(Path):
    """A circle of ``radius`` [m] about ``center``, counter-clockwise (s: angle [rad])."""

    name = "circle"

    def __init__(self, center: tuple[float, float] = (0.0, 0.0), radius: float = 2.0) -> None:
        self.center = as_vector("center", center, 2)
        self.radius = check_positive("radius", radius)
        self.period = 2.0 * math.pi

    def point(self, s: float) -> np.ndarray:
        return self.center + self.radius * np.array([math.cos(s), math.sin(s)])

    def tangent(self, s: float) -> np.ndarray:
        return self.radius * np.array([-math.sin(s), math.cos(s)])

    def curvature(self, s: float) -> float:
        return 1.0 / self.radius

    def closest(self, xy: np.ndarray, s_guess: float) -> PathPoint:
        d = xy - self.center
        s = math.atan2(d[1], d[0])
        s += 2.0 * math.pi * round((s_guess - s) / (2.0 * math.pi))  # keep s continuous (laps)
        return self._at(xy, s)


class Lemniscate(Path):
    r"""The paper's lemniscate (Table I: :math:`x = 0.4 \sin 0.3t`, :math:`y = 0.6 \sin 0.6t`
    [m]) projected on the horizontal plane and scaled by ``scale``:
    :math:`p(s) = c + k\,(0.4 \sin s,\; 0.6 \sin 2s)`.  :meth:`for_turn_radius` picks the
    scale whose tightest turn is a given radius (what the vehicle can turn)."""

    name = "lemniscate"
    X, Y = 0.4, 0.6  # Table I amplitudes of x and y [m]

    def __init__(self, center: tuple[float, float] = (0.0, 0.0), scale: float = 1.0) -> None:
        self.center = as_vector("center", center, 2)
        self.k = check_positive("scale", scale)
        self.period = 2.0 * math.pi

    @classmethod
    def for_turn_radius(cls, radius: float, center: tuple[float, float] = (0.0, 0.0)) -> Lemniscate:
        """The lemniscate whose smallest radius of curvature is ``radius`` [m]."""
        return cls(center, check_positive("radius", radius) / cls(center, 1.0).min_radius())

    def point(self, s: float) -> np.ndarray:
        return self.center + self.k * np.array([self.X * math.sin(s), self.Y * math.sin(2.0 * s)])

    def tangent(self, s: float) -> np.ndarray:
        return self.k * np.array([self.X * math.cos(s), 2.0 * self.Y * math.cos(2.0 * s)])

    def second(self, s: float) -> np.ndarray:
        return self.k * np.array([-self.X * math.sin(s), -4.0 * self.Y * math.sin(2.0 * s)])

    def min_radius(self) -> float:
        """Smallest radius of curvature along the curve [m]."""
        ss = np.linspace(0.0, 2.0 * math.pi, 4001)
        return float(1.0 / np.max(np.abs([self.curvature(x) for x in ss])))


@dataclass
class LOSGuidance:
    """Lookahead LOS on a :class:`Path` (module docstring); keeps the path parameter.

    Attributes:
        path: the path.
        lookahead: Δ [m].
        s: the current path parameter (progress).
    """

    path: Path
    lookahead: float
    integral_gain: float = 0.0
    s: float = 0.0
    y_int: float = 0.0

    def __post_init__(self) -> None:
        self.lookahead = check_positive("lookahead", self.lookahead)
        self.integral_gain = check_positive("integral_gain", self.integral_gain, allow_zero=True)
        if not isinstance(self.path, Path):
            raise InvalidParameterError("path", self.path, "a Path")

    def update(self, xy: np.ndarray, dt: float = 0.0) -> tuple[float, PathPoint]:
        """Desired course [rad] and the closest point, from the position ``xy`` [m]; ``dt``
        [s] advances the integral of integral LOS."""
        pp = self.path.closest(np.asarray(xy, float), self.s)
        self.s = pp.s
        d, sigma = self.lookahead, self.integral_gain
        shifted = pp.e + sigma * self.y_int
        if sigma > 0.0 and dt > 0.0:
            self.y_int += dt * d * pp.e / (d * d + shifted * shifted)
        return pp.chi - math.atan(shifted / d), pp
