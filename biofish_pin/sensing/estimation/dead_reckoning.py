r"""Estimators that take each sensor for what it says, and dead-reckon the horizontal position.

:class:`DirectEstimator` (``"difference"``):

* attitude from the AHRS; depth :math:`z = -d` from the pressure sensor;
* horizontal position dead-reckoned, :math:`\hat p_{xy} \mathrel{+}= [R\,v_{DVL}]_{xy}\Delta t`,
  and reset to the position fix when a fresh one arrives;
* rates: :math:`\dot{\hat p} = R\,v_{DVL}`, Euler rates from the gyroscope
  (:math:`\dot\Theta = J_{rpy}^{-1}\omega`);
* tail angles from the encoders, their rates by the second-order backward difference
  :math:`(3\theta_p - 4\theta_{p-1} + \theta_{p-2})/(2\Delta t)` (the rate at the sample,
  not the mean over the last step, whose half-step lag destabilises TDE on the fast tail),
  optionally through a first-order low-pass of time constant ``tail_filter`` [s];
* TDE's acceleration: the backward difference of the estimated rates through a first-order
  low-pass of time constant ``acceleration_filter`` [s] (5 ms), what TDE would do itself.

:class:`IMUEstimator` (``"imu"``): the same state, and the acceleration TDE needs from the
IMU instead of a difference: the specific force minus gravity, rotated to the world, with
the lever arm removed,

.. math::  \ddot{\hat p} = R\big(f - \dot\omega\times r - \omega\times(\omega\times r)\big) + g_W,

the angular acceleration :math:`\dot\omega` in the lever arm by differencing the
gyroscope; the angular and tail accelerations are differenced and low-passed as above.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..._validation import check_positive
from ...exceptions import SensingWarning
from ..sensors import DVL, IMU, Reading, SensorSuite
from .base import Estimator, StateEstimate, rotation, rpy_rates


class DirectEstimator(Estimator):
    """Each sensor for what it says (module docstring).

    Args:
        tail_filter: time constant of a low-pass on the differenced encoder angle [s]
            (None: none).
        acceleration_filter: time constant of the low-pass on every differenced
            acceleration [s] (None: none).
    """

    name = "difference"
    #: a velocity sensor slower than this [Hz] holds its reading over many control steps, and
    #: differencing it gives TDE a spike train (:meth:`check_suite` warns)
    SLOW_VELOCITY_HZ = 100.0

    def check_suite(self, suite: SensorSuite) -> None:
        """Warn (:class:`~biofish_pin.exceptions.SensingWarning`) when the suite's DVL is slower
        than :attr:`SLOW_VELOCITY_HZ`: the difference of its held velocity is zero between
        samples and a spike at each, which TDE reads as its acceleration."""
        super().check_suite(suite)
        if type(self).update is not DirectEstimator.update:
            return  # an estimator of its own acceleration (imu, ekf)
        for name, sensor in suite.sensors.items():
            if isinstance(sensor, DVL) and sensor.rate < self.SLOW_VELOCITY_HZ:
                warnings.warn(
                    SensingWarning(
                        f"the difference estimator differences {name}'s velocity, held "
                        f"{1.0 / sensor.rate:.3g} s between its {sensor.rate:g} Hz samples: "
                        "TDE's acceleration is then a spike train and the loop can diverge "
                        f"(suite {suite.name!r}); estimator='ekf' or 'imu' reads the IMU instead"
                    ),
                    stacklevel=3,
                )

    def __init__(
        self, tail_filter: float | None = None, acceleration_filter: float | None = 0.005
    ) -> None:
        self.tail_filter = (
            None if tail_filter is None else check_positive("tail_filter", tail_filter)
        )
        self.acceleration_filter = (
            None
            if acceleration_filter is None
            else check_positive("acceleration_filter", acceleration_filter)
        )

    def reset(self, dt: float, start: StateEstimate, suite: SensorSuite) -> None:
        super().reset(dt, start, suite)
        self._alpha = 1.0 if self.tail_filter is None else dt / (self.tail_filter + dt)
        f = self.acceleration_filter
        self._beta = 1.0 if f is None else dt / (f + dt)
        self._tail_prev = start.joint_q.copy()
        self._tail_prev2 = start.joint_q.copy()
        self._omega = np.zeros(3)
        self._omega_prev: np.ndarray | None = None
        self._acc_filt: np.ndarray | None = None
        imu = suite.sensors.get("imu")
        self._lever = suite.lever_arm("imu") if isinstance(imu, IMU) else np.zeros(3)

    def _state(self, readings: dict[str, Reading | None]) -> StateEstimate:
        s = self.state
        dt = self.dt
        ahrs, depth = readings.get("ahrs"), readings.get("pressure")
        dvl, fix = readings.get("dvl"), readings.get("position_fix")
        imu, enc = readings.get("imu"), readings.get("encoders")
        rpy = s.pose[3:] if ahrs is None else ahrs.value
        R = rotation(rpy)
        v_b = None if dvl is None else dvl.value
        pdot = s.pose_dot[:3] if v_b is None else R @ v_b
        pos = s.pose[:3].copy()
        pos[:2] += pdot[:2] * dt
        if fix is not None and fix.fresh:
            pos[:2] = fix.value[:2]
        pos[2] = pos[2] + pdot[2] * dt if depth is None else -depth.value[0]
        if imu is not None:
            self._omega = imu.value[:3]
            rpy_d = rpy_rates(rpy, self._omega)
        else:
            rpy_d = (rpy - s.pose[3:]) / dt
        joint_q = s.joint_q if enc is None else enc.value
        raw = (3.0 * joint_q - 4.0 * self._tail_prev + self._tail_prev2) / (2.0 * dt)
        self._tail_prev2, self._tail_prev = self._tail_prev, joint_q.copy()
        joint_v = s.joint_v + self._alpha * (raw - s.joint_v)
        return StateEstimate(
            np.concatenate([pos, rpy]), np.concatenate([pdot, rpy_d]), joint_q.copy(), joint_v
        )

    def _filtered(self, acc: np.ndarray) -> np.ndarray:
        """The low-pass of the differenced accelerations (pose, then tail)."""
        if self._acc_filt is None:
            self._acc_filt = acc
        else:
            self._acc_filt = self._acc_filt + self._beta * (acc - self._acc_filt)
        return self._acc_filt

    def _differenced(self, est: StateEstimate, prev: StateEstimate) -> np.ndarray:
        return self._filtered(
            np.concatenate([est.pose_dot - prev.pose_dot, est.joint_v - prev.joint_v]) / self.dt
        )

    def update(self, readings: dict[str, Reading | None], p: int) -> StateEstimate:
        prev = self.state
        est = self._state(readings)
        acc = self._differenced(est, prev)
        est.pose_ddot, est.joint_a = acc[:6], acc[6:]
        self.state = est
        return est


GRAVITY = np.array([0.0, 0.0, -9.81])  # the plant's (Pinocchio's default) [m/s²]


def specific_force_at_origin(
    f: np.ndarray, w: np.ndarray, dw: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """The specific force ``f`` [m/s²] measured at lever arm ``r`` [m], moved to the base
    origin with the rate ``w`` [rad/s] and its derivative ``dw`` [rad/s²] (base frame)."""
    return f - np.cross(dw, r) - np.cross(w, np.cross(w, r))


def imu_linear_acceleration(
    f: np.ndarray, w: np.ndarray, dw: np.ndarray, r: np.ndarray, R: np.ndarray
) -> np.ndarray:
    """World acceleration of the base origin from the specific force ``f`` at lever arm ``r``
    [m/s²], the rate ``w`` [rad/s] and its derivative ``dw`` [rad/s²], rotation ``R``."""
    return R @ specific_force_at_origin(f, w, dw, r) + GRAVITY


class IMUEstimator(DirectEstimator):
    """:class:`DirectEstimator` with the base's linear acceleration from the IMU (module
    docstring); the angular and tail accelerations are differenced and low-passed."""

    name = "imu"

    def update(self, readings: dict[str, Reading | None], p: int) -> StateEstimate:
        prev = self.state
        est = self._state(readings)
        acc = self._differenced(est, prev)
        imu = readings.get("imu")
        if imu is not None:
            w = imu.value[:3]
            dw = np.zeros(3) if self._omega_prev is None else (w - self._omega_prev) / self.dt
            self._omega_prev = w.copy()
            acc = acc.copy()
            acc[:3] = imu_linear_acceleration(
                imu.value[3:], w, dw, self._lever, rotation(est.pose[3:])
            )
        est.pose_ddot, est.joint_a = acc[:6], acc[6:]
        self.state = est
        return est
