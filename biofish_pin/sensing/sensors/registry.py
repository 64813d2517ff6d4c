"""The registry of sensor types (entry-point group ``biofish_pin.sensors``), with the built-in
sensors of :mod:`.models` registered by their ``kind``."""

from __future__ import annotations

from ...registry import Entry, Registry
from .models import AHRS, DVL, IMU, JointEncoders, PositionFix, PressureSensor

#: The registry of sensor types (entry-point group ``biofish_pin.sensors``).
registry = Registry(
    "sensor",
    "biofish_pin.sensors",
    adapt=lambda name, obj, origin: Entry(name, obj, cls=obj, origin=origin),
)
for _cls in (IMU, DVL, PressureSensor, AHRS, JointEncoders, PositionFix):
    registry.register(name=_cls.kind, factory=_cls, cls=_cls, label=_cls.__name__, doc=_cls.frame)

#: ``names()``, ``get(name)``, ``register(...)``, ...: the registry's methods at module level
names, get, register, unregister, build, label = registry.api()
