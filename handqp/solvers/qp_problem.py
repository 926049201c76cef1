r"""QPProblem: the assembled QP over x = [u; s] (torque offset, then slacks).

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad G x \le h, \quad lb \le x \le ub.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["QPProblem"]


@dataclass
class QPProblem:
    """A dense QP in the qpsolvers convention.

    Attributes:
        P: Hessian, shape (n, n), symmetric positive definite.
        q: linear cost, shape (n,).
        G: inequality rows, shape (r, n).
        h: inequality right-hand side, shape (r,).
        lb: lower variable bounds, shape (n,) (-inf where free).
        ub: upper variable bounds, shape (n,) (+inf where free).
        n_u: number of torque-offset variables (x[:n_u] = u [N m]).
        slack_layout: constraint name -> slice of x holding its slack variables.

    The arrays may be views of a preallocated :class:`~handqp.solvers.build_qp.QPWorkspace`,
    valid until the next :func:`~handqp.solvers.build_qp.build_qp` with that workspace.
    """

    P: np.ndarray
    q: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    n_u: int
    slack_layout: dict[str, slice] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    @property
    def n_rows(self) -> int:
        """Number of inequality rows."""
        return int(self.h.shape[0])

    @property
    def n_slack(self) -> int:
        """Number of slack variables."""
        return self.n - self.n_u

    def objective(self, x: np.ndarray) -> float:
        """0.5 x^T P x + q^T x."""
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def max_violation(self, x: np.ndarray) -> float:
        """Largest violation of the rows and bounds at x (0 when feasible)."""
        worst = 0.0
        if self.n_rows:
            worst = max(worst, float(np.max(self.G @ x - self.h)))
        worst = max(worst, float(np.max(self.lb - x)), float(np.max(x - self.ub)))
        return worst

    def copy(self) -> QPProblem:
        """A copy that owns its arrays (a workspace view is overwritten by the next build)."""
        return QPProblem(
            self.P.copy(),
            self.q.copy(),
            self.G.copy(),
            self.h.copy(),
            self.lb.copy(),
            self.ub.copy(),
            self.n_u,
            dict(self.slack_layout),
        )
