"""A vehicle: a robot description, its water, its floating base, its actuators and sources.

:class:`Vehicle` is what every other layer reads instead of a hard-wired fish: the model
(Pinocchio), the hydrodynamic parameters keyed by the description's own link names
(:class:`~biofish_pin.hydro.HydroParams`), the base frame, the reference length, the
actuators and where each number comes from. :func:`from_description` builds one from a URDF
and its sidecar after checking that the two describe the same links
(:func:`check_sidecar`).
"""

from __future__ import annotations

import dataclasses
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin

from .. import actuators as _actuators
from .._validation import check_positive
from ..actuators import (
    CurveThruster,
    JointMotorModel,
    QuadraticThruster,
    ThrustActuator,
    ThrustModel,
)
from ..exceptions import InvalidParameterError, ModelLoadError
from ..fileio import read_text_file
from ..hydro import (
    Current,
    ForceModelSum,
    HydroParams,
    UniformCurrent,
    default_water,
    load_hydro_params,
)
from ..hydro.lift_drag import LiftDrag, LiftDragSurface
from ..model import (
    ROOT_JOINT,
    ROOTS,
    base_frame_id,
    load_description,
    scale_inertias,
    scaled_description_xml,
    total_mass,
)
from ..plant import Plant
from .actuation import FlowActuator, JointMotor, Thruster
from .sdf import read_sdf, write_sdf


def link_masses(xml: str) -> dict[str, float]:
    """Each link's ``<inertial><mass>`` [kg] in a URDF text (0 for a link without one)."""
    root = ET.fromstring(xml)
    out = {}
    for link in root.iter("link"):
        mass = link.find("inertial/mass")
        out[link.get("name", "")] = float(mass.get("value", 0.0)) if mass is not None else 0.0
    return out


#: The keys of a sidecar's ``[[thrusters]]`` table (``name``, ``link``, ``position`` and
#: ``direction`` are required).
THRUSTER_KEYS = (
    "name", "link", "position", "direction", "model", "time_constant", "thrust_coefficient",
    "propeller_diameter", "fluid_density", "min_command", "max_command",
)  # fmt: skip

#: The thrust models a sidecar's thruster may name.
THRUST_MODELS = ("thruster", "t200")


