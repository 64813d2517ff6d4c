"""Figures and files of a swim run (``biofish swim``): built on
:class:`matplotlib.figure.Figure`, so pyplot's backend is never switched."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ...results_folder import json_safe, staged_folder
from .scenario import SwimOutcome


def _log(o: SwimOutcome) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in o.log.items()}


def top_view(o: SwimOutcome) -> Figure:
    """The path and the travelled track, top view [m]."""
    fig = Figure(figsize=(6.5, 6))
    ax = fig.subplots()
    path = o.setup.path
    if path.period is not None:
        ss = np.linspace(0.0, path.period, 600)
    else:
        x_end = float(np.max(o.result.q[:, 0])) + 1.0
        ss = np.linspace(min(0.0, float(np.min(o.result.q[:, 0]))) - 0.5, x_end, 50)
    pts = np.array([path.point(s) for s in ss])
    ax.plot(pts[:, 0], pts[:, 1], "g--", lw=1.2, label=f"path ({path.name})")
    ax.plot(o.result.q[:, 0], o.result.q[:, 1], "r-", lw=1.0, label="head track")
    ax.plot(*o.result.q[0, :2], "ko", ms=4, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title(f"free swimming, {o.setup.scenario.controller.upper()} at the joints")
    fig.tight_layout()
    return fig


def time_histories(o: SwimOutcome) -> Figure:
    """Speed, heading and cross-track error against time."""
    g = _log(o)
    fig = Figure(figsize=(9, 7))
    a1, a2, a3 = fig.subplots(3, 1, sharex=True)
    L = o.setup.scenario.length
    a1.plot(g["t"], g["u"], label="period-mean surge speed")
    a1.axhline(o.setup.scenario.speed * L, color="k", ls="--", lw=1, label="desired")
    a1.set_ylabel("speed [m/s]")
    a1.legend(fontsize=8)
    a2.plot(g["t"], np.unwrap(g["psi"]), label="heading ψ̄")
    a2.plot(g["t"], np.unwrap(g["chi_d"]), "--", label="LOS course χ_d")
    a2.set_ylabel("[rad]")
    a2.legend(fontsize=8)
    a3.plot(g["t"], g["e"])
    a3.axhline(0.0, color="k", lw=0.8)
    a3.set_ylabel("cross-track e [m]")
    a3.set_xlabel("t [s]")
    fig.tight_layout()
    return fig


def tail(o: SwimOutcome) -> Figure:
    """Tail angles (with their references) and torques against their limits."""
    r = o.result
    fig = Figure(figsize=(9, 5.5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    for k, j in enumerate(o.setup.tail):
        a1.plot(r.t, r.q[:, j + 1], color=f"C{k}", label=f"θ{k + 1}")
        a1.plot(r.t, r.q_ref[:, j + 1], color=f"C{k}", ls=":", lw=1)
        a2.plot(r.t, r.tau[:, j], color=f"C{k}", label=f"τ{k + 1}")
    lim = o.setup.actuator.limits[o.setup.tail]
    for x in lim:
        a2.axhline(x, color="r", ls="--", lw=1)
        a2.axhline(-x, color="r", ls="--", lw=1)
    a1.set_ylabel("tail angles [rad]")
    a2.set_ylabel("tail torques [N·m]")
    a2.set_xlabel("t [s]")
    a1.legend(fontsize=8, ncol=2)
    a2.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    return fig


def replay_arrays(o: SwimOutcome) -> dict[str, np.ndarray]:
    """The run as ``biofish view --from`` reads it, with the path as the reference track."""
    r = o.result
    arrays = r.arrays()
    g = _log(o)
    s = np.interp(r.t, g["t"], g["s"])
    qr = r.q.copy()
    qr[:, :2] = np.array([o.setup.path.point(x) for x in s])
    arrays["q_ref"] = qr
    arrays["vehicle"] = np.array(o.setup.scenario.vehicle)
    arrays["root"] = np.array("freeflyer")
    return arrays


def write_swim(o: SwimOutcome, out: str | Path) -> dict:
    """Write the figures, ``swim.npz`` and ``summary.json`` to ``out``, all or nothing, with a
    manifest (:mod:`biofish_pin.results_folder`: a folder of another command is refused);
    returns the summary (a metric with no value, as of a run too short for it, is null)."""
    scenario = o.setup.scenario.as_dict()
    with staged_folder(out, "swim", scenario=scenario) as staging:
        files = {}
        for name, make in (
            ("top_view", top_view),
            ("time_histories", time_histories),
            ("tail", tail),
        ):
            p = staging / f"{name}.png"
            make(o).savefig(p, dpi=100)
            files[name] = p.name
        np.savez_compressed(staging / "swim.npz", **replay_arrays(o))  # type: ignore[arg-type]
        summary = json_safe(
            {
                "scenario": scenario,
                "diverged": o.diverged,
                "divergence": o.divergence,
                "metrics": o.metrics,
                "files": [*files.values(), "swim.npz"],
            }
        )
        text = json.dumps(summary, indent=2, allow_nan=False) + "\n"
        (staging / "summary.json").write_text(text)
    return summary
