"""Sensors and estimation: the physics of each sensor, its error model, suites, the sensing
stage, determinism on both backends and the estimators."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin.exceptions import InvalidParameterError
from biofish_pin.sensing import estimation, sensors
from biofish_pin.sensing.sensors import (
    AHRS,
    DVL,
    IMU,
    ErrorModel,
    JointEncoders,
    PressureSensor,
    SensorSuite,
    Truth,
    load_suite,
)
from biofish_pin.sensing.stage import SensedController, sense
from biofish_pin.sim.backends import compiled
from biofish_pin.tasks.paper.scenario import PaperScenario, build

G = 9.81
DT = 1e-3


def _truth(t=0.0, rpy=(0.0, 0.0, 0.0), twist=None, accel=None, pos=(0.0, 0.0, -2.0), current=None):
    R = pin.rpy.rpyToMatrix(*rpy)
    return Truth(
        t=t,
        pose=np.r_[pos, rpy],
        rotation=R,
        twist=np.zeros(6) if twist is None else np.asarray(twist, float),
        accel=np.zeros(6) if accel is None else np.asarray(accel, float),
        joint_q=np.array([0.1, -0.2]),
        joint_v=np.zeros(2),
        gravity=np.array([0.0, 0.0, -G]),
        current=np.zeros(3) if current is None else np.asarray(current, float),
    )


def test_registry_and_suites():
    assert sensors.names() == ("imu", "dvl", "pressure", "ahrs", "encoders", "position_fix")
    assert sensors.suites() == ("ideal", "consumer", "tactical", "navigation")
    assert estimation.names() == ("difference", "imu", "ekf")
    assert load_suite("ideal").ideal
    assert set(load_suite("consumer").sensors) == {"imu", "ahrs", "dvl", "pressure", "encoders"}
    assert "position_fix" in load_suite("tactical").sensors


def test_an_accelerometer_at_rest_reads_plus_g_on_its_up_axis():
    imu = IMU()
    np.testing.assert_allclose(imu.ideal(_truth())[3:], [0.0, 0.0, G], atol=1e-12)
    # rolled by +90°: the world's up is the head's -y axis... read in the head frame
    f = imu.ideal(_truth(rpy=(np.pi / 2, 0.0, 0.0)))[3:]
    np.testing.assert_allclose(f, pin.rpy.rpyToMatrix(np.pi / 2, 0, 0).T @ [0, 0, G], atol=1e-12)
    assert abs(np.linalg.norm(f) - G) < 1e-12
    # spinning about z at w with the IMU at r: the centripetal acceleration -w² r adds
    w, r = 2.0, np.array([0.3, 0.0, 0.0])
    spin = IMU(lever_arm=r).ideal(_truth(twist=[0, 0, 0, 0, 0, w]))
    np.testing.assert_allclose(spin[:3], [0, 0, w])
    np.testing.assert_allclose(spin[3:], [-(w**2) * 0.3, 0.0, G], atol=1e-12)


def test_noise_density_matches_its_setting_on_a_long_record():
    density = 2.4e-4  # [rad/s/√Hz]
    imu = IMU(rate=1000.0, gyro_density=density)
    imu.reset(DT, seed=3, index=0)
    truth = _truth()
    x = np.array([imu.step(p, truth).value[:3] for p in range(40000)])
    measured = x.std(axis=0) / np.sqrt(1000.0)
    np.testing.assert_allclose(measured, density, rtol=0.03)


def test_bias_walk_grows_as_the_square_root_of_time():
    sigma_b, rate, n = 1e-3, 100.0, 400
    ends = []
    for seed in range(300):
        ch = ErrorModel(1, bias_walk=sigma_b)
        ch.reset()
        rng = np.random.default_rng(seed)
        for _ in range(n):
            ch.apply(np.zeros(1), rate, np.zeros(0), rng.standard_normal(1))
        ends.append(ch.walk[0])
    T = n / rate
    assert np.std(ends) == pytest.approx(sigma_b * np.sqrt(T), rel=0.12)


def test_dvl_dropouts_at_the_set_rate_and_its_sample_rate():
    dvl = DVL(rate=10.0, dropout=0.2)
    dvl.reset(DT, seed=1, index=0)
    fresh = 0
    for p in range(200_000):
        r = dvl.step(p, _truth())
        fresh += bool(r is not None and r.fresh)
    assert dvl.samples == 2000  # every 100 control steps
    assert dvl.dropped / dvl.samples == pytest.approx(0.2, abs=0.03)
    assert fresh == dvl.samples - dvl.dropped


def test_latency_shifts_the_signal_by_the_set_time():
    ahrs = AHRS(rate=1000.0, latency=0.025)
    ahrs.reset(DT, seed=0, index=0)
    roll = lambda p: 0.3 * np.sin(2 * np.pi * 0.7 * p * DT)  # noqa: E731
    out = [ahrs.step(p, _truth(t=p * DT, rpy=(roll(p), 0.0, 0.0))) for p in range(400)]
    assert all(o is None for o in out[:25])
    for p in range(25, 400):
        assert out[p].value[0] == pytest.approx(roll(p - 25), abs=1e-15)
        assert out[p].t_sample == pytest.approx((p - 25) * DT)


def test_dvl_over_the_water_subtracts_the_current_and_pressure_offsets():
    v_b = np.array([0.5, 0.0, 0.0])
    t = _truth(twist=np.r_[v_b, 0, 0, 0], current=[0.2, 0.1, 0.0])
    np.testing.assert_allclose(DVL(reference="water").ideal(t), v_b - [0.2, 0.1, 0.0])
    np.testing.assert_allclose(DVL(scale=0.01).ideal(t), 1.01 * v_b)
    p = PressureSensor(atmosphere_error=981.0, water_density=1000.0, assumed_density=1000.0)
    assert p.ideal(_truth(pos=(0, 0, -3.0)))[0] == pytest.approx(3.0 - 981.0 / (1000 * 9.80665))


def test_encoders_quantise_to_one_count():
    enc = JointEncoders(counts=4096)
    enc.reset(DT, 0, 0)
    value = enc.step(0, _truth()).value
    steps = value / (2 * np.pi / 4096)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.abs(value - [0.1, -0.2]).max() <= np.pi / 4096 + 1e-15


def test_readings_are_seeded():
    def record(seed):
        suite = load_suite("consumer")
        suite.reset(DT, seed)
        return np.concatenate(
            [
                np.concatenate([r.value for r in suite.step(p, _truth()).values() if r])
                for p in range(300)
            ]
        )

    np.testing.assert_array_equal(record(4), record(4))
    assert np.abs(record(4) - record(5)).max() > 0.0


def test_a_toml_suite_extends_a_built_in(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        'name = "mine"\nbase = "consumer"\n[dvl]\nrate = 4.0\n[ahrs]\nenabled = false\n'
        "[position_fix]\nrate = 0.5\n"
    )
    suite = load_suite(str(path))
    assert suite.name == "mine"
    assert set(suite.sensors) == {"imu", "dvl", "pressure", "encoders", "position_fix"}
    assert suite.sensors["dvl"].rate == 4.0 and suite.sensors["dvl"].dropout == 0.05
    for text, match in (
        ("[imu]\nwarp = 1\n", r"imu\.warp=1: expected a setting of imu, one of \[.rate."),
        ("[sonar]\nrate = 1\n", "sonar"),
        ('base = "cheap"\n', "base"),
        ("[imu\n", "TOML"),
        ("[dvl]\nrate = -1\n", "rate"),
    ):
        path.write_text(text)
        with pytest.raises(InvalidParameterError, match=match):
            load_suite(str(path))
    with pytest.raises(InvalidParameterError, match="suite name"):
        load_suite("cheap")


@pytest.fixture(scope="module")
def paper():
    return build(PaperScenario(duration=6.0))


PERFECT = {k: {"rate": 1000.0} for k in ("imu", "dvl", "pressure", "ahrs", "encoders")}


def test_ideal_is_the_law_itself_and_perfect_sensors_read_the_exact_base(paper):
    law = paper.controller("tde")
    assert sense(law, "ideal", "imu", dt=DT) is law
    sc = SensedController(
        paper.controller("tde"), SensorSuite("perfect", PERFECT), "difference", dt=DT
    )
    r = paper.simulator(sc, backend="python").run(paper.q0, paper.v0, 0.3)
    # depth, attitude and tail angles are read; x, y are dead-reckoned from the DVL (Euler
    # steps of the end-of-step velocity: an O(Δt) drift)
    np.testing.assert_allclose(r.q_measured[:, 2:], r.q[:, 2:], atol=1e-12)
    np.testing.assert_allclose(r.q_measured[:, :2], r.q[:, :2], atol=1e-3)
    np.testing.assert_allclose(r.v_measured[:, :6], r.v[:, :6], atol=1e-10)
    seen = r.as_measured()
    np.testing.assert_allclose(seen.error[:, 2:], r.error[:, 2:], atol=1e-12)


def test_a_law_that_declares_an_acceleration_source_reads_the_estimators(paper):
    """Controller.acceleration, not the law's class, decides: a user's law that reads an
    acceleration gets the estimator's; CTC-PD (none) is left alone."""
    from biofish_pin.control.acceleration import DifferenceEstimator, ProvidedAcceleration

    class MyLaw(bf.control.Controller):
        def __init__(self, model):
            super().__init__(model)
            self.acceleration = DifferenceEstimator(model, DT)

        def step(self, q, v, ref, t):
            return -self.acceleration(q, v)

    law = MyLaw(paper.robot.model)
    sc = SensedController(law, SensorSuite("perfect", PERFECT), "imu", dt=DT)
    assert sc.measures_acceleration and isinstance(law.acceleration, ProvidedAcceleration)
    ctc = paper.controller("ctc_pd")
    sc = SensedController(ctc, SensorSuite("perfect", PERFECT), "imu", dt=DT)
    assert not sc.measures_acceleration and ctc.acceleration is None


