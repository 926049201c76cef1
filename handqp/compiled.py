r"""kernel: how handqp compiles the functions of a control step.

A control step calls a few functions compiled by numba on arrays of a hand's size
(3 x 9, 15 x 15, ...). Each formula of a task, a constraint or the contact map is one
:func:`kernel`; the class that owns the formula calls it from Python, and the fused
QP step (:mod:`handqp.solvers.qp_step`) calls the same kernels from compiled code.

At this size the cost of a compiled call is mostly its boundary: passing an array
argument from Python costs about 0.13 us, and inside compiled code every array a callee
receives and every view (a slice, a reshape) is reference counted. So the kernels a
fused step composes are inlined into it (``inline="always"``), take whole arrays with
row and column offsets rather than views, and keep 3-vectors and 3 x 3 matrices in
scalars. Kernels are cached (``cache=True``: compiled once per installation, then
loaded).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

__all__ = ["kernel"]


def kernel(*args: Any, **options: Any) -> Callable:
    """``numba.njit`` with ``cache=True`` (see the module).

    Used as ``@kernel``, ``@kernel(signature)`` or ``@kernel``, like
    ``njit``; other options pass through.
    """
    return njit(*args, cache=True, **options)  # type: ignore[call-overload]
