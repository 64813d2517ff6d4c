"""The paper reproduction: run the scenario, write Table III, Figures 2–6 and the ``.npz`` files.

The output folder is written all-or-nothing: every file goes into a staging
folder beside the target, and the staging folder replaces the target only once
everything is written.  An interrupted or failed run leaves the previous
results untouched, and a partial rerun (``--controller tde``) replaces the whole
folder, so no file of an older run is left looking current.  Each results
folder carries ``manifest.json`` (scenario, version, commit, files and their
SHA-256), and only a folder holding such a manifest (or an empty one) is ever
replaced.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ... import metrics
from ...control import registry
from ...exceptions import InvalidParameterError
from ...model import PAPER_COORDINATES, coordinate_names
from ...results_folder import check_output_dir, input_record, json_safe, staged_folder
from . import report
from .scenario import (
    PAPER_CONTROLLERS,
    PaperScenario,
    RunOutcome,
    check_log_size,
    run_many,
    scenario_files,
)


def npz_name(controller: str) -> str:
    """The run file of a controller in a results folder (``tde.npz``, ``ctc_pd.npz``, ...)."""
    return f"{controller}.npz"


def save_npz(out: Path, outcome: RunOutcome, scenario: PaperScenario) -> Path:
    """The run file: the logged arrays in model order, the head pose and error in paper
    order; ``q_names``, ``v_names`` and ``pose_names`` name the columns and ``columns`` maps
    every array to its names (JSON)."""
    res = outcome.result
    path = out / npz_name(outcome.controller)
    names = coordinate_names(res.model)
    pose = list(PAPER_COORDINATES)
    columns = {
        "q": names.q,
        "q_ref": names.q,
        "v": names.v,
        "tau": names.v,
        "tau_cmd": names.v,
        "error_tangent": names.v,
        "error": pose,
        "q_paper": pose,
        "q_ref_paper": pose,
    }
    np.savez(
        path,
        t=res.t,
        q=res.q,
        v=res.v,
        tau=res.tau,
        tau_cmd=res.tau_cmd,
        q_ref=res.q_ref,
        error=res.base_error(),
        error_tangent=res.error,
        lemma1=res.lemma1,
        q_paper=res.base_pose(),
        q_ref_paper=res.base_pose_ref(),
        diverged=np.array(outcome.diverged),
        vehicle=np.array(scenario.vehicle),
        root=np.array(scenario.root),
        controller=np.array(outcome.controller),
        q_names=np.array(names.q),
        v_names=np.array(names.v),
        pose_names=np.array(pose),
        columns=np.array(json.dumps({k: list(v) for k, v in columns.items()})),
    )
    return path


def _notes(
    scenario: PaperScenario,
    summaries: dict,
    actuator: str,
    controllers: Sequence[str],
    backends: Sequence[str],
) -> list[str]:
    s = scenario
    notes = [
        f"scenario v{s.version}: {s.vehicle} vehicle ({s.length} m), root {s.root}, tail "
        f"{s.tail}, nominal {s.nominal}, {s.duration:g} s, γ = Δt = "
        f"{s.dt_control * 1e3:g} ms, plant {s.integrator} with {s.plant_substeps} sub-step(s) "
        f"of {s.dt_plant * 1e3:g} ms, residual bounds and the 2 % band checked over the "
        f"last {s.window:g} s",
        f"actuators: {actuator}",
        f"backend: {', '.join(backends)}",
        "the plant is ours (docs/physics.md, geometrically scaled), not the paper's ref. [27]",
    ]
    if any(s.current):
        notes.append(
            f"current {list(s.current)} m/s on the true plant; the nominal model sees still water"
        )
    for v, by_ctrl in summaries.items():
        lines = report.verdict(by_ctrl)
        notes += [f"{v}: {line}" for line in lines]
        missing = [registry.label(c) for c in PAPER_CONTROLLERS if c not in controllers]
        if missing:
            notes.append(f"{v}: not run: {', '.join(missing)}")
    return notes


def reproduce(
    out: str | Path = "results",
    scenario: PaperScenario | None = None,
    controllers: tuple[str, ...] = PAPER_CONTROLLERS,
    compare_vehicle: str | None = "fish",
    workers: int = 2,
    log: Callable[[str], object] | None = None,
    log_every: int = 1,
    backend: str = "auto",
    params: dict[str, dict[str, Any]] | None = None,
) -> dict:
    """Run the reproduction and write every artefact into ``out``, all or nothing.

    Args:
        out: output directory (missing, empty, or an earlier results folder).
        scenario: the headline scenario (default :class:`PaperScenario`).
        controllers: registered controller names (default: the paper's two, TDE and CTC-PD);
            each gets its own Table III column, figures and ``.npz``.
        compare_vehicle: a second vehicle reported as extra Table III columns
            (``"fish"`` by default; None to skip).
        workers: parallel processes (an integer >= 1).
        log: a callable for progress lines (stderr when omitted).
        log_every: keep every ``log_every``-th control step in the runs (long runs).
        backend: ``"auto"`` (compiled when built), ``"compiled"`` or ``"python"``.
        params: each law's registered parameters, ``{law: {name: value}}`` (checked by its
            declaration; recorded in each law's metrics as ``params``).

    Returns:
        ``{controller: metrics, ..., "scenario": ..., "secondary": {...}}``.

    Raises:
        InvalidParameterError: a bad controller, worker count or output folder,
            before anything is simulated.
    """
    from .scenario import build, check_vehicle

    scenario = scenario or PaperScenario()
    if not isinstance(scenario, PaperScenario):
        raise InvalidParameterError("scenario", type(scenario).__name__, "a PaperScenario")
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if isinstance(controllers, str) or not controllers:
        raise InvalidParameterError(
            "controllers", controllers, f"a non-empty sequence of {registry.names()}"
        )
    controllers = tuple(dict.fromkeys(registry.get(c).name for c in controllers))
    reserved = {"scenario", "secondary", "notes", "table_markdown"}
    if reserved & set(controllers):
        raise InvalidParameterError("controller", sorted(reserved & set(controllers)), "a law")
    if compare_vehicle is not None:
        try:
            compare_vehicle = check_vehicle(compare_vehicle)
        except InvalidParameterError:
            raise InvalidParameterError(
                "compare_vehicle", compare_vehicle, "None, a registered vehicle or a path"
            ) from None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidParameterError("workers", workers, "an integer >= 1")
    out = check_output_dir(out, "reproduce")
    scenarios = {scenario.vehicle: scenario}
    if compare_vehicle and compare_vehicle != scenario.vehicle:
        scenarios[compare_vehicle] = scenario.replace(vehicle=compare_vehicle)
    params = registry.check_law_params(params, controllers)
    jobs = [(s, c, params.get(c, {})) for s in scenarios.values() for c in controllers]
    # longest first (TDE logs Lemma 1; a diverging run is short), so two workers share evenly
    jobs.sort(key=lambda j: (j[1] != "tde", j[0].vehicle != scenario.vehicle))
    for s, c, _ in jobs:
        check_log_size(s, c, log_every)
    log(f"biofish reproduce: {len(jobs)} runs of {scenario.duration:g} s on {workers} workers ...")
    from ...sim.backends.compiled import check_backend

    check_backend(backend)
    outcomes = run_many(jobs, workers=workers, log_every=log_every, backend=backend, log=log)
    backends = sorted({o.result.info.get("backend", "python") for o in outcomes})
    actuators = {v: build(s).actuator for v, s in scenarios.items()}
    summaries: dict[str, dict] = {v: {} for v in scenarios}
    by_vehicle: dict[str, dict] = {v: {} for v in scenarios}
    for (s, c, law_params), o in zip(jobs, outcomes, strict=True):
        summary = metrics.summarize(
            o.result, window=s.window, diverged=o.diverged, limits=actuators[s.vehicle].limits
        )
        summary["params"] = dict(law_params)
        if o.diverged:
            summary["divergence"] = o.divergence
            log(f"  {s.vehicle} {c}: DIVERGED ({o.divergence})")
        summaries[s.vehicle][c] = summary
        by_vehicle[s.vehicle][c] = o
    headline = by_vehicle[scenario.vehicle]
    notes = _notes(
        scenario, summaries, actuators[scenario.vehicle].describe(), controllers, backends
    )
    header, rows = report.table3(summaries, scenario.vehicle)
    result = {c: summaries[scenario.vehicle][c] for c in controllers}
    result["scenario"] = scenario.as_dict()
    result["secondary"] = {v: summaries[v] for v in scenarios if v != scenario.vehicle}
    result["notes"] = notes

    manifest = {
        "scenario_version": scenario.version,
        "scenario": scenario.as_dict(),
        "controllers": list(controllers),
        "params": params,
        "compare_vehicle": compare_vehicle,
        "backend": backends,
        "inputs": input_record(f for s in scenarios.values() for f in scenario_files(s)),
    }
    with staged_folder(out, "reproduce", **manifest) as staging:
        for c in controllers:
            save_npz(staging, headline[c], scenario)
        report.figures(
            staging,
            {c: headline[c].result for c in controllers},
            f" ({scenario.vehicle})",
            window=scenario.window,
        )
        text = report.write_table(staging, header, rows, notes)
        (staging / "summary.json").write_text(json.dumps(json_safe(result), indent=2))
    result["table_markdown"] = text
    return result
