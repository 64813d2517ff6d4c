"""The compiled core against its readable Python reference, the batch axis, and the backend seam."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.actuator import Actuator
from biofish_pin.control import ComputedTorquePD, PDController, TDEController
from biofish_pin.exceptions import BackendError, InvalidParameterError
from biofish_pin.plant import Plant
from biofish_pin.references.trajectories import PaperReference
from biofish_pin.sim.backends import compiled
from biofish_pin.sim.simulator import Simulator
from biofish_pin.tasks.paper.scenario import PaperScenario, build

from .conftest import random_state

pytestmark = pytest.mark.skipif(not compiled.available(), reason="compiled core not built")

Q0_PAPER = np.array([0.05, 0.4, 0.1, -0.5, -0.1, -0.4])
MODELS = ("restoring", "added_mass", "damping", "lighthill", "froude_krylov", "disturbance")


def _water(params, only=None, disturbance=True):
    flags = {k: (only is None or k == only) for k in MODELS[:5]}
    dist = hydro.PaperDisturbance() if (disturbance and only in (None, "disturbance")) else None
    return hydro.default_water(params, disturbance=dist, **flags)


@pytest.mark.parametrize("root", ["euler", "freeflyer"])
@pytest.mark.parametrize("only", [None, *MODELS])
def test_plant_acceleration_matches_python(root, only, rng):
    """Every force model alone and all together, with and without a current: 1e-12 relative."""
    robot = bf.load(root, length=1.6)
    params = hydro.load_hydro_params(length=1.6)
    currents = [
        None,
        hydro.SinusoidalCurrent(mean=[0.2, -0.1, 0.05], amplitude=[0.1, 0.05, 0.0], frequency=0.3),
    ]
    for current in currents:
        plant = Plant(robot, _water(params, only), params=params, current=current)
        cp = compiled.compiled_plant(plant)
        for _ in range(100):
            q, v = random_state(robot.model, rng)
            tau, t = 10.0 * rng.normal(size=8), float(rng.uniform(0, 10))
            a_py = plant.forward_dynamics(q, v, tau, t)
            a_c = cp.forward_dynamics(q, v, tau, t)
            np.testing.assert_allclose(a_c, a_py, rtol=1e-12, atol=1e-12 * np.abs(a_py).max())
        np.testing.assert_allclose(
            cp.augmented_mass_matrix(q), plant.augmented_mass_matrix(q), rtol=1e-13, atol=1e-13
        )


def test_coupled_added_mass_matches_python(rng):
    """Full symmetric PSD added-mass matrices (coupled surge-pitch terms, one of rank 4) take
    the compiled eigen-mode path of M_f; the diagonal ones of the default fish its row path."""
    robot = bf.load("freeflyer", length=1.6)
    params = hydro.load_hydro_params(length=1.6)
    links = []
    for k, link in enumerate(params.links):
        A = rng.normal(size=(6, 4 if k == 1 else 6))
        links.append(dataclasses.replace(link, added_mass=0.05 * A @ A.T + link.added_mass))
    coupled = dataclasses.replace(params, links=tuple(links))
    plant = Plant(robot, _water(coupled, "added_mass"), params=coupled)
    cp = compiled.compiled_plant(plant)
    for _ in range(50):
        q, v = random_state(robot.model, rng)
        tau, t = 10.0 * rng.normal(size=8), float(rng.uniform(0, 10))
        a_py = plant.forward_dynamics(q, v, tau, t)
        np.testing.assert_allclose(
            cp.forward_dynamics(q, v, tau, t), a_py, rtol=1e-11, atol=1e-11 * np.abs(a_py).max()
        )
        M = plant.augmented_mass_matrix(q)
        np.testing.assert_allclose(cp.augmented_mass_matrix(q), M, rtol=1e-12, atol=1e-13)


def test_rigid_plant_matches_aba(rng):
    robot = bf.load("freeflyer")
    plant = Plant(robot)
    cp = compiled.compiled_plant(plant)
    for _ in range(50):
        q, v = random_state(robot.model, rng)
        tau = rng.normal(size=8)
        a = plant.forward_dynamics(q, v, tau)
        np.testing.assert_allclose(cp.forward_dynamics(q, v, tau, 0.0), a, rtol=1e-11, atol=1e-11)


def _fish(root="euler"):
    p = hydro.load_hydro_params(length=1.6)
    robot = bf.load(root, length=1.6)
    plant = Plant(
        robot,
        hydro.default_water(p, disturbance=hydro.PaperDisturbance()),
        current=hydro.UniformCurrent([0.1, 0.0, 0.0]),
    )
    nominal = Plant(bf.load(root, 0.8, length=1.6), hydro.default_water(p.scaled(0.8)))
    return robot, plant, nominal


def _controllers(robot, nominal):
    m = robot.model
    yield "tde", TDEController(m, kp=18, kd=12, dt=1e-3, inertia=nominal)
    yield (
        "tde_L3_noise",
        TDEController(
            m,
            kp=18,
            kd=12,
            dt=1e-3,
            inertia=nominal,
            delay_steps=3,
            noise_v=1e-3,
            noise_q=1e-5,
            seed=7,
        ),
    )
    yield (
        "tde_position_filter",
        TDEController(
            m,
            kp=18,
            kd=12,
            dt=1e-3,
            inertia=nominal,
            estimator="position",
            filter_time_constant=0.01,
        ),
    )
    yield (
        "tde_constant",
        TDEController(
            m,
            kp=18,
            kd=12,
            dt=1e-3,
            inertia=nominal.augmented_mass_matrix(bf.base_configuration(m, Q0_PAPER)),
        ),
    )
    yield "ctc_pd", ComputedTorquePD(m, kp=20, kv=30, nominal=nominal)
    # the nominal families: M̄ from the plant's own pass (split: fluid not proportional,
    # rigid_only: no water), a nominal of another geometry (its own pass), constant M̄ in CTC-PD
    root = "euler" if m.nq == 8 else "freeflyer"
    p = hydro.load_hydro_params(length=1.6)
    split = bf.parse_nominal("split:rigid=0.8,added_mass=0.6,damping=1.2,restoring=0.9")
    q0 = bf.base_configuration(m, Q0_PAPER)
    for fam in (split, bf.parse_nominal("rigid_only:0.8")):
        nm = fam.build(root, 1.6, p, nominal, q0)
        yield f"tde_{fam.kind}", TDEController(m, kp=18, kd=12, dt=1e-3, inertia=nm.plant)
    other = Plant(bf.load(root, 0.8, length=1.5), hydro.default_water(p.scaled(0.8)))
    yield "tde_other_geometry", TDEController(m, kp=18, kd=12, dt=1e-3, inertia=other)
    const = bf.parse_nominal("constant:0.8").build(root, 1.6, p, nominal, q0)
    yield (
        "ctc_constant",
        ComputedTorquePD(m, kp=20, kv=30, nominal=const.plant, inertia=const.constant),
    )
    yield "pd", PDController(m, kp=[2000.0] * 6 + [50.0] * 2, kd=[800.0] * 6 + [2.0] * 2)


# the laws of _controllers, in two halves: the parametrized cases spread over the workers
_LAW_GROUPS = [0, 1]


@pytest.mark.parametrize("group", _LAW_GROUPS)
@pytest.mark.parametrize("root", ["euler", "freeflyer"])
@pytest.mark.parametrize(
    "integrator, dt_plant, actuator",
    [
        ("semi_implicit", 1e-3, None),
        ("semi_implicit", 2.5e-4, "lag"),
        ("rk4", 5e-4, "saturation"),
    ],
)
def test_closed_loops_match_python(root, integrator, dt_plant, actuator, group):
    """TDE (L = 1 and 3, noise, estimators, constant M̄), CTC-PD and PD: 1e-10, over 3 s at
    the paper's settings and 0.6 s for the sub-stepped integrators and actuators (what they
    add is per step; the long horizon is the 3 s case's)."""
    robot, plant, nominal = _fish(root)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    laws = list(_controllers(robot, nominal))
    assert len(laws) >= 8
    for name, ctrl in laws[group :: len(_LAW_GROUPS)]:
        # a constant M̄ = M̄(q₀) breaks Lemma 1 along the path and diverges after ≈ 1 s
        duration = 0.8 if name == "tde_constant" else 3.0 if dt_plant == 1e-3 else 0.6
        act = {
            None: None,
            "lag": Actuator(8, time_constant=0.01, rate_limit=5e4),
            "saturation": Actuator(8, limits=400.0),
        }[actuator]
        runs = {}
        for backend in ("python", "compiled"):
            sim = Simulator(
                plant,
                ctrl,
                PaperReference(robot.model),
                dt_control=1e-3,
                dt_plant=dt_plant,
                integrator=integrator,
                actuator=act,
                backend=backend,
                log_lemma1=True,
            )
            runs[backend] = sim.run(q0, np.zeros(8), duration)
        py, cc = runs["python"], runs["compiled"]
        assert cc.info["backend"] == "compiled" and py.info["backend"] == "python"
        for field in ("q", "v", "tau", "tau_cmd", "a", "error"):
            x, y = getattr(py, field), getattr(cc, field)
            scale = max(1.0, np.abs(x).max())
            np.testing.assert_allclose(y, x, rtol=0, atol=1e-10 * scale, err_msg=f"{name} {field}")
        if name != "pd":
            np.testing.assert_allclose(cc.lemma1, py.lemma1, rtol=0, atol=1e-10, err_msg=name)


