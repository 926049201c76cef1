"""Comparisons of the outer loop's small arrays (3-vectors).

:func:`moved` tests whether a goal moved (the norm by :func:`handqp.linalg.norm`,
``np.linalg.norm``'s float bit for bit without its overhead); :func:`distance3` and
:func:`moved_from` are the compiled forms for the compiled laws.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.linalg import norm

__all__ = ["distance3", "moved", "moved_from"]


def moved(a: np.ndarray, b: np.ndarray, distance: float) -> bool:
    """``norm(a - b) > distance`` for 3-vectors and ``distance >= 0``, cheaply when
    ``a`` equals ``b``.

    Equal entries subtract to exact zeros, whose norm is never above ``distance``; the
    goal is the same on almost every step, and comparing lists of floats costs a
    fraction of the array subtraction and norm.
    """
    return a.tolist() != b.tolist() and norm(a - b) > distance


@kernel
def distance3(a: np.ndarray, b: np.ndarray) -> float:
    """||a - b|| of two 3-vectors."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@kernel
def moved_from(goal: np.ndarray, state: np.ndarray, offset: int, distance: float) -> bool:
    """The goal differs from the one stored at ``state[offset:offset + 3]`` by more
    than ``distance``."""
    s = state[offset : offset + 3]
    if goal[0] == s[0] and goal[1] == s[1] and goal[2] == s[2]:
        return False
    return distance3(goal, s) > distance
