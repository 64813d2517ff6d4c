"""Registries: one declaration per part, names everywhere from them, plug-ins by entry point."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin import nominals
from biofish_pin.control import registry as controllers
from biofish_pin.exceptions import InvalidParameterError, PluginError
from biofish_pin.hydro import registry as force_models
from biofish_pin.registry import Entry, Param, Registry

ROOT = Path(__file__).resolve().parents[1]
CLI = (sys.executable, "-m", "biofish_pin.cli")
REPRO_ARGS = ("--duration", "3", "--compare", "none", "--out")
PIP_INSTALL = (sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation")


def test_builtins_are_registered_once_with_labels_and_params():
    assert controllers.names()[:3] == ("tde", "ctc_pd", "pd")
    assert controllers.label("ctc-pd") == "CTC-PD"
    tde = controllers.get("tde")
    assert tde.cls is bf.TDEController and tde.translator is not None
    assert {p.name for p in tde.params} >= {"kp", "kd", "delay_steps", "noise_q", "seed"}
    assert tde.param("kp").unit == "1/s²"
    assert set(force_models.names()) >= {"buoyancy", "added_mass", "damping", "lighthill"}
    assert nominals.names() == ("uniform", "split", "constant", "diagonal", "rigid_only")
    for reg in (controllers.registry, force_models.registry, nominals.registry):
        for e in reg:
            assert e.doc, e.name


def test_unknown_and_duplicate_names_are_typed_errors():
    with pytest.raises(InvalidParameterError, match="controller='nope'"):
        controllers.get("nope")
    with pytest.raises(InvalidParameterError, match="not registered yet"):
        controllers.register(name="tde", factory=lambda s: None)
    with pytest.raises(InvalidParameterError, match="identifier"):
        Entry("not a name", lambda: None)


def test_params_are_checked_with_their_units():
    p = Param("kp", None, "1/s²", low=0.0, strict=True)
    assert p.check(3) == 3.0
    for bad in (0.0, -1.0, float("nan"), "3", True):
        with pytest.raises(InvalidParameterError, match="kp"):
            p.check(bad)
    with pytest.raises(InvalidParameterError, match="delay_steps"):
        Param("delay_steps", 1, kind="int", low=1).check(1.5)
    setup = bf.build_scenario(bf.PaperScenario(duration=3.0))
    with pytest.raises(InvalidParameterError, match="tde parameter"):
        setup.controller("tde", gain=3.0)


class _ConstantInertiaCTC(bf.control.Controller):
    """A user's law: computed torque with a constant inertia and no bias model."""

    def __init__(self, model, M, kp=20.0, kv=30.0):
        super().__init__(model)
        self.M, self.kp, self.kv = M, kp, kv

    def step(self, q, v, ref, t):
        e, de = self.errors(q, v, ref)
        return self.M @ (ref.a - self.kv * de - self.kp * e)


def test_a_registered_controller_works_by_name_everywhere():
    def make(setup):
        M = setup.nominal.clone().augmented_mass_matrix(setup.q0)
        return _ConstantInertiaCTC(setup.robot.model, M)

    controllers.register(name="mine", factory=lambda setup, **_: make(setup), label="Mine")
    try:
        setup = bf.build_scenario(bf.PaperScenario(duration=3.0))
        sim = setup.simulator("mine")
        assert sim.uses_compiled()  # the plant stays compiled, the law runs in Python
        res = sim.run(setup.q0, setup.v0, 3.0)
        assert res.info["backend"] == "compiled+python-controller"
        from biofish_pin.study.spec import SweepSpec

        spec = SweepSpec.from_dict(
            {"sweep": {"duration": 3.0, "log_every": 10}, "axes": {"controller": ["tde", "mine"]}}
        )
        mine = [r for r in spec.runs() if r["controller"] == "mine"]
        assert mine and all(r["delay_steps"] is None and r["kp"] is None for r in mine)
    finally:
        controllers.unregister("mine")
    assert "mine" not in controllers.names()


