"""`biofish compare`: every law on one scenario, all or nothing into one folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from biofish_pin import metrics
from biofish_pin.cli import main
from biofish_pin.tasks.paper.compare import FAMILY_METRICS, noise_params, resolve_controllers

KEYS = {
    "linear_residual_bound_m",
    "angular_residual_bound_rad",
    "convergence_time_s",
    "control_energy",
    "chattering",
    "peak_base_force",
    "peak_joint_torque",
    "lemma1_max",
    "diverged",
}


def test_compare_writes_the_folder_and_prints_json(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--controllers", "tde,tde_smc,ctc_pd", "--vehicle", "both"]
    argv += ["--duration", "3", "--noise", "1e-4", "--out", str(out), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["vehicle"] == "both"
    assert set(doc["controllers"]) == {"tde", "tde_smc", "ctc_pd"}
    assert set(doc["secondary"]) == {"fish"}
    for law in doc["controllers"].values():
        assert KEYS <= set(law)
    assert doc["controllers"]["ctc_pd"]["lemma1_max"] is None
    assert doc["controllers"]["tde"]["lemma1_max"] == pytest.approx(0.2, abs=1e-6)
    assert any("ctc_pd: no noise parameter" in n for n in doc["notes"])
    units = doc["units"]  # every number's unit, the suffixed and the unsuffixed alike
    assert units["control_energy"] == "N²·s" and units["chattering"] == "1/s"
    assert units["peak_base_force"] == "N" and units["linear_residual_bound_m"] == "m"
    numbers = {k for k, x in doc["controllers"]["tde"].items() if isinstance(x, float)}
    assert numbers <= set(units), numbers - set(units)
    names = {p.name for p in out.iterdir()}
    assert {"family.md", "summary.json", "manifest.json", "fig_family_residuals.png"} <= names
    for v in ("paper-scale", "fish"):
        assert {f"fig_family_errors_{v}.png", f"fig_family_torque_{v}.png"} <= names
        assert {p.name for p in (out / v).iterdir()} == {"tde.npz", "tde_smc.npz", "ctc_pd.npz"}
    table = (out / "family.md").read_text()
    assert table.count("| paper-scale |") == 3 and table.count("| fish |") == 3


def test_a_bad_law_or_vehicle_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--controllers", "tde,nope", "--out", str(out)]) == 2
    assert "nope" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit):
        main(["compare", "--vehicle", "boat", "--out", str(out)])
    with pytest.raises(SystemExit):
        main(["compare", "--noise", "-1", "--out", str(out)])


def test_all_is_every_registered_law_and_noise_reaches_only_laws_with_it():
    laws = resolve_controllers("all")
    assert {"tde", "tde_smc", "tde_ntsm", "tde_asmc", "tde_sta", "tde_adaptive"} <= set(laws)
    assert resolve_controllers("tde,ctc-pd,tde") == ("tde", "ctc_pd")
    assert noise_params("tde_sta", (1e-3, 1e-4)) == {"noise_v": 1e-3, "noise_q": 1e-4}
    assert noise_params("ctc_pd", (1e-3, 1e-4)) == {}
    assert set(FAMILY_METRICS) >= KEYS


def test_chattering_scores_a_sinusoid_by_its_frequency_and_flips_by_the_step():
    t = np.arange(0.0, 10.0, 1e-3)
    f = 1.5
    smooth = np.c_[3.0 * np.sin(2 * np.pi * f * t), np.zeros_like(t)]
    assert metrics.chattering(t, smooth, 10.0) == pytest.approx(2 * np.pi * f, rel=2e-3)
    flip = np.c_[np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0), np.zeros_like(t)]
    assert metrics.chattering(t, flip, 10.0) == pytest.approx(2.0 / 1e-3, rel=1e-3)
    assert metrics.chattering(t, np.zeros((t.size, 2)), 10.0) == 0.0
