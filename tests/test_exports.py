"""What a user reads: every export names its coordinates, one order per array stated in the
file; the sweep table holds the values used, one scalar per column, nulls as nulls, units in
its metadata; a bounded run that lost the task is flagged apart from divergence."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import biofish_pin as bf
from biofish_pin import metrics
from biofish_pin.model import PAPER_COORDINATES, coordinate_names
from biofish_pin.study import SweepSpec, run_chunk
from biofish_pin.study.runner import COLUMNS, RMS_COLUMNS, frame
from biofish_pin.tasks.paper.scenario import PaperScenario, build


@pytest.fixture(scope="module")
def run():
    setup = build(PaperScenario(duration=3.0))
    res = setup.simulator("tde").run(setup.q0, setup.v0, 3.0)
    return setup, res


def test_coordinate_names_follow_the_models():
    euler = coordinate_names(bf.load("euler").model)
    assert euler.q == euler.v == ("x", "y", "z", "yaw", "pitch", "roll", "tail_1", "tail_2")
    ff = coordinate_names(bf.load("freeflyer").model)
    assert ff.q[3:7] == ("qx", "qy", "qz", "qw") and len(ff.q) == 9
    assert ff.v[:6] == ("vx", "vy", "vz", "wx", "wy", "wz") and len(ff.v) == 8
    assert PAPER_COORDINATES == ("x", "y", "z", "roll", "pitch", "yaw")


def test_dataframe_and_npz_name_their_columns(run, tmp_path):
    _, res = run
    df = res.to_dataframe()
    # model order on the Euler root: q[3] is yaw (ψ), q[5] roll (φ)
    np.testing.assert_array_equal(df["q_yaw"], res.q[:, 3])
    np.testing.assert_array_equal(df["error_roll"], res.error[:, 5])
    np.testing.assert_array_equal(df["tau_tail_2"], res.tau[:, 7])
    names = {f"{a}_{c}" for a, cs in res.coordinates().items() for c in cs}
    assert set(df.columns) == names | {"lemma1"}  # no bare column numbers
    data = np.load(res.to_npz(tmp_path / "r.npz"))
    cols = json.loads(str(data["columns"]))
    assert cols["q"] == list(data["q_names"]) and cols["error"] == list(data["v_names"])
    assert list(data["q_names"])[3] == "yaw"


def test_reproduce_files_state_their_orders(tmp_path):
    from biofish_pin.tasks.paper.reproduce import reproduce

    out = tmp_path / "rep"
    res = reproduce(out, PaperScenario(duration=3.0), ("tde",), None, log_every=10)
    data = np.load(out / "tde.npz")
    cols = json.loads(str(data["columns"]))
    assert cols["error"] == list(PAPER_COORDINATES) == list(data["pose_names"])
    assert cols["q"] == list(data["q_names"]) and cols["error_tangent"] == list(data["v_names"])
    # the head error in paper order: column 3 is roll, the model's column 5
    q_paper = data["q_paper"]
    np.testing.assert_allclose(q_paper[:, 3], data["q"][:, 5])
    tde = res["tde"]
    assert set(tde["rms_error"]) == set(PAPER_COORDINATES)
    assert list(tde["peak_abs_tau"]) == list(coordinate_names(bf.load("euler").model).v)


def test_summary_keys_each_value_by_its_coordinate(run):
    setup, res = run
    m = metrics.summarize(res, limits=setup.actuator.limits)
    err = res.base_error()
    assert m["rms_error"]["roll"] == pytest.approx(float(np.sqrt(np.mean(err[:, 3] ** 2))))
    assert m["peak_abs_tau"]["yaw"] == pytest.approx(float(np.abs(res.tau[:, 3]).max()))
    assert m["torque_limit"]["x"] is None and m["torque_limit"]["tail_1"] > 0
    assert m["tracking_failed"] is False and m["tracking_failure"] is None


def test_tracking_failure_is_flagged_apart_from_divergence():
    assert metrics.tracking_failure(0.001, 0.0003) is None
    why = metrics.tracking_failure(0.001, 0.39)
    assert why == "angular residual 0.39 rad > 0.1 rad"
    assert "linear" in metrics.tracking_failure(0.2, 0.0)
    assert metrics.tracking_failure(float("nan"), 0.0) is not None  # not a number: not held


@pytest.fixture(scope="module")
def sweep_rows():
    spec = SweepSpec.loads(
        "[sweep]\nduration = 5.0\nlog_every = 10\n"
        '[axes]\ncontroller = ["tde", "ctc_pd"]\nnominal = ["uniform:0.8", "constant:0.8"]\n'
    )
    rows = [r for c in spec.chunks() for r in run_chunk(spec.settings, c)]
    return frame(rows)


def test_sweep_rows_hold_the_values_used(sweep_rows):
    t = sweep_rows
    tde, ctc = t[t.controller == "tde"], t[t.controller == "ctc_pd"]
    assert (tde.kp == 18).all() and (tde.kd == 12).all()  # Table II
    assert (ctc.kp == 20).all() and (ctc.kd == 30).all()
    assert str(t["delay_steps"].dtype) == "Int64"
    assert (tde.delay_steps == 1).all() and ctc.delay_steps.isna().all()
    done = t[~t.diverged]
    assert len(done) == len(t) and done["divergence_reason"].isna().all()  # null, not ""
    assert not any(isinstance(v, (list, tuple, np.ndarray)) for v in t.iloc[0].to_numpy())
    assert set(RMS_COLUMNS) <= set(t.columns)
    assert list(t.columns[: len(COLUMNS)]) == [c for c in COLUMNS if c in t.columns]


def test_a_run_that_lost_the_task_is_flagged(sweep_rows):
    """TDE with a constant M̄ on the paper-scale vehicle over 5 s: bounded (not diverged),
    but 0.31 rad of angular residual and 2·10⁸ of control energy: it has lost the task."""
    t = sweep_rows
    const = t[(t.controller == "tde") & (t.nominal == "constant:0.8")].iloc[0]
    good = t[(t.controller == "tde") & (t.nominal == "uniform:0.8")].iloc[0]
    assert not const.diverged and const.tracking_failed, const.angular_residual_bound_rad
    assert "angular residual" in const.tracking_failure
    assert not good.tracking_failed and pd.isna(good.tracking_failure)


def test_parquet_keeps_nulls_and_units(sweep_rows, tmp_path):
    from biofish_pin.study.sweep import UNITS_KEY, _write_atomic

    path = tmp_path / "c.parquet"
    _write_atomic(sweep_rows, path, "d" * 64)
    table = pq.read_table(path)
    assert table.column("delay_steps").null_count == 2  # the CTC-PD rows
    assert table.column("divergence_time_s").null_count == len(sweep_rows)
    assert table.column("divergence_reason").null_count == len(sweep_rows)
    u = json.loads(table.schema.metadata[UNITS_KEY])
    assert u["linear_residual_bound_m"] == "m" and u["rms_error_roll"] == "rad"
    assert u["rms_error_x"] == "m" and u["peak_joint_torque"] == "N·m"
    assert set(u) == set(sweep_rows.columns)


def test_every_sweep_column_is_documented(sweep_rows):
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "sweep_columns.md").read_text()
    table = "\n".join(
        ["| column | unit | meaning |", "|---|---|---|"]
        + [f"| `{c}` | {u} | {d} |" for c, (u, d) in COLUMNS.items()]
    )
    assert table in doc, "docs/sweep_columns.md is stale: regenerate it from COLUMNS"
    assert set(sweep_rows.columns) <= set(COLUMNS)
