"""What a first-time user gets from a sensor suite: an estimator that works by default, and a
warning where the difference estimator would differentiate a slow, held velocity."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin.exceptions import SensingWarning
from biofish_pin.sensing.estimation import default_estimator
from biofish_pin.sensing.sensors import load_suite
from biofish_pin.tasks.paper.scenario import PaperScenario, build


def test_every_real_suite_runs_behind_the_ekf_by_default():
    for name in bf.sensors.suites():
        suite = load_suite(name)
        want = "difference" if suite.ideal else "ekf"
        if not suite.ideal:
            assert default_estimator(suite) == "ekf"
        assert PaperScenario(sensors=name).estimator == want


def test_the_difference_estimator_over_a_slow_dvl_warns_naming_it():
    with pytest.warns(SensingWarning, match=r"dvl's velocity, held 0\.125 s between its 8 Hz"):
        PaperScenario(sensors="tactical", estimator="difference")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the EKF and the IMU estimator read the IMU: no warning
        PaperScenario(sensors="tactical", estimator="ekf")
        PaperScenario(sensors="tactical", estimator="imu")


def test_the_default_sensed_runs_hold_and_order_by_the_hardware():
    """TDE behind each suite's default estimator stays bounded over the paper's 60 s (the
    default difference estimator diverged at 0.09 s on "tactical"), and the residuals over
    the last 20 s order ideal <= tactical <= consumer (the figures are in docs/sensors.md;
    the stage runs in the core, about 2 s a run).  At 3 s the ideal run is still converging
    and the tactical one beats it on some seeds."""
    duration = 60.0
    bound = {}
    for name in ("ideal", "tactical", "consumer"):
        setup = build(PaperScenario(sensors=name, duration=duration))
        result = setup.simulator("tde").run(setup.q0, setup.v0, duration)
        assert not result.diverged
        last = result.t > duration - 20.0
        bound[name] = float(np.abs(result.base_error()[last, :3]).max())
    assert bound["ideal"] <= bound["tactical"] <= bound["consumer"], bound


def test_a_suite_files_typo_names_the_valid_keys_and_the_closest(tmp_path):
    from biofish_pin.exceptions import InvalidParameterError

    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\nbase = "tactical"\n[dvl]\ndensty = 0.001\n')
    with pytest.raises(
        InvalidParameterError, match=r"dvl\.densty.*one of \['rate'.*did you mean 'density'\?"
    ):
        load_suite(path)
