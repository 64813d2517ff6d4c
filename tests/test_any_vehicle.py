"""Every layer reads the vehicle: the fish under other names is the same fish, and a user's
description runs through the paper's task, free swimming, the sweep and the CLI."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import cli, vehicles
from biofish_pin.exceptions import InvalidParameterError
from biofish_pin.model import URDF_DIR
from biofish_pin.tasks.paper.scenario import build
from biofish_pin.tasks.swim import SwimScenario, build_swim

from .test_vehicles import HEAD, HULL, RUDDER, _write

#: The fish's names and a user's names for the same parts.
RENAME = {
    "head": "body",
    "peduncle": "stem",
    "caudal": "blade",
    "tail_joint_1": "hinge_a",
    "tail_joint_2": "hinge_b",
    "trailing_edge": "tip",
}


def _renamed(text: str) -> str:
    for old, new in RENAME.items():
        text = re.sub(rf"\b{old}\b", new, text)
    return text


@pytest.fixture(scope="module")
def renamed_fish(tmp_path_factory):
    """The fish's URDF and sidecar with every link, joint and frame renamed (no meshes)."""
    folder = tmp_path_factory.mktemp("user_fish")
    urdf = re.sub(r"<visual>.*?</visual>", "", (URDF_DIR / "biofish.urdf").read_text(), flags=re.S)
    (folder / "myfish.urdf").write_text(_renamed(urdf))
    sidecar = (URDF_DIR / "biofish_hydro.toml").read_text()
    (folder / "myfish_hydro.toml").write_text(_renamed(sidecar))
    return folder / "myfish.urdf"


def test_the_renamed_fish_has_none_of_the_fish_names(renamed_fish):
    text = renamed_fish.read_text() + renamed_fish.with_name("myfish_hydro.toml").read_text()
    found = [n for n in RENAME if re.search(rf"\b{n}\b", text)]
    assert not found


@pytest.mark.parametrize("root", ["euler", "freeflyer"])
def test_the_paper_task_on_the_renamed_fish_is_the_fish(renamed_fish, root):
    """The same tracking run, step for step, under the user's names: nothing keyed on a name."""
    base = dict(root=root, duration=0.3, residual_window=0.1)
    runs = []
    for vehicle in ("fish", str(renamed_fish)):
        setup = build(bf.PaperScenario(vehicle=vehicle, **base))
        runs.append(setup.simulator("tde").run(setup.q0, setup.v0, 0.3))
    a, b = runs
    assert a.q.shape == b.q.shape
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=1e-9)


def test_a_scenario_names_an_unknown_vehicle(tmp_path):
    with pytest.raises(InvalidParameterError, match="vehicle"):
        bf.PaperScenario(vehicle="submarine")
    with pytest.raises(InvalidParameterError, match="existing"):
        bf.PaperScenario(vehicle=str(tmp_path / "missing.urdf"))


def test_a_vehicle_without_a_gait_runs_the_paper_task_locked(tmp_path):
    """A torpedo of a user's own (a hull and a rudder, no fin, no gait): the beating tail
    is refused by name, the locked one tracks the lemniscate with its rudder held at 0."""
    path = _write(tmp_path, HEAD + HULL + RUDDER)
    with pytest.raises(InvalidParameterError, match="gait"):
        build(bf.PaperScenario(vehicle=str(path), duration=0.3, residual_window=0.1))
    s = bf.PaperScenario(vehicle=str(path), tail="locked", duration=0.3, residual_window=0.1)
    setup = build(s)
    assert setup.robot.model.nv == 7 and setup.gait is None
    res = setup.simulator("tde").run(setup.q0, setup.v0, 0.3)
    assert np.all(np.isfinite(res.q))
    assert np.linalg.norm(res.base_error()[-1]) < np.linalg.norm(res.base_error()[0])


def test_free_swimming_on_three_tail_joints_fits_a_gait_per_joint():
    setup = build_swim(SwimScenario(vehicle="fish3", duration=1.0))
    assert list(setup.tail) == [6, 7, 8]
    assert setup.gait.amplitudes.shape == (3,)
    assert setup.cpg.limits.shape == (3,)
    np.testing.assert_allclose(setup.cpg.beta, np.full(3, 1.0 / 3.0))


def test_swimming_the_renamed_fish_is_swimming_the_fish(renamed_fish):
    runs = []
    for vehicle in ("fish", str(renamed_fish)):
        setup = build_swim(SwimScenario(vehicle=vehicle, path="line", duration=6.0))
        runs.append(setup.simulator().run(setup.q0, setup.v0, 1.0))
    assert setup.fin_frame == "tip"
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-12)


def test_params_of_another_vehicle_are_refused_by_build_swim():
    other = vehicles.build("fish3").params
    with pytest.raises(InvalidParameterError, match="links"):
        build_swim(SwimScenario(vehicle="fish"), params=other)


def test_the_cli_swims_and_compares_a_users_vehicle(renamed_fish, tmp_path, capsys):
    """``biofish swim --vehicle PATH`` and ``biofish compare --vehicle PATH`` run on it."""
    out = tmp_path / "swim"
    code = cli.main(
        ["swim", "--vehicle", str(renamed_fish), "--duration", "6", "--out", str(out), "--json"]
    )
    assert code == 0
    swim = json.loads(capsys.readouterr().out)
    assert swim["mean_speed_m_s"] > 0
    out = tmp_path / "compare"
    code = cli.main(
        [
            "compare",
            "--vehicle",
            str(renamed_fish),
            "--controllers",
            "tde",
            "--duration",
            "0.6",
            "--workers",
            "1",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["vehicle"] == "myfish"
    assert (out / "myfish" / "tde.npz").is_file()
    assert (out / "fig_family_errors_myfish.png").is_file()


def test_the_cli_refuses_an_unknown_vehicle_by_name(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["reproduce", "--vehicle", "submarine"])
    assert exc.value.code == 2
    assert "submarine" in capsys.readouterr().err
