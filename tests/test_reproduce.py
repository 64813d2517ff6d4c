"""The paper scenario, the metrics and the reproduction CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import metrics
from biofish_pin.cli import main
from biofish_pin.reference import PAPER_AMPLITUDES, PAPER_RATES
from biofish_pin.scenario import PaperScenario, build, run_many


def test_scenario_matches_tables_I_and_II():
    """Defaults are Table I (q0, v0, reference) and Table II (gains, γ), nominal at 80 %."""
    s = PaperScenario()
    assert s.q0 == (0.05, 0.4, 0.1, -0.5, -0.1, -0.4)
    assert (s.tde_kd, s.tde_kp, s.dt_control) == (12.0, 18.0, 1e-3)
    assert (s.ctc_kv, s.ctc_kp) == (30.0, 20.0)
    assert s.nominal_scale == 0.8 and s.duration == 60.0 and s.vehicle == "paper-scale"
    np.testing.assert_array_equal(PAPER_AMPLITUDES, [0.4, 0.6, 0.3, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(PAPER_RATES, [0.3, 0.6, 0.6, 0.5, 0.4, 0.7])
    setup = build(s)
    np.testing.assert_allclose(bf.head_pose(setup.robot.model, setup.q0), s.q0)
    assert not setup.v0.any()
    t = 1.7
    ref = setup.reference.sample(t)
    np.testing.assert_allclose(
        bf.head_pose(setup.robot.model, ref.q),
        PAPER_AMPLITUDES * np.sin(PAPER_RATES * t),
        atol=1e-12,
    )
    # reference velocity is the analytic derivative (central difference check)
    h = 1e-6
    qp, qm = setup.reference.sample(t + h).q, setup.reference.sample(t - h).q
    np.testing.assert_allclose((qp - qm) / (2 * h), ref.v, atol=1e-6)
    # nominal masses at 80 %
    assert bf.model.total_mass(setup.nominal.model) == pytest.approx(
        0.8 * bf.model.total_mass(setup.plant.model)
    )
    assert setup.robot.model.inertias[1].mass == pytest.approx(2.0 * 3.2**3)


def test_metrics_on_hand_made_signals():
    """Residual bound, 2 % settling time, RMS and control energy on signals with known values."""
    t = np.linspace(0, 60, 60001)
    err = np.zeros((t.size, 6))
    err[:, 0] = 0.5 * np.exp(-t)  # band 0.01 reached at t = ln 50
    err[:, 4] = 1e-3 * np.sin(t)
    assert metrics.settling_time(t, err) == pytest.approx(np.log(50), abs=1e-3)
    assert metrics.residual_bound(t, err, metrics.ANGULAR) == pytest.approx(1e-3, rel=1e-4)
    assert metrics.residual_bound(t, err, metrics.LINEAR) == pytest.approx(
        0.5 * np.exp(-40), rel=1e-3
    )
    never = err.copy()
    never[:, 1] = 0.3 * np.cos(t)  # stays above 2 % of its initial size
    assert metrics.settling_time(t, never) is None
    assert metrics.better_time(3.0, None) and not metrics.better_time(None, 3.0)
    np.testing.assert_allclose(metrics.rms(np.ones((10, 2)) * 2), [2, 2])
    tau = np.ones((t.size, 8))
    assert metrics.control_energy(t, tau) == pytest.approx(8 * 60.0)


@pytest.mark.slow
def test_short_reproduction_tde_beats_ctc():
    """A 10 s run of the default scenario: TDE beats CTC-PD on settling and both residual bounds."""
    s = PaperScenario(duration=10.0, residual_window=5.0)
    outs = {o.controller: o for o in run_many([(s, "tde"), (s, "ctc_pd")])}
    m = {c: metrics.summarize(o.result, window=5.0, diverged=o.diverged) for c, o in outs.items()}
    assert not m["tde"]["diverged"] and not m["ctc_pd"]["diverged"]
    assert metrics.better_time(m["tde"]["convergence_time_s"], m["ctc_pd"]["convergence_time_s"])
    assert m["ctc_pd"]["linear_residual_bound_m"] > 5 * m["tde"]["linear_residual_bound_m"]
    assert m["ctc_pd"]["angular_residual_bound_rad"] > m["tde"]["angular_residual_bound_rad"]
    assert m["tde"]["lemma1_max"] < 1


def test_cli_json_and_files(tmp_path, capsys):
    """`biofish reproduce --json` prints the documented keys and writes every file."""
    out = tmp_path / "res"
    code = main(
        [
            "reproduce",
            "--out",
            str(out),
            "--duration",
            "1.5",
            "--compare",
            "none",
            "--json",
            "--workers",
            "1",
        ]
    )
    assert code == 0
    payload = json.loads(capsys.readouterr().out)
    keys = {
        "convergence_time_s",
        "linear_residual_bound_m",
        "angular_residual_bound_rad",
        "converged",
        "rms_error",
        "control_energy",
        "lemma1_max",
        "diverged",
    }
    assert keys <= set(payload["tde"]) and keys <= set(payload["ctc_pd"])
    assert payload["tde"]["lemma1_max"] == pytest.approx(0.2)
    for name in (
        "table3.md",
        "table3.csv",
        "fig2_trajectory_3d.png",
        "fig3_tde_linear_error.png",
        "fig4_ctcpd_linear_error.png",
        "fig5_tde_angular_error.png",
        "fig6_ctcpd_angular_error.png",
        "tde.npz",
        "ctc_pd.npz",
    ):
        assert (out / name).stat().st_size > 0, name
    data = np.load(out / "tde.npz")
    for key in ("t", "q", "v", "tau", "q_ref", "error", "lemma1"):
        assert key in data.files
    assert data["error"].shape == (data["t"].size, 6)
    assert "Paper TDE" in (out / "table3.md").read_text()


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--duration", "-1"],
        ["reproduce", "--controller", "pid"],
        ["reproduce", "--nominal-scale", "nan"],
        ["reproduce", "--vehicle", "whale"],
    ],
)
def test_cli_bad_arguments_exit_2(argv):
    """Bad arguments: a one-line error on stderr and exit code 2."""
    proc = subprocess.run(
        [sys.executable, "-m", "biofish_pin.cli", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "error" in proc.stderr.lower()
