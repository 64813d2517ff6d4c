"""Hydrodynamics as plug-in force models (see :mod:`biofish_pin.hydro.base`)."""

from __future__ import annotations

from .added_mass import AddedMass, spatial_cross_force
from .base import ForceModel, ForceModelSum
from .context import FluidContext
from .current import Current, SinusoidalCurrent, TimeVaryingCurrent, UniformCurrent
from .damping import Damping
from .disturbance import PaperDisturbance
from .froude_krylov import FroudeKrylov
from .hull import CrossFlowDrag, HullLiftDrag
from .lighthill import LighthillThrust
from .params import (
    FinParams,
    GaitParams,
    HullParams,
    HydroParams,
    LinkHydroParams,
    check_added_mass,
    load_hydro_params,
)
from .restoring import Buoyancy


def default_water(
    params: HydroParams,
    *,
    restoring: bool = True,
    added_mass: bool = True,
    damping: bool = True,
    lighthill: bool | None = None,
    froude_krylov: bool = True,
    hull: bool | None = None,
    disturbance: PaperDisturbance | None = None,
) -> ForceModelSum:
    """The standard set of water plug-ins for a vehicle, each switchable.

    Args:
        params: hydrodynamic parameters (:func:`load_hydro_params`).
        restoring, added_mass, damping, froude_krylov: include that plug-in.
        lighthill: include Lighthill's tail thrust (None: when the vehicle has a fin; True
            for a vehicle without one is a typed error).
        hull: include the hull's lift, drag and cross-flow drag (:class:`HullLiftDrag`,
            :class:`CrossFlowDrag`; None: when the vehicle has a ``[hull]`` table).
        disturbance: an extra disturbance model (e.g. :class:`PaperDisturbance`).
    """
    models: list[ForceModel] = []
    if restoring:
        models.append(Buoyancy(params))
    if added_mass:
        models.append(AddedMass(params))
    if damping:
        models.append(Damping(params))
    if lighthill or (lighthill is None and params.fin is not None):
        models.append(LighthillThrust(params))
    if froude_krylov:
        models.append(FroudeKrylov(params))
    if hull or (hull is None and params.hull is not None):
        models += [HullLiftDrag(params), CrossFlowDrag(params)]
    if disturbance is not None:
        models.append(disturbance)
    return ForceModelSum(models)


__all__ = [
    "AddedMass",
    "Buoyancy",
    "CrossFlowDrag",
    "Current",
    "Damping",
    "FinParams",
    "FluidContext",
    "ForceModel",
    "ForceModelSum",
    "FroudeKrylov",
    "GaitParams",
    "HullLiftDrag",
    "HullParams",
    "HydroParams",
    "LighthillThrust",
    "LinkHydroParams",
    "PaperDisturbance",
    "SinusoidalCurrent",
    "TimeVaryingCurrent",
    "UniformCurrent",
    "check_added_mass",
    "default_water",
    "load_hydro_params",
    "spatial_cross_force",
]
