"""QPBackend: the interface every solver backend implements."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod

import numpy as np

from handqp.errors import NoSolutionFound
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_result import QPResult

__all__ = ["QPBackend", "RawSolution"]


class RawSolution:
    """What a backend's ``_solve`` returns: x, a solved flag and diagnostics."""

    __slots__ = ("iterations", "objective", "setup_time", "solve_time", "solved", "status", "x")

    def __init__(
        self,
        x: np.ndarray | None,
        solved: bool,
        status: str,
        iterations: int = -1,
        setup_time: float = 0.0,
        solve_time: float = 0.0,
        objective: float | None = None,
    ) -> None:
        self.objective = objective
        self.x = x
        self.solved = solved
        self.status = status
        self.iterations = iterations
        self.setup_time = setup_time
        self.solve_time = solve_time


class QPBackend(ABC):
    """Solve a :class:`QPProblem`; subclasses implement :meth:`_solve`.

    :meth:`solve` wraps backend exceptions in :class:`~handqp.errors.NoSolutionFound`
    and marks non-finite or missing solutions as not found.
    """

    name: str = "backend"

    @abstractmethod
    def _solve(self, problem: QPProblem) -> RawSolution:
        """Run the backend on ``problem``."""

    def solve(self, problem: QPProblem) -> QPResult:
        """Solve ``problem``; raises :class:`NoSolutionFound` if the backend raises."""
        start = time.perf_counter()
        try:
            raw = self._solve(problem)
        except NoSolutionFound:
            raise
        except Exception as err:
            raise NoSolutionFound(
                f"backend {self.name!r} raised {type(err).__name__}: {err}",
                problem=problem,
                status="error",
            ) from err
        elapsed = time.perf_counter() - start
        x = raw.x
        n = problem.q.shape[0]
        values: list[float] | None = None
        if raw.solved and x is not None:
            if type(x) is not np.ndarray or x.dtype != np.float64:
                x = np.asarray(x, dtype=float)
            # a sum is finite iff every entry is (or it overflows: equally invalid); at
            # this size Python's sum of the list costs less than numpy's reduction
            values = x.tolist() if x.shape == (n,) else None
            if values is not None and not math.isfinite(sum(values)):
                values = None
        if x is None or values is None:
            return QPResult(
                found=False,
                x=np.full(n, np.nan),
                n_u=problem.n_u,
                status=raw.status if raw.solved is False else f"invalid solution ({raw.status})",
                solver=self.name,
                iterations=raw.iterations,
                setup_time=raw.setup_time,
                solve_time=raw.solve_time or elapsed,
            )
        n_u = problem.n_u
        slack = values[n_u:]
        return QPResult._make(
            True,
            x,
            n_u,
            raw.status,
            self.name,
            problem.objective(x) if raw.objective is None else float(raw.objective),
            max(slack) if slack else 0.0,
            raw.iterations,
            raw.setup_time,
            raw.solve_time or elapsed,
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
