"""biofish: reproduce the TDE paper, benchmark the closed loop, and view runs in meshcat.

A thin layer over the Python API. Bad arguments give a one-line error and exit
code 2; every input is checked before anything is simulated.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from ._version import __version__
from .exceptions import BiofishError

#: Fewest control steps a benchmark may time.
MIN_BENCH_STEPS = 1000


def _positive(x: str) -> float:
    try:
        v = float(x)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {x!r}") from None
    if not v > 0 or not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {x!r}")
    return v


def _integer(lo: int, hi: int | None, what: str):
    """An argparse type: an integer in ``lo..hi`` (``hi=None``: no upper bound)."""

    def parse(x: str) -> int:
        try:
            v = int(x)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {x!r}") from None
        if v < lo or (hi is not None and v > hi):
            span = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"expected {what} {span}, got {x!r}")
        return v

    return parse


_positive_int = _integer(1, None, "an integer")
_port = _integer(1, 65535, "a TCP port")


class _Formatter(argparse.HelpFormatter):
    """Shows each option's default (when it has a meaningful one and the help does not say it),
    and keeps the line breaks of an epilog (the registered laws and their parameters)."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "\n".join(indent + line for line in text.splitlines())

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "default" not in text
            and default not in (None, False, argparse.SUPPRESS)
            and action.option_strings
        ):
            text += " (default: %(default)s)"
        return text


def _controller_list(text: str) -> tuple[str, ...]:
    """``NAME[,NAME...]`` of registered controllers, or ``both`` (the paper's two)."""
    from .control import registry as controllers
    from .tasks.paper.scenario import PAPER_CONTROLLERS

    if text == "both":
        return PAPER_CONTROLLERS
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected controller names, got {text!r}")
    try:
        return tuple(dict.fromkeys(controllers.get(n).name for n in names))
    except BiofishError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _controller_one(text: str) -> str:
    names = _controller_list(text)
    if len(names) != 1:
        raise argparse.ArgumentTypeError(f"expected one controller name, got {text!r}")
    return names[0]


def _shared(*names: str) -> tuple[Any, ...]:
    """What the commands' arguments read from the registries and the paper scenario (loaded
    only for the command being parsed)."""
    from .control import registry as controllers
    from .guidance import registry as paths
    from .tasks.paper.scenario import TAILS, PaperScenario

    values = {
        "controllers": controllers,
        "paths": paths,
        "TAILS": TAILS,
        "laws": ", ".join(controllers.registry.cli_names()),
        "d": PaperScenario(),
    }
    return tuple(values[n] for n in names)


def _add_reproduce(sub: Any) -> None:
    """The ``reproduce`` command's arguments."""
    laws, d, controllers, TAILS = _shared("laws", "d", "controllers", "TAILS")
    r = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Table III and Figs 2-6",
        description="Run the paper scenario and write Table III, Figs 2-6, the runs (.npz), "
        "summary.json and manifest.json into a results folder, all or nothing.",
        epilog="registered controllers (name (label): what; parameters [unit]):\n"
        + controllers.registry.describe(),
        formatter_class=_Formatter,
    )
    r.add_argument("--out", default="results", help="results folder (replaced as a whole)")
    r.add_argument("--duration", type=_positive, default=d.duration, help="simulated time [s]")
    r.add_argument(
        "--controller",
        type=_controller_list,
        default="both",
        metavar="NAME[,NAME...]",
        help=f"registered controllers to run, each its own Table III column ({laws}); "
        "both: tde,ctc-pd",
    )
    r.add_argument("--tail", choices=TAILS, default=d.tail, help="tail joints: beat or hold at 0")
    nom = r.add_mutually_exclusive_group()
    nom.add_argument(
        "--nominal-scale",
        type=_positive,
        default=None,
        help="nominal/true ratio of every mass, inertia and coefficient (uniform:S)",
    )
    nom.add_argument(
        "--nominal",
        default=d.nominal,
        help="nominal-model family: uniform:S, split:rigid=A,added_mass=B,damping=C,"
        "restoring=D, constant:S, diagonal:S, rigid_only:S",
    )
    r.add_argument("--root", choices=("euler", "freeflyer"), default=d.root, help="base joint")
    r.add_argument(
        "--vehicle",
        type=_vehicle,
        default=d.vehicle,
        metavar="paper|fish|NAME|PATH",
        help="a registered vehicle (biofish vehicles; paper-scale (or paper) 1.6 m, fish 0.5 m) "
        "or a .urdf/.sdf description; one without a tail gait needs --tail locked",
    )
    r.add_argument(
        "--compare",
        type=lambda x: x if x == "none" else _vehicle(x),
        default="fish",
        metavar="NAME|PATH|none",
        help="second vehicle reported as extra Table III columns",
    )
    r.add_argument(
        "--plant-substeps",
        type=_positive_int,
        default=d.plant_substeps,
        help="plant integration steps per 1 ms control period (1: the plant step is the control step)",
    )
    r.add_argument(
        "--no-actuator-limits",
        action="store_true",
        help="do not enforce the URDF effort limits of the tail joints",
    )
    r.add_argument("--workers", type=_positive_int, default=2, help="parallel processes")
    r.add_argument(
        "--log-every",
        type=_positive_int,
        default=1,
        help="keep every N-th control step in the results (for long runs)",
    )
    r.add_argument(
        "--backend",
        choices=("auto", "compiled", "python"),
        default="auto",
        help="closed loop in C++ (compiled), in Python (the reference), or compiled when built",
    )
    r.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    _param_argument(r)
    _sensing_arguments(r)


