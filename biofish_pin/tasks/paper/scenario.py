r"""The paper's numerical study (§V) as one documented, versioned scenario.

:class:`PaperScenario` is the single definition used by the CLI
(``biofish reproduce``), the notebooks, the benchmark and the tests:

* Table I: initial head pose (x, y, z, φ, θ, ψ) = (0.05, 0.4, 0.1, −0.5, −0.1, −0.4)
  [m, rad], zero initial velocity, lemniscate reference
  (:class:`~biofish_pin.references.trajectories.PaperReference`);
* Table II: TDE :math:`K_D = 12, K_P = 18, \gamma = 1` ms; CTC-PD :math:`K_v = 30, K_p = 20`;
* nominal model: masses, inertias and every hydrodynamic coefficient at 80 %
  (``nominal="uniform:0.8"``; other families in :mod:`biofish_pin.nominals`);
* the paper's disturbance on the six head coordinates, as given (not rescaled);
* the plant: our fish (docs/physics.md) scaled geometrically to
  ``vehicle="paper-scale"`` (1.6 m, REMUS-100 length; :mod:`biofish_pin.scaling`),
  or the 0.5 m ``"fish"``.  The paper's plant (its ref. [27]) is unknown;
* the tail: ``"beating"`` tracks a carangiform tail beat fitted to the Lighthill
  body wave (:mod:`biofish_pin.references.gait`, frequency Froude-scaled to the vehicle),
  ``"locked"`` holds both tail joints at zero.  The same controller drives all
  eight coordinates; metrics use the six head coordinates.

* the plant: integrated with ``plant_substeps`` (4) semi-implicit Euler steps
  inside each 1 ms control period, so the controller's backward difference of
  the measured velocity is a real finite difference, not the plant's own
  acceleration (``plant_substeps=1`` is the setting of scenario 1.0);
* the actuators: the tail joints are limited to their URDF efforts (the head's
  six generalized forces have no limit in the URDF and are unlimited);
  ``actuator_limits=False`` removes the tail limits;
* the water: still by default; ``current`` gives the true plant a uniform current,
  which the nominal model does not know (it always sees still water).

Bump :data:`SCENARIO_VERSION` whenever a default changes.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ... import metrics, vehicles
from ..._validation import as_vector, check_finite, check_positive
from ...actuator import Actuator
from ...control import Controller
from ...control import registry as controllers
from ...exceptions import InvalidParameterError, SimulationDiverged
from ...hydro import PaperDisturbance, UniformCurrent, default_water
from ...hydro.disturbance import STATES as DISTURBANCE_STATES
from ...integrators import INTEGRATORS
from ...model import ROOT_JOINT, ROOTS, base_configuration
from ...nominals import NominalFamily, parse_nominal
from ...plant import Plant
from ...references.gait import TailGait, fit_tail_gait
from ...references.trajectories import PaperReference
from ...sim.simulator import SimulationResult, Simulator
from ...vehicles.fish import TRAILING_EDGE

#: Version of the scenario definition (bump on any change of a default). 2.2: a sensor suite
#: with an IMU runs behind the EKF unless an estimator is named (was: difference).
SCENARIO_VERSION = "2.2"

#: Table I initial head pose (x, y, z [m], φ, θ, ψ [rad]).
TABLE_I_Q0 = (0.05, 0.4, 0.1, -0.5, -0.1, -0.4)

#: The paper's Table III.
PAPER_TABLE_III = {
    "tde": {
        "convergence_time_s": 7.86,
        "linear_residual_bound_m": 5.99e-4,
        "angular_residual_bound_rad": 2.53e-4,
    },
    "ctc_pd": {
        "convergence_time_s": 12.16,
        "linear_residual_bound_m": 6.6e-3,
        "angular_residual_bound_rad": 7.79e-4,
    },
}

#: The controllers of the paper's Table III, in its column order (any registered law can
#: be run and tabled beside them: :mod:`biofish_pin.control.registry`).
PAPER_CONTROLLERS = tuple(PAPER_TABLE_III)
TAILS = ("beating", "locked")

#: The smallest number of control steps the residual window must hold.
MIN_WINDOW_STEPS = 10


def check_vehicle(vehicle: Any) -> str:
    """``vehicle`` as a scenario stores it: a registered name (as spelt) or a description's
    path (``.urdf``/``.sdf``, which must exist).

    Raises:
        InvalidParameterError: neither a registered vehicle nor an existing description.
    """
    if isinstance(vehicle, Path):
        vehicle = str(vehicle)
    if not isinstance(vehicle, str) or not vehicle:
        raise InvalidParameterError(
            "vehicle", vehicle, "a registered vehicle name or a .urdf/.sdf path"
        )
    if vehicles.is_description(vehicle):
        if not Path(vehicle).is_file():
            raise InvalidParameterError("vehicle", vehicle, "an existing .urdf or .sdf file")
        return vehicle
    vehicles.get(vehicle)  # a typed error naming the registered ones
    return vehicle


def vehicle_label(vehicle: str) -> str:
    """A file-name-safe label of a scenario's ``vehicle``: the registered name, or the stem
    of a description's path."""
    if vehicles.is_description(vehicle):
        return Path(vehicle).stem
    return vehicle


