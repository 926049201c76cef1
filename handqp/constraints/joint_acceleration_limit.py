r"""JointAccelerationLimit: joint position and speed limits as bounds on ddq."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.joint_limit import JointLimit

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["JointAccelerationLimit"]


class JointAccelerationLimit(Constraint):
    r"""Soft bounds on the joint accelerations of the whole-hand QP:

    .. math::

        M_{jj} \ddot q_j - s_{q,j} \le M_{jj} \ddot q^{up}_j, \qquad
        -M_{jj} \ddot q_j - s_{q,j} \le -M_{jj} \ddot q^{low}_j, \qquad s_q \ge 0,

    with the bounds :math:`\ddot q^{low} \le \ddot q^{up}` of
    :meth:`~handqp.constraints.JointLimit.acceleration_bounds` (position and speed
    limits over the horizon T, braking). The rows are scaled by M_jj so the slack is a
    torque [N m], penalised by ``slack_weight`` :math:`\|s_q\|^2`.

    Args:
        hand: the hand (its limits).
        horizon: T [s].
        margin: distance kept inside the position limits [rad].
        braking: fraction of the torque limit counted on for braking.
        slack_weight: penalty on the slack [1/(N m)^2].
    """

    slack_block = "joint_slack"
    """The slack variables of the rows (:class:`~handqp.wholehand_variables.WholeHandVariables`)."""

    def __init__(
        self,
        hand: HandModel,
        horizon: float = 0.005,
        margin: float = 0.002,
        braking: float = 0.5,
        slack_weight: float = 1e5,
    ) -> None:
        super().__init__(soft=True, slack_weight=slack_weight)
        self.limits = JointLimit(hand, horizon=horizon, margin=margin, braking=braking)

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """2 nv rows over x; the slacks' bounds s_q >= 0."""
        step = cast("WholeHandStep", command)
        var = step.variables
        nv = var.nv
        lower, upper = self.limits.acceleration_bounds(state)
        scale = np.diag(state.M).copy()
        G = np.zeros((2 * nv, var.n))
        joints = np.arange(nv)
        G[joints, var.ddq.start + joints] = scale
        G[nv + joints, var.ddq.start + joints] = -scale
        G[joints, var.joint_slack.start + joints] = -1.0
        G[nv + joints, var.joint_slack.start + joints] = -1.0
        h = np.concatenate([scale * upper, -scale * lower])
        lb = np.full(var.n, -np.inf)
        lb[var.joint_slack] = 0.0
        return LinearConstraint(G, h, lb=lb)