def test_compiled_divergence_keeps_the_partial_result():
    robot, plant, nominal = _fish()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    errs = {}
    for backend in ("python", "compiled"):
        sim = Simulator(
            plant, ctrl, PaperReference(robot.model), dt_control=1e-3, backend=backend,
            divergence_bound=0.9,
        )  # fmt: skip
        with pytest.raises(bf.SimulationDiverged) as exc:
            sim.run(q0, np.zeros(8), 5.0)
        errs[backend] = exc.value
    py, cc = errs["python"], errs["compiled"]
    assert (py.step, py.reason) == (cc.step, cc.reason) and py.time == pytest.approx(cc.time)
    np.testing.assert_allclose(cc.result.q, py.result.q, atol=1e-10)


def _batch_sim():
    setup = build(PaperScenario(duration=1.0))
    return setup, setup.simulator("tde", backend="compiled")


def test_batch_members_equal_single_runs_bitwise():
    """Member i of a batch is the single run with the same settings, bit for bit; threads 1 = 2."""
    setup, sim = _batch_sim()
    model = setup.robot.model
    rng = np.random.default_rng(3)
    members = []
    for i in range(5):
        q0 = setup.q0.copy()
        q0[:6] += 0.05 * rng.normal(size=6)
        ctrl = TDEController(
            model, kp=18 + i, kd=12, dt=1e-3, inertia=setup.nominal, delay_steps=1 + i % 2,
            noise_v=1e-3 * (i % 2), seed=i,
        )  # fmt: skip
        members.append(compiled.BatchMember(q0, setup.v0, controller=ctrl))
    one = compiled.simulate_batch(sim, members, 1.0, threads=1)
    two = compiled.simulate_batch(sim, members, 1.0, threads=2)
    assert one.status == two.status == (bf.result.FINISHED,) * 5
    assert one.is_batch and one.ntraces == 5 and not one.diverged.any()
    for i, m in enumerate(members):
        single = Simulator(
            setup.plant, m.controller, setup.reference, dt_control=1e-3, dt_plant=2.5e-4,
            actuator=setup.actuator, backend="compiled",
        ).run(m.q0, m.v0, 1.0)  # fmt: skip
        for name in ("q", "v", "tau", "lemma1"):
            np.testing.assert_array_equal(getattr(one[i], name), getattr(single, name))
            np.testing.assert_array_equal(getattr(one[i], name), getattr(two[i], name))
    assert one.q.shape == (5, 1001, 8) and one.t.shape == (1001,)