def vehicle_settings(vehicle: str) -> dict[str, Any]:
    """The scenario settings a vehicle needs beyond the paper's defaults: ``tail="locked"``
    for one without a tail gait, ``root="freeflyer"`` for one with thrusters, fins or
    propellers (their columns are constant only under the free-flyer root, :meth:`~biofish_pin.vehicles.Vehicle.actuation`)."""
    has_gait, has_thrusters = _gait_and_thrusters(vehicle)
    out: dict[str, Any] = {}
    if not has_gait:
        out["tail"] = "locked"
    if has_thrusters:
        out["root"] = "freeflyer"
    return out


@functools.lru_cache(maxsize=64)
def _gait_and_thrusters(vehicle: str) -> tuple[bool, bool]:
    v = vehicles.resolve(vehicle)
    return v.params.gait is not None, bool(v.thrusters or v.flow_actuators)


@functools.lru_cache(maxsize=64)
def vehicle_length(vehicle: str) -> float:
    """The length [m] of a scenario's ``vehicle`` (a name or a path), read once."""
    return vehicles.resolve(vehicle).length


def controller_name(name: str) -> str:
    """The registry name of a controller, accepting the CLI spelling (``ctc-pd``).

    Raises:
        InvalidParameterError: no controller of that name is registered.
        PluginError: the name is a plug-in that failed to load.
    """
    return controllers.get(name).name