def test_perfect_imu_gives_tde_the_plants_acceleration(paper):
    """The IMU estimator's head acceleration, with an error-free IMU at the head origin, is
    the plant's mean acceleration over the step (what TDE differences from the exact v)."""
    law = paper.controller("tde")
    sc = SensedController(law, SensorSuite("perfect", PERFECT), "imu", dt=DT)
    sim = paper.simulator(sc, backend="python")
    seen = []
    step = sc.step

    def spy(q, v, ref, t):
        tau = step(q, v, ref, t)
        seen.append(None if sc._acc.value is None else sc._acc.value.copy())
        return tau

    sc.step = spy
    r = sim.run(paper.q0, paper.v0, 0.2)
    for p in range(5, 150):  # seen[p] is the acceleration of step p-1 (r.a[p-1])
        np.testing.assert_allclose(
            seen[p][:3], r.a[p - 1, :3], rtol=0, atol=2e-2 * (1 + np.abs(r.a[p - 1, :3]).max())
        )


@pytest.mark.skipif(not compiled.available(), reason="compiled core not built")
@pytest.mark.parametrize("estimator", ["difference", "imu", "ekf"])
@pytest.mark.filterwarnings("ignore::biofish_pin.exceptions.SensingWarning")  # on purpose
def test_both_backends_draw_identically(paper, estimator):
    """The tactical suite without quantisation (a count boundary turns the backends' 1e-14
    difference into one count, a discontinuity no tolerance covers): 1e-10 over 0.5 s."""
    settings = {k: dict(v) for k, v in sensors.SUITES["tactical"].items()}
    settings["encoders"]["counts"] = 0
    runs = {}
    for backend in ("python", "compiled"):
        law = paper.controller("tde")
        sc = SensedController(law, SensorSuite("t", settings), estimator, dt=DT, seed=9)
        try:
            runs[backend] = paper.simulator(sc, backend=backend).run(paper.q0, paper.v0, 0.5)
        except bf.SimulationDiverged as err:
            runs[backend] = err.result
    a, b = runs["python"], runs["compiled"]
    assert len(a.t) == len(b.t)
    for f in ("q", "v", "tau", "q_measured", "v_measured"):
        x, y = getattr(a, f), getattr(b, f)
        assert np.abs(x - y).max() <= 1e-10 * max(1.0, np.abs(x).max()), f


