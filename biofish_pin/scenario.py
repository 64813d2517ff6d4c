r"""The paper's numerical study (§V) as one documented, versioned scenario.

:class:`PaperScenario` is the single definition used by the CLI
(``biofish reproduce``), the notebooks, the benchmark and the tests:

* Table I: initial head pose (x, y, z, φ, θ, ψ) = (0.05, 0.4, 0.1, −0.5, −0.1, −0.4)
  [m, rad], zero initial velocity, lemniscate reference
  (:class:`~biofish_pin.reference.PaperReference`);
* Table II: TDE :math:`K_D = 12, K_P = 18, \gamma = 1` ms; CTC-PD :math:`K_v = 30, K_p = 20`;
* nominal model: masses, inertias and every hydrodynamic coefficient at 80 %;
* the paper's disturbance on the six head coordinates, as given (not rescaled);
* the plant: our fish (shared/PHYSICS.md) scaled geometrically to
  ``vehicle="paper-scale"`` (1.6 m, REMUS-100 length; :mod:`biofish_pin.scaling`),
  or the 0.5 m ``"fish"``.  The paper's plant (its ref. [27]) is unknown;
* the tail: ``"beating"`` tracks a carangiform tail beat fitted to the Lighthill
  body wave (:mod:`biofish_pin.gait`, frequency Froude-scaled to the vehicle),
  ``"locked"`` holds both tail joints at zero.  The same controller drives all
  eight coordinates; metrics use the six head coordinates.

Bump :data:`SCENARIO_VERSION` whenever a default changes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import scaling
from ._validation import check_positive
from .control import ComputedTorquePD, Controller, TDEController
from .exceptions import InvalidParameterError, SimulationDiverged
from .gait import TailGait, fit_tail_gait
from .hydro import PaperDisturbance, default_water, load_hydro_params
from .model import ROOTS, TAIL_JOINTS, TRAILING_EDGE, head_configuration, load
from .plant import Plant
from .reference import PaperReference
from .simulation import SimulationResult, Simulator

#: Version of the scenario definition (bump on any change of a default).
SCENARIO_VERSION = "1.0"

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

CONTROLLERS = ("tde", "ctc_pd")
TAILS = ("beating", "locked")


@dataclass(frozen=True)
class PaperScenario:
    """Every setting of the paper reproduction.

    Attributes:
        vehicle: ``"paper-scale"`` (1.6 m) or ``"fish"`` (0.5 m).
        root: ``"euler"`` (paper coordinates) or ``"freeflyer"``.
        tail: ``"beating"`` or ``"locked"``.
        nominal_scale: nominal/true ratio of every mass, inertia and coefficient (0.8).
        duration: simulated time [s].
        dt_control: control period = TDE delay γ [s] (Table II: 1 ms).
        integrator: plant integrator (``"semi_implicit"``, plant step = control period).
        disturbance_state: ``"position"`` or ``"velocity"`` (see :mod:`biofish_pin.hydro.disturbance`).
        tde_kp, tde_kd: Table II TDE gains [1/s², 1/s].
        ctc_kp, ctc_kv: Table II CTC-PD gains [1/s², 1/s].
        q0: Table I initial head pose.
        residual_window: length of the final window for the residual bounds [s]
            (20 s; runs shorter than 60 s use their last third, see :attr:`window`).
    """

    vehicle: str = "paper-scale"
    root: str = "euler"
    tail: str = "beating"
    nominal_scale: float = 0.8
    duration: float = 60.0
    dt_control: float = 1e-3
    integrator: str = "semi_implicit"
    disturbance_state: str = "position"
    tde_kp: float = 18.0
    tde_kd: float = 12.0
    ctc_kp: float = 20.0
    ctc_kv: float = 30.0
    q0: tuple[float, ...] = TABLE_I_Q0
    residual_window: float = 20.0
    version: str = SCENARIO_VERSION

    def __post_init__(self) -> None:
        scaling.vehicle_length(self.vehicle)
        if self.root not in ROOTS:
            raise InvalidParameterError("root", self.root, f"one of {ROOTS}")
        if self.tail not in TAILS:
            raise InvalidParameterError("tail", self.tail, f"one of {TAILS}")
        check_positive("nominal_scale", self.nominal_scale)
        check_positive("duration", self.duration)
        check_positive("dt_control", self.dt_control)

    @property
    def window(self) -> float:
        """Residual-bound window actually used: ``min(residual_window, duration / 3)`` [s]."""
        return min(self.residual_window, self.duration / 3.0)

    @property
    def length(self) -> float:
        """Vehicle length [m]."""
        return scaling.vehicle_length(self.vehicle)

    def replace(self, **changes) -> PaperScenario:
        """A copy with some settings changed."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """The settings as a JSON-friendly dict."""
        d = dataclasses.asdict(self)
        d["q0"] = list(self.q0)
        d["length_m"] = self.length
        return d


@dataclass
class ScenarioSetup:
    """Everything built from a :class:`PaperScenario`.

    Attributes:
        robot: true robot (Pinocchio wrapper).
        plant: true plant with water and the paper's disturbance.
        nominal: nominal plant (80 % model, nominal water, no disturbance).
        reference: the lemniscate + tail reference.
        gait: the tail gait (None when locked).
        q0, v0: initial state.
    """

    scenario: PaperScenario
    robot: pin.RobotWrapper
    plant: Plant
    nominal: Plant
    reference: PaperReference
    gait: TailGait | None
    q0: np.ndarray
    v0: np.ndarray

    def controller(self, name: str) -> Controller:
        """The Table II controller ``"tde"`` or ``"ctc_pd"``."""
        s, model = self.scenario, self.robot.model
        if name == "tde":
            return TDEController(
                model, kp=s.tde_kp, kd=s.tde_kd, dt=s.dt_control, inertia=self.nominal
            )
        if name == "ctc_pd":
            return ComputedTorquePD(model, kp=s.ctc_kp, kv=s.ctc_kv, nominal=self.nominal)
        raise InvalidParameterError("controller", name, f"one of {CONTROLLERS}")

    def simulator(self, name: str) -> Simulator:
        """A simulator of the true plant under controller ``name``."""
        s = self.scenario
        return Simulator(
            self.plant,
            self.controller(name),
            self.reference,
            dt_control=s.dt_control,
            integrator=s.integrator,
        )


def tail_stations(robot: pin.RobotWrapper) -> tuple[float, float, float]:
    """Distances from the nose of tail joint 1, tail joint 2 and the trailing edge [m]."""
    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    x1 = data.oMi[model.getJointId(TAIL_JOINTS[0])].translation[0]
    x2 = data.oMi[model.getJointId(TAIL_JOINTS[1])].translation[0]
    x3 = data.oMf[model.getFrameId(TRAILING_EDGE)].translation[0]
    nose = (
        -x1
    )  # the head is symmetric about its frame: the nose is as far ahead as joint 1 is behind
    return (nose - x1, nose - x2, nose - x3)


def build(scenario: PaperScenario | None = None) -> ScenarioSetup:
    """Build plants, reference and initial state of a scenario."""
    s = scenario or PaperScenario()
    L = s.length
    params = load_hydro_params(length=L)
    robot = load(s.root, length=L)
    disturbance = PaperDisturbance(state=s.disturbance_state)
    plant = Plant(robot, default_water(params, disturbance=disturbance))
    # the nominal fish has the true fish's kinematics: share the fluid kinematics cache
    nominal = Plant(
        load(s.root, s.nominal_scale, length=L),
        default_water(params.scaled(s.nominal_scale)),
        context=plant.ctx,
    )
    gait = fit_tail_gait(params.gait, L, tail_stations(robot)) if s.tail == "beating" else None
    reference = PaperReference(robot.model, gait)
    q0 = head_configuration(robot.model, np.array(s.q0))
    return ScenarioSetup(s, robot, plant, nominal, reference, gait, q0, np.zeros(robot.model.nv))


@dataclass
class RunOutcome:
    """A controller's run on a scenario (complete, or cut short by divergence)."""

    controller: str
    result: SimulationResult
    diverged: bool
    divergence: str | None = None


def run_controller(
    scenario: PaperScenario, name: str, *, progress: bool | None = None
) -> RunOutcome:
    """Run controller ``name`` on the scenario; divergence is recorded, not raised."""
    setup = build(scenario)
    sim = setup.simulator(name)
    try:
        res = sim.run(setup.q0, setup.v0, scenario.duration, progress=progress)
        return RunOutcome(name, res, False)
    except SimulationDiverged as err:
        return RunOutcome(name, err.result, True, str(err))


def _run_detached(args):
    scenario, name = args
    out = run_controller(scenario, name, progress=False)
    out.result.model = None  # pin.Model is rebuilt in the parent process
    return out


def run_many(jobs: list[tuple[PaperScenario, str]], workers: int = 2) -> list[RunOutcome]:
    """Run ``(scenario, controller)`` jobs, in parallel processes when ``workers > 1``."""
    if workers <= 1 or len(jobs) <= 1:
        return [run_controller(s, n) for s, n in jobs]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        outs = list(pool.map(_run_detached, jobs))
    for (s, _), out in zip(jobs, outs, strict=True):
        out.result.model = load(s.root, length=s.length).model
    return outs


#: Public alias of :func:`build` (``biofish_pin.build_scenario``).
build_scenario = build
