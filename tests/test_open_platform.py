"""The compiled core under what users bring: their own Python law over the compiled plant,
guidance over compiled segments, and Pinocchio models other than the fish."""

from __future__ import annotations

import example_robot_data as erd
import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin.actuator import Actuator
from biofish_pin.control import Controller, PDController
from biofish_pin.exceptions import SimulationDiverged
from biofish_pin.references.trajectories import SinusoidReference
from biofish_pin.sim.backends import compiled
from biofish_pin.sim.backends.compiled import runs
from biofish_pin.sim.simulator import Simulator
from biofish_pin.tasks.swim import SwimScenario, build_swim

pytestmark = pytest.mark.skipif(not compiled.available(), reason="compiled core not built")


class UserCTC(Controller):
    """A user's law: computed torque on the nominal plant's M, with its bias, in NumPy."""

    def __init__(self, model, nominal, kp=20.0, kv=30.0):
        super().__init__(model)
        self.nominal, self.kp, self.kv = nominal, kp, kv
        self.calls = 0

    def reset(self):
        self.calls = 0

    def step(self, q, v, ref, t):
        self.calls += 1
        e, de = self.errors(q, v, ref)
        bias = self.nominal.bias(q, v, t)
        M = self.nominal.data.M
        self.last_inertia = M.copy()
        return M @ (ref.a - self.kv * de - self.kp * e) + bias


def _twins(sim_of, q0, v0, duration):
    a = sim_of("auto").run(q0, v0, duration)
    b = sim_of("python").run(q0, v0, duration)
    return a, b


def _assert_equal(a, b, tol=1e-10):
    assert a.info["backend"].startswith("compiled") and b.info["backend"] == "python"
    for name in ("q", "v", "a", "tau", "tau_cmd", "q_ref", "error"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        scale = max(1.0, np.abs(y).max())
        assert np.abs(x - y).max() <= tol * scale, name
    np.testing.assert_allclose(a.lemma1, b.lemma1, rtol=1e-9, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("substeps,log_every", [(1, 1), (4, 3)])
def test_a_python_law_over_the_compiled_plant_equals_the_python_backend(substeps, log_every):
    """Saturating actuator, sub-steps, decimated log and Lemma 1 from the law's own M̄."""
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0, plant_substeps=substeps))
    ctrl = UserCTC(setup.robot.model, setup.nominal)

    def sim(backend):
        return setup.simulator(ctrl, backend=backend, log_every=log_every, log_lemma1=True)

    a, b = _twins(sim, setup.q0, setup.v0, 3.0)
    assert a.info["backend"] == "compiled+python-controller"
    assert ctrl.calls == 3001  # once per control period, never per plant step
    _assert_equal(a, b)
    assert np.isfinite(a.lemma1).all()


def test_a_tde_subclass_runs_over_the_compiled_plant_not_silently_slow():
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0))

    class MyTDE(bf.TDEController):
        pass

    ctrl = MyTDE(setup.robot.model, kp=18, kd=12, dt=1e-3, inertia=setup.nominal_inertia)
    a, b = _twins(lambda be: setup.simulator(ctrl, backend=be), setup.q0, setup.v0, 2.0)
    assert a.info["backend"] == "compiled+python-controller"
    _assert_equal(a, b)


def test_a_broken_compiled_plant_term_fails_the_python_law_twin():
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0))
    ctrl = UserCTC(setup.robot.model, setup.nominal)
    sim = setup.simulator(ctrl, log_lemma1=False)
    good = sim.run(setup.q0, setup.v0, 1.0)
    ref = setup.simulator(ctrl, backend="python", log_lemma1=False).run(setup.q0, setup.v0, 1.0)
    np.testing.assert_allclose(good.q, ref.q, atol=1e-10)
    broken = compiled.compiled_plant(setup.plant, broken_term=4)  # buoyancy
    bad = runs.run(sim.config, setup.q0.copy(), setup.v0.copy(), 1.0, 0.0, core_plant=broken)
    assert np.abs(bad.q - ref.q).max() > 1e-6


