"""Closed-loop speed benchmark: ``python benchmarks/bench_closed_loop.py [--json]``.

Same as ``biofish bench``: steps per second of the paper scenario's TDE loop with
every hydrodynamic plug-in on, and the cost of one ``pin.aba`` call on the same
model (so the figure is also reported as a machine-independent ratio).
"""

from __future__ import annotations

import sys

from biofish_pin.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
