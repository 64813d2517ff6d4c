"""Table III and Figures 2–6 of the reproduction, from simulation results.

Figures are built on :class:`matplotlib.figure.Figure` objects and never touch
pyplot's global state or backend, so calling them in a notebook keeps inline
plotting working.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np
from matplotlib.figure import Figure

from ...control import registry as controllers
from ...metrics import ALL, ANGULAR, LINEAR, TRACKING_ENVELOPE, better_time
from ...model import PAPER_COORDINATES
from .scenario import PAPER_CONTROLLERS, PAPER_TABLE_III

ROWS = (
    ("convergence_time_s", "Convergence time (s), 2 % band, six head coordinates"),
    ("convergence_time_linear_s", "Convergence time (s), linear group"),
    ("convergence_time_angular_s", "Convergence time (s), angular group"),
    ("linear_residual_bound_m", "Linear residual bound (m), final window"),
    ("angular_residual_bound_rad", "Angular residual bound (rad), final window"),
    ("control_energy", "Control energy ∫τᵀτ dt (N²·s; moments N²·m²·s)"),
    ("peak_base_force", "Peak head force, max over τ₁..₃ (N)"),
    ("peak_base_moment", "Peak head moment, max over τ₄..₆ (N·m)"),
    ("peak_joint_torque", "Peak tail-joint torque (N·m)"),
    ("joint_torque_limit", "Tail-joint torque limit (N·m)"),
    ("lemma1_max", "max Lemma-1 margin ‖M⁻¹M̄ − I‖₂"),
    ("diverged", "Diverged"),
    (
        "tracking_failed",
        "Tracking failed (bounded, residual beyond {:g} m / {:g} rad)".format(*TRACKING_ENVELOPE),
    ),
)

#: Measures on which "lower is better", compared by :func:`verdict`.
COMPARED = (
    ("convergence_time_s", "convergence time"),
    ("linear_residual_bound_m", "linear residual bound"),
    ("angular_residual_bound_rad", "angular residual bound"),
    ("control_energy", "control energy"),
    ("peak_base_force", "peak head force"),
    ("peak_base_moment", "peak head moment"),
)


def _fmt(x) -> str:
    if x is None:
        return "not reached"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "none" if x > 0 else "–"
        if x == 0 or 1e-2 <= abs(x) < 1e4:
            return f"{x:.3g}" if abs(x) < 100 else f"{x:.4g}"
        return f"{x:.3g}"
    return str(x)


def _cell(summary: dict, key: str) -> str:
    if key not in summary:
        return "–"
    val = summary[key]
    if val is None and key in ("lemma1_max", "peak_joint_torque"):
        return "–"
    if val is None and key == "joint_torque_limit":
        return "none"
    return _fmt(val)


def run_order(names) -> list[str]:
    """Controllers in table order: the paper's (TDE, CTC-PD) first, then the others as given."""
    names = list(names)
    return [c for c in PAPER_CONTROLLERS if c in names] + [
        c for c in names if c not in PAPER_CONTROLLERS
    ]


def table3(
    summaries: dict[str, dict[str, dict]], headline: str
) -> tuple[list[str], list[list[str]]]:
    """Header and rows of Table III: the paper's numbers and ours side by side.

    Args:
        summaries: ``{vehicle: {controller: metrics}}``; any registered controller gets
            its own column (the paper's columns are those of its Table III).
        headline: the vehicle reported first.
    """
    vehicles = [headline] + [v for v in summaries if v != headline]
    ran = run_order(dict.fromkeys(c for v in vehicles for c in summaries[v]))
    header = ["Measure"] + [f"Paper {controllers.label(c)}" for c in PAPER_CONTROLLERS]
    for v in vehicles:
        header += [f"Ours {controllers.label(c)} ({v})" for c in ran]
    rows = []
    for key, label in ROWS:
        row = [label]
        for c in PAPER_CONTROLLERS:
            row.append(_fmt(PAPER_TABLE_III[c][key]) if key in PAPER_TABLE_III[c] else "–")
        for v in vehicles:
            for c in ran:
                row.append(_cell(summaries[v].get(c, {}), key))
        rows.append(row)
    return header, rows


def _better(key: str, a, b) -> bool | None:
    """True when ``a`` beats ``b`` on ``key`` (lower is better), None on a tie."""
    if key == "convergence_time_s":
        if a == b:
            return None
        return better_time(a, b)
    if a == b:
        return None
    return a < b


