r"""ContactMap: the quasi-static tip forces implied by a torque offset, f = D u.

In a quasi-static grasp the torque offset of finger i balances the force f_i [N] its
tip exerts on the object: :math:`u_i = J_i^T f_i` on that finger's joints. Solving
for the force in the least-squares sense,

.. math::

    f_i = D_i u_i, \qquad D_i = (J_i J_i^T + \epsilon I)^{-1} J_i,

with J_i the 3 x n_i tip Jacobian restricted to the finger's joints. When J_i is
square and regular (the TriFinger case) this is :math:`f_i = J_i^{-T} u_i`
(up to the tiny damping epsilon, which only keeps D finite at singular poses); for a
redundant finger it is the force that best explains u_i, the rest of u_i being
null-space motion. Stacking the fingers in contact gives f = D u with D of shape
(3k, nv). Tasks and constraints on contact forces share one ContactMap per step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput

if TYPE_CHECKING:
    from handqp.hand_state import HandState

__all__ = ["ContactMap"]


class ContactMap:
    """The linear map f = D u from the torque offset u [N m] to the contact tip forces f [N].

    Args:
        matrix: D, shape (3k, nv), rows grouped per finger in contact.
        fingers: indices of the fingers in contact, in row order.
        finger_joints: velocity indices of each finger in contact (same order).
        points: contact points in the world frame, shape (k, 3) [m], or None.
        normals: inward unit contact normals (tip into object), shape (k, 3), or None.
    """

    def __init__(
        self,
        matrix: np.ndarray,
        fingers: Sequence[int],
        finger_joints: Sequence[np.ndarray],
        points: np.ndarray | None = None,
        normals: np.ndarray | None = None,
    ) -> None:
        self.matrix = matrix
        self.fingers = tuple(int(i) for i in fingers)
        self.finger_joints = tuple(finger_joints)
        self.points = points
        self.normals = normals

    @property
    def n_contacts(self) -> int:
        """Number of fingers in contact."""
        return len(self.fingers)

    @classmethod
    def from_state(
        cls,
        state: HandState,
        finger_joints: Sequence[np.ndarray],
        fingers: Sequence[int] | None = None,
        *,
        points: np.ndarray | None = None,
        normals: np.ndarray | None = None,
        damping: float = 1e-10,
    ) -> ContactMap:
        """Build D at ``state`` for ``fingers`` (default: all).

        Args:
            state: the hand state (tip Jacobians).
            finger_joints: velocity indices moving each fingertip (``HandModel.finger_joints``).
            fingers: the fingers in contact.
            points: contact points of those fingers, shape (k, 3) [m].
            normals: inward unit normals of those fingers, shape (k, 3).
            damping: epsilon [m^2] keeping D finite at singular configurations.

        When the fingers in contact share joints, the per-finger formula is replaced by
        the stacked one, :math:`D = (J_c J_c^T + \\epsilon I)^{-1} J_c`.
        """
        if fingers is None:
            fingers = range(len(finger_joints))
        fingers = [int(i) for i in fingers]
        m = state.tip_jacobians.shape[0]
        if any(i < 0 or i >= m for i in fingers):
            raise InvalidInput(f"finger indices must be in [0, {m}), got {fingers}")
        if not np.isfinite(damping) or damping < 0:
            raise InvalidInput(f"damping must be finite and >= 0, got {damping}")
        nv = state.tip_jacobians.shape[2]
        k = len(fingers)
        joints = [np.asarray(finger_joints[i], dtype=int) for i in fingers]
        matrix = np.zeros((3 * k, nv))
        all_joints = np.concatenate(joints) if joints else np.zeros(0, dtype=int)
        eye = damping * np.eye(3)
        if np.unique(all_joints).size == all_joints.size:
            for row, (i, idx) in enumerate(zip(fingers, joints, strict=True)):
                jac = state.tip_jacobians[i][:, idx]
                matrix[3 * row : 3 * row + 3, idx] = np.linalg.solve(jac @ jac.T + eye, jac)
        elif k > 0:
            jac = state.tip_jacobians[fingers].reshape(3 * k, nv)
            matrix[:] = np.linalg.solve(jac @ jac.T + damping * np.eye(3 * k), jac)
        return cls(matrix, fingers, joints, points=points, normals=normals)

    def forces(self, u: np.ndarray) -> np.ndarray:
        """Tip forces f_i = D_i u_i of the fingers in contact, shape (k, 3) [N]."""
        return (self.matrix @ u).reshape(-1, 3)

    def finger_block(self, row: int) -> np.ndarray:
        """D rows of the ``row``-th finger in contact, shape (3, nv)."""
        return self.matrix[3 * row : 3 * row + 3]
