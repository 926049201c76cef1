r"""ContactMap: the quasi-static tip forces implied by a torque offset, f = D u.

In a quasi-static grasp the torque offset of finger i balances the force f_i [N] its
tip exerts on the object: :math:`u_i = J_i^T f_i` on that finger's joints. Solving
for the force in the least-squares sense,

.. math::

    f_i = D_i u_i, \qquad D_i = (J_i J_i^T + \epsilon_i I)^{-1} J_i,

with J_i the 3 x n_i tip Jacobian restricted to the finger's joints. When J_i is
square and regular (the TriFinger case) this is :math:`f_i = J_i^{-T} u_i` (up to a
1e-10 m^2 epsilon); for a redundant finger it is the force that best explains u_i, the
rest of u_i being null-space motion. Near a singular pose (a stretched finger) the
exact map blows up, which wrecks the conditioning of the friction rows; there the
damping grows smoothly (Nakamura and Hanafusa's variable damping):

.. math::

    \epsilon_i = \epsilon_0 + \max\big(0, 1 - \sigma_{min}^2 / \sigma_0^2\big)\,
        \epsilon_{sing},

with :math:`\sigma_{min}` the smallest singular value of J_i, so the gain of D stays
below :math:`1 / (2 \sqrt{\epsilon_{sing}})` [N/(N m)]. Stacking the fingers in
contact gives f = D u with D of shape (3k, nv). Tasks and constraints on contact
forces share one ContactMap per step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import spd_inverse3, tip_gram

if TYPE_CHECKING:
    from handqp.hand_state import HandState

__all__ = [
    "CONTACT_DAMPING",
    "SINGULAR_DAMPING",
    "SINGULAR_THRESHOLD",
    "ContactMap",
    "contact_block",
    "contact_blocks",
]

CONTACT_DAMPING = 1e-10
"""epsilon_0 [m^2], the damping of the contact map everywhere."""
SINGULAR_THRESHOLD = 0.02
"""sigma_0 [m]: below this smallest singular value of a finger's Jacobian the damping grows."""
SINGULAR_DAMPING = 1e-4
"""epsilon_sing [m^2], the extra damping at a singular pose."""


@kernel
def contact_block(
    J: np.ndarray,
    row: int,
    damping: float,
    singular_threshold: float,
    singular_damping: float,
    D: np.ndarray,
    d_row: int,
) -> bool:
    """D[d_row:d_row + 3] = (J_i J_i^T + eps_i I)^-1 J_i for the tip rows J_i =
    J[row:row + 3] (the variable damping eps_i of the module); False when the 3 x 3
    system is not numerically positive definite (nothing written).

    Args:
        J: Jacobian rows (.., nv) [m/rad]; row: the first of the tip's three rows.
        damping, singular_threshold, singular_damping: eps_0 [m^2], sigma_0 [m] and
            eps_sing [m^2].
        D: output rows (.., nv) [1/m]; d_row: the first of the three written.
    """
    a00, a01, a02, a11, a12, a22 = tip_gram(J, row, 0.0)
    ok, i00, i01, i02, i11, i12, i22 = spd_inverse3(
        a00 + damping, a01, a02, a11 + damping, a12, a22 + damping
    )
    if not ok:
        return False
    sigma0_sq = singular_threshold * singular_threshold
    # lambda_min(J J^T + eps_0 I) >= 1 / ||inverse||_F: when that clears sigma_0^2 (the
    # usual case) the variable damping is zero without an eigenvalue
    norm_sq = i00 * i00 + i11 * i11 + i22 * i22 + 2.0 * (i01 * i01 + i02 * i02 + i12 * i12)
    if norm_sq * sigma0_sq * sigma0_sq > 1.0:
        gram = np.empty((3, 3))
        gram[0, 0], gram[0, 1], gram[0, 2] = a00, a01, a02
        gram[1, 0], gram[1, 1], gram[1, 2] = a01, a11, a12
        gram[2, 0], gram[2, 1], gram[2, 2] = a02, a12, a22
        smallest = np.linalg.eigvalsh(gram)[0]
        eps = damping + max(0.0, 1.0 - smallest / sigma0_sq) * singular_damping
        ok, i00, i01, i02, i11, i12, i22 = spd_inverse3(
            a00 + eps, a01, a02, a11 + eps, a12, a22 + eps
        )
        if not ok:
            return False
    for j in range(J.shape[1]):
        x, y, z = J[row, j], J[row + 1, j], J[row + 2, j]
        D[d_row, j] = i00 * x + i01 * y + i02 * z
        D[d_row + 1, j] = i01 * x + i11 * y + i12 * z
        D[d_row + 2, j] = i02 * x + i12 * y + i22 * z
    return True


def contact_blocks(
    jacobians: np.ndarray,
    damping: float = CONTACT_DAMPING,
    singular_threshold: float = SINGULAR_THRESHOLD,
    singular_damping: float = SINGULAR_DAMPING,
) -> np.ndarray:
    """Per-finger blocks D_i = (J_i J_i^T + eps_i I)^-1 J_i for a stack of Jacobians,
    by :func:`contact_block`.

    Args:
        jacobians: J_i restricted to each finger's joints, shape (k, 3, n_f) [m/rad].
        damping, singular_threshold, singular_damping: eps_0 [m^2], sigma_0 [m] and
            eps_sing [m^2] of the variable damping (module docstring).

    Returns:
        D blocks, shape (k, 3, n_f) [1/m].

    Raises:
        InvalidInput: a block's 3 x 3 system is not numerically positive definite.
    """
    jacobians = np.ascontiguousarray(jacobians, dtype=float)
    k, _, n_f = jacobians.shape
    rows = jacobians.reshape(3 * k, n_f)
    out = np.empty((3 * k, n_f))
    for i in range(k):
        if not contact_block(
            rows, 3 * i, damping, singular_threshold, singular_damping, out, 3 * i
        ):
            raise InvalidInput(f"contact block {i}: J J^T + eps I is not positive definite")
    return out.reshape(k, 3, n_f)