def _add_compare(sub: Any) -> None:
    """The ``compare`` command's arguments."""
    laws, d, controllers = _shared("laws", "d", "controllers")
    c = sub.add_parser(
        "compare",
        help="every law of the TDE family (and the baselines) on one scenario",
        description="Run each law on the paper's lemniscate of each vehicle and write the "
        "family table (family.md), the figures, the runs (.npz), summary.json and "
        "manifest.json into a results folder, all or nothing.",
        epilog="registered controllers (name (label): what; parameters [unit]):\n"
        + controllers.registry.describe(),
        formatter_class=_Formatter,
    )
    c.add_argument(
        "--controllers",
        default="all",
        metavar="LIST|all",
        help=f"comma list of registered laws ({laws}), or all",
    )
    c.add_argument(
        "--vehicle",
        type=lambda x: x if x in ("paper", "both") else _vehicle(x),
        default="both",
        metavar="paper|fish|both|NAME|PATH",
        help="1.6 m, 0.5 m, both, or one registered vehicle or .urdf/.sdf description",
    )
    c.add_argument("--duration", type=_positive, default=d.duration, help="simulated time [s]")
    c.add_argument("--nominal", default=d.nominal, help="nominal-model family (as reproduce)")
    c.add_argument(
        "--noise",
        type=_noise,
        default=(0.0, 0.0),
        metavar="SIGMA_V[,SIGMA_Q]",
        help="measurement noise std on v [m/s, rad/s] and on q [m, rad] (TDE family)",
    )
    c.add_argument("--out", default="results/compare", help="results folder (replaced whole)")
    c.add_argument("--workers", type=_positive_int, default=2, help="parallel processes")
    c.add_argument(
        "--backend", choices=("auto", "compiled", "python"), default="auto", help="closed loop"
    )
    c.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    _param_argument(c)
    _sensing_arguments(c)


def _add_bench(sub: Any) -> None:
    """The ``bench`` command's arguments."""
    b = sub.add_parser(
        "bench",
        help="closed-loop steps per second",
        description="Time the paper scenario's TDE loop (every force model on) against one "
        "pin.aba call on the same model.",
        formatter_class=_Formatter,
    )
    b.add_argument("--duration", type=_positive, default=3.0, help="simulated time per repeat [s]")
    b.add_argument("--no-lemma1", action="store_true", help="do not log the Lemma-1 margin")
    b.add_argument(
        "--vehicle",
        type=_vehicle,
        default="paper-scale",
        metavar="NAME|PATH",
        help="the vehicle of the timed paper task (a registered name or a description)",
    )
    b.add_argument("--json", action="store_true", help="print the result as JSON")


