"""ProxsuiteBackend: ProxQP dense with a persistent QP object, update() and warm start."""

from __future__ import annotations

from typing import Any

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["ProxsuiteBackend"]

_INF = 1e20


class ProxsuiteBackend(QPBackend):
    """ProxQP (proxsuite.proxqp.dense.QP), one persistent object per problem shape.

    With ``warm_start=True`` each solve calls ``update()`` on the persistent object and
    warm-starts from the previous result under a small iteration budget. Warm starts
    can carry a bad solution forward and can stall for 10^5 inner iterations
    (proxsuite 0.8, measured on the test table), so the result is checked (solved,
    rows and bounds within ``check_tolerance``, budget not exhausted) and, when the
    check fails, the QP is re-initialised and solved cold (counted in
    :attr:`cold_restarts`). With ``warm_start=False`` (default, faster on problems that
    change much between steps) every solve is a cold ``init()`` of a fresh object.

    Args:
        eps_abs: absolute tolerance. 1e-9 is needed: the all-backends test (1e-6 on u)
            fails at 1e-8 (errors up to 6e-4 measured).
        eps_rel: relative tolerance.
        max_iter: iteration limit of a cold solve. 10^3 bounds a control step: with
            10^4 single solves took up to 80 ms in benchmarks/step_timing.py; at the
            cap the solve reports failure and the controller falls back. Some problems
            of the test table need up to ~10^5 at eps_abs 1e-9.
        warm_start: warm-start from the previous result.
        warm_max_iter: iteration budget of a warm-started attempt.
        check_tolerance: accepted row/bound violation of a result.
    """

    name = "proxsuite"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        eps_rel: float = 0.0,
        max_iter: int = 1_000,
        warm_start: bool = False,
        warm_max_iter: int = 30,
        check_tolerance: float = 1e-7,
    ) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.eps_abs = float(eps_abs)
        self.eps_rel = float(eps_rel)
        self.max_iter = int(max_iter)
        self.warm_start = bool(warm_start)
        self.warm_max_iter = int(warm_max_iter)
        self.check_tolerance = float(check_tolerance)
        self._qps: dict[tuple[int, int], Any] = {}
        self.cold_restarts = 0

    def _cold(self, problem: QPProblem, args: tuple) -> Any:
        # a fresh object: init() on a used one keeps stale proximal parameters
        qp = self._proxqp.dense.QP(problem.n, 0, problem.n_rows, True)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.eps_rel = self.eps_rel
        qp.settings.verbose = False
        qp.settings.max_iter = self.max_iter
        qp.settings.initial_guess = self._proxqp.InitialGuess.NO_INITIAL_GUESS
        qp.init(*args)
        qp.solve()
        return qp

    def _check(self, qp: Any, problem: QPProblem, budget: int) -> bool:
        info = qp.results.info
        x = qp.results.x
        return bool(
            info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
            and info.iter_ext < budget
            and np.all(np.isfinite(x))
            and problem.max_violation(x) <= self.check_tolerance
        )

    def _solve(self, problem: QPProblem) -> RawSolution:
        key = (problem.n, problem.n_rows)
        args = (
            problem.P,
            problem.q,
            None,
            None,
            problem.G,
            np.full(problem.n_rows, -_INF),
            problem.h,
            np.maximum(problem.lb, -_INF),
            np.minimum(problem.ub, _INF),
        )
        qp = self._qps.get(key)
        iterations = 0
        ok = False
        if qp is not None and self.warm_start:
            qp.settings.max_iter = self.warm_max_iter
            qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.update(*args)
            qp.solve()
            iterations = int(qp.results.info.iter)
            ok = self._check(qp, problem, self.warm_max_iter)
            if not ok:
                self.cold_restarts += 1  # bad warm start
        if qp is None or not ok:
            qp = self._cold(problem, args)
            self._qps[key] = qp
            iterations += int(qp.results.info.iter)
            ok = self._check(qp, problem, self.max_iter)
        info = qp.results.info
        return RawSolution(
            np.array(qp.results.x),
            solved=ok,
            status=str(info.status).split(".")[-1],
            iterations=iterations,
            setup_time=float(info.setup_time) * 1e-6,
            solve_time=float(info.solve_time) * 1e-6,
        )
