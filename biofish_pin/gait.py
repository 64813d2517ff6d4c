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

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .hydro.params import GaitParams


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


def fit_tail_gait(
    gait: GaitParams, length: float, stations: tuple[float, float, float]
) -> TailGait:
    """Fit the two tail joints to the body wave.

    Args:
        gait: frequency [Hz], tip amplitude [m], wavelength [m].
        length: body length [m].
        stations: distances from the nose of joint 1, joint 2 and the trailing edge [m].
    """
    n = 256
    w = 2.0 * np.pi * gait.frequency
    t = np.arange(n) / (n * gait.frequency)
    x1, x2, x3 = stations
    y1, y2, y3 = (body_wave(gait, length, x, t) for x in (x1, x2, x3))
    # link direction toward the tail is -x; lateral +y. Absolute link angles about +z:
    phi1 = np.arctan2(-(y2 - y1), x2 - x1)
    phi2 = np.arctan2(-(y3 - y2), x3 - x2)
    theta = np.stack([phi1, phi2 - phi1])
    # first harmonic: theta ≈ A sin(w t + phase)
    c = 2.0 / n * (theta @ np.cos(w * t))
    s = 2.0 / n * (theta @ np.sin(w * t))
    return TailGait(amplitudes=np.hypot(s, c), phases=np.arctan2(c, s), omega=w)
