"""Table III and Figures 2–6 of the reproduction, from simulation results."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .metrics import better_time
from .model import PAPER_COORDINATES
from .scenario import PAPER_TABLE_III

ROWS = (
    ("convergence_time_s", "Convergence time (s), 2 % band, six head coordinates"),
    ("convergence_time_linear_s", "Convergence time (s), linear group"),
    ("convergence_time_angular_s", "Convergence time (s), angular group"),
    ("linear_residual_bound_m", "Linear residual bound (m), final window"),
    ("angular_residual_bound_rad", "Angular residual bound (rad), final window"),
    ("control_energy", "Control energy ∫τᵀτ dt"),
    ("lemma1_max", "max Lemma-1 margin ‖M⁻¹M̄ − I‖₂"),
    ("diverged", "Diverged"),
)


def _fmt(x) -> str:
    if x is None:
        return "not reached"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if x == 0 or 1e-2 <= abs(x) < 1e4:
            return f"{x:.3g}" if abs(x) < 100 else f"{x:.4g}"
        return f"{x:.3g}"
    return str(x)


def table3(
    summaries: dict[str, dict[str, dict]], headline: str
) -> tuple[list[str], list[list[str]]]:
    """Header and rows of Table III: the paper's numbers and ours side by side.

    Args:
        summaries: ``{vehicle: {"tde": metrics, "ctc_pd": metrics}}``.
        headline: the vehicle reported first.
    """
    vehicles = [headline] + [v for v in summaries if v != headline]
    header = ["Measure", "Paper TDE", "Paper CTC-PD"]
    for v in vehicles:
        header += [f"Ours TDE ({v})", f"Ours CTC-PD ({v})"]
    rows = []
    for key, label in ROWS:
        row = [label]
        for c in ("tde", "ctc_pd"):
            row.append(_fmt(PAPER_TABLE_III[c].get(key)) if key in PAPER_TABLE_III[c] else "–")
        for v in vehicles:
            for c in ("tde", "ctc_pd"):
                val = summaries[v].get(c, {}).get(key, "–")
                if key == "lemma1_max" and val is None:
                    val = "–"  # not a TDE run
                row.append(_fmt(val) if val != "–" else "–")
        rows.append(row)
    return header, rows


def verdict(summary: dict[str, dict]) -> list[str]:
    """One line per Table III measure: does TDE beat CTC-PD on this vehicle?"""
    tde, ctc = summary["tde"], summary["ctc_pd"]
    lines = []
    lines.append(
        "convergence time: TDE "
        + (
            "beats"
            if better_time(tde["convergence_time_s"], ctc["convergence_time_s"])
            else "does not beat"
        )
        + " CTC-PD"
    )
    for key, name in (
        ("linear_residual_bound_m", "linear"),
        ("angular_residual_bound_rad", "angular"),
    ):
        ratio = ctc[key] / tde[key] if tde[key] > 0 else float("inf")
        lines.append(f"{name} residual bound: CTC-PD / TDE = {ratio:.3g}x")
    return lines


def write_table(out: Path, header: list[str], rows: list[list[str]], notes: list[str]) -> str:
    """Write ``table3.md`` and ``table3.csv``; return the markdown text."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "table3.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    text = "\n".join(md) + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    (out / "table3.md").write_text("TABLE III — performance comparison (paper vs. ours)\n\n" + text)
    return text


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _every(n: int, max_points: int = 6000) -> slice:
    """A slice keeping at most ``max_points`` samples (the figures need no more)."""
    return slice(None, None, max(1, n // max_points))


def figures(out: Path, results: dict, title_suffix: str = "") -> list[Path]:
    """Figures 2–6 from ``{"tde": SimulationResult, "ctc_pd": SimulationResult}``."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    any_res = next(iter(results.values()))
    ref = any_res.head_pose_ref()[_every(len(any_res))]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.5, label="reference")
    styles = {"tde": ("tab:blue", "TDE"), "ctc_pd": ("tab:red", "CTC-PD")}
    for name, res in results.items():
        pose = res.head_pose()[_every(len(res))]
        color, label = styles[name]
        ax.plot(pose[:, 0], pose[:, 1], pose[:, 2], color=color, lw=1.2, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 2 — 3-D trajectory tracking" + title_suffix)
    ax.legend()
    p = out / "fig2_trajectory_3d.png"
    fig.savefig(p, dpi=120, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)
    specs = (
        ("tde", (0, 1, 2), "fig3_tde_linear_error.png", "Fig. 3 — linear error, TDE", "[m]"),
        (
            "ctc_pd",
            (0, 1, 2),
            "fig4_ctcpd_linear_error.png",
            "Fig. 4 — linear error, CTC-PD",
            "[m]",
        ),
        ("tde", (3, 4, 5), "fig5_tde_angular_error.png", "Fig. 5 — angular error, TDE", "[rad]"),
        (
            "ctc_pd",
            (3, 4, 5),
            "fig6_ctcpd_angular_error.png",
            "Fig. 6 — angular error, CTC-PD",
            "[rad]",
        ),
    )
    for name, cols, fname, title, unit in specs:
        if name not in results:
            continue
        res = results[name]
        keep = _every(len(res))
        err, t = res.head_error()[keep], res.t[keep]
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for j, c in enumerate(cols):
            label = rf"$\tilde q_{c + 1}$ ({PAPER_COORDINATES[c]})"
            ax1.plot(t, err[:, c], lw=1.2, label=label, color=f"C{j}")
            ax2.plot(t, np.abs(err[:, c]), lw=1.0, color=f"C{j}")
        ax1.set_ylabel(f"error {unit}")
        ax1.legend(loc="upper right")
        ax1.grid(alpha=0.3)
        ax2.set_yscale("log")
        ax2.set_ylabel(f"|error| {unit} (log)")
        ax2.set_xlabel("time [s]")
        ax2.grid(alpha=0.3, which="both")
        fig.suptitle(title + title_suffix)
        p = out / fname
        fig.savefig(p, dpi=120, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths
