r"""A navigation extended Kalman filter fusing IMU, DVL, depth, AHRS and a position fix.

The filter is the strapdown-aided form of Fossen, *Handbook of Marine Craft Hydrodynamics and
Motion Control* (2nd ed., 2021, ch. 14, "aided inertial navigation"), with Euler angles as the
attitude states.  State :math:`x = (p_W, v_W, \Theta, b_a)` (12): base position and velocity
in the world frame, ZYX Euler angles (roll, pitch, yaw) and the accelerometer bias in the base
frame.  Propagation at every control step with the IMU (specific force :math:`f`, rate
:math:`\omega`), explicit Euler over :math:`\Delta t`:

.. math::  p \leftarrow p + v\Delta t,\quad v \leftarrow v + \big(R(\Theta)(f - b_a) + g_W\big)\Delta t,
   \quad \Theta \leftarrow \Theta + J_{rpy}^{-1}(\Theta)\,\omega\,\Delta t,\quad b_a \leftarrow b_a,

:math:`P \leftarrow F P F^\top + Q`, :math:`F` the Jacobian of that step (the rotation terms by
central differences), :math:`Q` from the IMU's noise densities (velocity random walk on
:math:`v`, angle random walk on :math:`\Theta`, the bias walk on :math:`b_a`).  Each fresh
aiding reading is a measurement update :math:`K = PH^\top(HPH^\top + R_m)^{-1}`,
:math:`x \leftarrow x + K(y - h(x))`, :math:`P \leftarrow (I - KH)P(I - KH)^\top + KR_mK^\top`
(Joseph form): DVL :math:`h = R^\top v` (bottom-referenced), depth :math:`h = -z`, AHRS
:math:`h = \Theta` (yaw innovation wrapped), position fix :math:`h = p`.  The measurement
variances are the sensors' own (:math:`N^2 f_s`, floored at a quantum²/12).

What the controller reads: the pose :math:`(p, \Theta)`, the rates :math:`(v, J^{-1}\omega)`,
and TDE's acceleration :math:`R(f - b_a) + g_W` with the lever arm removed, as in
:class:`~biofish_pin.sensing.estimation.dead_reckoning.IMUEstimator`; the tail comes from the
encoders as there.
"""

from __future__ import annotations

import numpy as np

from ...exceptions import InvalidParameterError
from ..sensors import IMU, Reading, Sensor, SensorSuite
from .base import StateEstimate, rotation, rpy_rates, wrap
from .dead_reckoning import GRAVITY, IMUEstimator, specific_force_at_origin


def measurement_variance(sensor: Sensor, size: int) -> np.ndarray:
    """The variance of each of a reading's first ``size`` components: the white noise's
    :math:`N^2 f_s`, floored at the quantisation's :math:`q^2/12` (and at 1e-12)."""
    chans = sensor.channels()
    dens = np.concatenate([c.density for c in chans])[:size]
    q = max(c.quantum for c in chans)
    var = dens**2 * sensor.rate
    return np.maximum(var, max(q * q / 12.0, 1e-12))


def process_noise(imu: IMU, dt: float) -> np.ndarray:
    """The propagation's :math:`Q` over a step of ``dt`` [s] from the IMU's densities (velocity
    random walk, angle random walk, accelerometer bias walk; each floored)."""
    vrw = np.maximum(imu.accel.density, 1e-6)
    arw = np.maximum(imu.gyro.density, 1e-8)
    bw = np.maximum(imu.accel.bias_walk, 1e-8)
    return np.diag(np.concatenate([np.full(3, 1e-12), vrw**2 * dt, arw**2 * dt, bw**2 * dt]))


def initial_covariance() -> np.ndarray:
    """:math:`P` at the launch: position, velocity and attitude known to 1e-4, the
    accelerometer bias to 1e-2 (variances)."""
    return np.diag([1e-4] * 3 + [1e-4] * 3 + [1e-4] * 3 + [1e-2] * 3)