def verdict(summary: dict[str, dict]) -> list[str]:
    """What the two runs of one vehicle show, measure by measure, computed from the numbers.

    A diverged run is reported as diverged (when and why); its numbers are over
    the samples before divergence and are not compared.
    """
    lines = []
    runs = {c: summary[c] for c in run_order(summary) if isinstance(summary[c], dict)}
    runs = {c: s for c, s in runs.items() if "diverged" in s}
    diverged = [c for c, s in runs.items() if s["diverged"]]
    for c in diverged:
        s = runs[c]
        lines.append(
            f"{controllers.label(c)} diverged"
            + (f" ({s['divergence']})" if s.get("divergence") else "")
            + "; its numbers are over the samples before divergence"
        )
    if not all(c in runs for c in PAPER_CONTROLLERS) or diverged:
        return lines
    tde, ctc = runs["tde"], runs["ctc_pd"]
    wins: list[str] = []
    losses: list[str] = []
    for key, name in COMPARED:
        a, b = tde[key], ctc[key]
        better = _better(key, a, b)
        if key == "convergence_time_s":
            detail = ", ".join(
                f"{n} {_fmt(x)}" + (" s" if x is not None else "")
                for n, x in (("TDE", a), ("CTC-PD", b))
            )
        else:
            ratio = b / a if a else math.inf
            detail = f"CTC-PD / TDE = {ratio:.3g}x"
        if better is None:
            lines.append(f"{name}: tie ({detail})")
            continue
        (wins if better else losses).append(name)
        lines.append(f"{name}: TDE {'better' if better else 'worse'} ({detail})")
    total = len(wins) + len(losses)
    if losses:
        lines.append(
            f"TDE is better on {len(wins)} of {total} compared measures; "
            f"CTC-PD is better on: {', '.join(losses)}"
        )
    else:
        lines.append(f"TDE is better on all {total} compared measures")
    return lines


def markdown_table(header: list[str], rows: list[list[str]], notes: Sequence[str] = ()) -> str:
    """A markdown table of ``header`` and ``rows`` (cells as text), then ``notes`` as a list."""
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    text = "\n".join(md) + "\n"
    return text + "\n" + "\n".join(f"- {n}" for n in notes) + "\n" if notes else text


def write_table(out: Path, header: list[str], rows: list[list[str]], notes: list[str]) -> str:
    """Write ``table3.md`` and ``table3.csv``; return the markdown text."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table3.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    text = markdown_table(header, rows, notes)
    (out / "table3.md").write_text("TABLE III — performance comparison (paper vs. ours)\n\n" + text)
    return text


def _every(n: int, max_points: int = 6000) -> slice:
    """A slice keeping at most ``max_points`` samples (the figures need no more)."""
    return slice(None, None, max(1, n // max_points))


class LineStyle(TypedDict):
    """The keyword arguments of ``Axes.plot`` that draw one controller's line."""

    color: str
    lw: float
    ls: str | tuple[int, tuple[int, ...]]
    zorder: int


STYLES: dict[str, LineStyle] = {
    "tde": LineStyle(color="tab:blue", lw=2.2, ls="-", zorder=4),
    "ctc_pd": LineStyle(color="tab:red", lw=1.2, ls="--", zorder=3),
}


