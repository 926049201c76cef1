"""QPResult: what a backend returns for one QP."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["QPResult"]


@dataclass
class QPResult:
    """The outcome of one solve.

    Attributes:
        found: True if the backend reports an optimal solution and x is finite.
        x: solution [u; s], shape (n,) (NaN when not found).
        n_u: number of torque-offset variables.
        status: backend status string.
        solver: backend name.
        objective: 0.5 x^T P x + q^T x at x.
        max_slack: largest slack variable (0 when no soft row is violated).
        iterations: backend iterations, or -1 when it does not say.
        setup_time: time to pass the data to the backend [s].
        solve_time: time inside the backend's solve [s].
    """

    found: bool
    x: np.ndarray
    n_u: int
    status: str
    solver: str
    objective: float = float("nan")
    max_slack: float = 0.0
    iterations: int = -1
    setup_time: float = 0.0
    solve_time: float = 0.0

    @classmethod
    def _make(
        cls,
        found: bool,
        x: np.ndarray,
        n_u: int,
        status: str,
        solver: str,
        objective: float,
        max_slack: float,
        iterations: int,
        setup_time: float,
        solve_time: float,
    ) -> QPResult:
        """The same result as ``QPResult(...)`` with every field given, built for the
        control loop: a backend returns one per step, and filling the instance
        dictionary at once costs less than the generated ``__init__``."""
        result = object.__new__(cls)
        result.__dict__.update(
            found=found,
            x=x,
            n_u=n_u,
            status=status,
            solver=solver,
            objective=objective,
            max_slack=max_slack,
            iterations=iterations,
            setup_time=setup_time,
            solve_time=solve_time,
        )
        return result

    @property
    def u(self) -> np.ndarray:
        """Torque offset u, shape (n_u,) [N m]."""
        return self.x[: self.n_u]

    @property
    def slack(self) -> np.ndarray:
        """Slack variables s >= 0."""
        return self.x[self.n_u :]