def test_batch_with_a_diverging_member_finishes_the_others():
    setup, sim = _batch_sim()
    model = setup.robot.model
    bad = TDEController(
        model, kp=18, kd=12, dt=1e-3, inertia=3.0 * setup.nominal.augmented_mass_matrix(setup.q0)
    )
    members = [
        compiled.BatchMember(setup.q0, setup.v0),
        compiled.BatchMember(setup.q0, setup.v0, controller=bad),
        compiled.BatchMember(setup.q0, setup.v0, current=[0.3, 0.0, 0.0], disturbance_scale=2.0),
    ]
    res = compiled.simulate_batch(sim, members, 1.0, threads=2)
    assert [s.state for s in res.status] == ["finished", "diverged", "finished"]
    assert list(res.diverged) == [False, True, False]
    st = res.status[1]
    assert 0 < st.time < 1.0 and st.reason and st.step > 0
    assert res.lengths[1] < res.lengths[0] == len(res.t)
    assert np.isnan(res.q[1, res.lengths[1] :]).all()  # NaN after a member's last sample
    assert res[1].status == st and len(res[1].t) == res.lengths[1]
    assert not np.allclose(res[2].q, res[0].q)  # the current and disturbance act


class _MyWater(hydro.ForceModel):
    def force(self, ctx, t):
        return np.zeros(ctx.model.nv)

    def scaled(self, s):
        return self


