"""Hydrodynamic fidelity: Froude–Krylov, the Munk moment, Fossen's m2c as an independent reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.hydro import AddedMass, Damping, FroudeKrylov
from biofish_pin.integrators import integrate_open_loop
from biofish_pin.plant import Plant

from .conftest import random_state


def _skew(x):
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def m2c(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Fossen's C(ν) from a 6×6 M by the skew-symmetric construction (Handbook, eq. 3.46)."""
    M = 0.5 * (M + M.T)
    n1 = M[:3, :3] @ nu[:3] + M[:3, 3:] @ nu[3:]
    n2 = M[3:, :3] @ nu[:3] + M[3:, 3:] @ nu[3:]
    C = np.zeros((6, 6))
    C[:3, 3:] = -_skew(n1)
    C[3:, :3] = -_skew(n1)
    C[3:, 3:] = -_skew(n2)
    return C


def _neutral_cg_at_cb(robot, params):
    """Parameters with each link's centre of buoyancy at its centre of mass and ρV = m."""
    m = robot.model
    links = []
    for p in params.links:
        frame = m.frames[m.getFrameId(p.name, pin.BODY)]
        inertia = m.inertias[frame.parentJoint]
        com = frame.placement.inverse().act(inertia.lever)
        links.append(dataclasses.replace(p, center=com, volume=inertia.mass / params.density))
    return dataclasses.replace(params, links=tuple(links))


def test_neutral_undamped_body_accelerates_with_the_water():
    """Froude–Krylov + added mass: a neutral body (CG = CB) in accelerating water moves with it."""
    robot = bf.load("freeflyer")
    params = _neutral_cg_at_cb(robot, hydro.load_hydro_params())
    accel = np.array([0.1, 0.05, -0.02])
    current = hydro.TimeVaryingCurrent(lambda t: accel * t, lambda t: accel)
    for fk in (True, False):
        water = hydro.default_water(params, damping=False, lighthill=False, froude_krylov=fk)
        plant = Plant(robot, water, current=current)
        _, q, v = integrate_open_loop(plant, pin.neutral(robot.model), np.zeros(8), 2.0, 1e-3)
        R = pin.Quaternion(q[-1][3:7]).toRotationMatrix()
        base_velocity = R @ v[-1][:3]
        if fk:
            np.testing.assert_allclose(base_velocity, accel * 2.0, atol=1e-9)
            np.testing.assert_allclose(q[-1][:3], 0.5 * accel * 4.0, atol=1e-6)
            np.testing.assert_allclose(v[-1][3:], 0.0, atol=1e-9)  # no rotation, no tail motion
        else:  # the missing pressure gradient leaves the body lagging the water
            assert np.linalg.norm(base_velocity - accel * 2.0) > 0.1


def test_froude_krylov_force_is_rho_v_times_water_acceleration():
    """At the centre of buoyancy: f = ρV Rᵀu̇_c and no moment; scaled(s) scales the volume."""
    robot = bf.load("freeflyer")
    params = hydro.load_hydro_params()
    accel = np.array([0.3, -0.1, 0.2])
    current = hydro.TimeVaryingCurrent(lambda t: accel * t, lambda t: accel)
    fk = FroudeKrylov(params)
    plant = Plant(robot, hydro.ForceModelSum([fk]), current=current)
    rng = np.random.default_rng(4)
    q, v = random_state(robot.model, rng)
    plant.ctx.update(q, v, 1.0)
    w = fk.wrenches(plant.ctx, 1.0)
    for k, p in enumerate(params.links):
        np.testing.assert_allclose(w[k, :3], p.volume * params.density * plant.ctx.R[k].T @ accel)
    np.testing.assert_array_equal(w[:, 3:], 0.0)
    np.testing.assert_allclose(fk.scaled(0.8).wrenches(plant.ctx, 1.0), 0.8 * w)
    still = Plant(robot, hydro.ForceModelSum([fk]))
    still.ctx.update(q, v, 1.0)
    np.testing.assert_array_equal(fk.force(still.ctx, 1.0), 0.0)


def test_munk_moment_of_a_drifting_body():
    """A link translating with (u, v) and no rotation feels the yaw moment (a₁₁ − a₂₂)·u·v.

    The destabilising Munk moment turns a slender body broadside; it comes only
    from the added-mass Coriolis term, so its sign checks that term directly.
    """
    robot = bf.load("euler")
    params = hydro.load_hydro_params()
    am = AddedMass(params)
    plant = Plant(robot, hydro.ForceModelSum([am]), params=params)
    u, w = 0.4, 0.15
    q, v = np.zeros(8), np.zeros(8)
    v[0], v[1] = u, w  # world = body axes at q = 0; every link translates with (u, w)
    plant.ctx.update(q, v, 0.0)
    expected = [(p.added_mass[0, 0] - p.added_mass[1, 1]) * u * w for p in params.links]
    W = am.wrenches(plant.ctx)
    np.testing.assert_allclose(W[:, 5], expected, rtol=1e-12)
    np.testing.assert_allclose(W[:, :5], 0.0, atol=1e-14)
    Q = am.force(plant.ctx, 0.0)  # the compiled path, through the Jacobians
    np.testing.assert_allclose(Q[3], sum(expected), rtol=1e-12)  # ψ: the whole fish
    np.testing.assert_allclose(Q[6], expected[1] + expected[2], rtol=1e-12)  # tail joint 1
    np.testing.assert_allclose(Q[7], expected[2], rtol=1e-12)  # tail joint 2
    assert sum(expected) < 0  # a₂₂ > a₁₁: the nose turns away from the drift (destabilising)