def test_the_navigation_filter_beats_dead_reckoning(paper):
    """Tactical suite, 4 s: the EKF's horizontal position error is a fraction of the dead
    reckoning's (a 0.1 % DVL scale error and 0.1 m fixes), its attitude error under 0.01 rad."""
    errs = {}
    for est in ("imu", "ekf"):
        sc = SensedController(paper.controller("tde"), "tactical", est, dt=DT, seed=2)
        r = paper.simulator(sc).run(paper.q0, paper.v0, 4.0)
        errs[est] = np.abs(r.q_measured - r.q).max(axis=0)
    assert errs["ekf"][:2].max() < 0.05
    assert errs["ekf"][:2].max() < 0.3 * errs["imu"][:2].max()
    assert errs["ekf"][3:6].max() < 0.01


def test_the_scenario_reads_its_sensors(paper):
    s = PaperScenario(duration=1.0, sensors="consumer", estimator="imu", sensor_seed=3)
    setup = build(s)
    ctrl = setup.controller("tde")
    assert isinstance(ctrl, SensedController) and ctrl.seed == 3
    assert ctrl.suite.name == "consumer"
    with pytest.raises(InvalidParameterError, match="estimator"):
        PaperScenario(sensors="consumer", estimator="oracle")
    with pytest.raises(InvalidParameterError, match="sensors"):
        PaperScenario(sensors="radar")
