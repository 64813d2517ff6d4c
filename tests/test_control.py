"""TDE law, baselines and the closed-loop simulator: analytic and Lemma-1 checks."""

from __future__ import annotations

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.control import (
    ComputedTorquePD,
    PDController,
    TDEController,
    lemma1_margin,
    theorem1_report,
)
from biofish_pin.model import scale_inertias
from biofish_pin.plant import Plant
from biofish_pin.references.trajectories import (
    ConstantReference,
    PaperReference,
    ReferenceSample,
    SinusoidReference,
)
from biofish_pin.sim.simulator import Simulator

Q0_PAPER = np.array([0.05, 0.4, 0.1, -0.5, -0.1, -0.4])


def _fish_plants(root="euler", length=1.6, disturbance=True, nominal_scale=0.8):
    p = hydro.load_hydro_params(length=length)
    robot = bf.load(root, length=length)
    dist = hydro.PaperDisturbance() if disturbance else None
    plant = Plant(robot, hydro.default_water(p, disturbance=dist))
    nominal = Plant(
        bf.load(root, nominal_scale, length=length), hydro.default_water(p.scaled(nominal_scale))
    )
    return robot, plant, nominal


def test_perfect_model_follows_linear_error_dynamics():
    """M̄ = M, no disturbance, L = 1: the error follows ë + K_D ė + K_P e = 0 (analytic)."""
    robot, plant, _ = _fish_plants(disturbance=False)
    oracle = Plant(robot, hydro.default_water(hydro.load_hydro_params(length=1.6)))
    kp, kd, dt = 18.0, 12.0, 1e-3
    ctrl = TDEController(robot.model, kp=kp, kd=kd, dt=dt, inertia=oracle)
    ref = PaperReference(robot.model)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    res = Simulator(plant, ctrl, ref, dt_control=dt).run(q0, np.zeros(8), 4.0)
    e0, de0 = res.error[0], res.error_rate[0]
    r1, r2 = np.roots([1.0, kd, kp])
    c2 = (de0 - r1 * e0) / (r2 - r1)
    c1 = e0 - c2
    t = res.t[:, None]
    e_exact = c1 * np.exp(r1 * t) + c2 * np.exp(r2 * t)
    # One-step delay and ZOH perturb the error by O(dt) relative to its scale; the
    # first step has no estimate yet, which costs O(dt · |N|/M) in velocity.
    scale = np.abs(e0).max() + np.abs(de0).max() / abs(r1)
    assert np.abs(res.error - e_exact).max() < 20 * dt * scale


def test_ring_buffer_uses_values_from_L_steps_back(rng):
    """With L = 3 the law uses exactly τ and q̈̃ from three control steps back."""
    model = bf.load("euler").model
    n, dt, L = model.nv, 1e-3, 3
    Mbar = np.diag(rng.uniform(1, 2, n))
    ctrl = TDEController(model, kp=18, kd=12, dt=dt, inertia=Mbar, delay_steps=L)
    qs = [rng.normal(size=n) * 0.1 for _ in range(10)]
    vs = [rng.normal(size=n) for _ in range(10)]
    refs = [
        ReferenceSample(rng.normal(size=n) * 0.1, rng.normal(size=n), rng.normal(size=n))
        for _ in range(10)
    ]
    taus = []
    for p in range(10):
        taus.append(ctrl.step(qs[p], vs[p], refs[p], p * dt))
    for p in range(10):
        u = -12 * (vs[p] - refs[p].v) - 18 * (qs[p] - refs[p].q)
        expected = Mbar @ u
        if p >= L:  # entry p-L is complete once v(p-L+1) was measured
            k = p - L
            acc = (vs[k + 1] - vs[k]) / dt
            expected = expected + taus[k] - Mbar @ (acc - refs[k].a)
        np.testing.assert_allclose(taus[p], expected, rtol=1e-12, atol=1e-9)
    tau_back, _ = ctrl.delayed_entry(3)
    np.testing.assert_array_equal(tau_back, taus[9 - 3])