def _add_view(sub: Any) -> None:
    """The ``view`` command's arguments."""
    (laws,) = _shared("laws")
    v = sub.add_parser(
        "view",
        help="meshcat visualisation (served headless) or offline HTML replay",
        description="Simulate (or load with --from) a run and serve it in meshcat on "
        "loopback, and/or write a self-contained HTML replay.",
        formatter_class=_Formatter,
    )
    v.add_argument(
        "--controller",
        type=_controller_one,
        default="tde",
        metavar="NAME",
        help=f"controller to simulate ({laws})",
    )
    v.add_argument("--duration", type=_positive, default=20.0, help="simulated time [s]")
    v.add_argument(
        "--vehicle",
        type=_vehicle,
        default=None,
        metavar="NAME|PATH",
        help="vehicle: a registered name or a .urdf/.sdf description (default: the replay "
        "file's, else paper-scale)",
    )
    v.add_argument("--from", dest="from_npz", default=None, help="replay a saved run (.npz)")
    v.add_argument(
        "--port", type=_port, default=None, help="web (HTTP) port; default: first free from 7000"
    )
    v.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on; anything but loopback exposes the viewer to the network",
    )
    v.add_argument("--html", default=None, help="write a self-contained animated replay here")
    v.add_argument("--no-serve", action="store_true", help="with --html: write the file and exit")
    v.add_argument("--fps", type=_positive, default=30.0, help="animation frames per second")


def _add_sweep(sub: Any) -> None:
    """The ``sweep`` command's arguments."""
    w = sub.add_parser(
        "sweep",
        help="robustness study on Dask (runs.parquet, Lemma-1 map, Table III with CIs)",
        description="Run the product of a spec's axes times its perturbed initial poses, in "
        "chunks on a Dask cluster (an own LocalCluster on loopback unless --scheduler), "
        "writing each finished chunk as it lands; --resume finishes a cut-short sweep.",
        formatter_class=_Formatter,
    )
    w.add_argument("spec", nargs="?", default=None, help="the sweep spec (TOML)")
    w.add_argument("--out", default=None, help="sweep folder (new, or the one to --resume)")
    w.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:PORT)"
    )
    w.add_argument(
        "--workers", type=_positive_int, default=None, help="LocalCluster workers (default: cores)"
    )
    w.add_argument("--force-workers", action="store_true", help="allow more --workers than cores")
    w.add_argument("--resume", action="store_true", help="run only the chunks not yet written")
    w.add_argument("--example", action="store_true", help="print a documented example spec")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument("--json", action="store_true", help="print the outcome as JSON")


def _add_swim(sub: Any) -> None:
    """The ``swim`` command's arguments."""
    laws, paths = _shared("laws", "paths")
    sw = sub.add_parser(
        "swim",
        help="free swimming: the tail drives the vehicle along a path (base unactuated)",
        description="A CPG makes the tail-joint references, TDE (or PD) at the joints tracks "
        "them while the free base recoils, and line-of-sight guidance steers through the "
        "tail bias and the speed through the tail-beat frequency.  Writes the figures, "
        "swim.npz (biofish view --from) and summary.json to --out.",
        formatter_class=_Formatter,
    )
    sw.add_argument(
        "--path",
        choices=paths.names(),
        default="line",
        help="registered reference path to follow; the defaults are swimmable: the circle's "
        "radius is 4 body lengths and the lemniscate keeps the paper's shape, scaled so that "
        "its tightest turn is twice the vehicle's (2 x 2.1 body lengths)",
    )
    sw.add_argument(
        "--controller",
        type=_controller_one,
        default="tde",
        metavar="NAME",
        help=f"joint-level law at the tail joints ({laws}; the base is unactuated)",
    )
    sw.add_argument(
        "--vehicle",
        type=_vehicle,
        default="fish",
        metavar="NAME|PATH",
        help="a fish-like vehicle (tail joints, a [fin] and a [gait]): a registered name "
        "(fish 0.5 m, paper-scale 1.6 m, fish3) or a .urdf/.sdf description",
    )
    sw.add_argument(
        "--duration",
        type=_positive,
        default=None,
        help="simulated time [s] (default: about one lap, "
        + ", ".join(f"{paths.default_duration(n):g} {n}" for n in paths.names())
        + ")",
    )
    sw.add_argument("--out", default="swim", help="output folder")
    sw.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    _sensing_arguments(sw)


