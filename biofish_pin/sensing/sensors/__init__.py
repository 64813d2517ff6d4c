"""Sensors between the plant and the controller: a registry of sensor types and named suites.

>>> import biofish_pin as bf
>>> bf.sensors.names()
('imu', 'dvl', 'pressure', 'ahrs', 'encoders', 'position_fix')
>>> bf.sensors.suites()
('ideal', 'consumer', 'tactical', 'navigation')

A third-party sensor type registers with an entry point in the group ``biofish_pin.sensors``
(a :class:`~biofish_pin.sensing.sensors.base.Sensor` subclass); suites name it by its entry name.
The sensing stage that runs the suite, an estimator and the controller in the loop is
:mod:`biofish_pin.sensing.stage`.
"""

from __future__ import annotations

from .base import ErrorModel, Reading, Sensor, Truth, TruthProbe
from .models import AHRS, DVL, IMU, JointEncoders, PositionFix, PressureSensor
from .registry import build, get, label, names, register, registry, unregister
from .suites import SUITES, SensorSuite, load_suite, suites

__all__ = [
    "AHRS",
    "DVL",
    "IMU",
    "SUITES",
    "ErrorModel",
    "JointEncoders",
    "PositionFix",
    "PressureSensor",
    "Reading",
    "Sensor",
    "SensorSuite",
    "Truth",
    "TruthProbe",
    "build",
    "get",
    "label",
    "load_suite",
    "names",
    "register",
    "registry",
    "suites",
    "unregister",
]
