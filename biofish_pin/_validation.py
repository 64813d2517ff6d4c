"""Shared input checks: one helper per kind, each naming the bad value."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import DimensionError, InvalidParameterError


def check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float after checking it is finite and > 0 (or >= 0)."""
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
    """Return ``value`` as a finite float."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, "a real number") from None
    if not math.isfinite(x):
        raise InvalidParameterError(name, value, "a finite number")
    return x


def as_vector(name: str, value: Any, size: int) -> np.ndarray:
    """Return ``value`` as a finite float array of shape ``(size,)``."""
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, f"an array of {size} real numbers") from None
    if x.shape != (size,):
        raise DimensionError(name, x.shape, (size,))
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError(name, value, "finite entries")
    return x


def as_gain(name: str, value: Any, size: int) -> np.ndarray:
    """Return a gain given as a scalar or a per-coordinate vector as shape ``(size,)``.

    Gains must be finite and non-negative.
    """
    x = np.asarray(value, dtype=float)
    if x.ndim == 0:
        x = np.full(size, float(x))
    if x.shape != (size,):
        raise DimensionError(name, x.shape, (size,))
    if not np.all(np.isfinite(x)) or np.any(x < 0.0):
        raise InvalidParameterError(name, value, "finite non-negative gains")
    return x


def as_matrix(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    """Return ``value`` as a finite float array of the given 2-D shape."""
    x = np.asarray(value, dtype=float)
    if x.shape != shape:
        raise DimensionError(name, x.shape, shape)
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError(name, value, "finite entries")
    return x
