"""Hydrodynamic plug-ins and the plant: physics checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.hydro import AddedMass, Buoyancy, Damping, LighthillThrust
from biofish_pin.integrators import integrate_open_loop
from biofish_pin.model import base_configuration, base_pose
from biofish_pin.plant import Plant

from .conftest import random_state


@pytest.fixture(scope="module")
def params():
    """Default 0.5 m fish hydrodynamic parameters."""
    return hydro.load_hydro_params()


def test_neutral_fish_at_rest_stays_at_rest(params):
    """Neutral buoyancy, no current: a resting fish drifts < 1e-9 m in 100 s."""
    robot = bf.load("freeflyer")
    plant = Plant(robot, hydro.default_water(params))
    q0 = pin.neutral(robot.model)
    _, qs, vs = integrate_open_loop(plant, q0, np.zeros(8), 100.0, 0.01, integrator="semi_implicit")
    assert np.abs(qs[:, :3]).max() < 1e-9
    assert np.abs(vs).max() < 1e-9


@pytest.mark.parametrize("axis", ["roll", "pitch"])
@pytest.mark.parametrize("angle", [0.1, 0.4, -0.7, 1.2])
def test_righting_moment(params, axis, angle):
    """Roll/pitch a resting fish: the restoring moment is −W·BG·sin(angle)."""
    robot = bf.load("euler")
    m, d = robot.model, robot.model.createData()
    plant = Plant(robot, hydro.ForceModelSum([Buoyancy(params)]))
    pose = np.zeros(6)
    pose[3 if axis == "roll" else 4] = angle
    q = base_configuration(m, pose)
    plant.ctx.update(q, np.zeros(8), 0.0)
    Q = plant.water.force(plant.ctx, 0.0) - pin.computeGeneralizedGravity(m, d, q)
    W = bf.model.total_mass(m) * 9.81
    BG = 2.0 * 0.010 / 2.5  # head CG 10 mm below its CB, tail links CB = CG  [m]
    idx = bf.PAPER_ORDER[3 if axis == "roll" else 4]
    assert Q[idx] == pytest.approx(-W * BG * np.sin(angle), rel=1e-9)
    # net vertical force is zero (neutral)
    assert abs(Q[2]) < 1e-12


def _no_gravity(robot):
    robot.model.gravity = pin.Motion.Zero()
    return robot


def test_coasting_kinetic_energy_never_increases(params, rng):
    """Damping on, no input: rigid + added-mass kinetic energy is non-increasing over 60 s."""
    robot = _no_gravity(bf.load("freeflyer"))
    plant = Plant(robot, AddedMass(params) + Damping(params))
    q0, _ = random_state(robot.model, rng)
    v0 = np.concatenate([rng.normal(0, 0.5, 3), rng.normal(0, 2.0, 3), rng.normal(0, 1.0, 2)])
    energies = []
    integrate_open_loop(
        plant,
        q0,
        v0,
        60.0,
        0.01,
        callback=lambda t, q, v: energies.append(plant.kinetic_energy(q, v)),
    )
    e = np.array([plant.kinetic_energy(q0, v0), *energies])
    assert np.all(np.diff(e) <= 1e-12 * e[0]), np.diff(e).max()
    assert e[-1] < 0.2 * e[0]


def test_added_mass_coriolis_does_no_work(params, rng):
    """ν·(ν ×* M_A ν) = 0 per link, and vᵀQ₀ + ½vᵀṀ_f v = 0 for the generalized added-mass term."""
    robot = _no_gravity(bf.load("freeflyer"))
    am = AddedMass(params)
    plant = Plant(robot, hydro.ForceModelSum([am]))
    for _ in range(10):
        q, v = random_state(robot.model, rng)
        for k in range(3):
            nu = rng.normal(size=6)
            MA = params.links[k].added_mass
            assert abs(nu @ hydro.spatial_cross_force(nu, MA @ nu)) < 1e-12
        plant.ctx.update(q, v, 0.0)
        Q0 = am.force(plant.ctx, 0.0)

        def mf(qq, v=v):
            plant.ctx.update(qq, v, 0.0)
            return am.mass(plant.ctx)

        h = 1e-6
        m = robot.model
        Mdot = (mf(pin.integrate(m, q, h * v)) - mf(pin.integrate(m, q, -h * v))) / (2 * h)
        power = v @ Q0 + 0.5 * v @ Mdot @ v
        assert abs(power) < 1e-6 * (1 + abs(v @ Q0))


def test_augmented_mass_matrix_spd(params, rng):
    """M + M_f stays symmetric positive definite on random configurations, and exceeds M."""
    for root in ("freeflyer", "euler"):
        robot = bf.load(root)
        plant = Plant(robot, hydro.default_water(params))
        d = robot.model.createData()
        for _ in range(50):
            q, _ = random_state(robot.model, rng)
            M = plant.augmented_mass_matrix(q)
            np.testing.assert_allclose(M, M.T, atol=1e-14)
            assert np.linalg.eigvalsh(M).min() > 0
            assert np.linalg.eigvalsh(M - bf.mass_matrix(robot.model, d, q)).min() > -1e-12


def test_wrench_local_vs_world_and_fext(params, rng):
    """A damping wrench in the link frame equals its world version after oMf.act; fext is per joint frame."""
    robot = bf.load("freeflyer")
    m = robot.model
    plant = Plant(robot, hydro.ForceModelSum([Damping(params)]))
    ctx = plant.ctx
    # a model copy with explicit frames at the hydrodynamic centres
    m2 = m.copy()
    fids = []
    for k, name in enumerate(bf.LINK_NAMES):
        body = m2.frames[m2.getFrameId(name, pin.BODY)]
        placement = body.placement * pin.SE3(np.eye(3), params.links[k].center)
        fids.append(m2.addFrame(pin.Frame(f"{name}_cb", body.parentJoint, placement, pin.OP_FRAME)))
    d2 = m2.createData()
    for _ in range(10):
        q, v = random_state(m, rng)
        ctx.update(q, v, 0.0)
        W_local = plant.water.models()[0].wrenches(ctx)
        Q_local = ctx.generalized(W_local)
        pin.computeJointJacobians(m2, d2, q)
        pin.updateFramePlacements(m2, d2)
        Q_world = np.zeros(m.nv)
        for k, fid in enumerate(fids):
            f_world = d2.oMf[fid].act(pin.Force(W_local[k]))  # about the world origin
            J_world = pin.getFrameJacobian(m2, d2, fid, pin.WORLD)
            Q_world += J_world.T @ f_world.vector
            np.testing.assert_allclose(
                pin.getFrameJacobian(m2, d2, fid, pin.LOCAL) @ v, ctx.vel[k], atol=1e-12
            )
        np.testing.assert_allclose(Q_local, Q_world, atol=1e-10)
        # fext in joint frames: rnea(q, v, a, fext) = rnea(q, v, a) - Q
        a = rng.normal(size=m.nv)
        d = m.createData()
        with_f = pin.rnea(m, d, q, v, a, ctx.fext(W_local)).copy()
        without = pin.rnea(m, d, q, v, a).copy()
        np.testing.assert_allclose(without - with_f, Q_local, atol=1e-10)


def _tail_motion(U, A1, A2, lag, f, t):
    """Euler-root state of a head moving at U along +x with a sinusoidal tail."""
    w = 2 * np.pi * f
    th = np.array([A1 * np.sin(w * t), A2 * np.sin(w * t - lag)])
    dth = w * np.array([A1 * np.cos(w * t), A2 * np.cos(w * t - lag)])
    ddth = -(w**2) * th
    q = np.concatenate([[U * t, 0, 0, 0, 0, 0], th])
    v = np.concatenate([[U, 0, 0, 0, 0, 0], dth])
    a = np.concatenate([np.zeros(6), ddth])
    return q, v, a


def test_lighthill_mean_thrust_small_amplitude(params):
    """Tail travelling wave: positive mean thrust toward the head, within 10 % of (m/2)[<h_t²> − U²<h_x²>]."""
    robot = bf.load("euler")
    lh = LighthillThrust(params)
    plant = Plant(robot, hydro.ForceModelSum([lh]))
    ctx = plant.ctx
    fid = robot.model.getFrameId("trailing_edge")
    d = robot.model.createData()
    U, f, lag = 0.4, 1.5, np.deg2rad(70)
    A1, A2 = np.deg2rad(3.0), np.deg2rad(7.5)
    ts = np.linspace(0, 1 / f, 400, endpoint=False)
    Fx, ht2, hx2 = [], [], []
    for t in ts:
        q, v, a = _tail_motion(U, A1, A2, lag, f, t)
        ctx.update(q, v, t)
        Fx.append(lh.tip_force(ctx, a)[0])
        pin.forwardKinematics(robot.model, d, q, v)
        pin.updateFramePlacements(robot.model, d)
        vt = pin.getFrameVelocity(robot.model, d, fid, pin.LOCAL_WORLD_ALIGNED).linear
        phi2 = q[6] + q[7]
        ht2.append(vt[1] ** 2)
        hx2.append(np.tan(phi2) ** 2)
    T_mean = np.mean(Fx)
    T_classic = 0.5 * lh.m * (np.mean(ht2) - U**2 * np.mean(hx2))
    assert T_mean > 0
    assert T_mean == pytest.approx(T_classic, rel=0.10)


def test_lighthill_large_amplitude_thrust_matches_sheet(params):
    """docs/physics.md §7 check: θ1 = 8°, θ2 = 20°, 70° lag, U = 0.4 m/s, 1.5 Hz gives ≈ 1.40 N."""
    robot = bf.load("euler")
    lh = LighthillThrust(params)
    plant = Plant(robot, hydro.ForceModelSum([lh]))
    ts = np.linspace(0, 1 / 1.5, 600, endpoint=False)
    Fx = []
    for t in ts:
        q, v, a = _tail_motion(0.4, np.deg2rad(8), np.deg2rad(20), np.deg2rad(70), 1.5, t)
        plant.ctx.update(q, v, t)
        Fx.append(lh.tip_force(plant.ctx, a)[0])
    assert np.mean(Fx) == pytest.approx(1.40, rel=0.05)


def test_lighthill_zero_motion_zero_force(params, rng):
    """No tail motion and no relative flow: zero force; straight gliding: zero force too."""
    robot = bf.load("euler")
    lh = LighthillThrust(params)
    plant = Plant(robot, hydro.ForceModelSum([lh]))
    q = np.concatenate([rng.normal(size=6), [0.3, -0.4]])
    plant.ctx.update(q, np.zeros(8), 0.0)
    assert np.abs(lh.force(plant.ctx, 0.0)).max() == 0.0
    q = np.zeros(8)
    v = np.array([0.5, 0, 0, 0, 0, 0, 0, 0])
    plant.ctx.update(q, v, 0.0)
    assert np.abs(lh.force(plant.ctx, 0.0)).max() < 1e-14


@pytest.mark.parametrize("current_velocity", [[0.2, 0.0, 0.0], [0.2, 0.05, 0.0]])
def test_current_drags_fish_without_overshoot(params, current_velocity):
    """A neutral fish released in a uniform current accelerates toward it and never overshoots.

    The tail joints are passive here, so an oblique current also turns the fish
    (weathervaning); the check is on the world-frame velocity of the head.
    """
    robot = bf.load("freeflyer")
    uc = np.array(current_velocity)
    plant = Plant(
        robot, hydro.default_water(params, lighthill=False), current=hydro.UniformCurrent(uc)
    )
    _, qs, vs = integrate_open_loop(
        plant, pin.neutral(robot.model), np.zeros(8), 40.0, 0.01, integrator="rk4"
    )
    v_world = np.array(
        [pin.Quaternion(q[3:7]).toRotationMatrix() @ v[:3] for q, v in zip(qs, vs, strict=True)]
    )
    for axis in (0, 1):
        if uc[axis] == 0:
            assert np.abs(v_world[:, axis]).max() < 1e-9
            continue
        assert np.all(np.diff(v_world[:, axis]) >= -1e-12)
        assert v_world[:, axis].max() <= uc[axis] + 1e-9
        assert v_world[-1, axis] > 0.95 * uc[axis]


@pytest.mark.parametrize(
    ("field", "value", "exc"),
    [
        ("volume", -1e-3, bf.InvalidParameterError),
        ("added_mass", np.arange(36.0).reshape(6, 6), bf.InvalidParameterError),
        ("added_mass", np.diag([1.0, 1, 1, 1, 1, -1]), bf.InvalidParameterError),
        ("added_mass", np.ones(5), bf.DimensionError),
        ("linear_damping", np.ones(4), bf.DimensionError),
        ("quadratic_damping", -np.ones(6), bf.InvalidParameterError),
    ],
)
def test_bad_parameters_named(params, field, value, exc):
    """Negative volume, non-symmetric/indefinite added mass, wrong shapes: typed errors naming the field."""
    with pytest.raises(exc, match=field):
        dataclasses.replace(params.links[0], **{field: value})


def test_bad_density_and_frames(params):
    """Negative density and unknown disturbance states are rejected by name."""
    with pytest.raises(bf.InvalidParameterError, match="density"):
        dataclasses.replace(params, density=-1.0)
    with pytest.raises(bf.InvalidParameterError, match="state"):
        hydro.PaperDisturbance(state="acceleration")


def test_scaled_parameters(params):
    """scaled(0.8) multiplies every coefficient by 0.8; resizing follows Froude powers."""
    nom = params.scaled(0.8)
    for p, n in zip(params.links, nom.links, strict=True):
        np.testing.assert_allclose(n.added_mass, 0.8 * p.added_mass)
        assert n.volume == pytest.approx(0.8 * p.volume)
    big = hydro.load_hydro_params(length=1.6)
    k = 3.2
    assert big.links[0].volume == pytest.approx(k**3 * params.links[0].volume)
    assert big.links[0].added_mass[1, 1] == pytest.approx(k**3 * params.links[0].added_mass[1, 1])
    assert big.links[0].added_mass[5, 5] == pytest.approx(k**5 * params.links[0].added_mass[5, 5])
    assert big.gait.frequency == pytest.approx(1.5 / np.sqrt(k))


def test_disturbance_roots_agree(rng):
    """The paper disturbance does the same power on both roots for the same motion."""
    dist = hydro.PaperDisturbance()
    ff, eu = bf.load("freeflyer"), bf.load("euler")
    pf = Plant(ff, hydro.ForceModelSum([dist]), params=hydro.load_hydro_params())
    pe = Plant(eu, hydro.ForceModelSum([dist]), params=hydro.load_hydro_params())
    for _ in range(10):
        pose = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform([-2, -1, -2], [2, 1, 2])])
        rates = rng.normal(size=6)
        qf, qe = base_configuration(ff.model, pose), base_configuration(eu.model, pose)
        vf = np.concatenate([bf.model.base_velocity(ff.model, pose, rates), [0, 0]])
        ve = np.concatenate([bf.model.base_velocity(eu.model, pose, rates), [0, 0]])
        pf.ctx.update(qf, vf, 1.0)
        pe.ctx.update(qe, ve, 1.0)
        assert vf @ dist.force(pf.ctx, 1.0) == pytest.approx(ve @ dist.force(pe.ctx, 1.0), rel=1e-9)
        np.testing.assert_allclose(base_pose(ff.model, qf), pose, atol=1e-12)


def test_buoyancy_gravity_model_matches_link_wrenches(params, rng):
    """The one-call buoyancy (a gravity model of the displaced water) equals Σ Jᵀ f of the link forces."""
    for root in ("freeflyer", "euler"):
        robot = bf.load(root)
        b = Buoyancy(params)
        plant = Plant(robot, hydro.ForceModelSum([b]))
        for _ in range(10):
            q, v = random_state(robot.model, rng)
            plant.ctx.update(q, v, 0.0)
            np.testing.assert_allclose(
                b.force(plant.ctx, 0.0),
                plant.ctx.generalized(b.buoyancy_forces(plant.ctx)),
                atol=1e-12,
            )


def test_compiled_kernels_match_numpy_references(params, rng):
    """Each model's compiled force/mass equals its plain NumPy twin (Σ Jᵀw, Jᵀ B J, outer)."""
    current = hydro.UniformCurrent([0.1, -0.05, 0.02])
    for root in ("freeflyer", "euler"):
        robot = bf.load(root, length=1.6)
        p = hydro.load_hydro_params(length=1.6)
        am, dmp, lh = AddedMass(p), Damping(p), LighthillThrust(p)
        plant = Plant(robot, am + dmp + lh, current=current)
        ctx = plant.ctx
        for _ in range(10):
            q, v = random_state(robot.model, rng)
            ctx.update(q, v, 0.3)
            np.testing.assert_allclose(
                am.force(ctx, 0.3), ctx.generalized(am.wrenches(ctx)), atol=1e-9
            )
            np.testing.assert_allclose(
                am.mass(ctx), ctx.J_flat.T @ am._block @ ctx.J_flat, atol=1e-9
            )
            np.testing.assert_allclose(
                dmp.force(ctx, 0.3), ctx.generalized(dmp.wrenches(ctx)), atol=1e-9
            )
            J = ctx.frame_J["trailing_edge"]
            np.testing.assert_allclose(
                lh.force(ctx, 0.3), J[:3].T @ lh._local_force(ctx, None), atol=1e-9
            )
            np.testing.assert_allclose(lh.mass(ctx), lh.mL * np.outer(J[1], J[1]), atol=1e-12)


