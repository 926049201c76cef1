r"""ObjectAccelerationTask: the grasped cube's acceleration toward its reference."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.tasks.task import Objective, Task, check_weight
from handqp.wholehand_variables import ACCELERATION, ANGULAR

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["ObjectAccelerationTask", "add_object_acceleration_objective"]


@kernel
def add_object_acceleration_objective(
    H: np.ndarray,
    c: np.ndarray,
    offsets: np.ndarray,
    weight: float,
    angular_weight: float,
    acceleration_ref: np.ndarray,
    angular_acceleration_ref: np.ndarray,
) -> None:
    """Add :class:`ObjectAccelerationTask`'s objective to H (n, n) and c (n,): 2 w on the
    diagonal of a and 2 w_r on that of alpha; -2 w a_ref and -2 w_r alpha_ref."""
    a, alpha = offsets[ACCELERATION], offsets[ANGULAR]
    for r in range(3):
        H[a + r, a + r] += 2.0 * weight
        c[a + r] -= 2.0 * weight * acceleration_ref[r]
        H[alpha + r, alpha + r] += 2.0 * angular_weight
        c[alpha + r] -= 2.0 * angular_weight * angular_acceleration_ref[r]


class ObjectAccelerationTask(Task):
    r"""Track the cube's reference accelerations (whole-hand QP, over x):

    .. math:: w \|a - a_{ref}\|^2 + w_r \|\alpha - \alpha_{ref}\|^2

    a [m/s^2] and alpha [rad/s^2] are variables of the whole-hand QP
    (:class:`~handqp.wholehand_variables.WholeHandVariables`); the references come from
    the step (:class:`~handqp.wholehand_variables.WholeHandStep`).

    Args:
        weight: w [(m/s^2)^-2] (> 0).
        angular_weight: w_r [(rad/s^2)^-2].
    """

    def __init__(self, weight: float = 1.0, angular_weight: float = 0.1) -> None:
        super().__init__(weight)
        self.angular_weight = check_weight(angular_weight, "angular_weight")

    def n_variables(self, state: HandState, command: object) -> int:
        """The whole-hand vector's length."""
        return command.variables.n  # type: ignore[attr-defined]

    def _ratio(self) -> float:
        return float(np.sqrt(self.angular_weight / self.weight)) if self.weight > 0 else 0.0

    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """[a_ref; sqrt(w_r / w) alpha_ref], shape (6,)."""
        step = cast("WholeHandStep", command)
        return np.concatenate(
            [step.acceleration_ref, self._ratio() * step.angular_acceleration_ref]
        )

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """The selection of a and sqrt(w_r / w) alpha, shape (6, n)."""
        step = cast("WholeHandStep", command)
        var = step.variables
        A = np.zeros((6, var.n))
        A[:3, var.acceleration] = np.eye(3)
        A[3:, var.angular_acceleration] = self._ratio() * np.eye(3)
        return A

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The objective by :func:`add_object_acceleration_objective` on zeros."""
        step = cast("WholeHandStep", command)
        n = step.variables.n
        objective = Objective(np.zeros((n, n)), np.zeros(n))
        add_object_acceleration_objective(
            objective.H,
            objective.c,
            step.variables.offsets,
            self.weight,
            self.angular_weight,
            np.ascontiguousarray(step.acceleration_ref, dtype=float),
            np.ascontiguousarray(step.angular_acceleration_ref, dtype=float),
        )
        return objective
