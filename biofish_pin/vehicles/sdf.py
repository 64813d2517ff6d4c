r"""SDF (gz-sim) vehicle descriptions: read one into a :class:`~.vehicle.Vehicle`, write one out.

The ``pin`` wheel has no SDFormat parser, so the file is read with lxml and the model built
with Pinocchio's API. What is read, in gz-sim's conventions:

* ``<model>``: ``<link>`` (``<pose>`` in the model frame), ``<inertial>`` (``<pose>``,
  ``<mass>``, ``<inertia>``), ``<collision>`` geometry (box, cylinder, sphere);
  ``<joint>`` of type revolute, prismatic, continuous or fixed (``<pose>`` in the child
  link's frame, ``<axis><xyz>`` in the joint frame, ``<limit>``). The link that is no
  joint's child carries the floating base.
* **buoyancy** as gz's Buoyancy system computes it: each link's collision volume times the
  fluid density (``fluid_density=``, the world's value, 1000 kg/m³ by default), at the
  volume's centroid;
* the **Hydrodynamics** system (``gz::sim::systems::Hydrodynamics``) of each link: the added
  mass from the 36 derivatives ``xDotU`` … ``nDotR`` (:math:`M_A = -[\partial]`, symmetric
  positive semidefinite), the diagonal linear (``xU`` … ``nR``) and quadratic (``xUabsU`` …
  ``nRabsR``) damping (:math:`D = -[\cdot]`), ``disable_added_mass``, ``default_current``;
  ``disable_coriolis`` and cross-coupled damping terms are not modelled and are refused with
  their names (never dropped). gz applies these at the link origin, so a link with a
  Hydrodynamics system must have its buoyancy centroid there;
* the **Thruster** system (``joint_name``, ``thrust_coefficient``, ``propeller_diameter``,
  ``fluid_density``, ``min_thrust_cmd``/``max_thrust_cmd``): a :class:`Thruster` actuator at
  the joint's pose on the parent link, along the joint's axis; its propeller link is lumped
  into the parent (the propeller's spin is the thruster's state, not a body DOF);
* the **LiftDrag** system (``a0``, ``cla``, ``cda``, ``cma``, ``alpha_stall``, ``cla_stall``,
  ``cda_stall``, ``cma_stall``, ``area``, ``cp``, ``forward``, ``upward``, ``reversible``,
  ``link_name``, fluid density): a :class:`LiftDragSurface` of the vehicle, flown by
  :class:`~biofish_pin.hydro.lift_drag.LiftDrag` (a control joint or radial symmetry is
  refused by name);

Every other ``<plugin>`` is named in one :class:`SDFWarning`. :func:`write_sdf` writes a
vehicle back (one link per body, its frame at its centre of buoyancy, a sphere of its
displaced volume there, its Hydrodynamics system): ``read_sdf(write_sdf(v))`` has the same
dynamics.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidParameterError, ModelLoadError
from ..fileio import read_regular_file
from ..hydro import HydroParams, LinkHydroParams
from ..hydro.lift_drag import LiftDragSurface
from ..model import ROOT_JOINT, ROOTS, root_joint_model
from .actuation import Thruster

#: gz's velocity letters and force letters, in Fossen's (u, v, w, p, q, r) order.
VELOCITY = ("U", "V", "W", "P", "Q", "R")
FORCE = ("x", "y", "z", "k", "m", "n")
HYDRODYNAMICS = "gz::sim::systems::Hydrodynamics"
THRUSTER = "gz::sim::systems::Thruster"
LIFT_DRAG = "gz::sim::systems::LiftDrag"
#: The systems of a world file that this reader accounts for without a model-level plugin.
SILENT_SYSTEMS = ("gz::sim::systems::Buoyancy",)


class SDFWarning(UserWarning):
    """A part of an SDF file that the reader does not model (named, never dropped silently)."""


@dataclass
class _Link:
    name: str
    pose: pin.SE3
    inertia: pin.Inertia  # in the link frame
    volume: float = 0.0
    centroid: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    pose: pin.SE3  # in the child link's frame
    axis: np.ndarray
    limits: tuple[float, float, float, float]  # lower, upper, effort, velocity
    line: int


def _floats(path: Path, element: Any, tag: str, count: int, default: Any = None) -> np.ndarray:
    node = element.find(tag) if tag else element
    if node is None or node.text is None or not node.text.strip():
        if default is None:
            raise ModelLoadError(path, f"line {element.sourceline}: <{tag}> is missing")
        return np.array(default, dtype=float)
    try:
        values = np.array([float(x) for x in node.text.split()])
    except ValueError as err:
        raise ModelLoadError(path, f"line {node.sourceline}: <{node.tag}> {err}") from err
    if values.shape != (count,) or not np.all(np.isfinite(values)):
        raise ModelLoadError(
            path,
            f"line {node.sourceline}: <{node.tag}> has {node.text.strip()!r}, "
            f"expected {count} finite numbers",
        )
    return values


def _pose(path: Path, element: Any) -> pin.SE3:
    node = element.find("pose")
    if node is not None and node.get("relative_to"):
        raise ModelLoadError(
            path, f"line {node.sourceline}: <pose relative_to=...> is not read (use the defaults)"
        )
    x = _floats(path, element, "pose", 6, default=[0.0] * 6)
    return pin.SE3(pin.rpy.rpyToMatrix(*x[3:]), x[:3])


def _scalar(path: Path, element: Any, tag: str, default: float | None = None) -> float:
    return float(_floats(path, element, tag, 1, None if default is None else [default])[0])


def _geometry_volume(path: Path, collision: Any) -> float:
    geometry = collision.find("geometry")
    if geometry is None or len(geometry) == 0:
        raise ModelLoadError(path, f"line {collision.sourceline}: <collision> has no geometry")
    shape = geometry[0]
    if shape.tag == "box":
        return float(np.prod(_floats(path, shape, "size", 3)))
    if shape.tag == "cylinder":
        return math.pi * _scalar(path, shape, "radius") ** 2 * _scalar(path, shape, "length")
    if shape.tag == "sphere":
        return 4.0 / 3.0 * math.pi * _scalar(path, shape, "radius") ** 3
    raise ModelLoadError(
        path,
        f"line {shape.sourceline}: collision <{shape.tag}> has no volume this reader knows "
        "(box, cylinder, sphere)",
    )


def _link(path: Path, element: Any) -> _Link:
    name = element.get("name")
    if not name:
        raise ModelLoadError(path, f"line {element.sourceline}: <link> without a name")
    inertial = element.find("inertial")
    inertia = pin.Inertia.Zero()
    if inertial is not None:
        mass = _scalar(path, inertial, "mass")
        if mass < 0:
            raise ModelLoadError(path, f"line {inertial.sourceline}: negative mass {mass}")
        node = inertial.find("inertia")
        terms = {k: 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        if node is not None:
            terms.update({k: _scalar(path, node, k, 0.0) for k in terms})
        rot = np.array(
            [
                [terms["ixx"], terms["ixy"], terms["ixz"]],
                [terms["ixy"], terms["iyy"], terms["iyz"]],
                [terms["ixz"], terms["iyz"], terms["izz"]],
            ]
        )
        pose = _pose(path, inertial)
        local = pin.Inertia(mass, np.zeros(3), rot)
        inertia = pose.act(local)
    volume, moment = 0.0, np.zeros(3)
    for collision in element.findall("collision"):
        vol = _geometry_volume(path, collision)
        volume += vol
        moment += vol * _pose(path, collision).translation
    centroid = moment / volume if volume > 0 else np.zeros(3)
    return _Link(name, _pose(path, element), inertia, volume, centroid)


def _joint(path: Path, element: Any) -> _Joint:
    name, kind = element.get("name"), element.get("type")
    parent, child = element.findtext("parent"), element.findtext("child")
    if not name or kind not in ("revolute", "continuous", "prismatic", "fixed"):
        raise ModelLoadError(
            path,
            f"line {element.sourceline}: joint {name!r} of type {kind!r} "
            "(expected revolute, continuous, prismatic or fixed)",
        )
    if not parent or not child:
        raise ModelLoadError(path, f"line {element.sourceline}: joint {name!r} needs both links")
    axis_node = element.find("axis")
    axis = np.array([0.0, 0.0, 1.0])
    limits = (-np.inf, np.inf, np.inf, np.inf)
    if axis_node is not None:
        axis = _floats(path, axis_node, "xyz", 3, default=[0.0, 0.0, 1.0])
        limit = axis_node.find("limit")
        if limit is not None:
            limits = (
                _scalar(path, limit, "lower", -np.inf),
                _scalar(path, limit, "upper", np.inf),
                _scalar(path, limit, "effort", np.inf),
                _scalar(path, limit, "velocity", np.inf),
            )
    norm = float(np.linalg.norm(axis))
    if kind != "fixed" and norm == 0.0:
        raise ModelLoadError(path, f"line {element.sourceline}: joint {name!r} has a zero axis")
    if kind == "continuous":
        limits = (-np.inf, np.inf, limits[2], limits[3])
    return _Joint(
        name,
        kind,
        parent.strip(),
        child.strip(),
        _pose(path, element),
        axis / (norm or 1.0),
        limits,
        element.sourceline,
    )


def _joint_model(kind: str, axis: np.ndarray) -> Any:
    for k, unit in enumerate(np.eye(3)):
        if np.allclose(axis, unit, atol=1e-15):
            return (
                (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)[k]()
                if kind in ("revolute", "continuous")
                else (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ)[k]()
            )
    if kind in ("revolute", "continuous"):
        return pin.JointModelRevoluteUnaligned(axis)
    return pin.JointModelPrismaticUnaligned(axis)


def _plugin_values(path: Path, plugin: Any) -> dict[str, str]:
    return {child.tag: (child.text or "").strip() for child in plugin if isinstance(child.tag, str)}


def _number(path: Path, plugin: Any, values: dict[str, str], key: str, default: float) -> float:
    if key not in values:
        return default
    try:
        out = float(values[key])
    except ValueError:
        node = plugin.find(key)
        raise ModelLoadError(
            path, f"line {node.sourceline}: <{key}> is {values[key]!r}, expected a number"
        ) from None
    if not math.isfinite(out):
        raise ModelLoadError(path, f"<{key}> of {plugin.get('name')} is {out}, expected finite")
    return out


def _hydrodynamics(path: Path, plugin: Any) -> tuple[str, dict[str, Any]]:
    values = _plugin_values(path, plugin)
    link = values.get("link_name")
    if not link:
        raise ModelLoadError(path, f"line {plugin.sourceline}: Hydrodynamics without <link_name>")
    coriolis = values.get("disable_coriolis", "false").lower() not in ("true", "1")
    MA = np.zeros((6, 6))
    for i, f in enumerate(FORCE):
        for j, u in enumerate(VELOCITY):
            MA[i, j] = -_number(path, plugin, values, f"{f}Dot{u}", 0.0)
    if values.get("disable_added_mass", "false").lower() in ("true", "1"):
        MA[:] = 0.0
    # gz: wrench_i += lin_ij nu_j + quad_ijk nu_j |nu_k| (D = -[.]); a quadratic term with
    # k == j is Fossen's N_{v|v|} (quadratic_coupling off the diagonal), k != j is refused
    Dl, Dq = np.zeros(6), np.zeros(6)
    Xl, Xq = np.zeros((6, 6)), np.zeros((6, 6))
    unmodelled = []
    for i, f in enumerate(FORCE):
        for j, u in enumerate(VELOCITY):
            lin = _number(path, plugin, values, f"{f}{u}", 0.0)
            if i == j:
                Dl[i] = -lin
            else:
                Xl[i, j] = -lin
            for k, w in enumerate(VELOCITY):
                quad = _number(path, plugin, values, f"{f}{u}abs{w}", 0.0)
                if k != j:
                    if quad != 0.0:
                        unmodelled.append(f"{f}{u}abs{w}")
                elif i == j:
                    Dq[i] = -quad
                else:
                    Xq[i, j] = -quad
    if unmodelled:
        raise ModelLoadError(
            path,
            f"line {plugin.sourceline}: quadratic damping {unmodelled} on {link!r} (a velocity "
            "times the size of another) is not modelled (terms nu_j |nu_j| only)",
        )
    current = None
    if "default_current" in values:
        current = _floats(path, plugin, "default_current", 3)
    return link, {
        "added_mass": MA,
        "Dl": Dl,
        "Dq": Dq,
        "Xl": Xl,
        "Xq": Xq,
        "coriolis": coriolis,
        "current": current,
    }


def _thruster(path: Path, plugin: Any) -> dict[str, Any]:
    values = _plugin_values(path, plugin)
    joint = values.get("joint_name")
    if not joint:
        raise ModelLoadError(path, f"line {plugin.sourceline}: Thruster without <joint_name>")
    out: dict[str, Any] = {
        "joint": joint,
        "thrust_coefficient": _number(path, plugin, values, "thrust_coefficient", 1.0),
        "propeller_diameter": _number(path, plugin, values, "propeller_diameter", 0.02),
        "fluid_density": _number(path, plugin, values, "fluid_density", 1000.0),
        "min_command": _number(path, plugin, values, "min_thrust_cmd", -1000.0),
        "max_command": _number(path, plugin, values, "max_thrust_cmd", 1000.0),
    }
    if out["propeller_diameter"] <= 0 or out["min_command"] > out["max_command"]:
        raise ModelLoadError(
            path, f"line {plugin.sourceline}: thruster {joint!r}: {out} (D > 0, min <= max)"
        )
    return out


def _lift_drag(path: Path, plugin: Any) -> LiftDragSurface:
    values = _plugin_values(path, plugin)
    link = values.get("link_name")
    if not link:
        raise ModelLoadError(path, f"line {plugin.sourceline}: LiftDrag without <link_name>")

    def vec(key: str, default: list[float]) -> np.ndarray:
        return _floats(path, plugin, key, 3, default=default)

    area = _number(path, plugin, values, "area", 1.0)
    if area <= 0:
        raise ModelLoadError(path, f"line {plugin.sourceline}: LiftDrag area {area} (> 0)")
    for key in ("control_joint_name", "radial_symmetry"):
        if key in values:
            raise ModelLoadError(
                path,
                f"line {plugin.sourceline}: LiftDrag <{key}> is not modelled (passive surfaces "
                "only; a [[fins]] table of a URDF sidecar gives an actuated fin)",
            )
    n = {
        k: _number(path, plugin, values, k, d)
        for k, d in (
            ("a0", 0.0),
            ("cla", 1.0),
            ("cda", 0.01),
            ("alpha_stall", 0.5 * math.pi),
            ("cla_stall", 0.0),
            ("cda_stall", 1.0),
            ("cma", 0.0),
            ("cma_stall", 0.0),
        )
    }
    flag = str(values.get("reversible", "false")).strip().lower()
    if flag not in ("true", "false", "1", "0"):
        raise ModelLoadError(
            path,
            f"line {plugin.sourceline}: LiftDrag <reversible> is {flag!r}, expected true/false",
        )
    reversible = flag in ("true", "1")
    rho = _number(
        path, plugin, values, "air_density", _number(path, plugin, values, "fluid_density", 1.2)
    )
    return LiftDragSurface(
        link=link,
        cp=vec("cp", [0, 0, 0]),
        forward=vec("forward", [1, 0, 0]),
        upward=vec("upward", [0, 0, 1]),
        area=area,
        fluid_density=rho,
        reversible=reversible,
        **n,
    )


def _model_element(path: Path) -> Any:
    from lxml import etree

    try:
        data = read_regular_file(path)
    except OSError as err:
        raise ModelLoadError(path, f"file not readable ({err.strerror})") from err
    try:
        root = etree.fromstring(data, etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as err:
        raise ModelLoadError(path, f"malformed XML ({err})") from err
    if root.tag != "sdf":
        raise ModelLoadError(path, f"expected an <sdf> document, not <{root.tag}>")
    models = root.findall("model")
    if len(models) != 1:
        raise ModelLoadError(path, f"expected one <model>, found {len(models)}")
    return models[0]


def _extent(links: dict[str, _Link], model: Any, path: Path) -> float:
    """The vehicle's length: its collision shapes' extent along the root link's x axis [m]."""
    xs = []
    for link in model.findall("link"):
        pose = links[link.get("name")].pose
        for collision in link.findall("collision"):
            c = _pose(path, collision)
            shape = collision.find("geometry")[0]
            if shape.tag == "box":
                half = 0.5 * _floats(path, shape, "size", 3)
            elif shape.tag == "cylinder":
                r, ln = _scalar(path, shape, "radius"), _scalar(path, shape, "length")
                half = np.array([r, r, 0.5 * ln])
            else:
                half = np.full(3, _scalar(path, shape, "radius"))
            for corner in np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3):
                xs.append((pose * c).act(corner * half)[0])
    return float(max(xs) - min(xs)) if xs else 1.0


