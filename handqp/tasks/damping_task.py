r"""DampingTask: the regularisation :math:`\lambda \|u\|^2`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.tasks.task import IdentityTask, Objective

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["DampingTask", "add_damping_objective"]


@kernel
def add_damping_objective(weight: float, nv: int, P: np.ndarray) -> None:
    """Add lambda ||u||^2 to the objective: P[:nv, :nv] += 2 lambda I."""
    for j in range(nv):
        P[j, j] += 2.0 * weight


class DampingTask(IdentityTask):
    r"""Regularise the torque offset: A = I, e = 0, i.e. :math:`\lambda \|u\|^2` [N^2 m^2].

    Args:
        weight: lambda (1e-6, the seed's pseudo-inverse damping).
    """

    def __init__(self, weight: float = 1e-6) -> None:
        super().__init__(weight)

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Zero, shape (nv,)."""
        return np.zeros(state.q.shape[0])

    def add_objective(
        self, objective: Objective, state: HandState, command: object, contacts: ContactMap | None
    ) -> None:
        """Add 2 lambda I to ``objective.H`` by :func:`add_damping_objective`."""
        add_damping_objective(self.weight, objective.H.shape[0], objective.H)
