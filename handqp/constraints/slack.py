r"""add_slack: the slack block of a constraint's soft rows, written into a QP's arrays.

A soft row j of a constraint reads :math:`G_j u - s_{k(j)} \le h_j`; its slack s is a
variable of the QP, bounded below by 0 and penalised by ``weight * ||s||^2``. This is a
leaf module: the constraints that write their own rows and the solvers' compiled steps
both call it.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel

__all__ = ["add_slack"]


@kernel
def add_slack(
    row: int,
    slack_index: np.ndarray,
    column: int,
    n_slack: int,
    weight: float,
    P: np.ndarray,
    G: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
) -> None:
    """The slack block of soft rows G[row:row + r] (r = len(slack_index)): row j reads
    G_j u - s_{slack_index[j]} <= h_j, with the slacks s in x[column:column + n_slack],
    penalised by weight ||s||^2 (P_ss = 2 weight I) and bounded by 0 <= s."""
    for j in range(slack_index.shape[0]):
        G[row + j, column + slack_index[j]] = -1.0
    for a in range(column, column + n_slack):
        P[a, a] = 2.0 * weight
        lb[a] = 0.0
        ub[a] = np.inf