#: The colour cycle of the other laws: matplotlib's, without the paper's two (tab:blue is C0,
#: tab:red C3), so no law is drawn in TDE's or CTC-PD's colour.
OTHER_COLORS = ("C1", "C2", "C4", "C5", "C6", "C7", "C8", "C9")
#: Their dash patterns, one per pass through the colours (a ninth law gets a new pattern).
OTHER_DASHES = ("-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 2)))


def style_of(name: str) -> LineStyle:
    """The line style of a controller: the paper's two fixed, every other law (plug-ins too)
    a colour of :data:`OTHER_COLORS` and a dash of :data:`OTHER_DASHES` by its place in the
    registry, never the paper's two's."""
    if name in STYLES:
        return LineStyle(**STYLES[name])
    others = [n for n in controllers.names() if n not in STYLES]
    k = others.index(name) if name in others else 0
    n = len(OTHER_COLORS)
    return LineStyle(
        color=OTHER_COLORS[k % n], lw=1.4, ls=OTHER_DASHES[(k // n) % len(OTHER_DASHES)], zorder=2
    )


def trajectory_figure(results: dict, title_suffix: str = "") -> Figure:
    """Fig. 2: the head paths in 3-D, with start points, and a top view to separate them."""
    fig = Figure(figsize=(11, 5.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    any_res = next(iter(results.values()))
    ref = any_res.base_pose_ref()[_every(len(any_res))]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="k", lw=1.0, ls=":", label="reference")
    top.plot(ref[:, 0], ref[:, 1], color="k", lw=1.0, ls=":", label="reference")
    for name, res in results.items():
        pose = res.base_pose()[_every(len(res))]
        style, label = style_of(name), controllers.label(name)
        ax.plot(pose[:, 0], pose[:, 1], pose[:, 2], label=label, **style)
        top.plot(pose[:, 0], pose[:, 1], label=label, **style)
        p0 = pose[0]
        ax.scatter(p0[0], p0[1], p0[2], color=style["color"], marker="o", s=40, zorder=5)
        top.scatter(p0[0], p0[1], color=style["color"], marker="o", s=40, zorder=5)
    r0 = ref[0]
    ax.scatter(r0[0], r0[1], r0[2], color="k", marker="x", s=40)
    top.scatter(r0[0], r0[1], color="k", marker="x", s=40, label="start (reference)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("3-D head path (dots: start)")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.set_title("top view")
    top.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    fig.suptitle("Fig. 2 — 3-D trajectory tracking" + title_suffix)
    fig.subplots_adjust(left=0.02, right=0.82, wspace=0.3)
    return fig


def error_figure(res, cols, title: str, unit: str, window: float) -> Figure:
    """Figs 3–6: head errors against time with the 2 % band and the residual window marked."""
    keep = _every(len(res))
    err_full = res.base_error()
    err, t = err_full[keep], res.t[keep]
    group = LINEAR if tuple(cols) == LINEAR else ANGULAR
    band = 0.02 * np.abs(err_full[0, list(group)]).max()
    band_all = 0.02 * np.abs(err_full[0, list(ALL)]).max()
    fig = Figure(figsize=(8.5, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j, c in enumerate(cols):
        label = rf"$\tilde q_{c + 1}$ ({PAPER_COORDINATES[c]})"
        ax1.plot(t, err[:, c], lw=1.2, label=label, color=f"C{j}")
        ax2.plot(t, np.abs(err[:, c]), lw=1.0, color=f"C{j}")
    t_end = float(res.t[-1])
    for a in (ax1, ax2):
        a.axvspan(t_end - window, t_end, color="0.85", zorder=0, label="residual window")
    ax2.axhline(band, color="k", ls="--", lw=0.9, label=f"2 % band of this group ({band:.3g})")
    ax2.axhline(
        band_all, color="0.4", ls=":", lw=0.9, label=f"2 % band, six coordinates ({band_all:.3g})"
    )
    ax1.set_ylabel(f"error {unit}")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax1.grid(alpha=0.3)
    ax2.set_yscale("log")
    ax2.set_ylabel(f"|error| {unit} (log)")
    ax2.set_xlabel("time [s]")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


#: (controller, head columns, file name, title, unit) of Figs 3–6.
ERROR_FIGURES = (
    ("tde", LINEAR, "fig3_tde_linear_error.png", "Fig. 3 — linear error, TDE", "[m]"),
    ("ctc_pd", LINEAR, "fig4_ctcpd_linear_error.png", "Fig. 4 — linear error, CTC-PD", "[m]"),
    ("tde", ANGULAR, "fig5_tde_angular_error.png", "Fig. 5 — angular error, TDE", "[rad]"),
    ("ctc_pd", ANGULAR, "fig6_ctcpd_angular_error.png", "Fig. 6 — angular error, CTC-PD", "[rad]"),
)


def error_figures(names) -> list[tuple[str, tuple, str, str, str]]:
    """(controller, head columns, file name, title, unit) of the error figures of ``names``:
    the paper's Figs 3–6 for TDE and CTC-PD, and the same pair for every other law."""
    out = [f for f in ERROR_FIGURES if f[0] in names]
    for name in names:
        if name in PAPER_CONTROLLERS:
            continue
        lab = controllers.label(name)
        out += [
            (name, LINEAR, f"fig_{name}_linear_error.png", f"Linear error, {lab}", "[m]"),
            (name, ANGULAR, f"fig_{name}_angular_error.png", f"Angular error, {lab}", "[rad]"),
        ]
    return out


def figures(out: Path, results: dict, title_suffix: str = "", window: float = 20.0) -> list[Path]:
    """Figures 2–6 from ``{controller: SimulationResult}`` (``"tde"``, ``"ctc_pd"``, others)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig = trajectory_figure(results, title_suffix)
    p = out / "fig2_trajectory_3d.png"
    fig.savefig(p, dpi=120, bbox_inches="tight")
    paths.append(p)
    for name, cols, fname, title, unit in error_figures(list(results)):
        fig = error_figure(results[name], cols, title + title_suffix, unit, window)
        p = out / fname
        fig.savefig(p, dpi=120, bbox_inches="tight")
        paths.append(p)
    return paths


# ---------------------------------------------------------------- the TDE family (compare.py)


def family_error_figure(results: dict, vehicle: str) -> Figure:
    """The head-error norms of every law on one log scale: linear [m] above, angular [rad]."""
    fig = Figure(figsize=(9, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for name, res in results.items():
        keep = _every(len(res))
        err = res.base_error()[keep]
        style, label = style_of(name), controllers.label(name)
        ax1.plot(res.t[keep], np.linalg.norm(err[:, list(LINEAR)], axis=1), label=label, **style)
        ax2.plot(res.t[keep], np.linalg.norm(err[:, list(ANGULAR)], axis=1), **style)
    for ax, unit in ((ax1, "[m]"), (ax2, "[rad]")):
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.set_ylabel(f"‖error‖ {unit}")
    ax2.set_xlabel("time [s]")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.suptitle(f"TDE family: head-error norms ({vehicle})")
    fig.tight_layout()
    return fig


#: The torque coordinate the chattering figure shows (the roll moment of the paper's head).
CHATTER_COORDINATE = "roll"


def family_torque_figure(results: dict, vehicle: str, span: float = 1.0) -> Figure:
    """The torque of :data:`CHATTER_COORDINATE` over the final ``span`` [s] of the scenario,
    one line per law (a law that diverged earlier has no final second and is named below)."""
    from ...model import coordinate_names

    fig = Figure(figsize=(9, 4.2))
    ax = fig.subplots()
    t_end = max(float(r.t[-1]) for r in results.values())
    missing = []
    for name, res in results.items():
        if res.t[-1] < t_end - span:
            missing.append(controllers.label(name))
            continue
        names = coordinate_names(res.model).v
        k = names.index(CHATTER_COORDINATE) if CHATTER_COORDINATE in names else 3
        keep = res.t >= t_end - span
        style: LineStyle = {**style_of(name), "lw": 0.9, "ls": "-"}
        ax.plot(res.t[keep], res.tau[keep, k], label=controllers.label(name), **style)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"τ ({CHATTER_COORDINATE}) [N·m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    title = f"TDE family: {CHATTER_COORDINATE} moment over the last {span:g} s ({vehicle})"
    if missing:
        title += f"\ndiverged earlier, not shown: {', '.join(missing)}"
    ax.set_title(title)
    fig.tight_layout()
    return fig


def family_residual_figure(summaries: dict[str, dict[str, dict]]) -> Figure:
    """Bars of the linear [m] and angular [rad] residual bounds of every law per vehicle
    (log scale; a diverged law has no bar and is marked)."""
    vehicles = list(summaries)
    names = list(next(iter(summaries.values())))
    fig = Figure(figsize=(10, 5.5))
    axes = fig.subplots(1, 2)
    width = 0.8 / max(1, len(vehicles))
    x = np.arange(len(names))
    for ax, key, unit in (
        (axes[0], "linear_residual_bound_m", "[m]"),
        (axes[1], "angular_residual_bound_rad", "[rad]"),
    ):
        for j, v in enumerate(vehicles):
            vals = [np.nan if summaries[v][n]["diverged"] else summaries[v][n][key] for n in names]
            ax.bar(x + (j - (len(vehicles) - 1) / 2) * width, vals, width, label=v)
            for i, n in enumerate(names):
                if summaries[v][n]["diverged"]:
                    ax.text(
                        x[i] + (j - (len(vehicles) - 1) / 2) * width,
                        0.02,
                        "div.",
                        ha="center",
                        rotation=90,
                        transform=ax.get_xaxis_transform(),
                    )
        ax.set_yscale("log")
        ax.set_xticks(x, [controllers.label(n) for n in names], rotation=40, ha="right")
        ax.set_ylabel(f"residual bound {unit}")
        ax.grid(alpha=0.3, which="both", axis="y")
    axes[1].legend()
    fig.suptitle("TDE family: residual bounds over the final window")
    fig.subplots_adjust(bottom=0.3, wspace=0.3)
    return fig
