"""Cheap checks on the small arrays of the control loop, shared by every module."""

from __future__ import annotations

import math

import numpy as np

from handqp.errors import InvalidInput

__all__ = ["all_finite", "check_nonnegative", "finite_array"]


def all_finite(x: np.ndarray) -> bool:
    """True if every entry of ``x`` is finite: ``np.isfinite(x).all()``, cheaply.

    A Python sum of a few values is the cheapest reduction; it is finite exactly when
    every entry is finite, unless huge finite values overflow it, in which case the
    exact elementwise test decides.
    """
    # the array method ravel costs half of the np.ravel function's wrapper
    return math.isfinite(sum(np.asarray(x).ravel().tolist())) or bool(np.isfinite(x).all())


def check_nonnegative(name: str, value: object) -> None:
    """Raise :class:`InvalidInput` naming ``name`` unless ``value`` is a finite int or
    float >= 0 (a setting such as a gain, a tolerance or a timeout)."""
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")


def finite_array(x: object, shape: tuple[int, ...], name: str, unit: str = "") -> np.ndarray:
    """``x`` as a finite float64 array of ``shape`` (unchanged when it already is one).

    Raises:
        InvalidInput: naming ``name``, the shape and ``unit``, when ``x`` is not numeric,
            has another shape or holds NaN/inf.
    """
    if type(x) is not np.ndarray or x.dtype != np.float64:
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            x = None
    if x is None or x.shape != shape or not all_finite(x):
        raise InvalidInput(f"{name} must be finite with shape {shape} {unit}".rstrip())
    return x