def test_a_python_law_that_diverges_stops_with_the_partial_result():
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0))

    class Blowup(Controller):
        def step(self, q, v, ref, t):
            return np.full(self.nv, 1e7 * t)

    ctrl = Blowup(setup.robot.model)
    for backend in ("auto", "python"):
        with pytest.raises(SimulationDiverged) as err:
            setup.simulator(ctrl, backend=backend).run(setup.q0, setup.v0, 3.0)
        assert 0 < len(err.value.result.t) < 3001
        assert err.value.reason.startswith("‖q‖ or ‖v‖")

    class WrongShape(Controller):
        def step(self, q, v, ref, t):
            return np.zeros(3)

    with pytest.raises(SimulationDiverged, match=r"shape \(3,\)"):
        setup.simulator(WrongShape(setup.robot.model)).run(setup.q0, setup.v0, 1.0)


@pytest.mark.parametrize("controller", ["tde", "pd"])
def test_guidance_over_compiled_segments_equals_the_python_backend(controller):
    """LOS guidance every 20 ms, the loop between two calls compiled (joint-space TDE)."""
    setup = build_swim(SwimScenario(path="circle", duration=3.0, controller=controller))

    def sim(backend):
        return setup.simulator(backend=backend, log_every=7)

    a = sim("auto").run(setup.q0, setup.v0, 3.0)
    log_a = {k: np.array(v) for k, v in setup.reference.log.items()}
    b = sim("python").run(setup.q0, setup.v0, 3.0)
    assert a.info["backend"] == "compiled" and a.info["guidance_period"] == 0.02
    _assert_equal(a, b)
    for k, v in setup.reference.log.items():
        np.testing.assert_allclose(log_a[k], np.array(v), atol=1e-10, err_msg=k)
    assert len(log_a["t"]) == 151  # one guidance call per 20 ms


def test_guidance_with_a_python_law_equals_the_python_backend():
    setup = build_swim(SwimScenario(path="line", duration=3.0))
    kp, kd = setup.gains("pd")

    class TailPD(Controller):
        def step(self, q, v, ref, t):
            e, de = self.errors(q, v, ref)
            return -kp * e - kd * de

    ctrl = TailPD(setup.robot.model)
    a = setup.simulator(ctrl).run(setup.q0, setup.v0, 2.0)
    b = setup.simulator(ctrl, backend="python").run(setup.q0, setup.v0, 2.0)
    assert a.info["backend"] == "compiled+python-controller"
    _assert_equal(a, b)


def test_a_broken_compiled_term_fails_the_guided_twin():
    setup = build_swim(SwimScenario(path="line", duration=3.0))
    sim = setup.simulator()
    good = sim.run(setup.q0, setup.v0, 2.0)
    broken = compiled.compiled_plant(setup.plant, broken_term=3)  # Lighthill w ω×n
    bad = runs.run(sim.config, setup.q0.copy(), setup.v0.copy(), 2.0, 0.0, core_plant=broken)
    assert np.abs(bad.q - good.q).max() > 1e-6


def test_guidance_period_must_be_a_multiple_of_the_control_period():
    setup = build_swim(SwimScenario(path="line", duration=3.0))
    with pytest.raises(bf.InvalidParameterError, match="guidance_period"):
        setup.simulator(guidance_period=0.0105)


def _robot_twins(robot, reference, q0, kp, kd, duration=1.0, **options):
    plant = bf.Plant(robot)
    ctrl = PDController(robot.model, kp=kp, kd=kd)

    def sim(backend):
        return Simulator(plant, ctrl, reference, dt_control=1e-3, backend=backend, **options)

    a = sim("auto").run(q0, np.zeros(robot.model.nv), duration)
    b = sim("python").run(q0, np.zeros(robot.model.nv), duration)
    assert a.info["backend"] == "compiled"
    _assert_equal(a, b)
    return a


