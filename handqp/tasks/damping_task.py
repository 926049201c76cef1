r"""DampingTask: the regularisation :math:`\lambda \|u\|^2`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.tasks.task import Objective, Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["DampingTask"]


class DampingTask(Task):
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

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Identity, shape (nv, nv)."""
        return np.eye(state.q.shape[0])

    def compute_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """``Objective(2 lambda I, 0)``, without forming A^T A."""
        nv = state.q.shape[0]
        return Objective(2.0 * self.weight * np.eye(nv), np.zeros(nv))