class NavigationEKF(IMUEstimator):
    """The aided-inertial navigation filter (module docstring); needs an IMU."""

    name = "ekf"
    requires = (IMU,)

    def reset(self, dt: float, start: StateEstimate, suite: SensorSuite) -> None:
        super().reset(dt, start, suite)
        imu = suite.sensors.get("imu")
        if not isinstance(imu, IMU):
            raise InvalidParameterError("sensors", suite.name, "a suite with an IMU for the EKF")
        self.x = np.zeros(12)
        self.x[0:3] = start.pose[:3]
        self.x[3:6] = start.pose_dot[:3]
        self.x[6:9] = start.pose[3:]
        self.P = initial_covariance()
        self.Q = process_noise(imu, dt)
        self.R_meas = {
            name: measurement_variance(s, s.size)
            for name, s in suite.sensors.items()
            if name in ("dvl", "pressure", "ahrs", "position_fix")
        }

    def _f(self, x: np.ndarray, f: np.ndarray, w: np.ndarray) -> np.ndarray:
        dt = self.dt
        out = x.copy()
        R = rotation(x[6:9])
        out[0:3] = x[0:3] + x[3:6] * dt
        out[3:6] = x[3:6] + (R @ (f - x[9:12]) + GRAVITY) * dt
        out[6:9] = x[6:9] + rpy_rates(x[6:9], w) * dt
        return out

    def _jacobian(self, x: np.ndarray, f: np.ndarray, w: np.ndarray) -> np.ndarray:
        dt = self.dt
        F = np.eye(12)
        F[0:3, 3:6] = np.eye(3) * dt
        R = rotation(x[6:9])
        F[3:6, 9:12] = -R * dt
        h = 1e-6
        for k in range(3):  # the attitude columns, by central differences
            xp, xm = x.copy(), x.copy()
            xp[6 + k] += h
            xm[6 + k] -= h
            F[3:9, 6 + k] = (self._f(xp, f, w)[3:9] - self._f(xm, f, w)[3:9]) / (2 * h)
        return F

    def _update(self, y: np.ndarray, h: np.ndarray | None, H: np.ndarray, var: np.ndarray) -> None:
        P = self.P
        S = H @ P @ H.T + np.diag(var)
        K = np.linalg.solve(S, H @ P).T
        self.x = self.x + K @ y if h is None else self.x + K @ (y - h)
        A = np.eye(12) - K @ H
        self.P = A @ P @ A.T + K @ np.diag(var) @ K.T

    def update(self, readings: dict[str, Reading | None], p: int) -> StateEstimate:
        prev = self.state
        imu = readings.get("imu")
        f = imu.value[3:] if imu is not None else np.zeros(3)
        w = imu.value[:3] if imu is not None else np.zeros(3)
        r = self._lever
        dw = np.zeros(3) if self._omega_prev is None else (w - self._omega_prev) / self.dt
        self._omega_prev = w.copy()
        f_o = specific_force_at_origin(f, w, dw, r)
        if p > 0:
            F = self._jacobian(self.x, f_o, w)
            self.x = self._f(self.x, f_o, w)
            self.P = F @ self.P @ F.T + self.Q
        x = self.x
        dvl = readings.get("dvl")
        if dvl is not None and dvl.fresh:
            R = rotation(x[6:9])
            H = np.zeros((3, 12))
            H[:, 3:6] = R.T
            h = 1e-6
            for k in range(3):
                dp, dm = x[6:9].copy(), x[6:9].copy()
                dp[k] += h
                dm[k] -= h
                H[:, 6 + k] = (rotation(dp).T @ x[3:6] - rotation(dm).T @ x[3:6]) / (2 * h)
            self._update(dvl.value, R.T @ x[3:6], H, self.R_meas["dvl"])
        depth = readings.get("pressure")
        if depth is not None and depth.fresh:
            H = np.zeros((1, 12))
            H[0, 2] = -1.0
            self._update(depth.value, np.array([-self.x[2]]), H, self.R_meas["pressure"])
        ahrs = readings.get("ahrs")
        if ahrs is not None and ahrs.fresh:
            H = np.zeros((3, 12))
            H[:, 6:9] = np.eye(3)
            innov = wrap(ahrs.value - self.x[6:9])
            self._update(innov, None, H, self.R_meas["ahrs"])
        fix = readings.get("position_fix")
        if fix is not None and fix.fresh:
            H = np.zeros((3, 12))
            H[:, 0:3] = np.eye(3)
            self._update(fix.value, self.x[0:3], H, self.R_meas["position_fix"])
        x = self.x
        rpy = x[6:9]
        tail = self._state(readings)  # encoders (and the dead-reckoned rest, unused)
        est = StateEstimate(
            np.concatenate([x[0:3], rpy]),
            np.concatenate([x[3:6], rpy_rates(rpy, w)]),
            tail.joint_q,
            tail.joint_v,
        )
        acc = self._differenced(est, prev).copy()
        acc[:3] = rotation(rpy) @ (f_o - x[9:12]) + GRAVITY
        est.pose_ddot, est.joint_a = acc[:6], acc[6:]
        self.state = est
        return est
