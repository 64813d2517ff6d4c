"""The paper reproduction: run the scenario, write Table III, Figures 2–6 and the ``.npz`` files."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from . import metrics, report
from .exceptions import InvalidParameterError
from .scenario import CONTROLLERS, PaperScenario, RunOutcome, run_many

FILE_NAMES = {"tde": "tde.npz", "ctc_pd": "ctc_pd.npz"}


def _save_npz(out: Path, outcome: RunOutcome) -> Path:
    res = outcome.result
    extra = {"error_paper": res.head_error(), "q_ref_paper": res.head_pose_ref()}
    path = out / FILE_NAMES[outcome.controller]
    np.savez(
        path,
        t=res.t,
        q=res.q,
        v=res.v,
        tau=res.tau,
        q_ref=res.q_ref,
        error=extra["error_paper"],
        error_tangent=res.error,
        lemma1=res.lemma1,
        q_paper=res.head_pose(),
        q_ref_paper=extra["q_ref_paper"],
        diverged=np.array(outcome.diverged),
    )
    return path


def reproduce(
    out: str | Path = "results",
    scenario: PaperScenario | None = None,
    controllers: tuple[str, ...] = CONTROLLERS,
    compare_vehicle: str | None = "fish",
    workers: int = 2,
    log=None,
) -> dict:
    """Run the reproduction and write every artefact into ``out``.

    Args:
        out: output directory.
        scenario: the headline scenario (default :class:`PaperScenario`).
        controllers: subset of ``("tde", "ctc_pd")``.
        compare_vehicle: a second vehicle reported as extra Table III columns
            (``"fish"`` by default; None to skip).
        workers: parallel processes.
        log: a callable for progress lines (stderr when omitted).

    Returns:
        ``{"tde": metrics, "ctc_pd": metrics, "scenario": ..., "secondary": {...}}``.
    """
    scenario = scenario or PaperScenario()
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    for c in controllers:
        if c not in CONTROLLERS:
            raise InvalidParameterError("controller", c, f"one of {CONTROLLERS}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = {scenario.vehicle: scenario}
    if compare_vehicle and compare_vehicle != scenario.vehicle:
        scenarios[compare_vehicle] = scenario.replace(vehicle=compare_vehicle)
    jobs = [(s, c) for s in scenarios.values() for c in controllers]
    # longest first (TDE logs Lemma 1; a diverging run is short), so two workers share evenly
    jobs.sort(key=lambda j: (j[1] != "tde", j[0].vehicle != scenario.vehicle))
    log(f"biofish reproduce: {len(jobs)} runs of {scenario.duration:g} s on {workers} workers ...")
    outcomes = run_many(jobs, workers=workers)
    summaries: dict[str, dict] = {v: {} for v in scenarios}
    by_vehicle: dict[str, dict] = {v: {} for v in scenarios}
    for (s, c), o in zip(jobs, outcomes, strict=True):
        summaries[s.vehicle][c] = metrics.summarize(o.result, window=s.window, diverged=o.diverged)
        if o.diverged:
            summaries[s.vehicle][c]["divergence"] = o.divergence
            log(f"  {s.vehicle} {c}: DIVERGED ({o.divergence})")
        by_vehicle[s.vehicle][c] = o
    headline = by_vehicle[scenario.vehicle]
    for o in headline.values():
        _save_npz(out, o)
    report.figures(out, {c: o.result for c, o in headline.items()}, f" ({scenario.vehicle})")
    notes = [
        f"scenario v{scenario.version}: {scenario.vehicle} vehicle ({scenario.length} m), root "
        f"{scenario.root}, tail {scenario.tail}, nominal scale {scenario.nominal_scale}, "
        f"{scenario.duration:g} s, γ = Δt = {scenario.dt_control * 1e3:g} ms, {scenario.integrator}, "
        f"residual bounds over the last {scenario.window:g} s",
        "the plant is ours (shared/PHYSICS.md, geometrically scaled), not the paper's ref. [27]",
    ]
    if set(controllers) == set(CONTROLLERS):
        for v in scenarios:
            if not any(summaries[v][c]["diverged"] for c in CONTROLLERS):
                notes += [f"{v}: {line}" for line in report.verdict(summaries[v])]
            else:
                notes.append(
                    f"{v}: CTC-PD diverged (its 80 % nominal PD stiffness is below the paper "
                    "disturbance's 0.3 N·m/rad anti-stiffness on this small vehicle); the numbers "
                    "shown are over the samples before divergence"
                )
    header, rows = report.table3(summaries, scenario.vehicle)
    text = report.write_table(out, header, rows, notes)
    result = dict(summaries[scenario.vehicle])
    result["scenario"] = scenario.as_dict()
    result["secondary"] = {v: summaries[v] for v in scenarios if v != scenario.vehicle}
    (out / "summary.json").write_text(json.dumps(result, indent=2))
    result["table_markdown"] = text
    return result
