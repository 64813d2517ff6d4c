"""Steady straight swimming: speed, thrust, drag, power and the Strouhal number.

The CPG holds one command (no guidance, zero bias); after the start-up transient the fish
swims straight at a steady mean speed.  Over the last whole tail beats:

* the **wake width** A is the peak-to-peak lateral excursion of the trailing edge in the
  world frame (:func:`~biofish_pin.tasks.swim.scenario.trailing_edge_excursion`), and
  St = f·A/U;
* the **body-frame excursion** is the same measured in the head frame: their ratio is what
  the head's yaw and sway recoil take away;
* the **momentum balance**: the period-mean world-x force of the Lighthill model (thrust)
  against that of the damping model (drag), each the base part of its generalized force
  rotated to the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ...hydro import Damping, HydroParams, LighthillThrust
from ...references.trajectories import StatefulReference
from ...result import SimulationResult
from .cpg import GaitCommand, TailCPG
from .scenario import (
    SwimScenario,
    build_swim,
    fin_positions,
    tail_segment,
    trailing_edge_excursion,
)


class OpenLoopGait(StatefulReference):
    """The CPG on a fixed command: joint references for straight swimming."""

    def __init__(self, cpg: TailCPG, command: GaitCommand, dt: float) -> None:
        self.cpg, self.cmd, self.dt = cpg, cpg.check(command), dt

    def reset(self) -> None:
        self.cpg.reset(GaitCommand(self.cmd.frequency, 0.0, 0.0))  # straight tail at rest
        self.cpg.command(self.cmd)

    def segment(
        self, t: float, q: np.ndarray, v: np.ndarray, n: int, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return tail_segment(self.cpg, q, v, n, dt)


@dataclass
class SteadySwim:
    """Figures of a steady straight swim (see the module docstring); units in the names."""

    frequency_hz: float
    amplitude_m: float
    speed_m_s: float
    wake_width_m: float
    body_frame_excursion_m: float
    strouhal: float
    thrust_n: float
    drag_n: float
    balance_error: float
    power_w: float
    result: SimulationResult

    def as_dict(self) -> dict:
        """The figures as JSON data (the run itself left out)."""
        return {k: v for k, v in self.__dict__.items() if k != "result"}


def _world_x_force(
    plant: Any, model: Any, fm: Any, result: SimulationResult, idx: np.ndarray
) -> np.ndarray:
    """World-x component of one force model's resultant on the body at the logged rows."""
    ctx = plant.fluid
    out = np.empty(len(idx))
    for j, i in enumerate(idx):
        q, v, a, t = result.q[i], result.v[i], result.a[i], result.t[i]
        ctx.update(q, v, t)
        Q = fm.force(ctx, t)
        M = fm.mass(ctx)
        if M is not None:
            Q = Q - M @ a
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        out[j] = (R @ Q[:3])[0]
    return out


def steady_swim(
    frequency: float,
    amplitude: float,
    *,
    scenario: SwimScenario | None = None,
    duration: float = 25.0,
    settle: float = 12.0,
    params: HydroParams | None = None,
) -> SteadySwim:
    """Swim straight on a fixed command and measure the steady figures.

    Args:
        frequency: tail-beat frequency [Hz]; amplitude: trailing-edge amplitude [m].
        scenario: vehicle and joint controller (the path and guidance are not used).
        duration: simulated time [s]; the figures use the whole beats after ``settle`` [s].
        params: the fish's hydrodynamic parameters (ablations; default: the vehicle's).
    """
    s = (scenario or SwimScenario()).replace(duration=duration)
    setup = build_swim(s, params)
    setup.reference = OpenLoopGait(setup.cpg, GaitCommand(frequency, amplitude, 0.0), s.dt_control)
    sim = setup.simulator(log_every=1)
    res = sim.run(setup.q0, setup.v0, duration, progress=False)
    model = setup.robot.model
    n_beats = int((duration - settle) * frequency)
    t_start = duration - n_beats / frequency
    w = res.t >= t_start - 1e-9
    idx = np.flatnonzero(w)
    xy = res.q[w, :2]
    U = float(np.linalg.norm(xy[-1] - xy[0]) / (res.t[w][-1] - res.t[w][0]))
    A_w = trailing_edge_excursion(model, res.t[w], res.q[w], frequency, setup.fin_frame)
    # the same excursion in the head frame (recoil removed)
    P = fin_positions(model, res.q[w], setup.fin_frame)
    lat_body = np.array(
        [
            (pin.Quaternion(q[3:7]).toRotationMatrix().T @ (p - q[:3]))[1]
            for q, p in zip(res.q[w], P, strict=True)
        ]
    )
    A_b = float(np.ptp(lat_body))
    plant = setup.plant
    assert plant.water is not None  # build_swim gives the fish its water
    lh = next(m for m in plant.water.models() if isinstance(m, LighthillThrust))
    dm = next(m for m in plant.water.models() if isinstance(m, Damping))
    thrust = float(np.mean(_world_x_force(plant, model, lh, res, idx)))
    drag = float(np.mean(_world_x_force(plant, model, dm, res, idx)))
    power = float(np.mean(np.abs(res.tau[w][:, 6:8] * res.v[w][:, 6:8]).sum(axis=1)))
    direction = np.sign(xy[-1, 0] - xy[0, 0]) or 1.0
    thrust, drag = direction * thrust, direction * drag
    return SteadySwim(
        frequency,
        amplitude,
        U,
        A_w,
        A_b,
        frequency * A_w / U if U > 0 else math.nan,
        thrust,
        drag,
        abs(thrust + drag) / abs(thrust) if thrust else math.nan,
        power,
        res,
    )