def sidecar_thrusters(path: Path, raw: dict[str, Any], links: set[str]) -> tuple[Thruster, ...]:
    """The ``[[thrusters]]`` of a sidecar: each on a link of the description, at ``position``
    [m] in the link frame, pushing along ``direction`` (normalised), with its thrust model.

    Raises:
        ModelLoadError: an unknown key or model, a missing entry, a link the description
            lacks, a zero direction or two thrusters of one name, naming it.
    """
    tables = raw.get("thrusters", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ModelLoadError(path, "[[thrusters]] must be an array of tables")
    out: list[Thruster] = []
    for i, t in enumerate(tables):
        where = f"[[thrusters]] #{i + 1}"
        unknown = sorted(set(t) - set(THRUSTER_KEYS))
        missing = [k for k in ("name", "link", "position", "direction") if k not in t]
        if unknown or missing:
            raise ModelLoadError(
                path, f"{where}: unknown keys {unknown}, missing {missing} (keys {THRUSTER_KEYS})"
            )
        name = t["name"]
        if not isinstance(name, str) or not name or any(o.joint == name for o in out):
            raise ModelLoadError(path, f"{where}: name {name!r} is not a new non-empty name")
        if t["link"] not in links:
            raise ModelLoadError(
                path, f"{where}: link {t['link']!r} is not a link of the description"
            )
        model = t.get("model", "thruster")
        if model not in THRUST_MODELS:
            raise ModelLoadError(path, f"{where}: model {model!r} is not one of {THRUST_MODELS}")
        try:
            position = np.array(t["position"], dtype=float)
            direction = np.array(t["direction"], dtype=float)
            numbers = {
                k: float(t[k]) for k in THRUSTER_KEYS[5:] if k in t and not isinstance(t[k], bool)
            }
        except (TypeError, ValueError) as err:
            raise ModelLoadError(path, f"{where}: {err}") from None
        norm = float(np.linalg.norm(direction)) if direction.shape == (3,) else 0.0
        if position.shape != (3,) or not np.isfinite(position).all() or not 0.0 < norm < np.inf:
            raise ModelLoadError(
                path, f"{where}: position and direction must be 3 finite numbers, direction != 0"
            )
        out.append(
            Thruster(
                joint=name,
                link=t["link"],
                position=position,
                direction=direction / norm,
                model=model,
                **numbers,
            )
        )
    return tuple(out)


#: The sidecar's tables of actuators whose force depends on the flow, by the model each holds,
#: with their vector keys (required, optional); the other keys are the model's parameters.
FLOW_TABLES = {
    "fins": ("fin", ("lift_axis",), ("chord_axis",)),
    "propellers": ("propeller", (), ("axis",)),
}


def _vector(path: Path, where: str, key: str, value: Any) -> np.ndarray:
    try:
        x = np.array(value, dtype=float)
    except (TypeError, ValueError):
        x = np.zeros(0)
    if x.shape != (3,) or not np.isfinite(x).all():
        raise ModelLoadError(path, f"{where}: {key} = {value!r} is not 3 finite numbers")
    return x


def sidecar_flow_actuators(
    path: Path, raw: dict[str, Any], links: set[str], taken: set[str]
) -> tuple[FlowActuator, ...]:
    """The ``[[fins]]`` and ``[[propellers]]`` of a sidecar: each on a link of the
    description at ``position`` [m] (link frame), a fin lifting along ``lift_axis`` (chord along
    ``chord_axis``, default x), a propeller pushing along ``axis`` (default x), the rest its
    model's parameters (``bf.actuators.get("fin").params``), ``fluid_density`` defaulting to
    the sidecar's ``[water] density``.

    Raises:
        ModelLoadError: an unknown or missing key, a bad vector or value, a link the
            description lacks, a name already taken (``taken``: the thrusters'), naming it.
    """
    out: list[FlowActuator] = []
    names = set(taken)
    for table, (kind, required, optional) in FLOW_TABLES.items():
        tables = raw.get(table, [])
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise ModelLoadError(path, f"[[{table}]] must be an array of tables")
        params = [p.name for p in _actuators.get(kind).params]
        keys = ("name", "link", "position", *required, *optional, *params)
        for i, t in enumerate(tables):
            where = f"[[{table}]] #{i + 1}"
            unknown = sorted(set(t) - set(keys))
            missing = [k for k in ("name", "link", "position", *required) if k not in t]
            if unknown or missing:
                raise ModelLoadError(
                    path, f"{where}: unknown keys {unknown}, missing {missing} (keys {keys})"
                )
            name = t["name"]
            if not isinstance(name, str) or not name.isidentifier() or name in names:
                raise ModelLoadError(path, f"{where}: name {name!r} is not a new identifier")
            names.add(name)
            if t["link"] not in links:
                raise ModelLoadError(
                    path, f"{where}: link {t['link']!r} is not a link of the description"
                )
            vectors = {k: _vector(path, where, k, t[k]) for k in (*required, *optional) if k in t}
            scalars = {k: t[k] for k in params if k in t}
            scalars.setdefault("fluid_density", raw["water"]["density"])
            axis = vectors.get(required[0] if required else "axis", np.array([1.0, 0.0, 0.0]))
            act = FlowActuator(
                joint=name,
                kind=kind,
                link=t["link"],
                position=_vector(path, where, "position", t["position"]),
                axis=axis,
                chord=vectors.get("chord_axis"),
                params=scalars,
            )
            try:  # every value checked now, by the model itself
                flow_model(act)
            except InvalidParameterError as err:
                raise ModelLoadError(path, f"{where}: {err}") from None
            out.append(act)
    return tuple(out)


def flow_model(act: FlowActuator) -> _actuators.FlowModel:
    """The model of a fin or propeller (its position and axes taken as the base frame's)."""
    args = (act.position, act.axis) + (() if act.chord is None else (act.chord,))
    return cast(_actuators.FlowModel, _actuators.build(act.kind, *args, **act.params))


def with_thruster_frames(
    robot: pin.RobotWrapper, thrusters: tuple[Thruster | FlowActuator, ...]
) -> pin.RobotWrapper:
    """``robot`` with an operational frame (``<name>_thruster``, ``<name>_fin``...) at each
    thruster, fin and propeller (its link's axes, at its position)."""
    if not thrusters:
        return robot
    model = robot.model.copy()
    for t in thrusters:
        body = model.frames[model.getFrameId(t.link, pin.BODY)]
        placement = body.placement * pin.SE3(np.eye(3), np.asarray(t.position, dtype=float))
        model.addFrame(pin.Frame(t.frame, body.parentJoint, placement, pin.OP_FRAME))
    return pin.RobotWrapper(model, robot.collision_model, robot.visual_model)


def with_surface_frames(
    robot: pin.RobotWrapper, surfaces: tuple[LiftDragSurface, ...]
) -> pin.RobotWrapper:
    """``robot`` with an operational frame at each lifting surface's centre of pressure
    (:meth:`~biofish_pin.hydro.lift_drag.LiftDragSurface.frame`, its link's axes)."""
    if not surfaces:
        return robot
    model = robot.model.copy()
    for i, s in enumerate(surfaces):
        body = model.frames[model.getFrameId(s.link, pin.BODY)]
        placement = body.placement * pin.SE3(np.eye(3), np.asarray(s.cp, dtype=float))
        model.addFrame(pin.Frame(s.frame(i), body.parentJoint, placement, pin.OP_FRAME))
    return pin.RobotWrapper(model, robot.collision_model, robot.visual_model)


def check_sidecar(path: Path, masses: dict[str, float], params: HydroParams) -> None:
    """The sidecar describes exactly the description's links: every link with mass is wet
    (has a ``[links.<name>]`` table) or declared dry; every sidecar link is a link of the
    description. Massless links (frames) need nothing.

    Raises:
        ModelLoadError: naming each link that breaks the rule.
    """
    declared = set(params.link_names) | set(params.dry)
    unknown = sorted(declared - set(masses))
    if unknown:
        raise ModelLoadError(
            path, f"links {unknown} are not links of the description (it has {sorted(masses)})"
        )
    forgotten = sorted(n for n, m in masses.items() if m > 0.0 and n not in declared)
    if forgotten:
        raise ModelLoadError(
            path,
            f"links {forgotten} have mass but no water: give each a [links.<name>] table "
            "or declare it dry (dry = true)",
        )


@dataclass(frozen=True, eq=False)
class Vehicle:
    """One vehicle, ready to simulate.

    Attributes:
        name: the vehicle's name (its registry name, or the description's file stem).
        robot: the Pinocchio robot wrapper (model, collision and visual geometry).
        params: the water: density, per-link coefficients keyed by link name, fin and gait
            for a fish.
        root: ``"freeflyer"`` or ``"euler"``, the floating base's parametrisation.
        description: the robot description file (URDF), when there is one.
        sidecar: the hydrodynamic sidecar file, when there is one.
        source: where the numbers come from (a sentence, with references).
        declares_length: the sidecar gives a reference length, so the vehicle can be scaled.
        thrusters: its thrusters (each with its pose on a link).
        flow_actuators: its fins and propellers (each with its pose on a link).
        surfaces: its lifting surfaces (gz LiftDrag), flown by the plant's
            :class:`~biofish_pin.hydro.lift_drag.LiftDrag` (a frame at each centre of pressure).
        default_current: the water's velocity in the world [m/s] when ``plant()`` is given
            none (gz Hydrodynamics' ``default_current``); None: still water.
    """

    name: str
    robot: pin.RobotWrapper
    params: HydroParams
    root: str = "freeflyer"
    description: Path | None = None
    sidecar: Path | None = None
    source: str = ""
    declares_length: bool = True
    thrusters: tuple[Thruster, ...] = ()
    surfaces: tuple[LiftDragSurface, ...] = ()
    default_current: tuple[float, float, float] | None = None
    flow_actuators: tuple[FlowActuator, ...] = ()

    @property
    def model(self) -> pin.Model:
        """The Pinocchio model (floating base ``root_joint`` first)."""
        return self.robot.model

    @property
    def length(self) -> float:
        """The vehicle's reference length [m]."""
        return self.params.length

    @property
    def base_frame(self) -> str:
        """The link carried by the floating base (the first BODY frame on ``root_joint``)."""
        return str(self.model.frames[base_frame_id(self.model)].name)

    @property
    def base_dof(self) -> int:
        """The floating base's velocity dimension (6)."""
        return int(self.model.joints[self.model.getJointId(ROOT_JOINT)].nv)

    @property
    def mass(self) -> float:
        """The rigid-body mass [kg]."""
        return total_mass(self.model)

    @property
    def displaced_mass(self) -> float:
        """The mass of the displaced water ρ Σ V_k [kg] (equal to :attr:`mass` when neutral)."""
        return float(self.params.density * sum(p.volume for p in self.params.links))

    @property
    def actuators(self) -> tuple[JointMotor | Thruster | FlowActuator, ...]:
        """A motor on every joint after the floating base (model order), then the thrusters,
        then the fins and propellers."""
        model = self.model
        out: list[JointMotor | Thruster | FlowActuator] = []
        for j in range(1, model.njoints):
            if model.names[j] == ROOT_JOINT:
                continue
            joint = model.joints[j]
            for i in range(joint.nv):
                effort = float(model.effortLimit[joint.idx_v + i])
                out.append(
                    JointMotor(
                        joint=str(model.names[j]),
                        index=int(joint.idx_v + i),
                        effort=effort if 0 < effort < 1e300 else np.inf,
                    )
                )
        return (*out, *self.thrusters, *self.flow_actuators)

    def actuator_matrix(self, q: np.ndarray | None = None) -> np.ndarray:
        """``B(q)`` of shape ``(nv, n_actuators)``: actuator outputs → generalized force.

        A joint motor's column is constant (a unit column); a thruster's is
        :math:`J_f(q)^T [d; 0]`, the generalized force of a unit thrust [N] along its axis
        ``d`` at its pose (``q`` defaults to the neutral configuration); a fin's or a
        propeller's is the same along its ``axis`` (a unit lift, a unit net thrust): a fin's
        share of it depends on the flow, its direction does not.
        """
        model = self.model
        motors = self.actuators
        B = np.zeros((model.nv, len(motors)))
        data = None
        for k, motor in enumerate(motors):
            if isinstance(motor, JointMotor):
                B[motor.index, k] = 1.0
                continue
            if data is None:
                data = model.createData()
                qq = pin.neutral(model) if q is None else np.asarray(q, dtype=float)
                pin.computeJointJacobians(model, data, qq)
                pin.updateFramePlacements(model, data)
            fid = model.getFrameId(motor.frame)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            axis = motor.axis if isinstance(motor, FlowActuator) else motor.direction
            B[:, k] = J[:3].T @ axis
        return B

    def actuation(
        self, weights: Any = None, allocation: str = "pinv", directions: Any = None
    ) -> ThrustActuator:
        """Its actuators in the loop (:class:`~biofish_pin.actuators.ThrustActuator`): the
        generalized force allocated to the joint motors, thrusters, fins and propellers, each
        through its model (``weights``: the allocation's, one per actuator; ``allocation``:
        ``"pinv"`` or ``"qp"``; ``directions``: the coordinates the allocation serves, None:
        all).

        Raises:
            InvalidParameterError: thrusters off the floating base or under the Euler root
                (their columns would change with ``q``).
        """
        base = self.base_frame
        mounted: tuple[Thruster | FlowActuator, ...] = (*self.thrusters, *self.flow_actuators)
        moving = [t.joint for t in mounted if t.link != base]
        if mounted and (self.root != "freeflyer" or moving):
            raise InvalidParameterError(
                "vehicle",
                self.name,
                "thrusters, fins and propellers on the floating base of a free-flyer root "
                f"(root='freeflyer'; {moving or [t.joint for t in mounted]} would move in q)",
            )
        models: list[ThrustModel] = []
        names: list[str] = []
        for motor in self.actuators:
            if isinstance(motor, JointMotor):
                models.append(JointMotorModel(motor.effort))
                names.append(motor.joint)
            elif isinstance(motor, FlowActuator):
                models.append(flow_model(motor))
                names.append(motor.joint)
            elif motor.model == "t200":
                models.append(CurveThruster(time_constant=motor.time_constant))
                names.append(motor.joint)
            else:
                models.append(
                    QuadraticThruster(
                        motor.thrust_coefficient,
                        motor.propeller_diameter,
                        motor.fluid_density,
                        motor.time_constant,
                        motor.min_command,
                        motor.max_command,
                    )
                )
                names.append(motor.joint)
        return ThrustActuator(
            self.actuator_matrix(), models, names, weights, allocation, directions
        )

    def plant(self, current: Current | None = None, **water: Any) -> Plant:
        """A :class:`~biofish_pin.Plant` in the vehicle's water (``water``: the switches of
        :func:`~biofish_pin.hydro.default_water`; ``current``: the water's velocity)."""
        if current is None and self.default_current is not None:
            current = UniformCurrent(self.default_current)
        models = default_water(self.params, **water)
        if self.surfaces:  # gz LiftDrag surfaces: passive lift and drag
            models = ForceModelSum([*models.models(), LiftDrag(self.surfaces)])
        return Plant(self.robot, models, current=current)

    def nominal(self, scale: float) -> Vehicle:
        """The vehicle with every mass, inertia and hydrodynamic coefficient times ``scale``
        (the paper's nominal model is ``scale = 0.8``)."""
        scale = check_positive("scale", scale)
        model = scale_inertias(self.model, scale)
        robot = pin.RobotWrapper(model, self.robot.collision_model, self.robot.visual_model)
        surfaces = tuple(dataclasses.replace(s, area=scale * s.area) for s in self.surfaces)
        return dataclasses.replace(
            self, robot=robot, params=self.params.scaled(scale), surfaces=surfaces
        )

    def to_sdf(self, path: str | Path) -> Path:
        """Write the vehicle as an SDF (gz-sim) model; :func:`from_description` of that file
        gives the same dynamics (:func:`~biofish_pin.vehicles.sdf.write_sdf`)."""
        return write_sdf(self, path)

    def __repr__(self) -> str:
        return (
            f"Vehicle({self.name!r}, {self.mass:.4g} kg, {self.length:g} m, nv={self.model.nv}, "
            f"{len(self.actuators)} actuators)"
        )


def default_sidecar(description: Path) -> Path:
    """``<stem>_hydro.toml`` beside the description."""
    return description.with_name(f"{description.stem}_hydro.toml")


def from_description(
    path: str | Path,
    hydro: str | Path | None = None,
    *,
    root: str = "freeflyer",
    base: str | None = None,
    length: float | None = None,
    name: str | None = None,
    source: str = "",
    fluid_density: float | None = None,
) -> Vehicle:
    """A vehicle from a URDF and its hydrodynamic sidecar, or from an SDF (gz-sim) file.

    Args:
        path: the URDF (any floating-base tree; the floating base carries its root link).
        hydro: the sidecar (default ``<stem>_hydro.toml`` beside the URDF).
        root: ``"freeflyer"`` or ``"euler"``.
        base: the link the floating base carries (None: the description's root link; any
            other link re-roots the tree there, every link frame kept,
            :mod:`biofish_pin.reroot`).
        length: geometric scaling to this body length [m] (refused when the sidecar
            declares no ``[vehicle] length``).
        name: the vehicle's name (default: the file's stem).
        source: where the numbers come from.
        fluid_density: for an SDF, the water density [kg/m³] its buoyancy is computed in
            (default 1000); a URDF's is its sidecar's ``[water] density``.

    Raises:
        ModelLoadError: a file is missing or malformed, or the two disagree about the links.
        InvalidParameterError: a bad option.
    """
    path = Path(path)
    if root not in ROOTS:
        raise InvalidParameterError("root", root, f"one of {ROOTS}")
    if path.suffix.lower() == ".sdf":
        if hydro is not None or length is not None:
            raise InvalidParameterError(
                "hydro/length", (hydro, length), "none for an SDF (its water is in the file)"
            )
        rho = 1000.0 if fluid_density is None else fluid_density
        sdf = read_sdf(path, root=root, fluid_density=rho, base=base)
        return Vehicle(
            name=name or sdf.name,
            robot=with_surface_frames(sdf.robot, sdf.surfaces),
            params=sdf.params,
            root=root,
            description=path,
            source=source or f"SDF description {path.name}",
            declares_length=False,
            thrusters=sdf.thrusters,
            surfaces=sdf.surfaces,
            default_current=sdf.default_current,
        )
    if path.suffix.lower() != ".urdf":
        raise ModelLoadError(
            path, f"expected a URDF (.urdf) or SDF (.sdf) description, not {path.suffix!r}"
        )
    if fluid_density is not None:
        raise InvalidParameterError(
            "fluid_density", fluid_density, "none for a URDF (its sidecar's [water] density)"
        )
    sidecar = Path(hydro) if hydro is not None else default_sidecar(path)
    described = load_hydro_params(path=sidecar)
    masses = link_masses(scaled_description_xml(path))
    check_sidecar(sidecar, masses, described)
    raw = tomllib.loads(read_text_file(sidecar))
    thrusters = sidecar_thrusters(sidecar, raw, set(masses))
    flow = sidecar_flow_actuators(sidecar, raw, set(masses), {t.joint for t in thrusters})
    if length is None:
        params, k = described, None
    elif thrusters or flow:
        raise InvalidParameterError(
            "length",
            length,
            "none for a vehicle with thrusters, fins or propellers (their scaling is not modelled)",
        )
    else:  # refused when the sidecar declares no length
        params = load_hydro_params(length=length, path=sidecar)
        k = params.length / described.length
    robot = with_thruster_frames(load_description(path, root, k=k, base=base), (*thrusters, *flow))
    return Vehicle(
        name=name or path.stem,
        robot=robot,
        params=params,
        root=root,
        description=path,
        sidecar=sidecar,
        source=source,
        declares_length="length" in raw.get("vehicle", {}) and not (thrusters or flow),
        thrusters=thrusters,
        flow_actuators=flow,
    )
