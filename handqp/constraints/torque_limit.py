r"""TorqueLimit: :math:`-\tau_{max} - h \le u \le \tau_{max} - h` (tau = h + u)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.constraints.constraint import Constraint, LinearConstraint

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["TorqueLimit"]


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
        """Bounds only: lb = -tau_max - h, ub = tau_max - h."""
        nv = self.tau_max.shape[0]
        return LinearConstraint(
            np.zeros((0, nv)), np.zeros(0), lb=-self.tau_max - state.h, ub=self.tau_max - state.h
        )

    def violation(
        self,
        u: np.ndarray,
        state: HandState,
        command: object,
        contacts: ContactMap | None = None,
    ) -> float:
        """max(|h + u| - tau_max) [N m]."""
        return float(np.max(np.abs(state.h + u) - self.tau_max))