@pytest.mark.parametrize("root", ["euler", "freeflyer"])
def test_lemma1_holds_along_default_scenario(root):
    """Default scenario (80 % nominal, paper disturbance): margin < 1 at every step, both roots."""
    robot, plant, nominal = _fish_plants(root)
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    gait = bf.gait.fit_tail_gait(hydro.load_hydro_params(length=1.6).gait, 1.6, (0.8, 1.0656, 1.6))
    ref = PaperReference(robot.model, gait)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    res = Simulator(plant, ctrl, ref, dt_control=1e-3).run(q0, np.zeros(8), 3.0)
    assert np.all(np.isfinite(res.lemma1))
    assert res.lemma1.max() < 1.0
    # all coefficients at 80 %: M̄ = 0.8 M exactly, so the margin is 0.2
    np.testing.assert_allclose(res.lemma1, 0.2, atol=1e-9)


@pytest.mark.parametrize(
    ("s", "stable"), [(0.2, True), (1.5, True), (1.9, True), (2.2, False), (3.0, False)]
)
def test_lemma1_boundary_by_simulation(s, stable):
    """M̄ = s·M: margin |s − 1|; bounded for s < 2, dedicated divergence error for s > 2."""
    robot, plant, _ = _fish_plants()
    oracle = Plant(robot, hydro.default_water(hydro.load_hydro_params(length=1.6)))
    ctrl = TDEController(
        robot.model, kp=18, kd=12, dt=1e-3, inertia=lambda q: s * oracle.augmented_mass_matrix(q)
    )
    ref = PaperReference(robot.model)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    sim = Simulator(plant, ctrl, ref, dt_control=1e-3, divergence_bound=100.0)
    if stable:
        res = sim.run(q0, np.zeros(8), 3.0)
        np.testing.assert_allclose(res.lemma1, abs(s - 1), atol=1e-9)
        assert np.abs(res.error[-500:]).max() < 0.05
    else:
        with pytest.raises(bf.SimulationDiverged) as info:
            sim.run(q0, np.zeros(8), 3.0)
        partial = info.value.result
        assert 0 < len(partial) < 3001 and info.value.step == len(partial)
        np.testing.assert_allclose(partial.lemma1[:-1], abs(s - 1), atol=1e-9)
        assert info.value.time == pytest.approx(partial.t[-1] + 1e-3)


def _arm_setup(name):
    robot = erd.load(name)
    model = robot.model
    plant = Plant(model)
    nominal = Plant(scale_inertias(model, 0.8))
    q0 = pin.neutral(model)
    if name == "ur5":
        q0 = np.array([0.0, -1.0, 1.0, -0.5, 0.3, 0.0])
    ref = SinusoidReference(model, q0, 0.3, 0.8)
    return model, plant, nominal, q0, ref


@pytest.mark.parametrize("name", ["ur5", "iris"])
def test_tde_and_ctc_track_on_example_robots(name):
    """TDE (80 % nominal) and CTC-PD (exact nominal) track a smooth reference on ur5 and iris."""
    model, plant, nominal, q0, ref = _arm_setup(name)
    tde = TDEController(model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    res = Simulator(plant, tde, ref, dt_control=1e-3).run(q0, np.zeros(model.nv), 6.0)
    assert np.abs(res.error[-1000:]).max() < 1e-3
    ctc = ComputedTorquePD(model, kp=20, kv=30, nominal=plant)
    res = Simulator(plant, ctc, ref, dt_control=1e-3, dt_plant=2.5e-4).run(
        q0, np.zeros(model.nv), 6.0
    )
    assert np.abs(res.error[-1000:]).max() < 1e-3


def test_pd_regulates_ur5_without_gravity():
    """Plain PD brings a gravity-free ur5 to a constant set point."""
    robot = erd.load("ur5")
    model = robot.model.copy()
    model.gravity = pin.Motion.Zero()
    plant = Plant(model)
    target = np.array([0.3, -0.8, 0.9, -0.4, 0.2, 0.1])
    ctrl = PDController(model, kp=50, kd=10)
    res = Simulator(plant, ctrl, ConstantReference(model, target), dt_control=1e-3).run(
        pin.neutral(model), np.zeros(6), 6.0
    )
    assert np.abs(res.error[-1]).max() < 1e-3


def test_seeded_determinism():
    """Two noisy TDE runs with the same seed are bitwise identical; another seed differs."""
    robot, plant, nominal = _fish_plants()
    ref = PaperReference(robot.model)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)

    def run(seed):
        ctrl = TDEController(
            robot.model,
            kp=18,
            kd=12,
            dt=1e-3,
            inertia=nominal,
            noise_q=1e-5,
            noise_v=1e-4,
            filter_time_constant=5e-3,
            seed=seed,
        )
        return Simulator(plant, ctrl, ref, dt_control=1e-3).run(q0, np.zeros(8), 0.5)

    a, b, c = run(7), run(7), run(8)
    for name in ("q", "v", "tau", "lemma1"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.tau, c.tau)