class ContactMap:
    """The linear map f = D u from the torque offset u [N m] to the contact tip forces f [N].

    Args:
        matrix: D, shape (3k, nv), rows grouped per finger in contact, or a function
            without arguments that returns it (called when :attr:`matrix` is first
            read: a step whose terms never read D does not compute it).
        fingers: indices of the fingers in contact, in row order.
        finger_joints: velocity indices of each finger in contact (same order).
        points: contact points in the world frame, shape (k, 3) [m], or None, or a
            function that returns them (called when first read, as ``matrix``).
        normals: inward unit contact normals (tip into object), shape (k, 3), or None,
            or a function that returns them (as ``points``).
    """

    def __init__(
        self,
        matrix: np.ndarray | Callable[[], np.ndarray],
        fingers: Sequence[int],
        finger_joints: Sequence[np.ndarray],
        points: np.ndarray | Callable[[], np.ndarray] | None = None,
        normals: np.ndarray | Callable[[], np.ndarray] | None = None,
    ) -> None:
        self._matrix = matrix
        listed = fingers.tolist() if isinstance(fingers, np.ndarray) else map(int, fingers)
        self.fingers = tuple(listed)
        self.finger_joints = tuple(finger_joints)
        self._points = points
        self._normals = normals

    @property
    def matrix(self) -> np.ndarray:
        """D, shape (3k, nv) [1/m]."""
        if callable(self._matrix):
            self._matrix = self._matrix()
        return self._matrix

    @property
    def points(self) -> np.ndarray | None:
        """Contact points in the world frame, shape (k, 3) [m], or None."""
        if callable(self._points):
            self._points = self._points()
        return self._points

    @property
    def normals(self) -> np.ndarray | None:
        """Inward unit contact normals (tip into object), shape (k, 3), or None."""
        if callable(self._normals):
            self._normals = self._normals()
        return self._normals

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
        damping: float = CONTACT_DAMPING,
        singular_threshold: float = SINGULAR_THRESHOLD,
        singular_damping: float = SINGULAR_DAMPING,
    ) -> ContactMap:
        """Build D at ``state`` for ``fingers`` (default: all).

        Args:
            state: the hand state (tip Jacobians).
            finger_joints: velocity indices moving each fingertip (``HandModel.finger_joints``).
            fingers: the fingers in contact.
            points: contact points of those fingers, shape (k, 3) [m].
            normals: inward unit normals of those fingers, shape (k, 3).
            damping: epsilon_0 [m^2], the damping everywhere.
            singular_threshold: sigma_0 [m]: below this smallest singular value of a
                finger's Jacobian the damping grows.
            singular_damping: epsilon_sing [m^2], the extra damping at the singularity.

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
        disjoint = np.unique(all_joints).size == all_joints.size
        sizes = {idx.size for idx in joints}
        options = (damping, singular_threshold, singular_damping)
        if disjoint and len(sizes) == 1 and k > 0:
            # batched per-finger solves: D_i = (J_i J_i^T + eps_i I)^-1 J_i
            idx = np.stack(joints)
            jac = state.tip_jacobians[np.asarray(fingers)[:, None], :, idx].transpose(0, 2, 1)
            blocks = contact_blocks(jac, *options)
            view = matrix.reshape(k, 3, nv)
            view[np.arange(k)[:, None], :, idx] = blocks.transpose(0, 2, 1)
        elif disjoint:
            for row, (i, idx) in enumerate(zip(fingers, joints, strict=True)):
                jac = state.tip_jacobians[i][:, idx]
                matrix[3 * row : 3 * row + 3, idx] = contact_blocks(jac[None], *options)[0]
        elif k > 0:
            jac = state.tip_jacobians[fingers].reshape(3 * k, nv)
            jjt = jac @ jac.T
            smallest = float(np.linalg.eigvalsh(jjt)[0])
            eps = damping + max(0.0, 1.0 - smallest / singular_threshold**2) * singular_damping
            matrix[:] = np.linalg.solve(jjt + eps * np.eye(3 * k), jac)
        return cls(matrix, fingers, joints, points=points, normals=normals)

    @classmethod
    def from_blocks(
        cls,
        blocks: np.ndarray,
        fingers: Sequence[int],
        finger_joints: Sequence[np.ndarray],
        nv: int,
        *,
        points: np.ndarray | None = None,
        normals: np.ndarray | None = None,
    ) -> ContactMap:
        """Assemble D from per-finger blocks (k, 3, n_f) of disjoint fingers."""
        k = len(fingers)
        matrix = np.zeros((3 * k, nv))
        joints = [np.asarray(finger_joints[i], dtype=int) for i in fingers]
        for row, idx in enumerate(joints):
            matrix[3 * row : 3 * row + 3, idx] = blocks[row]
        return cls(matrix, fingers, joints, points=points, normals=normals)

    def forces(self, u: np.ndarray) -> np.ndarray:
        """Tip forces f_i = D_i u_i of the fingers in contact, shape (k, 3) [N]."""
        return (self.matrix @ u).reshape(-1, 3)

    def finger_block(self, row: int) -> np.ndarray:
        """D rows of the ``row``-th finger in contact, shape (3, nv)."""
        return self.matrix[3 * row : 3 * row + 3]
