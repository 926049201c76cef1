"""A custom task: keep the torque of the lower joints small, beside the fingertip tasks.

A task returns an error e and a matrix A over the torque offset u (tau = h + u); the
base class turns w ||A u - e||^2 into the QP objective. Here A selects the lower (third)
joint of every finger and e = 0, so the QP trades fingertip accuracy for less effort
on those joints.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.control.command import CartesianCommand
from handqp.control.qp_inner_map import QPInnerMap
from handqp.hand_state import HandState
from handqp.tasks import Task


class JointEffortTask(Task):
    """Penalise the torque offset of chosen joints: w ||u[joints]||^2.

    Args:
        joints: velocity indices of the joints.
        weight: task weight w.
    """

    def __init__(self, joints: list[int], weight: float = 1.0) -> None:
        super().__init__(weight)
        self.joints = list(joints)

    def compute_error(self, state: HandState, command: object, contacts=None) -> np.ndarray:
        """Target e = 0 for every chosen joint [N m]."""
        return np.zeros(len(self.joints))

    def compute_jacobian(self, state: HandState, command: object, contacts=None) -> np.ndarray:
        """Rows of the identity that select the chosen joints, shape (k, nv)."""
        return np.eye(state.q.shape[0])[self.joints]


def main(steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Torque offsets u = tau - h without and with the task at one state [N m].

    With the joint metric (the default) and no constraint active, the task of weight w
    scales each lower joint's offset by 1 / (1 + w) and leaves the other joints alone.
    """
    hand = handqp.trifingerpro()
    lower_joints = [3 * i + 2 for i in range(hand.n_fingers)]
    plain = QPInnerMap(hand)
    effort = QPInnerMap(hand, tasks=[JointEffortTask(lower_joints, weight=1e-3)])
    state = hand.state(hand.q_default)
    centre = state.tip_positions.mean(axis=0)
    command = CartesianCommand(forces=0.05 * (centre - state.tip_positions))
    for _ in range(steps):
        tau_plain = plain.torque(state, command).tau
        tau_effort = effort.torque(state, command).tau
    u_plain, u_effort = tau_plain - state.h, tau_effort - state.h
    print("lower-joint offset without the task:", np.round(u_plain[lower_joints], 4))
    print("lower-joint offset with the task:   ", np.round(u_effort[lower_joints], 4))
    return u_plain, u_effort


if __name__ == "__main__":
    main()
