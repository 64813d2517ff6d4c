"""Towed surge: the linearized modes of the rigid fish predict its pitch–heave instability,
and the nonlinear simulation shows it (docs/physics.md §12c)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.plant import Plant
from biofish_pin.tasks.swim.stability import growth_rates, rigid_fish, tow_torque, towed_trim


@pytest.fixture(scope="module")
def fish():
    robot = rigid_fish()
    p = hydro.load_hydro_params()
    return {am: Plant(robot, hydro.default_water(p, added_mass=am)) for am in (True, False)}


def _pitch(q):
    return pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())[1]


def test_linearization_of_a_damped_body_at_rest_decays_or_is_neutral(fish):
    plant = fish[True]
    q, v = pin.neutral(plant.model), np.zeros(6)
    modes = growth_rates(plant, q, v, np.zeros(6))
    assert modes.max_rate < 1e-6  # translations and yaw neutral, the rest damped or restored


def test_towed_trim_is_straight_and_its_stability_changes_with_speed(fish):
    rates = {}
    for force in (0.4, 0.6, 1.0):
        for am, plant in fish.items():
            trim = towed_trim(plant, force)
            assert abs(trim.pitch) < 1e-9 and abs(trim.w) < 1e-9 and trim.u > 0
            q, v = trim.state(plant.model)
            rates[force, am] = growth_rates(plant, q, v, tow_torque(plant.model, force))
    assert rates[0.4, True].max_rate < 1e-6  # 0.89 body lengths/s: stable
    assert rates[0.6, True].max_rate > 0.05  # 1.13 BL/s: an oscillatory mode grows
    assert rates[1.0, True].max_rate > 0.5  # 1.51 BL/s: a real divergence
    assert all(rates[f, False].max_rate < 1e-6 for f in (0.4, 0.6, 1.0))  # no added mass
    m = rates[0.6, True]
    k = int(np.argmax(m.rates))
    assert m.frequencies[k] > 0.1  # oscillatory at onset
    mode = np.abs(m.vectors[:, k])
    assert mode[[2, 4, 8, 10]].sum() > 0.9 * mode.sum()  # heave, pitch and their rates


def test_the_onset_lies_between_1_0_and_1_1_body_lengths_per_second(fish):
    plant = fish[True]

    def unstable(force):
        trim = towed_trim(plant, force)
        q, v = trim.state(plant.model)
        return growth_rates(plant, q, v, tow_torque(plant.model, force)).max_rate > 1e-6

    lo, hi = 0.45, 0.65
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    onset = towed_trim(plant, hi).u / bf.scaling.vehicle_length("fish")
    assert 1.0 < onset < 1.1, onset


def _perturbed_pitch(plant, force, duration, dt=1e-3, pitch=0.01):
    trim = towed_trim(plant, force)
    q, v = trim.state(plant.model)
    q = pin.integrate(plant.model, q, np.r_[0, 0, 0, 0, pitch, 0])  # nose up
    tau = tow_torque(plant.model, force)
    out = []
    for _ in range(round(duration / dt)):
        v = v + dt * plant.dynamics(q, v, tau, 0.0)
        q = pin.integrate(plant.model, q, v * dt)
        out.append(_pitch(q))
    return np.array(out)


def test_the_nonlinear_run_grows_at_the_predicted_rate(fish):
    plant = fish[True]
    trim = towed_trim(plant, 1.0)
    q, v = trim.state(plant.model)
    rate = growth_rates(plant, q, v, tow_torque(plant.model, 1.0)).max_rate
    th = np.abs(_perturbed_pitch(plant, 1.0, 7.0, pitch=1e-5))  # small: linear throughout
    t = np.arange(1, len(th) + 1) * 1e-3
    late = t > 4.0  # after the faster modes (and the slow unstable one, 0.1/s) fall behind
    measured = np.polyfit(t[late], np.log(th[late]), 1)[0]
    assert measured == pytest.approx(rate, rel=0.15), (measured, rate)
    slow = np.abs(_perturbed_pitch(plant, 0.4, 10.0))
    assert slow[-1] < 0.5 * 0.01  # below the onset the 0.01 rad perturbation dies out
    still = np.abs(_perturbed_pitch(fish[False], 1.0, 10.0))
    assert still[-1] < 0.5 * 0.01  # without added mass it dies out at 1.5 BL/s too
