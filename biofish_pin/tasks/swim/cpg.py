r"""A central-pattern generator for the two tail joints.

Three commands drive it: the tail-beat frequency :math:`f` [Hz], the trailing-edge amplitude
:math:`A` [m] (half peak-to-peak) and the bias :math:`b` [rad] (turning).  Each command goes
through a critically damped third-order filter (triple pole at :math:`-\lambda`),

.. math::  \dddot x = \lambda^3 (X - x) - 3\lambda^2 \dot x - 3\lambda \ddot x,

so a step in any command leaves the filtered value, its rate and its acceleration
continuous.  The phase integrates the filtered frequency, :math:`\dot\phi = 2\pi f`, and the
joint references are

.. math::  \theta_i = \beta_i\, b + \frac{A}{A_0}\, a_i \sin(\phi + \psi_i),

where :math:`a_i, \psi_i` are the joint amplitudes and phases of the tail gait fitted to the
Lighthill body wave (:func:`biofish_pin.references.gait.fit_tail_gait`) at the reference trailing-edge
amplitude :math:`A_0`, and :math:`\beta` splits the bias between the joints.  At zero bias and
constant commands it *is* the fitted body wave.  Angle, rate and acceleration of every joint
are therefore continuous through any command step (tests check it).

The linear filter and phase are advanced exactly over a step :math:`h` (zero-order hold of
the commands) with the matrix exponential of the augmented system (:func:`scipy.linalg.expm`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from ... import _kernels
from ..._validation import as_vector, check_finite, check_positive
from ...exceptions import InvalidParameterError
from ...references.gait import TailGait


@dataclass(frozen=True)
class GaitCommand:
    """The three commands of the CPG.

    Attributes:
        frequency: tail-beat frequency [Hz] (> 0).
        amplitude: trailing-edge amplitude, half peak-to-peak [m] (≥ 0).
        bias: tail bias (sum over the joints) [rad]; positive bends the tail to +y.
    """

    frequency: float
    amplitude: float
    bias: float = 0.0

    def as_array(self) -> np.ndarray:
        """``(frequency [Hz], amplitude [m], bias [rad])``."""
        return np.array([self.frequency, self.amplitude, self.bias])


def _filter_matrix(rate: float) -> np.ndarray:
    """Continuous-time matrix of the third-order filter, input in the last column."""
    lam = rate
    F = np.zeros((4, 4))
    F[0, 1] = F[1, 2] = 1.0
    F[2, :] = [-(lam**3), -3 * lam**2, -3 * lam, lam**3]
    return F


class TailCPG:
    """Phase oscillator with filtered frequency, amplitude and bias (module docstring).

    Args:
        gait: the fitted tail gait at the reference amplitude ``tip_amplitude``.
        tip_amplitude: the trailing-edge amplitude ``gait`` was fitted at [m].
        joint_limits: ``(N,)`` joint angle limits [rad] (symmetric), one per tail joint of
            ``gait``; commands that would exceed them are refused.
        rate: filter pole λ [1/s] (4: settles in about 1.5 s).
        bias_split: share of the bias on each joint (sums to 1; default: equal shares).
        max_frequency: largest accepted frequency command [Hz].
        command: the initial command (the filter starts at rest on it).
    """

    def __init__(
        self,
        gait: TailGait,
        tip_amplitude: float,
        joint_limits: ArrayLike,
        *,
        rate: float = 4.0,
        bias_split: ArrayLike | None = None,
        max_frequency: float = 5.0,
        command: GaitCommand | None = None,
    ) -> None:
        self.a = np.asarray(gait.amplitudes, float)
        self.psi = np.asarray(gait.phases, float)
        self.A0 = check_positive("tip_amplitude", tip_amplitude)
        n = self.a.size
        self.limits = as_vector("joint_limits", joint_limits, n)
        if not np.all(self.limits > 0):
            raise InvalidParameterError("joint_limits", joint_limits, "positive angles [rad]")
        self.rate = check_positive("rate", rate)
        self.beta = as_vector(
            "bias_split", np.full(n, 1.0 / n) if bias_split is None else bias_split, n
        )
        if not math.isclose(self.beta.sum(), 1.0) or np.any(self.beta < 0):
            raise InvalidParameterError(
                "bias_split", bias_split, "non-negative shares summing to 1"
            )
        self.max_frequency = check_positive("max_frequency", max_frequency)
        for x in (self.a, self.psi, self.limits, self.beta):
            x.setflags(write=False)  # the oscillator is fixed; its state and commands move
        # per joint (bias share, amplitude per metre of trailing-edge amplitude, limit) as
        # floats: a command is checked at every environment step
        self._joints = tuple(
            zip(self.beta.tolist(), (self.a / self.A0).tolist(), self.limits.tolist(), strict=True)
        )
        self._key = (self.A0, self.rate, self.a.tobytes(), self.psi.tobytes(), self.beta.tobytes())
        self._F = _filter_matrix(self.rate)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._powers: dict[tuple[int, float], np.ndarray] = {}
        self._row_powers: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}
        first = command or GaitCommand(gait.frequency, tip_amplitude, 0.0)
        self.check(first)
        self.initial = first  #: the command the CPG starts at rest on (reset's default)
        self.reset()

    # ---------------------------------------------------------------- commands
    def check(self, command: GaitCommand) -> GaitCommand:
        """Raise :class:`InvalidParameterError` for a command out of range; return it."""
        f = check_finite("frequency", command.frequency)
        if not 0.0 < f <= self.max_frequency:
            raise InvalidParameterError(
                "frequency",
                command.frequency,
                f"a tail-beat frequency in (0, {self.max_frequency:g}] Hz",
            )
        A = check_finite("amplitude", command.amplitude)
        if A < 0.0:
            raise InvalidParameterError("amplitude", A, "a trailing-edge amplitude >= 0 [m]")
        b = check_finite("bias", command.bias)
        peak = [abs(beta * b) + A * gain for beta, gain, _ in self._joints]
        if any(p > lim for p, (_, _, lim) in zip(peak, self._joints, strict=True)):
            i = max(range(len(peak)), key=lambda k: peak[k] / self._joints[k][2])
            raise InvalidParameterError(
                "amplitude" if abs(b) < 1e-12 else "amplitude/bias",
                (A, b),
                f"tail angles within the joint limits ±{self.limits[i]:.3g} rad (joint {i + 1} "
                f"would reach {peak[i]:.3g} rad)",
            )
        return command

    def max_amplitude(self, bias: float = 0.0) -> float:
        """The largest trailing-edge amplitude [m] whose tail angles stay within the joint
        limits at ``bias`` [rad] (0 when the bias alone reaches a limit)."""
        b = float(bias)
        return max(0.0, min((lim - abs(beta * b)) / gain for beta, gain, lim in self._joints))

    def command(self, command: GaitCommand) -> None:
        """Set new targets (checked); the filters move the actual values smoothly."""
        self.target = self.check(command).as_array()

    # ---------------------------------------------------------------- dynamics
    def reset(self, command: GaitCommand | None = None) -> None:
        """At rest on ``command`` (default: the initial one), phase 0."""
        c = self.check(command or self.initial).as_array()
        self.target = c.copy()
        self.x = np.zeros((3, 3))  # rows: frequency, amplitude, bias; columns: x, x', x''
        self.x[:, 0] = c
        self.phase = 0.0

    def _discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact step of (x, x', x'') and of the phase increment for a held input."""
        if h not in self._cache:
            # filter: z' = F z (+ input); phase: phi' = 2 pi x  -> augmented 5x5 system
            G = np.zeros((5, 5))
            G[:3, :3] = self._F[:3, :3]
            G[:3, 4] = self._F[:3, 3]
            G[3, 0] = 2.0 * np.pi  # phase row
            E = expm(G * h)
            self._cache[h] = (E[:3, :], E[3, :])
        return self._cache[h]

    def step(self, h: float) -> None:
        """Advance the filters and the phase by ``h`` [s] (commands held)."""
        Ez, Ep = self._discrete(float(h))
        # state (x, x', x'', phase, held input); the phase only on the frequency channel
        for k in range(3):
            z = np.array([*self.x[k], self.phase if k == 0 else 0.0, self.target[k]])
            if k == 0:
                self.phase = float(Ep @ z) % (2.0 * np.pi)
            self.x[k] = Ez @ z

    def segment(self, n: int, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``n`` samples, one every ``h`` [s] (commands held), as ``(n, N)`` arrays of
        angles [rad], rates [rad/s] and accelerations [rad/s²]; the CPG ends ``n`` steps
        later.  The same numbers as ``n`` calls of :meth:`sample` then :meth:`step`,
        vectorised (powers of the exact step); :func:`segments` for many CPGs at once."""
        th, dth, ddth = segments([self], n, h)
        return th[0], dth[0], ddth[0]

    def powers(self, n: int, h: float) -> np.ndarray:
        """The ``(n + 1, 5, 5)`` powers :math:`E^k` of the exact step of ``h`` [s] of the
        augmented state (x, x', x'', phase, held command), cached per ``(n, h)``."""
        key = (int(n), float(h))
        if key not in self._powers:
            Ez, Ep = self._discrete(float(h))
            E = np.zeros((5, 5))
            E[:3], E[3], E[4, 4] = Ez, Ep, 1.0
            P = np.empty((n + 1, 5, 5))
            P[0] = np.eye(5)
            for k in range(n):
                P[k + 1] = E @ P[k]
            self._powers[key] = P
        return self._powers[key]

    def segment_powers(self, n: int, h: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`powers` laid out for row states: ``(5, 5 n)`` with column ``n i + k`` the
        map of a state onto state ``i`` at step ``k < n``, and ``(5, 5)`` onto step ``n``."""
        key = (int(n), float(h))
        if key not in self._row_powers:
            P = self.powers(n, h)
            rows = np.ascontiguousarray(P[:-1].transpose(2, 1, 0).reshape(5, 5 * n))
            self._row_powers[key] = (rows, np.ascontiguousarray(P[-1].T))
        return self._row_powers[key]

    def same_oscillator(self, other: TailCPG) -> bool:
        """True when ``other`` has this CPG's gait, amplitude scale, bias split and filter
        (only the state and commands may differ): their segments can be computed together."""
        return other is self or self._key == other._key

    @property
    def current(self) -> GaitCommand:
        """The filtered (actual) frequency [Hz], amplitude [m] and bias [rad]."""
        return GaitCommand(*self.x[:, 0])

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles [rad], rates [rad/s] and accelerations [rad/s²] now."""
        (f, df, _), (A, dA, ddA), (b, db, ddb) = self.x
        w, dw = 2.0 * np.pi * f, 2.0 * np.pi * df
        arg = self.phase + self.psi
        s, c = np.sin(arg), np.cos(arg)
        k = self.a / self.A0
        th = self.beta * b + A * k * s
        dth = self.beta * db + dA * k * s + A * k * w * c
        ddth = (
            self.beta * ddb
            + ddA * k * s
            + 2.0 * dA * k * w * c
            + A * k * dw * c
            - A * k * w * w * s
        )
        return th, dth, ddth


def _advance_states(cpgs: Sequence[TailCPG], n: int, h: float) -> np.ndarray:
    """The ``(B, 3, 5, n)`` states of CPGs of one oscillator over the next ``n`` steps of
    ``h`` [s] (``Y[b, c, i, k]``: state i of channel c of CPG b at step k, in one product
    with the powers of the exact step); each CPG is moved ``n`` steps on."""
    first, B = cpgs[0], len(cpgs)
    Z = np.zeros((B, 3, 5))  # per CPG and channel: (x, x', x'', phase, held command)
    for i, c in enumerate(cpgs):
        Z[i, :, :3] = c.x
        Z[i, 0, 3] = c.phase
        Z[i, :, 4] = c.target
    Pm, Pn = first.segment_powers(n, h)
    Zf = Z.reshape(B * 3, 5)
    Y = (Zf @ Pm).reshape(B, 3, 5, n)
    end = (Zf @ Pn).reshape(B, 3, 5)  # each channel's state after the n steps
    for i, c in enumerate(cpgs):
        c.x = end[i, :, :3].copy()
        c.phase = float(end[i, 0, 3]) % (2.0 * np.pi)
    return Y


def segments(
    cpgs: Sequence[TailCPG], n: int, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next ``n`` samples of each CPG, one every ``h`` [s] (commands held), as
    ``(len(cpgs), n, N)`` arrays of angles [rad], rates [rad/s] and accelerations [rad/s²];
    each CPG ends ``n`` steps later.  CPGs of one oscillator (:meth:`TailCPG.same_oscillator`:
    the environments of a vector environment) share one product with the powers of the
    exact step; others are computed one by one.  In NumPy: the readable reference of
    :func:`segments_into`'s compiled kernel."""
    first = cpgs[0]
    if not all(first.same_oscillator(c) for c in cpgs[1:]):
        parts = [segments([c], n, h) for c in cpgs]
        th, dth, ddth = (np.concatenate([p[k] for p in parts]) for k in range(3))
        return th, dth, ddth
    Y = _advance_states(cpgs, n, h)
    f, df = Y[:, 0, 0], Y[:, 0, 1]
    A, dA, ddA = Y[:, 1, 0], Y[:, 1, 1], Y[:, 1, 2]
    b, db, ddb = Y[:, 2, 0], Y[:, 2, 1], Y[:, 2, 2]
    arg = Y[:, 0, 3, :, None] + first.psi  # (B, n, N)
    sn, cs = np.sin(arg), np.cos(arg)
    w = 2.0 * np.pi * f
    gain, beta = first.a / first.A0, first.beta
    Ag, dAg = A[..., None] * gain, dA[..., None] * gain
    wc = w[..., None] * cs
    th = beta * b[..., None] + Ag * sn
    dth = beta * db[..., None] + dAg * sn + Ag * wc
    ddth = (
        beta * ddb[..., None]
        + (ddA[..., None] * gain - Ag * (w * w)[..., None]) * sn
        + (2.0 * dAg * w[..., None] + Ag * (2.0 * np.pi * df)[..., None]) * cs
    )
    return th, dth, ddth


def segments_into(
    cpgs: Sequence[TailCPG],
    n: int,
    h: float,
    q_ref: np.ndarray,
    v_ref: np.ndarray,
    a_ref: np.ndarray,
    iq: int,
    iv: int,
) -> None:
    """:func:`segments` written into joint references: the angles of the N joints into
    ``q_ref[:, :, iq:iq + N]``, rates into ``v_ref[:, :, iv:iv + N]``, accelerations into
    ``a_ref[:, :, iv:iv + N]`` (each ``(len(cpgs), n, width)``), by one compiled kernel
    (:func:`biofish_pin._kernels.cpg_joint_samples`) instead of some thirty NumPy calls: a
    vector environment's step computes its eight segments here before any runs."""
    first = cpgs[0]
    if not all(first.same_oscillator(c) for c in cpgs[1:]):
        th, dth, ddth = segments(cpgs, n, h)
        m = th.shape[-1]
        q_ref[:, :, iq : iq + m], v_ref[:, :, iv : iv + m], a_ref[:, :, iv : iv + m] = th, dth, ddth
        return
    Y = _advance_states(cpgs, n, h)
    _kernels.cpg_joint_samples(
        Y, first.psi, first.a / first.A0, first.beta, q_ref, v_ref, a_ref, iq, iv
    )