def test_position_estimator_and_rk4_track():
    """The second-difference estimator on an RK4 plant tracks like the default (velocity, semi-implicit)."""
    robot, plant, nominal = _fish_plants()
    ref = PaperReference(robot.model)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    runs = []
    for estimator, integrator in (("position", "rk4"), ("velocity", "semi_implicit")):
        ctrl = TDEController(
            robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal, estimator=estimator
        )
        sim = Simulator(plant, ctrl, ref, dt_control=1e-3, integrator=integrator)
        runs.append(sim.run(q0, np.zeros(8), 3.0))
    e_pos, e_vel = runs[0].error[:, :6], runs[1].error[:, :6]
    assert np.abs(e_pos - e_vel).max() < 0.02 * np.abs(e_vel).max()
    assert np.abs(e_pos[-1]).max() < 0.02 * np.abs(e_pos[0]).max()


def test_theorem1_error_enters_bound():
    """Theorem 1 on a TDE run: Θ solves the Lyapunov equation and the error enters the bound."""
    robot, plant, nominal = _fish_plants()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    ref = PaperReference(robot.model)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    res = Simulator(plant, ctrl, ref, dt_control=1e-3).run(q0, np.zeros(8), 4.0)
    rep = theorem1_report(res, 18, 12, skip=0.01)
    K = bf.control.closed_loop_matrix(18, 12, 8)
    np.testing.assert_allclose(K.T @ rep.Theta + rep.Theta @ K, -np.eye(16), atol=1e-10)
    assert rep.entered and rep.entry_time is not None and rep.entry_time < 4.0
    assert rep.error_norm[-1] <= rep.bound
    # the bound from the estimation error measured along the run: it holds at every sample,
    # sits far below the worst-case level set and above the realised final error
    assert (rep.error_norm <= rep.measured_bound * (1 + 1e-9)).all()
    assert rep.final_error <= rep.bound_measured < 0.2 * rep.bound
    assert rep.conservatism >= 1.0
    # printed, it is a summary (not 16x16 matrices and 4,001-element arrays)
    text = str(rep)
    assert f"b = {rep.bound:.4g}" in text and "entered it at t =" in text and "\n" not in text
    assert len(text) < 400 and len(repr(rep)) < 200


@pytest.mark.parametrize(("kp", "kd"), [(18.0, 12.0), (4.0, 4.0), (1.0, 0.5), (25.0, 10.0)])
def test_closed_form_block_exponential_is_expm(kp, kd):
    """Overdamped, critically damped (double eigenvalue), underdamped."""
    import scipy.linalg

    from biofish_pin.control.lemma import _block_exp

    s = np.linspace(0.0, 4.0, 9)
    B = np.array([[0.0, 1.0], [-kp, -kd]])
    want = np.array([scipy.linalg.expm(B * x) for x in s])
    np.testing.assert_allclose(_block_exp(kp, kd, s), want, atol=1e-13)


def test_response_bound_is_the_exact_response_for_a_scalar_input():
    """One coordinate, φ ≥ 0 on the velocity row: the bound is attained when the impulse
    response's direction does not rotate, e.g. x0 = 0 and φ an impulse: h(t)·area."""
    from biofish_pin.control.lemma import _response_bound

    t = np.arange(0.0, 5.0, 1e-3)
    phi = np.zeros_like(t)
    phi[0] = 1.0 / 1e-3  # a unit impulse at t = 0
    b = _response_bound(np.array([18.0]), np.array([12.0]), t, 0.0, phi)
    import scipy.linalg

    B = np.array([[0.0, 1.0], [-18.0, -12.0]])
    h = np.array([np.linalg.norm(scipy.linalg.expm(B * x), 2) for x in t[::500]])
    np.testing.assert_allclose(b[::500], h, rtol=1e-9)


