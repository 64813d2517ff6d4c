"""Sensor suites by name: ``ideal``, ``consumer``, ``tactical``, ``navigation``, or a TOML file.

A suite is a set of sensors with their settings.  ``ideal`` has none: the controller reads
the plant's exact state, as the paper does.  The others carry representative figures of a
class of hardware, taken from the datasheets named in ``docs/sensors.md`` and converted to
SI (:mod:`biofish_pin.sensing.sensors.base` for the error model).  A TOML file makes a custom suite::

    name = "my-vehicle"
    base = "consumer"            # optional: start from a built-in suite
    [imu]
    gyro_density = 1.0e-4        # [rad/s/√Hz]
    [dvl]
    rate = 4.0                   # [Hz]
    [position_fix]               # add a sensor the base has not
    rate = 0.5

Each table is a sensor of the registry (``biofish_pin.sensing.sensors.names()``) with the keyword
arguments of its class; ``enabled = false`` removes one from the base.
"""

from __future__ import annotations

import copy
import difflib
import inspect
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import InvalidParameterError
from ...fileio import read_regular_file
from .base import Reading, Sensor, Truth
from .registry import registry

DEG = math.pi / 180.0
#: [°/√h] → [rad/s/√Hz]
DEG_PER_SQRT_HOUR = DEG / 60.0
#: [µg/√Hz] → [m/s²/√Hz]
MICRO_G = 9.80665e-6

#: The built-in suites: sensor name → its class's keyword arguments (SI units).
SUITES: dict[str, dict[str, dict[str, Any]]] = {
    "ideal": {},
    # consumer MEMS (Bosch BMI088-class IMU, BNO055-class AHRS, Water Linked A50-class DVL,
    # MS5837-30BA (Blue Robotics Bar30) pressure, 12-bit magnetic encoders)
    "consumer": {
        "imu": {
            "rate": 1000.0,
            "gyro_density": 0.014 * DEG,
            "gyro_bias": (0.5 * DEG, -0.4 * DEG, 0.3 * DEG),
            "gyro_bias_walk": 1e-5,
            "accel_density": 175.0 * MICRO_G,
            "accel_bias": (0.05, -0.04, 0.03),
            "accel_bias_walk": 1e-4,
            "lever_arm": (0.05, 0.0, 0.02),
        },
        "ahrs": {"rate": 100.0, "density": 0.05 * DEG, "heading_error": 2.0 * DEG},
        "dvl": {"rate": 10.0, "density": 0.01 / math.sqrt(10.0), "scale": 0.01, "dropout": 0.05},
        "pressure": {
            "rate": 20.0,
            "density": 0.002 / math.sqrt(20.0),
            "quantum": 0.002,
            "atmosphere_error": 1000.0,
        },
        "encoders": {"rate": 1000.0, "counts": 4096},
    },
    # tactical grade (Honeywell HG4930-class IMU, SBG Ellipse-class AHRS, Nortek DVL1000-class
    # DVL, Keller 33X-class pressure, 17-bit absolute encoders, a USBL fix)
    "tactical": {
        "imu": {
            "rate": 1000.0,
            "gyro_density": 0.04 * DEG_PER_SQRT_HOUR,
            "gyro_bias": (1e-5, -1e-5, 5e-6),
            "gyro_bias_walk": 1e-7,
            "accel_density": 0.06 / 60.0,
            "accel_bias": (2.5e-4, -2.0e-4, 1.5e-4),
            "accel_bias_walk": 1e-6,
            "lever_arm": (0.05, 0.0, 0.02),
        },
        "ahrs": {"rate": 100.0, "density": 0.005 * DEG, "heading_error": 0.2 * DEG},
        "dvl": {"rate": 8.0, "density": 0.003 / math.sqrt(8.0), "scale": 0.001, "dropout": 0.02},
        "pressure": {"rate": 20.0, "density": 0.0005 / math.sqrt(20.0), "atmosphere_error": 10.0},
        "encoders": {"rate": 1000.0, "counts": 2**17},
        "position_fix": {"rate": 1.0, "latency": 0.5, "density": 0.1},
    },
    # navigation grade (FOG inertial navigation, Exail Phins-class), tactical aiding
    "navigation": {
        "imu": {
            "rate": 1000.0,
            "gyro_density": 0.0025 * DEG_PER_SQRT_HOUR,
            "gyro_bias": (5e-8, -5e-8, 3e-8),
            "accel_density": 0.01 / 60.0,
            "accel_bias": (5e-5, -4e-5, 3e-5),
            "lever_arm": (0.05, 0.0, 0.02),
        },
        "ahrs": {"rate": 100.0, "density": 0.001 * DEG, "heading_error": 0.01 * DEG},
        "dvl": {"rate": 8.0, "density": 0.003 / math.sqrt(8.0), "scale": 0.001, "dropout": 0.02},
        "pressure": {"rate": 20.0, "density": 0.0005 / math.sqrt(20.0), "atmosphere_error": 10.0},
        "encoders": {"rate": 1000.0, "counts": 2**17},
        "position_fix": {"rate": 1.0, "latency": 0.5, "density": 0.1},
    },
}

#: Largest suite file read [bytes].
MAX_SUITE_BYTES = 1 << 20


