r"""build_qp: assemble tasks and constraints into one :class:`QPProblem`.

The variables are x = [u; s]: the torque offset u (nv) [N m] and one block of slack
variables per soft constraint. Each task adds its ``Objective(H, c)`` to the u block;
each slack block gets the penalty ``slack_weight * ||s||^2`` (P_ss = 2 slack_weight I)
and the bounds 0 <= s. A soft row j of a constraint reads
:math:`G_j u - s_{k(j)} \le h_j`.

Arrays are written into a :class:`QPWorkspace` preallocated per problem shape, so the
steady state allocates nothing but the tasks' and constraints' own small blocks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.constraints.constraint import Constraint, LinearConstraint, active_rows
from handqp.constraints.slack import add_slack
from handqp.errors import InvalidInput
from handqp.solvers.qp_problem import QPProblem
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["QPWorkspace", "build_qp"]


class QPWorkspace:
    """Preallocated QP arrays, one set per (n, r) shape, reused from step to step."""

    def __init__(self) -> None:
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

    def arrays(self, n: int, r: int) -> tuple[np.ndarray, ...]:
        """P, q, G, h, lb, ub for n variables and r rows (contents undefined)."""
        key = (n, r)
        buffers = self._buffers.get(key)
        if buffers is None:
            buffers = (
                np.zeros((n, n)),
                np.zeros(n),
                np.zeros((r, n)),
                np.zeros(r),
                np.zeros(n),
                np.zeros(n),
            )
            self._buffers[key] = buffers
        return buffers


def build_qp(
    state: HandState,
    command: object,
    tasks: Sequence[Task],
    constraints: Sequence[Constraint],
    contacts: ContactMap | None = None,
    workspace: QPWorkspace | None = None,
) -> QPProblem:
    """Assemble the QP of ``tasks`` and ``constraints`` at ``state``.

    Args:
        state: the hand state.
        command: the step's command (read by tasks and constraints).
        tasks: soft objectives; inactive ones are skipped.
        constraints: rows and bounds; inactive ones are skipped.
        contacts: the contact map f = D u shared by force tasks and constraints.
        workspace: preallocated arrays (a fresh one when None).

    Returns:
        The problem; x[:nv] = u, slack blocks as in ``problem.slack_layout``.
    """
    nv = state.q.shape[0]
    rows: list[tuple[str, LinearConstraint, Constraint]] = []
    n_slack = 0
    n_rows = 0
    for index, constraint, lin in active_rows(constraints, state, command, contacts):
        name = f"{index}:{type(constraint).__name__}"
        rows.append((name, lin, constraint))
        n_rows += lin.n_rows
        if lin.slack_index is not None:
            n_slack += lin.n_slack
    n = nv + n_slack
    P, q, G, h, lb, ub = (workspace or QPWorkspace()).arrays(n, n_rows)
    P.fill(0.0)
    q.fill(0.0)
    G.fill(0.0)
    lb.fill(-np.inf)
    ub.fill(np.inf)
    Puu = P[:nv, :nv]
    for task in tasks:
        if not task.is_active(command, contacts):
            continue
        objective = task.compute_objective(state, command, contacts)
        Puu += objective.H
        q[:nv] += objective.c
    layout: dict[str, slice] = {}
    row = 0
    col = nv
    for name, lin, constraint in rows:
        r = lin.n_rows
        G[row : row + r, :nv] = lin.G
        h[row : row + r] = lin.h
        if lin.lb is not None:
            np.maximum(lb[:nv], lin.lb, out=lb[:nv])
        if lin.ub is not None:
            np.minimum(ub[:nv], lin.ub, out=ub[:nv])
        if lin.slack_index is not None:
            add_slack(
                row,
                np.asarray(lin.slack_index, dtype=np.int64),
                col,
                lin.n_slack,
                constraint.slack_weight,
                P,
                G,
                lb,
                ub,
            )
            layout[name] = slice(col, col + lin.n_slack)
            col += lin.n_slack
        row += r
    if np.any(lb > ub):
        raise InvalidInput("hard variable bounds are empty (lb > ub)")
    return QPProblem(P, q, G, h, lb, ub, n_u=nv, slack_layout=layout)