def test_ur5_without_water_runs_compiled_and_equals_python():
    robot = erd.load("ur5")
    m = robot.model
    q0 = pin.neutral(m) + 0.1
    ref = SinusoidReference(m, q0, amplitude=0.3, omega=2.0)
    d = np.diag(pin.crba(m, m.createData(), q0))  # the same bandwidth on every joint
    res = _robot_twins(robot, ref, q0, kp=900 * d, kd=60 * d, dt_plant=2.5e-4, integrator="rk4")
    assert np.abs(res.error[-200:]).max() < 0.05  # it tracks


def test_a_fish_with_a_third_tail_joint_runs_compiled_and_equals_python():
    """A URDF edited by a user: a third revolute joint after the caudal link."""
    xml = bf.scaled_urdf_xml(1.0)
    extra = """
      <link name="finlet"><inertial><origin xyz="-0.02 0 0"/><mass value="0.05"/>
        <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="tail_3" type="revolute"><parent link="caudal"/><child link="finlet"/>
        <origin xyz="-0.08 0 0"/><axis xyz="0 0 1"/>
        <limit lower="-0.5" upper="0.5" effort="1" velocity="10"/></joint>
    </robot>"""
    xml = xml.replace("</robot>", extra)
    model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
    robot = pin.RobotWrapper(model)
    assert model.nv == 9
    q0 = pin.neutral(model)
    ref = SinusoidReference(model, q0, amplitude=np.r_[np.zeros(6), 0.2, 0.2, 0.2], omega=6.0)
    d = np.diag(pin.crba(model, model.createData(), q0))
    limits = np.r_[np.full(6, np.inf), np.full(3, 0.5)]  # the tail saturates at first
    _robot_twins(robot, ref, q0, kp=400 * d, kd=40 * d, actuator=Actuator(9, limits=limits))


class SurgeAddedMassAndDrag(bf.hydro.ForceModel):
    """A user's force model with a mass part: extra surge added mass on the head [kg] and a
    quadratic surge drag [N·s²/m²], in the head's centre-of-buoyancy frame."""

    def __init__(self, added=5.0, drag=8.0):
        self.added, self.drag = added, drag

    def force(self, ctx, t):
        w = np.zeros((ctx.n_links, 6))
        u = ctx.vr[0, 0]
        w[0, 0] = -self.drag * u * abs(u)
        return ctx.generalized(w)

    def mass(self, ctx):
        J = ctx.J[0]  # the head's Jacobian in its centre frame, (6, nv)
        return self.added * np.outer(J[0], J[0])

    def scaled(self, s):
        return SurgeAddedMassAndDrag(s * self.added, s * self.drag)


def test_a_python_force_model_inside_the_compiled_loop_equals_the_python_backend():
    """Only the user's model runs in Python, once per plant evaluation; its mass part is in
    the mass matrix; the built-in models and the loop stay compiled."""
    base = bf.build_scenario(bf.PaperScenario(duration=3.0))
    params = bf.load_hydro_params(length=1.6)
    water = bf.default_water(params, disturbance=bf.hydro.PaperDisturbance())
    plant = bf.Plant(base.robot, water + SurgeAddedMassAndDrag(), params=params)
    assert compiled.compiled_plant(plant).external
    ctrl = base.controller("tde")

    def sim(backend, p=plant):
        return Simulator(
            p, ctrl, base.reference, dt_control=1e-3, dt_plant=5e-4, actuator=base.actuator,
            backend=backend,
        )  # fmt: skip

    a = sim("auto").run(base.q0, base.v0, 2.0)
    b = sim("python").run(base.q0, base.v0, 2.0)
    assert a.info["backend"] == "compiled"
    _assert_equal(a, b)
    without = sim("auto", base.plant).run(base.q0, base.v0, 2.0)
    assert np.abs(without.q - a.q).max() > 1e-6  # the model acts: dropping it would fail
    q = base.q0
    M = compiled.compiled_plant(plant).augmented_mass_matrix(q)
    np.testing.assert_allclose(M, plant.augmented_mass_matrix(q), rtol=1e-12, atol=1e-12)


