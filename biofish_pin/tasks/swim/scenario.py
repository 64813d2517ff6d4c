r"""Free swimming: the tail drives the fish along a planar path.

The head is unactuated (the :class:`~biofish_pin.actuator.Actuator` forces its six
generalized forces to exactly zero); the two tail joints are torque-driven within their URDF
effort limits.  A :class:`~biofish_pin.tasks.swim.cpg.TailCPG` makes the joint references from three
commands, joint-level control (TDE in joint space, or PD) tracks them while the free head
recoils, and line-of-sight guidance closes the loop:

* **heading through the bias**: :math:`b = -\mathrm{sat}_{b_{max}}\big(k_\psi\,
  \tilde\psi + k_{i\psi}\int\tilde\psi\,dt - k_r (\bar r - \bar u\kappa_p)\big)`,
  :math:`\tilde\psi = \mathrm{wrap}(\chi_d - \bar\psi)`, with
  :math:`\bar\psi` the head yaw and :math:`\bar r` its rate, both averaged over one tail-beat
  period (the head yaws at the beat frequency), and :math:`\bar u\kappa_p` the yaw rate the
  path's curvature asks for.  The minus sign is measured, not assumed: a tail bent to +y (positive bias)
  turns this fish to −ψ, because the mean reactive (Lighthill) force at the tilted fin and
  the recoil of the bent tail both yaw the head away from the bend
  (``tests/test_swim.py`` checks the sign);
* **speed through the frequency**: :math:`f = \mathrm{sat}_{[f_{min}, f_{max}]}\big(f_0 +
  k_u (U_d - \bar u) + k_i \int (U_d - \bar u)\,dt\big)`, :math:`\bar u` the surge speed
  averaged over one tail-beat period (the speed oscillates at twice the beat frequency),
  the integral clamped while the frequency saturates.

Depth and attitude are passive (neutral buoyancy, the centre of gravity below the centre of
buoyancy); the run reports them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pinocchio as pin

from ... import vehicles
from ..._validation import check_positive
from ...actuator import Actuator
from ...control import Controller, TDEController
from ...control import registry as controllers
from ...exceptions import InvalidParameterError, SimulationDiverged
from ...guidance import registry as paths
from ...guidance.planar import Lemniscate, LOSGuidance, Path, wrap
from ...hydro import HydroParams, default_water
from ...model import joint_indices
from ...plant import Plant
from ...references.gait import TailGait, fit_tail_gait
from ...references.trajectories import StatefulReference
from ...sim.simulator import SimulationResult, Simulator
from ...vehicles.fish import TRAILING_EDGE
from ..paper.scenario import (
    check_sensing,
    check_vehicle,
    suite_estimator,
    tail_stations,
    vehicle_length,
)
from .cpg import GaitCommand, TailCPG, segments_into

# 1.1: guidance state sampled at the guidance rate; 1.2: integral LOS, per-path guidance
# defaults, the default lemniscate scaled from the fish's turn; 1.3: a suite with an IMU runs
# behind the EKF unless an estimator is named
SWIM_SCENARIO_VERSION = "1.3"
#: The tightest steady turn of the 0.5 m fish at the default bias limit (0.5 rad), measured
#: by a constant-bias run (tests/test_swim.py) [body lengths]: paths tighter than this are
#: refused.
MIN_TURN_RADIUS = 2.1
#: The default lemniscate's tightest turn, in multiples of :data:`MIN_TURN_RADIUS`.
LEMNISCATE_TURN_FACTOR = 2.0
#: Guidance gains of a path whose entry gives none (``options["guidance"]``): plain LOS.
DEFAULT_GUIDANCE = paths.PLAIN_LOS


def default_lemniscate_scale() -> float:
    """Body lengths per paper metre of the default lemniscate: its loop tips turn at
    :data:`LEMNISCATE_TURN_FACTOR` × :data:`MIN_TURN_RADIUS` body lengths."""
    unit = Lemniscate((0.0, 0.0), 1.0).min_radius()  # [paper m per unit scale]
    return LEMNISCATE_TURN_FACTOR * MIN_TURN_RADIUS / unit


@dataclass(frozen=True)
class SwimScenario:
    """Every setting of a free-swimming run.

    Attributes:
        vehicle: ``"fish"`` (0.5 m) or ``"paper-scale"`` (1.6 m).
        path: ``"line"``, ``"circle"`` or ``"lemniscate"``.
        controller: joint-level law, ``"tde"`` or ``"pd"``.
        duration: simulated time [s].
        dt_control: control period = TDE delay γ [s].
        plant_substeps: plant steps per control period.
        amplitude: trailing-edge amplitude command, half peak-to-peak [m] (default: the
            vehicle's gait, 0.05 m for the fish).
        speed: desired surge speed [body lengths/s].
        radius: circle radius [body lengths] (at least :data:`MIN_TURN_RADIUS`).
        lemniscate_scale: the paper's lemniscate (x = 0.4 sin s, y = 0.6 sin 2s [m]) scaled by
            this many body lengths per paper metre.  Default (None): the scale whose tightest
            turn, at the loop tips, is :data:`LEMNISCATE_TURN_FACTOR` times the fish's
            (:data:`MIN_TURN_RADIUS`), so that the paper's shape is swimmable: 129 body
            lengths per paper metre, a figure eight 52 by 77 body lengths across, a lap of
            674 body lengths.  (The earlier default, 12, had tips of 0.39 body lengths,
            which guidance could only cut.)
        lookahead: LOS lookahead Δ [body lengths] (default None: the path's, from its entry's
            ``options["guidance"]``; 3.5 on the line and circle, 2 on the lemniscate).
        cross_track_integral: σ of integral LOS (:class:`~biofish_pin.guidance.planar.LOSGuidance`;
            0: plain LOS; default None: the path's, 0.07 on the line and circle, 0 on the
            lemniscate, whose turns change sign).
        joint_bandwidth: natural frequency of the joint loops [rad/s] (TDE: K_P = ω², K_D = 2ω;
            PD: the same on the nominal effective inertia at rest).
        heading_gain, heading_integral, yaw_rate_gain: k_ψ [rad/rad], k_iψ [1/s], k_r
            [rad·s/rad] of the bias law (the integral removes the steady heading lag of a
            curved path; it is clamped while the bias saturates).
        bias_max: largest bias command [rad].
        speed_gain, speed_integral: k_u [Hz per m/s], k_i [Hz per m].
        frequency_range: [f_min, f_max] of the speed law [Hz].
        guidance_period: how often guidance updates the commands [s].
        nominal_scale: the joint-TDE nominal (every parameter × s, as the paper's 0.8).
        sensors, estimator, sensor_seed: what the joint law reads
            (:class:`~biofish_pin.tasks.paper.scenario.PaperScenario`; guidance reads the exact pose).
    """

    vehicle: str = "fish"
    path: str = "line"
    controller: str = "tde"
    duration: float = 30.0
    dt_control: float = 1e-3
    plant_substeps: int = 2
    amplitude: float | None = None
    speed: float = 0.4
    radius: float = 4.0
    lemniscate_scale: float | None = None
    lookahead: float | None = None
    cross_track_integral: float | None = None
    joint_bandwidth: float = 40.0
    heading_gain: float = 0.6
    heading_integral: float = 0.15
    yaw_rate_gain: float = 0.15
    bias_max: float = 0.5
    speed_gain: float = 4.0
    speed_integral: float = 2.0
    frequency_range: tuple[float, float] = (0.6, 3.0)
    guidance_period: float = 0.02
    nominal_scale: float = 0.8
    sensors: str = "ideal"
    estimator: str | None = None
    sensor_seed: int = 0
    version: str = SWIM_SCENARIO_VERSION

    def __post_init__(self) -> None:
        object.__setattr__(self, "vehicle", check_vehicle(self.vehicle))
        entry = paths.get(self.path)
        object.__setattr__(self, "path", entry.name)
        object.__setattr__(self, "controller", controllers.get(self.controller).name)
        if self.estimator is None:  # the suite's own (ekf behind an IMU)
            object.__setattr__(self, "estimator", suite_estimator(self.sensors))
        check_sensing(self.sensors, self.estimator, self.sensor_seed)
        guidance = {**DEFAULT_GUIDANCE, **entry.options.get("guidance", {})}
        for name, value in guidance.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(value))
        if self.lemniscate_scale is None:
            object.__setattr__(self, "lemniscate_scale", default_lemniscate_scale())
        for name in (
            "duration",
            "dt_control",
            "speed",
            "radius",
            "lemniscate_scale",
            "lookahead",
            "joint_bandwidth",
            "heading_gain",
            "bias_max",
            "guidance_period",
            "nominal_scale",
        ):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in (
            "yaw_rate_gain",
            "heading_integral",
            "speed_gain",
            "speed_integral",
            "cross_track_integral",
        ):
            object.__setattr__(
                self, name, check_positive(name, getattr(self, name), allow_zero=True)
            )
        if self.amplitude is not None:
            object.__setattr__(self, "amplitude", check_positive("amplitude", self.amplitude))
        n = self.plant_substeps
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 100:
            raise InvalidParameterError("plant_substeps", n, "an integer in 1..100")
        lo, hi = (float(x) for x in self.frequency_range)
        if not 0.0 < lo < hi:
            raise InvalidParameterError(
                "frequency_range", self.frequency_range, "0 < f_min < f_max [Hz]"
            )
        object.__setattr__(self, "frequency_range", (lo, hi))
        if self.path == "circle" and self.radius < MIN_TURN_RADIUS:
            raise InvalidParameterError(
                "radius",
                self.radius,
                f"a circle the fish can turn: radius >= {MIN_TURN_RADIUS} body lengths",
            )
        if self.path == "lemniscate" and 0.4 * cast(float, self.lemniscate_scale) < 2 * (
            MIN_TURN_RADIUS
        ):
            raise InvalidParameterError(
                "lemniscate_scale",
                self.lemniscate_scale,
                f"loops wider than the fish's tightest turn: scale >= "
                f"{2 * MIN_TURN_RADIUS / 0.4:g} body lengths per paper metre",
            )
        if self.guidance_period < self.dt_control:
            raise InvalidParameterError(
                "guidance_period",
                self.guidance_period,
                f"at least dt_control ({self.dt_control:g} s)",
            )

    @property
    def length(self) -> float:
        """Vehicle length [m]."""
        return vehicle_length(self.vehicle)

    def replace(self, **changes: Any) -> SwimScenario:
        """A copy with ``changes``, checked again."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """Every setting as JSON data, with the vehicle length ``length_m`` [m]."""
        d = dataclasses.asdict(self)
        d["frequency_range"] = list(self.frequency_range)
        d["length_m"] = self.length
        return d


def make_path(s: SwimScenario) -> Path:
    """The scenario's path from the reference registry, in metres, starting where the fish
    starts (the origin, heading +x)."""
    return paths.build(s.path, s)


def heading(q: np.ndarray) -> float:
    r"""The head's heading [rad]: the yaw :math:`\mathrm{atan2}(R_{10}, R_{00})` of its
    rotation, from the free-flyer quaternion ``q[3:7]`` (x, y, z, w; unit) in closed form."""
    x, y, z, w = q[3:7].tolist()
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def tail_segment(
    cpg: TailCPG, q: np.ndarray, v: np.ndarray, n: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CPG's next ``n`` tail samples, one every ``dt`` [s] (the CPG then ends ``n`` steps
    later), as joint references ``(n, nq)``, ``(n, nv)``, ``(n, nv)``; the head part is the
    measured head state ``(q, v)`` at the segment's start (the head is unactuated: no law
    tracks it)."""
    qr, vr, ar = tail_segments([cpg], q[None, :], v[None, :], n, dt)
    return qr[0], vr[0], ar[0]


def tail_segments(
    cpgs: Sequence[TailCPG], q: np.ndarray, v: np.ndarray, n: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`tail_segment` of many fish at once: ``q`` ``(B, nq)`` and ``v`` ``(B, nv)``
    their states, references ``(B, n, nq)``, ``(B, n, nv)``, ``(B, n, nv)`` (one product for
    CPGs of one oscillator and one compiled kernel, :func:`biofish_pin.tasks.swim.cpg.segments_into`)."""
    B = len(cpgs)
    qr = np.repeat(q[:, None, :], n, axis=1)
    vr = np.repeat(v[:, None, :], n, axis=1)
    ar = np.zeros((B, n, v.shape[1]))
    segments_into(cpgs, n, dt, qr, vr, ar, 7, 6)
    return qr, vr, ar


class SwimReference(StatefulReference):
    """Joint references from the CPG, commanded by LOS guidance (module docstring).

    Guidance runs every ``guidance_period``: from the measured state it updates the
    period means of surge speed, yaw rate and heading (first-order averages over one
    tail-beat period, sampled at the guidance rate), the LOS heading, the tail bias and the
    beat frequency; the CPG then makes the tail references up to the next update.  The head
    part of the reference is the measured head state at the update (the head is not tracked:
    it is unactuated).
    """

    def __init__(
        self, s: SwimScenario, model: pin.Model, cpg: TailCPG, path: Path, f0: float
    ) -> None:
        self.s, self.model, self.cpg, self.path, self.f0 = s, model, cpg, path, f0
        self.amplitude = cpg.initial.amplitude
        self.reset()

    def reset(self) -> None:
        # start from a straight tail at rest: the amplitude filter ramps the beat up smoothly
        self.cpg.reset(GaitCommand(self.f0, 0.0, 0.0))
        self.cpg.command(GaitCommand(self.f0, self.amplitude, 0.0))
        self.guidance = LOSGuidance(  # resolved from the path's entry in __post_init__
            self.path,
            cast(float, self.s.lookahead) * self.s.length,
            cast(float, self.s.cross_track_integral),
        )
        self.integral = self.psi_integral = 0.0
        self.u_bar = self.r_bar = 0.0
        self.heading = np.array([1.0, 0.0])
        self.log: dict[str, list] = {
            k: [] for k in ("t", "e", "chi_d", "psi", "u", "f", "A", "b", "s")
        }

    def segment(
        self, t: float, q: np.ndarray, v: np.ndarray, n: int, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, cpg = self.s, self.cpg
        h = n * dt  # time to the next update [s]
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        u = float(v[0])  # surge speed in the head frame [m/s]
        psi = heading(q)
        r = float((R @ v[3:6])[2])
        # period means: first-order averages over one tail-beat period, at the guidance rate
        alpha = min(1.0, h * max(cpg.current.frequency, 1e-3))
        self.u_bar += alpha * (u - self.u_bar)
        self.r_bar += alpha * (r - self.r_bar)
        self.heading += alpha * (np.array([math.cos(psi), math.sin(psi)]) - self.heading)
        psi_bar = math.atan2(self.heading[1], self.heading[0])
        chi_d, pp = self.guidance.update(q[:2], h)
        r_d = self.u_bar * self.path.curvature(pp.s)
        e_psi = wrap(chi_d - psi_bar)
        turn = (
            s.heading_gain * e_psi
            + s.heading_integral * self.psi_integral
            - s.yaw_rate_gain * (self.r_bar - r_d)
        )
        if abs(turn) < s.bias_max or turn * e_psi < 0:
            self.psi_integral += e_psi * h  # anti-windup
        bias = -float(np.clip(turn, -s.bias_max, s.bias_max))  # + bias turns to -psi
        lo, hi = s.frequency_range
        err = s.speed * s.length - self.u_bar
        f = self.f0 + s.speed_gain * err + s.speed_integral * self.integral
        if lo < f < hi or (f <= lo and err > 0) or (f >= hi and err < 0):
            self.integral += err * h  # anti-windup: no integration into a limit
        f = float(np.clip(f, lo, hi))
        cpg.command(GaitCommand(f, self.amplitude, bias))
        row = (t, pp.e, chi_d, psi_bar, self.u_bar, f, self.amplitude, bias, pp.s)
        for k, x in zip(self.log, row, strict=True):
            self.log[k].append(x)
        return tail_segment(cpg, q, v, n, dt)


@dataclass
class SwimSetup:
    """Everything built from a :class:`SwimScenario`."""

    scenario: SwimScenario
    robot: pin.RobotWrapper
    plant: Plant
    nominal: Plant
    gait: TailGait
    cpg: TailCPG
    path: Path
    reference: StatefulReference
    actuator: Actuator
    q0: np.ndarray
    v0: np.ndarray

    #: indices in ``v`` of the tail joints (every joint after the free-flyer base)
    tail: np.ndarray
    #: the frame at the fin's trailing edge (the sidecar's ``[fin] frame``)
    fin_frame: str = TRAILING_EDGE

    @property
    def actuated(self) -> np.ndarray:
        """The coordinates the joint-level laws control: the tail joints."""
        return self.tail

    @property
    def nominal_inertia(self) -> Plant:
        """TDE's M̄ source: the nominal plant (its Schur complement at the tail joints)."""
        return self.nominal

    def gains(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Default ``(kp, kd)`` of a built-in joint law at the ``joint_bandwidth`` ω.

        ``"tde"``: ω², 2ω [1/s², 1/s] on the tail joints; ``"pd"``: the same bandwidth on the
        nominal effective joint inertia at rest [N·m/rad, N·m·s/rad]; zero on the head.
        """
        w = self.scenario.joint_bandwidth
        n = len(self.tail)
        if name == "tde":
            return np.r_[np.zeros(6), np.full(n, w * w)], np.r_[np.zeros(6), np.full(n, 2.0 * w)]
        if name == "pd":
            probe = TDEController(
                self.robot.model,
                kp=1.0,
                kd=1.0,
                dt=self.scenario.dt_control,
                inertia=self.nominal,
                actuated=self.tail,
            )
            d = np.diag(probe.effective_inertia(self.nominal.augmented_mass_matrix(self.q0)))
            return np.r_[np.zeros(6), w * w * d], np.r_[np.zeros(6), 2.0 * w * d]
        raise InvalidParameterError(
            "controller", name, "a joint-level law for free swimming (the head is unactuated)"
        )

    def controller(self, name: str | None = None, **params: Any) -> Controller:
        """The registered law ``name`` (default: the scenario's) at the tail joints, behind
        the scenario's sensors and estimator unless they are ``"ideal"``."""
        from ...sensing.stage import sense

        s = self.scenario
        law = controllers.build(name or s.controller, self, **params)
        return sense(
            law,
            s.sensors,
            s.estimator,
            dt=s.dt_control,
            current=self.plant.fluid.current,
            seed=s.sensor_seed,
        )

    def simulator(self, controller: str | Controller | None = None, **options: Any) -> Simulator:
        """The swim loop under ``controller`` (a registered name, an instance, or None: the
        scenario's), with guidance every ``guidance_period``."""
        s = self.scenario
        ctrl = controller if isinstance(controller, Controller) else self.controller(controller)
        options.setdefault("log_lemma1", False)
        options.setdefault("guidance_period", s.guidance_period)
        return Simulator(
            self.plant,
            ctrl,
            self.reference,
            dt_control=s.dt_control,
            dt_plant=s.dt_control / s.plant_substeps,
            actuator=self.actuator,
            **options,
        )


def build_swim(s: SwimScenario | None = None, params: HydroParams | None = None) -> SwimSetup:
    """Build the plant, nominal, CPG, path and guidance of a swim scenario.

    Args:
        params: hydrodynamic parameters of the true vehicle (default: the vehicle's own, from
            its sidecar), for the same links; the nominal is ``nominal_scale`` times them.

    Raises:
        InvalidParameterError: a vehicle without a tail fin, a gait or tail joints, or
            ``params`` for other links than the vehicle's.
    """
    s = s or SwimScenario()
    if not isinstance(s, SwimScenario):
        raise InvalidParameterError("scenario", type(s).__name__, "a SwimScenario")
    vehicle = vehicles.resolve(s.vehicle, root="freeflyer")
    L = vehicle.length
    if params is None:
        params = vehicle.params
    elif not isinstance(params, HydroParams) or params.link_names != vehicle.params.link_names:
        raise InvalidParameterError(
            "params",
            getattr(params, "link_names", params),
            f"HydroParams of the vehicle's links {vehicle.params.link_names}",
        )
    robot = vehicle.robot
    model = robot.model
    fin_frame = params.require_fin().frame
    plant = Plant(robot, default_water(params))
    nominal = Plant(
        vehicle.nominal(s.nominal_scale).robot, default_water(params.scaled(s.nominal_scale))
    )
    gait = fit_tail_gait(params.require_gait(), L, tail_stations(robot, fin_frame))
    iq, iv = joint_indices(model)
    limits = model.upperPositionLimit[iq]
    A = s.amplitude if s.amplitude is not None else params.require_gait().tip_amplitude
    cpg = TailCPG(
        gait,
        params.require_gait().tip_amplitude,
        limits,
        max_frequency=s.frequency_range[1],
        command=GaitCommand(gait.frequency, A, 0.0),
    )
    actuator = Actuator.from_model(model, base_limit=np.inf)
    actuator = Actuator(model.nv, limits=actuator.limits, passive=np.arange(6))
    path = make_path(s)
    ref = SwimReference(s, model, cpg, path, gait.frequency)
    q0 = pin.neutral(model)
    return SwimSetup(
        s,
        robot,
        plant,
        nominal,
        gait,
        cpg,
        path,
        ref,
        actuator,
        q0,
        np.zeros(model.nv),
        np.array(iv),
        fin_frame,
    )


@dataclass
class SwimOutcome:
    """A swim run: its result, guidance log, metrics, and whether it diverged."""

    setup: SwimSetup
    result: SimulationResult
    log: dict
    metrics: dict
    diverged: bool = False
    divergence: str | None = None


def fin_positions(model: pin.Model, Q: np.ndarray, frame: str = TRAILING_EDGE) -> np.ndarray:
    """World positions of the fin's trailing edge (``frame``) along a trajectory ``(N, 3)``
    [m]."""
    data = model.createData()
    fid = model.getFrameId(frame)
    out = np.empty((len(Q), 3))
    for i, q in enumerate(Q):
        pin.framesForwardKinematics(model, data, q)
        out[i] = data.oMf[fid].translation
    return out


def excursion_pp(t: np.ndarray, P: np.ndarray, f: float) -> float:
    """Mean peak-to-peak lateral excursion per beat of a planar track ``P`` ``(N, 2)`` [m]
    sampled at uniform times ``t`` [s], oscillating at ``f`` [Hz].

    The mean track is the centred moving average of ``P`` over one period: it removes the
    oscillation whatever its phase, and follows a curved or accelerating swim.  The lateral
    signal is the deviation from it across the mean track's direction; its peak-to-peak is
    averaged over the whole beats inside the window.  (Removing a straight line fitted over
    each single beat, as before, biased A by 7–11 %: over exactly one period the fitted slope
    follows the oscillation's phase.)
    """
    t, P = np.asarray(t, dtype=float), np.asarray(P, dtype=float)
    if len(t) < 3:
        return math.nan
    dt = float(t[1] - t[0])
    w = int(round(1.0 / (f * dt)))
    if w < 8 or len(t) < 2 * w:
        return math.nan
    kernel = np.ones(w) / w
    mean = np.column_stack([np.convolve(P[:, i], kernel, mode="valid") for i in range(2)])
    lo = w // 2  # sample of P at the centre of the first window
    dev = P[lo : lo + len(mean)] - mean
    tangent = np.gradient(mean, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    lat = dev[:, 0] * -tangent[:, 1] + dev[:, 1] * tangent[:, 0]
    beats = len(lat) // w
    out = [float(np.ptp(lat[k * w : (k + 1) * w])) for k in range(beats)]
    return float(np.mean(out)) if out else math.nan


def trailing_edge_excursion(
    model: pin.Model, t: np.ndarray, Q: np.ndarray, f: float, frame: str = TRAILING_EDGE
) -> float:
    """Mean peak-to-peak lateral excursion of the trailing edge per tail beat [m]
    (:func:`excursion_pp` of its world-frame track): the wake width that the Strouhal number
    St = f·A/U uses (head recoil included, as in a real fish)."""
    return excursion_pp(t, fin_positions(model, Q, frame)[:, :2], f)


def swim_metrics(setup: SwimSetup, result: SimulationResult, log: dict) -> dict:
    """The JSON figures of ``biofish swim`` (keys of the issue; module docstring of cli)."""
    s, model = setup.scenario, setup.robot.model
    L = s.length
    t = result.t
    steady = t >= t[-1] - max(t[-1] / 3.0, 2.0)  # the last third (at least 2 s)
    e = np.asarray(log["e"])
    te = np.asarray(log["t"])
    e_st = e[te >= te[-1] - max(te[-1] / 3.0, 2.0)]
    xy = result.q[:, :2]
    dist = np.sum(np.linalg.norm(np.diff(xy[steady], axis=0), axis=1))
    U = float(dist / (t[steady][-1] - t[steady][0]))
    f_mean = float(np.mean(np.asarray(log["f"])[te >= te[-1] - max(te[-1] / 3.0, 2.0)]))
    A_pp = trailing_edge_excursion(
        model, result.t[steady], result.q[steady], f_mean, setup.fin_frame
    )
    tau, tail = result.tau, setup.tail
    power = np.sum(np.abs(tau[:, tail] * result.v[:, tail]), axis=1)  # mechanical, no regeneration
    mass = sum(i.mass for i in model.inertias)
    energy = float(np.trapezoid(power[steady], t[steady]))
    cot = energy / (mass * 9.81 * dist) if dist > 0 else math.nan
    limit = float(np.min(setup.actuator.limits[tail]))
    laps = 0
    if setup.path.period is not None:
        laps = int(abs(log["s"][-1] - log["s"][0]) // setup.path.period)
    z = result.q[:, 2]
    rpy = np.array(
        [pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix()) for q in result.q[steady]]
    )
    return {
        "cross_track_rms_m": float(np.sqrt(np.mean(e_st**2))),
        "cross_track_max_m": float(np.max(np.abs(e_st))),
        "mean_speed_m_s": U,
        "mean_speed_body_lengths_s": U / L,
        "tail_beat_frequency_hz": f_mean,
        "trailing_edge_excursion_pp_m": A_pp,
        "strouhal": f_mean * A_pp / U if U > 0 else math.nan,
        "cost_of_transport": cot,
        "joint_tracking_rms_rad": float(np.sqrt(np.mean(result.error[steady][:, tail] ** 2))),
        "peak_tail_torque_nm": float(np.max(np.abs(tau[:, tail]))),
        "torque_limit_nm": limit,
        "base_tau_max_abs": float(np.max(np.abs(tau[:, :6]))),
        "completed_laps": laps,
        "depth_excursion_m": float(np.ptp(z)),
        "max_roll_rad": float(np.max(np.abs(rpy[:, 0]))),
        "max_pitch_rad": float(np.max(np.abs(rpy[:, 1]))),
        "steady_window_s": float(t[steady][-1] - t[steady][0]),
    }


#: Shortest swim :func:`run_swim` measures [s]: the metrics' steady window is the last third
#: of the run (at least 2 s) and holds whole tail beats (0.6 Hz at the slowest).
MIN_SWIM_DURATION = 6.0


def run_swim(s: SwimScenario | None = None, *, log_every: int = 10) -> SwimOutcome:
    """Run a swim scenario; divergence is recorded, not raised.

    Raises:
        InvalidParameterError: a duration shorter than :data:`MIN_SWIM_DURATION`.
    """
    if s is not None and s.duration < MIN_SWIM_DURATION:
        raise InvalidParameterError(
            "duration",
            s.duration,
            f"at least {MIN_SWIM_DURATION:g} s for the swim metrics (their steady window is the "
            "last third of the run, at least 2 s, of whole tail beats)",
        )
    setup = build_swim(s)
    ref = setup.reference
    assert isinstance(ref, SwimReference)  # build_swim's own
    sim = setup.simulator(log_every=log_every)
    try:
        res = sim.run(setup.q0, setup.v0, setup.scenario.duration, progress=False)
        return SwimOutcome(setup, res, ref.log, swim_metrics(setup, res, ref.log))
    except SimulationDiverged as err:
        return SwimOutcome(setup, err.result, ref.log, {}, True, str(err))
