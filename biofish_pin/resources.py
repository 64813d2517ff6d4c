"""Resource limits checked before long work starts (so a run fails at once, not after hours)."""

from __future__ import annotations

#: Largest simulation log a run may allocate by default [bytes] (2 GiB).
MAX_LOG_BYTES = 2 * 1024**3

#: Largest TDE delay buffer [bytes] (64 MiB: 10⁶ steps of an 8-DOF model).
MAX_DELAY_BUFFER_BYTES = 64 * 1024**2


#: Most control steps of one run (10⁹: 11.6 days at 1 ms, hours of wall time at the
#: compiled core's speed); a longer run is refused before it starts.
MAX_CONTROL_STEPS = 10**9


def human_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable size (``"4.7 GB"``)."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} TB"
