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

from .. import metrics
from ..control import registry as controllers
from ..exceptions import BackendError, InvalidParameterError, SimulationDiverged
from ..hydro import PaperDisturbance, UniformCurrent, default_water, load_hydro_params
from ..metrics import UNITS
from ..model import PAPER_COORDINATES, base_configuration
from ..plant import Plant
from ..result import SimulationResult
from ..sim.backends import compiled
from ..sim.simulator import Simulator
from ..tasks.paper.scenario import TABLE_I_Q0, PaperScenario, ScenarioSetup, build
from .spec import AXES, CONTROLLER_AXES, scenario_of

#: The keys of a run that are not axes.
_RUN_KEYS = ("run", "sample", *(f"dq0_{n}" for n in PAPER_COORDINATES))

#: The RMS base-error columns, one per paper coordinate (``rms_error_x`` … ``rms_error_yaw``).
RMS_COLUMNS = tuple(f"rms_error_{c}" for c in PAPER_COORDINATES)

#: The metric columns of a row (names as in ``biofish reproduce --json``), then the
#: Lemma-1 statistics over the logged steps.
METRICS = (
    "diverged",
    "divergence_time_s",
    "divergence_reason",
    "tracking_failed",
    "tracking_failure",
    "convergence_time_s",
    "converged",
    "linear_residual_bound_m",
    "angular_residual_bound_rad",
    *RMS_COLUMNS,
    "control_energy",
    "chattering",
    "peak_base_force",
    "peak_base_moment",
    "peak_joint_torque",
    "lemma1_max",
    "lemma1_mean",
    "lemma1_fraction_violated",
)


#: Every column of a sweep's run table: (unit, meaning).  Units are also in the Parquet
#: schema metadata (``biofish.units``); null is "does not apply" or "does not exist".
COLUMNS: dict[str, tuple[str, str]] = {
    "controller": ("", "registered control law"),
    "nominal": ("", "nominal family (biofish_pin.nominals), full precision"),
    "delay_steps": ("", "TDE delay L (γ = L·1 ms); null for laws without one"),
    "kp": ("1/s²", "K_P the law ran with (CTC-PD: K_p); null when not one number"),
    "kd": ("1/s", "K_D the law ran with (CTC-PD: K_v); null when not one number"),
    "noise_q": ("m, rad", "measurement noise std on q; null for laws without it"),
    "noise_v": ("m/s, rad/s", "measurement noise std on v; null for laws without it"),
    "filter_time_constant": ("s", "low-pass on the acceleration estimate; null without"),
    "disturbance_scale": ("", "factor on the paper disturbance"),
    "current_speed": ("m/s", "uniform current along world x"),
    "saturation": ("", "tail joints limited to their URDF efforts"),
    "vehicle": ("", "the vehicle: a registered name or a description's path"),
    "sensors": ("", "what the law read: ideal (exact state), a suite or a suite file"),
    "estimator": ("", "the estimator behind the sensors (biofish_pin.sensing.estimation)"),
    "sample": ("", "index of the initial pose (0..samples-1)"),
    **{
        f"dq0_{c}": (
            "m" if c in PAPER_COORDINATES[:3] else "rad",
            f"initial-pose offset of {c} from Table I",
        )
        for c in PAPER_COORDINATES
    },
    "run": ("", "run id, 0..N-1, each exactly once"),
    "diverged": ("", "the run stopped on numerical divergence"),
    "divergence_time_s": ("s", "time of the divergence; null when finished"),
    "divergence_reason": ("", "why it diverged; null when finished"),
    "tracking_failed": ("", "bounded but beyond the tracking envelope (metrics.TRACKING_ENVELOPE)"),
    "tracking_failure": ("", "which residual left the envelope; null when tracking held"),
    "convergence_time_s": (
        UNITS["convergence_time_s"],
        "2 % settling time of the six base coordinates; null: not reached",
    ),
    "converged": ("", "convergence_time_s exists"),
    "linear_residual_bound_m": (
        UNITS["linear_residual_bound_m"],
        "max |x, y, z error| over the final window",
    ),
    "angular_residual_bound_rad": (
        UNITS["angular_residual_bound_rad"],
        "max |roll, pitch, yaw error| over the final window",
    ),
    **{
        f"rms_error_{c}": (
            "m" if c in PAPER_COORDINATES[:3] else "rad",
            f"RMS of the {c} error over the run",
        )
        for c in PAPER_COORDINATES
    },
    "control_energy": (UNITS["control_energy"], "∫ τᵀτ dt over all coordinates (mixed units)"),
    "chattering": (
        UNITS["chattering"],
        "max over coordinates of mean|τ̇ᵢ| / mean|τᵢ|, final window (metrics.chattering)",
    ),
    "peak_base_force": (UNITS["peak_base_force"], "max |τ₁..₃|"),
    "peak_base_moment": (UNITS["peak_base_moment"], "max |τ₄..₆|"),
    "peak_joint_torque": (UNITS["peak_joint_torque"], "max |tail-joint torque|"),
    "lemma1_max": (
        UNITS["lemma1_max"],
        "max Lemma-1 margin ‖M⁻¹M̄ − I‖₂ over the logged steps; null without M̄",
    ),
    "lemma1_mean": ("", "mean Lemma-1 margin; null without M̄"),
    "lemma1_fraction_violated": ("", "share of logged steps with margin ≥ 1; null without M̄"),
    "wall_s": ("s", "wall time per run of its chunk (the chunk's time / its runs)"),
}