@dataclass(frozen=True)
class PaperScenario:
    """Every setting of the paper reproduction.

    Attributes:
        vehicle: a registered vehicle (``bf.vehicles.names()``: ``"paper-scale"``, 1.6 m, the
            paper's; ``"fish"``, 0.5 m; ``"fish3"``; plug-ins) or the path of a description
            (``.urdf`` with its sidecar, ``.sdf``). A vehicle without a tail gait runs with
            ``tail="locked"``.
        root: ``"euler"`` (paper coordinates) or ``"freeflyer"``.
        tail: ``"beating"`` or ``"locked"``.
        nominal: the nominal-model family (:mod:`biofish_pin.nominals`): ``"uniform:0.8"``
            is the paper's (every mass, inertia and coefficient at 80 %).
        duration: simulated time [s].
        dt_control: control period = TDE delay γ [s] (Table II: 1 ms).
        integrator: plant integrator (``"semi_implicit"`` or ``"rk4"``).
        plant_substeps: plant steps per control period (4; 1 was scenario 1.0's setting).
        actuator_limits: enforce the URDF effort limits of the tail joints.
        current: uniform current of the true plant, world frame [m/s] (the nominal
            model sees still water).
        disturbance_state: ``"position"`` or ``"velocity"`` (see :mod:`biofish_pin.hydro.disturbance`).
        tde_kp, tde_kd: Table II TDE gains [1/s², 1/s].
        ctc_kp, ctc_kv: Table II CTC-PD gains [1/s², 1/s].
        q0: Table I initial head pose.
        residual_window: length of the final window for the residual bounds [s]
            (20 s; runs shorter than 60 s use their last third, see :attr:`window`).
        sensors: what the controller reads (:mod:`biofish_pin.sensing.sensors`): ``"ideal"`` (the
            exact state, the paper's setting), a suite name or a ``.toml`` suite file.
        estimator: the estimator behind the sensors (:mod:`biofish_pin.sensing.estimation`);
            None: the suite's default (``ekf`` for a suite with an IMU,
            :func:`~biofish_pin.sensing.estimation.default_estimator`; ``difference`` for
            ``ideal``, where no estimator runs).
        sensor_seed: seed of the sensors' draws.
    """

    vehicle: str = "paper-scale"
    root: str = "euler"
    tail: str = "beating"
    nominal: str = "uniform:0.8"
    duration: float = 60.0
    dt_control: float = 1e-3
    integrator: str = "semi_implicit"
    plant_substeps: int = 4
    actuator_limits: bool = True
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    disturbance_state: str = "position"
    tde_kp: float = 18.0
    tde_kd: float = 12.0
    ctc_kp: float = 20.0
    ctc_kv: float = 30.0
    q0: tuple[float, ...] = TABLE_I_Q0
    residual_window: float = 20.0
    sensors: str = "ideal"
    estimator: str | None = None
    sensor_seed: int = 0
    version: str = SCENARIO_VERSION

    def __post_init__(self) -> None:
        def store(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        store("vehicle", check_vehicle(self.vehicle))
        for name, choices in (
            ("root", ROOTS),
            ("tail", TAILS),
            ("integrator", INTEGRATORS),
            ("disturbance_state", DISTURBANCE_STATES),
        ):
            if getattr(self, name) not in choices:
                raise InvalidParameterError(name, getattr(self, name), f"one of {choices}")
        store("nominal", str(parse_nominal(self.nominal)))
        for name in (
            "duration",
            "dt_control",
            "residual_window",
            "tde_kp",
            "tde_kd",
            "ctc_kp",
            "ctc_kv",
        ):
            store(name, check_positive(name, getattr(self, name)))
        n = self.plant_substeps
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 1000:
            raise InvalidParameterError("plant_substeps", n, "an integer in 1..1000")
        store("plant_substeps", int(n))
        if not isinstance(self.actuator_limits, (bool, np.bool_)):
            raise InvalidParameterError("actuator_limits", self.actuator_limits, "True or False")
        store("actuator_limits", bool(self.actuator_limits))
        store("current", tuple(float(x) for x in as_vector("current", self.current, 3)))
        q0 = as_vector("q0", self.q0, 6)
        if abs(q0[4]) >= 0.5 * np.pi - 1e-3:
            raise InvalidParameterError(
                "q0", self.q0, "a pitch |θ| < π/2 (the Euler angles are singular there)"
            )
        store("q0", tuple(float(check_finite("q0", x)) for x in q0))
        if self.estimator is None:
            store("estimator", suite_estimator(self.sensors))
        check_sensing(self.sensors, self.estimator, self.sensor_seed)
        if self.window < MIN_WINDOW_STEPS * self.dt_control:
            raise InvalidParameterError(
                "duration",
                self.duration,
                f"a run whose residual window ({self.window:g} s) holds at least "
                f"{MIN_WINDOW_STEPS} control steps of {self.dt_control:g} s, i.e. duration >= "
                f"{3 * MIN_WINDOW_STEPS * self.dt_control:g} s",
            )

    @property
    def nominal_family(self) -> NominalFamily:
        """The parsed :attr:`nominal`."""
        return parse_nominal(self.nominal)

    @property
    def dt_plant(self) -> float:
        """Plant integration step ``dt_control / plant_substeps`` [s]."""
        return self.dt_control / self.plant_substeps

    @property
    def window(self) -> float:
        """Residual-bound window actually used (:func:`biofish_pin.metrics.residual_window`) [s]."""
        return metrics.residual_window(self.duration, self.residual_window)

    @property
    def length(self) -> float:
        """Vehicle length [m]."""
        return vehicle_length(self.vehicle)

    def replace(self, **changes: Any) -> PaperScenario:
        """A copy with some settings changed."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as a JSON-friendly dict."""
        d = dataclasses.asdict(self)
        d["q0"] = list(self.q0)
        d["current"] = list(self.current)
        d["length_m"] = self.length
        d["dt_plant"] = self.dt_plant
        return d


@dataclass
class ScenarioSetup:
    """Everything built from a :class:`PaperScenario`.

    Attributes:
        robot: true robot (Pinocchio wrapper).
        plant: true plant with water and the paper's disturbance.
        nominal: nominal plant (80 % model, nominal water, no disturbance): CTC-PD's bias
            and, unless ``nominal_inertia`` is a constant matrix, both laws' M̄.
        nominal_inertia: TDE's M̄ source (the nominal plant or a constant matrix).
        reference: the lemniscate + tail reference.
        gait: the tail gait (None when locked).
        q0, v0: initial state.
    """

    scenario: PaperScenario
    robot: pin.RobotWrapper
    plant: Plant
    nominal: Plant
    nominal_inertia: Plant | np.ndarray
    reference: PaperReference
    gait: TailGait | None
    q0: np.ndarray
    v0: np.ndarray
    actuator: Actuator

    #: the coordinates the laws control (None: all eight)
    actuated = None

    def gains(self, name: str) -> tuple[Any, Any]:
        """The scenario's default ``(kp, kd)`` of a built-in law (Table II for TDE and CTC-PD).

        ``"pd"``: the CTC-PD bandwidth on the diagonal of the nominal M̄(q0)
        (``kp = ctc_kp·diag M̄`` [N/m, N·m/rad], ``kd = ctc_kv·diag M̄``).
        """
        s = self.scenario
        if name == "tde":
            return s.tde_kp, s.tde_kd
        if name == "ctc_pd":
            return s.ctc_kp, s.ctc_kv
        if name == "pd":
            M = (
                self.nominal_inertia
                if isinstance(self.nominal_inertia, np.ndarray)
                else self.nominal.clone().augmented_mass_matrix(self.q0)
            )
            d = np.diag(M)
            return s.ctc_kp * d, s.ctc_kv * d
        raise InvalidParameterError("controller", name, "a built-in law with scenario gains")

    def controller(self, name: str, **params: Any) -> Controller:
        """The registered law ``name`` (``"tde"``, ``"ctc_pd"``/``"ctc-pd"``, a plug-in) on
        this setup; ``params`` are the entry's parameters (``bf.controllers.get(name).params``).
        Behind the scenario's sensors and estimator unless they are ``"ideal"``.
        """
        s = self.scenario
        return self.sense(controllers.build(name, self, **params), s.sensors, s.estimator)

    def sense(
        self, law: Controller, sensors: str, estimator: str | None, seed: int | None = None
    ) -> Controller:
        """``law`` behind a sensing stage (:class:`~biofish_pin.sensing.stage.SensedController`)
        of suite ``sensors`` and ``estimator``; ``law`` itself for ``"ideal"``."""
        from ...sensing.stage import sense

        return sense(
            law,
            sensors,
            estimator,
            dt=self.scenario.dt_control,
            current=self.plant.fluid.current,
            seed=self.scenario.sensor_seed if seed is None else seed,
        )

    def simulator(self, controller: str | Controller, **options: Any) -> Simulator:
        """A simulator of the true plant under ``controller`` (a registered name or a
        :class:`~biofish_pin.control.Controller` instance), with the scenario's control
        period, plant sub-steps, integrator and actuator.

        ``options`` go to :class:`~biofish_pin.sim.simulator.Simulator` (e.g. ``log_every``).
        """
        s = self.scenario
        ctrl = self.controller(controller) if isinstance(controller, str) else controller
        return Simulator(
            self.plant,
            ctrl,
            self.reference,
            dt_control=s.dt_control,
            dt_plant=s.dt_plant,
            integrator=s.integrator,
            actuator=self.actuator,
            **options,
        )


def tail_stations(robot: pin.RobotWrapper, fin_frame: str = TRAILING_EDGE) -> tuple[float, ...]:
    """Distances from the nose of each joint after the base, then of the fin's trailing
    edge, at the neutral configuration [m] (the base is taken symmetric about its frame: the
    nose is as far ahead of it as the first joint is behind)."""
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    joints = [j for j in range(1, model.njoints) if model.names[j] != ROOT_JOINT]
    if not joints:
        raise InvalidParameterError("vehicle", model.name, "a vehicle with tail joints")
    xs = [data.oMi[j].translation[0] for j in joints]
    if not model.existFrame(fin_frame):
        raise InvalidParameterError("fin_frame", fin_frame, "a frame of the vehicle")
    xs.append(data.oMf[model.getFrameId(fin_frame)].translation[0])
    if xs[0] >= 0.0 or any(b >= a for a, b in itertools.pairwise(xs)):
        raise InvalidParameterError(
            "vehicle",
            model.name,
            "a fish floated at its head for a beating tail: each joint after the base behind "
            f"the one before, then the fin (x at rest {[round(x, 4) for x in xs]} m); "
            'run tail="locked" on it',
        )
    nose = -xs[0]
    return tuple(nose - x for x in xs)


def build(scenario: PaperScenario | None = None) -> ScenarioSetup:
    """Build plants, reference and initial state of a scenario."""
    s = scenario or PaperScenario()
    if not isinstance(s, PaperScenario):
        raise InvalidParameterError("scenario", type(s).__name__, "a PaperScenario")
    vehicle = vehicles.resolve(s.vehicle, root=s.root)
    robot, params, L = vehicle.robot, vehicle.params, vehicle.length
    disturbance = PaperDisturbance(state=s.disturbance_state)
    current = UniformCurrent(s.current)
    plant = Plant(robot, default_water(params, disturbance=disturbance), current=current)
    if s.actuator_limits and vehicle.thrusters:  # allocation and thruster dynamics
        actuator: Actuator = vehicle.actuation()
    elif s.actuator_limits:
        actuator = Actuator.from_model(robot.model)
    else:
        actuator = Actuator(robot.model.nv)
    gait = (
        fit_tail_gait(params.require_gait(), L, tail_stations(robot, params.require_fin().frame))
        if s.tail == "beating"
        else None
    )
    reference = PaperReference(robot.model, gait)
    q0 = base_configuration(robot.model, np.array(s.q0))
    # the nominal fish knows no current: its own fluid context, in still water
    nominal = s.nominal_family.build(s.root, L, params, plant, q0)
    return ScenarioSetup(
        s,
        robot,
        plant,
        nominal.plant,
        nominal.inertia,
        reference,
        gait,
        q0,
        np.zeros(robot.model.nv),
        actuator,
    )


@dataclass
class RunOutcome:
    """A controller's run on a scenario (complete, or cut short by divergence)."""

    controller: str
    result: SimulationResult
    diverged: bool
    divergence: str | None = None


def scenario_files(scenario: PaperScenario) -> list[Path]:
    """The files a scenario reads besides the package: its sensor suite file and its vehicle's
    description and sidecar (a manifest records their content, :func:`input_record`)."""
    out: list[Path] = []
    if scenario.sensors.lower().endswith(".toml"):
        out.append(Path(scenario.sensors))
    if vehicles.is_description(scenario.vehicle):
        path = Path(scenario.vehicle)
        out.append(path)
        if path.suffix.lower() == ".urdf":
            out.append(vehicles.default_sidecar(path))
    return out


def suite_estimator(sensors: Any) -> str:
    """The estimator of suite ``sensors`` when none is named: its
    :func:`~biofish_pin.sensing.estimation.default_estimator` (``difference`` for ``ideal``)."""
    from ...sensing import estimation
    from ...sensing.sensors import load_suite

    if not isinstance(sensors, str):
        raise InvalidParameterError("sensors", sensors, "a suite name or a .toml path")
    suite = load_suite(sensors)
    return "difference" if suite.ideal else estimation.default_estimator(suite)


def check_sensing(sensors: Any, estimator: Any, seed: Any = 0) -> None:
    """Refuse an unknown suite or estimator, or a bad seed, naming it."""
    from ...sensing import estimation
    from ...sensing.sensors import load_suite

    if not isinstance(sensors, str):
        raise InvalidParameterError("sensors", sensors, "a suite name or a .toml path")
    suite = load_suite(sensors)
    if estimator not in estimation.names():
        raise InvalidParameterError("estimator", estimator, f"one of {estimation.names()}")
    if not suite.ideal:
        estimation.build(estimator).check_suite(suite)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError("sensor_seed", seed, "a non-negative integer")


def run_controller(
    scenario: PaperScenario,
    name: str,
    *,
    progress: bool | None = None,
    log_every: int = 1,
    backend: str = "auto",
    params: dict[str, Any] | None = None,
) -> RunOutcome:
    """Run controller ``name`` on the scenario; divergence is recorded, not raised.

    Args:
        log_every: keep every ``log_every``-th control step (long runs).
        backend: ``"auto"``, ``"compiled"`` or ``"python"`` (:class:`~biofish_pin.Simulator`).
        params: the law's registered parameters (``bf.controllers.get(name).params``).
    """
    setup = build(scenario)
    ctrl = setup.controller(controller_name(name), **(params or {}))
    sim = setup.simulator(ctrl, log_every=log_every, backend=backend)
    try:
        res = sim.run(setup.q0, setup.v0, scenario.duration, progress=progress)
        return RunOutcome(name, res, False)
    except SimulationDiverged as err:
        return RunOutcome(name, err.result, True, str(err))


def _run_detached(args: tuple[PaperScenario, str, int, str, dict | None]) -> RunOutcome:
    scenario, name, log_every, backend, params = args
    out = run_controller(
        scenario, name, progress=False, log_every=log_every, backend=backend, params=params
    )
    out.result.model = None  # pin.Model is rebuilt in the parent process
    return out


def check_log_size(scenario: PaperScenario, name: str, log_every: int = 1) -> float:
    """The log size of a run [bytes]; raises the simulator's error if it would not fit."""
    sim = build(scenario).simulator(controller_name(name), log_every=log_every)
    return sim.check_log(scenario.duration)


def run_many(
    jobs: list[tuple],
    workers: int = 2,
    log_every: int = 1,
    backend: str = "auto",
    log: Callable[[str], object] | None = None,
) -> list[RunOutcome]:
    """Run ``(scenario, controller)`` or ``(scenario, controller, params)`` jobs, in
    parallel processes when ``workers > 1``; the outcomes in the jobs' order.

    Every job's log size is checked before any job starts. ``log`` (e.g. the commands'
    stderr) gets one line per finished run: which, how long, how many of how many.
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InvalidParameterError("workers", workers, "an integer >= 1")
    full = [(j[0], j[1], j[2] if len(j) > 2 else None) for j in jobs]
    for s, n, _ in full:
        check_log_size(s, n, log_every)
    t0 = time.perf_counter()

    def done(k: int, count: int, out: RunOutcome) -> None:
        if log is not None:
            s, n, _ = full[k]
            state = "DIVERGED" if out.diverged else "done"
            log(
                f"  {s.vehicle} {n}: {state} ({count}/{len(full)}, {time.perf_counter() - t0:.0f} s)"
            )

    if workers <= 1 or len(full) <= 1:
        outs = []
        for k, (s, n, p) in enumerate(full):
            outs.append(run_controller(s, n, log_every=log_every, backend=backend, params=p))
            done(k, k + 1, outs[-1])
        return outs
    from concurrent.futures import ProcessPoolExecutor, as_completed

    results: dict[int, RunOutcome] = {}
    with ProcessPoolExecutor(max_workers=min(workers, len(full))) as pool:
        futures = {
            pool.submit(_run_detached, (s, n, log_every, backend, p)): k
            for k, (s, n, p) in enumerate(full)
        }
        for future in as_completed(futures):
            k = futures[future]
            results[k] = future.result()
            done(k, len(results), results[k])
    outs = [results[k] for k in range(len(full))]
    for (s, *_), out in zip(full, outs, strict=True):
        out.result.model = vehicles.resolve(s.vehicle, root=s.root).model
    return outs


#: Public alias of :func:`build` (``biofish_pin.build_scenario``).
build_scenario = build
