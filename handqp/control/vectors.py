"""Norms and comparisons of the outer loop's small arrays (3-vectors, 3 x 3 stacks).

``np.linalg.norm`` costs several microseconds of Python overhead on a 3-vector, more
than the arithmetic; the outer loop calls it a few times per 1 kHz step. These give
the same floats bit for bit with less overhead.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["moved", "norm"]


def norm(x: np.ndarray) -> float:
    """``np.linalg.norm(x)`` (2-norm, Frobenius for matrices), bit for bit, without its overhead."""
    flat = x.ravel(order="K")
    return math.sqrt(flat.dot(flat))


def moved(a: np.ndarray, b: np.ndarray, distance: float) -> bool:
    """``norm(a - b) > distance`` for ``distance >= 0``, cheaply when ``a`` equals ``b``.

    Equal entries subtract to exact zeros, whose norm is never above ``distance``; the
    goal is the same on almost every step, and comparing lists of floats costs a
    fraction of the array subtraction and norm.
    """
    return a.tolist() != b.tolist() and norm(a - b) > distance