def test_an_error_in_a_python_force_model_reaches_the_caller():
    base = bf.build_scenario(bf.PaperScenario(duration=3.0))

    class Broken(SurgeAddedMassAndDrag):
        def force(self, ctx, t):
            raise RuntimeError(f"model bug at t={t:g}")

    params = bf.load_hydro_params(length=1.6)
    plant = bf.Plant(base.robot, bf.default_water(params) + Broken(), params=params)
    sim = Simulator(plant, base.controller("tde"), base.reference, dt_control=1e-3)
    with pytest.raises(RuntimeError, match="model bug"):
        sim.run(base.q0, base.v0, 0.5)


def test_a_six_coordinate_composite_in_another_order_is_not_taken_for_the_euler_root():
    """PX·PY·PZ·RX·RY·RZ has the Euler root's size but not its order: it is built joint by
    joint (a COMPOSITE), and equals the Python backend."""
    root = pin.JointModelComposite()
    for j in (pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ()):
        root.addJoint(j)
    for j in (pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ()):
        root.addJoint(j)
    model = pin.buildModelFromXML(bf.scaled_urdf_xml(1.0), root)
    joints = compiled.plant_spec(bf.Plant(pin.RobotWrapper(model)))["joints"]
    assert joints[0]["type"] == "COMPOSITE" and len(joints[0]["children"]) == 6
    euler = compiled.plant_spec(bf.Plant(bf.load("euler")))["joints"]
    assert euler[0]["type"] == "EULER_ROOT"
    q0 = pin.neutral(model)
    amplitude = np.r_[0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.2, 0.2]
    ref = SinusoidReference(model, q0, amplitude=amplitude, omega=3.0)
    d = np.diag(pin.crba(model, model.createData(), q0))
    _robot_twins(pin.RobotWrapper(model), ref, q0, kp=400 * d, kd=40 * d)


def test_sessions_refuse_bad_input_with_typed_errors_and_stay_closed():
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0))
    sim = setup.simulator("tde")
    q0, v0 = setup.q0, setup.v0
    with pytest.raises(bf.DimensionError, match="q0"):
        compiled.Session(sim, q0[:3], v0)
    with pytest.raises(bf.InvalidParameterError, match="q0"):
        compiled.Session(sim, np.full(8, np.nan), v0)
    with pytest.raises(bf.InvalidParameterError, match="sim"):
        compiled.Session("not a simulator", q0, v0)
    s = compiled.Session(sim, q0, v0)
    qr, vr, ar = setup.reference.sample_many(1e-3 * np.arange(5))
    with pytest.raises(bf.InvalidParameterError, match="segments"):
        compiled.advance_batch([s], [qr, qr], [vr], [ar], [0.0])
    with pytest.raises(bf.DimensionError, match="q_ref"):
        compiled.advance_batch([s], [qr[:, :3]], [vr], [ar], [0.0])
    with pytest.raises(bf.DimensionError, match="v_ref"):
        compiled.advance_batch([s], [qr], [vr[:0]], [ar], [0.0])
    with pytest.raises(bf.InvalidParameterError, match="t0"):
        compiled.advance_batch([s], [qr], [vr], [ar], [float("nan")])
    with pytest.raises(bf.InvalidParameterError, match="distinct"):
        compiled.advance_batch([s, s], [qr, qr], [vr, vr], [ar, ar], [0.0, 0.0])
    out = compiled.advance_batch([s], [qr], [vr], [ar], [0.0])
    assert out.q.shape == (1, 5, 8) and not out.diverged.any()
    s.close()
    assert s.closed
    with pytest.raises(bf.InvalidParameterError, match="closed"):
        s.state  # noqa: B018
    with pytest.raises(bf.InvalidParameterError, match="closed"):
        compiled.advance_batch([s], [qr], [vr], [ar], [0.0])