def test_backend_seam():
    """A user's own force model or controller runs in Python inside the compiled loop; a part
    that cannot run compiled at all is named when compiled is asked for."""
    robot, plant, nominal = _fish()
    params = hydro.load_hydro_params(length=1.6)
    mine = Plant(robot, hydro.default_water(params) + _MyWater(), params=params)
    ref = PaperReference(robot.model)
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    assert Simulator(mine, ctrl, ref, dt_control=1e-3).uses_compiled()
    assert compiled.compiled_plant(mine).external
    varying = Plant(
        robot, hydro.default_water(params), current=hydro.TimeVaryingCurrent(lambda t: np.zeros(3))
    )
    assert not Simulator(varying, ctrl, ref, dt_control=1e-3).uses_compiled()
    with pytest.raises(BackendError, match="TimeVaryingCurrent"):
        Simulator(varying, ctrl, ref, dt_control=1e-3, backend="compiled")

    class MyTDE(TDEController):
        pass

    # a law with no compiled form (a subclass, a callable M̄) runs in Python over the core
    sub = MyTDE(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    callable_inertia = TDEController(
        robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal.augmented_mass_matrix
    )
    for law in (sub, callable_inertia):
        assert not compiled.has_compiled_controller(law)
        sim = Simulator(plant, law, ref, dt_control=1e-3, backend="compiled")
        assert sim.uses_compiled()
        res = sim.run(bf.base_configuration(robot.model, Q0_PAPER), np.zeros(8), 0.01)
        assert res.info["backend"] == "compiled+python-controller"
    with pytest.raises(bf.InvalidParameterError, match="backend"):
        Simulator(plant, ctrl, ref, dt_control=1e-3, backend="gpu")
    assert Simulator(plant, ctrl, ref, dt_control=1e-3).uses_compiled()


def test_bad_input_gets_the_same_typed_errors_on_both_backends():
    robot, plant, nominal = _fish()
    ctrl = TDEController(robot.model, kp=18, kd=12, dt=1e-3, inertia=nominal)
    q0 = bf.base_configuration(robot.model, Q0_PAPER)
    for backend in ("python", "compiled"):
        sim = Simulator(plant, ctrl, PaperReference(robot.model), dt_control=1e-3, backend=backend)
        with pytest.raises(bf.DimensionError, match="q0"):
            sim.run(q0[:3], np.zeros(8), 0.1)
        with pytest.raises(bf.InvalidParameterError, match="t0"):
            sim.run(q0, np.zeros(8), 0.1, t0=float("nan"))
        with pytest.raises(bf.InvalidParameterError, match="log_every"):
            sim.run(q0, np.zeros(8), 7 * 86400.0)


#: terms of water the fish does not have (coupled damping, munk_moment=false, a hull, fading
#: damping): their twins are in tests/test_damping_coupling.py and tests/test_remus100.py, on
#: vehicles that have them
NOT_ON_THE_FISH = {16, 17, 18, 19, 20, 21}


@pytest.mark.parametrize("term", sorted(set(compiled.BROKEN_TERMS) - NOT_ON_THE_FISH))
def test_a_broken_compiled_term_fails_the_comparison(term, rng):
    """Each deliberately broken compiled term is caught by the plant comparison above."""
    robot = bf.load("freeflyer", length=1.6)
    params = hydro.load_hydro_params(length=1.6)
    plant = Plant(
        robot,
        _water(params),
        current=hydro.SinusoidalCurrent(mean=[0.2, -0.1, 0.05], amplitude=[0.1, 0.05, 0.0]),
    )
    broken = compiled.compiled_plant(plant, broken_term=term)
    worst = 0.0
    for _ in range(20):
        q, v = random_state(robot.model, rng)
        tau, t = 10.0 * rng.normal(size=8), float(rng.uniform(0, 10))
        a_py = plant.forward_dynamics(q, v, tau, t)
        gap = np.abs(broken.forward_dynamics(q, v, tau, t) - a_py).max() / np.abs(a_py).max()
        worst = max(worst, gap)
    assert worst > 1e-9, f"breaking {compiled.BROKEN_TERMS[term]} went unnoticed ({worst:.1e})"


def test_a_broken_shared_nominal_term_fails_the_closed_loop():
    """M̄ of a split nominal comes from the plant's own pass: breaking it is caught."""
    robot, plant, _nominal = _fish("euler")
    m = robot.model
    p = hydro.load_hydro_params(length=1.6)
    q0 = bf.base_configuration(m, Q0_PAPER)
    split = bf.parse_nominal("split:rigid=0.8,added_mass=0.6").build("euler", 1.6, p, plant, q0)
    ctrl = TDEController(m, kp=18, kd=12, dt=1e-3, inertia=split.plant)
    runs = {}
    for backend in ("python", "compiled"):
        sim = Simulator(plant, ctrl, PaperReference(m), dt_control=1e-3, backend=backend)
        runs[backend] = sim.run(q0, np.zeros(8), 1.0)
    broken = compiled.compiled_plant(plant, broken_term=8)
    bad = compiled.run(sim.config, q0, np.zeros(8), 1.0, 0.0, core_plant=broken)
    ref = runs["python"].q
    assert np.abs(runs["compiled"].q - ref).max() < 1e-10
    assert np.abs(bad.q - ref).max() > 1e-6, "a broken shared-pass M̄ went unnoticed"


@pytest.mark.slow
def test_table_iii_is_the_same_on_both_backends(tmp_path):
    """`biofish reproduce --backend python` and `--backend compiled` agree to 8 significant digits."""
    import json

    from biofish_pin.cli import main

    tables = {}
    for backend in ("python", "compiled"):
        out = tmp_path / backend
        argv = ["reproduce", "--out", str(out), "--duration", "6", "--backend", backend]
        assert main([*argv, "--workers", "2", "--json"]) == 0
        tables[backend] = json.loads((out / "summary.json").read_text())
        assert f"backend: {backend}" in "\n".join(tables[backend]["notes"])

    def numbers(d, path=""):
        if isinstance(d, dict):
            for k, v in d.items():
                if k not in ("notes", "scenario", "divergence"):
                    yield from numbers(v, f"{path}.{k}")
        elif isinstance(d, list):
            for i, v in enumerate(d):
                yield from numbers(v, f"{path}[{i}]")
        elif isinstance(d, (int, float)) and not isinstance(d, bool):
            yield path, float(d)

    py, cc = dict(numbers(tables["python"])), dict(numbers(tables["compiled"]))
    assert py.keys() == cc.keys() and len(py) > 40
    for key, x in py.items():
        assert cc[key] == pytest.approx(x, rel=1e-8, abs=1e-12), key


def test_lemma1_interval_on_both_backends():
    """`lemma1_every=k` logs the margin at every k-th step (NaN between), the same on both."""
    setup = build(PaperScenario(duration=1.0))
    runs = {}
    for backend in ("python", "compiled"):
        sim = setup.simulator("tde", backend=backend, lemma1_every=10)
        runs[backend] = sim.run(setup.q0, setup.v0, 0.2)
    for r in runs.values():
        assert np.isfinite(r.lemma1[::10]).all() and np.isnan(r.lemma1[1::10]).all()
    np.testing.assert_allclose(runs["compiled"].lemma1, runs["python"].lemma1, atol=1e-12)
    with pytest.raises(bf.InvalidParameterError, match="lemma1_every"):
        setup.simulator("tde", lemma1_every=0)


def test_batch_reduced_to_metrics():
    """`reduce=` keeps one summary per member and runs in chunks (bounded memory)."""
    from biofish_pin import metrics

    setup, sim = _batch_sim()
    members = [compiled.BatchMember(setup.q0, setup.v0) for _ in range(5)]
    full = compiled.simulate_batch(sim, members, 1.0)
    red = compiled.simulate_batch(sim, members, 1.0, reduce=metrics.summarize, chunk=2)
    assert red.status == full.status and len(red.values) == 5
    for r, s in zip(full.members(), red.values, strict=True):
        assert s == metrics.summarize(r)


def test_joint_space_tde_and_passive_head_match_python():
    """TDE on the two tail joints (Schur-complement M̄) with an unactuated head, both backends."""
    robot, plant, nominal = _fish("freeflyer")
    m = robot.model
    gait = bf.gait.TailGait(np.array([0.2, 0.4]), np.array([0.0, -1.0]), 2 * np.pi * 1.5)
    ref = PaperReference(m, gait, amplitudes=np.zeros(6), rates=np.ones(6))
    kp = np.r_[np.zeros(6), 900.0, 900.0]
    kd = np.r_[np.zeros(6), 60.0, 60.0]
    ctrl = TDEController(m, kp=kp, kd=kd, dt=1e-3, inertia=nominal, actuated=[6, 7])
    act = Actuator(8, limits=np.r_[np.full(6, np.inf), 40.0, 40.0], passive=range(6))
    runs = {}
    for backend in ("python", "compiled"):
        sim = Simulator(
            plant, ctrl, ref, dt_control=1e-3, dt_plant=5e-4, actuator=act, backend=backend
        )
        runs[backend] = sim.run(bf.base_configuration(m, np.zeros(6)), np.zeros(8), 2.0)
    py, cc = runs["python"], runs["compiled"]
    assert cc.info["backend"] == "compiled"
    assert np.all(cc.tau[:, :6] == 0.0) and np.all(py.tau[:, :6] == 0.0)
    for field in ("q", "v", "tau", "tau_cmd"):
        x, y = getattr(py, field), getattr(cc, field)
        np.testing.assert_allclose(
            y, x, rtol=0, atol=1e-10 * max(1.0, np.abs(x).max()), err_msg=field
        )


def test_a_session_in_segments_equals_one_run():
    """Advancing a session segment by segment is the same closed loop as one long run, to the
    bit.  The control period is binary-exact (2^-10 s), so a segment's times t0 + k dt are the
    long run's p dt exactly (with 1 ms they differ in the last bit from some steps on, and the
    disturbance's sin(w t) would carry that into the state)."""
    robot, plant, nominal = _fish("euler")
    m = robot.model
    dt = 2.0**-10
    ctrl = TDEController(m, kp=18, kd=12, dt=dt, inertia=nominal, delay_steps=3)
    sim = Simulator(plant, ctrl, PaperReference(m), dt_control=dt, backend="compiled")
    q0 = bf.base_configuration(m, Q0_PAPER)
    n = 600
    whole = sim.run(q0, np.zeros(8), n * dt)  # 601 samples: 600 integrated steps
    qr, vr, ar = PaperReference(m).sample_many(dt * np.arange(n))
    sessions = [compiled.Session(sim, q0, np.zeros(8)) for _ in range(2)]
    for a, b in ((0, 150), (150, 400), (400, 600)):
        outs = compiled.advance_batch(
            sessions, [qr[a:b]] * 2, [vr[a:b]] * 2, [ar[a:b]] * 2, [a * dt] * 2, threads=2
        )
        assert outs.ntraces == 2
        for out in outs.members():
            assert not out.status.diverged
            np.testing.assert_array_equal(out.q, whole.q[a:b])
            np.testing.assert_array_equal(out.tau, whole.tau[a:b])
            np.testing.assert_array_equal(out.error, whole.error[a:b])
            np.testing.assert_allclose(out.t, whole.t[a:b], rtol=0, atol=1e-12)
    for s in sessions:
        np.testing.assert_array_equal(s.state[0], whole.q[n])


def _tail_loop(plant=None):
    """The free-flyer fish's tail law on its passive head: (simulator, reference, model)."""
    robot, fish, nominal = _fish("freeflyer")
    m = robot.model
    gait = bf.gait.TailGait(np.array([0.2, 0.4]), np.array([0.0, -1.0]), 2 * np.pi * 1.5)
    ref = PaperReference(m, gait, amplitudes=np.zeros(6), rates=np.ones(6))
    kp, kd = np.r_[np.zeros(6), 900.0, 900.0], np.r_[np.zeros(6), 60.0, 60.0]
    ctrl = TDEController(m, kp=kp, kd=kd, dt=1e-3, inertia=nominal, actuated=[6, 7])
    act = Actuator(8, limits=np.r_[np.full(6, np.inf), 40.0, 40.0], passive=range(6))
    sim = Simulator(plant or fish, ctrl, ref, dt_control=1e-3, dt_plant=5e-4, actuator=act)
    return sim, ref, m


def _swim_sessions(n, plant=None):
    """n sessions of the tail law from different headings, a twin of each, one segment."""
    sim, ref, m = _tail_loop(plant)
    starts = [bf.base_configuration(m, np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.1 * i]) for i in range(n)]
    mine = [compiled.Session(sim, q0, np.zeros(8)) for q0 in starts]
    twins = [compiled.Session(sim, q0, np.zeros(8)) for q0 in starts]
    return mine, twins, ref.sample_many(1e-3 * np.arange(100))


