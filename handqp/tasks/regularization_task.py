r"""RegularizationTask: small pulls of the joint accelerations and the table force."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.tasks.task import Objective, Task, check_weight
from handqp.wholehand_variables import CONTACT_SLACK, TABLE

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["RegularizationTask", "add_regularization_objective"]


@kernel
def add_regularization_objective(
    H: np.ndarray, offsets: np.ndarray, nv: int, weight: float, table_weight: float
) -> None:
    """Add :class:`RegularizationTask`'s objective to H (n, n): 2 w on the diagonal of
    ddq (x[:nv]) and 2 w_t on f_t's, if it is a variable."""
    for j in range(nv):
        H[j, j] += 2.0 * weight
    if offsets[CONTACT_SLACK] > offsets[TABLE]:
        H[offsets[TABLE], offsets[TABLE]] += 2.0 * table_weight


class RegularizationTask(Task):
    r"""Regularise the whole-hand QP: :math:`w \|\ddot q\|^2 + w_t f_t^2`.

    The joint term (small w) picks one solution where the other terms leave a choice
    (redundant fingers) and keeps the Hessian positive definite. The table term makes
    the fingers, not the table, carry the cube whenever they can: the QP cannot state
    that the table pushes only a cube that stays on it, so w_t must exceed the
    squeeze task's weight. Units: w [(rad/s^2)^-2], w_t [1/N^2].

    Args:
        weight: w.
        table_weight: w_t.
    """

    def __init__(self, weight: float = 1e-6, table_weight: float = 1.0) -> None:
        super().__init__(weight)
        self.table_weight = check_weight(table_weight, "table_weight")

    def n_variables(self, state: HandState, command: object) -> int:
        """The whole-hand vector's length."""
        return command.variables.n  # type: ignore[attr-defined]

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Zeros, shape (nv + 1,), or (nv,) without the table force."""
        step = cast("WholeHandStep", command)
        var = step.variables
        return np.zeros(var.nv + int(var.table))

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The selection of ddq (and sqrt(w_t / w) f_t), shape (nv [+ 1], n)."""
        step = cast("WholeHandStep", command)
        var = step.variables
        A = np.zeros((var.nv + int(var.table), var.n))
        A[: var.nv, var.ddq] = np.eye(var.nv)
        if var.table:
            A[var.nv, var.table_force] = np.sqrt(self.table_weight / self.weight)
        return A

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The objective by :func:`add_regularization_objective` on zeros."""
        var = cast("WholeHandStep", command).variables
        objective = Objective(np.zeros((var.n, var.n)), np.zeros(var.n))
        add_regularization_objective(
            objective.H, var.offsets, var.nv, self.weight, self.table_weight
        )
        return objective
