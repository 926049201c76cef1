r"""TorqueLimit: :math:`-\tau_{max} - h \le u \le \tau_{max} - h` (tau = h + u)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["TorqueLimit", "torque_bounds"]


@kernel
def torque_bounds(bias: np.ndarray, tau_max: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> None:
    """lb[:nv] = -tau_max - h, ub[:nv] = tau_max - h (``bias`` = h) [N m]."""
    for j in range(bias.shape[0]):
        lb[j] = -tau_max[j] - bias[j]
        ub[j] = tau_max[j] - bias[j]


class TorqueLimit(Constraint):
    r"""Keep the torque command inside the limits: bounds on u, never empty.

    .. math:: -\tau_{max} - h(q, \dot q) \le u \le \tau_{max} - h(q, \dot q)

    The set is never empty because tau_max > 0 [N m]. A hard constraint.

    Args:
        hand: the hand whose ``tau_max`` [N m] applies.
    """

    def __init__(self, hand: HandModel) -> None:
        super().__init__(soft=False)
        self.tau_max = hand.tau_max.copy()

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """Bounds only: lb = -tau_max - h, ub = tau_max - h (:func:`torque_bounds`)."""
        nv = self.tau_max.shape[0]
        lb = np.empty(nv)
        ub = np.empty(nv)
        torque_bounds(np.ascontiguousarray(state.h, dtype=float), self.tau_max, lb, ub)
        return LinearConstraint(np.zeros((0, nv)), np.zeros(0), lb=lb, ub=ub)

    def violation(
        self, u: np.ndarray, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> float:
        """max(|h + u| - tau_max) [N m]."""
        return float(np.max(np.abs(state.h + u) - self.tau_max))
