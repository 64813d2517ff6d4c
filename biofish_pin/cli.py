"""Command-line interface: ``biofish reproduce | bench | view``.

A thin layer over the Python API; bad arguments give a one-line error and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from .exceptions import BiofishError


def _positive(x: str) -> float:
    try:
        v = float(x)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {x!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {x!r}")
    return v


def _port(x: str) -> int:
    try:
        v = int(x)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port number, got {x!r}") from None
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port in 1..65535, got {x!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="biofish", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("reproduce", help="reproduce the paper's Table III and Figs 2-6")
    r.add_argument("--out", default="results", help="output directory (default: results/)")
    r.add_argument("--duration", type=_positive, default=60.0, help="simulated time [s]")
    r.add_argument("--controller", choices=("tde", "ctc-pd", "both"), default="both")
    r.add_argument("--tail", choices=("beating", "locked"), default="beating")
    r.add_argument("--nominal-scale", type=_positive, default=0.8)
    r.add_argument("--root", choices=("euler", "freeflyer"), default="euler")
    r.add_argument("--vehicle", choices=("paper-scale", "fish"), default="paper-scale")
    r.add_argument(
        "--compare",
        choices=("fish", "paper-scale", "none"),
        default="fish",
        help="second vehicle reported as extra Table III columns (default: fish)",
    )
    r.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    r.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")

    b = sub.add_parser("bench", help="closed-loop steps per second")
    b.add_argument("--duration", type=_positive, default=3.0)
    b.add_argument("--no-lemma1", action="store_true", help="do not log the Lemma-1 margin")
    b.add_argument("--json", action="store_true")

    v = sub.add_parser(
        "view", help="meshcat visualisation (served headless) or offline HTML replay"
    )
    v.add_argument("--controller", choices=("tde", "ctc-pd"), default="tde")
    v.add_argument("--duration", type=_positive, default=20.0)
    v.add_argument("--vehicle", choices=("paper-scale", "fish"), default=None)
    v.add_argument("--from", dest="from_npz", default=None, help="replay a saved run (.npz)")
    v.add_argument("--port", type=_port, default=None, help="web port of the viewer")
    v.add_argument("--host", default="127.0.0.1", help="address to serve on")
    v.add_argument("--html", default=None, help="write a self-contained animated replay")
    v.add_argument("--no-serve", action="store_true", help="with --html: write the file and exit")
    v.add_argument("--fps", type=_positive, default=30.0, help="animation frames per second")
    return p


def _reproduce(args) -> int:
    from .reproduce import reproduce
    from .scenario import PaperScenario

    scenario = PaperScenario(
        vehicle=args.vehicle,
        root=args.root,
        tail=args.tail,
        nominal_scale=args.nominal_scale,
        duration=args.duration,
    )
    controllers = (
        ("tde", "ctc_pd") if args.controller == "both" else (args.controller.replace("-", "_"),)
    )
    compare = None if args.compare == "none" else args.compare
    t0 = time.perf_counter()
    res = reproduce(args.out, scenario, controllers, compare, workers=max(1, args.workers))
    print(f"wrote {args.out}/ in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.json:
        payload = {k: v for k, v in res.items() if k != "table_markdown"}
        print(json.dumps(payload, indent=2))
    else:
        print(res["table_markdown"])
    return 0


def _bench(args) -> int:
    from .bench import run_benchmark

    res = run_benchmark(args.duration, log_lemma1=not args.no_lemma1)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")
    return 0


def _view(args) -> int:
    from .viewer import view_command

    return view_command(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``biofish`` console script."""
    args = _parser().parse_args(argv)
    try:
        return {"reproduce": _reproduce, "bench": _bench, "view": _view}[args.command](args)
    except BiofishError as err:
        print(f"biofish {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
