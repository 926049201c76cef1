r"""Solvers: assemble tasks and constraints into one QP and solve it with a backend.

Over x = [u; s] (torque offset u [N m], slacks s >= 0):

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad G x \le h, \quad lb \le x \le ub.

:func:`build_qp` returns the :class:`QPProblem`; a :class:`QPBackend` (by name through
:func:`get_backend`: handqp's own compiled "goldfarb-idnani" (the default), "daqp",
"proxsuite", "osqp" natively, any other qpsolvers name)
returns a :class:`QPResult`. Build and solve are separate steps.
"""

from handqp.solvers.backend import QPBackend
from handqp.solvers.build_qp import QPWorkspace, build_qp
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_result import QPResult
from handqp.solvers.registry import NATIVE_BACKENDS, available_backends, get_backend
from handqp.solvers.solve_qp import solve_qp

__all__ = [
    "NATIVE_BACKENDS",
    "QPBackend",
    "QPProblem",
    "QPResult",
    "QPWorkspace",
    "available_backends",
    "build_qp",
    "get_backend",
    "solve_qp",
]
