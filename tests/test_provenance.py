"""A results folder's manifest is enough to rerun it: the command line, the settings, the
content of every input file, the plug-ins with their versions, the package, commit and lock."""

from __future__ import annotations

import json

from biofish_pin import cli

#: A suite file of the documented form (docs/sensors.md): the tactical suite, a faster DVL.
SUITE = 'name = "mine"\nbase = "tactical"\n[dvl]\nrate = 20.0\n'


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def test_a_reproduction_reruns_from_its_manifest_alone(tmp_path):
    first = tmp_path / "first"
    argv = [
        "reproduce", "--duration", "1.0", "--compare", "none", "--workers", "1",
        "--controller", "tde", "--param", "tde.kp=20", "--out", str(first),
    ]  # fmt: skip
    assert cli.main(argv) == 0
    manifest = json.loads((first / "manifest.json").read_text())
    for key in ("argv", "python", "plugins", "lock_sha256", "biofish_pin", "commit", "scenario",
                "params", "inputs"):  # fmt: skip
        assert key in manifest, key
    assert manifest["params"] == {"tde": {"kp": 20.0}}
    assert manifest["lock_sha256"] and len(manifest["lock_sha256"]) == 64
    # the rerun: the recorded command line alone, into another folder
    again = list(manifest["argv"][1:])
    again[again.index("--out") + 1] = str(tmp_path / "again")
    assert cli.main(again) == 0
    assert _summary(first)["tde"] == _summary(tmp_path / "again")["tde"]  # to the last digit


def test_a_suite_files_content_is_in_the_manifest(tmp_path):
    suite = tmp_path / "my_suite.toml"
    suite.write_text(SUITE)
    out = tmp_path / "r"
    argv = ["compare", "--controllers", "tde", "--vehicle", "paper", "--duration", "0.2",
            "--workers", "1", "--sensors", str(suite), "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    rec = manifest["inputs"][str(suite)]
    assert rec["text"] == SUITE and len(rec["sha256"]) == 64
