"""solve_qp: solve a :class:`QPProblem` with a backend given by name or object."""

from __future__ import annotations

from handqp.errors import NoSolutionFound
from handqp.solvers.backend import QPBackend
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_result import QPResult
from handqp.solvers.registry import get_backend

__all__ = ["solve_qp"]


def solve_qp(problem: QPProblem, solver: str | QPBackend = "goldfarb-idnani") -> QPResult:
    """Solve ``problem``; raise :class:`~handqp.errors.NoSolutionFound` (carrying it) if
    the backend finds no solution.

    Args:
        problem: the QP (see :func:`~handqp.solvers.build_qp.build_qp`).
        solver: a backend name (:func:`~handqp.solvers.registry.available_backends`)
            or a backend object (reuse one to keep warm starts).
    """
    backend = get_backend(solver) if isinstance(solver, str) else solver
    result = backend.solve(problem)
    if not result.found:
        raise NoSolutionFound(
            f"{backend.name} found no solution ({result.status})",
            problem=problem,
            status=result.status,
        )
    return result
