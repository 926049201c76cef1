"""DaqpBackend: the dual active-set solver DAQP through its native Python API."""

from __future__ import annotations

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["DaqpBackend"]

_INF = 1e30  # DAQP treats |bound| >= 1e30 as infinite


class DaqpBackend(QPBackend):
    """DAQP, dense, exact active set (no warm start needed at this size).

    Bounds go in DAQP's simple-bound slots (the first n entries of the bound vectors),
    rows G x <= h after them.
    """

    name = "daqp"

    def __init__(self, **settings: float) -> None:
        import daqp  # noqa: F401 (import error reported by the registry)

        self._daqp = daqp
        self.settings = dict(settings)
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _solve(self, problem: QPProblem) -> RawSolution:
        n, r = problem.n, problem.n_rows
        buffers = self._buffers.get((n, r))
        if buffers is None:
            buffers = (np.empty(n + r), np.empty(n + r))
            self._buffers[(n, r)] = buffers
        upper, lower = buffers
        np.minimum(problem.ub, _INF, out=upper[:n])
        upper[n:] = problem.h
        np.maximum(problem.lb, -_INF, out=lower[:n])
        lower[n:] = -_INF
        G = problem.G if problem.G.flags.c_contiguous else np.ascontiguousarray(problem.G)
        x, _fval, exitflag, info = self._daqp.solve(
            problem.P, problem.q, G, upper, lower, **self.settings
        )
        return RawSolution(
            np.asarray(x),
            solved=exitflag in (1, 2),
            status=f"exitflag {exitflag}",
            iterations=int(info.get("iterations", -1)),
            setup_time=float(info.get("setup_time", 0.0)),
            solve_time=float(info.get("solve_time", 0.0)),
        )
