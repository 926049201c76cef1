r"""BlockQP: the default QP of a hand whose fingers share no joints, assembled per finger.

For the default task and constraint set (a :class:`~handqp.tasks.FingertipTask` per
finger, :class:`~handqp.tasks.DampingTask`, :class:`~handqp.tasks.PostureTask`;
:class:`~handqp.constraints.TorqueLimit`, :class:`~handqp.constraints.JointLimit`,
:class:`~handqp.constraints.FrictionCone`) and fingers with disjoint joint sets of
equal size (the TriFinger), every term is block diagonal per finger:

.. math::

    P_{uu} = \mathrm{blkdiag}_i\, 2 (w_i J_i^T J_i + (\lambda + w_p) I), \qquad
    q_u = -2 (w_i J_i^T F_i + w_p e_i)_i,

the contact map is :math:`D = \mathrm{blkdiag}_i D_i`, and the friction rows of finger
i only touch its joints. BlockQP exploits that in two ways:

1. :meth:`unconstrained` solves the m small systems for the unconstrained minimiser
   (batched n_f x n_f solves) and :meth:`is_feasible` checks it against every
   constraint with cheap vectorised tests; when it is feasible it is the QP optimum.
2. :meth:`build` writes the same :class:`QPProblem` as
   :func:`~handqp.solvers.build_qp.build_qp` (same variables, rows and slack layout)
   block by block into arrays preallocated per shape, constant parts (slack columns,
   slack Hessian, slack bounds) written once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.solvers.qp_problem import QPProblem
from handqp.tasks.contact_map import contact_blocks

if TYPE_CHECKING:
    from handqp.constraints.friction_cone import FrictionCone
    from handqp.constraints.joint_limit import JointLimit
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.damping_task import DampingTask
    from handqp.tasks.fingertip_task import FingertipTask
    from handqp.tasks.posture_task import PostureTask

__all__ = ["BlockQP"]


class _Shape:
    """Preallocated arrays and index maps for one set of fingers in contact."""

    def __init__(self, block: BlockQP, contacts: tuple[int, ...], n_rows_friction: int) -> None:
        nv, m = block.nv, block.m
        k = len(contacts)
        self.n_joint_slack = m
        self.n_friction_slack = k
        n = nv + m + k
        r = 2 * nv + k * n_rows_friction
        self.n, self.r = n, r
        self.P = np.zeros((n, n))
        self.q = np.zeros(n)
        self.G = np.zeros((r, n))
        self.h = np.zeros(r)
        self.lb = np.zeros(n)
        self.ub = np.full(n, np.inf)
        idx = block.idx
        self.p_index = idx[:, :, None] * n + idx[:, None, :]  # (m, n_f, n_f) into P.flat
        group = block.joint_group
        rows = np.arange(2 * nv)
        self.G[rows, nv + np.concatenate([group, group])] = -1.0
        self.slack_diag = np.arange(nv, n) * (n + 1)
        if k:
            cidx = idx[list(contacts)]  # (k, n_f)
            friction_rows = 2 * nv + np.arange(k * n_rows_friction).reshape(k, n_rows_friction)
            self.f_index = friction_rows[:, :, None] * n + cidx[:, None, :]  # into G.flat
            self.G[friction_rows.ravel(), nv + m + np.repeat(np.arange(k), n_rows_friction)] = -1.0
        self.slack_weights: tuple[float, float] | None = None
        self.friction_rhs: np.ndarray | None = None
        self.layout = {"1:JointLimit": slice(nv, nv + m)}
        if k:
            self.layout["2:FrictionCone"] = slice(nv + m, n)


class BlockQP:
    """Per-finger closed form, feasibility check and QP assembly (see the module).

    Args:
        hand: the hand; its fingers must have disjoint joint sets of equal size
            covering every joint (:meth:`supports`).
        fingertip_tasks, damping_task, posture_task: the tasks (their weights are read
            at every step).
        torque_limit, joint_limit, friction_cone: the constraints.
        contact_options: (eps_0, sigma_0, eps_sing) of the contact map.
    """

    def __init__(
        self,
        hand: HandModel,
        fingertip_tasks: list[FingertipTask],
        damping_task: DampingTask,
        posture_task: PostureTask,
        joint_limit: JointLimit,
        friction_cone: FrictionCone,
        contact_options: tuple[float, float, float] = (1e-10, 0.02, 1e-4),
    ) -> None:
        if not self.supports(hand):
            raise InvalidInput("BlockQP needs disjoint fingers of equal size covering all joints")
        if [t.finger for t in fingertip_tasks] != list(range(hand.n_fingers)):
            raise InvalidInput("BlockQP needs one FingertipTask per finger, in finger order")
        self.nv = hand.nv
        self.m = hand.n_fingers
        self.idx = np.stack(hand.finger_joints)  # (m, n_f)
        self.nf = self.idx.shape[1]
        self.flat = self.idx.ravel()
        self.rows = np.arange(self.m)[:, None]
        self.joint_group = np.empty(self.nv, dtype=int)
        for i, joints in enumerate(hand.finger_joints):
            self.joint_group[joints] = i
        self.tau_max = hand.tau_max.copy()
        self.fingertip_tasks = fingertip_tasks
        self.damping_task = damping_task
        self.posture_task = posture_task
        self.joint_limit = joint_limit
        self.friction_cone = friction_cone
        self.contact_options = contact_options
        self._eye = np.eye(self.nf)
        self._shapes: dict[tuple, _Shape] = {}
        # per-step intermediates
        self._H: np.ndarray | None = None
        self._rhs: np.ndarray | None = None
        self._jt: np.ndarray | None = None
        self._u_blocks: np.ndarray | None = None
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._contact: tuple | None = None

    @staticmethod
    def supports(hand: HandModel) -> bool:
        """True when the fingers have disjoint, equal-size joint sets covering all joints."""
        joints = hand.finger_joints
        all_joints = np.concatenate(joints)
        return (
            len({j.size for j in joints}) == 1
            and np.unique(all_joints).size == all_joints.size == hand.nv
        )

    def unconstrained(self, state: HandState, forces: np.ndarray) -> np.ndarray:
        """Minimiser of the task cost alone, u [N m], by m batched n_f x n_f solves."""
        jt = state.tip_jacobians[self.rows, :, self.idx]  # (m, n_f, 3) = J_i^T
        H = jt @ jt.transpose(0, 2, 1)
        rhs = jt @ forces[:, :, None]
        weights = [t.weight for t in self.fingertip_tasks]
        if any(w != 1.0 for w in weights):
            w = np.array(weights)[:, None, None]
            H *= w
            rhs *= w
        H += (self.damping_task.weight + self.posture_task.weight) * self._eye
        if self.posture_task.weight > 0:
            target = self.posture_task.compute_error(state, None)
            rhs += self.posture_task.weight * target[self.idx][:, :, None]
        u_blocks = np.linalg.solve(H, rhs)
        self._jt, self._H, self._rhs, self._u_blocks = jt, H, rhs, u_blocks
        self._bounds = None
        self._contact = None
        u = np.empty(self.nv)
        u[self.flat] = u_blocks.ravel()
        return u

    def set_contacts(
        self, state: HandState, fingers: np.ndarray, normals: np.ndarray
    ) -> np.ndarray:
        """Contact blocks D_i of ``fingers`` (k, 3, n_f), kept for :meth:`build`."""
        if self._jt is None:
            raise InvalidInput("call unconstrained() first")
        jac = self._jt[fingers].transpose(0, 2, 1)
        blocks = contact_blocks(jac, *self.contact_options)
        C, b = self.friction_cone.force_rows(normals)
        self._contact = (tuple(int(i) for i in fingers), blocks, C, b)
        return blocks

    def is_feasible(self, state: HandState, u: np.ndarray) -> bool:
        """Whether u (from :meth:`unconstrained`) meets every constraint with zero slack."""
        if (abs(state.h + u) > self.tau_max).any():
            return False
        lower, upper = self.joint_limit.acceleration_bounds(state)
        self._bounds = (lower, upper)
        ddq = np.linalg.solve(state.M, u)
        if (ddq > upper).any() or (ddq < lower).any():
            return False
        if self._contact is not None:
            fingers, blocks, C, b = self._contact
            forces = blocks @ self._u_blocks[list(fingers)]  # (k, 3, 1)
            if ((C @ forces)[:, :, 0] > b).any():
                return False
        return True

    def build(self, state: HandState) -> QPProblem:
        """The step's QP, equal to :func:`~handqp.solvers.build_qp.build_qp` of the set."""
        if self._H is None:
            raise InvalidInput("call unconstrained() first")
        nv = self.nv
        fingers = self._contact[0] if self._contact is not None else ()
        n_rows_friction = self.friction_cone.n_faces + 2
        key = (fingers, n_rows_friction)
        shape = self._shapes.get(key)
        if shape is None:
            shape = _Shape(self, fingers, n_rows_friction)
            self._shapes[key] = shape
        P, q, G, h, lb, ub = shape.P, shape.q, shape.G, shape.h, shape.lb, shape.ub
        P.flat[shape.p_index] = 2.0 * self._H
        weights = (self.joint_limit.slack_weight, self.friction_cone.slack_weight)
        if shape.slack_weights != weights:
            diag = np.full(shape.n - nv, 2.0 * weights[0])
            diag[shape.n_joint_slack :] = 2.0 * weights[1]
            P.flat[shape.slack_diag] = diag
            shape.slack_weights = weights
        q[self.flat] = self._rhs.ravel()
        q *= -2.0
        # joint rows, scaled by M_jj: [S M^-1; -S M^-1] u - s <= [S a_up; -S a_low]
        if self._bounds is None:
            self._bounds = self.joint_limit.acceleration_bounds(state)
        lower, upper = self._bounds
        scale = state.M.diagonal()
        rows = G[:nv, :nv]
        np.multiply(np.linalg.inv(state.M), scale[:, None], out=rows)
        np.negative(rows, out=G[nv : 2 * nv, :nv])
        np.multiply(scale, upper, out=h[:nv])
        np.multiply(scale, lower, out=h[nv : 2 * nv])
        np.negative(h[nv : 2 * nv], out=h[nv : 2 * nv])
        if fingers:
            _, blocks, C, b = self._contact
            G.flat[shape.f_index] = C @ blocks  # (k, rows, n_f)
            if shape.friction_rhs is not b:
                h[2 * nv :] = np.tile(b, len(fingers))
                shape.friction_rhs = b
        np.subtract(-self.tau_max, state.h, out=lb[:nv])
        np.subtract(self.tau_max, state.h, out=ub[:nv])
        return QPProblem(P, q, G, h, lb, ub, n_u=nv, slack_layout=shape.layout)
