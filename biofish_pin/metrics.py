r"""Performance metrics of the reproduction, defined once (also in the README).

All take the base error in the paper's order (x, y, z [m], φ, θ, ψ [rad]),
``err`` of shape ``(N, 6)``, on times ``t`` ``(N,)`` [s]:

``residual_bound(t, err, cols, window)``
    :math:`\max |\tilde q_i(t)|` over :math:`i\in` ``cols`` and :math:`t \ge t_{end} - window`
    (linear: columns 0–2 [m]; angular: 3–5 [rad]; window 20 s, or the last third of
    runs shorter than 60 s).
``settling_time(t, err, cols, fraction=0.02, window=...)``
    the standard 2 % settling time: the last time :math:`\|\tilde q(t)\|_\infty` over
    ``cols`` is above :math:`0.02\,\|\tilde q(0)\|_\infty`.  A run has converged only
    if its error stays inside the band for the *whole final residual window*;
    otherwise the time is ``None`` ("not reached"): a residual that keeps
    crossing the band is not convergence, and its "last exit" would only grow
    with the run's length.  A band scaled by each controller's own residual
    would reward the worse controller, so the band is fixed by the initial error.
``residual_window(duration)``
    the final window of the residual bounds: 20 s, or the last third of runs
    shorter than 60 s (the one definition, used by the scenario and the CLI).
``rms(err)``
    root-mean-square of each column over the whole run.
``control_energy(t, tau)``
    :math:`\int \tau^T\tau\,dt` (trapezoid) [N²·s, mixed units over all coordinates].
``chattering(t, tau, window)``
    how fast the torque moves relative to its size over the final window, on the coordinate
    where it moves most: :math:`\max_i \overline{|\dot\tau_i|} / \overline{|\tau_i|}`
    [1/s], with :math:`\dot\tau` the backward difference of the logged samples
    (coordinates whose torque is zero throughout are left out).  A sinusoidal torque of
    frequency :math:`f` scores :math:`2\pi f` whatever its amplitude, so a smooth law scores
    the rates of its task (a fraction of 1/s on the lemniscate) and a switching law that flips
    every control step scores up to :math:`2/\Delta t`.  Meaningful on every-step logs.
``tracking_failure(linear, angular, envelope)``
    a run that stays numerically bounded but has lost the task: its linear residual bound
    above ``envelope[0]`` [m] or its angular one above ``envelope[1]`` [rad]
    (:data:`TRACKING_ENVELOPE`: 0.05 m, 0.1 rad).  Separate from numerical divergence: a
    diverged run is never "tracking failed".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_positive
from .exceptions import InvalidParameterError
from .model import PAPER_COORDINATES, coordinate_names

if TYPE_CHECKING:
    from .result import SimulationResult

#: Residual-bound window of a long run [s].
RESIDUAL_WINDOW = 20.0

#: Fewest samples a residual window may hold for the metrics to mean anything.
MIN_WINDOW_SAMPLES = 10

#: The envelope of :func:`tracking_failure`: residual bounds of 0.05 m (10 % of the vehicle's
#: length, 3 % of the paper-scale vehicle's) and 0.1 rad (5.7°).  The paper's runs stay far
#: inside (TDE: 0.6 mm, 0.25 mrad; CTC-PD: 6.6 mm, 0.8 mrad); a constant M̄ that lost the
#: task ends at 0.39 rad.
TRACKING_ENVELOPE = (0.05, 0.1)

LINEAR = (0, 1, 2)
ANGULAR = (3, 4, 5)
ALL = (0, 1, 2, 3, 4, 5)

#: The unit of each scalar metric of :func:`summarize` ("" dimensionless; the generalized
#: forces mix N and N·m, so the energy is in N²·s with moments in N²·m²·s).  The run tables
#: (``biofish_pin.study.runner.COLUMNS``) and ``compare``'s JSON read their units here.
UNITS: dict[str, str] = {
    "linear_residual_bound_m": "m",
    "angular_residual_bound_rad": "rad",
    "convergence_time_s": "s",
    "control_energy": "N²·s",
    "chattering": "1/s",
    "peak_base_force": "N",
    "peak_base_moment": "N·m",
    "peak_joint_torque": "N·m",
    "lemma1_max": "",
    "lemma1_mean": "",
    "lemma1_fraction_violated": "",
    "thrust_saturation_s": "s",
    "peak_thrust_n": "N",
}


def tracking_failure(
    linear: float | None, angular: float | None, envelope: Sequence[float] = TRACKING_ENVELOPE
) -> str | None:
    """Why a bounded run has lost the task (None: it has not): a residual bound [m, rad]
    beyond ``envelope`` ``(linear [m], angular [rad])``."""
    lin_max, ang_max = envelope
    out = []
    if linear is not None and not linear <= lin_max:
        out.append(f"linear residual {linear:.3g} m > {lin_max:g} m")
    if angular is not None and not angular <= ang_max:
        out.append(f"angular residual {angular:.3g} rad > {ang_max:g} rad")
    return "; ".join(out) or None


def residual_window(duration: float, window: float = RESIDUAL_WINDOW) -> float:
    """The residual window of a run of ``duration`` [s]: ``min(window, duration / 3)`` [s]."""
    return min(check_positive("window", window), check_positive("duration", duration) / 3.0)


def residual_bound(
    t: np.ndarray, err: np.ndarray, cols: Sequence[int] = LINEAR, window: float = 20.0
) -> float:
    """Max absolute error over ``cols`` in the last ``window`` seconds."""
    mask = t >= t[-1] - window
    return float(np.abs(err[np.ix_(mask, list(cols))]).max())


def settling_time(
    t: np.ndarray,
    err: np.ndarray,
    cols: Sequence[int] = ALL,
    fraction: float = 0.02,
    window: float | None = None,
) -> float | None:
    """2 % settling time [s], or None when the error has not settled in the band.

    Args:
        window: the error must stay in the band over the last ``window`` seconds
            (default :func:`residual_window` of the run); a last exit inside that
            window means "not reached".
    """
    if window is None:
        window = residual_window(float(t[-1] - t[0])) if len(t) > 1 else 0.0
    e = np.abs(err[:, list(cols)]).max(axis=1)
    band = fraction * e[0]
    above = np.nonzero(e > band)[0]
    if above.size == 0:
        return float(t[0])
    t_exit = float(t[above[-1]])
    if above[-1] == len(e) - 1 or t_exit >= t[-1] - window:
        return None
    return t_exit


def rms(err: np.ndarray) -> np.ndarray:
    """Root-mean-square of each column."""
    return np.sqrt(np.mean(err**2, axis=0))


def control_energy(t: np.ndarray, tau: np.ndarray) -> float:
    """:math:`\\int \\tau^T \\tau\\,dt` by the trapezoid rule."""
    p = np.sum(tau**2, axis=1)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


def chattering(t: np.ndarray, tau: np.ndarray, window: float) -> float:
    """:math:`\\sum_i \\overline{|\\dot\tau_i|} / \\sum_i \\overline{|\tau_i|}` over the final
    ``window`` [s] (module docstring) [1/s]; 0 for a zero torque."""
    keep = t >= t[-1] - window
    tt, x = t[keep], tau[keep]
    if len(tt) < 2:
        return 0.0
    rate = np.abs(np.diff(x, axis=0)) / np.diff(tt)[:, None]
    size = float(np.abs(x).mean(axis=0).sum())
    return float(rate.mean(axis=0).sum() / size) if size > 0.0 else 0.0


def better_time(a: float | None, b: float | None) -> bool:
    """True when settling time ``a`` beats ``b`` (a not-reached time loses to any reached one)."""
    if a is None:
        return False
    return b is None or a < b


def summarize(
    result: SimulationResult,
    *,
    window: float | None = None,
    diverged: bool = False,
    limits: ArrayLike | None = None,
    tracking_envelope: Sequence[float] = TRACKING_ENVELOPE,
) -> dict:
    """Every metric of one run, JSON-ready (keys as in the CLI's ``--json``).

    Per-coordinate values are dicts keyed by the coordinate's name: ``rms_error`` by the
    paper's base coordinates (:data:`~biofish_pin.model.PAPER_COORDINATES`), the torques by
    the model's velocity coordinates (:func:`~biofish_pin.model.coordinate_names`).
    ``tracking_failed`` / ``tracking_failure``: :func:`tracking_failure` of a bounded run.

    Args:
        result: a :class:`~biofish_pin.sim.simulator.SimulationResult`.
        window: residual-bound window [s]; default :func:`residual_window` of the run.
        diverged: the run was cut short by divergence (settling times are then None).
        limits: actuator torque limits ``(nv,)`` [N, N·m] (``inf``: none), reported
            beside the peak torques.
        tracking_envelope: ``(linear [m], angular [rad])`` residual bounds beyond which a
            bounded run has failed its task.

    Raises:
        InvalidParameterError: the residual window holds fewer than
            :data:`MIN_WINDOW_SAMPLES` samples (the run is too short for these metrics).
    """
    t = result.t
    if len(t) < 2:
        raise InvalidParameterError(
            "result", f"{len(t)} sample(s)", "a run of at least 2 samples for any metric"
        )
    if window is None:
        window = residual_window(float(t[-1] - t[0]))
    n_window = int(np.count_nonzero(t >= t[-1] - window))
    if n_window < MIN_WINDOW_SAMPLES and not diverged:
        raise InvalidParameterError(
            "window",
            window,
            f"a residual window holding at least {MIN_WINDOW_SAMPLES} samples (it holds "
            f"{n_window}: the run of {t[-1] - t[0]:.3g} s is too short for these metrics)",
        )
    err = result.base_error()
    times = {
        "all": settling_time(t, err, ALL, window=window),
        "linear": settling_time(t, err, LINEAR, window=window),
        "angular": settling_time(t, err, ANGULAR, window=window),
    }
    if diverged:
        times = dict.fromkeys(times)
    lemma = result.lemma1
    peak = np.abs(result.tau).max(axis=0)
    names = coordinate_names(result.model).v
    lim, frac = None, None
    if limits is not None:
        limits = np.asarray(limits, dtype=float)
        lim = {
            n: float(x) if math.isfinite(x) else None for n, x in zip(names, limits, strict=True)
        }
        frac = {
            n: float(p / x) if math.isfinite(x) else None
            for n, p, x in zip(names, peak, limits, strict=True)
        }
    out: dict[str, Any] = {
        "convergence_time_s": times["all"],
        "convergence_time_linear_s": times["linear"],
        "convergence_time_angular_s": times["angular"],
        "converged": times["all"] is not None,
        "linear_residual_bound_m": residual_bound(t, err, LINEAR, window),
        "angular_residual_bound_rad": residual_bound(t, err, ANGULAR, window),
        "rms_error": dict(zip(PAPER_COORDINATES, rms(err).tolist(), strict=True)),
        "peak_abs_tau": dict(zip(names, peak.tolist(), strict=True)),
        "peak_base_force": float(peak[:3].max()),
        "peak_base_moment": float(peak[3:6].max()),
        "peak_joint_torque": float(peak[6:].max()) if peak.size > 6 else None,
        "joint_torque_limit": (
            float(np.min(limits[6:]))
            if limits is not None and peak.size > 6 and np.isfinite(limits[6:]).all()
            else None
        ),
        "torque_limit": lim,
        "peak_torque_fraction_of_limit": frac,
        "control_energy": control_energy(t, result.tau),
        "chattering": chattering(t, result.tau, window),
        "lemma1_max": float(np.nanmax(lemma)) if np.isfinite(lemma).any() else None,
        "diverged": diverged,
        "duration_s": float(t[-1] - t[0]),
        "residual_window_s": float(window),
    }
    linear = residual_bound(t, err, LINEAR, window)
    angular = residual_bound(t, err, ANGULAR, window)
    why = None if diverged else tracking_failure(linear, angular, tracking_envelope)
    out["tracking_failed"] = why is not None
    out["tracking_failure"] = why
    return out
