"""The paper scenario, the metrics and the reproduction CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import metrics, results_folder
from biofish_pin.cli import main
from biofish_pin.references.trajectories import PAPER_AMPLITUDES, PAPER_RATES
from biofish_pin.tasks.paper.scenario import PaperScenario, build, run_many


def test_scenario_matches_tables_I_and_II():
    """Defaults are Table I (q0, v0, reference) and Table II (gains, γ), nominal at 80 %."""
    s = PaperScenario()
    assert s.q0 == (0.05, 0.4, 0.1, -0.5, -0.1, -0.4)
    assert (s.tde_kd, s.tde_kp, s.dt_control) == (12.0, 18.0, 1e-3)
    assert (s.ctc_kv, s.ctc_kp) == (30.0, 20.0)
    assert s.nominal == "uniform:0.8" and s.duration == 60.0 and s.vehicle == "paper-scale"
    np.testing.assert_array_equal(PAPER_AMPLITUDES, [0.4, 0.6, 0.3, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(PAPER_RATES, [0.3, 0.6, 0.6, 0.5, 0.4, 0.7])
    setup = build(s)
    np.testing.assert_allclose(bf.base_pose(setup.robot.model, setup.q0), s.q0)
    assert not setup.v0.any()
    t = 1.7
    ref = setup.reference.sample(t)
    np.testing.assert_allclose(
        bf.base_pose(setup.robot.model, ref.q),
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


def test_convergence_requires_the_whole_final_window_inside_the_band():
    """A residual that re-enters the band late has not converged; its time does not grow with the run."""
    for t_end in (60.0, 70.0):
        t = np.linspace(0, t_end, int(t_end * 100) + 1)
        err = np.zeros((t.size, 6))
        err[:, 3] = 0.5 * np.exp(-t)
        # a residual that keeps crossing the band (0.01): it is above it now and then, to the end
        err[:, 3] += 0.012 * np.maximum(np.sin(2 * np.pi * 0.25 * t), 0.0) ** 8
        assert metrics.settling_time(t, err, window=20.0) is None, t_end
    t = np.linspace(0, 60, 6001)
    err = np.zeros((t.size, 6))
    err[:, 0] = 0.5 * np.exp(-t)
    late = err.copy()
    late[(t > 45.0) & (t < 45.5), 0] = 0.02  # one excursion inside the final 20 s window
    assert metrics.settling_time(t, late, window=20.0) is None
    early = err.copy()
    early[(t > 30.0) & (t < 30.5), 0] = 0.02  # before the window: it converged at its last exit
    assert metrics.settling_time(t, early, window=20.0) == pytest.approx(30.49, abs=0.011)
    assert metrics.residual_window(60.0) == 20.0 and metrics.residual_window(9.0) == 3.0


def test_metrics_refuse_runs_too_short_for_them():
    setup = build(PaperScenario(duration=1.0))
    res = setup.simulator("tde").run(setup.q0, setup.v0, 0.005)
    with pytest.raises(bf.InvalidParameterError, match="too short"):
        metrics.summarize(res)
    with pytest.raises(bf.InvalidParameterError, match="duration"):
        PaperScenario(duration=1e-9)


def test_substeps_make_the_acceleration_estimate_a_real_difference():
    """With plant sub-steps the backward difference of v is not the plant's own a(q_p, v_p, τ_p)."""
    for substeps, differs in ((1, False), (4, True)):
        setup = build(PaperScenario(duration=1.0, plant_substeps=substeps))
        res = setup.simulator("tde").run(setup.q0, setup.v0, 0.05)
        gaps = []
        for p in (5, 20, 40):
            a = setup.plant.forward_dynamics(res.q[p], res.v[p], res.tau[p], res.t[p])
            diff = (res.v[p + 1] - res.v[p]) / 1e-3
            gaps.append(np.abs(diff - a).max() / np.abs(a).max())
        if differs:
            assert min(gaps) > 1e-5, gaps
        else:
            assert max(gaps) < 1e-9, gaps


def _reproduce(out, *extra):
    argv = ["reproduce", "--out", str(out), "--duration", "1.5", "--compare", "none"]
    return main([*argv, "--workers", "1", *extra])


