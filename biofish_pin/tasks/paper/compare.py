"""The TDE family side by side: every law on one scenario, into one results folder.

``compare(out, controllers="all", vehicle="both")`` runs each registered law (the paper's TDE,
its published variants, CTC-PD, PD, and any plug-in) on the paper's lemniscate scenario of
each vehicle, with the same nominal model, duration and measurement noise, and writes, all or
nothing like :func:`~biofish_pin.tasks.paper.reproduce.reproduce`:

* ``family.md``: one row per law and vehicle: residuals, convergence, energy, chattering,
  peak torques, Lemma-1 margin, divergence;
* ``fig_family_errors_<vehicle>.png``: the head-error norms of all laws on one log scale;
* ``fig_family_torque_<vehicle>.png``: one torque coordinate over the final second
  (chattering shows there);
* ``fig_family_residuals.png``: the residual bounds as bars;
* ``<vehicle>/<law>.npz`` (the runs), ``summary.json`` and ``manifest.json``.

Measurement noise (``noise=(sigma_v, sigma_q)``) reaches the laws that have a noise
parameter (the TDE family); the others read the exact state, and the notes say so.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ... import metrics
from ..._validation import check_positive
from ...actuators import ThrustActuator
from ...control import registry
from ...exceptions import InvalidParameterError
from ...results_folder import check_output_dir, input_record, json_safe, staged_folder
from . import report
from .reproduce import save_npz
from .scenario import (
    PaperScenario,
    build,
    check_vehicle,
    run_many,
    scenario_files,
    vehicle_label,
    vehicle_settings,
)

#: ``--vehicle`` choices: the vehicles each runs.
VEHICLE_CHOICES = {"paper": ("paper-scale",), "fish": ("fish",), "both": ("paper-scale", "fish")}

#: The metrics of a law in the family table and ``--json`` (keys of :func:`metrics.summarize`).
FAMILY_METRICS = (
    "linear_residual_bound_m",
    "angular_residual_bound_rad",
    "convergence_time_s",
    "control_energy",
    "chattering",
    "peak_base_force",
    "peak_base_moment",
    "peak_joint_torque",
    "lemma1_max",
    "diverged",
    "tracking_failed",
)


def resolve_controllers(names: str | Sequence[str]) -> tuple[str, ...]:
    """``"all"`` (every registered law, plug-ins included), a comma list or a sequence of
    registered names, as canonical names without repeats."""
    if isinstance(names, str):
        names = registry.names() if names == "all" else [n for n in names.split(",") if n]
    if not names:
        raise InvalidParameterError("controllers", names, f"'all' or names of {registry.names()}")
    return tuple(dict.fromkeys(registry.get(n).name for n in names))


def noise_params(name: str, noise: tuple[float, float]) -> dict[str, float]:
    """The measurement-noise parameters of law ``name`` (empty for a law without them)."""
    have = {p.name for p in registry.get(name).params}
    out = {}
    if noise[0] > 0.0 and "noise_v" in have:
        out["noise_v"] = noise[0]
    if noise[1] > 0.0 and "noise_q" in have:
        out["noise_q"] = noise[1]
    return out


def compare(
    out: str | Path = "results/compare",
    controllers: str | Sequence[str] = "all",
    vehicle: str = "both",
    *,
    duration: float | None = None,
    nominal: str | None = None,
    noise: tuple[float, float] = (0.0, 0.0),
    workers: int = 2,
    backend: str = "auto",
    sensors: str = "ideal",
    estimator: str | None = None,
    log: Callable[[str], object] | None = None,
    params: dict[str, dict[str, Any]] | None = None,
) -> dict:
    """Run every law of ``controllers`` on each vehicle and write the comparison folder.

    Args:
        out: output directory (missing, empty, or an earlier compare folder).
        controllers: ``"all"`` or registered names.
        vehicle: ``"paper"`` (1.6 m), ``"fish"`` (0.5 m), ``"both"``, or one vehicle: a
            registered name or a description's path (its folder and figures are named by
            :func:`~biofish_pin.tasks.paper.scenario.vehicle_label`).
        duration: simulated time [s] (default: the paper scenario's).
        nominal: nominal family (default: the scenario's ``uniform:0.8``).
        noise: ``(sigma_v [m/s, rad/s], sigma_q [m, rad])`` of the measurement noise.
        workers: parallel processes.
        backend: ``"auto"``, ``"compiled"`` or ``"python"``.
        sensors, estimator: what every law reads (:class:`~biofish_pin.tasks.paper.scenario.PaperScenario`).
        params: each law's registered parameters, ``{law: {name: value}}`` (checked by its
            declaration, recorded in its summary as ``params``).
        log: a callable for progress lines (stderr when omitted).

    Returns:
        a dict with ``vehicle`` (the headline vehicle, or ``"both"``), ``controllers`` (law
        name to its metrics on the headline vehicle), ``secondary`` (the other vehicle's
        ``controllers``), ``notes`` and ``table_markdown``.

    Raises:
        InvalidParameterError: a bad law, vehicle, duration, nominal, noise or folder, before
            anything is simulated.
    """
    names = resolve_controllers(controllers)
    if vehicle in VEHICLE_CHOICES:
        chosen = VEHICLE_CHOICES[vehicle]
    else:
        try:
            chosen = (check_vehicle(vehicle),)
        except InvalidParameterError:
            raise InvalidParameterError(
                "vehicle",
                vehicle,
                f"one of {sorted(VEHICLE_CHOICES)}, a registered vehicle or a .urdf/.sdf path",
            ) from None
    if not isinstance(noise, (tuple, list)) or len(noise) != 2:
        raise InvalidParameterError("noise", noise, "(sigma_v, sigma_q)")
    sv = check_positive("noise sigma_v", noise[0], allow_zero=True)
    sq = check_positive("noise sigma_q", noise[1], allow_zero=True)
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    base: dict[str, Any] = {"sensors": sensors, "estimator": estimator}
    if duration is not None:
        base["duration"] = check_positive("duration", duration)
    if nominal is not None:
        base["nominal"] = nominal
    scenarios = {
        vehicle_label(v): PaperScenario(vehicle=v, **{**vehicle_settings(v), **base})
        for v in chosen
    }
    out = check_output_dir(out, "compare")
    own = registry.check_law_params(params, names)
    jobs = [
        (s, n, {**noise_params(n, (sv, sq)), **own.get(n, {})})
        for s in scenarios.values()
        for n in names
    ]
    first = next(iter(scenarios.values()))
    log(f"biofish compare: {len(jobs)} runs of {first.duration:g} s on {workers} workers ...")
    from ...sim.backends.compiled import check_backend

    check_backend(backend)
    outcomes = run_many(jobs, workers=workers, backend=backend, log=log)
    summaries: dict[str, dict[str, dict]] = {v: {} for v in scenarios}
    results: dict[str, dict] = {v: {} for v in scenarios}
    for (s, n, law_params), o in zip(jobs, outcomes, strict=True):
        act = build(s).actuator
        summary = metrics.summarize(
            o.result, window=s.window, diverged=o.diverged, limits=act.limits
        )
        summary["params"] = dict(law_params)
        if isinstance(act, ThrustActuator):  # what the thrusters did, replayed from the commands
            use = act.usage(o.result.tau_cmd, s.dt_control, s.plant_substeps)
            summary["thrust_saturation_s"] = use["saturated_s"]
            summary["peak_thrust_n"] = use["peak_output"]
        if o.diverged:
            summary["divergence"] = o.divergence
            log(f"  {s.vehicle} {n}: DIVERGED ({o.divergence})")
        summaries[vehicle_label(s.vehicle)][n] = summary
        results[vehicle_label(s.vehicle)][n] = o
    exact = [n for n in names if (sv or sq) and not noise_params(n, (sv, sq))]
    notes = [
        f"scenario: the paper's lemniscate, {first.duration:g} s, nominal {first.nominal}, "
        f"measurement noise sigma_v = {sv:g} [m/s, rad/s], sigma_q = {sq:g} [m, rad]; "
        f"sensors {sensors}, estimator {'-' if sensors == 'ideal' else first.estimator}",
        "chattering [1/s]: max over coordinates of mean |dtau/dt| / mean |tau|, final window "
        "(metrics.chattering; a sinusoid of f Hz scores 2 pi f)",
    ]
    if exact:
        notes.append(f"{', '.join(exact)}: no noise parameter, they read the exact state")
    header, rows = family_table(summaries, names)
    text = report.markdown_table(header, rows, notes)
    headline = vehicle_label(first.vehicle)
    result: dict[str, Any] = {
        "vehicle": headline if len(scenarios) == 1 else vehicle,
        "controllers": {n: _pick(summaries[headline][n]) for n in names},
        "secondary": {
            v: {"controllers": {n: _pick(summaries[v][n]) for n in names}}
            for v in scenarios
            if v != headline
        },
        "units": {
            k: metrics.UNITS[k] for k in (*FAMILY_METRICS, *THRUST_METRICS) if k in metrics.UNITS
        },
        "notes": notes,
    }
    manifest = {
        "controllers": list(names),
        "vehicles": list(scenarios),
        "scenario": first.as_dict(),
        "noise": [sv, sq],
        "params": own,
        "inputs": input_record(f for s in scenarios.values() for f in scenario_files(s)),
    }
    with staged_folder(out, "compare", **manifest) as staging:
        for v, s in scenarios.items():
            (staging / v).mkdir()
            for n in names:
                save_npz(staging / v, results[v][n], s)
            runs = {n: results[v][n].result for n in names}
            report.family_error_figure(runs, v).savefig(
                staging / f"fig_family_errors_{v}.png", dpi=110, bbox_inches="tight"
            )
            report.family_torque_figure(runs, v).savefig(
                staging / f"fig_family_torque_{v}.png", dpi=110, bbox_inches="tight"
            )
        report.family_residual_figure(summaries).savefig(
            staging / "fig_family_residuals.png", dpi=110, bbox_inches="tight"
        )
        (staging / "family.md").write_text("The TDE family side by side\n\n" + text)
        full = dict(result, summaries=summaries)
        (staging / "summary.json").write_text(json.dumps(json_safe(full), indent=2))
    result["table_markdown"] = text
    return result


#: The keys a vehicle with thrusters adds to a law's metrics (``--json``).
THRUST_METRICS = ("thrust_saturation_s", "peak_thrust_n")


def _pick(summary: dict) -> dict:
    out = {k: summary.get(k) for k in FAMILY_METRICS}
    out.update({k: summary[k] for k in THRUST_METRICS if k in summary})
    out["params"] = summary.get("params", {})  # the law's parameters set for the run
    if "divergence" in summary:
        out["divergence"] = summary["divergence"]
    return out


def _fmt(x: Any) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


#: Columns of the family table: (metric key, header).
TABLE_COLUMNS = (
    ("linear_residual_bound_m", "linear residual [m]"),
    ("angular_residual_bound_rad", "angular residual [rad]"),
    ("convergence_time_s", "convergence [s]"),
    ("control_energy", "energy [N²·s]"),
    ("chattering", "chattering [1/s]"),
    ("peak_base_force", "peak head force [N]"),
    ("peak_joint_torque", "peak joint torque [N·m]"),
    ("lemma1_max", "Lemma 1 max"),
    ("diverged", "diverged"),
)


def family_table(
    summaries: dict[str, dict[str, dict]], names: Sequence[str]
) -> tuple[list[str], list[list[str]]]:
    """Header and rows (one per vehicle and law) of the family table."""
    header = ["vehicle", "law", *(h for _, h in TABLE_COLUMNS)]
    rows = []
    for v, by_law in summaries.items():
        for n in names:
            s = by_law[n]
            rows.append([v, registry.label(n), *(_fmt(s.get(k)) for k, _ in TABLE_COLUMNS)])
    return header, rows