def setting_keys(factory: Any) -> list[str]:
    """The settings a sensor's factory takes (its keyword parameters), or [] when it takes
    any (``**kwargs``)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return []
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return []
    return [
        n for n, p in sig.parameters.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    ]


def check_setting_keys(sensor: str, factory: Any, settings: dict[str, Any]) -> None:
    """Refuse a setting the sensor does not take, naming the valid ones and the closest
    (Gymnasium-style "did you mean").

    Raises:
        InvalidParameterError: ``<sensor>.<key>``, with the sensor's settings.
    """
    valid = setting_keys(factory)
    for key in settings:
        if valid and key not in valid:
            close = difflib.get_close_matches(key, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InvalidParameterError(
                f"{sensor}.{key}", settings[key], f"a setting of {sensor}, one of {valid}{hint}"
            )


class SensorSuite:
    """A named set of sensors, stepped together (in the order of their names).

    Args:
        name: the suite's name.
        settings: sensor name → keyword arguments of its registered class.

    Raises:
        InvalidParameterError: an unknown sensor or a bad setting (naming both).
    """

    def __init__(self, name: str, settings: dict[str, dict[str, Any]]) -> None:

        self.name = name
        self.settings = copy.deepcopy(settings)
        #: sensor name → its mount's placement in the base frame (set when the suite is
        #: mounted on a vehicle: :class:`~biofish_pin.sensing.mounting.Mounts`)
        self.placements: dict[str, pin.SE3] = {}
        self.sensors: dict[str, Sensor] = {}
        for key in sorted(settings):
            entry = registry.get(key)
            kw = dict(settings[key])
            check_setting_keys(key, entry.factory, kw)
            try:
                self.sensors[entry.name] = entry.factory(**kw)
            except TypeError as err:
                raise InvalidParameterError(f"sensor {key}", kw, f"its settings ({err})") from None
            except InvalidParameterError as err:  # name the sensor as well as the setting
                raise InvalidParameterError(f"{key}.{err.name}", err.value, err.expected) from None

    @property
    def ideal(self) -> bool:
        """True for a suite with no sensor (the controller reads the exact state)."""
        return not self.sensors

    def lever_arm(self, name: str) -> np.ndarray:
        """Where sensor ``name`` measures, in the base frame [m]: its own ``lever_arm`` (in
        its mount's axes; none: its origin) through its mount's placement on the base."""
        sensor = self.sensors[name]
        arm = np.asarray(getattr(sensor, "lever_arm", np.zeros(3)), dtype=float)
        placement = self.placements.get(name)
        return arm.copy() if placement is None else np.asarray(placement.act(arm))

    def reset(self, dt: float, seed: int) -> None:
        """Prepare every sensor for a run of control period ``dt`` [s] and seed ``seed``."""
        for k, s in enumerate(self.sensors.values()):
            s.reset(dt, seed, k)

    def step(self, p: int, truth: Truth) -> dict[str, Reading | None]:
        """Every sensor's reading at control step ``p``."""
        return {name: s.step(p, truth) for name, s in self.sensors.items()}

    def __repr__(self) -> str:
        return f"SensorSuite({self.name!r}, {sorted(self.sensors)})"


def suites() -> tuple[str, ...]:
    """The built-in suite names."""
    return tuple(SUITES)


def load_suite(spec: str | Path | SensorSuite, *, what: str = "sensors") -> SensorSuite:
    """A suite from a built-in name, a TOML file (module docstring) or a suite itself
    (``what`` names the value in errors).

    Raises:
        InvalidParameterError: an unknown name, an unreadable or malformed file, or a bad
            setting.
    """
    if isinstance(spec, SensorSuite):
        return spec
    if isinstance(spec, str) and spec in SUITES:
        return SensorSuite(spec, SUITES[spec])
    path = Path(spec) if isinstance(spec, (str, Path)) else None
    if path is None or path.suffix != ".toml":
        raise InvalidParameterError(
            what, spec, f"a suite name of {suites()} or the path of a .toml suite file"
        )
    try:
        raw = read_regular_file(path, MAX_SUITE_BYTES)
    except OSError as err:
        raise InvalidParameterError(
            what, str(path), f"a readable suite file under 1 MiB ({err.strerror})"
        ) from None
    try:
        doc = tomllib.loads(raw.decode("utf-8-sig"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise InvalidParameterError(what, str(path), f"a UTF-8 TOML suite ({err})") from None
    except RecursionError:
        raise InvalidParameterError(what, str(path), "a TOML suite nested a few levels") from None
    base = doc.pop("base", None)
    name = doc.pop("name", path.stem)
    if base is not None and (not isinstance(base, str) or base not in SUITES):
        raise InvalidParameterError("base", base, f"one of {suites()}")
    if not isinstance(name, str) or not name:
        raise InvalidParameterError("name", name, "the suite's name (text)")
    settings = copy.deepcopy(SUITES[base]) if base else {}
    for key, table in doc.items():
        if not isinstance(table, dict):
            raise InvalidParameterError(key, table, "a [sensor] table of settings")
        table = dict(table)
        sensor = registry.get(key).name  # one name per sensor: [position-fix] is position_fix
        enabled = table.pop("enabled", True)
        if not isinstance(enabled, bool):
            raise InvalidParameterError(f"{key}.enabled", enabled, "true or false")
        if not enabled:
            settings.pop(sensor, None)
            continue
        settings[sensor] = {**settings.get(sensor, {}), **table}
    return SensorSuite(str(name), settings)
