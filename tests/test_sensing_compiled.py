"""The sensing stage in the compiled core against its Python reference.

The same run twice on the compiled plant: the stage in C++ (``cpp/sensing.cpp``) and the
stage in Python (``python_stage=True``, the readable reference), with every error source of
every sensor on (white noise, bias, bias walk, scale, quantisation, rates, latency,
dropouts, lever arms, a rotated base-fixed mount, a current under a water-referenced DVL),
for each estimator and law, on both roots: to 1e-10.  Each deliberately broken term of the
compiled stage fails its twin.  A sensor of one's own keeps the stage in Python.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import biofish_pin as bf
from biofish_pin.exceptions import BackendError
from biofish_pin.hydro import UniformCurrent
from biofish_pin.model import ROOT_JOINT, base_frame_id
from biofish_pin.references.trajectories import ReferenceSample
from biofish_pin.sensing.sensors import DVL, SensorSuite
from biofish_pin.sensing.sensors.registry import registry as sensor_registry
from biofish_pin.sensing.stage import SensedController
from biofish_pin.sim.backends import compiled
from biofish_pin.sim.backends.compiled import translate
from biofish_pin.sim.backends.compiled._ext import require
from biofish_pin.tasks.paper.scenario import PaperScenario, build

pytestmark = [
    pytest.mark.skipif(not compiled.available(), reason="compiled core not built"),
    pytest.mark.filterwarnings("ignore::biofish_pin.exceptions.SensingWarning"),  # on purpose
]

DT = 1e-3
POD = pin.SE3(pin.rpy.rpyToMatrix(0.2, -0.1, 0.4), np.array([0.05, -0.02, 0.03]))
#: every error source of every sensor (no encoder counts: a count boundary turns a 1e-15
#: difference of the two stages into one count, a jump no tolerance covers; the encoders'
#: quantisation is checked on its own below)
EVERYTHING = {
    "imu": {
        "rate": 1000.0, "gyro_density": 2e-4, "gyro_bias": (1e-3, -2e-3, 5e-4),
        "gyro_bias_walk": 1e-4, "accel_density": 2e-3, "accel_bias": (0.02, -0.01, 0.03),
        "accel_bias_walk": 1e-3, "lever_arm": (0.04, 0.01, -0.02), "mount": "pod",
    },
    "dvl": {
        "rate": 50.0, "density": 1e-3, "bias": (1e-3, 0.0, -1e-3), "scale": 0.01,
        "dropout": 0.1, "latency": 0.004, "reference": "water", "mount": "pod",
    },
    "pressure": {
        "rate": 20.0, "density": 1e-3, "water_density": 1025.0, "assumed_density": 1000.0,
        "atmosphere_error": 50.0, "mount": "pod",
    },
    "ahrs": {"rate": 100.0, "density": 1e-3, "heading_error": 0.01, "latency": 0.002},
    "encoders": {"rate": 500.0, "latency": 0.002},
    "position_fix": {"rate": 5.0, "density": 0.02, "latency": 0.1, "dropout": 0.2, "mount": "pod"},
}  # fmt: skip


def _setup(root: str):
    setup = build(PaperScenario(root=root, duration=0.6))
    model = setup.robot.model
    if not model.existFrame("pod"):  # a pod fixed to the base, rotated and offset
        joint = model.getJointId(ROOT_JOINT)
        model.addFrame(pin.Frame("pod", joint, base_frame_id(model), POD, pin.OP_FRAME))
    return setup


@pytest.fixture(scope="module", params=["freeflyer", "euler"])
def setup(request):
    return _setup(request.param)


def _stage(setup, law: str, estimator: str, settings=EVERYTHING, python=False, broken=0):
    stage = SensedController(
        setup.controller(law),
        SensorSuite("everything", settings),
        estimator,
        dt=DT,
        current=UniformCurrent([0.05, -0.03, 0.01]),
        seed=5,
    )
    stage.python_stage = python
    stage.broken_term = broken
    return stage


def _run(setup, stage, duration=0.6):
    sim = setup.simulator(stage, backend="compiled")
    try:
        return sim.run(setup.q0, setup.v0, duration)
    except bf.SimulationDiverged as err:
        return err.result


@pytest.fixture(scope="module")
def truths():
    """A true run of each root (TDE on the exact state, 0.6 s, every step logged)."""
    out = {}
    for root in ("freeflyer", "euler"):
        s = _setup(root)
        out[root] = _run(s, s.controller("tde"))
    return out


def _open_loop(setup, stage, truth):
    """What the law read at every step of ``truth``, from the Python stage and from the
    compiled one: ``(q, v, a)`` of each (the acceleration NaN where there is none)."""
    core = require()
    n = len(truth.t)
    spec = translate.controller_spec(stage, n)["sensing"]
    got = core.sense_states(
        translate.compiled_plant(setup.plant),
        translate.core_sensing_spec(spec),
        np.ascontiguousarray(truth.q),
        np.ascontiguousarray(truth.v),
        np.ascontiguousarray(truth.t),
    )
    stage.reset()
    for p in range(n):
        ref = ReferenceSample(truth.q_ref[p], truth.v_ref[p], truth.a_ref[p])
        stage.step(truth.q[p], truth.v[p], ref, truth.t[p])
    nan = np.full(setup.robot.model.nv, np.nan)
    acc = np.array([nan if a is None else a for a in stage.a_log])
    return (np.array(stage.q_log), np.array(stage.v_log), acc), got


def _gap(ref, got) -> float:
    worst = 0.0
    for x, y in zip(ref, got, strict=True):
        assert x.shape == y.shape
        assert np.array_equal(np.isnan(x), np.isnan(y))
        x, y = np.nan_to_num(x), np.nan_to_num(y)
        worst = max(worst, float(np.abs(x - y).max() / max(1.0, np.abs(x).max())))
    return worst


@pytest.mark.parametrize("estimator", ["difference", "imu", "ekf"])
def test_the_compiled_stage_reads_what_the_python_stage_reads(setup, truths, estimator):
    """Over the same true 0.6 s (both roots, every error source on), the compiled stage
    gives the law the Python stage's q, v and acceleration at every step to 1e-10."""
    root = "euler" if setup.robot.model.nq == setup.robot.model.nv else "freeflyer"
    ref, got = _open_loop(setup, _stage(setup, "tde", estimator), truths[root])
    assert _gap(ref, got) <= 1e-10


