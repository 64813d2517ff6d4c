"""Dask worker preload of a sweep's LocalCluster: the worker ignores SIGINT.

Ctrl-C in a terminal reaches every process of the foreground group, the workers included.
The client owns them and stops them on its way out, so a worker has nothing to do on
SIGINT but print a traceback of its own: it ignores it.
"""

from __future__ import annotations

import signal


def dask_setup(worker: object) -> None:
    """Called by Dask in each worker process before it starts."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