def test_added_mass_and_damping_against_fossen_matrices(rng):
    """Compiled kernels against Fossen's matrix form: −(M_A ν̇_r + C_A(ν_r)ν_r) and −D(ν_r)ν_r."""
    current = hydro.UniformCurrent([0.1, -0.05, 0.02])
    for root in ("freeflyer", "euler"):
        robot = bf.load(root, length=1.6)
        p = hydro.load_hydro_params(length=1.6)
        am, dmp = AddedMass(p), Damping(p)
        plant = Plant(robot, am + dmp, current=current)
        ctx = plant.ctx
        for _ in range(10):
            q, v = random_state(robot.model, rng)
            ctx.update(q, v, 0.3)
            ref_am, ref_d = np.zeros(robot.model.nv), np.zeros(robot.model.nv)
            for k, lp in enumerate(p.links):
                nu_r, acc = ctx.vr[k], ctx.bias[k] - ctx.dnu_c[k]
                MA = np.array(lp.added_mass)
                f = -(MA @ acc + m2c(MA, nu_r) @ nu_r)
                ref_am += ctx.J[k].T @ f
                D = np.diag(lp.linear_damping) + np.diag(lp.quadratic_damping * np.abs(nu_r))
                ref_d += ctx.J[k].T @ (-(D @ nu_r))
            np.testing.assert_allclose(am.force(ctx, 0.3), ref_am, rtol=1e-10, atol=1e-9)
            np.testing.assert_allclose(
                ctx.generalized(am.wrenches(ctx)), ref_am, rtol=1e-10, atol=1e-9
            )
            np.testing.assert_allclose(dmp.force(ctx, 0.3), ref_d, rtol=1e-10, atol=1e-9)
            Mf = sum(
                ctx.J[k].T @ np.array(lp.added_mass) @ ctx.J[k] for k, lp in enumerate(p.links)
            )
            np.testing.assert_allclose(am.mass(ctx), Mf, rtol=1e-10, atol=1e-9)


def test_time_varying_current_derivative():
    """TimeVaryingCurrent: a given derivative is used; without one, the central difference is exact to O(h²)."""
    f = lambda t: np.array([np.sin(t), 0.5 * t**2, 1.0])  # noqa: E731
    df = lambda t: np.array([np.cos(t), t, 0.0])  # noqa: E731
    numeric = hydro.TimeVaryingCurrent(f)
    np.testing.assert_allclose(numeric.acceleration(0.7), df(0.7), atol=1e-8)
    assert not numeric.is_still(0.7)
    with pytest.raises(bf.DimensionError, match="current velocity"):
        hydro.TimeVaryingCurrent(lambda t: np.zeros(2)).velocity(0.0)
    sin = hydro.SinusoidalCurrent(mean=[0.1, 0, 0], amplitude=[0.2, 0, 0], frequency=0.5)
    np.testing.assert_allclose(sin.acceleration(0.3)[0], 0.2 * np.pi * np.cos(np.pi * 0.3))


def test_inverse_dynamics_inverts_the_plant(rng):
    """Plant.inverse_dynamics(q, v, forward_dynamics(q, v, τ)) = τ, with every force model on."""
    for root in ("freeflyer", "euler"):
        robot = bf.load(root)
        p = hydro.load_hydro_params()
        plant = Plant(
            robot,
            hydro.default_water(p, disturbance=hydro.PaperDisturbance()),
            current=hydro.SinusoidalCurrent(mean=[0.1, 0, 0], amplitude=[0.05, 0.02, 0]),
        )
        for _ in range(5):
            q, v = random_state(robot.model, rng)
            tau = rng.normal(size=8)
            a = plant.forward_dynamics(q, v, tau, 0.4)
            np.testing.assert_allclose(plant.inverse_dynamics(q, v, a, 0.4), tau, atol=1e-9)


def test_nominal_model_does_not_know_the_current():
    """The scenario's nominal plant sees still water although the true plant has a current."""
    setup = bf.build_scenario(bf.PaperScenario(duration=1.0, current=(0.3, 0.0, 0.0)))
    assert not setup.plant.ctx.current.is_still(0.0)
    assert setup.nominal.ctx is not setup.plant.ctx
    assert setup.nominal.ctx.current.is_still(0.0)
    q, v = setup.q0, np.full(8, 0.1)
    still = bf.build_scenario(bf.PaperScenario(duration=1.0))
    np.testing.assert_allclose(setup.nominal.bias(q, v, 0.0), still.nominal.bias(q, v, 0.0))
    assert not np.allclose(setup.plant.bias(q, v, 0.0), still.plant.bias(q, v, 0.0))


def test_workspaces_share_one_model(rng):
    """Plant.clone(): the model and force models shared, the workspaces independent."""
    robot = bf.load("freeflyer")
    params = hydro.load_hydro_params()
    plant = Plant(
        robot,
        hydro.default_water(params, disturbance=hydro.PaperDisturbance()),
        current=hydro.SinusoidalCurrent(mean=[0.1, 0, 0], amplitude=[0.05, 0.02, 0]),
    )
    other = plant.clone()
    assert other.model is plant.model and other.water is plant.water
    assert other.fluid.model is plant.fluid.model and other.fluid.current is plant.fluid.current
    assert other.data is not plant.data and other.fluid.data is not plant.fluid.data
    states = [(*random_state(robot.model, rng), rng.normal(size=8)) for _ in range(4)]
    expected = [plant.forward_dynamics(q, v, tau, 0.3) for q, v, tau in states]
    for _ in range(2):  # interleaved: neither workspace disturbs the other
        for k, (q, v, tau) in enumerate(states):
            ws = plant if k % 2 else other
            np.testing.assert_array_equal(ws.forward_dynamics(q, v, tau, 0.3), expected[k])