@pytest.mark.parametrize("law, estimator", [("tde", "ekf"), ("tde", "imu"), ("ctc_pd", "ekf")])
def test_the_closed_loop_behind_the_compiled_stage_is_its_twin(setup, law, estimator):
    """The whole loop, the stage and the law in the core (the run's backend says so),
    against the stage in Python over the same compiled plant: the state, the torques and
    what the law read to 1e-10 over the first 40 steps.  (TDE behind the DVL's updates
    amplifies rounding: 1e-14 on the initial rate is 4e-5 N on the torque at 0.1 s in
    the Python stage itself, so the long run is held in the open-loop test.)"""
    ref = _run(setup, _stage(setup, law, estimator, python=True), 0.04)
    got = _run(setup, _stage(setup, law, estimator), 0.04)
    assert ref.info["backend"] == "compiled+python-controller"
    assert got.info["backend"] == "compiled"
    assert not got.diverged and len(got.t) == 41
    fields = ("q", "v", "tau", "q_measured", "v_measured")
    assert _gap([getattr(ref, f) for f in fields], [getattr(got, f) for f in fields]) <= 1e-10


def test_a_long_compiled_sensed_run_holds(setup):
    """0.6 s of TDE behind the EKF with every error source on, in the core: bounded, and
    what the law read is near the truth."""
    got = _run(setup, _stage(setup, "tde", "ekf"))
    assert got.info["backend"] == "compiled" and not got.diverged
    assert np.abs(got.q_measured[:, :3] - got.q[:, :3]).max() < 0.05


def test_the_encoders_quantise_in_both_stages(setup, truths):
    """Encoders at 4096 counts: the joint angles the law read are whole counts, the same in
    both stages."""
    settings = {"encoders": {"rate": 1000.0, "counts": 4096}, "imu": {"rate": 1000.0}}
    root = "euler" if setup.robot.model.nq == setup.robot.model.nv else "freeflyer"
    ref, got = _open_loop(setup, _stage(setup, "tde", "imu", settings), truths[root])
    nq = setup.robot.model.nq
    counts = got[0][:, nq - 2 :] / (2 * np.pi / 4096)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    np.testing.assert_allclose(got[0], ref[0], atol=1e-12)


#: the compiled stage's test hooks (cpp/core.hpp: SensingSpec::broken)
BROKEN = {
    1: ("imu", "the IMU's centripetal term"),
    2: ("difference", "the DVL's scale factor"),
    3: ("ekf", "the latency one step short"),
    4: ("ekf", "the attitude columns of the EKF's DVL Jacobian"),
    5: ("ekf", "the depth moved to the base with the wrong sign"),
    6: ("imu", "the IMU estimator's lever arm"),
    7: ("difference", "the tail's backward difference"),
}


@pytest.mark.parametrize("term", sorted(BROKEN))
def test_a_broken_compiled_sensing_term_fails_its_twin(truths, term):
    estimator, what = BROKEN[term]
    setup = _setup("freeflyer")
    ref, _ = _open_loop(setup, _stage(setup, "tde", estimator), truths["freeflyer"])
    _, got = _open_loop(setup, _stage(setup, "tde", estimator, broken=term), truths["freeflyer"])
    assert _gap(ref, got) > 1e-8, what


class _NoisyDVL(DVL):
    """A DVL of one's own (a subclass): it has no compiled form."""


def test_a_sensor_of_ones_own_runs_the_stage_in_python():
    sensor_registry.register(name="my_dvl", factory=_NoisyDVL, cls=_NoisyDVL, replace=True)
    try:
        setup = _setup("freeflyer")
        settings = {"imu": {"rate": 1000.0}, "my_dvl": {"rate": 50.0}}
        stage = SensedController(
            setup.controller("tde"), SensorSuite("mine", settings), "ekf", dt=DT
        )
        result = _run(setup, stage, 0.2)
        assert result.info["backend"] == "compiled+python-controller"
        assert result.q_measured is not None and len(result.q_measured) == len(result.t)
    finally:
        sensor_registry.unregister("my_dvl")


def test_a_session_refuses_a_sensing_stage_by_name(setup):
    """A session has no length, and a stage's draws are a run's: refused, naming why (the
    run itself, whole or segmented, takes the stage)."""
    sim = setup.simulator(_stage(setup, "tde", "ekf"), backend="compiled")
    with pytest.raises(BackendError, match="sensing stage runs in sessions only"):
        compiled.Session(sim, setup.q0, setup.v0)
