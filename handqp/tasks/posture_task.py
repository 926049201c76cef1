r"""PostureTask: pull the joints toward a reference posture."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.tasks.task import IdentityTask, Objective, check_weight

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["PostureTask", "add_posture_objective"]


@kernel
def add_posture_objective(weight: float, error: np.ndarray, P: np.ndarray, q: np.ndarray) -> None:
    """Add w ||u - e||^2 (A = I) to the objective: P[j, j] += 2 w, q[j] -= 2 w e_j for
    the nv entries of ``error``."""
    w2 = 2.0 * weight
    for j in range(error.shape[0]):
        P[j, j] += w2
        q[j] -= w2 * error[j]


class PostureTask(IdentityTask):
    r"""A joint-space PD pull: A = I, :math:`e = k_p (q_{ref} - q) - k_d \dot q` [N m].

    .. math:: w \, \|u - k_p (q_{ref} - q) + k_d \dot q\|^2

    Useful for redundant fingers, whose null-space motion the fingertip tasks leave free.

    Args:
        q_ref: reference joint positions, shape (nv,) [rad].
        weight: task weight w.
        kp: stiffness [N m/rad].
        kd: damping [N m s/rad].
    """

    def __init__(
        self,
        q_ref: Sequence[float] | np.ndarray,
        weight: float = 1.0,
        kp: float = 0.1,
        kd: float = 0.005,
    ) -> None:
        super().__init__(weight)
        q_ref = np.asarray(q_ref, dtype=float)
        if q_ref.ndim != 1 or not np.all(np.isfinite(q_ref)):
            raise InvalidInput(f"q_ref must be a finite vector, got {q_ref}")
        self.q_ref = q_ref.copy()
        self.kp = check_weight(kp, "kp")
        self.kd = check_weight(kd, "kd")

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The PD torque kp (q_ref - q) - kd dq, shape (nv,) [N m]."""
        if state.q.shape != self.q_ref.shape:
            raise InvalidInput(f"q_ref has shape {self.q_ref.shape}, the state {state.q.shape}")
        return self.kp * (self.q_ref - state.q) - self.kd * state.dq

    def add_objective(
        self, objective: Objective, state: HandState, command: object, contacts: ContactMap | None
    ) -> None:
        """Add 2 w I and -2 w e to ``objective`` by :func:`add_posture_objective`."""
        add_posture_objective(self.weight, self.compute_error(state, command, contacts), *objective)
