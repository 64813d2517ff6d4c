"""A sensing stage as the compiled core's numbers (``cpp/core.hpp``: ``SensingSpec``).

A :class:`~biofish_pin.sensing.stage.SensedController` whose sensors are the built-in six
(each under its registry name), whose estimator is one of the three built-in ones and whose
law has a compiled translator runs inside the core (``cpp/sensing.cpp``): the truth, the
sensors with every error source, the readings moved to the base, the estimator and the law.
The random draws are the sensors' own (:meth:`~biofish_pin.sensing.sensors.Sensor.draws`,
the whole run's, drawn here by NumPy and copied to the core), so both backends read the same
numbers.  Anything else (a sensor or an estimator of one's own, a subclass,
``python_stage=True``) runs the stage in Python over the compiled plant, as a Python law does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ....exceptions import BackendError
from ....hydro import SinusoidalCurrent, UniformCurrent
from ....model import base_frame_id
from ....sensing.estimation.dead_reckoning import DirectEstimator, IMUEstimator
from ....sensing.estimation.ekf import (
    NavigationEKF,
    initial_covariance,
    measurement_variance,
    process_noise,
)
from ....sensing.sensors import AHRS, DVL, IMU, JointEncoders, PositionFix, PressureSensor
from ....sensing.stage import SensedController

#: The sensors the core runs, by their code there (``SensorKind``).
SENSOR_KINDS = {IMU: 0, DVL: 1, PressureSensor: 2, AHRS: 3, JointEncoders: 4, PositionFix: 5}
#: The estimators the core runs, by their code there (``EstimatorKind``).
ESTIMATOR_KINDS = {DirectEstimator: 0, IMUEstimator: 1, NavigationEKF: 2}
#: The aiding sensors the EKF updates with, which carry a measurement variance.
EKF_AIDING = (DVL, PressureSensor, AHRS, PositionFix)


def stage_problem(stage: SensedController) -> str | None:
    """Why ``stage`` runs in Python (None: it runs in the core)."""
    if stage.python_stage:
        return "the sensing stage is asked to run in Python (python_stage=True)"
    for name, sensor in stage.suite.sensors.items():
        if type(sensor) not in SENSOR_KINDS:
            return f"sensor {name!r} is a {type(sensor).__name__}, which runs only in Python"
        if name != sensor.kind:
            return f"sensor {name!r} is a {sensor.kind} under another name"
    if type(stage.estimator) not in ESTIMATOR_KINDS:
        return f"the estimator {type(stage.estimator).__name__} runs only in Python"
    current = stage.probe.current
    if current is not None and type(current) not in (UniformCurrent, SinusoidalCurrent):
        return f"the sensors' current {type(current).__name__} runs only in Python"
    return None


def _frame(model: Any, fid: int) -> dict:
    f = model.frames[fid]
    return {"parent": int(f.parentJoint), "placement": np.array(f.placement.homogeneous)}


def _params(sensor: Any) -> np.ndarray:
    """The kind's numbers (``SensorSpec.params``)."""
    if isinstance(sensor, IMU):
        return np.array(sensor.lever_arm, dtype=float)
    if isinstance(sensor, DVL):
        return np.array([sensor.scale, float(sensor.reference == "water")])
    if isinstance(sensor, PressureSensor):
        return np.array([sensor.rho, sensor.rho_hat, sensor.atmosphere_error])
    return np.zeros(0)


def sensing_spec(stage: SensedController, n_steps: int) -> dict:
    """The numbers of ``stage`` for a run of ``n_steps`` control steps (its sensors reset to
    the stage's seed, their draws the run's).  The current is added by the caller."""
    model = stage.model
    suite = stage.suite
    suite.reset(stage.dt, stage.seed)
    mounts = sorted({s.mount for s in suite.sensors.values() if s.mount is not None})
    frames = [_frame(model, base_frame_id(model))]
    frames += [_frame(model, model.getFrameId(name)) for name in mounts]
    sensors = []
    for name, s in suite.sensors.items():
        chans = s.channels()
        rate = s.rate
        samples = (n_steps - 1) // s.period + 1
        uniforms, draws = s.draws(samples)
        placement = stage.mounts.placements.get(name)
        sensors.append({
            "kind": SENSOR_KINDS[type(s)],
            "period": s.period,
            "delay": s.delay,
            "rate": rate,
            "dropout": s.dropout,
            "frame": 0 if s.mount is None else 1 + mounts.index(s.mount),
            "channel_size": [c.size for c in chans],
            "sigma": np.concatenate([c.density * np.sqrt(rate) for c in chans]),
            "bias0": np.concatenate([c.bias0 for c in chans]),
            "walk_step": np.concatenate([c.bias_walk * np.sqrt(1.0 / rate) for c in chans]),
            "quantum": np.array([c.quantum for c in chans], dtype=float),
            "noisy": [int(c.draws[0] > 0) for c in chans],
            "walking": [int(c.draws[1] > 0) for c in chans],
            "params": _params(s),
            "mounted": placement is not None,
            "placement": np.eye(4) if placement is None else np.array(placement.homogeneous),
            "meas_var": (
                measurement_variance(s, s.size) if isinstance(s, EKF_AIDING) else np.zeros(0)
            ),
            "uniforms": uniforms,
            "draws": draws,
        })  # fmt: skip
    est = stage.estimator
    if not isinstance(est, DirectEstimator):  # stage_problem() refuses every other
        raise BackendError(est, "an estimator without a compiled form")
    dt = stage.dt

    def coefficient(tc: float | None) -> float:
        return 1.0 if tc is None else dt / (tc + dt)

    imu = suite.sensors.get("imu")
    spec: dict[str, Any] = {
        "frames": frames,
        "sensors": sensors,
        "estimator": ESTIMATOR_KINDS[type(est)],
        "dt": dt,
        "tail_alpha": coefficient(est.tail_filter),
        "acc_beta": coefficient(est.acceleration_filter),
        "lever": suite.lever_arm("imu") if isinstance(imu, IMU) else np.zeros(3),
        "broken": int(getattr(stage, "broken_term", 0)),
    }
    if isinstance(est, NavigationEKF) and isinstance(imu, IMU):
        spec["ekf_q"] = np.diag(process_noise(imu, dt)).copy()
        spec["ekf_p0"] = np.diag(initial_covariance()).copy()
    return spec
