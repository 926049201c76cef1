r"""kernel: how handqp compiles the functions of a control step.

A control step calls a few functions compiled by numba on arrays of a hand's size
(3 x 9, 15 x 15, ...). At that size numba's reference counting costs as much as the
arithmetic: every array argument and every view (``work[:n].reshape(...)``) is
counted up and down with an atomic instruction, and perf attributed 30 % of the
compiled QP step of the TriFingerPro to those two routines (``NRT_incref`` and
``NRT_decref``, grasp steps of ``benchmarks/step_timing.py``). A :func:`kernel` is
compiled without numba's runtime (its ``_nrt`` option), so without reference counts
and without allocation: it takes every array it needs from its caller (a workspace
allocated once) and returns scalars only. An allocation inside a kernel (``np.empty``,
``np.linalg.eigvalsh``, ...) is a compile error, so the rule is checked by numba.

Every compiled function a kernel calls must be a kernel itself: numba compiles a
callee once per signature, with the flags of whichever caller compiles it first, so a
plain ``njit`` callee would count references or not depending on the order of calls.
Kernels are cached (``cache=True``: compiled once per installation, then loaded).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

__all__ = ["kernel"]


def kernel(*args: Any, **options: Any) -> Callable:
    """``numba.njit`` with ``cache=True`` and numba's runtime off (see the module).

    Used as ``@kernel``, ``@kernel(signature)`` or ``@kernel(inline="always")``, like
    ``njit``; other options pass through.
    """
    return njit(*args, cache=True, _nrt=False, **options)