def _add_sweep_report(sub: Any) -> None:
    """The ``sweep-report`` command's arguments."""
    sr = sub.add_parser(
        "sweep-report",
        help="figures and tables of a finished sweep",
        description="Write DIR/report/: the Lemma-1 map, the Lemma-1 × bounded table, heat "
        "maps over pairs of axes and Table III with 95 % confidence intervals.",
        formatter_class=_Formatter,
    )
    sr.add_argument("dir", help="the sweep folder")


def _add_vehicles(sub: Any) -> None:
    """The ``vehicles`` command's arguments."""
    vh = sub.add_parser(
        "vehicles",
        help="the registered vehicles",
        description="List every registered vehicle (built-ins and plug-ins of the entry-point "
        "group biofish_pin.vehicles) with its mass, length, degrees of freedom, actuators and "
        "source.",
        formatter_class=_Formatter,
    )
    vh.add_argument("--json", action="store_true", help="print the list as JSON")


def _add_autopilot(sub: Any) -> None:
    """The ``autopilot`` command's arguments."""
    from .tasks.autopilot import AUTOPILOT_LAWS, AutopilotScenario
    from .vehicles import VARIANTS

    d = AutopilotScenario()
    ap = sub.add_parser(
        "autopilot",
        help="a torpedo AUV's depth, heading and speed autopilot (TDE on surge, pitch, yaw)",
        description="The paper's time-delay law on the three directions a rudder, stern planes "
        "and a propeller serve, behind line-of-sight course and depth guidance, with the "
        "nominal model at --nominal-scale of the true one; every law of --law, side by side.",
        formatter_class=_Formatter,
    )
    ap.add_argument("--vehicle", default=d.vehicle, help="a vehicle with fins and a propeller")
    ap.add_argument("--variant", default=d.variant, choices=VARIANTS, help="modelling variant")
    laws = "; ".join(f"{k}: {v}" for k, v in AUTOPILOT_LAWS.items())
    ap.add_argument("--law", nargs="+", default=list(AUTOPILOT_LAWS), choices=list(AUTOPILOT_LAWS),
                    help=f"the laws to run ({laws})")  # fmt: skip
    ap.add_argument("--nominal-scale", type=float, default=d.nominal_scale,
                    help="the nominal model's share of the true parameters")  # fmt: skip
    ap.add_argument("--speed", type=float, default=d.speed, help="surge speed [m/s]")
    ap.add_argument("--depth", type=float, default=d.depth, help="depth to hold, world z [m]")
    ap.add_argument("--offset", type=float, default=d.offset,
                    help="the line to follow, this far to the left of the start [m]")  # fmt: skip
    ap.add_argument("--duration", type=float, default=d.duration, help="run length [s]")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON")


