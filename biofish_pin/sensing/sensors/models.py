r"""The built-in sensors: IMU, DVL, pressure, AHRS, tail encoders and an absolute position fix.

Frames: world W (z up, gravity :math:`g_W = (0, 0, -9.81)`), the sensor's frame H (the base
link's frame, x forward, or the frame it is mounted on: ``mount=``); :math:`R` maps H to W.
Each sensor states what it reads:

* :class:`IMU`: gyroscope :math:`\omega_H` [rad/s] and accelerometer **specific force** at its
  mounting point :math:`r` (in H) [m/s²]:
  :math:`f = a_o + \dot\omega\times r + \omega\times(\omega\times r) - R^\top g_W`,
  :math:`a_o` the classical acceleration of the base origin in H (mean over the sample, as a
  delta-velocity IMU reports).  At rest, level, it reads :math:`+9.81` on the up axis.
* :class:`DVL`: base-frame velocity relative to the bottom, :math:`v_H`, or to the water,
  :math:`v_H - R^\top v_{water}` [m/s]; dropouts (lost bottom lock).
* :class:`PressureSensor`: depth below the surface :math:`-z` [m], through the pressure
  :math:`p = p_{atm} + \rho g\,(-z)`: the reported depth is
  :math:`(p - \hat p_{atm})/(\hat\rho g)`, so a wrong atmospheric pressure or density shows as
  an offset or a scale error.
* :class:`AHRS`: roll, pitch, yaw [rad] of R (ZYX), with a heading error on yaw.
* :class:`JointEncoders`: the angles of the joints after the base [rad], quantised to
  ``2π / counts`` (not mounted on a frame).
* :class:`PositionFix`: base position in W [m] (a USBL-like fix, low rate, with latency).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..._validation import as_vector, check_positive
from ...exceptions import InvalidParameterError
from .base import ErrorModel, Sensor, Truth, channel_values

STANDARD_GRAVITY = 9.80665  # [m/s²]


class IMU(Sensor):
    """Gyroscope and accelerometer (module docstring).

    Args:
        rate: sample rate [Hz]; latency, dropout: as :class:`~biofish_pin.sensing.sensors.base.Sensor`.
        gyro_density: angle random walk [rad/s/√Hz]; gyro_bias [rad/s]; gyro_bias_walk
            [rad/s²/√Hz]; accel_density: velocity random walk [m/s²/√Hz]; accel_bias [m/s²];
            accel_bias_walk [m/s³/√Hz]; gyro_quantum [rad/s]; accel_quantum [m/s²].
        lever_arm: measuring point :math:`r` in the mount's frame [m] (the base's by default).
        mount: the frame the IMU is fixed to (None: the base; :class:`Sensor`).
    """

    kind = "imu"
    size = 6
    frame = "gyro ω_H [rad/s] (0:3), specific force f_H at the mount [m/s²] (3:6), base frame"

    def __init__(
        self,
        rate: float = 1000.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        gyro_density: Any = 0.0,
        gyro_bias: Any = 0.0,
        gyro_bias_walk: Any = 0.0,
        accel_density: Any = 0.0,
        accel_bias: Any = 0.0,
        accel_bias_walk: Any = 0.0,
        gyro_quantum: float = 0.0,
        accel_quantum: float = 0.0,
        lever_arm: Any = (0.0, 0.0, 0.0),
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout, mount)
        self.gyro = ErrorModel(
            3, gyro_density, gyro_bias, gyro_bias_walk, gyro_quantum, name="gyro"
        )
        self.accel = ErrorModel(
            3, accel_density, accel_bias, accel_bias_walk, accel_quantum, name="accel"
        )
        self.lever_arm = as_vector("lever_arm", lever_arm, 3)

    def channels(self) -> list[ErrorModel]:
        return [self.gyro, self.accel]

    def ideal(self, truth: Truth) -> np.ndarray:
        w, dw = truth.twist[3:], truth.accel[3:]
        r = self.lever_arm
        f = truth.accel[:3] + np.cross(dw, r) + np.cross(w, np.cross(w, r))
        f = f - truth.rotation.T @ truth.gravity
        return np.concatenate([w, f])


class DVL(Sensor):
    """Doppler velocity log: base-frame velocity over the bottom or through the water.

    Args:
        density: velocity noise density [m/s/√Hz]; bias [m/s]; scale: scale-factor error
            (dimensionless, e.g. 0.002 for 0.2 %); reference: ``"bottom"`` or ``"water"``.
    """

    kind = "dvl"
    size = 3
    frame = "velocity of the base origin in the base frame [m/s], over the bottom or the water"

    def __init__(
        self,
        rate: float = 8.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        density: Any = 0.0,
        bias: Any = 0.0,
        scale: float = 0.0,
        reference: str = "bottom",
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout, mount)
        if reference not in ("bottom", "water"):
            raise InvalidParameterError("reference", reference, "'bottom' or 'water'")
        self.reference = reference
        self.scale = float(channel_values("scale", scale, 1)[0])
        if not np.isfinite(self.scale) or abs(self.scale) >= 1.0:
            raise InvalidParameterError("scale", scale, "a scale-factor error in (-1, 1)")
        self.noise = ErrorModel(3, density, bias)

    def ideal(self, truth: Truth) -> np.ndarray:
        v = truth.twist[:3]
        if self.reference == "water":
            v = v - truth.rotation.T @ truth.current
        return (1.0 + self.scale) * v


class PressureSensor(Sensor):
    """Depth from pressure.

    Args:
        density: depth noise density [m/√Hz]; quantum: depth resolution [m];
        water_density: true ρ [kg/m³]; assumed_density: the ρ̂ the driver divides by;
        atmosphere_error: error of the assumed atmospheric pressure [Pa].
    """

    kind = "pressure"
    size = 1
    frame = "depth below the surface z = 0 [m] (positive down)"

    def __init__(
        self,
        rate: float = 20.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        density: float = 0.0,
        quantum: float = 0.0,
        water_density: float = 1000.0,
        assumed_density: float = 1000.0,
        atmosphere_error: float = 0.0,
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout, mount)
        self.rho = check_positive("water_density", water_density)
        self.rho_hat = check_positive("assumed_density", assumed_density)
        self.atmosphere_error = float(channel_values("atmosphere_error", atmosphere_error, 1)[0])
        self.noise = ErrorModel(1, density, 0.0, 0.0, quantum)

    def ideal(self, truth: Truth) -> np.ndarray:
        depth = -truth.pose[2]
        gauge = self.rho * STANDARD_GRAVITY * depth - self.atmosphere_error
        return np.array([gauge / (self.rho_hat * STANDARD_GRAVITY)])


class AHRS(Sensor):
    """Attitude and heading: roll, pitch, yaw [rad] with noise and a heading error.

    Args:
        density: attitude noise density [rad/√Hz] (roll, pitch, yaw); heading_error: constant
            yaw error [rad] (magnetic disturbance, declination).
    """

    kind = "ahrs"
    size = 3
    frame = "roll, pitch, yaw (ZYX Euler angles of R) [rad]"

    def __init__(
        self,
        rate: float = 100.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        density: Any = 0.0,
        heading_error: float = 0.0,
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout, mount)
        heading = float(channel_values("heading_error", heading_error, 1)[0])
        self.noise = ErrorModel(3, density, (0.0, 0.0, heading))

    def ideal(self, truth: Truth) -> np.ndarray:
        return truth.pose[3:].copy()


class JointEncoders(Sensor):
    """The angles of every joint after the base [rad] (however many the vehicle has),
    quantised to one count.

    Args:
        counts: counts per revolution (0: no quantisation).
    """

    kind = "encoders"
    size = 0  # one per joint of the vehicle: the reading's length is the vehicle's
    frame = "joint angles after the base [rad]"

    def __init__(
        self,
        rate: float = 1000.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        counts: int = 0,
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout)
        if mount is not None:
            raise InvalidParameterError(
                "mount", mount, "none: encoders read the joints, not a frame"
            )
        if isinstance(counts, bool) or not isinstance(counts, (int, np.integer)) or counts < 0:
            raise InvalidParameterError("counts", counts, "an integer >= 0")
        self.counts = int(counts)
        # one channel broadcast over every joint: quantisation is per component
        self.noise = ErrorModel(1, 0.0, 0.0, 0.0, 2.0 * np.pi / counts if counts else 0.0)

    def ideal(self, truth: Truth) -> np.ndarray:
        return truth.joint_q.copy()

    def corrupt(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        return self.noise.apply(x, self.rate, z[:0], z[:0])  # quantisation only: no draws


class PositionFix(Sensor):
    """An absolute position fix of the base in the world frame [m] (USBL-like).

    Args:
        density: position noise density [m/√Hz].
    """

    kind = "position_fix"
    size = 3
    frame = "base position in the world frame [m]"

    def __init__(
        self,
        rate: float = 1.0,
        latency: float = 0.0,
        dropout: float = 0.0,
        density: Any = 0.0,
        mount: str | None = None,
    ) -> None:
        super().__init__(rate, latency, dropout, mount)
        self.noise = ErrorModel(3, density)

    def ideal(self, truth: Truth) -> np.ndarray:
        return truth.pose[:3].copy()