@dataclass(frozen=True)
class SDFDescription:
    """What an SDF model describes, ready to become a :class:`~biofish_pin.vehicles.Vehicle`.

    Attributes:
        name: the model's name.
        robot: the Pinocchio robot (the floating base on the root link or the chosen base).
        params: the water: every link that displaces water or has a Hydrodynamics system.
        thrusters: the Thruster systems, each at its joint's pose on the parent link.
        surfaces: the LiftDrag systems.
        default_current: gz Hydrodynamics' ``default_current`` [m/s], if any.
    """

    name: str
    robot: pin.RobotWrapper
    params: HydroParams
    thrusters: tuple[Thruster, ...]
    surfaces: tuple[LiftDragSurface, ...]
    default_current: tuple[float, float, float] | None


def read_sdf(
    path: str | Path,
    *,
    root: str = "freeflyer",
    fluid_density: float = 1000.0,
    base: str | None = None,
) -> SDFDescription:
    """Read an SDF (gz-sim) description (:func:`biofish_pin.vehicles.from_file` makes it a
    vehicle).

    Args:
        path: the ``.sdf`` file (one ``<model>``).
        root: the floating base's parametrisation (``"freeflyer"`` or ``"euler"``).
        fluid_density: ρ [kg/m³] of the water the buoyancy is computed in (the world's
            ``uniform_fluid_density`` in gz's Buoyancy system).
        base: the link the floating base carries (None: the model's root link). Joints
            between the root and ``base`` are turned round, their coordinates kept
            (:mod:`biofish_pin.reroot` says how).

    Raises:
        ModelLoadError: naming the line of what cannot be read or is not modelled.
    """
    path = Path(path)
    if root not in ROOTS:
        raise InvalidParameterError("root", root, f"one of {ROOTS}")
    if not (isinstance(fluid_density, (int, float)) and 0 < fluid_density < math.inf):
        raise InvalidParameterError("fluid_density", fluid_density, "a density > 0 [kg/m³]")
    element = _model_element(path)
    links = {}
    for e in element.findall("link"):
        link = _link(path, e)
        if link.name in links:
            raise ModelLoadError(path, f"line {e.sourceline}: link {link.name!r} twice")
        links[link.name] = link
    if not links:
        raise ModelLoadError(path, "the model has no <link>")
    joints = [_joint(path, e) for e in element.findall("joint")]
    hydro: dict[str, dict[str, Any]] = {}
    thrusters_raw, surfaces, unknown = [], [], []
    for plugin in element.findall("plugin"):
        kind = plugin.get("name", "")
        if kind == HYDRODYNAMICS:
            link_name, values = _hydrodynamics(path, plugin)
            hydro[link_name] = values
        elif kind == THRUSTER:
            thrusters_raw.append(_thruster(path, plugin))
        elif kind == LIFT_DRAG:
            surfaces.append(_lift_drag(path, plugin))
        elif kind == LIGHTHILL:
            hydro.setdefault("__fin__", {}).update(_plugin_values(path, plugin))
        elif kind not in SILENT_SYSTEMS:
            unknown.append(kind or plugin.get("filename", "?"))
    if unknown:
        warnings.warn(
            f"{path}: plugins not modelled, their effects are absent: {sorted(set(unknown))}",
            SDFWarning,
            stacklevel=4,  # the caller of bf.vehicles.from_file
        )
    for j in joints:
        for end in (j.parent, j.child):
            if end not in links:
                raise ModelLoadError(path, f"line {j.line}: joint {j.name!r} names link {end!r}")
    by_child = {}
    for j in joints:
        if j.child in by_child:
            raise ModelLoadError(path, f"line {j.line}: link {j.child!r} has two parent joints")
        by_child[j.child] = j
    roots = [n for n in links if n not in by_child]
    if len(roots) != 1:
        raise ModelLoadError(path, f"expected one root link (no parent joint), found {roots}")
    thruster_joints = {t["joint"]: t for t in thrusters_raw}
    missing = sorted(set(thruster_joints) - {j.name for j in joints})
    if missing:
        raise ModelLoadError(path, f"thrusters name joints {missing} the model does not have")

    if base is None:
        base = roots[0]
    elif not isinstance(base, str) or base not in links:
        raise InvalidParameterError("base", base, f"a link of the model, one of {list(links)}")
    model = pin.Model()
    model.name = element.get("name", path.stem)
    placed: dict[str, tuple[int, pin.SE3]] = {}  # link -> (joint id, link frame in joint frame)
    jid = model.addJoint(0, root_joint_model(root), pin.SE3.Identity(), ROOT_JOINT)
    fid = model.addJointFrame(jid, 0)
    model.appendBodyToJoint(jid, links[base].inertia, pin.SE3.Identity())
    model.addBodyFrame(base, jid, pin.SE3.Identity(), fid)
    placed[base] = (jid, pin.SE3.Identity())
    limits: list[tuple[int, tuple[float, float, float, float]]] = []
    todo = [base]
    thrusters = []
    while todo:
        parent = todo.pop(0)
        for j in joints:  # a tree: each joint is met once, from the side nearer the base
            if j.parent == parent and j.child not in placed:
                other, sign = j.child, 1.0
            elif j.child == parent and j.parent not in placed:
                other, sign = j.parent, -1.0  # turned round: the child now carries the parent
            else:
                continue
            if sign < 0 and j.name in thruster_joints:
                raise ModelLoadError(
                    path, f"line {j.line}: base {base!r} is a propeller link (thruster {j.name!r})"
                )
            pj, M_p = placed[parent]
            X_p, X_o = links[parent].pose, links[other].pose
            X_j = links[j.child].pose * j.pose  # the joint frame in the model frame
            in_parent = M_p * X_p.inverse() * X_j  # the joint frame in the parent's joint frame
            child = links[other]
            if j.kind == "fixed" or j.name in thruster_joints:
                M_c = M_p * X_p.inverse() * X_o
                model.appendBodyToJoint(pj, child.inertia, M_c)
                frame = model.addFrame(
                    pin.Frame(j.name, pj, model.getFrameId(parent), in_parent, pin.FIXED_JOINT)
                )
                model.addBodyFrame(other, pj, M_c, frame)
                placed[other] = (pj, M_c)
                if j.name in thruster_joints:
                    at = X_p.inverse() * X_j
                    t = thruster_joints[j.name]
                    thrusters.append(
                        Thruster(
                            link=parent,
                            position=np.array(at.translation),
                            direction=at.rotation @ j.axis,
                            **t,
                        )
                    )
                    model.addFrame(
                        pin.Frame(
                            thrusters[-1].frame,
                            pj,
                            frame,
                            M_p * pin.SE3(np.eye(3), at.translation),
                            pin.OP_FRAME,
                        )
                    )
            else:
                cj = model.addJoint(pj, _joint_model(j.kind, sign * j.axis), in_parent, j.name)
                frame = model.addJointFrame(cj, model.getFrameId(parent))
                M_c = j.pose.inverse() if sign > 0 else X_j.inverse() * X_o
                model.appendBodyToJoint(cj, child.inertia, M_c)
                model.addBodyFrame(other, cj, M_c, frame)
                placed[other] = (cj, M_c)
                limits.append((cj, j.limits))
            todo.append(other)
    for k, attr in enumerate(
        ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit")
    ):
        vec = np.array(getattr(model, attr))
        for cj, lim in limits:
            vec[model.joints[cj].idx_q if k < 2 else model.joints[cj].idx_v] = lim[k]
        setattr(model, attr, vec)

    wet, dry = [], []
    current = None
    for link in links.values():
        h = hydro.get(link.name)
        if h is not None and link.volume > 0 and np.linalg.norm(link.centroid) > 1e-9:
            raise ModelLoadError(
                path,
                f"link {link.name!r}: its buoyancy centroid {link.centroid.tolist()} is not at "
                "the link origin, where gz's Hydrodynamics acts (move the link frame there)",
            )
        if h is None and link.volume == 0.0:
            if link.inertia.mass > 0:
                dry.append(link.name)
            continue
        if h is not None and h["current"] is not None:
            current = tuple(float(x) for x in h["current"])
        wet.append(
            LinkHydroParams(
                name=link.name,
                volume=link.volume,
                center=link.centroid if h is None else np.zeros(3),
                added_mass=np.zeros((6, 6)) if h is None else h["added_mass"],
                linear_damping=np.zeros(6) if h is None else h["Dl"],
                quadratic_damping=np.zeros(6) if h is None else h["Dq"],
                linear_coupling=np.zeros((6, 6)) if h is None else h["Xl"],
                quadratic_coupling=np.zeros((6, 6)) if h is None else h["Xq"],
            )
        )
    unknown_links = sorted(set(hydro) - set(links) - {"__fin__"})
    if unknown_links:
        raise ModelLoadError(path, f"Hydrodynamics names links {unknown_links} of no <link>")
    if not wet:
        raise ModelLoadError(path, "no link displaces water (no collision, no Hydrodynamics)")
    fin = _fin(path, hydro.get("__fin__"))
    switches = {h["coriolis"] for name, h in hydro.items() if name != "__fin__"}
    if len(switches) > 1:
        raise ModelLoadError(
            path, "<disable_coriolis> differs between Hydrodynamics systems (one per vehicle)"
        )
    params = HydroParams(
        density=float(fluid_density),
        links=tuple(wet),
        fin=fin,
        length=_extent(links, element, path),
        dry=tuple(dry),
        added_mass_coriolis=switches.pop() if switches else True,
    )
    return SDFDescription(
        name=str(model.name),
        robot=pin.RobotWrapper(model, pin.GeometryModel(), pin.GeometryModel()),
        params=params,
        thrusters=tuple(thrusters),
        surfaces=tuple(surfaces),
        default_current=current,  # type: ignore[arg-type]
    )


