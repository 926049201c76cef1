"""DaqpBackend: the dual active-set solver DAQP through its native Python API."""

from __future__ import annotations

from typing import Any

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["DaqpBackend"]


class DaqpBackend(QPBackend):
    """DAQP, dense, exact active set, through a persistent ``daqp.Model`` per shape.

    Bounds go in DAQP's simple-bound slots (the first n entries of the bound vectors),
    rows G x <= h after them. The model of a problem shape is set up once and then
    updated with the new data, which warm-starts the active set from the previous
    solve (on seed-like closed-loop problems: ~1.2 iterations instead of ~4.5, and
    about 20 % less time per call; the solution is exact either way); an unchanged
    Hessian is not passed again, so DAQP keeps its factorisation. A warm-started
    solve that fails is repeated cold. At a singular finger pose the Hessian's smallest
    eigenvalue is the damping (2e-6) and DAQP can wrongly report a soft (always
    feasible) QP infeasible; a failed cold solve is therefore retried once with
    proximal regularisation (``eps_prox > 0``, still exact), counted in :attr:`retries`.

    Args:
        retry_eps_prox: eps_prox of the retry (0 disables it).
        warm_start: reuse the model (and its active set) across solves.
        **settings: DAQP settings (``primal_tol``, default here 1e-10; ``iter_limit``, ...).
    """

    name = "daqp"

    def __init__(
        self, retry_eps_prox: float = 1e-6, warm_start: bool = True, **settings: float
    ) -> None:
        import daqp

        self._daqp = daqp
        self.retry_eps_prox = float(retry_eps_prox)
        self.warm_start = bool(warm_start)
        # DAQP leaves an inactive row violated by up to primal_tol (default 1e-6): the
        # torque bounds must hold to 1e-9 so the command never needs the final clip
        self.settings = {"primal_tol": 1e-10, **settings}
        self.retries = 0
        self.cold_restarts = 0
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._models: dict[tuple[int, int], Any] = {}
        self._hessians: dict[tuple[int, int], bytes] = {}  # P of each model, as bytes
        self._status: dict[int, str] = {}  # exitflag -> status string

    def _cold(self, problem: QPProblem, G: np.ndarray, upper: np.ndarray, lower: np.ndarray):
        """A solve from scratch, retried with proximal regularisation if it fails."""
        result = self._daqp.solve(problem.P, problem.q, G, upper, lower, **self.settings)
        if result[2] not in (1, 2) and self.retry_eps_prox > 0:
            self.retries += 1
            settings = {**self.settings, "eps_prox": self.retry_eps_prox}
            result = self._daqp.solve(problem.P, problem.q, G, upper, lower, **settings)
        return result

    def _solve(self, problem: QPProblem) -> RawSolution:
        n, r = problem.q.shape[0], problem.h.shape[0]
        key = (n, r)
        buffers = self._buffers.get(key)
        if buffers is None:
            buffers = (np.empty(n + r), np.full(n + r, -np.inf))
            self._buffers[key] = buffers
        upper, lower = buffers  # DAQP accepts infinite bounds
        upper[:n] = problem.ub
        upper[n:] = problem.h
        lower[:n] = problem.lb
        G = problem.G if problem.G.flags.c_contiguous else np.ascontiguousarray(problem.G)
        result = None
        if self.warm_start:
            model = self._models.get(key)
            if model is None:
                model = self._daqp.Model()
                if self.settings:
                    model.settings = self.settings
                model.setup(problem.P, problem.q, G, upper, lower)
                self._models[key] = model
                self._hessians[key] = problem.P.tobytes()
            else:
                # an unchanged Hessian (the joint metric's is constant) is not passed:
                # DAQP then keeps its factorisation
                hessian = problem.P.tobytes()
                if hessian == self._hessians[key]:
                    model.update(f=problem.q, A=G, bupper=upper, blower=lower)
                else:
                    model.update(H=problem.P, f=problem.q, A=G, bupper=upper, blower=lower)
                    self._hessians[key] = hessian
            result = model.solve()
            if result[2] not in (1, 2):
                self.cold_restarts += 1
                # the next warm start must not carry this failed state forward
                del self._models[key]
                result = None
        if result is None:
            result = self._cold(problem, G, upper, lower)
        x, fval, exitflag, info = result
        status = self._status.get(exitflag)
        if status is None:
            status = self._status.setdefault(exitflag, f"exitflag {exitflag}")
        return RawSolution(
            x if type(x) is np.ndarray else np.asarray(x),
            exitflag in (1, 2),
            status,
            int(info.get("iterations", -1)),
            float(info.get("setup_time", 0.0)),
            float(info.get("solve_time", 0.0)),
            float(fval),
        )
