"""Hostile and careless sensor-suite files: every bad value is a typed error naming it,
nothing is silently dropped (issue 32)."""

from __future__ import annotations

import numpy as np
import pytest

from biofish_pin.exceptions import InvalidParameterError
from biofish_pin.sensing.sensors import load_suite

DT = 1e-3


def _suite(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return load_suite(str(path))


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("[imu]\ngyro_bias = [1.0, 2.0]\n", "gyro_bias"),  # two numbers for three axes
        ('base = ["consumer"]\n', "base"),
        ('[dvl]\nscale = "abc"\n', "scale"),
        ('[dvl]\ndensity = "0.1"\n', "density"),  # text is not a number
        ("[dvl]\ndensity = true\n", "density"),  # nor is a boolean
        ('[imu]\nlever_arm = "up"\n', "lever_arm"),
        ("[dvl]\nrate = -1.0\n", "rate"),
        ("[dvl]\ndropout = 1.0\n", "dropout"),
        ('[dvl]\nenabled = "false"\n', "enabled"),  # a string is not false
        ("[dvl]\nenabled = 0\n", "enabled"),
        ("name = 3\n[dvl]\n", "name"),
        ("[sonar]\nrate = 1.0\n", "sonar"),
        ("[imu]\ngyro_bias = [[1.0, 2.0, 3.0]]\n", "gyro_bias"),
    ],
)
def test_a_bad_setting_is_a_typed_error_naming_it(tmp_path, text, names):
    with pytest.raises(InvalidParameterError) as exc:
        _suite(tmp_path, text).reset(DT, 0)
    assert names in str(exc.value)


def test_a_deeply_nested_array_is_refused(tmp_path):
    with pytest.raises(InvalidParameterError, match="nested"):
        _suite(tmp_path, "[imu]\ngyro_bias = " + "[" * 30000 + "]" * 30000 + "\n")


@pytest.mark.parametrize(("key", "value"), [("rate", "5e-324"), ("latency", "1e300")])
def test_a_rate_or_latency_that_never_delivers_is_refused_at_reset(tmp_path, key, value):
    suite = _suite(tmp_path, f"[dvl]\n{key} = {value}\n")
    with pytest.raises(InvalidParameterError, match=key):
        suite.reset(DT, 0)


def test_a_disabled_sensor_of_the_base_suite_is_gone_whatever_its_spelling(tmp_path):
    """[position-fix] enabled = false removes the tactical suite's position_fix."""
    suite = _suite(tmp_path, 'base = "tactical"\n[position-fix]\nenabled = false\n')
    assert "position_fix" not in suite.sensors and "dvl" in suite.sensors
    suite = _suite(tmp_path, 'base = "tactical"\n[position-fix]\nrate = 2.0\n')
    assert suite.sensors["position_fix"].rate == 2.0


def test_the_encoders_read_every_joint_of_the_vehicle():
    """Three tail joints, three quantised angles (the reading is the vehicle's length)."""
    from biofish_pin.sensing.sensors import JointEncoders

    enc = JointEncoders(counts=4096)
    enc.reset(DT, 0, 0)
    x = np.array([0.1, -0.2, 0.3])
    y = enc.corrupt(x, np.zeros(0))
    assert y.shape == (3,)
    np.testing.assert_allclose(y, x, atol=np.pi / 4096)
