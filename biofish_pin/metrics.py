r"""Performance metrics of the reproduction, defined once (also in the README).

All take the head error in the paper's order (x, y, z [m], φ, θ, ψ [rad]),
``err`` of shape ``(N, 6)``, on times ``t`` ``(N,)`` [s]:

``residual_bound(t, err, cols, window)``
    :math:`\max |\tilde q_i(t)|` over :math:`i\in` ``cols`` and :math:`t \ge t_{end} - window`
    (linear: columns 0–2 [m]; angular: 3–5 [rad]; window 20 s, or the last third of
    runs shorter than 60 s).
``settling_time(t, err, cols, fraction=0.02)``
    the standard 2 % settling time: the last time :math:`\|\tilde q(t)\|_\infty` over
    ``cols`` is above :math:`0.02\,\|\tilde q(0)\|_\infty`; ``None`` when the error is
    still above the band at the end of the run (never settled).  A band scaled by
    each controller's own residual would reward the worse controller, so the
    band is fixed by the initial error.
``rms(err)``
    root-mean-square of each column over the whole run.
``control_energy(t, tau)``
    :math:`\int \tau^T\tau\,dt` (trapezoid) [N²·s, mixed units over all coordinates].
"""

from __future__ import annotations

import numpy as np

LINEAR = (0, 1, 2)
ANGULAR = (3, 4, 5)
ALL = (0, 1, 2, 3, 4, 5)


def residual_bound(t: np.ndarray, err: np.ndarray, cols=LINEAR, window: float = 20.0) -> float:
    """Max absolute error over ``cols`` in the last ``window`` seconds."""
    mask = t >= t[-1] - window
    return float(np.abs(err[np.ix_(mask, list(cols))]).max())


def settling_time(t: np.ndarray, err: np.ndarray, cols=ALL, fraction: float = 0.02) -> float | None:
    """2 % settling time [s], or None when the error never settles in the band."""
    e = np.abs(err[:, list(cols)]).max(axis=1)
    band = fraction * e[0]
    above = np.nonzero(e > band)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(e) - 1:
        return None
    return float(t[above[-1]])


def rms(err: np.ndarray) -> np.ndarray:
    """Root-mean-square of each column."""
    return np.sqrt(np.mean(err**2, axis=0))


def control_energy(t: np.ndarray, tau: np.ndarray) -> float:
    """:math:`\\int \\tau^T \\tau\\,dt` by the trapezoid rule."""
    p = np.sum(tau**2, axis=1)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


def better_time(a: float | None, b: float | None) -> bool:
    """True when settling time ``a`` beats ``b`` (a not-reached time loses to any reached one)."""
    if a is None:
        return False
    return b is None or a < b


def summarize(result, *, window: float | None = None, diverged: bool = False) -> dict:
    """Every metric of one run, JSON-ready (keys as in the CLI's ``--json``).

    Args:
        result: a :class:`~biofish_pin.simulation.SimulationResult`.
        window: residual-bound window [s]; default 20 s, or the last third of a run
            shorter than 60 s.
        diverged: the run was cut short by divergence (settling times are then None).
    """
    t = result.t
    if window is None:
        window = min(20.0, (t[-1] - t[0]) / 3.0)
    err = result.head_error()
    times = {
        "all": settling_time(t, err, ALL),
        "linear": settling_time(t, err, LINEAR),
        "angular": settling_time(t, err, ANGULAR),
    }
    if diverged:
        times = dict.fromkeys(times)
    lemma = result.lemma1
    out = {
        "convergence_time_s": times["all"],
        "convergence_time_linear_s": times["linear"],
        "convergence_time_angular_s": times["angular"],
        "converged": times["all"] is not None,
        "linear_residual_bound_m": residual_bound(t, err, LINEAR, window),
        "angular_residual_bound_rad": residual_bound(t, err, ANGULAR, window),
        "rms_error": rms(err).tolist(),
        "peak_abs_tau": np.abs(result.tau).max(axis=0).tolist(),
        "control_energy": control_energy(t, result.tau),
        "lemma1_max": float(np.nanmax(lemma)) if np.isfinite(lemma).any() else None,
        "diverged": diverged,
        "duration_s": float(t[-1] - t[0]),
    }
    return out