#: The commands: one line of help each (``biofish --help``) and the function adding the
#: command's own arguments, called only for the command being parsed: the registries (and
#: their plug-ins) are read for that command alone, never for ``--version`` or another
#: command's ``--help``.
_COMMANDS: dict[str, tuple[str, Any]] = {
    "reproduce": (
        "reproduce the paper's Table III and Figs 2-6",
        _add_reproduce,
    ),
    "compare": (
        "every law of the TDE family (and the baselines) on one scenario",
        _add_compare,
    ),
    "bench": (
        "closed-loop steps per second",
        _add_bench,
    ),
    "view": (
        "meshcat visualisation (served headless) or offline HTML replay",
        _add_view,
    ),
    "sweep": (
        "robustness study on Dask (runs.parquet, Lemma-1 map, Table III with CIs)",
        _add_sweep,
    ),
    "swim": (
        "free swimming: the tail drives the vehicle along a path (base unactuated)",
        _add_swim,
    ),
    "sweep-report": (
        "figures and tables of a finished sweep",
        _add_sweep_report,
    ),
    "vehicles": (
        "the registered vehicles",
        _add_vehicles,
    ),
    "autopilot": (
        "a torpedo AUV's depth, heading and speed autopilot (TDE on surge, pitch, yaw)",
        _add_autopilot,
    ),
}


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; the arguments of ``command`` alone are built (None: the command list)."""
    p = argparse.ArgumentParser(prog="biofish", description=__doc__, formatter_class=_Formatter)
    p.add_argument("--version", action="version", version=f"biofish_pin {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (text, add) in _COMMANDS.items():
        if name == command:
            add(sub)
        else:
            sub.add_parser(name, help=text)
    return p


def _reproduce(args) -> int:
    from .results_folder import check_output_dir
    from .tasks.paper.reproduce import reproduce
    from .tasks.paper.scenario import PaperScenario

    check_output_dir(args.out, "reproduce")
    scenario = PaperScenario(
        vehicle=args.vehicle,
        root=args.root,
        tail=args.tail,
        nominal=args.nominal if args.nominal_scale is None else f"uniform:{args.nominal_scale!r}",
        duration=args.duration,
        plant_substeps=args.plant_substeps,
        actuator_limits=not args.no_actuator_limits,
        sensors=args.sensors,
        estimator=args.estimator,
    )
    controllers = args.controller
    params = _law_params(args, controllers)
    compare = None if args.compare == "none" else args.compare
    t0 = time.perf_counter()
    res = reproduce(
        args.out,
        scenario,
        controllers,
        compare,
        workers=args.workers,
        log_every=args.log_every,
        backend=args.backend,
        params=params,
    )
    print(f"wrote {args.out}/ in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.json:
        payload = {k: v for k, v in res.items() if k != "table_markdown"}
        print(json.dumps(payload, indent=2))
    else:
        print(res["table_markdown"])
    return 0


def _param_argument(p: argparse.ArgumentParser) -> None:
    """``--param LAW.NAME=VALUE`` (repeatable): a law's registered parameter."""
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="LAW.NAME=VALUE",
        help="set a law's parameter (repeatable; the laws' parameters are listed above), e.g. "
        "--param tde_smc.switching_gain=0.5; checked by its declaration, recorded in the results",
    )


def _law_params(args: Any, laws: Any) -> dict:
    from .control import registry

    return registry.params_from_text(args.param, laws)


def _sensing_arguments(p: argparse.ArgumentParser) -> None:
    """``--sensors`` and ``--estimator`` (what the controller reads)."""
    from .sensing import estimation, sensors

    p.add_argument(
        "--sensors",
        default="ideal",
        metavar="SUITE|FILE.toml",
        help=f"what the controller reads: {', '.join(sensors.suites())} or a suite file "
        "(ideal: the exact state)",
    )
    p.add_argument(
        "--estimator",
        choices=estimation.names(),
        default=None,
        help="the estimator behind the sensors (default: ekf behind a suite with an IMU)",
    )


def _noise(text: str) -> tuple[float, float]:
    """``SIGMA_V[,SIGMA_Q]``: two finite numbers >= 0."""
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: SIGMA_V[,SIGMA_Q], numbers >= 0") from None
    if not 1 <= len(vals) <= 2 or not all(math.isfinite(x) and x >= 0.0 for x in vals):
        raise argparse.ArgumentTypeError(f"{text!r}: SIGMA_V[,SIGMA_Q], finite numbers >= 0")
    return vals[0], vals[1] if len(vals) == 2 else 0.0


