r"""BlockQP: the default QP of a hand whose fingers share no joints, assembled fast.

For the default task and constraint set (a :class:`~handqp.tasks.FingertipTask` per
finger, :class:`~handqp.tasks.DampingTask`, :class:`~handqp.tasks.PostureTask`;
:class:`~handqp.constraints.TorqueLimit`, :class:`~handqp.constraints.JointLimit`,
:class:`~handqp.constraints.FrictionCone`) and fingers with disjoint joint sets (the
TriFinger), every term is block diagonal per finger. The stacked products are then
block diagonal by themselves, so BlockQP works on the stacked nv x nv matrices and
lets a few BLAS/LAPACK calls do all fingers at once:

.. math::

    P_{uu} = 2 (J^T W J + (\lambda + w_p) I), \qquad q_u = -2 (J^T W F + w_p e)

in the Cartesian metric (in the joint metric :math:`P_{uu} = 2 (W + w_p I)` and
:math:`q_u = -2 (W u^* + w_p e)` with u* the stacked pseudo-inverse torque),

:math:`M^{-1}` and the contact map :math:`D = (J_c J_c^T + \epsilon_0 I)^{-1} J_c` by
Cholesky solves, the friction rows as one product :math:`\mathrm{blkdiag}(C_i)\, D`.
It writes the same :class:`QPProblem` as :func:`~handqp.solvers.build_qp.build_qp`
(same variables, rows and slack layout) into arrays preallocated per shape, constant
parts (slack columns, slack Hessian, slack bounds) written once. Per step:

1. :meth:`prepare` (the objective, and the contact map while a grasp is held);
2. optionally :meth:`unconstrained` and :meth:`is_feasible`: the unconstrained
   minimiser, which is the QP optimum when it meets every constraint;
3. :meth:`build`.

Measured (benchmarks/step_timing.py): the generic, task-by-task build costs about 2x
this path, and a numpy ``solve``/``inv`` costs several times a direct LAPACK call at
this size, which is why the solves go through ``scipy.linalg.lapack``
(:mod:`handqp.linalg`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import lapack

from handqp.errors import InvalidInput
from handqp.linalg import damped_least_squares, spd_solve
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
    """Preallocated arrays for one set of fingers in contact."""

    def __init__(self, nv: int, m: int, joint_group: np.ndarray, k: int, n_rows: int) -> None:
        n = nv + m + k
        r = 2 * nv + k * n_rows
        self.n, self.r = n, r
        self.P = np.zeros((n, n))
        self.q = np.zeros(n)
        self.G = np.zeros((r, n))
        self.h = np.zeros(r)
        self.lb = np.zeros(n)
        self.ub = np.full(n, np.inf)
        # slack columns: one joint slack per finger, one friction slack per contact
        rows = np.arange(2 * nv)
        self.G[rows, nv + np.concatenate([joint_group, joint_group])] = -1.0
        if k:
            friction_rows = 2 * nv + np.arange(k * n_rows)
            self.G[friction_rows, nv + m + np.repeat(np.arange(k), n_rows)] = -1.0
        self.slack_diag = np.arange(nv, n) * (n + 1)
        self.slack_weights: tuple[float, float] | None = None
        self.friction_rhs: np.ndarray | None = None
        self.layout = {"1:JointLimit": slice(nv, nv + m)}
        if k:
            self.layout["2:FrictionCone"] = slice(nv + m, n)
        # views written every step
        self.P_uu = self.P[:nv, :nv]
        self.q_u = self.q[:nv]
        self.G_upper = self.G[:nv, :nv]
        self.G_lower = self.G[nv : 2 * nv, :nv]
        # (k, rows, nv) view of the friction rows, one block per contact
        self.G_friction = self.G[2 * nv :, :nv].reshape(k, n_rows, nv)
        assert k == 0 or np.shares_memory(self.G_friction, self.G)
        self.h_upper = self.h[:nv]
        self.h_lower = self.h[nv : 2 * nv]
        self.lb_u = self.lb[:nv]
        self.ub_u = self.ub[:nv]


class BlockQP:
    """Fast assembly of the default QP for disjoint fingers (see the module).

    Args:
        hand: the hand; its fingers must have disjoint joint sets covering every
            joint (:meth:`supports`).
        fingertip_tasks, damping_task, posture_task: the tasks (their weights are read
            at every step).
        joint_limit, friction_cone: the constraints (the torque limits are the hand's).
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
            raise InvalidInput("BlockQP needs disjoint fingers covering all joints")
        if [t.finger for t in fingertip_tasks] != list(range(hand.n_fingers)):
            raise InvalidInput("BlockQP needs one FingertipTask per finger, in finger order")
        if len({(t.metric, t.damping) for t in fingertip_tasks}) != 1:
            raise InvalidInput("BlockQP needs the same metric and damping for every FingertipTask")
        self.nv = hand.nv
        self.m = hand.n_fingers
        self.finger_joints = [np.asarray(j) for j in hand.finger_joints]
        self.joint_group = np.empty(self.nv, dtype=int)
        for i, joints in enumerate(hand.finger_joints):
            self.joint_group[joints] = i
        self.tau_max = hand.tau_max.copy()
        self._neg_tau_max = -self.tau_max
        self.fingertip_tasks = fingertip_tasks
        self.damping_task = damping_task
        self.posture_task = posture_task
        self.joint_limit = joint_limit
        self.friction_cone = friction_cone
        self.contact_options = contact_options
        self._eye = {k: np.eye(3 * k) for k in range(1, self.m + 1)}
        self._eye_nv = np.eye(self.nv)
        self._unit_weights = (1.0,) * self.m
        self._diagonal = (np.nan, self._eye_nv)  # (lambda + w_p, (lambda + w_p) I)
        self._joint_hessian: tuple = (None, None, None)  # joint metric: key, H, weights
        self._shapes: dict[tuple[tuple[int, ...], int], _Shape] = {}
        self._friction_rhs: tuple[np.ndarray, np.ndarray] | None = None
        # per-step intermediates, reset by prepare()
        self._H: np.ndarray | None = None
        self._rhs: np.ndarray | None = None
        self._m_inv: np.ndarray | None = None
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._contact: tuple | None = None

    @staticmethod
    def supports(hand: HandModel) -> bool:
        """True when the fingers have disjoint joint sets covering all joints."""
        all_joints = np.concatenate(hand.finger_joints)
        return np.unique(all_joints).size == all_joints.size == hand.nv

    def prepare(
        self,
        state: HandState,
        forces: np.ndarray,
        contacts: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Start a step: the objective, and with ``contacts`` = (fingers, unit normals)
        the contact map and friction rows of those fingers."""
        J = state.jacobian
        weights = tuple(t.weight for t in self.fingertip_tasks)
        w_p = self.posture_task.weight
        diagonal = self.damping_task.weight + w_p
        if self.fingertip_tasks[0].metric == "joint":
            # sum_i w_i ||S_i u - u*_i||^2: H = diag(w per joint), rhs = w u*, where the
            # stacked pseudo-inverse is the per-finger one (J J^T is block diagonal)
            rhs = damped_least_squares(J, forces.ravel(), self.fingertip_tasks[0].damping)
            key = (weights, diagonal)
            if self._joint_hessian[0] != key:
                per_joint = np.empty(self.nv)
                for w, joints in zip(weights, self.finger_joints, strict=True):
                    per_joint[joints] = w
                self._joint_hessian = (key, np.diag(per_joint + diagonal), per_joint)
            H = self._joint_hessian[1]
            if weights != self._unit_weights:
                rhs *= self._joint_hessian[2]
        else:
            JT = J.T
            if weights == self._unit_weights:
                H = JT @ J
                rhs = JT @ forces.ravel()
            else:
                WJ = J * np.repeat(weights, 3)[:, None]
                H = JT @ WJ
                rhs = WJ.T @ forces.ravel()
            if self._diagonal[0] != diagonal:
                self._diagonal = (diagonal, diagonal * self._eye_nv)
            H += self._diagonal[1]
        if w_p > 0:
            rhs += w_p * self.posture_task.compute_error(state, None)
        self._H, self._rhs = H, rhs
        self._m_inv = None
        self._bounds = None
        self._contact = None
        if contacts is not None:
            self._set_contacts(state, *contacts)

    def _set_contacts(self, state: HandState, fingers: np.ndarray, normals: np.ndarray) -> None:
        """D of ``fingers`` (3k, nv) and their friction rows, kept for :meth:`build`."""
        k = len(fingers)
        J = state.jacobian
        if k == self.m:
            Jc = J
        else:
            Jc = state.tip_jacobians[fingers].reshape(3 * k, self.nv)
        eps0, sigma0, eps_sing = self.contact_options
        jjt = Jc @ Jc.T
        jjt.flat[:: 3 * k + 1] += eps0
        _, inverse, info = lapack.dposv(jjt, self._eye[k])
        # lambda_min(J_i J_i^T + eps_0 I) >= 1 / ||inverse_i||_F for every block, and the
        # stacked norm bounds each block's: when it clears sigma_0^2 (the usual case) no
        # finger needs the variable damping and D is the stacked product.
        if info == 0 and np.vdot(inverse, inverse) * sigma0**4 <= 1.0:
            D = inverse @ Jc
        else:  # near a singular finger: per-finger variable damping (ContactMap's rule)
            D = np.zeros((3 * k, self.nv))
            for row, i in enumerate(fingers.tolist()):
                idx = self.finger_joints[i]
                block = contact_blocks(state.tip_jacobians[i][:, idx][None], *self.contact_options)
                D[3 * row : 3 * row + 3, idx] = block[0]
        C, b = self.friction_cone.force_rows(normals)
        cached = self._friction_rhs
        if cached is None or cached[0] is not b or cached[1].size != k * b.size:
            cached = (b, np.tile(b, k))
            self._friction_rhs = cached
        self._contact = (tuple(fingers.tolist()), D.reshape(k, 3, self.nv), C, cached[1])

    def unconstrained(self) -> np.ndarray:
        """Minimiser of the step's task cost alone, u [N m] (after :meth:`prepare`)."""
        if self._H is None:
            raise InvalidInput("call prepare() first")
        return spd_solve(self._H, self._rhs)

    def _mass_inverse(self, state: HandState) -> np.ndarray:
        if self._m_inv is None:
            self._m_inv = spd_solve(state.M, self._eye_nv)
        return self._m_inv

    def _acceleration_bounds(self, state: HandState) -> tuple[np.ndarray, np.ndarray]:
        if self._bounds is None:
            self._bounds = self.joint_limit.acceleration_bounds(state)
        return self._bounds

    def is_feasible(self, state: HandState, u: np.ndarray) -> bool:
        """Whether u meets every constraint of the step with zero slack."""
        if (abs(state.h + u) > self.tau_max).any():
            return False
        lower, upper = self._acceleration_bounds(state)
        ddq = self._mass_inverse(state) @ u
        if (ddq > upper).any() or (ddq < lower).any():
            return False
        if self._contact is not None:
            _, D, C, rhs = self._contact
            # per contact: C_i (D_i u), with D_i the (3, nv) rows of contact i
            if ((C @ (D @ u)[:, :, None]).ravel() > rhs).any():
                return False
        return True

    def build(self, state: HandState) -> QPProblem:
        """The step's QP, equal to :func:`~handqp.solvers.build_qp.build_qp` of the set."""
        if self._H is None:
            raise InvalidInput("call prepare() first")
        nv = self.nv
        contact = self._contact
        fingers = contact[0] if contact is not None else ()
        n_rows_friction = self.friction_cone.n_faces + 2
        key = (fingers, n_rows_friction)
        shape = self._shapes.get(key)
        if shape is None:
            shape = _Shape(nv, self.m, self.joint_group, len(fingers), n_rows_friction)
            self._shapes[key] = shape
        np.multiply(self._H, 2.0, out=shape.P_uu)
        weights = (self.joint_limit.slack_weight, self.friction_cone.slack_weight)
        if shape.slack_weights != weights:
            diag = np.full(shape.n - nv, 2.0 * weights[0])
            diag[self.m :] = 2.0 * weights[1]
            shape.P.flat[shape.slack_diag] = diag
            shape.slack_weights = weights
        np.multiply(self._rhs, -2.0, out=shape.q_u)
        # joint rows, scaled by M_jj: [S M^-1; -S M^-1] u - s <= [S a_up; -S a_low]
        lower, upper = self._acceleration_bounds(state)
        scale = state.M.diagonal()
        np.multiply(self._mass_inverse(state), scale[:, None], out=shape.G_upper)
        np.negative(shape.G_upper, out=shape.G_lower)
        np.multiply(scale, upper, out=shape.h_upper)
        np.multiply(scale, lower, out=shape.h_lower)
        np.negative(shape.h_lower, out=shape.h_lower)
        if contact is not None:
            _, D, C, rhs = contact
            np.matmul(C, D, out=shape.G_friction)  # (k, rows, 3) @ (k, 3, nv)
            if shape.friction_rhs is not rhs:
                shape.h[2 * nv :] = rhs
                shape.friction_rhs = rhs
        np.subtract(self._neg_tau_max, state.h, out=shape.lb_u)
        np.subtract(self.tau_max, state.h, out=shape.ub_u)
        return QPProblem(
            shape.P,
            shape.q,
            shape.G,
            shape.h,
            shape.lb,
            shape.ub,
            n_u=nv,
            slack_layout=shape.layout,
        )
