"""DaqpBackend: the dual active-set solver DAQP through its native Python API."""

from __future__ import annotations

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["DaqpBackend"]


class DaqpBackend(QPBackend):
    """DAQP, dense, exact active set (no warm start needed at this size).

    Bounds go in DAQP's simple-bound slots (the first n entries of the bound vectors),
    rows G x <= h after them. At a singular finger pose the Hessian's smallest
    eigenvalue is the damping (2e-6) and DAQP can wrongly report a soft (always
    feasible) QP infeasible; a failed solve is therefore retried once with proximal
    regularisation (``eps_prox > 0``, still exact), counted in :attr:`retries`.

    Args:
        retry_eps_prox: eps_prox of the retry (0 disables it).
        **settings: DAQP settings (``primal_tol``, ``iter_limit``, ...).
    """

    name = "daqp"

    def __init__(self, retry_eps_prox: float = 1e-6, **settings: float) -> None:
        import daqp

        self._daqp = daqp
        self.retry_eps_prox = float(retry_eps_prox)
        self.settings = dict(settings)
        self.retries = 0
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _solve(self, problem: QPProblem) -> RawSolution:
        n, r = problem.n, problem.n_rows
        buffers = self._buffers.get((n, r))
        if buffers is None:
            buffers = (np.empty(n + r), np.full(n + r, -np.inf))
            self._buffers[(n, r)] = buffers
        upper, lower = buffers  # DAQP accepts infinite bounds
        upper[:n] = problem.ub
        upper[n:] = problem.h
        lower[:n] = problem.lb
        G = problem.G if problem.G.flags.c_contiguous else np.ascontiguousarray(problem.G)
        x, fval, exitflag, info = self._daqp.solve(
            problem.P, problem.q, G, upper, lower, **self.settings
        )
        if exitflag not in (1, 2) and self.retry_eps_prox > 0:
            self.retries += 1
            settings = {**self.settings, "eps_prox": self.retry_eps_prox}
            x, fval, exitflag, info = self._daqp.solve(
                problem.P, problem.q, G, upper, lower, **settings
            )
        return RawSolution(
            np.asarray(x),
            solved=exitflag in (1, 2),
            status=f"exitflag {exitflag}",
            iterations=int(info.get("iterations", -1)),
            setup_time=float(info.get("setup_time", 0.0)),
            solve_time=float(info.get("solve_time", 0.0)),
            objective=float(fval),
        )