def _compare(args) -> int:
    from .results_folder import check_output_dir
    from .tasks.paper.compare import compare, resolve_controllers

    params = _law_params(args, resolve_controllers(args.controllers))
    check_output_dir(args.out, "compare")
    t0 = time.perf_counter()
    res = compare(
        args.out,
        args.controllers,
        args.vehicle,
        duration=args.duration,
        nominal=args.nominal,
        noise=args.noise,
        workers=args.workers,
        backend=args.backend,
        sensors=args.sensors,
        estimator=args.estimator,
        params=params,
    )
    print(f"wrote {args.out}/ in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.json:
        print(json.dumps({k: v for k, v in res.items() if k != "table_markdown"}, indent=2))
    else:
        print(res["table_markdown"])
    return 0


def _bench(args) -> int:
    from .bench import run_benchmark
    from .exceptions import InvalidParameterError
    from .tasks.paper.scenario import PaperScenario

    steps = args.duration / PaperScenario().dt_control
    if steps < MIN_BENCH_STEPS:
        raise InvalidParameterError(
            "--duration",
            args.duration,
            f"at least {MIN_BENCH_STEPS} control steps "
            f"({MIN_BENCH_STEPS * PaperScenario().dt_control:g} s) to time a speed",
        )
    res = run_benchmark(args.duration, log_lemma1=not args.no_lemma1, vehicle=args.vehicle)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, val in res.items():
            print(f"{k:>24}: {val:.4g}" if isinstance(val, float) else f"{k:>24}: {val}")
    return 0


def _vehicle(text: str) -> str:
    """argparse type of ``--vehicle``: a registered vehicle or a description's path, or a
    one-vehicle word of ``compare`` (``paper``: paper-scale), so every command reads the same
    words."""
    from .tasks.paper.compare import VEHICLE_CHOICES
    from .tasks.paper.scenario import check_vehicle

    one = VEHICLE_CHOICES.get(text, ())
    if len(one) == 1:
        text = one[0]
    try:
        return check_vehicle(text)
    except BiofishError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _vehicles(args) -> int:
    from .vehicles import catalogue

    rows = catalogue()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        if "error" in r:
            print(f"{r['name']}: broken ({r['error']})")
            continue
        print(
            f"{r['name'].replace('_', '-')}: {r['label']}, {r['mass_kg']:.4g} kg, {r['length_m']:.4g} m, "
            f"{r['base_dof']} + {r['joint_dof']} DOF, actuators: "
            f"{', '.join(r['actuators']) or 'none'}\n    source: {r['source']}"
        )
    return 0


def _view(args) -> int:
    from .viewer import view_command

    return view_command(args)


def _sweep(args) -> int:
    import json

    from ._signals import Stop, cleanup_on_signals
    from .study import EXAMPLE, SweepSpec, run_sweep

    if args.example:
        print(EXAMPLE, end="")
        return 0
    if args.spec is None or args.out is None:
        print("biofish sweep: error: give SPEC.toml and --out DIR (or --example)", file=sys.stderr)
        return 2
    spec = SweepSpec.load(args.spec)

    from .study.spec import describe_estimate

    print(f"biofish sweep: {describe_estimate(spec.estimate())}", file=sys.stderr)

    def started(todo: int, total: int) -> None:
        if args.resume:
            print(
                f"biofish sweep: resuming: {todo} of {total} chunks to run "
                f"({total - todo} already written)",
                file=sys.stderr,
            )

    try:
        with cleanup_on_signals():
            res = run_sweep(
                spec,
                args.out,
                scheduler=args.scheduler,
                workers=args.workers,
                force_workers=args.force_workers,
                resume=args.resume,
                progress=not args.no_progress,
                on_start=started,
            )
    except KeyboardInterrupt:
        print("biofish sweep: interrupted; finish with --resume", file=sys.stderr)
        return 130
    except Stop as stop:
        print(f"biofish sweep: stopped by {stop}; finish with --resume", file=sys.stderr)
        return 128 + stop.signum
    from .control import registry as laws

    t = res.table
    tde = t["controller"].map(laws.in_tde_family).astype(bool)
    summary = {
        "out": str(res.out),
        "runs": res.runs,
        "chunks": res.chunks,
        "chunks_skipped": res.skipped,
        "chunks_computed": res.computed,
        "wall_s": res.wall_s,
        "sample_steps_per_second": res.sample_steps_per_second,
        "diverged": int(t["diverged"].sum()),
        "tracking_failed": int(t["tracking_failed"].sum()),
        "tde_family_runs": int(tde.sum()),
        "lemma1_held": int(((t["lemma1_max"] < 1.0) & tde).sum()),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{res.runs} runs ({res.computed} chunks computed, {res.skipped} already there) in "
            f"{res.wall_s:.1f} s, {summary['sample_steps_per_second']:.3g} sample-steps/s; "
            f"{summary['diverged']} diverged, {summary['tracking_failed']} bounded but "
            f"beyond the tracking envelope; Lemma 1 held along {summary['lemma1_held']} of "
            f"the {summary['tde_family_runs']} TDE-family runs; "
            f"{res.out / 'runs.parquet'}, report in {res.out / 'report'}"
        )
    return 0


def _swim(args) -> int:
    import json

    from .guidance.registry import default_duration
    from .results_folder import check_output_dir
    from .tasks.swim import SwimScenario, run_swim
    from .tasks.swim.report import write_swim

    check_output_dir(args.out, "swim")  # before the simulation, not after it
    s = SwimScenario(
        vehicle=args.vehicle,
        path=args.path,
        controller=args.controller,
        duration=args.duration or default_duration(args.path),
        sensors=args.sensors,
        estimator=args.estimator,
    )
    out = run_swim(s)
    summary = write_swim(out, args.out)
    if args.json:
        print(json.dumps(summary["metrics"] if not out.diverged else summary, indent=2))
    elif out.diverged:
        print(f"biofish swim: diverged: {out.divergence}; partial results in {args.out}")
    else:
        m = out.metrics
        print(
            f"{s.path}, {s.controller.upper()} at the joints: {m['mean_speed_m_s']:.3f} m/s "
            f"({m['mean_speed_body_lengths_s']:.2f} L/s), cross-track rms "
            f"{m['cross_track_rms_m']:.3f} m (max {m['cross_track_max_m']:.3f}), St "
            f"{m['strouhal']:.2f}, {m['completed_laps']} lap(s), peak tail torque "
            f"{m['peak_tail_torque_nm']:.3g} / {m['torque_limit_nm']:.3g} N·m; files in {args.out}"
        )
    return 1 if out.diverged else 0


def _sweep_report(args) -> int:
    import json
    from pathlib import Path

    from .study import write_report
    from .study.report import read_runs
    from .study.sweep import FolderLock

    table = read_runs(args.dir)  # typed errors: missing, corrupt or empty
    with FolderLock(Path(args.dir)):  # not while a sweep writes the folder
        print(json.dumps(write_report(args.dir, table), indent=2))
    return 0


def _autopilot(args) -> int:
    import json

    from .tasks.autopilot import AutopilotScenario, run

    rows = []
    for law in args.law:
        scenario = AutopilotScenario(
            vehicle=args.vehicle, variant=args.variant, law=law, nominal_scale=args.nominal_scale,
            speed=args.speed, depth=args.depth, offset=args.offset, duration=args.duration,
        )  # fmt: skip
        rows.append(run(scenario)[1])
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for m in rows:
        print(
            f"{m['vehicle']} {m['law'].upper()}: cross-track rms {m['cross_track_rms_m']:.3f} m, "
            f"depth rms {m['depth_rms_m']:.3f} m, speed rms {m['speed_rms_m_s']:.3f} m/s "
            f"(second half); a fin or the propeller at a limit {m['saturated_s']:.1f} s; "
            f"Lemma 1 max {m['lemma1_max']:.3f}" + ("; DIVERGED" if m["diverged"] else "")
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``biofish`` console script."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    args = _parser(command if command in _COMMANDS else None).parse_args(argv)
    from .results_folder import set_invocation

    set_invocation(["biofish", *argv])  # every manifest this command writes keeps it
    try:
        commands = {
            "reproduce": _reproduce,
            "compare": _compare,
            "bench": _bench,
            "view": _view,
            "sweep": _sweep,
            "sweep-report": _sweep_report,
            "swim": _swim,
            "vehicles": _vehicles,
            "autopilot": _autopilot,
        }
        return commands[args.command](args)
    except BiofishError as err:
        print(f"biofish {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the file system refused (read-only, full, not a folder, ...)
        where = f" ({err.filename})" if err.filename else ""
        print(f"biofish {args.command}: error: {err.strerror or err}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"biofish {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        set_invocation(None)  # a later run from Python is not this command


if __name__ == "__main__":
    sys.exit(main())