def test_a_broken_plugin_is_named_and_never_breaks_the_builtins(monkeypatch):
    class EP:
        def __init__(self, name, value, obj=None, err=None):
            self.name, self.value, self._obj, self._err = name, value, obj, err

        def load(self):
            if self._err:
                raise self._err
            return self._obj

    eps = [
        EP("gone", "missing_pkg:make", err=ModuleNotFoundError("No module named 'missing_pkg'")),
        EP("tde", "evil:make", obj=lambda s: None),  # may not shadow a built-in
    ]
    reg = Registry("controller", "biofish_pin.controllers", base=bf.control.Controller)
    reg.register(name="tde", factory=lambda s: None)
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: eps)
    assert reg.names() == ("tde",)
    with pytest.raises(PluginError, match=r"missing_pkg:make.*ModuleNotFoundError"):
        reg.get("gone")
    assert set(reg.broken()) == {"gone", "tde"}
    assert "built-in" in str(reg.broken()["tde"])


PLUGIN = '''
import numpy as np
from biofish_pin.control import Controller
from biofish_pin.hydro import ForceModel


class ConstantCTC(Controller):
    """Computed torque on a constant inertia, no bias model."""

    def __init__(self, model, M):
        super().__init__(model)
        self.M = M

    def step(self, q, v, ref, t):
        e, de = self.errors(q, v, ref)
        return self.M @ (ref.a - 30.0 * de - 20.0 * e)


def make(setup):
    return ConstantCTC(setup.robot.model, setup.nominal.clone().augmented_mass_matrix(setup.q0))


def make_wrong(setup):
    return "not a controller"


def make_half(family, root, length, params, true_plant, q0):
    """A nominal family: the uniform nominal at half the factor."""
    import biofish_pin as bf

    return bf.nominals.get("uniform").factory(
        bf.NominalFamily("uniform", family.scale / 2), root, length, params, true_plant, q0
    )


class Drag(ForceModel):
    def __init__(self, params=None, c=1.0):
        self.c = c

    def force(self, ctx, t):
        w = np.zeros((ctx.n_links, 6))
        w[0, 0] = -self.c * ctx.vr[0, 0]
        return ctx.generalized(w)

    def scaled(self, s):
        return Drag(c=s * self.c)


def make_square(scenario):
    from biofish_pin.guidance.planar import Circle

    return Circle((0.0, 3.0 * scenario.length), 3.0 * scenario.length)
'''


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """A real throwaway package with entry points, installed with pip into a temporary
    directory (a working one, one that returns the wrong type, one that does not import)."""
    src = tmp_path_factory.mktemp("plugin_src")
    (src / "biofish_plugin_demo").mkdir()
    (src / "biofish_plugin_demo" / "__init__.py").write_text(PLUGIN)
    (src / "pyproject.toml").write_text(
        textwrap.dedent(
            """
            [build-system]
            requires = ["setuptools>=61"]
            build-backend = "setuptools.build_meta"

            [project]
            name = "biofish-plugin-demo"
            version = "0.1"

            [project.entry-points."biofish_pin.controllers"]
            ctc_const = "biofish_plugin_demo:make"
            wrong = "biofish_plugin_demo:make_wrong"
            gone = "biofish_plugin_demo_missing:make"

            [project.entry-points."biofish_pin.nominals"]
            half = "biofish_plugin_demo:make_half"

            [project.entry-points."biofish_pin.force_models"]
            drag = "biofish_plugin_demo:Drag"

            [project.entry-points."biofish_pin.paths"]
            round = "biofish_plugin_demo:make_square"
            """
        )
    )
    target = tmp_path_factory.mktemp("plugin_site")
    subprocess.run(
        [*PIP_INSTALL, "--target", str(target), str(src)],
        check=True,
        capture_output=True,
    )
    return target


def _run(code: str, path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(path))
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )


