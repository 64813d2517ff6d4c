"""Actuators between a controller's generalized force and the water: thrusters and allocation.

``bf.actuators`` is a registry of thrust models (``names()``, ``get``, ``build``, entry-point
group ``biofish_pin.actuators``): ``joint_motor`` (a joint's torque, passed through within its
effort limit), ``thruster`` (gz-sim's quadratic rotor, :class:`QuadraticThruster`) and
``t200`` (Blue Robotics' measured T200 curve, :class:`CurveThruster`), and the models whose
force depends on the flow (:mod:`.flow`): ``fin`` (a rudder or stern plane,
:class:`ControlFin`) and ``propeller`` (a torpedo AUV's, :class:`Propeller`). :mod:`.allocation`
maps a generalized force to one output per actuator (a weighted pseudo-inverse that
redistributes what saturates), and :class:`ThrustActuator` puts allocation and thruster
dynamics in the loop, so a time-delay law reads the generalized force the thrusters produced.
"""

from __future__ import annotations

from .allocation import Allocator, QPAllocator
from .fins import ControlFin
from .flow import FlowModel
from .propeller import Propeller
from .registry import build, get, label, names, register, registry, unregister
from .thrust_actuator import ThrustActuator
from .thrusters import T200_16V, CurveThruster, JointMotorModel, QuadraticThruster, ThrustModel

__all__ = [
    "T200_16V",
    "Allocator",
    "ControlFin",
    "CurveThruster",
    "FlowModel",
    "JointMotorModel",
    "Propeller",
    "QPAllocator",
    "QuadraticThruster",
    "ThrustActuator",
    "ThrustModel",
    "build",
    "get",
    "label",
    "names",
    "register",
    "registry",
    "unregister",
]
