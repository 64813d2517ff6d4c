"""The command line as a user reads it: help for every option, defaults, --version."""

from __future__ import annotations

import argparse

import pytest

import biofish_pin
from biofish_pin.cli import _parser, main


def _subparsers():
    p = _parser()
    action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


@pytest.mark.parametrize("command", ["reproduce", "bench", "view"])
def test_every_option_has_help_and_shows_its_default(command, capsys):
    sub = _subparsers()[command]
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
