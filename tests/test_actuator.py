"""The actuator model: one owner of saturation, rate limit and bandwidth, seen by the TDE law."""

from __future__ import annotations

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.actuator import Actuator
from biofish_pin.control import TDEController
from biofish_pin.plant import Plant
from biofish_pin.references.trajectories import PaperReference
from biofish_pin.sim.simulator import Simulator

Q0_PAPER = np.array([0.05, 0.4, 0.1, -0.5, -0.1, -0.4])


def _fish(length=1.6):
    p = hydro.load_hydro_params(length=length)
    robot = bf.load("euler", length=length)
    plant = Plant(robot, hydro.default_water(p, disturbance=hydro.PaperDisturbance()))
    nominal = Plant(bf.load("euler", 0.8, length=length), hydro.default_water(p.scaled(0.8)))
    return robot, plant, nominal


class _Recorder(TDEController):
    """A TDE law that records, at every step, the delayed torque it is about to use."""

    def reset(self):
        super().reset()
        self.seen = []

    def step(self, q, v, ref, t):
        tau = super().step(q, v, ref, t)
        self.seen.append(self.delayed_entry(1)[0] if self.buffer.count >= 1 else None)
        return tau


def _saturated_run(controller_class, duration, limit=50.0):
    """TDE on the paper-scale fish with every coordinate limited to ``limit`` [N, N·m]."""
    robot, plant, nominal = _fish()
    ctrl = controller_class(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    sim = Simulator(
        plant, ctrl, PaperReference(robot.model), dt_control=1e-3, saturation=np.full(8, limit)
    )
    return ctrl, sim.run(bf.base_configuration(robot.model, Q0_PAPER), np.zeros(8), duration)


def test_tde_buffers_the_applied_torque_not_its_command():
    """Under saturation the delayed term τ(p−1) is the clipped torque the plant received."""
    ctrl, res = _saturated_run(_Recorder, 0.3)
    saturated = np.abs(res.tau_cmd) > 50.0 + 1e-9
    assert saturated[:-1].any(axis=1).mean() > 0.5, "the test needs a saturating run"
    for p in range(1, len(res.t)):
        np.testing.assert_array_equal(ctrl.seen[p], res.tau[p - 1])
    assert np.abs(res.tau).max() <= 50.0


def test_saturated_fish_still_moves_and_tracks():
    """With 50 N / 50 N·m limits the fish moves toward the reference and the error shrinks."""
    _, res = _saturated_run(TDEController, 4.0)
    err = np.abs(res.base_error())
    moved = np.linalg.norm(res.base_pose()[-1, :3] - res.base_pose()[0, :3])
    assert moved > 0.2, f"the head moved only {moved:.3g} m"
    assert err[-1].max() < 0.5 * err[0].max()
    assert np.isclose(np.abs(res.tau).max(), 50.0)


def test_rate_limit_and_first_order_lag():
    """The rate limit bounds every change; the lag's step response is 1 − exp(−t/T) exactly."""
    act = Actuator(2, rate_limit=[10.0, np.inf], time_constant=0.05)
    h = 1e-3
    out = np.array([act.step(np.array([1.0, 1.0]), h) for _ in range(200)])
    np.testing.assert_allclose(np.diff(out[:, 0], prepend=0.0).max(), 10.0 * h, rtol=1e-12)
    t = h * np.arange(1, 201)
    np.testing.assert_allclose(out[:, 1], 1.0 - np.exp(-t / 0.05), rtol=1e-12, atol=1e-15)
    sat = Actuator(2, limits=[0.5, np.inf])
    np.testing.assert_array_equal(sat.step(np.array([-3.0, 7.0]), h), [-0.5, 7.0])


def test_lagged_actuator_mean_torque_reaches_the_controller():
    """With sub-steps and a lag, the controller is told the mean torque over the control period."""
    robot, plant, nominal = _fish()
    act = Actuator(8, time_constant=0.01)
    ctrl = _Recorder(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    sim = Simulator(
        plant,
        ctrl,
        PaperReference(robot.model),
        dt_control=1e-3,
        dt_plant=2.5e-4,
        actuator=act,
    )
    res = sim.run(bf.base_configuration(robot.model, Q0_PAPER), np.zeros(8), 0.05)
    assert not np.allclose(res.tau[1:], res.tau_cmd[1:])  # the lag is visible
    for p in range(1, len(res.t)):
        np.testing.assert_array_equal(ctrl.seen[p], res.tau[p - 1])
    # replay the lag by hand: the mean of the four sub-step outputs is the logged torque
    ref = Actuator(8, time_constant=0.01)
    for p in range(len(res.t) - 1):
        mean = np.mean([ref.step(res.tau_cmd[p], 2.5e-4) for _ in range(4)], axis=0)
        np.testing.assert_allclose(res.tau[p], mean, rtol=1e-12, atol=1e-9)


def test_limits_from_the_urdf_efforts():
    """Tail limits are the URDF efforts (scaled with the vehicle); the head has none."""
    for length, effort in ((None, 5.0), (1.6, 5.0 * (1.6 / 0.5) ** 4)):
        model = bf.load("euler", length=length).model
        act = Actuator.from_model(model)
        assert np.isinf(act.limits[:6]).all()
        np.testing.assert_allclose(act.limits[6:], effort)
        act = Actuator.from_model(model, base_limit=100.0)
        np.testing.assert_allclose(act.limits[:6], 100.0)


def test_scenario_states_and_enforces_the_limits():
    """The paper scenario enforces the tail limits by default; the notes say so."""
    setup = bf.build_scenario(bf.PaperScenario(duration=0.5))
    assert setup.actuator.saturates and "|τ| ≤" in setup.actuator.describe()
    res = setup.simulator("ctc_pd").run(setup.q0, setup.v0, 0.5)
    assert (np.abs(res.tau[:, 6:]) <= setup.actuator.limits[6:] + 1e-9).all()
    off = bf.build_scenario(bf.PaperScenario(duration=0.5, actuator_limits=False))
    assert off.actuator.ideal


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(limits=[1.0, -1.0]),
        dict(limits=[1.0, np.nan]),
        dict(limits=[1.0, 2.0, 3.0]),
        dict(rate_limit=0.0),
        dict(time_constant=0.0),
        dict(time_constant="fast"),
        dict(limits="big"),
    ],
)
def test_bad_actuator_settings_are_typed_errors(kwargs):
    with pytest.raises(bf.BiofishError):
        Actuator(2, **kwargs)


def test_saturation_and_actuator_are_exclusive():
    robot, plant, nominal = _fish()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    ref = PaperReference(robot.model)
    with pytest.raises(bf.InvalidParameterError, match="saturation"):
        Simulator(plant, ctrl, ref, dt_control=1e-3, saturation=1.0, actuator=Actuator(8))
    with pytest.raises(bf.DimensionError, match="saturation"):
        Simulator(plant, ctrl, ref, dt_control=1e-3, saturation=np.ones(3))