#: Integer columns that may be null (stored as nullable integers, never as floats).
NULLABLE_INTS = ("delay_steps",)
#: The number columns that may be null (a unit, or a Lemma-1 statistic): stored as nullable
#: floats, so a chunk where every run holds null (no run converged) has the column's type.
NUMBER_COLUMNS = tuple(
    c
    for c, (unit, _) in COLUMNS.items()
    if c not in ("run", "sample", *NULLABLE_INTS) and (unit or c.startswith("lemma1_"))
)


def frame(rows: list[dict]) -> Any:
    """The rows as a :class:`pandas.DataFrame` with the column types of :data:`COLUMNS`
    (nullable integers; a law's own parameters after the known columns)."""
    import pandas as pd

    table = pd.DataFrame(rows)
    for c in NULLABLE_INTS:
        if c in table:
            table[c] = table[c].astype("Int64")
    for c in NUMBER_COLUMNS:  # a chunk whose runs all hold null keeps the column's type
        if c in table and not pd.api.types.is_bool_dtype(table[c]):
            table[c] = table[c].astype("Float64")
    for c in ("run", "sample"):
        table[c] = table[c].astype("int64")
    known = [c for c in COLUMNS if c in table]
    return table[known + [c for c in table.columns if c not in COLUMNS]]


def units(columns: Any) -> dict[str, str]:
    """The unit of each of ``columns``: :data:`COLUMNS`'s, a law's own parameter's from its
    declaration (``Param.unit`` of the registered laws, plug-ins included; each law's, named,
    where two declare one name in different units), else ""."""
    declared: dict[str, dict[str, str]] = {}  # parameter -> {unit: the first law with it}
    for entry in controllers.registry:
        for p in entry.params:
            declared.setdefault(p.name, {}).setdefault(p.unit, entry.name)

    def unit(c: str) -> str:
        if c in COLUMNS:
            return COLUMNS[c][0]
        by_unit = declared.get(c, {"": ""})
        if len(by_unit) == 1:
            return next(iter(by_unit))
        return ", ".join(f"{u or '-'} ({law})" for u, law in by_unit.items())

    return {c: unit(c) for c in columns}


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
    law = controllers.build(entry.name, setup, **params)
    return setup.sense(law, run.get("sensors", "ideal"), run.get("estimator"), seed)


