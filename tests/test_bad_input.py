"""Bad input anywhere in the public API: a typed error naming the value, never a traceback.

The explicit cases are the ones an outside review found (each failed before the
fix); the property-based tests look for their siblings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.actuator import Actuator
from biofish_pin.control import ComputedTorquePD, PDController, TDEController
from biofish_pin.plant import Plant
from biofish_pin.references.trajectories import ConstantReference, PaperReference
from biofish_pin.sim.simulator import Simulator
from biofish_pin.tasks.paper.scenario import PaperScenario

Q0 = np.array([0.05, 0.4, 0.1, -0.5, -0.1, -0.4])


@pytest.fixture(scope="module")
def fish():
    p = hydro.load_hydro_params()
    robot = bf.load("euler")
    plant = Plant(robot, hydro.default_water(p, disturbance=hydro.PaperDisturbance()))
    nominal = Plant(bf.load("euler", 0.8), hydro.default_water(p.scaled(0.8)))
    return robot, plant, nominal


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(duration="2"), "duration"),
        (dict(duration=-1.0), "duration"),
        (dict(duration=1e-9), "duration"),
        (dict(q0=(0.1, 0.2)), "q0"),
        (dict(q0=(0, 0, 0, 0, math.pi / 2, 0)), "q0"),
        (dict(residual_window=0.0), "residual_window"),
        (dict(residual_window=-5.0), "residual_window"),
        (dict(tde_kp="18"), "tde_kp"),
        (dict(ctc_kv=float("nan")), "ctc_kv"),
        (dict(plant_substeps=0), "plant_substeps"),
        (dict(plant_substeps=2.5), "plant_substeps"),
        (dict(integrator="euler"), "integrator"),
        (dict(vehicle="whale"), "vehicle"),
        (dict(current=(1.0, 2.0)), "current"),
        (dict(actuator_limits="yes"), "actuator_limits"),
        (dict(disturbance_state="speed"), "disturbance_state"),
        (dict(nominal="uniform:0"), "nominal"),
        (dict(nominal="cubic:0.8"), "nominal"),
        (dict(nominal="split:rigid=0.8,mass=1"), "nominal"),
        (dict(nominal=0.8), "nominal"),
    ],
)
def test_scenario_bad_settings(kwargs, name):
    with pytest.raises(bf.BiofishError, match=name):
        PaperScenario(**kwargs)


def test_scenario_stores_converted_values():
    s = PaperScenario(duration=2, tde_kp=18, q0=[0, 0, 0, 0, 0, 0], current=[0, 0, 0])
    assert isinstance(s.duration, float) and isinstance(s.tde_kp, float)
    assert s.q0 == (0.0,) * 6 and isinstance(s.q0, tuple) and isinstance(s.current, tuple)


@pytest.mark.parametrize(
    "entry, value",
    [
        ("volume", '"big"'),
        ("center", '["a", 0.0, 0.0]'),
        ("added_mass", '"x"'),
        ("linear_damping", "[1, 2]"),
        ("quadratic_damping", "[-1, 0, 0, 0, 0, 0]"),
        ("colour", '"red"'),
    ],
)
def test_non_numeric_toml_entries(tmp_path, entry, value):
    """A bad value in the hydrodynamic sidecar is a typed error naming the entry."""
    from biofish_pin.hydro.params import HYDRO_PATH

    text = HYDRO_PATH.read_text()
    lines = text.splitlines()
    start = lines.index("[links.head]")
    if entry == "colour":
        lines.insert(start + 1, f"colour = {value}")
    else:
        i = next(k for k in range(start, len(lines)) if lines[k].startswith(entry))
        lines[i] = f"{entry} = {value}"
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(lines))
    with pytest.raises(bf.BiofishError, match=entry):
        hydro.load_hydro_params(path=bad)


@pytest.mark.parametrize(
    "tau, error",
    [
        (np.zeros(3), bf.DimensionError),
        (np.full(8, np.nan), bf.InvalidParameterError),
        ("zeros", bf.InvalidParameterError),
    ],
)
def test_forward_dynamics_checks_tau(fish, tau, error):
    _, plant, _ = fish
    with pytest.raises(error, match="tau"):
        plant.forward_dynamics(np.zeros(8), np.zeros(8), tau)
    with pytest.raises(bf.InvalidParameterError, match="t"):
        plant.forward_dynamics(np.zeros(8), np.zeros(8), np.zeros(8), float("inf"))


def test_tde_period_must_match_the_simulator(fish):
    robot, plant, nominal = fish
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=2e-3, inertia=nominal)
    with pytest.raises(bf.InvalidParameterError, match=r"controller\.dt"):
        Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3)


@pytest.mark.parametrize(
    "inertia",
    [np.zeros((8, 8)), -np.eye(8), np.diag([1.0] * 7 + [0.0]), np.triu(np.ones((8, 8)))],
)
def test_tde_inertia_must_be_spd(fish, inertia):
    """M̄ = 0 (or singular, indefinite, asymmetric) no longer runs silently."""
    robot, plant, _ = fish
    with pytest.raises(bf.InvalidParameterError, match="inertia"):
        TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=inertia)
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=lambda q: inertia)
    sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3)
    with pytest.raises(bf.InvalidParameterError, match="inertia"):
        sim.run(bf.base_configuration(robot.model, Q0), np.zeros(8), 0.01)


def test_divergence_guard_keeps_the_partial_result_through_gimbal_lock(fish):
    """Starting at θ = π/2 (Euler singularity) with Lemma 1 logged: a divergence error, with data."""
    robot, plant, nominal = fish
    q0 = bf.base_configuration(robot.model, np.array([0, 0, 0, 0.3, 0.5 * np.pi, 0.2]))
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    sim = Simulator(plant, ctrl, ConstantReference(robot.model, q0), dt_control=1e-3)
    with pytest.raises(bf.SimulationDiverged) as exc:
        sim.run(q0, np.full(8, 0.5), 5.0)
    res = exc.value.result
    assert res is not None and len(res.t) == exc.value.step >= 1
    assert np.isfinite(res.q).all()
    assert res.lemma1.shape == res.t.shape


def test_divergence_from_a_runaway_controller_keeps_its_samples(fish):
    from biofish_pin.control import Controller

    class RunAway(Controller):  # positive feedback: an unstable loop
        def step(self, q, v, ref, t):
            return 1e6 * (q - ref.q) + 1e4 * v

    robot, plant, _ = fish
    ctrl = RunAway(robot.model)
    sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3)
    with pytest.raises(bf.SimulationDiverged) as exc:
        sim.run(bf.base_configuration(robot.model, Q0), np.zeros(8), 10.0)
    err = exc.value
    assert 0 < err.time < 10.0 and len(err.result.t) == err.step
    assert "divergence_bound" in err.reason or "non-finite" in err.reason


def test_memory_is_checked_before_allocating(fish):
    robot, plant, nominal = fish
    with pytest.raises(bf.InvalidParameterError, match="delay_steps"):
        TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal, delay_steps=10**9)
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3)
    week = 7 * 24 * 3600.0
    with pytest.raises(bf.InvalidParameterError, match="log_every") as exc:
        sim.run(bf.base_configuration(robot.model, Q0), np.zeros(8), week)
    assert "GB" in str(exc.value) or "TB" in str(exc.value)
    sparse = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3, log_every=10**6)
    # the log is tiny; what remains is one 65536-step block of streamed reference (12.6 MB)
    assert sparse.log_bytes(week) < 13e6


def test_decimated_log_matches_the_full_one(fish):
    """log_every = k keeps rows 0, k, 2k, … of the full log, bit for bit."""
    robot, plant, nominal = fish
    q0 = bf.base_configuration(robot.model, Q0)
    runs = []
    for every in (1, 5):
        ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
        sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3, log_every=every)
        runs.append(sim.run(q0, np.zeros(8), 0.1))
    full, sparse = runs
    for name in ("t", "q", "v", "tau", "tau_cmd", "error", "lemma1"):
        np.testing.assert_array_equal(getattr(full, name)[::5], getattr(sparse, name), name)
    np.testing.assert_allclose(full.a[::5][:-1], sparse.a[:-1], rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(t0=float("nan")), "t0"),
        (dict(duration=1e-5), "duration"),
        (dict(duration=float("inf")), "duration"),
    ],
)
def test_run_arguments(fish, kwargs, name):
    robot, plant, nominal = fish
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3)
    args = dict(duration=0.01) | kwargs
    with pytest.raises(bf.InvalidParameterError, match=name):
        sim.run(bf.base_configuration(robot.model, Q0), np.zeros(8), **args)


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "--duration", "1e-6"],
        ["reproduce", "--duration", "1e-9"],
        ["reproduce", "--workers", "0"],
        ["reproduce", "--workers", "-3"],
        ["reproduce", "--plant-substeps", "0"],
        ["reproduce", "--nominal-scale", "inf"],
        ["view", "--fps", "0"],
    ],
)
def test_cli_refuses_before_running(argv, capsys):
    from biofish_pin.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err


def test_api_workers_and_controllers(tmp_path):
    from biofish_pin.tasks.paper.reproduce import reproduce
    from biofish_pin.tasks.paper.scenario import run_many

    for workers in (0, -1, 1.5, "2"):
        with pytest.raises(bf.InvalidParameterError, match="workers"):
            run_many([(PaperScenario(duration=1.0), "tde")], workers=workers)
    with pytest.raises(bf.InvalidParameterError, match="controller"):
        reproduce(tmp_path / "r", controllers=("pid",))
    with pytest.raises(bf.InvalidParameterError, match="controller"):
        bf.build_scenario(PaperScenario(duration=1.0)).controller("lqr")
    assert bf.build_scenario(PaperScenario(duration=1.0)).controller("ctc-pd")


# ------------------------------------------------------------------ property-based
junk = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=9),
)
FIELDS = [
    "vehicle",
    "root",
    "tail",
    "nominal",
    "duration",
    "dt_control",
    "integrator",
    "plant_substeps",
    "actuator_limits",
    "current",
    "disturbance_state",
    "tde_kp",
    "tde_kd",
    "ctc_kp",
    "ctc_kv",
    "q0",
    "residual_window",
]


@settings(max_examples=300, deadline=None)
@given(field=st.sampled_from(FIELDS), value=junk)
def test_scenario_constructor_never_tracebacks(field, value):
    """Any value for any setting: a valid scenario or a BiofishError, nothing else."""
    try:
        s = PaperScenario(**{field: value})
    except bf.BiofishError:
        return
    assert s.duration > 0 and len(s.q0) == 6 and s.plant_substeps >= 1


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(kp=junk, kd=junk, dt=junk, delay=junk, noise=junk, tc=junk, seed=junk, estimator=junk)
def test_tde_constructor_never_tracebacks(fish, kp, kd, dt, delay, noise, tc, seed, estimator):
    robot, _, nominal = fish
    try:
        ctrl = TDEController(
            robot.model,
            kp=kp,
            kd=kd,
            dt=dt,
            inertia=nominal,
            delay_steps=delay,
            noise_v=noise,
            filter_time_constant=tc,
            seed=seed,
            estimator=estimator,
        )
    except bf.BiofishError:
        return
    _steps_finitely(ctrl, robot.model)  # accepted junk must still give a usable law


@settings(max_examples=200, deadline=None)
@given(limits=junk, rate=junk, tc=junk, nv=st.one_of(junk, st.integers(-2, 10)))
def test_actuator_constructor_never_tracebacks(limits, rate, tc, nv):
    try:
        act = Actuator(nv, limits=limits, rate_limit=rate, time_constant=tc)
    except bf.BiofishError:
        return
    out = act.step(np.ones(act.nv), 1e-3)
    assert out.shape == (act.nv,) and not np.isnan(out).any()


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(kp=junk, kv=junk)
def test_baseline_constructors_never_traceback(fish, kp, kv):
    robot, _, nominal = fish
    for make in (
        lambda: ComputedTorquePD(robot.model, kp=kp, kv=kv, nominal=nominal),
        lambda: PDController(robot.model, kp=kp, kd=kv),
    ):
        try:
            ctrl = make()
        except bf.BiofishError:
            continue
        _steps_finitely(ctrl, robot.model)  # accepted junk must still give a usable law


def _steps_finitely(ctrl, model):
    """A law that was accepted steps twice from a perturbed state to a finite τ of size nv
    (a silent accept of NaN gains, a zero period or an unusable delay fails here)."""
    import pinocchio as pin

    from biofish_pin.references.trajectories import ReferenceSample

    q = pin.neutral(model)
    v = np.full(model.nv, 0.01)
    ref = ReferenceSample(q, np.zeros(model.nv), np.zeros(model.nv))
    ctrl.reset()
    for t in (0.0, 1e-3):
        tau = ctrl.step(q, v, ref, t)
        assert isinstance(tau, np.ndarray) and tau.shape == (model.nv,)
        assert np.all(np.isfinite(tau)), f"{ctrl!r} accepted its inputs but gives {tau}"


words = st.one_of(
    st.sampled_from(["0", "-1", "1e-9", "nan", "inf", "1e400", "x", "", "3", "0.5", "65536"]),
    st.text(max_size=4),
)
OPTIONS = [
    ("reproduce", "--duration"),
    ("reproduce", "--nominal-scale"),
    ("reproduce", "--workers"),
    ("reproduce", "--plant-substeps"),
    ("reproduce", "--controller"),
    ("reproduce", "--vehicle"),
    ("reproduce", "--root"),
    ("bench", "--duration"),
    ("view", "--port"),
    ("view", "--fps"),
    ("view", "--duration"),
    ("view", "--vehicle"),
]


@settings(max_examples=300, deadline=None)
@given(option=st.sampled_from(OPTIONS), value=words)
def test_cli_parsers_never_traceback(option, value, tmp_path_factory):
    """Any value of any option: exit 2 with one line, or the API is called with checked settings."""
    from biofish_pin import cli

    calls = []

    def fake(args):  # the command's body is not run: only parsing and checking are under test
        calls.append(args)
        if args.command == "reproduce":
            PaperScenario(
                duration=args.duration,
                nominal=(
                    args.nominal
                    if args.nominal_scale is None
                    else f"uniform:{args.nominal_scale!r}"
                ),
                plant_substeps=args.plant_substeps,
                vehicle=args.vehicle,
                root=args.root,
            )
        return 0

    command, flag = option
    argv = [command, f"{flag}={value}"]
    original = dict(cli.__dict__)
    try:
        cli._reproduce = cli._bench = cli._view = fake
        try:
            code = cli.main(argv)
        except SystemExit as exc:
            code = exc.code
    finally:
        for k in ("_reproduce", "_bench", "_view"):
            setattr(cli, k, original[k])
    assert code in (0, 2)
    if code == 0:
        assert calls


def test_a_spec_that_is_a_fifo_or_a_folder_is_refused_without_blocking(tmp_path):
    import os

    from biofish_pin.study.spec import SweepSpec

    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    with pytest.raises(bf.ModelLoadError, match="not a regular file"):
        SweepSpec.load(fifo)  # reading a FIFO with no writer would block forever
    with pytest.raises(bf.ModelLoadError, match="a folder"):
        SweepSpec.load(tmp_path)


def test_an_open_loop_rk4_that_blows_up_while_finite_raises_diverged_with_its_samples():
    import pinocchio as pin

    from biofish_pin.integrators import integrate_open_loop

    plant = bf.Plant(bf.load("freeflyer"))
    q0 = pin.neutral(plant.model)
    v0 = np.r_[0.0, 0.0, 0.0, 1e36, 1e36, 1e36, 0.0, 0.0]  # finite, but no step survives it
    with pytest.raises(bf.SimulationDiverged) as err:
        integrate_open_loop(plant, q0, v0, 1.0, 1e-2, integrator="rk4")
    t, q, v = err.value.result
    assert len(t) == len(q) == len(v) >= 1 and np.isfinite(q).all()


def test_the_usable_law_check_can_fail(fish):
    """_steps_finitely fails on a law whose gains went NaN after its checks (what a silent
    accept would give), so the constructor properties above can fail."""
    robot = fish[0]
    ctrl = PDController(robot.model, kp=1.0, kd=1.0)
    ctrl.kp = np.full(robot.model.nv, np.nan)
    with pytest.raises(AssertionError, match="accepted its inputs"):
        _steps_finitely(ctrl, robot.model)
