"""QpsolversBackend: any solver qpsolvers knows, through ``qpsolvers.solve_problem``."""

from __future__ import annotations

from typing import Any

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["QpsolversBackend"]

_BIG = 1e20  # finite stand-in for infinite bounds (some solvers reject inf)

DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 20_000},
    "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0},
}
"""Tolerances for the iterative solvers: at their own defaults they can be off by more
than 0.01 in the solution (docs: Concepts, "Choosing a solver")."""


class QpsolversBackend(QPBackend):
    """A qpsolvers backend by name (e.g. "quadprog"); no persistent state.

    Args:
        solver: the qpsolvers solver name.
        **settings: passed to ``qpsolvers.solve_problem``, over :data:`DEFAULT_SETTINGS`.
    """

    def __init__(self, solver: str, **settings: Any) -> None:
        import qpsolvers

        self._qpsolvers = qpsolvers
        self.name = solver
        self.settings = {**DEFAULT_SETTINGS.get(solver, {}), **settings}

    def _solve(self, problem: QPProblem) -> RawSolution:
        lb = np.maximum(problem.lb, -_BIG)
        ub = np.minimum(problem.ub, _BIG)
        qp = self._qpsolvers.Problem(problem.P, problem.q, problem.G, problem.h, lb=lb, ub=ub)
        solution = self._qpsolvers.solve_problem(qp, solver=self.name, **self.settings)
        found = bool(solution.found) and solution.x is not None
        return RawSolution(
            solution.x if found else None,
            solved=found,
            status="solved" if found else "not found",
        )

    def __repr__(self) -> str:
        return f"QpsolversBackend({self.name!r})"
