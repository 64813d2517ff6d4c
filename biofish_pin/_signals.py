"""SIGTERM/SIGHUP as an exception, so that long-running commands unwind and clean up.

Used by the commands that own processes (``biofish view``'s meshcat server, ``biofish
sweep``'s Dask cluster): their ``with``/``finally`` blocks then stop what they started on
every exit path, Ctrl-C (KeyboardInterrupt) included.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator


class Stop(Exception):
    """Raised by the handlers of :func:`cleanup_on_signals`; ``signum`` says which signal."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextlib.contextmanager
def cleanup_on_signals(
    signals: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGHUP),
) -> Iterator[None]:
    """Turn ``signals`` into :class:`Stop` inside the block (handlers restored after)."""

    def handler(signum: int, _frame: object) -> None:
        raise Stop(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
