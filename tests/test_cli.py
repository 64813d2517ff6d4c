"""The command line as a user reads it: help for every option, defaults, --version."""

from __future__ import annotations

import argparse

import pytest

import biofish_pin
from biofish_pin.cli import _parser, main


def _subparsers(command=None):
    p = _parser(command)
    action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


@pytest.mark.parametrize("command", ["reproduce", "bench", "view"])
def test_every_option_has_help_and_shows_its_default(command, capsys):
    sub = _subparsers(command)[command]
    for action in sub._actions:
        if not action.option_strings or action.dest == "help":
            continue
        assert action.help, f"{command} {action.option_strings} has no help text"
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":math:" not in text and ":class:" not in text
    for action in sub._actions:
        if action.option_strings and action.default not in (None, False, argparse.SUPPRESS):
            if action.dest != "help":
                assert f"{action.default}" in text, (command, action.dest)


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"biofish_pin {biofish_pin.__version__}"


def test_main_help_has_no_markup(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "``" not in text and "reproduce" in text and "--version" in text


PLUGIN_LOOP = """
import time
while True:  # a plug-in that never finishes importing
    time.sleep(1)
"""


def test_a_plugin_that_hangs_at_import_hangs_neither_version_nor_other_commands(tmp_path):
    """Plug-ins load when their group is used: `biofish --version`, `biofish --help` and
    `biofish vehicles --help` never import a controller plug-in."""
    import os
    import subprocess
    import sys

    site = tmp_path / "site"
    info = site / "stuck_plugin-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: stuck-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[biofish_pin.controllers]\nstuck = stuck_plugin:make\n")
    (site / "stuck_plugin.py").write_text(PLUGIN_LOOP)
    env = {**os.environ, "PYTHONPATH": str(site)}
    quick = (["--version"], ["--help"], ["vehicles", "--help"], ["sweep-report", "--help"])
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "biofish_pin.cli", *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        for args in (*quick, ["reproduce", "--help"])
    ]
    try:
        for args, proc in zip(quick, procs, strict=False):
            assert proc.wait(timeout=60) == 0, (args, proc.stderr.read() if proc.stderr else "")
        # the check can fail: reproduce --help reads the controllers, and their plug-in hangs
        with pytest.raises(subprocess.TimeoutExpired):
            procs[-1].wait(timeout=3)
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def test_every_command_reads_the_same_vehicle_words():
    """``paper`` is paper-scale for reproduce and bench as for compare (which also takes
    ``both``); a registered name and a path as before."""
    for command in ("reproduce", "bench"):
        args = _parser(command).parse_args([command, "--vehicle", "paper"])
        assert args.vehicle == "paper-scale"
        args = _parser(command).parse_args([command, "--vehicle", "fish"])
        assert args.vehicle == "fish"
    args = _parser("compare").parse_args(["compare", "--vehicle", "paper"])
    assert args.vehicle == "paper"  # compare's own word: its vehicle set
    with pytest.raises(SystemExit):
        _parser("reproduce").parse_args(["reproduce", "--vehicle", "both"])
