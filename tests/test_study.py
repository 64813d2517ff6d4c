"""Sweeps: the spec parser, chunks equal to single runs, a real LocalCluster, a separately
started scheduler and workers, a killed worker, an interrupted client and --resume."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import biofish_pin as bf
from biofish_pin.exceptions import StudyError
from biofish_pin.study import (
    AXES,
    DEFAULT_BOX,
    EXAMPLE,
    SETTINGS,
    SweepSpec,
    mean_ci,
    run_chunk,
    run_sweep,
    runner,
)
from biofish_pin.study.report import lemma1_table, table3_ci
from biofish_pin.study.sweep import done_chunks

SMALL = """
[sweep]
duration = 1.0
samples = 4
chunk_size = 5
log_every = 5
[axes]
controller = ["tde", "ctc_pd"]
nominal = ["uniform:0.8", "split:rigid=0.8,added_mass=0.7", "diagonal:0.8"]
delay_steps = [1, 2]
"""  # TDE 3 x 2 x 4 = 24 runs, CTC-PD 3 x 4 = 12 (delay_steps does not apply): 36 runs

METRIC_COLUMNS = [c for c in runner.METRICS if c not in ("divergence_reason", "tracking_failure")]


def _spec(text=SMALL, **sweep):
    spec = SweepSpec.loads(text)
    if sweep:
        raw = spec.canonical()
        raw["sweep"].update(sweep)
        raw["sweep"]["box"] = list(raw["sweep"]["box"]) if raw["sweep"]["box"] else None
        if raw["sweep"]["box"] is None:
            del raw["sweep"]["box"]
        spec = SweepSpec.from_dict(raw, text)
    return spec


def _same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    a, b = a.sort_values("run").reset_index(drop=True), b.sort_values("run").reset_index(drop=True)
    assert list(a["run"]) == list(b["run"])
    for c in METRIC_COLUMNS:
        np.testing.assert_array_equal(
            a[c].to_numpy(dtype=float), b[c].to_numpy(dtype=float), err_msg=c
        )


# ---------------------------------------------------------------- the spec


def test_example_spec_parses_and_expands():
    spec = SweepSpec.loads(EXAMPLE)
    runs = spec.runs()
    assert len(runs) == (3 * 2 + 3) * 4  # TDE: nominal x delay; CTC-PD: nominal
    assert [r["run"] for r in runs] == list(range(len(runs)))
    assert all(r["delay_steps"] is None for r in runs if r["controller"] == "ctc_pd")
    assert sum(len(c) for c in spec.chunks()) == len(runs)


def test_small_spec_counts_and_perturbations():
    spec = _spec()
    assert len(spec.runs()) == 36
    dq = spec.perturbations()
    assert dq.shape == (4, 6) and np.all(np.abs(dq) <= np.array(DEFAULT_BOX))
    np.testing.assert_array_equal(dq, _spec().perturbations())  # seeded
    assert not np.array_equal(dq, _spec(seed=1).perturbations())
    assert _spec(seed=1).digest != spec.digest and _spec().digest == spec.digest
    one = SweepSpec.loads("[sweep]\nduration = 1.0\n")
    np.testing.assert_array_equal(one.perturbations(), np.zeros((1, 6)))  # Table I exactly


@pytest.mark.parametrize(
    "text, name",
    [
        ("[sweep]\nduration = -1.0\n", "sweep.duration"),
        ("[sweep]\nduraton = 1.0\n", "sweep.duraton"),
        ("[sweep]\nsamples = 0\n", "sweep.samples"),
        ("[sweep]\nsamples = 2.5\n", "sweep.samples"),
        ("[sweep]\nvehicle = 'whale'\n", "sweep.vehicle"),
        ("[sweep]\nbox = [0.1, 0.1]\n", "sweep.box"),
        ("[sweep]\nbox = [0, 0, 0, 0, 2.0, 0]\n", "sweep.box"),
        ("[sweep]\nduration = 1.0\nlog_every = 100\n", "sweep.log_every"),
        ("[axes]\ngain = [1.0]\n", "axes.gain"),
        ("[axes]\nkp = []\n", "axes.kp"),
        ("[axes]\nkp = 3.0\n", "axes.kp"),
        ("[axes]\nkp = [-1.0]\n", r"axes.kp\[0\]"),
        ("[axes]\ndelay_steps = [1, 1.5]\n", r"axes.delay_steps\[1\]"),
        ("[axes]\ndelay_steps = [0]\n", r"axes.delay_steps\[0\]"),
        ("[axes]\nnominal = ['uniform:0']\n", "nominal"),
        ("[axes]\ncontroller = ['mpc']\n", "controller"),
        ("[axes]\nsaturation = [1]\n", r"axes.saturation\[0\]"),
        ("[axes]\nkd = [12.0, 12.0]\n", "axes.kd"),
        ("[other]\nx = 1\n", "spec"),
    ],
)
def test_bad_specs_are_typed_errors_naming_the_value(text, name):
    with pytest.raises(bf.InvalidParameterError, match=name):
        SweepSpec.loads(text)


def test_unreadable_spec_files(tmp_path):
    with pytest.raises(bf.ModelLoadError):
        SweepSpec.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep\n")
    with pytest.raises(bf.ModelLoadError, match="malformed TOML"):
        SweepSpec.load(bad)


VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.one_of(st.integers(-3, 3), st.floats(-3, 3), st.text(max_size=4)), max_size=3),
)


@given(key=st.sampled_from(sorted(AXES)), value=VALUES)
@settings(max_examples=300, deadline=None)
def test_any_axis_value_is_accepted_or_a_typed_error(key, value):
    raw = {"sweep": {"duration": 1.0}, "axes": {key: value}}
    try:
        spec = SweepSpec.from_dict(raw)
    except bf.InvalidParameterError as err:
        assert f"axes.{key}" in str(err) or "nominal" in str(err) or "controller" in str(err)
        return
    assert len(spec.runs()) >= 1


@given(key=st.sampled_from(sorted(SETTINGS)), value=VALUES)
@settings(max_examples=300, deadline=None)
def test_any_setting_value_is_accepted_or_a_typed_error(key, value):
    raw = {"sweep": {"duration": 1.0, key: value}}
    if key == "duration":
        raw["sweep"]["log_every"] = 1
    try:
        SweepSpec.from_dict(raw)
    except bf.InvalidParameterError as err:
        assert "sweep." in str(err) or "duration" in str(err)


# ---------------------------------------------------------------- a chunk = single runs


def test_chunk_rows_equal_single_runs():
    """Each row of a chunk (compiled batch) has the metrics of the same run done alone."""
    spec = _spec()
    runs = [spec.runs()[i] for i in (0, 5, 11, 30)]  # tde uniform, tde split L=2, diag, ctc
    rows = run_chunk(spec.settings, runs)
    for r, row in zip(runs, rows, strict=True):
        scenario = spec.scenario().replace(nominal=r["nominal"])
        setup = runner._setup(spec.scenario())
        ctrl = runner._controller(spec.scenario(), r, runner.run_seed(0, r))
        sim = setup.simulator(ctrl, log_every=5, backend="compiled", log_lemma1=True)
        q0, v0 = runner.initial_state(setup, r)
        try:
            res, dv = sim.run(q0, v0, 1.0, progress=False), False
        except bf.SimulationDiverged as err:
            res, dv = err.result, True
        expect = runner.row(res, dv, math.nan, "", setup.actuator.limits)
        tde_diag = r["nominal"] == "diagonal:0.8" and r["controller"] == "tde"
        assert row["diverged"] == dv == tde_diag, scenario.nominal
        for c in METRIC_COLUMNS:
            if c != "divergence_time_s":
                np.testing.assert_array_equal(row[c], expect[c], err_msg=c)


def test_python_backend_gives_the_same_rows():
    spec = _spec(backend="python")
    runs = [spec.runs()[i] for i in (0, 30)]
    py = pd.DataFrame(run_chunk(spec.settings, runs))
    cc = pd.DataFrame(run_chunk(dict(spec.settings, backend="compiled"), runs))
    for c in ("linear_residual_bound_m", "angular_residual_bound_rad", "control_energy"):
        np.testing.assert_allclose(py[c], cc[c], rtol=1e-8, err_msg=c)


def test_report_statistics():
    t = pd.DataFrame(
        {
            "controller": ["tde"] * 4,
            "run": range(4),
            "diverged": [False, False, False, True],
            "lemma1_max": [0.5, 0.5, 1.5, 2.0],
            "linear_residual_bound_m": [1.0, 2.0, 3.0, np.nan],
            "angular_residual_bound_rad": [1.0, 1.0, 1.0, np.nan],
            "convergence_time_s": [1.0, 2.0, np.nan, np.nan],
            "control_energy": [1.0, 2.0, 3.0, 4.0],
        }
    )
    lt = lemma1_table(t)
    assert lt.loc["Lemma 1 held", "bounded"] == 2
    assert lt.loc["Lemma 1 violated", "bounded"] == 1
    assert lt.loc["Lemma 1 violated", "diverged"] == 1
    assert lt.loc["Lemma 1 held", "diverged"] == 0
    ci = table3_ci(t).iloc[0]
    m, h, n = mean_ci([1.0, 2.0, 3.0])
    assert (m, n) == (2.0, 3) and math.isclose(h, 4.302652729911275 * 1.0 / math.sqrt(3))
    assert ci["linear_residual_bound_m_mean"] == 2.0 and ci["diverged"] == 1
    assert ci["convergence_time_s_n"] == 2


# ---------------------------------------------------------------- on a real cluster


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    res = run_sweep(_spec(), out, workers=2, progress=False)
    return res


def test_local_cluster_sweep_end_to_end(local_sweep):
    res = local_sweep
    t = pd.read_parquet(res.out / "runs.parquet")
    assert len(t) == res.runs == 36 and sorted(t["run"]) == list(range(36))
    # the rows are those of the same chunks run in this process
    spec = _spec()
    here = pd.DataFrame([row for c in spec.chunks() for row in run_chunk(spec.settings, c)])
    _same_rows(t, here)
    tde_diag = (t["nominal"] == "diagonal:0.8") & (t["controller"] == "tde")
    assert t.loc[tde_diag, "diverged"].all() and not t.loc[~tde_diag, "diverged"].any()
    report = res.out / "report"
    for name in ("lemma1_map.png", "lemma1_table.md", "table3_ci.md", "table3_ci.csv"):
        assert (report / name).stat().st_size > 0, name
    assert list(report.glob("heatmap_*.png"))
    manifest = json.loads((res.out / "manifest.json").read_text())
    assert manifest["spec_sha256"] == spec.digest and manifest["runs"] == 36
    assert (res.out / "spec.toml").read_text() == SMALL


def test_folders_of_other_specs_are_refused(local_sweep):
    with pytest.raises(StudyError, match="another spec"):
        run_sweep(_spec(seed=3), local_sweep.out, workers=1, resume=True, progress=False)
    with pytest.raises(bf.InvalidParameterError, match="--resume"):
        run_sweep(_spec(), local_sweep.out, workers=1, progress=False)
    again = run_sweep(_spec(), local_sweep.out, workers=1, resume=True, progress=False)
    assert again.computed == 0 and again.skipped == again.chunks


def _cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "biofish_pin.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.mark.slow
def test_separately_started_scheduler_and_workers(local_sweep, tmp_path):
    """`dask scheduler` and two `dask worker` processes on loopback; the sweep attaches."""
    dask = str(Path(sys.executable).with_name("dask"))
    sched_file = tmp_path / "scheduler.json"
    procs = [
        subprocess.Popen(
            [
                dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--dashboard-address",
                "127.0.0.1:0",
                "--scheduler-file",
                str(sched_file),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        dask,
                        "worker",
                        "--scheduler-file",
                        str(sched_file),
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--dashboard-address",
                        "127.0.0.1:0",
                    ],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        spec_file = tmp_path / "spec.toml"
        spec_file.write_text(SMALL)
        out = tmp_path / "remote"
        p = _cli(
            "sweep",
            str(spec_file),
            "--out",
            str(out),
            "--scheduler",
            address,
            "--no-progress",
            "--json",
        )
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr
        assert json.loads(stdout)["runs"] == 36
        _same_rows(pd.read_parquet(out / "runs.parquet"), local_sweep.table)
    finally:
        _stop(procs)
    assert all(p.poll() is not None for p in procs)


def _worker_processes(parent: psutil.Process) -> list[psutil.Process]:
    """The Dask worker processes below ``parent`` (spawned, not the resource tracker)."""
    out = []
    for c in parent.children(recursive=True):
        try:
            if "spawn_main" in " ".join(c.cmdline()) and c.status() != psutil.STATUS_ZOMBIE:
                out.append(c)
        except psutil.NoSuchProcess:
            pass
    return out


def test_local_cluster_listens_on_loopback_only_and_is_gone_after():
    from biofish_pin.study.sweep import _Cluster

    me = psutil.Process()
    with _Cluster(None, 2) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        procs = [me, *_worker_processes(me)]
        assert len(procs) == 3
        listening = [
            c.laddr
            for p in procs
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert listening and all(a.ip == "127.0.0.1" for a in listening), listening
    time.sleep(0.5)
    assert not _worker_processes(me)
    assert not [c for c in me.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]


FAULT = """
[sweep]
duration = 3.0
samples = 20
chunk_size = 1
log_every = 10
[axes]
controller = ["tde", "ctc_pd"]
"""  # 40 runs, one per chunk, each long enough (~30 ms) that a signal lands mid-sweep


@pytest.mark.slow
def test_a_killed_worker_loses_no_run(tmp_path):
    """SIGKILL one worker mid-sweep: Dask reruns its task, every run is there exactly once."""
    spec = SweepSpec.loads(FAULT)
    me = psutil.Process()
    killed = []

    def kill_one(done, total):
        if done == 3 and not killed:
            victims = _worker_processes(me)
            assert victims, "no worker process found"
            victims[0].send_signal(signal.SIGKILL)
            killed.append(victims[0].pid)

    res = run_sweep(spec, tmp_path / "k", workers=2, progress=False, on_chunk=kill_one)
    assert killed
    t = res.table
    assert sorted(t["run"]) == list(range(40))  # each exactly once
    assert res.computed == 40
    left = _worker_processes(me)
    assert not left, f"workers outlived the sweep: {[c.cmdline() for c in left]}"


@pytest.mark.slow
def test_interrupted_client_resumes_only_the_missing_chunks(tmp_path):
    """SIGINT the CLI mid-sweep: it exits 130 with its workers gone; --resume counts and runs
    only the chunks without a file."""
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(FAULT)
    out = tmp_path / "r"
    p = _cli("sweep", str(spec_file), "--out", str(out), "--workers", "2", "--no-progress")
    chunks = out / "chunks"
    children: list[psutil.Process] = []
    deadline = time.time() + 120
    while time.time() < deadline:
        if chunks.exists() and len(list(chunks.glob("chunk-*.parquet"))) >= 2:  # 38 to go
            break
        time.sleep(0.02)
    children = psutil.Process(p.pid).children(recursive=True)
    assert children, "the sweep started no worker processes"
    p.send_signal(signal.SIGINT)
    _, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, stderr
    assert "--resume" in stderr
    # the workers exit on their own (a loaded machine may take seconds to reap them)
    _gone, alive = psutil.wait_procs(children, timeout=30)
    alive = [c for c in alive if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    assert not alive, f"processes left behind: {alive}"
    have = len(done_chunks(out, 40))
    assert 2 <= have < 40, have
    r = _cli(
        "sweep",
        str(spec_file),
        "--out",
        str(out),
        "--workers",
        "2",
        "--resume",
        "--no-progress",
        "--json",
    )
    stdout, stderr = r.communicate(timeout=300)
    assert r.returncode == 0, stderr
    assert f"{40 - have} of 40 chunks to run ({have} already written)" in stderr
    summary = json.loads(stdout)
    assert summary["chunks_computed"] == 40 - have and summary["chunks_skipped"] == have
    t = pd.read_parquet(out / "runs.parquet")
    assert sorted(t["run"]) == list(range(40))


def test_cli_example_and_errors(tmp_path):
    from biofish_pin import cli

    assert cli.main(["sweep", "--example"]) == 0
    assert cli.main(["sweep"]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("[axes]\nkp = []\n")
    assert cli.main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert cli.main(["sweep-report", str(tmp_path)]) == 2
