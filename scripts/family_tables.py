"""The TDE-family tables of the README and docs/controllers.md, from the measured folders.

biofish compare --out results/compare                  # noise-free, both vehicles
biofish compare --out results/compare_noise --noise 1e-3
biofish sweep docs/family.toml --out results/family
python scripts/family_tables.py results/compare results/compare_noise results/family
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from biofish_pin.tasks.paper.compare import family_table
from biofish_pin.tasks.paper.report import markdown_table


def _fmt(x):
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.3g}"


def law_table(folder: Path) -> str:
    """The family table of a ``biofish compare`` folder (``compare.family_table``)."""
    doc = json.loads((folder / "summary.json").read_text())
    header, rows = family_table(doc["summaries"], list(doc["controllers"]))
    return markdown_table(header, rows).strip()


def sweep_table(folder: Path) -> str:
    t = pd.read_parquet(folder / "runs.parquet")
    t["held"] = ~t.diverged & ~t.tracking_failed
    cells = t.groupby(["nominal", "delay_steps", "controller"]).held.agg(["sum", "count"])
    laws = list(dict.fromkeys(t.controller))
    lines = ["| nominal | L | " + " | ".join(f"`{c}`" for c in laws) + " |"]
    lines.append("|" + "---|" * (len(laws) + 2))
    for (nom, L), group in cells.groupby(level=[0, 1]):
        row = [f"{group.loc[(nom, L, c), 'sum']}/{group.loc[(nom, L, c), 'count']}" for c in laws]
        lines.append(f"| {nom} | {L} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def sensing_table(folder: Path) -> str:
    """One row per suite, estimator and law: the residuals, chattering and peak base force at
    each delay L (a diverged run shows as "div.")."""
    t = pd.read_parquet(folder / "runs.parquet")
    t["estimator"] = t["estimator"].fillna("—")
    lines = [
        "| suite | estimator | law | L | lin. res. [m] | ang. res. [rad] | chatter [1/s] "
        "| peak base F [N] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    order = {"ideal": 0, "tactical": 1, "consumer": 2}
    t = t.sort_values(
        ["sensors", "estimator", "controller", "delay_steps"],
        key=lambda c: c.map(order) if c.name == "sensors" else c,
    )
    for _, r in t.iterrows():
        if r.diverged:
            cells = ["div.", "div.", "—", "—"]
        else:
            cells = [
                _fmt(r.linear_residual_bound_m),
                _fmt(r.angular_residual_bound_rad),
                _fmt(r.chattering),
                _fmt(r.peak_base_force),
            ]
        lines.append(
            f"| {r.sensors} | {r.estimator} | `{r.controller}` | {r.delay_steps} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1] == "--sensing":
        for f in sys.argv[2:]:
            print(f"### {f}\n\n{sensing_table(Path(f))}\n")
        sys.exit(0)
    *compares, sweep = (Path(a) for a in sys.argv[1:])
    for c in compares:
        print(f"### {c}\n\n{law_table(c)}\n")
    print(f"### {sweep}: runs that held (bounded and inside the tracking envelope) / runs\n")
    print(sweep_table(sweep))
