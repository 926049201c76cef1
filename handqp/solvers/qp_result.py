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

    @property
    def u(self) -> np.ndarray:
        """Torque offset u, shape (n_u,) [N m]."""
        return self.x[: self.n_u]

    @property
    def slack(self) -> np.ndarray:
        """Slack variables s >= 0."""
        return self.x[self.n_u :]
