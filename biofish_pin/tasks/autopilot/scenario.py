r"""A torpedo AUV's autopilot: TDE on surge, pitch and yaw through its fins and propeller.

A vehicle with a rudder, stern planes and a propeller (``remus100``) produces forces in three
independent directions: surge (the propeller), pitch (the stern planes, with a heave force
beside it) and yaw (the rudder, with a sway force). The paper's law runs on those three
coordinates of the free-flyer base (``TDEController(actuated=[0, 4, 5])``: the inertia it sees
is the Schur complement of the others), the allocation serves the same three
(``Vehicle.actuation(directions=...)``), and
:class:`~biofish_pin.guidance.autopilot.DepthHeadingGuidance` asks, from the measured state, for
the heading of line-of-sight on a straight line, the pitch that takes it to the depth, and the
speed. The law reads :math:`\tau(t-\gamma)` as the generalized force the fins and the propeller
actually made in that direction (side forces, induced drag and shaft torque included).

Two laws (:data:`AUTOPILOT_LAWS`): ``"tde"`` (eq. 16, :math:`\bar M` the nominal plant's) and
``"pd"``, the same desired dynamics without the time-delay estimate,
:math:`\tau = \bar M_{SS}\,(\dot v_r - K_D\dot{\tilde q} - K_P\tilde q)` with the nominal's
constant inertia at rest: what TDE's estimate of the hull's drag, the fins' side forces and the
propeller's torque is worth.

The run reports the cross-track error to the line, the depth error, the speed error (RMS over
the second half of the run, and at the end) [m, m, m/s], the time some fin or the propeller sat at
a limit [s], and Lemma 1's margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ... import vehicles
from ..._validation import check_positive
from ...actuators import ThrustActuator
from ...control import Controller, PDController, TDEController
from ...control.lemma import lemma1_margin
from ...control.tde import schur_complement
from ...exceptions import InvalidParameterError
from ...guidance import StraightLine
from ...guidance.autopilot import DepthHeadingGuidance
from ...plant import Plant
from ...result import SimulationResult
from ...sim.simulator import Simulator

#: The autopilot's own laws on (surge, pitch, yaw), defined here (they are not the paper
#: registry's laws, which command every coordinate of a paper setup), each with its one line.
AUTOPILOT_LAWS = {
    "tde": "the paper's time-delay law (eq. 16), M-bar the nominal plant's Schur complement",
    "pd": "the same desired dynamics times the nominal's inertia at rest, without the estimate",
}
#: The directions a rudder, stern planes and a propeller serve: surge, pitch, yaw.
DIRECTIONS = (0, 4, 5)


@dataclass(frozen=True)
class AutopilotScenario:
    """Every setting of an autopilot run.

    Attributes:
        vehicle: a registered vehicle with fins and a propeller on a free-flyer root.
        variant: its modelling variant (``"pvs"`` by default: with the textbook Munk moment,
            PVS's REMUS 100 is directionally unstable beyond what its rudder holds, see
            docs/vehicles.md).
        law: ``"tde"`` or ``"pd"`` (module docstring).
        nominal_scale: the nominal model's share of the true parameters (the paper's 0.8).
        speed: the surge speed to hold [m/s].
        depth: the depth to reach and hold, world z [m] (negative: below the start).
        offset: the line to follow, this far to the left of the start, heading ``heading`` [m].
        heading: the line's heading [rad].
        duration: the run [s]; dt: the control period [s]; guidance_period: [s].
        kp, kd: the desired dynamics on (surge, pitch, yaw) [1/s², 1/s] (surge: speed only).
        lookahead, depth_lookahead: the two LOS lookaheads [m].
        backend: ``"auto"``, ``"python"`` or ``"compiled"``.
    """

    vehicle: str = "remus100"
    variant: str = "pvs"
    law: str = "tde"
    nominal_scale: float = 0.8
    speed: float = 1.5
    depth: float = -10.0
    offset: float = 10.0
    heading: float = 0.0
    duration: float = 60.0
    dt: float = 0.01
    guidance_period: float = 0.1
    kp: tuple[float, float, float] = (0.0, 2.0, 2.0)
    kd: tuple[float, float, float] = (2.0, 3.0, 3.0)
    lookahead: float = 10.0
    depth_lookahead: float = 10.0
    backend: str = "auto"

    def __post_init__(self) -> None:
        if self.law not in AUTOPILOT_LAWS:
            raise InvalidParameterError("law", self.law, f"one of {list(AUTOPILOT_LAWS)}")
        for name in ("nominal_scale", "speed", "duration", "dt", "guidance_period"):
            check_positive(name, getattr(self, name))
        for name in ("kp", "kd"):
            gains = getattr(self, name)
            if len(gains) != 3 or not all(math.isfinite(g) and g >= 0 for g in gains):
                raise InvalidParameterError(name, gains, "three gains >= 0 (surge, pitch, yaw)")


@dataclass
class AutopilotSetup:
    """A built autopilot run: the vehicle, its plants, actuators, law and guidance."""

    scenario: AutopilotScenario
    vehicle: vehicles.Vehicle
    plant: Plant
    nominal: Plant
    actuator: ThrustActuator
    controller: Controller
    guidance: DepthHeadingGuidance
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    v0: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def simulator(self) -> Simulator:
        """The closed loop of this setup (guidance every ``guidance_period``)."""
        s = self.scenario
        return Simulator(
            self.plant, self.controller, self.guidance, dt_control=s.dt, actuator=self.actuator,
            guidance_period=s.guidance_period, backend=s.backend,
        )  # fmt: skip


def _gains(values: tuple[float, float, float], nv: int) -> np.ndarray:
    out = np.zeros(nv)
    out[list(DIRECTIONS)] = values
    return out


def build(scenario: AutopilotScenario) -> AutopilotSetup:
    """The plant, its 80 % nominal, the actuators on (surge, pitch, yaw), the law and the
    guidance of ``scenario``, starting at the origin at the commanded speed.

    Raises:
        InvalidParameterError: a vehicle without fins and a propeller, or not on a free flyer.
    """
    s = scenario
    vehicle = vehicles.build(s.vehicle, variant=s.variant)
    if not vehicle.flow_actuators:
        raise InvalidParameterError(
            "vehicle", s.vehicle, "a vehicle with fins and a propeller (e.g. remus100)"
        )
    plant = vehicle.plant()
    nominal = vehicle.nominal(s.nominal_scale).plant()
    model = plant.model
    actuator = vehicle.actuation(directions=list(DIRECTIONS))
    if actuator.allocator.rank < len(DIRECTIONS):
        raise InvalidParameterError(
            "vehicle", s.vehicle, "actuators that serve surge, pitch and yaw independently"
        )
    kp, kd = _gains(s.kp, model.nv), _gains(s.kd, model.nv)
    controller: Controller
    if s.law == "tde":
        controller = TDEController(
            model, kp=kp, kd=kd, dt=s.dt, inertia=nominal, actuated=list(DIRECTIONS)
        )
    else:
        q_rest = pin.neutral(model)
        M = nominal.augmented_mass_matrix(q_rest)
        scale = np.zeros(model.nv)
        scale[list(DIRECTIONS)] = np.diag(M)[list(DIRECTIONS)]
        controller = PDController(model, kp=scale * kp, kd=scale * kd)
        controller.commands_every_coordinate = False  # zero gains off the three directions
    guidance = DepthHeadingGuidance(
        model,
        StraightLine((-s.offset * math.sin(s.heading), s.offset * math.cos(s.heading)), s.heading),
        depth=s.depth,
        speed=s.speed,
        lookahead=s.lookahead,
        depth_lookahead=s.depth_lookahead,
    )
    v0 = np.zeros(model.nv)
    v0[0] = s.speed
    return AutopilotSetup(
        s, vehicle, plant, nominal, actuator, controller, guidance, pin.neutral(model), v0
    )


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def metrics(setup: AutopilotSetup, result: SimulationResult) -> dict[str, Any]:
    """What an autopilot run achieved (module docstring): RMS over the second half and final
    errors, actuator saturation, Lemma 1's largest margin."""
    s = setup.scenario
    line = setup.guidance.los.path
    second = result.t >= 0.5 * result.t[-1]
    cross = np.array([line.closest(q[:2], 0.0).e for q in result.q])
    depth = result.q[:, 2] - s.depth
    speed = result.v[:, 0] - s.speed
    usage = setup.actuator.usage(result.tau_cmd, s.dt, plant=setup.plant, q=result.q, v=result.v)
    margins = lemma1_margins(setup, result.q[:: max(1, len(result.q) // 200)])
    return {
        "vehicle": setup.vehicle.name,
        "law": s.law,
        "diverged": bool(result.diverged),
        "cross_track_rms_m": _rms(cross[second]),
        "cross_track_final_m": float(abs(cross[-1])),
        "depth_rms_m": _rms(depth[second]),
        "depth_final_m": float(abs(depth[-1])),
        "speed_rms_m_s": _rms(speed[second]),
        "saturated_s": usage["saturated_s"],
        "peak_output": usage["peak_output"],
        "lemma1_max": float(margins.max()),
    }


def lemma1_margins(setup: AutopilotSetup, qs: np.ndarray) -> np.ndarray:
    r"""Lemma 1 on the three directions, :math:`\|M_S^{-1}\bar M_S - I\|_2` at each ``q`` of
    ``qs``: :math:`M_S` the inertia the law sees there (the Schur complement of the others),
    of the true and of the nominal plant."""
    S = np.array(DIRECTIONS)
    out = []
    for q in qs:
        M = schur_complement(setup.plant.augmented_mass_matrix(q), S)
        Mbar = schur_complement(setup.nominal.augmented_mass_matrix(q), S)
        out.append(lemma1_margin(M, Mbar))
    return np.array(out)


def run(scenario: AutopilotScenario) -> tuple[SimulationResult, dict[str, Any]]:
    """Build and run ``scenario``: the result and its :func:`metrics`."""
    setup = build(scenario)
    result = setup.simulator().run(setup.q0, setup.v0, scenario.duration)
    return result, metrics(setup, result)
