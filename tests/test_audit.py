"""The bad-input audit (``scripts/bad_input_audit.py``) ends every case in a typed error."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bad_input_audit.py"


def test_every_bad_input_is_a_typed_error():
    proc = subprocess.run(
        [sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=900
    )
    last = proc.stdout.strip().splitlines()[-1]
    m = re.fullmatch(
        r"tried (\d+) / typed errors (\d+) / tracebacks (\d+) / silent accepts (\d+) / hangs (\d+)",
        last,
    )
    assert m, proc.stdout[-2000:] + proc.stderr[-2000:]
    tried, typed, raw, silent, hangs = map(int, m.groups())
    bad = [
        line
        for line in proc.stdout.splitlines()
        if line[:9].strip() in ("traceback", "silent", "hang")
    ]
    assert (raw, silent, hangs) == (0, 0, 0), "\n".join(bad)
    assert tried == typed >= 240 and proc.returncode == 0