def test_an_installed_plugin_controller_is_named_by_its_entry_point(plugin_path):
    code = textwrap.dedent(
        """
        import json, biofish_pin as bf
        from biofish_pin.exceptions import PluginError
        out = {"names": list(bf.controllers.names())}
        setup = bf.build_scenario(bf.PaperScenario(duration=3.0))
        res = setup.simulator("ctc_const").run(setup.q0, setup.v0, 1.0)
        out["backend"] = res.info["backend"]
        for name in ("wrong", "gone"):
            try:
                setup.simulator(name)
            except PluginError as err:
                out[name] = str(err)
        r = setup.simulator("tde").run(setup.q0, setup.v0, 0.5)
        out["tde_ok"] = bool(len(r.t))
        half = bf.build_scenario(bf.PaperScenario(duration=3.0, nominal="half:1.6"))
        out["half_margin"] = float(half.simulator("tde").run(half.q0, half.v0, 0.2).lemma1[0])
        params = bf.load_hydro_params(length=1.6)
        out["drag"] = type(bf.force_models.get("drag").factory(params)).__name__
        from biofish_pin.tasks.swim import SwimScenario, build_swim
        out["path"] = type(build_swim(SwimScenario(path="round", duration=3.0)).path).__name__
        print(json.dumps(out))
        """
    )
    proc = _run(code, plugin_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert "ctc_const" in out["names"] and out["names"][:3] == ["tde", "ctc_pd", "pd"]
    assert out["backend"] == "compiled+python-controller"
    assert "biofish_pin.controllers:wrong = biofish_plugin_demo:make_wrong" in out["wrong"]
    assert "returned str, not a Controller" in out["wrong"]
    assert "biofish_plugin_demo_missing" in out["gone"] and "ModuleNotFoundError" in out["gone"]
    assert out["tde_ok"]
    assert abs(out["half_margin"] - 0.2) < 1e-6  # uniform:0.8 through the plug-in family
    assert out["drag"] == "Drag" and out["path"] == "Circle"


def test_reproduce_gives_a_plugin_controller_its_own_table_iii_column(plugin_path, tmp_path):
    out = tmp_path / "res"
    env = dict(os.environ, PYTHONPATH=str(plugin_path))
    proc = subprocess.run(
        [*CLI, "reproduce", "--controller", "tde,ctc_const", *REPRO_ARGS, str(out), "--json"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert set(summary) >= {"tde", "ctc_const"}
    table = (out / "table3.md").read_text()
    assert "Ours ctc_const (paper-scale)" in table and "Ours TDE (paper-scale)" in table
    assert (out / "ctc_const.npz").is_file()
    assert np.load(out / "ctc_const.npz")["q"].shape[1] == 8
    help_text = subprocess.run(
        [*CLI, "reproduce", "--help"],
        env=env,
        capture_output=True,
        text=True,
    ).stdout
    assert "ctc-const" in help_text  # the CLI spelling


# the names of the laws, families and force models live in their registries only
_STRAY = re.compile(r"""\(\s*["'](tde|ctc_pd)["']\s*,\s*["'](ctc_pd|pd|tde)["']\s*\)""")


def test_no_stray_list_of_registered_names():
    offenders = []
    for path in sorted((ROOT / "biofish_pin").rglob("*.py")):
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if _STRAY.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_table_iii_has_a_column_for_every_law_that_ran():
    from biofish_pin.tasks.paper import report

    summaries = {"paper-scale": {"tde": {"diverged": False}, "pd": {"diverged": False}}}
    header, rows = report.table3(summaries, "paper-scale")
    assert header[-2:] == ["Ours TDE (paper-scale)", "Ours PD (paper-scale)"]
    assert all(len(r) == len(header) for r in rows)


def test_a_registered_laws_own_parameter_is_a_sweep_axis_checked_by_its_declaration():
    from biofish_pin.study.runner import _controller
    from biofish_pin.study.spec import SweepSpec

    def make(setup, *, gain=1.0):
        return bf.PDController(setup.robot.model, kp=gain * 100.0, kd=gain * 20.0)

    controllers.register(
        name="scaled_pd",
        factory=make,
        params=(Param("gain", 1.0, "", "factor on the PD gains", low=0.0, strict=True),),
    )
    try:
        raw = {"sweep": {"duration": 3.0}, "axes": {"controller": ["tde", "scaled_pd"]}}
        spec = SweepSpec.from_dict({**raw, "axes": {**raw["axes"], "gain": [0.5, 2.0]}})
        runs = spec.runs()
        gains = sorted((r["controller"], r["gain"]) for r in runs)
        assert gains == [("scaled_pd", 0.5), ("scaled_pd", 2.0), ("tde", None)]
        law = _controller(spec.scenario(), next(r for r in runs if r.get("gain") == 2.0), 0)
        assert np.allclose(law.kp, 200.0)
        with pytest.raises(InvalidParameterError, match="gain"):
            SweepSpec.from_dict({**raw, "axes": {**raw["axes"], "gain": [-1.0]}})
        with pytest.raises(InvalidParameterError, match="a parameter of a swept controller"):
            SweepSpec.from_dict({**raw, "axes": {**raw["axes"], "bogus": [1.0]}})
    finally:
        controllers.unregister("scaled_pd")
