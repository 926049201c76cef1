r"""JointAccelerationLimit: joint position and speed limits as bounds on ddq."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.constraints.joint_limit import JointLimit, joint_bounds
from handqp.constraints.slack import add_slack
from handqp.errors import InvalidInput
from handqp.linalg import spd_inverse
from handqp.wholehand_variables import JOINT_SLACK

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = ["JointAccelerationLimit", "joint_acceleration_rows"]


@kernel
def joint_acceleration_rows(
    G: np.ndarray,
    h: np.ndarray,
    row: int,
    M: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    c_pos: float,
    c_vel: float,
    table: np.ndarray,
    group: np.ndarray,
) -> bool:
    """:class:`JointAccelerationLimit`'s 2 nv rows on ddq (column 0 on), without their
    slack columns (:func:`~handqp.constraints.slack.add_slack` adds those), into
    G[row:row + 2 nv] (zero elsewhere in those rows beforehand) and h; c_pos, c_vel,
    table: :attr:`JointLimit.constants`, group: a joint's finger (the blocks of M^-1).
    False when M is not numerically positive definite."""
    nv = q.shape[0]
    m_inv = np.empty((nv, nv))
    if not spd_inverse(M, m_inv, group):
        return False
    for j in range(nv):
        lower, upper = joint_bounds(j, q, dq, m_inv[j, j], c_pos, c_vel, table)
        scale = M[j, j]
        G[row + j, j] = scale
        G[row + nv + j, j] = -scale
        h[row + j] = scale * upper
        h[row + nv + j] = -scale * lower
    return True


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
        self.slack_index = np.tile(np.arange(hand.nv, dtype=np.int64), 2)
        """Each row's slack: joint j's two rows share s_q,j (int64, 2 nv)."""

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """2 nv rows over x; the slacks' bounds s_q >= 0."""
        step = cast("WholeHandStep", command)
        var = step.variables
        nv = var.nv
        G = np.zeros((2 * nv, var.n))
        h = np.empty(2 * nv)
        if not joint_acceleration_rows(
            G, h, 0, state.M, state.q, state.dq, *self.limits.constants, self.limits.group
        ):
            raise InvalidInput("M is not numerically positive definite")
        lb, ub = np.full(var.n, -np.inf), np.full(var.n, np.inf)
        add_slack(
            0,
            self.slack_index,
            int(var.offsets[JOINT_SLACK]),
            nv,
            self.slack_weight,
            np.zeros((var.n, var.n)),
            G,
            lb,
            ub,
        )
        return LinearConstraint(G, h, lb=lb)
