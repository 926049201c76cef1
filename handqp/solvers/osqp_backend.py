"""OsqpBackend: OSQP with a persistent solver, update() of the data and warm start."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["OsqpBackend"]


class _OsqpSlot:
    """One OSQP solver for one problem shape, with a full (dense) sparsity pattern."""

    def __init__(self, osqp_module: Any, problem: QPProblem, settings: dict) -> None:
        n, r = problem.n, problem.n_rows
        self.n, self.r = n, r
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # column-major order of the upper triangle
        self.p_rows, self.p_cols = rows[order], cols[order]
        p_indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        self.A = np.zeros((r + n, n))
        self.A[r:] = np.eye(n)
        a_indices = np.tile(np.arange(r + n), n)
        a_indptr = np.arange(n + 1) * (r + n)
        self.lower = np.empty(r + n)
        self.upper = np.empty(r + n)
        self._fill(problem)
        P = sp.csc_matrix((self.Px, self.p_rows, p_indptr), shape=(n, n))
        A = sp.csc_matrix((self.A.ravel(order="F"), a_indices, a_indptr), shape=(r + n, n))
        self.solver = osqp_module.OSQP()
        self.solver.setup(P, problem.q, A, self.lower, self.upper, **settings)

    def _fill(self, problem: QPProblem) -> None:
        r = self.r
        self.Px = problem.P[self.p_rows, self.p_cols]
        self.A[:r] = problem.G
        self.lower[:r] = -np.inf
        self.upper[:r] = problem.h
        self.lower[r:] = problem.lb
        self.upper[r:] = problem.ub

    def update(self, problem: QPProblem) -> None:
        self._fill(problem)
        self.solver.update(
            q=problem.q, l=self.lower, u=self.upper, Px=self.Px, Ax=self.A.ravel(order="F")
        )


class OsqpBackend(QPBackend):
    """OSQP (ADMM), one persistent solver per problem shape, warm-started by OSQP itself.

    Args:
        eps_abs, eps_rel: ADMM tolerances (1e-9 with polishing: tested against DAQP to 1e-6).
        polishing: refine the ADMM solution on its active set.
        max_iter: iteration limit.
    """

    name = "osqp"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        eps_rel: float = 1e-9,
        polishing: bool = True,
        max_iter: int = 10_000,
    ) -> None:
        import osqp

        self._osqp = osqp
        self.settings = {
            "eps_abs": float(eps_abs),
            "eps_rel": float(eps_rel),
            "polishing": bool(polishing),
            "max_iter": int(max_iter),
            "warm_starting": True,
            "verbose": False,
        }
        self._slots: dict[tuple[int, int], _OsqpSlot] = {}

    def _solve(self, problem: QPProblem) -> RawSolution:
        key = (problem.n, problem.n_rows)
        slot = self._slots.get(key)
        if slot is None:
            slot = _OsqpSlot(self._osqp, problem, self.settings)
            self._slots[key] = slot
        else:
            slot.update(problem)
        result = slot.solver.solve(raise_error=False)
        info = result.info
        solved = info.status_val == self._osqp.SolverStatus.OSQP_SOLVED
        return RawSolution(
            np.array(result.x),
            solved=bool(solved),
            status=str(info.status),
            iterations=int(info.iter),
            setup_time=float(info.setup_time),
            solve_time=float(info.solve_time),
        )