@pytest.mark.parametrize("name", ["panda", "kinova", "solo12"])
def test_other_robots_with_other_joints_equal_python(name):
    """Prismatic and unaligned joints (panda), unbounded revolute joints (kinova: nq != nv),
    a free-flyer quadruped (solo12, 18 DOF): no water, PD on a sinusoid, to 1e-10."""
    robot = erd.load(name)
    m = robot.model
    q0 = pin.neutral(m)
    amplitude = np.where(np.arange(m.nv) < (6 if name == "solo12" else 0), 0.0, 0.05)
    ref = SinusoidReference(m, q0, amplitude=amplitude, omega=3.0)
    d = np.diag(pin.crba(m, m.createData(), q0)) + 1e-3
    _robot_twins(robot, ref, q0, kp=900 * d, kd=60 * d, duration=0.5, dt_plant=5e-4)


def test_a_composite_root_of_other_joints_equals_python():
    """The fish on a planar-like composite root PX·PY·RZ with a spherical-free chain: a generic
    composite (not the Euler root) is built joint by joint."""
    root = pin.JointModelComposite()
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPY())
    root.addJoint(pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.01])))
    model = pin.buildModelFromXML(bf.scaled_urdf_xml(1.0), root)
    robot = pin.RobotWrapper(model)
    q0 = pin.neutral(model)
    ref = SinusoidReference(model, q0, amplitude=np.r_[0.05, 0.05, 0.1, 0.2, 0.2], omega=4.0)
    d = np.diag(pin.crba(model, model.createData(), q0))
    _robot_twins(robot, ref, q0, kp=400 * d, kd=40 * d)


def test_a_model_too_large_for_the_core_runs_on_python_and_is_named():
    robot = erd.load("romeo")  # 61 DOF
    m = robot.model
    ctrl = PDController(m, kp=1.0, kd=1.0)
    ref = bf.references.ConstantReference(m, pin.neutral(m))
    plant = bf.Plant(robot)
    assert not Simulator(plant, ctrl, ref, dt_control=1e-3).uses_compiled()
    with pytest.raises(bf.exceptions.BackendError, match="nv=61"):
        Simulator(plant, ctrl, ref, dt_control=1e-3, backend="compiled")


def test_any_number_of_fins_two_half_fins_are_one_fin():
    """Lighthill's thrust is linear in the fin's virtual mass (β): two fins of β/2 on the
    trailing edge are one fin of β, and the compiled plant with two fins equals Python."""
    import dataclasses

    base = bf.build_scenario(bf.PaperScenario(duration=3.0))
    params = bf.load_hydro_params(length=1.6)
    half = dataclasses.replace(
        params, fin=dataclasses.replace(params.fin, beta=0.5 * params.fin.beta)
    )
    one = bf.default_water(params, disturbance=bf.hydro.PaperDisturbance())
    two = bf.default_water(params, lighthill=False, disturbance=bf.hydro.PaperDisturbance())
    two = two + bf.hydro.LighthillThrust(half) + bf.hydro.LighthillThrust(half)
    plants = {k: bf.Plant(base.robot, w, params=params) for k, w in (("one", one), ("two", two))}
    spec = compiled.plant_spec(plants["two"])
    assert len(spec["water"]["fins"]) == 2
    ctrl = base.controller("tde")

    def sim(plant, backend, law=ctrl):
        return Simulator(
            plant, law, base.reference, dt_control=1e-3, dt_plant=2.5e-4, backend=backend
        )

    a = sim(plants["two"], "compiled").run(base.q0, base.v0, 1.0)
    b = sim(plants["two"], "python").run(base.q0, base.v0, 1.0)
    _assert_equal(a, b)
    c = sim(plants["one"], "compiled").run(base.q0, base.v0, 1.0)
    np.testing.assert_allclose(a.q, c.q, rtol=0, atol=1e-9)
    no_fin = bf.Plant(base.robot, bf.default_water(params, lighthill=False), params=params)
    assert compiled.plant_spec(no_fin)["water"]["fins"] == []
    pd = base.controller("pd")
    x, y = (sim(no_fin, be, pd).run(base.q0, base.v0, 0.3) for be in ("compiled", "python"))
    _assert_equal(x, y)  # a plant with no fin at all
