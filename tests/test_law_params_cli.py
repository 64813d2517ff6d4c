"""``--param LAW.NAME=VALUE`` on reproduce and compare: checked by the law's declaration,
reaching the law, recorded in the results."""

from __future__ import annotations

import json

import pytest

from biofish_pin import cli
from biofish_pin.control import registry
from biofish_pin.exceptions import InvalidParameterError


def test_settings_are_parsed_and_checked_by_the_declaration():
    got = registry.params_from_text(
        ["tde_smc.switching_gain=0.5", "tde.kp=20", "tde.estimator=position"], ["tde", "tde_smc"]
    )
    assert got == {"tde_smc": {"switching_gain": 0.5}, "tde": {"kp": 20.0, "estimator": "position"}}
    for item, said in [
        ("tde.kp", "LAW.NAME=VALUE"),
        ("kp=3", "LAW.NAME=VALUE"),
        ("ctc_pd.kp=3", "a parameter of a law run"),
        ("tde.gain=3", r"one of \['kp'"),
        ("tde.kp=-1", "> 0"),
        ("tde.kp=fast", "a number"),
        ("nosuchlaw.kp=1", "nosuchlaw"),
    ]:
        with pytest.raises(InvalidParameterError, match=said):
            registry.params_from_text([item], ["tde", "tde_smc"])


def _compare(tmp_path, name, *extra):
    out = tmp_path / name
    code = cli.main([
        "compare", "--controllers", "tde_smc", "--vehicle", "paper", "--duration", "1.0",
        "--workers", "1", "--out", str(out), *extra,
    ])  # fmt: skip
    assert code == 0
    return json.loads((out / "summary.json").read_text())


def test_compare_sets_and_records_a_laws_parameter(tmp_path):
    base = _compare(tmp_path, "a")["controllers"]["tde_smc"]
    law = _compare(tmp_path, "b", "--param", "tde_smc.switching_gain=5.0")["controllers"]["tde_smc"]
    assert base["params"] == {} and law["params"] == {"switching_gain": 5.0}
    assert law["control_energy"] != base["control_energy"]  # the law ran with it


def test_reproduce_sets_and_records_a_laws_parameter(tmp_path, capsys):
    out = tmp_path / "r"
    code = cli.main([
        "reproduce", "--duration", "1.0", "--compare", "none", "--workers", "1",
        "--controller", "tde", "--param", "tde.kp=20", "--out", str(out), "--json",
    ])  # fmt: skip
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["tde"]["params"] == {"kp": 20.0}


def test_a_bad_setting_stops_before_anything_runs(tmp_path, capsys):
    code = cli.main([
        "reproduce", "--duration", "1.0", "--compare", "none", "--param", "tde.kp=-1",
        "--out", str(tmp_path / "x"),
    ])  # fmt: skip
    assert code == 2
    assert "tde.kp=-1.0: expected a finite number > 0 [1/s²]" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_plugin_laws_declared_unit_reaches_the_run_tables_units():
    from biofish_pin.registry import Param
    from biofish_pin.study.runner import units

    def make(setup, *, ki=1.0):
        return registry.build("tde", setup)

    registry.register(
        name="tde_integral", factory=make,
        params=(Param("ki", 1.0, "1/s³", "integral gain", low=0.0),),
    )  # fmt: skip
    try:
        assert units(["ki", "kp", "linear_residual_bound_m"]) == {
            "ki": "1/s³", "kp": "1/s²", "linear_residual_bound_m": "m",
        }  # fmt: skip
    finally:
        registry.unregister("tde_integral")


def test_no_other_law_is_drawn_in_the_paper_laws_styles():
    """Every registered law and a plug-in get a line style of their own, never TDE's blue or
    CTC-PD's red (a plug-in drew in TDE's colour, dash-dotted)."""
    from biofish_pin.tasks.paper.report import style_of

    def make(setup):
        return registry.build("tde", setup)

    for i in range(12):
        registry.register(name=f"plug_{i}", factory=make)
    try:
        names = registry.names()
        styles = {n: style_of(n) for n in names}
        paper = {styles["tde"]["color"], styles["ctc_pd"]["color"]}
        seen = set()
        for n, st in styles.items():
            if n in ("tde", "ctc_pd"):
                continue
            assert st["color"] not in paper and st["color"] not in ("tab:blue", "tab:red"), n
            key = (st["color"], str(st["ls"]))
            assert key not in seen, n  # two laws never share a style
            seen.add(key)
    finally:
        for i in range(12):
            registry.unregister(f"plug_{i}")


def test_compare_says_each_run_as_it_finishes(tmp_path, capsys):
    """compare is not silent while it runs: one line per finished run on stderr."""
    code = cli.main([
        "compare", "--controllers", "tde,ctc_pd", "--vehicle", "paper", "--duration", "0.5",
        "--workers", "2", "--out", str(tmp_path / "c"),
    ])  # fmt: skip
    assert code == 0
    err = capsys.readouterr().err
    assert "paper-scale tde: done (" in err and "paper-scale ctc_pd: done (" in err
    assert "(2/2, " in err
