"""Cheap checks on the small arrays of the control loop, shared by every module."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["all_finite"]


def all_finite(x: np.ndarray) -> bool:
    """True if every entry of ``x`` is finite: ``np.isfinite(x).all()``, cheaply.

    A Python sum of a few values is the cheapest reduction; it is finite exactly when
    every entry is finite, unless huge finite values overflow it, in which case the
    exact elementwise test decides.
    """
    # the array method ravel costs half of the np.ravel function's wrapper
    return math.isfinite(sum(np.asarray(x).ravel().tolist())) or bool(np.isfinite(x).all())
