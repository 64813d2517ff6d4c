"""One task of a sweep: a chunk of runs → one result row per run.

This is what a Dask worker executes.  It depends only on the library below it (scenario,
nominal families, controllers, the compiled batch) and returns plain rows, so the same
function runs in-process, on a :class:`~dask.distributed.LocalCluster` or on a remote
cluster.  Built scenarios and nominal models are cached per worker process.
"""

from __future__ import annotations

import functools
import math
import time
from typing import Any

import numpy as np

from .. import compiled, controllers, metrics
from ..exceptions import BackendError, InvalidParameterError, SimulationDiverged
from ..hydro import PaperDisturbance, UniformCurrent, default_water, load_hydro_params
from ..model import head_configuration
from ..plant import Plant
from ..result import SimulationResult
from ..scenario import TABLE_I_Q0, PaperScenario, ScenarioSetup, build
from ..simulation import Simulator
from .spec import AXES, CONTROLLER_AXES, POSE_NAMES, scenario_of

#: The keys of a run that are not axes.
_RUN_KEYS = ("run", "sample", *(f"dq0_{n}" for n in POSE_NAMES))

#: The metric columns of a row (names as in ``biofish reproduce --json``), then the
#: Lemma-1 statistics over the logged steps.
METRICS = (
    "diverged",
    "divergence_time_s",
    "divergence_reason",
    "convergence_time_s",
    "converged",
    "linear_residual_bound_m",
    "angular_residual_bound_rad",
    "rms_error",
    "control_energy",
    "peak_head_force",
    "peak_head_moment",
    "peak_joint_torque",
    "lemma1_max",
    "lemma1_mean",
    "lemma1_fraction_violated",
)


@functools.lru_cache(maxsize=64)
def _setup(scenario: PaperScenario) -> ScenarioSetup:
    return build(scenario)


def _controller(scenario: PaperScenario, run: dict, seed: int) -> Any:
    """The run's law from the registry, on the setup of the run's nominal family, with the
    run's values of the controller axes the law has (the others are None for it)."""
    setup = _setup(scenario.replace(nominal=run["nominal"]))
    entry = controllers.get(run["controller"])
    own = {p.name for p in entry.params}
    # the controller axes and the law's own swept parameters (the other keys of a run are
    # its scenario axes, sample and pose)
    params = {
        a: run[a]
        for a in own
        if run.get(a) is not None and (a in CONTROLLER_AXES or a not in (*AXES, *_RUN_KEYS))
    }
    if "seed" in own:
        params["seed"] = seed
    return controllers.build(entry.name, setup, **params)


def initial_state(setup: ScenarioSetup, run: dict) -> tuple[np.ndarray, np.ndarray]:
    """The run's perturbed Table I state ``(q0, v0)``."""
    dq = np.array([run[f"dq0_{n}"] for n in POSE_NAMES])
    q0 = head_configuration(setup.robot.model, np.asarray(TABLE_I_Q0) + dq)
    return q0, setup.v0.copy()


def run_seed(seed: int, run: dict) -> int:
    """The noise seed of a run: the spec's seed and the run number, hashed together."""
    return int(np.random.SeedSequence([seed, run["run"]]).generate_state(1)[0])


def _python_plant(setup: ScenarioSetup, run: dict) -> Plant:
    s = run["disturbance_scale"]
    params = load_hydro_params(length=setup.scenario.length)
    dist = PaperDisturbance(
        state=setup.scenario.disturbance_state, linear=0.3 * s, coulomb=0.3 * s, amplitude=0.3 * s
    )
    return Plant(
        setup.robot,
        default_water(params, disturbance=dist),
        current=UniformCurrent((run["current_speed"], 0.0, 0.0)),
    )


def row(result: Any, diverged: bool, time_s: float, reason: str, limits: np.ndarray) -> dict:
    """The metric columns of one finished or diverged run."""
    out: dict[str, Any] = dict.fromkeys(METRICS)
    out.update(diverged=diverged, divergence_time_s=time_s if diverged else math.nan)
    out["divergence_reason"] = reason
    if len(result.t) >= 2:
        try:
            m = metrics.summarize(result, diverged=diverged, limits=limits)
        except InvalidParameterError:  # a run too short for the metrics keeps NaN
            m = {}
        for k in METRICS:
            if k in m:
                out[k] = m[k]
    lem = result.lemma1[np.isfinite(result.lemma1)]
    if lem.size:
        out["lemma1_max"] = float(lem.max())
        out["lemma1_mean"] = float(lem.mean())
        out["lemma1_fraction_violated"] = float(np.mean(lem >= 1.0))
    out["converged"] = bool(out["converged"]) if out["converged"] is not None else False
    for k in METRICS:
        if out[k] is None and k not in ("rms_error", "divergence_reason"):
            out[k] = math.nan
    if out["rms_error"] is None:
        out["rms_error"] = [math.nan] * result.v.shape[1]
    return out


def run_chunk(settings: dict, runs: list[dict]) -> list[dict]:
    """Run a chunk of runs sharing one actuator setting; one row per run.

    Args:
        settings: the spec's ``[sweep]`` settings (:attr:`SweepSpec.settings`).
        runs: rows of :meth:`SweepSpec.runs` (same ``saturation``).
    """
    t_start = time.perf_counter()
    scenario = scenario_of(settings, runs[0]["saturation"])
    setup = _setup(scenario)
    duration = settings["duration"]
    options = dict(log_every=settings["log_every"], lemma1_every=settings["lemma1_every"])
    limits = setup.actuator.limits
    ctrls = [_controller(scenario, r, run_seed(settings["seed"], r)) for r in runs]
    states = [initial_state(setup, r) for r in runs]
    backend = settings["backend"]
    rows: list[dict] = []
    outcomes: list[tuple[Any, bool, float, str]] = []
    use_compiled = backend == "compiled" or (backend == "auto" and compiled.available())
    if use_compiled:
        sim = setup.simulator("tde", backend="compiled", **options)
        members = [
            compiled.BatchMember(
                q0,
                v0,
                controller=c,
                current=(r["current_speed"], 0.0, 0.0) if r["current_speed"] else None,
                disturbance_scale=r["disturbance_scale"],
            )
            for r, c, (q0, v0) in zip(runs, ctrls, states, strict=True)
        ]
        try:
            res = compiled.simulate_batch(sim, members, duration, threads=1)
        except BackendError:
            if backend == "compiled":
                raise
            use_compiled = False
        else:
            assert isinstance(res, SimulationResult)  # no reduce: the runs themselves
            for member in res.members():
                st = member.status
                outcomes.append((member, st.diverged, float(st.time), st.reason))
    if not use_compiled:
        for r, c, (q0, v0) in zip(runs, ctrls, states, strict=True):
            sim = Simulator(
                _python_plant(setup, r),
                c,
                setup.reference,
                dt_control=scenario.dt_control,
                dt_plant=scenario.dt_plant,
                integrator=scenario.integrator,
                actuator=setup.actuator,
                # a law with no compiled form still runs over the compiled plant
                backend="python" if backend == "python" else "auto",
                **options,
            )
            try:
                outcomes.append((sim.run(q0, v0, duration, progress=False), False, math.nan, ""))
            except SimulationDiverged as err:
                outcomes.append((err.result, True, err.time, err.reason))
    wall = (time.perf_counter() - t_start) / len(runs)
    for r, (result, dv, t_div, reason) in zip(runs, outcomes, strict=True):
        rows.append(dict(r, **row(result, dv, t_div, reason, limits), wall_s=wall))
    return rows
