"""Open-loop swimming studies: Lighthill thrust against tail-beat frequency, and free swimming
with a PD tail along the fitted gait (no guidance).

Used by the ``hydrodynamics`` notebook and the hydrodynamics tests.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from ...control import PDController
from ...hydro import ForceModelSum, HydroParams, LighthillThrust, default_water, load_hydro_params
from ...plant import Plant
from ...references.gait import TailGait, fit_tail_gait
from ...references.trajectories import PaperReference
from ...sim.simulator import Simulator
from ...vehicles.fish import load
from ..paper.scenario import tail_stations


def gait_at(params: HydroParams, robot, frequency: float) -> TailGait:
    """The fitted tail gait of the vehicle at tail-beat ``frequency`` [Hz]."""
    g = dataclasses.replace(params.require_gait(), frequency=frequency)
    return fit_tail_gait(g, params.length, tail_stations(robot))


def mean_thrust(params: HydroParams, gait: TailGait, speed: float, samples: int = 400) -> float:
    """Period-mean Lighthill thrust [N] of a tail beating with ``gait`` while the head moves at ``speed`` [m/s].

    The head is held level and moves straight along its x axis (prescribed kinematics).
    """
    robot = load("euler", length=params.length)
    lh = LighthillThrust(params)
    plant = Plant(robot, ForceModelSum([lh]))
    period = 2 * np.pi / gait.omega
    fx = []
    for t in np.linspace(0.0, period, samples, endpoint=False):
        th, dth, ddth = gait.sample(t)
        q = np.concatenate([[speed * t, 0, 0, 0, 0, 0], th])
        v = np.concatenate([[speed, 0, 0, 0, 0, 0], dth])
        a = np.concatenate([np.zeros(6), ddth])
        plant.fluid.update(q, v, t)
        fx.append(lh.tip_force(plant.fluid, a)[0])
    return float(np.mean(fx))


def free_swim(
    params: HydroParams | None = None,
    frequency: float | None = None,
    duration: float = 30.0,
    tail_kp: float = 5.0,
    tail_kd: float = 0.1,
    dt: float = 1e-3,
):
    """Free swimming: the head is unactuated, a PD drives the tail joints along the gait.

    Returns:
        ``(result, steady_speed)`` with the steady speed [m/s] the mean world-frame
        head speed over the last third of the run.
    """
    params = params or load_hydro_params()
    robot = load("freeflyer", length=params.length)
    gait = gait_at(params, robot, frequency or params.require_gait().frequency)
    k = params.length / 0.5
    kp = np.r_[np.zeros(6), np.full(2, tail_kp * k**4)]
    kd = np.r_[np.zeros(6), np.full(2, tail_kd * k**4.5)]
    plant = Plant(robot, default_water(params))
    ref = PaperReference(robot.model, gait, amplitudes=np.zeros(6), rates=np.ones(6))
    sim = Simulator(plant, PDController(robot.model, kp=kp, kd=kd), ref, dt_control=dt)
    res = sim.run(pin.neutral(robot.model), np.zeros(robot.model.nv), duration)
    last = res.t >= res.t[-1] - duration / 3
    speeds = [
        np.linalg.norm(pin.Quaternion(q[3:7]).toRotationMatrix() @ v[:3])
        for q, v in zip(res.q[last], res.v[last], strict=True)
    ]
    return res, float(np.mean(speeds))
