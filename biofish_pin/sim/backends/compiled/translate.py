"""Plants, force models, currents, actuators and controllers as the compiled core's numbers.

The force models and the controllers are translated by the translator of their registry
entry (:mod:`biofish_pin.hydro.registry`, :mod:`biofish_pin.control.registry`), looked up by exact
class: a part without one (a user's own, a subclass of a built-in) has no compiled form here
and :class:`~biofish_pin.exceptions.BackendError` says so.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
import pinocchio as pin

from ....actuator import Actuator
from ....actuators import (
    Allocator,
    ControlFin,
    CurveThruster,
    JointMotorModel,
    Propeller,
    QuadraticThruster,
    ThrustActuator,
)
from ....control import registry as controllers
from ....control.base import Controller
from ....exceptions import BackendError, InvalidParameterError
from ....hydro import SinusoidalCurrent, UniformCurrent
from ....hydro import registry as force_models
from ....hydro.base import checked_force, checked_mass
from ....plant import Plant
from ....sensing.stage import SensedController
from ._ext import require
from .sensing import sensing_spec, stage_problem

#: The joints the core builds, by Pinocchio's short name: the core's ``JointType`` names
#: (the unaligned ones carry their axis; a composite carries its joints).
JOINT_TYPES = {
    "JointModelFreeFlyer": "FREE_FLYER",
    "JointModelRX": "REVOLUTE_X",
    "JointModelRY": "REVOLUTE_Y",
    "JointModelRZ": "REVOLUTE_Z",
    "JointModelPX": "PRISMATIC_X",
    "JointModelPY": "PRISMATIC_Y",
    "JointModelPZ": "PRISMATIC_Z",
    "JointModelRUBX": "REVOLUTE_UNBOUNDED_X",
    "JointModelRUBY": "REVOLUTE_UNBOUNDED_Y",
    "JointModelRUBZ": "REVOLUTE_UNBOUNDED_Z",
    "JointModelRevoluteUnaligned": "REVOLUTE_UNALIGNED",
    "JointModelPrismaticUnaligned": "PRISMATIC_UNALIGNED",
    "JointModelSpherical": "SPHERICAL",
    "JointModelPlanar": "PLANAR",
    "JointModelTranslation": "TRANSLATION",
    "JointModelComposite": "COMPOSITE",
}
#: Plant integrators, by the simulator's name.
INTEGRATORS = {"semi_implicit": 0, "rk4": 1}


#: The Euler root of :func:`biofish_pin.model.load_description` (``root="euler"``), the only composite
#: joint the core builds.
EULER_ROOT = (
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelRZ",
    "JointModelRY",
    "JointModelRX",
)


def _is_euler_root(joint: Any) -> bool:
    """True for the Euler root of :func:`biofish_pin.model.root_joint_model` (the paper's coordinates)."""
    c = joint.extract()
    return tuple(j.shortname() for j in c.joints) == EULER_ROOT and all(
        p.isIdentity() for p in c.jointPlacements
    )


def _joint(joint: Any, where: str) -> dict:
    """The type (and axis, or children) of one Pinocchio joint."""
    name = joint.shortname()
    if name not in JOINT_TYPES:
        raise BackendError(where, f"joint type {name}")
    if name == "JointModelComposite":
        if _is_euler_root(joint):
            return {"type": "EULER_ROOT"}
        c = joint.extract()
        children = []
        for k, (sub, placement) in enumerate(zip(c.joints, c.jointPlacements, strict=True)):
            child = _joint(sub, f"{where}[{k}]")
            child["placement"] = np.array(placement.homogeneous)
            children.append(child)
        return {"type": "COMPOSITE", "children": children}
    out: dict[str, Any] = {"type": JOINT_TYPES[name]}
    if name.endswith("Unaligned"):
        out["axis"] = np.array(joint.extract().axis, dtype=float)
    return out


#: The largest model the core builds (its vectors live on the stack: ``MAX_DOF`` in core.hpp).
MAX_NV, MAX_NQ = 31, 32


def _joints(model: pin.Model) -> list[dict]:
    if model.nv > MAX_NV or model.nq > MAX_NQ:
        raise BackendError(
            model.name or "the model",
            f"nv={model.nv}, nq={model.nq}: the core handles nv <= {MAX_NV}, nq <= {MAX_NQ}",
        )
    joints = []
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        joints.append(
            dict(
                _joint(model.joints[i], model.names[i]),
                parent=int(model.parents[i]),
                placement=np.array(model.jointPlacements[i].homogeneous),
                mass=float(inertia.mass),
                lever=np.array(inertia.lever),
                inertia=np.array(inertia.inertia),
            )
        )
    return joints


def current_spec(current: Any) -> dict:
    """The compiled core's numbers of a uniform or sinusoidal current [m/s, rad/s]."""
    if type(current) is UniformCurrent:
        return {
            "current_mean": np.array(current.velocity(0.0)),
            "current_amp": np.zeros(3),
            "current_omega": 0.0,
        }
    if type(current) is SinusoidalCurrent:
        return {
            "current_mean": np.array(current.mean),
            "current_amp": np.array(current.amplitude),
            "current_omega": float(current.omega),
        }
    raise BackendError(current, "only UniformCurrent and SinusoidalCurrent are compiled")


_FLAGS = ("restoring", "added_mass", "damping", "lighthill", "froude_krylov", "disturbance")


def external_models(plant: Plant) -> list:
    """The enabled force models of ``plant`` with no compiled translator (a user's own, a
    subclass of a built-in): they run in Python once per plant evaluation of the core."""
    if plant.water is None:
        return []
    return [m for m in plant.water.models() if m.enabled and force_models.translator_of(m) is None]


def _callbacks(plant: Plant, models: list) -> tuple[Any, Any]:
    """The core's callbacks of the external models: ``force(q, v, t) -> Q0`` [N, N·m] and
    ``mass(q) -> M_f`` [kg, kg·m, kg·m²] (None without added mass), on a fluid context of
    their own, updated as the Python plant updates its own."""
    ctx = plant.fluid.clone()
    nv = plant.nv

    def force(q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
        ctx.update(q, v, t)
        out = np.zeros(nv)
        for m in models:
            out += checked_force(m, m.force(ctx, t), nv)
        return out

    def mass(q: np.ndarray) -> np.ndarray | None:
        ctx.update_jacobians(q)
        total = None
        for m in models:
            M = checked_mass(m, m.mass(ctx), nv)
            if M is not None:
                total = M if total is None else total + M
        return total

    return force, mass


def water_spec(plant: Plant) -> dict | None:
    """The water of ``plant`` as the core's ``WaterSpec`` (None: a dry plant); the models with
    no compiled translator are left out (:func:`external_models`)."""
    if plant.water is None:
        return None
    ctx = plant.fluid
    n = ctx.n_links
    w: dict[str, Any] = dict.fromkeys(_FLAGS, False)
    w.update(disturbance_state=0, k1=0.0, k2=0.0, k3=0.0, omega=0.0, fins=[])
    seen: set[type] = set()
    for m in plant.water.models():
        if not m.enabled:
            continue
        translate = force_models.translator_of(m)
        if translate is None:  # a user's model, or a subclass that may change the physics
            continue
        entry = force_models.registry.for_class(type(m))
        if type(m) in seen and not (entry and entry.options.get("repeatable")):
            raise BackendError(m, "the same force model twice")
        seen.add(type(m))
        translate(m, w, ctx)
    volumes = w.pop("volumes", np.zeros(n))
    MA = w.pop("MA", np.zeros((n, 6, 6)))
    Dl, Dq = w.pop("Dl", np.zeros((n, 6))), w.pop("Dq", np.zeros((n, 6)))
    zero = np.zeros((n, 6, 6))
    Xl, Xq, Du = w.pop("Xl", zero), w.pop("Xq", zero), w.pop("Du", zero)
    decay = w.pop("decay", np.zeros((n, 6)))
    w["density"] = float(w.get("density", 1000.0))
    w["links"] = [
        {
            "frame": force_models.frame_spec(ctx.model, ctx.center_ids[k]),
            "volume": float(volumes[k]),
            "added_mass": MA[k],
            "linear_damping": Dl[k],
            "quadratic_damping": Dq[k],
            "linear_coupling": Xl[k],
            "quadratic_coupling": Xq[k],
            "speed_damping": Du[k],
            "linear_damping_decay": decay[k],
        }
        for k in range(n)
    ]
    w.update(current_spec(ctx.current))
    return w


def plant_spec(plant: Plant) -> dict:
    """The numbers that define ``plant`` for the compiled core."""
    model = plant.model
    return {
        "joints": _joints(model),
        "gravity": np.array(model.gravity.linear),
        "water": water_spec(plant),
    }


_CACHE: weakref.WeakKeyDictionary[Plant, Any] = weakref.WeakKeyDictionary()

#: Test hooks of the core: each number breaks one compiled term on purpose, so the tests can
#: show that a broken fast term fails them (``compiled_plant(plant, broken_term=k)``).
BROKEN_TERMS = {
    1: "added-mass Coriolis sign",
    2: "quadratic damping",
    3: "Lighthill w ω×n term",
    4: "buoyancy",
    5: "Froude–Krylov frame",
    6: "disturbance sign(x)",
    7: "fin virtual mass",
    14: "gravity term of the frame accelerations from the nonLinearEffects pass",
    15: "the joint placements' translation in the composite-inertia pass",
    16: "quadratic coupling of damping",
    17: "the entries of C_A that munk_moment=false removes (left in)",
    18: "sign of the hull's lift",
    19: "yaw moment of the cross-flow drag",
    20: "the linear damping's decay with speed",
    21: "the stall of a LiftDrag surface (linear past it)",
    22: "the frames' offsets when their added and virtual mass move to their joints",
}
#: Test hooks that break the controller side of the core (the plant is unchanged): 8 through
#: ``compiled_plant(plant, broken_term=8)``, the others as ``"broken_term"`` in a controller's
#: translated numbers (``tests/test_tde_family.py``).
BROKEN_CONTROL_TERMS = {
    8: "fluid part of a TDE nominal M̄ taken from the plant's own pass",
    9: "sign of the sliding-mode switch (tde_smc)",
    10: "adaptive gain's fall inside the vicinity (tde_asmc)",
    11: "super-twisting integral term (tde_sta)",
    12: "terminal sliding equivalent term's exponent (tde_ntsm)",
    13: "normalisation of the M̄-scale gradient (tde_adaptive)",
    14: "the M̄ scale left out of Lemma 1's margin |r − 1| of a proportional nominal",
}


def compiled_plant(plant: Plant, *, broken_term: int = 0) -> Any:
    """The compiled twin of ``plant`` (built once per plant and cached).

    Args:
        broken_term: a key of :data:`BROKEN_TERMS`, or 8 of :data:`BROKEN_CONTROL_TERMS`
            (tests only; 0: the real plant).
    """
    core = require()
    if not isinstance(plant, Plant):
        raise InvalidParameterError("plant", type(plant).__name__, "a biofish_pin.Plant")
    if broken_term:
        known = [*BROKEN_TERMS, 8]
        if broken_term not in known:
            raise InvalidParameterError("broken_term", broken_term, f"one of {known}")
        spec = plant_spec(plant)
        if spec["water"] is not None:
            spec["water"]["broken_term"] = int(broken_term)
        ext = external_models(plant)
        return core.Plant(core_plant_spec(spec), *(_callbacks(plant, ext) if ext else ()))
    cp = _CACHE.get(plant)
    if cp is None:
        ext = external_models(plant)
        cp = core.Plant(
            core_plant_spec(plant_spec(plant)), *(_callbacks(plant, ext) if ext else ())
        )
        _CACHE[plant] = cp
    return cp


_CONTROLLER_DEFAULTS: dict[str, float] = {"delay_steps": 1, "estimator": 0, "alpha": 1.0, "dt": 1.0}


def controller_spec(ctrl: Controller, n_steps: int) -> dict:
    """The numbers that define a controller with a compiled translator for the core.

    Raises:
        BackendError: the controller's class has no compiled translator, or this instance
            has no compiled form (e.g. a callable M̄).
    """
    if type(ctrl) is SensedController:  # the law, and the stage in front of it
        problem = stage_problem(ctrl)
        if problem is not None:
            raise BackendError(ctrl, problem)
        spec = _law_spec(ctrl.law, n_steps, behind_stage=True)
        current = ctrl.probe.current
        spec["sensing"] = {
            **sensing_spec(ctrl, n_steps),
            **({} if current is None else current_spec(current)),
        }
        return spec
    return _law_spec(ctrl, n_steps)


def _law_spec(ctrl: Controller, n_steps: int, behind_stage: bool = False) -> dict:
    translate = controllers.translator_of(ctrl)
    if translate is None:
        raise BackendError(ctrl, f"{type(ctrl).__name__} has no compiled translator")
    # the translator's numbers, matrices and plants over the defaults (not all floats)
    spec: dict[str, Any] = {**_CONTROLLER_DEFAULTS, **translate(ctrl, n_steps)}
    if "unsupported" in spec:
        raise BackendError(ctrl, str(spec["unsupported"]))
    if spec.pop("provided_acceleration", False) and not behind_stage:
        raise BackendError(ctrl, "an acceleration given from outside a sensing stage")
    spec["inertia_mode"] = 1 if spec.get("inertia") is not None else 0
    nominal = spec.get("nominal")
    if isinstance(nominal, Plant):
        spec["nominal"] = compiled_plant(nominal)
    return spec


def has_compiled_controller(ctrl: Controller) -> bool:
    """True when ``ctrl`` runs inside the core (else it runs in Python over the core)."""
    try:
        controller_spec(ctrl, 1)
    except BackendError:
        return False
    return True


#: The thrust models with a compiled form, by their code in the core (cpp/core.hpp).
THRUST_KINDS = {
    JointMotorModel: 0, QuadraticThruster: 1, CurveThruster: 2, ControlFin: 3, Propeller: 4,
}  # fmt: skip


def _flow_rows(models: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Each fin's and propeller's point, axis and chord (9 numbers) and its parameters, in
    the core's columns (cpp/core.hpp: ActuatorSpec.flow_frame, flow_params)."""
    m = len(models)
    frame, params = np.zeros((m, 9)), np.zeros((m, 12))
    for i, mo in enumerate(models):
        if isinstance(mo, ControlFin):
            frame[i] = np.r_[mo.position, mo.axis, mo.chord]
            k = 0.5 * mo.fluid_density * mo.area * mo.lift_slope
            params[i, :3] = (k, mo.max_deflection, float(mo.flow == "local"))
        elif isinstance(mo, Propeller):
            frame[i] = np.r_[mo.position, mo.axis, np.zeros(3)]
            params[i] = (
                mo.diameter, mo.kt0, mo.kq0, mo.kt_max, mo.kq_max, mo.j_max, mo.max_rpm,
                mo.thrust_deduction, mo.wake_fraction, mo.torque_factor, mo.fluid_density,
                float(mo.advance == "speed"),
            )  # fmt: skip
    return frame, params


def thrust_spec(act: ThrustActuator, broken: int = 0) -> dict:
    """The allocation and actuator dynamics of ``act`` for the compiled core (``broken``:
    tests only, 1 no lag, 2 no redistribution, 3 the curve not inverted, 4 a fin's induced
    drag left out, 5 a propeller's shaft torque left out)."""
    models = act.models
    if type(act.allocator) is not Allocator:
        raise BackendError(act.allocator, "an allocation without a compiled form (only pinv)")
    for m in models:
        if type(m) not in THRUST_KINDS:
            raise BackendError(m, "a thrust model without a compiled form")
    empty = np.zeros(0)

    flow_frame, flow_params = _flow_rows(models)

    def per(fn: Any) -> list[np.ndarray]:
        return [np.asarray(fn(m), dtype=float) if isinstance(m, CurveThruster) else empty
                for m in models]  # fmt: skip

    return {
        "B": np.array(act.B, dtype=float),
        "B_alloc": (
            np.zeros((0, 0)) if act.directions is None else np.array(act.allocator.B, dtype=float)
        ),
        "lower": np.array(act.allocator.lower, dtype=float),
        "upper": np.array(act.allocator.upper, dtype=float),
        "winv": np.array(act.allocator.winv, dtype=float),
        "kind": [THRUST_KINDS[type(m)] for m in models],
        "gain": np.array([getattr(m, "k", 0.0) for m in models], dtype=float),
        "lag": np.array([getattr(m, "time_constant", 0.0) for m in models], dtype=float),
        "cmd_min": np.array([m.min_output for m in models], dtype=float),
        "cmd_max": np.array([m.max_output for m in models], dtype=float),
        "curve_u": per(lambda m: m.u),
        "curve_f": per(lambda m: m.thrust),
        "inv_pos_f": per(lambda m: m.inverse_positive[0]),
        "inv_pos_u": per(lambda m: m.inverse_positive[1]),
        "inv_neg_f": per(lambda m: m.inverse_negative[0]),
        "inv_neg_u": per(lambda m: m.inverse_negative[1]),
        "flow_frame": flow_frame,
        "flow_params": flow_params,
        "broken": int(broken),
    }


def actuator_spec(act: Actuator) -> dict:
    """The numbers that define an actuator for the compiled core (an
    :class:`~biofish_pin.actuator.Actuator`, or a
    :class:`~biofish_pin.actuators.ThrustActuator`: its allocation and thrust models)."""
    if type(act) is ThrustActuator:
        nv = act.nv
        return {
            "limits": np.full(nv, np.inf),
            "rate_limit": np.full(nv, np.inf),
            "time_constant": 0.0,
            "passive": np.zeros(nv),
            **thrust_spec(act, getattr(act, "broken_term", 0)),
        }
    if type(act) is not Actuator:
        raise BackendError(act, "a subclass of Actuator")
    return {
        "limits": np.array(act.limits, dtype=float),
        "rate_limit": np.array(act.rate_limit, dtype=float),
        "time_constant": float(act.time_constant or 0.0),
        "passive": act.passive.astype(float),
    }


# ---------------------------------------------------------------- the core's bound specs
# The dicts above are the numbers of each part; the core takes them as the typed classes of
# cpp/core.hpp (bound in cpp/bindings.cpp), so a wrong type fails at the assignment.


def _struct(cls: Any, values: dict) -> Any:
    obj = cls()
    for key, value in values.items():
        setattr(obj, key, value)
    return obj


def _joint_struct(core: Any, j: dict) -> Any:
    values = dict(j, type=core.JointType[j["type"]])
    if "children" in values:
        values["children"] = [_joint_struct(core, c) for c in j["children"]]
    return _struct(core.JointSpec, values)


def core_plant_spec(spec: dict) -> Any:
    """The core's ``PlantSpec`` of :func:`plant_spec`'s numbers."""
    core = require()
    ps = core.PlantSpec()
    ps.joints = [_joint_struct(core, j) for j in spec["joints"]]
    ps.gravity = spec["gravity"]
    w = spec["water"]
    if w is not None:
        ws = core.WaterSpec()
        for key, value in w.items():
            if key == "links":
                value = [
                    _struct(core.LinkSpec, dict(link, frame=_struct(core.FrameSpec, link["frame"])))
                    for link in value
                ]
            elif key in ("fins", "surfaces"):
                cls = core.FinSpec if key == "fins" else core.SurfaceSpec
                value = [
                    _struct(cls, dict(f, frame=_struct(core.FrameSpec, f["frame"]))) for f in value
                ]
            elif key == "disturbance_state":
                value = core.DisturbanceState(value)
            setattr(ws, key, value)
        ws.present = True
        ps.water = ws
    return ps


def core_member(
    controller: dict | None,
    actuator: dict,
    run: dict,
    q0: np.ndarray,
    v0: np.ndarray,
    water: dict | None = None,
) -> Any:
    """The core's ``Member``: the specs of one closed loop (``controller`` None: a law that
    runs in Python), its initial state and, when it has one, its water override."""
    core = require()
    m = core.Member()
    if controller is not None:
        c = dict(controller)
        noise_q, noise_v = c.pop("noise_q", None), c.pop("noise_v", None)
        c["kind"] = core.ControllerKind(c["kind"])
        c["estimator"] = core.Estimator(c["estimator"])
        if c.get("inertia") is None:
            c.pop("inertia", None)
        if c.get("nominal") is None:
            c.pop("nominal", None)
        if c.get("actuated") is None:
            c.pop("actuated", None)
        sensing = c.pop("sensing", None)
        m.controller = _struct(core.ControllerSpec, c)
        if sensing is not None:
            m.controller.sensing = core_sensing_spec(sensing)
        m.noise_q, m.noise_v = noise_q, noise_v
    m.actuator = _struct(core.ActuatorSpec, actuator)
    m.run = _struct(core.RunSpec, dict(run, integrator=core.Integrator(run["integrator"])))
    m.q0, m.v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
    if water is not None:
        m.water = _struct(core.WaterOverride, dict(water, set=True))
    return m


def core_sensing_spec(spec: dict) -> Any:
    """The core's ``SensingSpec`` of :func:`~.sensing.sensing_spec`'s numbers."""
    core = require()
    ss = core.SensingSpec()
    for key, value in spec.items():
        if key == "frames":
            value = [_struct(core.FrameSpec, f) for f in value]
        elif key == "sensors":
            sensors = []
            for sensor in value:
                d = dict(sensor)
                uniforms, draws = d.pop("uniforms"), d.pop("draws")
                obj = _struct(core.SensorSpec, dict(d, kind=core.SensorKind(d["kind"])))
                obj.set_draws(uniforms, draws, draws.shape[0], draws.shape[1])
                sensors.append(obj)
            value = sensors
        elif key == "estimator":
            value = core.EstimatorKind(value)
        setattr(ss, key, value)
    return ss


def core_log(out: dict[str, np.ndarray]) -> Any:
    """The core's ``Log`` over the preallocated arrays of a run."""
    return require().Log(**out)
