"""Integrators on the configuration manifold: measured convergence orders on both roots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.integrators import integrate_open_loop, rk4_step, semi_implicit_step
from biofish_pin.plant import Plant

#: Initial velocity: a tumbling head (on the Euler root, rates that keep |θ| well below π/2).
V0 = np.array([0.3, -0.2, 0.1, 2.0, -1.5, 1.0, 0.5, -0.4])
V0_EULER = np.array([0.3, -0.2, 0.1, 0.8, -0.5, 0.6, 0.5, -0.4])


def _naive_rk4(model, f, q, v, tau, t, dt):
    """The old scheme: stage velocities summed in the tangent space at q, no dexp⁻¹."""
    h = 0.5 * dt
    a1 = f(q, v, tau, t)
    v2 = v + h * a1
    a2 = f(pin.integrate(model, q, h * v), v2, tau, t + h)
    v3 = v + h * a2
    a3 = f(pin.integrate(model, q, h * v2), v3, tau, t + h)
    v4 = v + dt * a3
    a4 = f(pin.integrate(model, q, dt * v3), v4, tau, t + dt)
    dq = (v + 2.0 * v2 + 2.0 * v3 + v4) * (dt / 6.0)
    a = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    return pin.integrate(model, q, dq), v + dt * a, a


def _orders(plant, step, q0, dts, t_end=1.0):
    m = plant.model
    v0 = V0 if m.nq != m.nv else V0_EULER

    def run(dt):
        q, v = q0.copy(), v0.copy()
        for i in range(int(round(t_end / dt))):
            q, v, _ = step(m, plant.forward_dynamics, q, v, np.zeros(m.nv), i * dt, dt)
        return q, v

    q_ref, v_ref = run(dts[-1] / 8)
    errs = []
    for dt in dts:
        q, v = run(dt)
        errs.append(np.linalg.norm(np.r_[pin.difference(m, q_ref, q), v - v_ref]))
    return [np.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]


def _plants(root):
    robot = bf.load(root)
    p = hydro.load_hydro_params()
    # smooth water (no |v| in the damping): buoyancy, added mass, Lighthill, Froude–Krylov
    water = hydro.default_water(p, damping=False)
    return Plant(robot), Plant(robot, water)


@pytest.mark.parametrize("root", ["freeflyer", "euler"])
def test_rk4_is_fourth_order_on_both_roots(root):
    """Three step sizes (h, h/2, h/4) against a solution at h/32: measured order ≥ 3.8."""
    for plant in _plants(root):
        q0 = pin.neutral(plant.model)
        orders = _orders(plant, rk4_step, q0, [1 / 80, 1 / 160, 1 / 320])
        assert min(orders) >= 3.8, orders


def test_uncorrected_stage_sum_is_second_order_on_se3():
    """Without dexp⁻¹ the free-flyer scheme is second order: the order test tells them apart."""
    plant, _ = _plants("freeflyer")
    orders = _orders(plant, _naive_rk4, pin.neutral(plant.model), [1 / 40, 1 / 80, 1 / 160])
    assert max(orders) < 2.5, orders


def test_semi_implicit_is_first_order():
    plant, _ = _plants("freeflyer")
    orders = _orders(
        plant, semi_implicit_step, pin.neutral(plant.model), [1 / 200, 1 / 400, 1 / 800]
    )
    assert all(0.8 < o < 1.3 for o in orders), orders


def test_open_loop_nan_state_is_a_divergence_with_the_partial_result():
    """integrate_open_loop never returns NaN states: it raises SimulationDiverged with what it had."""
    plant, _ = _plants("euler")
    q0 = pin.neutral(plant.model)

    def tau(t):  # finite but so large that the state overflows
        return np.full(8, 1e308) if t > 0.05 else np.zeros(8)

    with pytest.raises(bf.SimulationDiverged) as exc:
        integrate_open_loop(plant, q0, np.zeros(8), 0.2, 1e-2, tau=tau)
    t, q, v = exc.value.result
    assert len(t) == len(q) == len(v) >= 6 and np.isfinite(q).all()
    with pytest.raises(bf.InvalidParameterError, match="t0"):
        integrate_open_loop(plant, q0, np.zeros(8), 0.1, 1e-2, t0=float("nan"))
    with pytest.raises(bf.DimensionError, match="q0"):
        integrate_open_loop(plant, q0[:3], np.zeros(8), 0.1, 1e-2)