#: Our own system for Lighthill's tail thrust (gz has none): how a fish survives a round trip.
LIGHTHILL = "biofish_pin::LighthillThrust"


def _fin(path: Path, values: dict[str, str] | None) -> Any:
    from ..hydro import FinParams

    if values is None:
        return None
    try:
        return FinParams(
            frame=values["frame"],
            span=float(values["span"]),
            chord=float(values["chord"]),
            beta=float(values.get("beta", 1.0)),
            mass_factor=float(values.get("mass_factor", 1.0)),
        )
    except (KeyError, ValueError) as err:
        raise ModelLoadError(path, f"{LIGHTHILL}: {err}") from err


def _plugin(parent: Any, filename: str, name: str, values: list[tuple[str, Any]]) -> None:
    """A ``<plugin>`` with one child element per ``(tag, value)`` (numbers as ``repr``)."""
    from lxml import etree

    plugin = etree.SubElement(parent, "plugin", filename=filename, name=name)
    for key, value in values:
        etree.SubElement(plugin, key).text = value if isinstance(value, str) else repr(value)


def _text(value: Any) -> str:
    return " ".join(repr(float(x)) for x in np.atleast_1d(value))


def write_sdf(vehicle: Any, path: str | Path) -> Path:
    """Write ``vehicle`` as an SDF (gz-sim) model that :func:`read_sdf` reads back with the
    same dynamics.

    One SDF link per body of the model: the link carried by each joint, with the joint's
    whole inertia, and every other link on that joint massless, fixed to it. A wetted link's
    frame is put at its centre of buoyancy, where gz's Hydrodynamics acts, with a sphere of its
    displaced volume as collision geometry (gz's Buoyancy) and its Hydrodynamics system
    (added mass, linear and quadratic damping with their couplings, ``disable_coriolis``).
    Thrusters become a propeller link on a continuous joint
    with gz's Thruster system; a fish's fin becomes our ``biofish_pin::LighthillThrust``.

    Raises:
        InvalidParameterError: a base link whose centre of buoyancy is off its frame's origin,
            a joint that is neither revolute nor prismatic, or water gz's Hydrodynamics cannot
            hold (forward-speed damping, ``munk_moment = false``).
    """
    from lxml import etree

    path = Path(path)
    model = vehicle.model
    if not vehicle.params.munk_moment:
        raise InvalidParameterError(
            "munk_moment", False, "the textbook added mass (gz's Hydrodynamics has no switch)"
        )
    speed = [p.name for p in vehicle.params.links if p.speed_damping.any()]
    if speed:
        raise InvalidParameterError(
            "speed_damping", speed, "none (gz's Hydrodynamics has no forward-speed damping)"
        )
    base = vehicle.base_frame
    if base in {p.name for p in vehicle.params.links} and np.any(vehicle.params.link(base).center):
        raise InvalidParameterError(
            "vehicle",
            vehicle.name,
            f"a base link ({base}) whose centre of buoyancy is its frame's origin (SDF's "
            "Hydrodynamics acts at the link origin, and the floating base is that frame)",
        )
    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    wet = {p.name: p for p in vehicle.params.links}
    sdf = etree.Element("sdf", version="1.9")
    out = etree.SubElement(sdf, "model", name=str(vehicle.name))
    bodies = [f for f in model.frames if f.type == pin.BODY]
    first: dict[int, str] = {}
    for f in bodies:
        first.setdefault(f.parentJoint, f.name)
    pose_of: dict[str, pin.SE3] = {}  # each SDF link's frame in the model frame (q = neutral)
    for f in bodies:
        frame = data.oMf[model.getFrameId(f.name, pin.BODY)]
        center = wet[f.name].center if f.name in wet else np.zeros(3)
        pose_of[f.name] = frame * pin.SE3(np.eye(3), center)
    for f in bodies:
        X = pose_of[f.name]
        link = etree.SubElement(out, "link", name=f.name)
        etree.SubElement(link, "pose").text = _text(
            [*X.translation, *pin.rpy.matrixToRpy(X.rotation)]
        )
        if first[f.parentJoint] == f.name:
            inertia = model.inertias[f.parentJoint]
            local = (data.oMi[f.parentJoint].inverse() * X).inverse().act(inertia)
            if local.mass > 0:
                inertial = etree.SubElement(link, "inertial")
                etree.SubElement(inertial, "pose").text = _text([*local.lever, 0, 0, 0])
                etree.SubElement(inertial, "mass").text = repr(float(local.mass))
                node = etree.SubElement(inertial, "inertia")
                rot = local.inertia  # about the centre of mass, in the link's axes
                for key, (r, c) in (
                    ("ixx", (0, 0)),
                    ("ixy", (0, 1)),
                    ("ixz", (0, 2)),
                    ("iyy", (1, 1)),
                    ("iyz", (1, 2)),
                    ("izz", (2, 2)),
                ):
                    etree.SubElement(node, key).text = repr(float(rot[r, c]))
        if f.name in wet and wet[f.name].volume > 0:
            collision = etree.SubElement(link, "collision", name=f"{f.name}_volume")
            sphere = etree.SubElement(etree.SubElement(collision, "geometry"), "sphere")
            r = (3.0 * wet[f.name].volume / (4.0 * math.pi)) ** (1.0 / 3.0)
            etree.SubElement(sphere, "radius").text = repr(r)
    for f in bodies:
        if f.parentJoint == 1 and first[1] == f.name:
            continue  # the root link
        jid = f.parentJoint
        if first[jid] == f.name:  # a moving joint carries it
            parent_link = first[model.parents[jid]]
            kind, axis = _sdf_joint(model.joints[jid])
            e = etree.SubElement(out, "joint", name=str(model.names[jid]), type=kind)
        else:  # fixed to the body carried by its joint
            parent_link = first[jid]
            e = etree.SubElement(out, "joint", name=f"{f.name}_fixed", type="fixed")
            axis = None
        etree.SubElement(e, "parent").text = parent_link
        etree.SubElement(e, "child").text = f.name
        J = data.oMi[jid] if first[jid] == f.name else pose_of[f.name]
        in_child = pose_of[f.name].inverse() * J
        etree.SubElement(e, "pose").text = _text(
            [*in_child.translation, *pin.rpy.matrixToRpy(in_child.rotation)]
        )
        if axis is not None:
            ax = etree.SubElement(e, "axis")
            etree.SubElement(ax, "xyz").text = _text(axis)
            limit = etree.SubElement(ax, "limit")
            j = model.joints[jid]
            for key, value in (
                ("lower", model.lowerPositionLimit[j.idx_q]),
                ("upper", model.upperPositionLimit[j.idx_q]),
                ("effort", model.effortLimit[j.idx_v]),
                ("velocity", model.velocityLimit[j.idx_v]),
            ):
                etree.SubElement(limit, key).text = repr(float(value))
    for t in vehicle.thrusters:
        link_frame = data.oMf[model.getFrameId(t.link, pin.BODY)]
        at = link_frame * pin.SE3(np.eye(3), t.position)
        prop = etree.SubElement(out, "link", name=f"{t.joint}_propeller")
        etree.SubElement(prop, "pose").text = _text(
            [*at.translation, *pin.rpy.matrixToRpy(at.rotation)]
        )
        e = etree.SubElement(out, "joint", name=t.joint, type="continuous")
        etree.SubElement(e, "parent").text = t.link
        etree.SubElement(e, "child").text = f"{t.joint}_propeller"
        ax = etree.SubElement(e, "axis")
        etree.SubElement(ax, "xyz").text = _text(t.direction)  # the joint frame has the link's axes
        _plugin(
            out,
            "gz-sim-thruster-system",
            THRUSTER,
            [
                ("joint_name", t.joint),
                ("thrust_coefficient", t.thrust_coefficient),
                ("propeller_diameter", t.propeller_diameter),
                ("fluid_density", t.fluid_density),
                ("min_thrust_cmd", t.min_command),
                ("max_thrust_cmd", t.max_command),
            ],
        )
    for p in vehicle.params.links:
        plugin = etree.SubElement(
            out, "plugin", filename="gz-sim-hydrodynamics-system", name=HYDRODYNAMICS
        )
        etree.SubElement(plugin, "link_name").text = p.name
        etree.SubElement(plugin, "water_density").text = repr(float(vehicle.params.density))
        if not vehicle.params.added_mass_coriolis:
            etree.SubElement(plugin, "disable_coriolis").text = "true"
        for i, f in enumerate(FORCE):
            for j, u in enumerate(VELOCITY):
                if p.added_mass[i, j] != 0.0:
                    etree.SubElement(plugin, f"{f}Dot{u}").text = repr(-float(p.added_mass[i, j]))
            etree.SubElement(plugin, f"{f}{VELOCITY[i]}").text = repr(-float(p.linear_damping[i]))
            etree.SubElement(plugin, f"{f}{VELOCITY[i]}abs{VELOCITY[i]}").text = repr(
                -float(p.quadratic_damping[i])
            )
            for j, u in enumerate(VELOCITY):
                if p.linear_coupling[i, j] != 0.0:
                    etree.SubElement(plugin, f"{f}{u}").text = repr(-float(p.linear_coupling[i, j]))
                if p.quadratic_coupling[i, j] != 0.0:
                    etree.SubElement(plugin, f"{f}{u}abs{u}").text = repr(
                        -float(p.quadratic_coupling[i, j])
                    )
        if vehicle.default_current is not None:
            etree.SubElement(plugin, "default_current").text = _text(vehicle.default_current)
    for surface in vehicle.surfaces:
        center = wet[surface.link].center if surface.link in wet else np.zeros(3)
        values = [
            ("link_name", surface.link),
            ("a0", surface.a0),
            ("cla", surface.cla),
            ("cda", surface.cda),
            ("alpha_stall", surface.alpha_stall),
            ("cla_stall", surface.cla_stall),
            ("cda_stall", surface.cda_stall),
            ("cma", surface.cma),
            ("cma_stall", surface.cma_stall),
            ("reversible", "true" if surface.reversible else "false"),
            ("area", surface.area),
            ("air_density", surface.fluid_density),
            ("cp", _text(surface.cp - center)),  # in the written link's frame
            ("forward", _text(surface.forward)),
            ("upward", _text(surface.upward)),
        ]
        _plugin(out, "gz-sim-lift-drag-system", LIFT_DRAG, values)
    fin = vehicle.params.fin
    if fin is not None:
        keys = ("frame", "span", "chord", "beta", "mass_factor")
        _plugin(out, "biofish_pin", LIGHTHILL, [(k, getattr(fin, k)) for k in keys])
    path.write_bytes(etree.tostring(sdf, pretty_print=True, xml_declaration=True, encoding="utf-8"))
    return path


def _sdf_joint(joint: Any) -> tuple[str, np.ndarray]:
    name = joint.shortname()
    units = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return "revolute", np.array(units[name[-1]])
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "prismatic", np.array(units[name[-1]])
    if name == "JointModelRevoluteUnaligned":
        return "revolute", np.array(joint.extract().axis)
    if name == "JointModelPrismaticUnaligned":
        return "prismatic", np.array(joint.extract().axis)
    raise InvalidParameterError("joint", name, "a revolute or prismatic joint (SDF)")
