"""What a control law is handed and what it must hand back, the same on both backends.

A law's ``step(q, v, ref, t)`` gets read-only views of the loop's state and reference (a law
that writes into them gets NumPy's ``ValueError`` at once, instead of changing the Python
loop's state or a logged reference silently), and must return the generalized force as a
real NumPy array of shape ``(nv,)`` [N, N·m]: :func:`law_output_problem` says what is wrong
with anything else (a list, a scalar, ``None``, complex, boolean or object arrays, a wrong
shape, a non-finite entry), in one wording for both backends.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def read_only(x: np.ndarray) -> np.ndarray:
    """A read-only view of ``x`` (the data is shared, nothing copied)."""
    y = x.view()
    y.flags.writeable = False
    return y


def law_output_problem(tau: Any, nv: int, *, finite: bool = True) -> str | None:
    """None when ``tau`` is a usable generalized force of size ``nv``; else why not
    (``finite=False`` leaves the finite check to a caller that makes it anyway)."""
    expected = f"expected a float NumPy array of shape ({nv},)"
    if not isinstance(tau, np.ndarray):
        return f"controller returned {type(tau).__name__}, {expected}"
    if tau.dtype.kind not in "fiu":
        return f"controller returned a {tau.dtype} array, {expected}"
    if tau.shape != (nv,):
        return f"controller returned shape {tau.shape}, {expected}"
    if finite and not np.all(np.isfinite(tau)):
        return "non-finite tau"
    return None
