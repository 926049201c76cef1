"""ProxsuiteBackend: ProxQP dense with a persistent QP object, update() and warm start."""

from __future__ import annotations

import numpy as np

from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = ["ProxsuiteBackend"]

_INF = 1e20


class ProxsuiteBackend(QPBackend):
    """ProxQP (proxsuite.proxqp.dense.QP), one persistent object per problem shape.

    Each solve updates the data and warm-starts from the previous result. A warm start
    can carry a bad solution forward (proxsuite 0.8); the result is therefore checked
    (status solved, rows and bounds within ``check_tolerance``) and, when the check
    fails, the QP is re-initialised and solved cold.

    Args:
        eps_abs: absolute tolerance (1e-9: the all-backends agreement test needs 1e-6).
        eps_rel: relative tolerance.
        max_iter: iteration limit.
        check_tolerance: accepted row/bound violation of a warm-started result.
    """

    name = "proxsuite"

    def __init__(
        self,
        eps_abs: float = 1e-9,
        eps_rel: float = 0.0,
        max_iter: int = 10_000,
        check_tolerance: float = 1e-7,
    ) -> None:
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.eps_abs = float(eps_abs)
        self.eps_rel = float(eps_rel)
        self.max_iter = int(max_iter)
        self.check_tolerance = float(check_tolerance)
        self._qps: dict[tuple[int, int], object] = {}
        self.cold_restarts = 0

    def _new_qp(self, problem: QPProblem, args: tuple) -> object:
        qp = self._proxqp.dense.QP(problem.n, 0, problem.n_rows, True)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.eps_rel = self.eps_rel
        qp.settings.max_iter = self.max_iter
        qp.settings.verbose = False
        qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(*args)
        return qp

    def _check(self, qp: object, problem: QPProblem) -> bool:
        solved = qp.results.info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        x = qp.results.x
        return bool(
            solved and np.all(np.isfinite(x)) and problem.max_violation(x) <= self.check_tolerance
        )

    def _solve(self, problem: QPProblem) -> RawSolution:
        key = (problem.n, problem.n_rows)
        lower = np.full(problem.n_rows, -_INF)
        args = (
            problem.P,
            problem.q,
            None,
            None,
            problem.G,
            lower,
            problem.h,
            np.maximum(problem.lb, -_INF),
            np.minimum(problem.ub, _INF),
        )
        qp = self._qps.get(key)
        if qp is None:
            qp = self._new_qp(problem, args)
            self._qps[key] = qp
        else:
            qp.update(*args)
        qp.solve()
        iterations = int(qp.results.info.iter)
        ok = self._check(qp, problem)
        if not ok:
            # bad warm start: rebuild and solve cold
            self.cold_restarts += 1
            qp = self._new_qp(problem, args)
            self._qps[key] = qp
            qp.solve()
            iterations += int(qp.results.info.iter)
            ok = self._check(qp, problem)
        info = qp.results.info
        return RawSolution(
            np.array(qp.results.x),
            solved=ok,
            status=str(info.status).split(".")[-1],
            iterations=iterations,
            setup_time=float(info.setup_time) * 1e-6,
            solve_time=float(info.solve_time) * 1e-6,
        )
