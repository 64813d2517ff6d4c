"""Shared input checks: one helper per kind, each naming the bad value."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import DimensionError, InvalidParameterError


def real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float array; strings, bytes and non-numeric objects are refused."""
    if isinstance(value, (str, bytes)) or (
        isinstance(value, (list, tuple)) and any(isinstance(v, (str, bytes)) for v in value)
    ):
        raise InvalidParameterError(name, value, "real numbers, not text")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, "real numbers") from None


def _reject_text(name: str, value: Any) -> None:
    if isinstance(value, (str, bytes, bool)):
        raise InvalidParameterError(name, value, "a real number, not text or a bool")


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float after checking it is finite and > 0 (or >= 0).

    Text (``"2"``) and bools are refused: a number given as text is a caller's bug.
    """
    _reject_text(name, value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, "a real number") from None
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        raise InvalidParameterError(
            name, value, "a finite number >= 0" if allow_zero else "a finite number > 0"
        )
    return x


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a finite float (text and bools are refused)."""
    _reject_text(name, value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, "a real number") from None
    if not math.isfinite(x):
        raise InvalidParameterError(name, value, "a finite number")
    return x


def as_vector(name: str, value: Any, size: int) -> np.ndarray:
    """Return ``value`` as a finite float array of shape ``(size,)``."""
    x = real_array(name, value)
    if x.shape != (size,):
        raise DimensionError(name, x.shape, (size,))
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError(name, value, "finite entries")
    return x


def check_spd(name: str, M: np.ndarray) -> np.ndarray:
    """Return ``M`` after checking it is symmetric positive definite (a usable inertia)."""
    scale = max(1.0, float(np.abs(M).max())) if M.size else 1.0
    if not np.allclose(M, M.T, rtol=1e-9, atol=1e-12 * scale):
        raise InvalidParameterError(name, M.tolist(), "a symmetric matrix")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        raise InvalidParameterError(
            name, M.tolist(), f"a positive definite matrix (smallest eigenvalue {eig.min():.3g})"
        ) from None
    return M


def as_gain(name: str, value: Any, size: int) -> np.ndarray:
    """Return a gain given as a scalar or a per-coordinate vector as shape ``(size,)``.

    Gains must be finite and non-negative real numbers (strings are refused).
    """
    x = real_array(name, value)
    if x.ndim == 0:
        x = np.full(size, float(x))
    if x.shape != (size,):
        raise DimensionError(name, x.shape, (size,))
    if not np.all(np.isfinite(x)) or np.any(x < 0.0):
        raise InvalidParameterError(name, value, "finite non-negative gains")
    return x


def as_matrix(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    """Return ``value`` as a finite float array of the given 2-D shape."""
    x = real_array(name, value)
    if x.shape != shape:
        raise DimensionError(name, x.shape, shape)
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError(name, value, "finite entries")
    return x


def coordinate_indices(name: str, value: Any, n: int) -> np.ndarray:
    """``value`` as sorted distinct coordinate indices in ``0..n-1`` (a non-empty 1-D integer
    array), or a typed error naming it."""
    sel = np.asarray(value)
    if (
        sel.ndim != 1
        or sel.size == 0
        or sel.dtype.kind not in "iu"
        or len(set(sel.tolist())) != sel.size
        or not np.all((sel >= 0) & (sel < n))
    ):
        raise InvalidParameterError(name, value, f"distinct coordinate indices in 0..{n - 1}")
    return np.sort(sel)