def check_laws(settings: dict, runs: list[dict]) -> None:
    """Build each distinct law of ``runs`` once, behind its sensing stage, as the chunks will:
    a law's own cross-checks (an exponent in (1, 2), ``scale_min <= scale0 <= scale_max``, an
    EKF's IMU) then refuse a spec before anything runs instead of failing its first chunk.

    Raises:
        InvalidParameterError: the first law that cannot be built, naming its run and the
            law's own error.
    """
    seen = set()
    for r in runs:
        key = tuple(v for k, v in r.items() if k not in _RUN_KEYS)
        if key in seen:
            continue
        seen.add(key)
        scenario = scenario_of(settings, r["saturation"], r["vehicle"])
        try:
            _controller(scenario, r, run_seed(settings["seed"], r))
        except InvalidParameterError as err:
            raise InvalidParameterError(
                f"run {r['run']} ({r['controller']}): {err.name}", err.value, err.expected
            ) from None


def initial_state(setup: ScenarioSetup, run: dict) -> tuple[np.ndarray, np.ndarray]:
    """The run's perturbed Table I state ``(q0, v0)``."""
    dq = np.array([run[f"dq0_{n}"] for n in PAPER_COORDINATES])
    q0 = base_configuration(setup.robot.model, np.asarray(TABLE_I_Q0) + dq)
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
    """The metric columns of one finished or diverged run (None where a value does not
    exist: the divergence time and reason of a finished run, the metrics of a run too
    short for them)."""
    out: dict[str, Any] = dict.fromkeys(METRICS)
    out.update(diverged=diverged, divergence_time_s=time_s if diverged else None)
    out["divergence_reason"] = reason if diverged else None
    m: dict = {}
    if len(result.t) >= 2:
        try:
            m = metrics.summarize(result, diverged=diverged, limits=limits)
        except InvalidParameterError:  # a run too short for the metrics keeps None
            m = {}
    for k in METRICS:
        if k in m:
            out[k] = m[k]
    for c, name in zip(PAPER_COORDINATES, RMS_COLUMNS, strict=True):
        out[name] = m["rms_error"][c] if "rms_error" in m else None
    lem = result.lemma1[np.isfinite(result.lemma1)]
    if lem.size:
        out["lemma1_max"] = float(lem.max())
        out["lemma1_mean"] = float(lem.mean())
        out["lemma1_fraction_violated"] = float(np.mean(lem >= 1.0))
    out["converged"] = bool(out["converged"]) if out["converged"] is not None else False
    out["tracking_failed"] = bool(out["tracking_failed"])
    return out


def gains_used(ctrl: Any) -> dict[str, float | None]:
    """The ``kp`` and ``kd`` a law ran with (CTC-PD's ``kv`` as ``kd``): one number when the
    law's gain is the same on every coordinate, else None (the law's own record holds it)."""
    out: dict[str, float | None] = {}
    for key, attrs in (("kp", ("kp",)), ("kd", ("kd", "kv"))):
        value = next((getattr(ctrl, a) for a in attrs if hasattr(ctrl, a)), None)
        arr = None if value is None else np.atleast_1d(np.asarray(value, dtype=float))
        out[key] = float(arr[0]) if arr is not None and np.all(arr == arr[0]) else None
    return out


def run_chunk(settings: dict, runs: list[dict]) -> list[dict]:
    """Run a chunk of runs sharing one vehicle and one actuator setting; one row per run.

    Args:
        settings: the spec's ``[sweep]`` settings (:attr:`SweepSpec.settings`).
        runs: rows of :meth:`SweepSpec.runs` (same ``vehicle`` and ``saturation``).
    """
    t_start = time.perf_counter()
    scenario = scenario_of(settings, runs[0]["saturation"], runs[0]["vehicle"])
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
    for r, c, (result, dv, t_div, reason) in zip(runs, ctrls, outcomes, strict=True):
        used = dict(r, **gains_used(c))
        rows.append(dict(used, **row(result, dv, t_div, reason, limits), wall_s=wall))
    return rows
