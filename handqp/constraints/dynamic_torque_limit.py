r"""DynamicTorqueLimit: the torque the finger dynamics imply stays within its limit."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.wholehand_variables import FORCES

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap
    from handqp.wholehand_variables import WholeHandStep

__all__ = [
    "DynamicTorqueLimit",
    "bias_torque",
    "dynamic_torque_rows",
    "joint_torque",
    "write_joint_torque",
]


@kernel
def write_joint_torque(
    M: np.ndarray,
    bias: np.ndarray,
    J: np.ndarray,
    x: np.ndarray,
    forces: int,
    out: np.ndarray,
) -> None:
    """:func:`joint_torque` into out (nv,): M x[:nv] + bias + J^T x[forces:forces + 3 m],
    with bias = h + D dq and J the stacked tip Jacobian (3 m, nv)."""
    nv = M.shape[0]
    for a in range(nv):
        total = bias[a]
        for j in range(nv):
            total += M[a, j] * x[j]
        for k in range(J.shape[0]):
            total += J[k, a] * x[forces + k]
        out[a] = total


@kernel
def dynamic_torque_rows(
    G: np.ndarray,
    h: np.ndarray,
    row: int,
    offsets: np.ndarray,
    M: np.ndarray,
    J: np.ndarray,
    bias: np.ndarray,
    tau_max: np.ndarray,
) -> None:
    """:class:`DynamicTorqueLimit`'s 2 nv rows into G[row:row + 2 nv] (zero elsewhere in
    those rows beforehand) and h; bias = h + D dq, J the stacked tip Jacobian."""
    nv = M.shape[0]
    forces = offsets[FORCES]
    for a in range(nv):
        for j in range(nv):
            G[row + a, j] = M[a, j]
            G[row + nv + a, j] = -M[a, j]
        for k in range(J.shape[0]):
            G[row + a, forces + k] = J[k, a]
            G[row + nv + a, forces + k] = -J[k, a]
        h[row + a] = tau_max[a] - bias[a]
        h[row + nv + a] = tau_max[a] + bias[a]


def joint_torque(
    state: HandState, ddq: np.ndarray, forces: np.ndarray, damping: np.ndarray | None = None
) -> np.ndarray:
    r"""The joint torque of the finger dynamics, shape (nv,) [N m]:

    .. math:: \tau = M \ddot q + h + D \dot q + J^T f

    with f the stacked forces the tips exert on the cube [N] (the cube pushes each
    tip with :math:`-f_i`, whose joint torque is :math:`-J_i^T f_i`) and D = diag(
    ``damping``) the joints' viscous friction [N m s/rad] (None: zero).
    """
    nv = state.q.shape[0]
    x = np.concatenate([np.ravel(ddq), np.ravel(forces)]).astype(float)
    out = np.empty(nv)
    write_joint_torque(state.M, bias_torque(state, damping), state.jacobian, x, nv, out)
    return out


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
        G = np.zeros((2 * var.nv, var.n))
        h = np.empty(2 * var.nv)
        bias = bias_torque(state, step.joint_damping)
        dynamic_torque_rows(G, h, 0, var.offsets, state.M, state.jacobian, bias, self.tau_max)
        return LinearConstraint(G, h)