def _os_threads():
    return len(os.listdir("/proc/self/task"))


def test_advance_each_yields_every_member_once_as_advance_into():
    """Each member comes once, in the order it finishes, with the rows advance_into writes;
    its log and state are final when it comes; the worker threads are gone at the end."""
    sessions, twins, (qr, vr, ar) = _swim_sessions(5)
    logs = [compiled.SegmentLog(s, 100, error=False) for s in sessions]
    want_logs = [compiled.SegmentLog(s, 100, error=False) for s in twins]
    n, threads0 = len(sessions), _os_threads()
    want = compiled.advance_into(twins, [qr] * n, [vr] * n, [ar] * n, [0.0] * n, want_logs)
    seen = []
    for i, rows, status in compiled.advance_each(
        sessions, [qr] * n, [vr] * n, [ar] * n, [0.0] * n, logs, threads=2
    ):
        seen.append(i)
        assert (rows, status) == want[i]
        for field in ("q", "v", "a", "tau", "tau_cmd"):
            np.testing.assert_array_equal(getattr(logs[i], field), getattr(want_logs[i], field))
        np.testing.assert_array_equal(sessions[i].state[0], twins[i].state[0])
    assert sorted(seen) == list(range(n))
    assert not np.allclose(logs[0].q, logs[4].q)  # the members differ
    assert _os_threads() <= threads0  # the workers are joined (another library's may end)


