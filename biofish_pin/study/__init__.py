"""Robustness studies: sweeps of closed loops over nominal models, gains, delay, noise,
disturbance and current, on Dask (a LocalCluster on loopback, or a running cluster).

Floors: :mod:`.spec` (what to run) → :mod:`.runner` (one chunk of runs on the compiled
batch, on a worker) → :mod:`.sweep` (scheduling, atomic chunk files, resume) →
:mod:`.report` (Lemma-1 map, tables, heat maps).
"""

from .report import lemma1_table, mean_ci, table3_ci, write_report
from .runner import METRICS, run_chunk
from .spec import AXES, DEFAULT_BOX, EXAMPLE, SETTINGS, SweepSpec
from .sweep import SweepOutcome, done_chunks, gather, run_sweep

__all__ = [
    "AXES",
    "DEFAULT_BOX",
    "EXAMPLE",
    "METRICS",
    "SETTINGS",
    "SweepOutcome",
    "SweepSpec",
    "done_chunks",
    "gather",
    "lemma1_table",
    "mean_ci",
    "run_chunk",
    "run_sweep",
    "table3_ci",
    "write_report",
]
