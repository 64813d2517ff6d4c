"""The force-model registry: every water plug-in by name, built-ins and plug-ins alike.

>>> import biofish_pin as bf
>>> "added_mass" in bf.force_models.names()
True

Each entry's factory is ``make(params, **options) -> ForceModel``, where ``params`` is a
:class:`~biofish_pin.hydro.HydroParams` (:func:`~biofish_pin.hydro.load_hydro_params`).  A
third-party package adds a model with an entry point in the group
``biofish_pin.force_models`` naming such a factory (or an :class:`~biofish_pin.registry.Entry`).

A model's compiled translator ``translator(model, water, ctx)`` writes its numbers into the
``water`` dict of the compiled core (the keys of ``WaterSpec`` in ``cpp/core.hpp``) from its
fluid context ``ctx``; it is looked up by the model's exact class.  A model without one runs
on the Python backend.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import BackendError
from ..registry import Entry, Param, Registry
from . import (
    AddedMass,
    Buoyancy,
    CrossFlowDrag,
    Damping,
    ForceModel,
    FroudeKrylov,
    HullLiftDrag,
    HydroParams,
    LighthillThrust,
    PaperDisturbance,
)
from .context import FluidContext
from .disturbance import STATES
from .lift_drag import LiftDrag, LiftDragSurface

#: The registry of force models (entry-point group ``biofish_pin.force_models``).
registry = Registry(
    "force model",
    "biofish_pin.force_models",
    base=ForceModel,
    adapt=lambda name, obj, origin: Entry(name, obj, origin=origin),
)


def frame_spec(model: pin.Model, fid: int) -> dict:
    """A frame as the compiled core reads it: its parent joint and placement."""
    f = model.frames[fid]
    return {"parent": int(f.parentJoint), "placement": np.array(f.placement.homogeneous)}


def _density(m: ForceModel, density: float, w: dict) -> None:
    """The water density of the compiled plant: one for every force model."""
    if "density" in w and w["density"] != density:
        raise BackendError(m, "force models with different water densities")
    w["density"] = density


def _volumes(m: Buoyancy | FroudeKrylov, w: dict) -> None:
    v = np.array([p.volume for p in m.params.links])
    if "volumes" in w and not np.array_equal(v, w["volumes"]):
        raise BackendError(m, "buoyancy and Froude–Krylov with different volumes")
    _density(m, m.params.density, w)
    w["volumes"] = v


def translate_buoyancy(m: Buoyancy, w: dict, ctx: FluidContext) -> None:
    """Restoring forces: the link volumes and the water density."""
    w["restoring"] = True
    _volumes(m, w)


def translate_froude_krylov(m: FroudeKrylov, w: dict, ctx: FluidContext) -> None:
    """Froude–Krylov forces: the link volumes and the water density."""
    w["froude_krylov"] = True
    _volumes(m, w)


def translate_added_mass(m: AddedMass, w: dict, ctx: FluidContext) -> None:
    """Added mass: the 6×6 matrix of each link [kg, kg·m, kg·m²]."""
    w["added_mass"] = True
    w["MA"] = np.array(m._MA)
    w["added_mass_coriolis"], w["munk_moment"] = bool(m.coriolis), bool(m.munk)


def translate_damping(m: Damping, w: dict, ctx: FluidContext) -> None:
    """Linear and quadratic damping of each link (with the model's on/off flags)."""
    w["damping"] = True
    w["Dl"], w["Dq"] = np.array(m._Dl), np.array(m._Dq)
    w["decay"] = np.array(m._decay) if m.decays else np.zeros_like(m._Dl)
    w["Xl"], w["Xq"], w["Du"] = np.array(m._Xl), np.array(m._Xq), np.array(m._Du)


def _hull(m: HullLiftDrag | CrossFlowDrag, w: dict) -> None:
    h = m.hull
    numbers = {
        "hull_link": m.index, "hull_length": h.length, "hull_diameter": h.diameter,
        "hull_area": h.area, "hull_cd0": h.parasitic_drag, "hull_oswald": h.oswald,
        "hull_cd2d": h.crossflow_drag, "hull_factor": h.factor,
        "crossflow_pvs": h.crossflow_sum == "pvs",
    }  # fmt: skip
    for key, value in numbers.items():
        if key in w and w[key] != value:
            raise BackendError(m, "hull models of different hulls")
        w[key] = value
    _density(m, m.params.density, w)


def translate_hull_lift_drag(m: HullLiftDrag, w: dict, ctx: FluidContext) -> None:
    """The hull's lift and drag: its link, size and coefficients."""
    w["hull_lift_drag"] = True
    _hull(m, w)


def translate_crossflow(m: CrossFlowDrag, w: dict, ctx: FluidContext) -> None:
    """The hull's cross-flow drag: its link, size, coefficient and how it is summed."""
    w["crossflow"] = True
    _hull(m, w)


def translate_lighthill(m: LighthillThrust, w: dict, ctx: FluidContext) -> None:
    """Lighthill thrust at one more fin: its frame, its virtual mass per length [kg/m] and
    times L_f [kg] (a plant may have any number of fins)."""
    w["lighthill"] = True
    fin = {"frame": frame_spec(ctx.model, ctx.frame_ids[m.fin.frame]), "m": float(m.m)}
    w.setdefault("fins", []).append(dict(fin, mL=float(m.mL)))


def translate_disturbance(m: PaperDisturbance, w: dict, ctx: FluidContext) -> None:
    """The paper's disturbance: its coefficients and which state it reads (it acts on the six
    coordinates of a floating base: an Euler or free-flyer root)."""
    root = ctx.model.joints[1].shortname() if ctx.model.njoints > 1 else ""
    if root not in ("JointModelFreeFlyer", "JointModelComposite"):
        raise BackendError(m, f"the disturbance of a floating base on a {root or 'fixed'} root")
    w["disturbance"] = True
    w["disturbance_state"] = STATES.index(m.state)
    w.update(k1=m.linear, k2=m.coulomb, k3=m.amplitude, omega=m.frequency)


def make_disturbance(params: HydroParams | None = None, **options: Any) -> PaperDisturbance:
    """The paper's disturbance (it takes no hydrodynamic parameters)."""
    return PaperDisturbance(**options)


registry.register(
    name="buoyancy",
    label="Buoyancy",
    factory=Buoyancy,
    cls=Buoyancy,
    translator=translate_buoyancy,
    doc="restoring forces: rho g V_k at each centre of buoyancy (gravity is Pinocchio's g(q))",
)
registry.register(
    name="added_mass",
    label="Added mass",
    factory=AddedMass,
    cls=AddedMass,
    translator=translate_added_mass,
    doc="-[M_A (nu_dot - nu_c_dot) + nu_r x* M_A nu_r] per link; M_A in the mass matrix",
)
registry.register(
    name="damping",
    label="Damping",
    factory=Damping,
    cls=Damping,
    translator=translate_damping,
    doc="-(D_l + D_q |nu_r|) nu_r per link",
    params=(
        Param("linear", True, "", "linear damping on", "bool"),
        Param("quadratic", True, "", "quadratic damping on", "bool"),
    ),
)
registry.register(
    name="lighthill",
    label="Lighthill thrust",
    factory=LighthillThrust,
    cls=LighthillThrust,
    translator=translate_lighthill,
    doc="large-amplitude elongated-body thrust at a fin's trailing edge (one model per fin)",
    options={"repeatable": True},
)
registry.register(
    name="froude_krylov",
    label="Froude–Krylov",
    factory=FroudeKrylov,
    cls=FroudeKrylov,
    translator=translate_froude_krylov,
    doc="rho V_k R_k^T u_c_dot: the pressure gradient of accelerating water",
)
registry.register(
    name="paper_disturbance",
    label="Paper disturbance",
    factory=make_disturbance,
    cls=PaperDisturbance,
    translator=translate_disturbance,
    doc="d = -k1 x - k2 sign(x) + k3 sin(omega t) on the base coordinates",
    params=(
        Param("state", "position", "", f"what x is, one of {STATES}", "str"),
        Param("linear", 0.3, "N/m, N·m/rad", "k1", low=0.0),
        Param("coulomb", 0.3, "N, N·m", "k2", low=0.0),
        Param("amplitude", 0.3, "N, N·m", "k3", low=0.0),
        Param("frequency", 0.3, "rad/s", "omega", low=0.0),
    ),
)

registry.register(
    name="hull_lift_drag",
    label="Hull lift and drag",
    factory=HullLiftDrag,
    cls=HullLiftDrag,
    translator=translate_hull_lift_drag,
    doc="a slender hull as a wing at its angle of attack (Fossen's forceLiftDrag)",
)
registry.register(
    name="crossflow_drag",
    label="Cross-flow drag",
    factory=CrossFlowDrag,
    cls=CrossFlowDrag,
    translator=translate_crossflow,
    doc="strip-theory drag of the sideways flow along a slender hull (Fossen's crossFlowDrag)",
)


def make_lift_drag(
    params: HydroParams | None = None, surfaces: tuple[LiftDragSurface, ...] = ()
) -> LiftDrag:
    """gz LiftDrag surfaces (they come with a vehicle read from SDF, ``Vehicle.surfaces``)."""
    return LiftDrag(tuple(surfaces))


def translate_lift_drag(m: LiftDrag, w: dict, ctx: FluidContext) -> None:
    """Each surface: its frame at the centre of pressure, axes and coefficients."""
    for s, name in zip(m.surfaces, m.frames, strict=True):
        w.setdefault("surfaces", []).append({
            "frame": frame_spec(ctx.model, ctx.frame_ids[name]),
            "forward": np.array(s.forward, dtype=float), "upward": np.array(s.upward, dtype=float),
            "area": float(s.area * m.factor), "a0": s.a0, "cla": s.cla, "cda": s.cda,
            "cma": s.cma, "alpha_stall": s.alpha_stall, "cla_stall": s.cla_stall,
            "cda_stall": s.cda_stall, "cma_stall": s.cma_stall, "rho": s.fluid_density,
            "reversible": bool(s.reversible),
        })  # fmt: skip


registry.register(
    name="lift_drag",
    label="Lift and drag (gz LiftDrag)",
    factory=make_lift_drag,
    cls=LiftDrag,
    translator=translate_lift_drag,
    doc="gz-sim's LiftDrag surfaces: lift, drag and moment with stall at each centre of pressure",
)

#: ``names()``, ``get(name)``, ``register(...)``, ...: the registry's methods at module level
names, get, register, unregister, build, label = registry.api()


def translator_of(model: ForceModel) -> Any:
    """The compiled translator of ``model``'s exact class, or None."""
    entry = registry.for_class(type(model))
    return None if entry is None else entry.translator


__all__ = [
    "build",
    "frame_spec",
    "get",
    "label",
    "names",
    "register",
    "registry",
    "translator_of",
    "unregister",
]