def test_advance_each_runs_members_on_the_calling_thread():
    """The caller's thread is one of the workers: threads=1 starts no thread and hands the
    members out in order; threads=2 starts one thread, 3 two; all advance as advance_into."""
    for threads in (1, 2, 3):
        sessions, twins, (qr, vr, ar) = _swim_sessions(4)
        n, threads0 = len(sessions), _os_threads()
        logs = [compiled.SegmentLog(s, 100, error=False) for s in sessions]
        twin_logs = [compiled.SegmentLog(s, 100, error=False) for s in twins]
        compiled.advance_into(twins, [qr] * n, [vr] * n, [ar] * n, [0.0] * n, twin_logs)
        order, started = [], []
        for i, _, _ in compiled.advance_each(
            sessions, [qr] * n, [vr] * n, [ar] * n, [0.0] * n, logs, threads=threads
        ):
            order.append(i)
            started.append(_os_threads() - threads0)
        assert max(started) <= threads - 1
        if threads == 1:
            assert order == list(range(n))
        for s, t in zip(sessions, twins, strict=True):
            np.testing.assert_array_equal(s.state[0], t.state[0])


_NO_THREADS = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
static int fail = 0;
void biofish_fail_threads(int on) { fail = on; }
int pthread_create(pthread_t *t, const pthread_attr_t *a, void *(*f)(void *), void *arg) {
  static int (*real)(pthread_t *, const pthread_attr_t *, void *(*)(void *), void *);
  if (fail) return EAGAIN;
  if (!real) real = dlsym(RTLD_NEXT, "pthread_create");
  return real(t, a, f, arg);
}
"""

_WITHOUT_THREADS = """
import ctypes, numpy as np
from biofish_pin import compiled
from tests.test_compiled import _swim_sessions, _tail_loop
n = 4
def logs(ss):
    return [compiled.SegmentLog(s, 100, error=False) for s in ss]