def test_bad_inputs_typed():
    """Wrong-shaped state/gains, negative gains, L < 1, non-finite dt: typed errors."""
    model = bf.load("euler").model
    M = np.eye(8)
    with pytest.raises(bf.DimensionError, match="kp"):
        TDEController(model, kp=np.ones(3), kd=12, dt=1e-3, inertia=M)
    with pytest.raises(bf.InvalidParameterError, match="kd"):
        TDEController(model, kp=18, kd=-1.0, dt=1e-3, inertia=M)
    with pytest.raises(bf.InvalidParameterError, match="delay_steps"):
        TDEController(model, kp=18, kd=12, dt=1e-3, inertia=M, delay_steps=0)
    with pytest.raises(bf.InvalidParameterError, match="dt"):
        TDEController(model, kp=18, kd=12, dt=float("nan"), inertia=M)
    with pytest.raises(bf.DimensionError, match="inertia"):
        TDEController(model, kp=18, kd=12, dt=1e-3, inertia=np.eye(3))
    ctrl = TDEController(model, kp=18, kd=12, dt=1e-3, inertia=M)
    ref = ReferenceSample(np.zeros(8), np.zeros(8), np.zeros(8))
    with pytest.raises(bf.DimensionError, match="q"):
        ctrl.step(np.zeros(9), np.zeros(8), ref, 0.0)
    plant = Plant(model)
    with pytest.raises(bf.InvalidParameterError, match="dt_plant"):
        Simulator(
            plant, ctrl, ConstantReference(model, np.zeros(8)), dt_control=1e-3, dt_plant=3e-4
        )
    with pytest.raises(bf.InvalidParameterError, match="dt_control"):
        Simulator(plant, ctrl, ConstantReference(model, np.zeros(8)), dt_control=float("inf"))


def test_lemma1_margin_scaled():
    """‖M⁻¹(sM) − I‖ = |s − 1| on random SPD matrices."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(8, 8))
    M = A @ A.T + 8 * np.eye(8)
    for s in (0.2, 0.8, 1.5, 2.5):
        assert lemma1_margin(M, s * M) == pytest.approx(abs(s - 1), abs=1e-12)


def test_result_exports(tmp_path):
    """Results export to .npz and to a pandas DataFrame with time first."""
    robot, plant, nominal = _fish_plants()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    res = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3).run(
        bf.base_configuration(robot.model, Q0_PAPER), np.zeros(8), 0.2
    )
    data = np.load(res.to_npz(tmp_path / "r.npz"))
    assert data["q"].shape == (201, 8) and data["t"].shape == (201,)
    df = res.to_dataframe()
    assert (
        len(df) == 201
        and "tau_x" in df.columns
        and "tau_tail_2" in df.columns
        and df.index.name == "t"
    )
    assert res.base_error().shape == (201, 6)


def test_logged_acceleration_is_the_plant_forward_dynamics():
    """Semi-implicit plant: (v[p+1] − v[p])/Δt, which the TDE's backward difference sees, is the plant's a(q_p, v_p, τ_p)."""
    robot, plant, nominal = _fish_plants()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    res = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3).run(
        bf.base_configuration(robot.model, Q0_PAPER), np.zeros(8), 0.05
    )
    oracle = Plant(
        robot,
        hydro.default_water(
            hydro.load_hydro_params(length=1.6), disturbance=hydro.PaperDisturbance()
        ),
    )
    for p in (0, 10, 40):
        a = oracle.forward_dynamics(res.q[p], res.v[p], res.tau[p], res.t[p])
        np.testing.assert_allclose(res.a[p], a, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose((res.v[p + 1] - res.v[p]) / 1e-3, a, rtol=1e-7, atol=1e-7)


def test_lemma1_is_logged_by_default_for_any_law_that_reports_its_nominal_inertia():
    """Not an isinstance check on TDE: a user's law that sets reports_nominal_inertia (and
    last_inertia) gets the margin logged; the same law without the flag does not."""
    import biofish_pin as bf
    from biofish_pin.control import Controller

    setup = bf.build_scenario(bf.PaperScenario(duration=0.05))
    model = setup.plant.model
    M = setup.plant.augmented_mass_matrix(setup.q0)

    class Mine(Controller):
        def step(self, q, v, ref, t):
            self.last_inertia = 0.8 * M
            return np.zeros(self.nv)

    class Reporting(Mine):
        reports_nominal_inertia = True

    dt = setup.scenario.dt_control
    quiet = bf.Simulator(setup.plant, Mine(model), setup.reference, dt_control=dt, backend="python")
    loud = bf.Simulator(
        setup.plant, Reporting(model), setup.reference, dt_control=dt, backend="python"
    )
    assert not quiet.log_lemma1 and loud.log_lemma1
    result = loud.run(setup.q0, setup.v0, 0.02)
    assert np.all(np.isfinite(result.lemma1)) and result.lemma1.max() < 1.0