def test_results_folder_is_all_or_nothing(tmp_path, monkeypatch, capsys):
    """A partial rerun leaves no stale file; an interrupted run leaves the old results intact."""
    from biofish_pin.tasks.paper import reproduce as rp

    out = tmp_path / "res"
    assert _reproduce(out) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["files"]) >= {"tde.npz", "ctc_pd.npz", "table3.md", "summary.json"}
    assert manifest["scenario_version"] == bf.tasks.paper.scenario.SCENARIO_VERSION
    assert results_folder.verify(out) == []
    # partial rerun: only TDE; CTC-PD's files of the older run must not survive
    assert _reproduce(out, "--controller", "tde") == 0
    assert not (out / "ctc_pd.npz").exists() and not (out / "fig4_ctcpd_linear_error.png").exists()
    assert results_folder.verify(out) == []
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rp.report, "write_table", boom)  # interrupted while writing
    with pytest.raises(KeyboardInterrupt):
        rp.reproduce(out, PaperScenario(duration=1.5), ("tde", "ctc_pd"), None, workers=1)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["res"], "a staging folder was left behind"
    capsys.readouterr()


def test_output_folder_is_checked_before_simulating(tmp_path, capsys):
    """A file, a foreign folder or an unwritable place as --out: exit 2 at once, nothing written."""
    (tmp_path / "file").write_text("x")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    for out in (tmp_path / "file", foreign, tmp_path / "missing" / "deeper"):
        assert _reproduce(out) == 2
        err = capsys.readouterr().err
        assert "--out" in err or "invalid out" in err, err
        assert "biofish reproduce:" in err and err.count("\n") == 1
    assert (foreign / "notes.txt").read_text() == "keep me"


def test_notes_are_computed_from_what_happened(tmp_path):
    """A nominal scale of 3 makes both controllers diverge: the notes say so, and blame no one."""
    from biofish_pin.tasks.paper.reproduce import reproduce

    res = reproduce(
        tmp_path / "r",
        PaperScenario(duration=3.0, nominal="uniform:3"),
        compare_vehicle=None,
        workers=1,
    )
    diverged = [c for c in ("tde", "ctc_pd") if res[c]["diverged"]]
    text = "\n".join(res["notes"])
    for c in diverged:
        assert f"{bf.controllers.label(c)} diverged" in text
    assert "80 %" not in text and "anti-stiffness" not in text
    assert "tde" in diverged


def _fish_tde_residual(tail="beating", coulomb=0.3, delay_steps=1, duration=20.0):
    """Angular residual per coordinate (φ, θ, ψ) of TDE on the 0.5 m fish, last 7 s [rad]."""
    from biofish_pin.control import TDEController
    from biofish_pin.hydro import PaperDisturbance

    s = PaperScenario(vehicle="fish", duration=duration, tail=tail)
    setup = build(s)
    setup.plant.water[PaperDisturbance].coulomb = coulomb
    ctrl = TDEController(
        setup.robot.model, kp=18, kd=12, dt=1e-3, inertia=setup.nominal, delay_steps=delay_steps
    )
    sim = setup.simulator(ctrl)  # the scenario's sub-steps and actuator
    res = sim.run(setup.q0, setup.v0, duration)
    window = res.t >= res.t[-1] - 7.0
    return np.abs(res.base_error()[window, 3:]).max(axis=0)


@pytest.mark.slow
def test_fish_angular_residual_is_roll_from_the_delayed_coulomb_term():
    """What the README says of the 0.5 m fish's TDE angular residual, measured.

    It is in roll (the smallest inertia); it grows in proportion to the delay γ; it
    comes mostly from the disturbance's sign(x) term (5× smaller without it); and the
    tail beat has nothing to do with it (locked tail: within 15 %).
    """
    base = _fish_tde_residual()
    assert np.argmax(base) == 0 and base[0] > 5 * max(base[1], base[2]), base
    double = _fish_tde_residual(delay_steps=2)
    assert 1.8 < double[0] / base[0] < 2.2, (base, double)
    no_coulomb = _fish_tde_residual(coulomb=0.0)
    assert no_coulomb[0] < base[0] / 3, (base, no_coulomb)
    locked = _fish_tde_residual(tail="locked")
    assert abs(locked[0] / base[0] - 1.0) < 0.15, (base, locked)
