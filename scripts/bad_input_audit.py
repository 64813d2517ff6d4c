"""Throw bad and extreme inputs at the public API and the CLI; count how each one ends.

``python scripts/bad_input_audit.py`` prints one line per case and the totals:
tried / typed errors (a BiofishError, or the CLI's exit 2 with a one-line message) /
tracebacks (any other exception) / silent accepts (no error although the input is bad).
Every case here is bad input, so "accepted" is always a failure.
"""

from __future__ import annotations

import contextlib
import io
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

import biofish_pin as bf
from biofish_pin import hydro
from biofish_pin.actuator import Actuator
from biofish_pin.cli import main
from biofish_pin.control import ComputedTorquePD, PDController, TDEController
from biofish_pin.plant import Plant
from biofish_pin.reference import PaperReference
from biofish_pin.scenario import PaperScenario, build, run_many
from biofish_pin.simulation import Simulator


def cases():
    p = hydro.load_hydro_params()
    robot = bf.load("euler")
    m = robot.model
    plant = Plant(robot, hydro.default_water(p, disturbance=hydro.PaperDisturbance()))
    nominal = Plant(bf.load("euler", 0.8), hydro.default_water(p.scaled(0.8)))
    ref = PaperReference(m)
    q0 = bf.head_configuration(m, np.array([0.05, 0.4, 0.1, -0.5, -0.1, -0.4]))

    def tde(**kw):
        args = dict(kp=18, kd=12, dt=1e-3, inertia=nominal) | kw
        return TDEController(m, **args)

    def sim(**kw):
        return Simulator(plant, tde(), ref, dt_control=1e-3, **kw)

    for field, values in {
        "duration": ["2", -1, 0, float("nan"), float("inf"), 1e-9, None, [1]],
        "q0": [(0.1,), "abc", (0, 0, 0, 0, math.pi / 2, 0), (np.nan,) * 6],
        "residual_window": [0, -1, "20", float("nan")],
        "tde_kp": ["18", -1, float("inf"), None],
        "ctc_kv": ["30", -2],
        "nominal": ["uniform:0", "uniform:-0.8", 0.8, "uniform:nan", "split:rigid=x", "cubic:1"],
        "dt_control": [0, -1e-3, "1e-3"],
        "plant_substeps": [0, -1, 2.5, "4", 10**6, True],
        "vehicle": ["whale", 3],
        "root": ["planar", None],
        "tail": ["wagging"],
        "integrator": ["euler", ""],
        "current": [(1, 2), "fast", (np.inf, 0, 0)],
        "actuator_limits": ["yes", 2],
        "disturbance_state": ["speed"],
    }.items():
        for v in values:
            yield f"PaperScenario({field}={v!r})", lambda f=field, v=v: PaperScenario(**{f: v})
    for v in [np.zeros(3), np.full(8, np.nan), "zeros", np.zeros((8, 1))]:
        yield (
            f"forward_dynamics(tau={v!r:.30})",
            lambda v=v: plant.forward_dynamics(np.zeros(8), np.zeros(8), v),
        )
    yield (
        "forward_dynamics(t=inf)",
        lambda: plant.forward_dynamics(np.zeros(8), np.zeros(8), np.zeros(8), float("inf")),
    )
    yield (
        "forward_dynamics(q=3 values)",
        lambda: plant.forward_dynamics(np.zeros(3), np.zeros(8), np.zeros(8)),
    )
    for kw in [
        dict(kp="18"),
        dict(kd=-1),
        dict(dt=0),
        dict(dt="1e-3"),
        dict(delay_steps=0),
        dict(delay_steps=1.5),
        dict(delay_steps=10**9),
        dict(delay_steps=True),
        dict(estimator="kalman"),
        dict(noise_v=-0.1),
        dict(noise_q="x"),
        dict(filter_time_constant=0),
        dict(seed=-1),
        dict(seed="s"),
        dict(inertia=np.zeros((8, 8))),
        dict(inertia=-np.eye(8)),
        dict(inertia=np.eye(3)),
        dict(inertia=np.full((8, 8), np.nan)),
        dict(inertia=np.triu(np.ones((8, 8)))),
        dict(kp=np.ones(3)),
    ]:
        yield f"TDEController({kw!r:.40})", lambda kw=kw: tde(**kw)
    yield "TDE dt != simulator dt", lambda: Simulator(plant, tde(dt=2e-3), ref, dt_control=1e-3)
    yield (
        "TDE callable inertia = 0",
        lambda: Simulator(plant, tde(inertia=lambda q: np.zeros((8, 8))), ref, dt_control=1e-3).run(
            q0, np.zeros(8), 0.01
        ),
    )
    for kw in [dict(kp="20", kv=30), dict(kp=20, kv=-1), dict(kp=np.ones(2), kv=30)]:
        yield f"ComputedTorquePD({kw})", lambda kw=kw: ComputedTorquePD(m, nominal=nominal, **kw)
    yield "PDController(kp='1')", lambda: PDController(m, kp="1", kd=1)
    for kw in [
        dict(dt_control=0),
        dict(dt_control=1e-3, dt_plant=3e-4),
        dict(dt_control=1e-3, dt_plant=2e-3),
        dict(dt_control=1e-3, integrator="leapfrog"),
        dict(dt_control=1e-3, saturation=np.ones(3)),
        dict(dt_control=1e-3, saturation="big"),
        dict(dt_control=1e-3, divergence_bound=0),
        dict(dt_control=1e-3, log_every=0),
        dict(dt_control=1e-3, log_every=2.5),
        dict(dt_control=1e-3, actuator=Actuator(3)),
        dict(dt_control=1e-3, actuator=Actuator(8), saturation=1.0),
    ]:
        yield f"Simulator({kw!r:.50})", lambda kw=kw: Simulator(plant, tde(), ref, **kw)
    yield "Simulator(plant='fish')", lambda: Simulator("fish", tde(), ref, dt_control=1e-3)
    for kw in [
        dict(duration=1e-5),
        dict(duration=-1),
        dict(duration=7 * 86400.0),
        dict(duration=3600.0 * 10),
        dict(duration=0.01, t0=float("nan")),
        dict(duration=0.01, t0="0"),
    ]:
        yield f"Simulator.run({kw})", lambda kw=kw: sim().run(q0, np.zeros(8), **kw)
    yield "Simulator.run(q0 wrong size)", lambda: sim().run(q0[:3], np.zeros(8), 0.01)
    yield "Simulator.run(v0 NaN)", lambda: sim().run(q0, np.full(8, np.nan), 0.01)
    for kw in [
        dict(limits=-1.0),
        dict(limits=[1.0, np.nan]),
        dict(limits="big"),
        dict(rate_limit=0.0),
        dict(time_constant=0.0),
        dict(time_constant="fast"),
    ]:
        yield f"Actuator(2, {kw})", lambda kw=kw: Actuator(2, **kw)
    yield "Actuator(nv=0)", lambda: Actuator(0)
    for kw in [
        dict(root="planar"),
        dict(scale=0),
        dict(scale=-1),
        dict(scale="1"),
        dict(length=0),
        dict(length=float("nan")),
        dict(urdf_path="/nonexistent.urdf"),
    ]:
        yield f"load({kw})", lambda kw=kw: bf.load(**kw)
    yield "load_hydro_params(path missing)", lambda: hydro.load_hydro_params(path="/nope.toml")
    yield "load_hydro_params(length=-1)", lambda: hydro.load_hydro_params(length=-1)
    yield "UniformCurrent((1, 2))", lambda: hydro.UniformCurrent((1, 2))
    yield "SinusoidalCurrent(frequency=0)", lambda: hydro.SinusoidalCurrent(frequency=0)
    yield "PaperDisturbance(state='speed')", lambda: hydro.PaperDisturbance(state="speed")
    yield "PaperDisturbance(linear='x')", lambda: hydro.PaperDisturbance(linear="x")
    yield "run_many(workers=0)", lambda: run_many([(PaperScenario(duration=1.0), "tde")], 0)
    yield "controller('lqr')", lambda: build(PaperScenario(duration=1.0)).controller("lqr")
    yield (
        "metrics.summarize(5-sample run)",
        lambda: bf.metrics.summarize(sim().run(q0, np.zeros(8), 0.004)),
    )
    tmp = Path(tempfile.mkdtemp())
    (tmp / "file").write_text("x")
    (tmp / "mine").mkdir()
    (tmp / "mine" / "notes.txt").write_text("x")
    np.savez(tmp / "noq.npz", t=np.arange(3.0))
    np.savez(tmp / "q1d.npz", t=np.arange(3.0), q=np.zeros(3))
    np.savez(tmp / "empty.npz", t=np.zeros(0), q=np.zeros((0, 8)))
    np.savez(tmp / "nan.npz", t=np.arange(3.0), q=np.full((3, 8), np.nan))
    np.savez(tmp / "len.npz", t=np.arange(4.0), q=np.zeros((3, 8)))
    np.savez(tmp / "fish.npz", t=np.arange(3.0), q=np.zeros((3, 8)), vehicle=np.array("fish"))
    (tmp / "text.npz").write_text("hello")
    html = str(tmp / "r.html")
    cli = [
        ["reproduce", "--duration", "-1"],
        ["reproduce", "--duration", "1e-9"],
        ["reproduce", "--duration", "1e7"],
        ["reproduce", "--duration", "nan"],
        ["reproduce", "--controller", "pid"],
        ["reproduce", "--nominal-scale", "inf"],
        ["reproduce", "--nominal-scale", "0"],
        ["reproduce", "--vehicle", "whale"],
        ["reproduce", "--workers", "0"],
        ["reproduce", "--workers", "-2"],
        ["reproduce", "--plant-substeps", "0"],
        ["reproduce", "--log-every", "0"],
        ["reproduce", "--out", str(tmp / "file")],
        ["reproduce", "--out", str(tmp / "mine")],
        ["reproduce", "--out", str(tmp / "missing" / "deep")],
        ["bench", "--duration", "1e-6"],
        ["bench", "--duration", "0"],
        ["view", "--port", "0"],
        ["view", "--port", "-1"],
        ["view", "--port", "99999"],
        ["view", "--fps", "0"],
        ["view", "--no-serve"],
        ["view", "--html", str(tmp / "missing" / "r.html"), "--no-serve"],
    ]
    for name in ("noq", "q1d", "empty", "nan", "len", "text", "missing"):
        cli.append(["view", "--from", str(tmp / f"{name}.npz"), "--html", html, "--no-serve"])
    cli.append(
        [
            "view",
            "--from",
            str(tmp / "fish.npz"),
            "--vehicle",
            "paper-scale",
            "--html",
            html,
            "--no-serve",
        ]
    )
    for argv in cli:
        yield "biofish " + " ".join(argv), lambda argv=argv: _cli(argv)


class _Typed(Exception):
    pass


def _cli(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    text = err.getvalue().strip()
    if code == 2 and text and "Traceback" not in text:
        raise _Typed(text.splitlines()[-1])
    if code == 0:
        return
    raise RuntimeError(f"exit {code}: {text[-200:]}")


def main_audit() -> int:
    counts = {"typed": 0, "traceback": 0, "silent": 0}
    for label, fn in cases():
        try:
            fn()
            outcome, detail = "silent", "accepted"
        except (bf.BiofishError, _Typed) as err:
            outcome, detail = "typed", str(err).splitlines()[0][:110]
        except Exception as err:
            outcome, detail = "traceback", f"{type(err).__name__}: {err}"[:110]
        counts[outcome] += 1
        print(f"{outcome:>9}  {label[:70]:<70}  {detail}")
    tried = sum(counts.values())
    print(
        f"\ntried {tried} / typed errors {counts['typed']} / tracebacks {counts['traceback']}"
        f" / silent accepts {counts['silent']}"
    )
    return 0 if counts["typed"] == tried else 1


if __name__ == "__main__":
    sys.exit(main_audit())
