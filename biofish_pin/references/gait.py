r"""Carangiform tail beat: a Lighthill body wave fitted to the two tail links.

The body's lateral displacement is the travelling wave (docs/physics.md §8)

.. math::  y(x, t) = a(x)\,\sin(k x - \omega t),\qquad
   a(x) = A_{tip}\,\frac{0.02 - 0.08 X + 0.16 X^2}{0.10},\ X = x / L

(the carangiform envelope of Videler–Hess as used by Borazjani & Sotiropoulos,
normalised to the tip amplitude), :math:`x` measured from the nose,
:math:`k = 2\pi/\lambda`, :math:`\omega = 2\pi f`.  The chain is fitted to it
by making each link the chord between the wave's points at its two ends; the
relative joint angles are then reduced to their first harmonic, which gives
the sinusoidal :class:`TailGait` the controller tracks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidParameterError
from ..hydro.params import GaitParams


@dataclass(frozen=True)
class TailGait:
    r"""Sinusoidal tail-joint reference :math:`\theta_i = A_i \sin(\omega t + \varphi_i)`.

    Attributes:
        amplitudes: joint amplitudes [rad], shape ``(2,)``.
        phases: joint phases [rad], shape ``(2,)``.
        omega: angular frequency [rad/s].
    """

    amplitudes: np.ndarray
    phases: np.ndarray
    omega: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles [rad], rates [rad/s] and accelerations [rad/s²] at ``t`` [s]."""
        arg = self.omega * t + self.phases
        s, c = np.sin(arg), np.cos(arg)
        A = self.amplitudes
        return A * s, A * self.omega * c, -A * self.omega**2 * s

    @property
    def frequency(self) -> float:
        """Tail-beat frequency [Hz]."""
        return self.omega / (2.0 * np.pi)


def body_wave(gait: GaitParams, length: float, x: ArrayLike, t: ArrayLike) -> np.ndarray:
    """Lateral displacement y(x, t) [m] of the body wave at stations ``x`` [m] from the nose."""
    X = np.asarray(x) / length
    env = gait.tip_amplitude * (0.02 - 0.08 * X + 0.16 * X**2) / 0.10
    k = 2.0 * np.pi / gait.wavelength
    w = 2.0 * np.pi * gait.frequency
    return env * np.sin(k * np.asarray(x) - w * np.asarray(t))


def fit_tail_gait(gait: GaitParams, length: float, stations: Sequence[float]) -> TailGait:
    """Fit N tail joints to the body wave.

    Segment ``i`` runs from station ``i`` to station ``i + 1``; its absolute angle follows the
    wave's chord between them, and joint ``i`` turns by the difference of consecutive segment
    angles (the first joint by the first segment's angle).  The first harmonic of each joint
    angle is its sinusoid.

    Args:
        gait: frequency [Hz], tip amplitude [m], wavelength [m].
        length: body length [m].
        stations: distances from the nose of joint 1 … joint N, then of the fin's trailing
            edge [m] (N + 1 increasing values, N ≥ 1).

    Raises:
        InvalidParameterError: fewer than two stations, or stations that do not increase.
    """
    x = np.asarray(stations, dtype=float)
    if x.ndim != 1 or x.size < 2 or not np.all(np.isfinite(x)) or np.any(np.diff(x) <= 0.0):
        raise InvalidParameterError(
            "stations", tuple(stations), "N + 1 >= 2 increasing distances from the nose [m]"
        )
    n = 256
    w = 2.0 * np.pi * gait.frequency
    t = np.arange(n) / (n * gait.frequency)
    y = [body_wave(gait, length, xi, t) for xi in x]
    # link direction toward the tail is -x; lateral +y. Absolute link angles about +z:
    phi = [np.arctan2(-(y[i + 1] - y[i]), x[i + 1] - x[i]) for i in range(x.size - 1)]
    theta = np.stack([phi[0], *(phi[i] - phi[i - 1] for i in range(1, len(phi)))])
    # first harmonic: theta ≈ A sin(w t + phase)
    c = 2.0 / n * (theta @ np.cos(w * t))
    s = 2.0 / n * (theta @ np.sin(w * t))
    return TailGait(amplitudes=np.hypot(s, c), phases=np.arctan2(c, s), omega=w)