each, twins, (qr, vr, ar) = _swim_sessions(n)
refs = ([qr] * n, [vr] * n, [ar] * n, [0.0] * n)
compiled.advance_into(twins, *refs, logs(twins), threads=1)
sim, _, _ = _tail_loop()
members = [compiled.BatchMember(t.state[0], t.state[1]) for t in twins]
alone = compiled.simulate_batch(sim, members, 0.05, threads=1)
ctypes.CDLL(None).biofish_fail_threads(1)
got = sorted(i for i, _, _ in compiled.advance_each(each, *refs, logs(each), threads=2))
pooled = compiled.simulate_batch(sim, members, 0.05, threads=2)  # the core's thread pool
ctypes.CDLL(None).biofish_fail_threads(0)
assert got == list(range(n)), got
for s, t in zip(each, twins):
    np.testing.assert_array_equal(s.state[0], t.state[0])
np.testing.assert_array_equal(pooled.q, alone.q)
print("advanced without threads")
"""


def test_a_batch_with_no_thread_to_be_had_runs_on_the_caller(tmp_path):
    """When the system gives no thread (pthread_create fails, made so by an LD_PRELOAD shim),
    advance_each and simulate_batch (the core's thread pool) run every member on the calling
    thread, not abort."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler to build the pthread_create shim")
    src, lib = tmp_path / "no_threads.c", tmp_path / "no_threads.so"
    src.write_text(_NO_THREADS)
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(lib), str(src), "-ldl"], check=True)
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, LD_PRELOAD=str(lib))
    out = subprocess.run(
        [sys.executable, "-c", _WITHOUT_THREADS],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "advanced without threads"


def test_advance_each_left_early_still_advances_every_session():
    """A break after the first member (and a generator dropped half-way) still runs every
    member's segment: each session has advanced by exactly its segment, threads joined."""
    sessions, twins, (qr, vr, ar) = _swim_sessions(4)
    n, threads0 = len(sessions), _os_threads()
    logs = [compiled.SegmentLog(s, 100, error=False) for s in sessions]
    compiled.advance_into(
        twins,
        [qr] * n,
        [vr] * n,
        [ar] * n,
        [0.0] * n,
        [compiled.SegmentLog(s, 100, error=False) for s in twins],
    )
    for _ in compiled.advance_each(sessions, [qr] * n, [vr] * n, [ar] * n, [0.0] * n, logs):
        break
    for s, t in zip(sessions, twins, strict=True):
        np.testing.assert_array_equal(s.state[0], t.state[0])
    it = compiled.advance_each(sessions, [qr] * n, [vr] * n, [ar] * n, [0.1] * n, logs)
    next(it)
    del it  # the generator's close joins the workers
    assert _os_threads() <= threads0  # the workers are joined (another library's may end)


class _FailsAfter(hydro.ForceModel):
    """A Python force model that raises at its ``calls``-th evaluation."""

    def __init__(self, calls):
        self.left = calls

    def force(self, ctx, t):
        self.left -= 1
        if self.left < 0:
            raise RuntimeError("the user's force model failed")
        return np.zeros(ctx.model.nv)

    def scaled(self, s):
        return self


def test_advance_each_raises_a_members_python_error():
    """An error in a Python force model surfaces at that member's turn, the others run."""
    robot = bf.load("freeflyer", length=1.6)
    params = hydro.load_hydro_params(length=1.6)
    failing = Plant(robot, hydro.default_water(params) + _FailsAfter(250), params=params)
    sessions, _, (qr, vr, ar) = _swim_sessions(2, plant=failing)
    logs = [compiled.SegmentLog(s, 100, error=False) for s in sessions]
    with pytest.raises(RuntimeError, match="force model failed"):
        for _ in compiled.advance_each(sessions, [qr] * 2, [vr] * 2, [ar] * 2, [0.0] * 2, logs):
            pass


def test_advance_into_reused_logs_equals_advance_batch():
    """The environments' fast path (preallocated logs, no tracking error, no result built)
    writes the same segments as advance_batch, log after log into the same arrays."""
    sim, ref, m = _tail_loop()
    q0 = bf.base_configuration(m, np.zeros(6))
    a, b = compiled.Session(sim, q0, np.zeros(8)), compiled.Session(sim, q0, np.zeros(8))
    log = compiled.SegmentLog(b, 100, error=False)
    assert log.error is None
    for k in range(3):
        qr, vr, ar = ref.sample_many(1e-3 * np.arange(100 * k, 100 * (k + 1)))
        want = compiled.advance_batch([a], [qr], [vr], [ar], [0.1 * k])
        ((rows, status),) = compiled.advance_into([b], [qr], [vr], [ar], [0.1 * k], [log])
        assert rows == 100 and not status.diverged
        for field in ("q", "v", "a", "tau", "tau_cmd"):
            np.testing.assert_array_equal(getattr(log, field), getattr(want, field)[0])
        np.testing.assert_array_equal(a.state[0], b.state[0])
    with pytest.raises(InvalidParameterError, match="control steps per segment"):
        compiled.SegmentLog(b, 0)
