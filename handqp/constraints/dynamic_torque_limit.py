r"""DynamicTorqueLimit: the torque the finger dynamics imply stays within its limit."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.constraints.constraint import Constraint, LinearConstraint

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["DynamicTorqueLimit", "bias_torque", "joint_torque"]


def joint_torque(
    state: HandState, ddq: np.ndarray, forces: np.ndarray, damping: np.ndarray | None = None
) -> np.ndarray:
    r"""The joint torque of the finger dynamics, shape (nv,) [N m]:

    .. math:: \tau = M \ddot q + h + D \dot q + J^T f

    with f the stacked forces the tips exert on the cube [N] (the cube pushes each
    tip with :math:`-f_i`, whose joint torque is :math:`-J_i^T f_i`) and D = diag(
    ``damping``) the joints' viscous friction [N m s/rad] (None: zero).
    """
    return state.M @ ddq + bias_torque(state, damping) + state.jacobian.T @ np.ravel(forces)


def bias_torque(state: HandState, damping: np.ndarray | None = None) -> np.ndarray:
    """h + D dq, the torque at zero acceleration and zero contact force (nv,) [N m]."""
    return state.h if damping is None else state.h + damping * state.dq


class DynamicTorqueLimit(Constraint):
    r"""Hard rows :math:`-\tau_{max} \le M \ddot q + h + D \dot q + J^T f \le \tau_{max}` over x
    (:func:`joint_torque`; whole-hand QP), 2 nv rows [N m].

    Args:
        hand: the hand (its ``tau_max``).
    """

    def __init__(self, hand: HandModel) -> None:
        super().__init__(soft=False)
        self.tau_max = hand.tau_max.copy()

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """[M J^T; -M -J^T] x <= [tau_max - b; tau_max + b], b = h + D dq."""
        step = cast("WholeHandStep", command)
        var = step.variables
        nv = var.nv
        rows = np.zeros((nv, var.n))
        rows[:, var.ddq] = state.M
        rows[:, var.forces] = state.jacobian.T
        G = np.vstack([rows, -rows])
        bias = bias_torque(state, step.joint_damping)
        h = np.concatenate([self.tau_max - bias, self.tau_max + bias])
        return LinearConstraint(G, h)