def test_disturbance_kernel_matches_paper_formula(rng):
    """Euler root: the force on the head is −d(x) of the paper's formula, for both readings of x."""
    robot = bf.load("euler")
    for state in ("position", "velocity"):
        dist = hydro.PaperDisturbance(state=state)
        plant = Plant(robot, hydro.ForceModelSum([dist]), params=hydro.load_hydro_params())
        for _ in range(5):
            q, v = rng.normal(size=8), rng.normal(size=8)
            q[0] = 0.0  # sign(0) = 0
            plant.ctx.update(q, v, 2.0)
            x = (q if state == "position" else v)[:6]
            expected = -(-0.3 * x - 0.3 * np.sign(x) + 0.3 * np.sin(0.3 * 2.0))
            np.testing.assert_allclose(
                dist.force(plant.ctx, 2.0), np.r_[expected, 0, 0], atol=1e-14
            )


def test_shared_context_checks(params):
    """A shared fluid context must have the plant's kinematics and carry the water itself."""
    robot = bf.load("euler")
    plant = Plant(robot, hydro.default_water(params))
    nominal = Plant(
        bf.load("euler", 0.8), hydro.default_water(params.scaled(0.8)), context=plant.ctx
    )
    assert nominal.ctx is plant.ctx
    with pytest.raises(bf.InvalidParameterError, match="context"):
        Plant(bf.load("freeflyer"), hydro.default_water(params), context=plant.ctx)
    with pytest.raises(bf.InvalidParameterError, match="current"):
        Plant(
            robot,
            hydro.default_water(params),
            context=plant.ctx,
            current=hydro.UniformCurrent([1, 0, 0]),
        )
