"""Modelling variants of a vehicle: the textbook form, or the choices of Fossen's Python
Vehicle Simulator (PVS) all at once.

``variant="pvs"`` makes a vehicle follow PVS's ``remus100.py`` where PVS departs from the
textbook equations (Fossen 2021), so a run can be checked against PVS term by term:

* the added mass's Coriolis matrix without the Munk moment in yaw and the quadratic pitching
  terms (:attr:`~biofish_pin.hydro.HydroParams.munk_moment` false);
* the cross-flow drag summed over PVS's 21 stations instead of integrated
  (:attr:`~biofish_pin.hydro.params.HullParams.crossflow_sum`);
* the propeller's advance speed from the vehicle's whole speed over ground instead of the water's
  speed along the shaft (:class:`~biofish_pin.actuators.Propeller`'s ``advance``);
* the fins' lift from their deflection alone, at the base's speed, instead of from their angle
  of attack in the water at the fin (:class:`~biofish_pin.actuators.ControlFin`'s ``flow``).

PVS also rotates a current by the heading alone and integrates with Euler's method; the first
is not offered here (a current is rotated by the whole attitude), the second is the
``integrator`` of a run.
"""

from __future__ import annotations

import dataclasses

from ..exceptions import InvalidParameterError
from .vehicle import Vehicle

#: The variants a vehicle with a hull, fins or a propeller can be built in.
VARIANTS = ("textbook", "pvs")


def with_variant(vehicle: Vehicle, variant: str) -> Vehicle:
    """``vehicle`` in ``variant`` (module docstring; ``"textbook"`` returns it unchanged)."""
    if variant not in VARIANTS:
        raise InvalidParameterError("variant", variant, f"one of {VARIANTS}")
    if variant == "textbook":
        return vehicle
    params = vehicle.params
    hull = None if params.hull is None else dataclasses.replace(params.hull, crossflow_sum="pvs")
    pvs = {"propeller": {"advance": "speed"}, "fin": {"flow": "body"}}
    flow = tuple(
        dataclasses.replace(a, params={**a.params, **pvs.get(a.kind, {})})
        for a in vehicle.flow_actuators
    )
    return dataclasses.replace(
        vehicle,
        name=f"{vehicle.name}-pvs",
        params=dataclasses.replace(params, munk_moment=False, hull=hull),
        flow_actuators=flow,
        source=vehicle.source + "; PVS's modelling choices (variant='pvs')",
    )
