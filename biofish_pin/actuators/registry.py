"""The registry of thrust models (``bf.actuators``), entry-point group
``biofish_pin.actuators``: an :class:`~biofish_pin.registry.Entry` whose factory returns a
:class:`~biofish_pin.actuators.thrusters.ThrustModel`."""

from __future__ import annotations

import math
from typing import Any

from numpy.typing import ArrayLike

from ..registry import Entry, Param, Registry
from .fins import FIN_FLOWS, ControlFin
from .propeller import ADVANCES, Propeller
from .thrusters import CurveThruster, JointMotorModel, QuadraticThruster, ThrustModel

registry = Registry("actuator", "biofish_pin.actuators", base=ThrustModel)
names, get, register, unregister, build, label = registry.api()

register(
    Entry(
        "joint_motor",
        JointMotorModel,
        params=(
            Param("effort", None, "N·m", "the effort limit (inf: none)", low=0.0, strict=True),
        ),
        cls=ThrustModel,
        doc="a joint's torque within its effort limit",
    )
)
register(
    Entry(
        "thruster",
        QuadraticThruster,
        params=(
            Param("thrust_coefficient", None, "", "C_T", low=0.0, strict=True),
            Param("propeller_diameter", None, "m", "D", low=0.0, strict=True),
            Param("fluid_density", 1000.0, "kg/m³", "rho", low=0.0, strict=True),
            Param("time_constant", 0.0, "s", "the rotor's first-order lag", low=0.0),
            Param("min_command", -1000.0, "N", "the most negative thrust command"),
            Param("max_command", 1000.0, "N", "the largest thrust command"),
        ),
        cls=ThrustModel,
        doc="gz-sim's thruster: C_T rho D^4 w|w| with a rotor lag",
    )
)
register(
    Entry(
        "t200",
        CurveThruster,
        params=(Param("time_constant", 0.0, "s", "the motor's first-order lag", low=0.0),),
        cls=ThrustModel,
        doc="Blue Robotics T200, its measured 16 V thrust curve",
    )
)


def make_fin(
    position: ArrayLike, axis: ArrayLike, chord: ArrayLike = (1.0, 0.0, 0.0), **params: Any
) -> ControlFin:
    """A :class:`ControlFin` at ``position`` [m] lifting along ``axis``, chord along ``chord``
    (the base frame's vectors; the scalars are the entry's parameters)."""
    return ControlFin(position=position, lift_axis=axis, chord_axis=chord, **params)


def make_propeller(position: ArrayLike, axis: ArrayLike, **params: Any) -> Propeller:
    """A :class:`Propeller` at ``position`` [m] pushing along ``axis`` (base frame)."""
    return Propeller(position=position, axis=axis, **params)


register(
    Entry(
        "fin",
        make_fin,
        params=(
            Param("area", None, "m²", "A", low=0.0, strict=True),
            Param("lift_slope", None, "1/rad", "C_L,delta", low=0.0, strict=True),
            Param("max_deflection", math.radians(15.0), "rad", "delta_max", low=0.0, strict=True),
            Param("time_constant", 0.0, "s", "the deflection's first-order lag", low=0.0),
            Param("fluid_density", 1000.0, "kg/m³", "rho", low=0.0, strict=True),
            Param("flow", "local", "", f"where it reads the flow, one of {FIN_FLOWS}", kind="str"),
        ),
        cls=ThrustModel,
        doc="a rudder or stern plane: lift 1/2 rho U^2 A C_L,delta delta and its induced drag",
    )
)
register(
    Entry(
        "propeller",
        make_propeller,
        params=(
            Param("diameter", None, "m", "D", low=0.0, strict=True),
            Param("kt0", None, "", "K_T at J = 0", low=0.0, strict=True),
            Param("kq0", None, "", "K_Q at J = 0", low=0.0, strict=True),
            Param("kt_max", None, "", "K_T at J_max"),
            Param("kq_max", None, "", "K_Q at J_max"),
            Param("j_max", None, "", "J_max", low=0.0, strict=True),
            Param("max_rpm", None, "rpm", "n_max", low=0.0, strict=True),
            Param("thrust_deduction", 0.0, "", "t", low=0.0),
            Param("wake_fraction", 0.0, "", "w", low=0.0),
            Param("torque_factor", 1.0, "", "the share of the shaft torque on the hull"),
            Param("time_constant", 0.0, "s", "the shaft speed's first-order lag", low=0.0),
            Param("fluid_density", 1000.0, "kg/m³", "rho", low=0.0, strict=True),
            Param("advance", "axial", "", f"the advance speed, one of {ADVANCES}", kind="str"),
        ),
        cls=ThrustModel,
        doc="a torpedo AUV's propeller: thrust and torque linear in the advance ratio",
    )
)
