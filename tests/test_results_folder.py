"""Results folders: all or nothing, each with a manifest naming its command, never written over
a folder of another command (the data loss of `biofish swim --out` on a reproduction)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from biofish_pin import results_folder as rf
from biofish_pin.exceptions import InvalidParameterError

CLI = (sys.executable, "-m", "biofish_pin.cli")


def _folder(tmp_path, command, name="out"):
    out = tmp_path / name
    with rf.staged_folder(out, command, note="x") as d:
        (d / "a.txt").write_text("a")
    return out


def test_a_folder_knows_its_command_and_refuses_another(tmp_path):
    out = _folder(tmp_path, "reproduce")
    manifest = json.loads((out / rf.MANIFEST).read_text())
    assert manifest["command"] == "reproduce" and "a.txt" in manifest["files"]
    assert rf.verify(out) == []
    assert rf.check_output_dir(out, "reproduce") == out  # the same command may replace it
    with pytest.raises(InvalidParameterError, match="results of biofish reproduce"):
        rf.check_output_dir(out, "swim")
    with pytest.raises(InvalidParameterError, match="empty"):
        rf.check_output_dir("", "swim")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    with pytest.raises(InvalidParameterError, match="never overwritten"):
        rf.check_output_dir(tmp_path / "mine", "swim")
    # a manifest written before the field existed is recognised by its keys
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / rf.MANIFEST).write_text(json.dumps({"spec_sha256": "ab"}))
    assert rf.manifest_command(legacy) == "sweep"


def test_a_failure_while_writing_leaves_the_old_folder_intact(tmp_path):
    out = _folder(tmp_path, "swim")
    before = (out / rf.MANIFEST).read_text()
    with pytest.raises(OSError, match="disk full"):
        with rf.staged_folder(out, "swim") as d:
            (d / "b.txt").write_text("half")
            raise OSError("disk full")
    assert (out / rf.MANIFEST).read_text() == before and not (out / "b.txt").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no orphan


def test_json_safe_turns_non_finite_numbers_into_null():
    data = rf.json_safe({"a": float("nan"), "b": [1.0, float("inf")], "c": "x"})
    assert json.dumps(data, allow_nan=False) == '{"a": null, "b": [1.0, null], "c": "x"}'


def test_swim_refuses_a_reproduction_folder_before_simulating(tmp_path):
    out = _folder(tmp_path, "reproduce")
    before = sorted(p.name for p in out.iterdir())
    proc = subprocess.run(
        [*CLI, "swim", "--duration", "2", "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "results of biofish reproduce" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == before  # nothing replaced or added
    proc = subprocess.run([*CLI, "swim", "--out", ""], capture_output=True, text=True)
    assert proc.returncode == 2 and "empty" in proc.stderr


def test_swim_writes_valid_json_and_a_manifest(tmp_path):
    out = tmp_path / "sw"
    short = subprocess.run(
        [*CLI, "swim", "--duration", "0.05", "--out", str(out)], capture_output=True, text=True
    )
    assert short.returncode == 2 and "at least 6 s" in short.stderr  # no metrics to give
    assert not out.exists()
    proc = subprocess.run(
        [*CLI, "swim", "--duration", "6", "--out", str(out), "--json"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode in (0, 1), proc.stderr

    def refuse(token):
        raise AssertionError(f"summary.json holds {token}, which is not JSON")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    assert rf.manifest_command(out) == "swim" and rf.verify(out) == []
    assert summary["files"]
