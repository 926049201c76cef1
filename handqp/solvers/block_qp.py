r"""BlockQP: the default QP of a hand whose fingers share no joints, assembled fast.

For the default task and constraint set (a :class:`~handqp.tasks.FingertipTask` per
finger, :class:`~handqp.tasks.DampingTask`, :class:`~handqp.tasks.PostureTask`;
:class:`~handqp.constraints.TorqueLimit`, :class:`~handqp.constraints.JointLimit`,
:class:`~handqp.constraints.FrictionCone`) and fingers with disjoint joint sets (the
TriFinger), every term is block diagonal per finger: each finger's tip rows of J touch
only its own joints, so the objective, M^-1 and the contact map decompose per finger
without any index bookkeeping:

.. math::

    P_{uu} = 2 (J^T W J + (\lambda + w_p) I), \qquad q_u = -2 (J^T W F + w_p e)

in the Cartesian metric (in the joint metric :math:`P_{uu} = 2 (W + w_p I)` and
:math:`q_u = -2 (W u^* + w_p e)` with u* the per-finger pseudo-inverse torque),
:math:`M^{-1}` and the contact map :math:`D_c = (J_c J_c^T + \epsilon_c I)^{-1} J_c` by
Cholesky factorisations, the friction rows :math:`C_c D_c` per contact.
It writes the same :class:`QPProblem` as :func:`~handqp.solvers.build_qp.build_qp`
(same variables, rows and slack layout) into arrays preallocated per shape, constant
parts (slack columns, slack Hessian, slack bounds) written once, the per-step parts by
one compiled function (:func:`~handqp.solvers.block_kernel.assemble`). Per step:

1. :meth:`prepare`: the whole QP of the step (with ``contacts``, the friction rows);
2. optionally :meth:`unconstrained` and :meth:`is_feasible`: the unconstrained
   minimiser, which is the QP optimum when it meets every constraint;
3. :meth:`build`: the :class:`QPProblem` over those arrays.

With the compiled solver the three are one compiled call instead
(:func:`~handqp.solvers.block_kernel.solve_step`, which
:class:`~handqp.control.qp_controller.QPInnerMap` makes with :meth:`step_plan`).

Measured (benchmarks/step_timing.py): the generic, task-by-task build costs about 6x
this path; a numpy assembly of the same stacked products (this module's previous
version, some 40 numpy and LAPACK calls) cost about 4x the compiled one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.errors import InvalidInput
from handqp.linalg import spd_solve
from handqp.solvers.block_kernel import (
    INVALID_SHAPE,
    OK,
    assemble,
    pack_parameters,
    qp_size,
    step_layout,
)
from handqp.solvers.qp_problem import QPProblem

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

    def __init__(
        self,
        nv: int,
        m: int,
        joint_group: np.ndarray,
        fingers: tuple[int, ...],
        n_rows: int,
        offsets: np.ndarray,
    ) -> None:
        k = len(fingers)
        self.fingers = np.array(fingers, dtype=np.int64)
        # the compiled step's layout: its sizes and integer workspace in one array, the
        # QP's arrays (P, q, G, h, lb, ub) and the solver's workspace in another
        self.ints, n, r, total, scratch, joints = step_layout(
            offsets, n_rows - 2, self.fingers, joint_group, m
        )
        self.n, self.r = n, r
        size = qp_size(n, r)
        self.floats = np.zeros(total)
        self.buffer = self.floats[:size]
        # assemble's workspace, where the compiled step keeps it
        self.scratch = self.floats[scratch]
        self.joints = self.ints[joints]
        o = n * n
        self.P = self.buffer[:o].reshape(n, n)
        self.q = self.buffer[o : o + n]
        self.G = self.buffer[o + n : o + n + r * n].reshape(r, n)
        o += n + r * n
        self.h = self.buffer[o : o + r]
        self.lb = self.buffer[o + r : o + r + n]
        self.ub = self.buffer[o + r + n :]
        self.ub[:] = np.inf
        # slack columns: one joint slack per finger, one friction slack per contact
        rows = np.arange(2 * nv)
        self.G[rows, nv + np.concatenate([joint_group, joint_group])] = -1.0
        if k:
            friction_rows = 2 * nv + np.arange(k * n_rows)
            self.G[friction_rows, nv + m + np.repeat(np.arange(k), n_rows)] = -1.0
        self.slack_diag = np.arange(nv, n) * (n + 1)
        self.slack_weights: tuple[float, float] | None = None
        layout = {"1:JointLimit": slice(nv, nv + m)}
        if k:
            layout["2:FrictionCone"] = slice(nv + m, n)
        # views written every step
        self.P_uu = self.P[:nv, :nv]
        self.q_u = self.q[:nv]
        self.G_u = self.G[:, :nv]
        self.lb_u = self.lb[:nv]
        self.ub_u = self.ub[:nv]
        self.problem = QPProblem(
            self.P, self.q, self.G, self.h, self.lb, self.ub, n_u=nv, slack_layout=layout
        )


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
        self._forces_shape = (self.m, 3)
        self.finger_joints = [np.asarray(j) for j in hand.finger_joints]
        self.joint_group = np.empty(self.nv, dtype=np.int64)
        for i, joints in enumerate(hand.finger_joints):
            self.joint_group[joints] = i
        self.tau_max = hand.tau_max.copy()
        self.fingertip_tasks = fingertip_tasks
        self.damping_task = damping_task
        self.posture_task = posture_task
        self.joint_limit = joint_limit
        self.friction_cone = friction_cone
        self.contact_options = np.array(contact_options, dtype=float)
        self._weights: tuple = (None, None, None)  # key, per finger, per joint
        self._parameters: tuple = (None, None, None)  # key, constants, packed
        self._zero_rhs = np.zeros(self.nv)
        self._no_fingers = np.zeros(0, dtype=np.int64)
        self._no_normals = np.zeros((0, 3))
        self._shapes: dict[tuple[tuple[int, ...], int], _Shape] = {}
        self._all_fingers = tuple(range(self.m))
        self._state_shape = (hand._state_size,)
        self._state_offsets = np.array(hand._state_offsets, dtype=np.int64)
        self._contact_key: tuple | None = None  # (fingers given, as int64, as tuple)
        self._shape: _Shape | None = None  # the step's, set by prepare()
        self._warm_up(hand)

    def _warm_up(self, hand: HandModel) -> None:
        """Load (or compile, the first time after installation) the compiled assembly
        now, at the default pose, rather than inside the first control step."""
        state = hand.state(hand.q_default, np.zeros(hand.nv))
        forces = np.zeros((self.m, 3))
        normals = np.tile([0.0, 0.0, 1.0], (self.m, 1))
        self.prepare(state, forces, (np.arange(self.m), normals))
        self._shape = None

    @staticmethod
    def supports(hand: HandModel) -> bool:
        """True when the fingers have disjoint joint sets covering all joints."""
        all_joints = np.concatenate(hand.finger_joints)
        return np.unique(all_joints).size == all_joints.size == hand.nv

    def _finger_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """The fingertip weights per finger and per joint (cached while unchanged)."""
        key = tuple([t.weight for t in self.fingertip_tasks])
        if self._weights[0] != key:
            per_joint = np.empty(self.nv)
            for w, joints in zip(key, self.finger_joints, strict=True):
                per_joint[joints] = w
            self._weights = (key, np.array(key, dtype=float), per_joint)
        return self._weights[1], self._weights[2]

    def _packed_parameters(self) -> np.ndarray:
        """The step's constant parameters of the compiled assembly, packed
        (:func:`~handqp.solvers.block_kernel.pack_parameters`), read from the tasks and
        constraints at every step and repacked only when one of them changed."""
        task = self.fingertip_tasks[0]
        cone = self.friction_cone
        key = (
            tuple([t.weight for t in self.fingertip_tasks]),
            self.damping_task.weight,
            self.posture_task.weight,
            task.damping,
            task.metric,
            cone.friction,
            cone.margin,
            cone.n_faces,
            cone.f_min,
            cone.f_max,
        )
        constants = self.joint_limit.constants
        cached = self._parameters
        if cached[0] == key and cached[1] is constants:
            return cached[2]
        tip_weights, joint_weights = self._finger_weights()
        cos, sin = cone.face_angles
        packed = pack_parameters(
            tip_weights,
            joint_weights,
            key[1] + key[2],
            task.damping,
            task.metric == "joint",
            *constants,
            self.tau_max,
            cos,
            sin,
            cone.slope,
            cone.bounds(),
            self.contact_options,
        )
        self._parameters = (key, constants, packed)
        return packed

    def _get_shape(self, fingers: tuple[int, ...], n_rows: int) -> _Shape:
        key = (fingers, n_rows)
        shape = self._shapes.get(key)
        if shape is None:
            shape = _Shape(self.nv, self.m, self.joint_group, fingers, n_rows, self._state_offsets)
            self._shapes[key] = shape
        weights = (self.joint_limit.slack_weight, self.friction_cone.slack_weight)
        if shape.slack_weights != weights:
            diag = np.full(shape.n - self.nv, 2.0 * weights[0])
            diag[self.m :] = 2.0 * weights[1]
            shape.P.flat[shape.slack_diag] = diag
            shape.slack_weights = weights
        return shape

    def prepare(
        self,
        state: HandState,
        forces: np.ndarray,
        contacts: tuple[np.ndarray, np.ndarray] | None = None,
        external_torque: np.ndarray | None = None,
    ) -> None:
        """Assemble the step's QP; with ``contacts`` = (fingers, normals) the friction
        rows of those fingers (normals of any non-zero length, one row per finger);
        ``external_torque``: the measured joint torque of the contacts of the
        joint-limit rows (nv,) [N m] (:meth:`JointLimit.external_torque`), or None.

        Raises:
            InvalidInput: M or a tip's J J^T is not numerically positive definite
                (for instance a non-finite state).
        """
        self._shape = None
        n_rows = self.friction_cone.n_faces + 2
        if contacts is None:
            fingers, normals, key = self._no_fingers, self._no_normals, ()
        else:
            fingers, normals = contacts
            cached = self._contact_key
            if cached is not None and cached[0] is fingers:
                fingers, key = cached[1], cached[2]
            else:
                given = fingers
                fingers = np.asarray(fingers, dtype=np.int64)
                key = tuple(fingers.tolist())
                self._contact_key = (given, fingers, key)
            if normals.shape != (len(key), 3):
                raise InvalidInput(f"need one normal per finger in contact, got {normals.shape}")
        params = self._packed_parameters()
        shape = self._get_shape(key, n_rows)
        extra = self.posture_term(state) if self.posture_task.weight > 0 else self._zero_rhs
        if (
            type(forces) is not np.ndarray
            or forces.dtype != np.float64
            or forces.shape != self._forces_shape
            or not forces.flags.c_contiguous
        ):
            forces = np.ascontiguousarray(forces, dtype=float).reshape(self._forces_shape)
        if normals.dtype != np.float64 or not normals.flags.c_contiguous:
            normals = np.ascontiguousarray(normals, dtype=float)
        status = assemble(
            state.jacobian,
            state.M,
            state.h,
            state.q,
            state.dq,
            forces,
            extra,
            self._zero_rhs if external_torque is None else external_torque,
            fingers,
            normals,
            self.joint_group,
            params,
            self.friction_cone.n_faces,
            shape.P_uu,
            shape.q_u,
            shape.G_u,
            shape.h,
            shape.lb_u,
            shape.ub_u,
            shape.scratch,
            shape.joints,
        )
        if status != OK:
            if status == INVALID_SHAPE:  # not from a user's input: this class's own bug
                raise RuntimeError("BlockQP's assembly workspace is too small")
            raise InvalidInput("M or a tip's J J^T is not numerically positive definite")
        self._shape = shape

    def step_plan(self) -> tuple:
        """What the compiled step (:func:`~handqp.solvers.block_kernel.solve_step`:
        assembly, solve and clipped command in one call) reads besides the step's own
        inputs, in one tuple, valid while :func:`~handqp.revision.revision` stays put:
        (the shape of a HandState's flat array, (layout, n, ints, floats) with no
        finger in contact and with every finger in contact, the packed parameters,
        whether the posture task is on (then its term is :meth:`posture_term`), zeros
        (nv,), an empty (0, 3) array of normals, nv). The step's x has n entries; it
        writes its QP into the layout's arrays, which :meth:`build` gives once the
        caller calls :meth:`stepped` with that layout."""
        n_rows = self.friction_cone.n_faces + 2
        free = self._get_shape((), n_rows)
        grasp = self._get_shape(self._all_fingers, n_rows)
        return (
            self._state_shape,
            (free, free.n, free.ints, free.floats),
            (grasp, grasp.n, grasp.ints, grasp.floats),
            self._packed_parameters(),
            self.posture_task.weight > 0,
            self._zero_rhs,
            self._no_normals,
            self.nv,
        )

    def stepped(self, layout: _Shape | None) -> None:
        """Record that the compiled step wrote its QP into ``layout`` (None: it did
        not), so that :meth:`build` gives that QP."""
        self._shape = layout

    def posture_term(self, state: HandState) -> np.ndarray:
        """The posture task's term r = w_p e of the objective (nv,)."""
        return self.posture_task.weight * self.posture_task.compute_error(state, None)

    def _current(self) -> _Shape:
        if self._shape is None:
            raise InvalidInput("call prepare() first")
        return self._shape

    def unconstrained(self) -> np.ndarray:
        """Minimiser of the step's task cost alone, u [N m] (after :meth:`prepare`)."""
        shape = self._current()
        return spd_solve(shape.P_uu, -shape.q_u)

    def is_feasible(self, state: HandState, u: np.ndarray) -> bool:
        """Whether u meets every constraint of the step with zero slack."""
        shape = self._current()
        if (u < shape.lb_u).any() or (u > shape.ub_u).any():
            return False
        return not (shape.G_u @ u > shape.h).any()

    def build(self, state: HandState) -> QPProblem:
        """The step's QP, equal to :func:`~handqp.solvers.build_qp.build_qp` of the set.

        Its arrays are this BlockQP's, rewritten by the next :meth:`prepare`
        (:meth:`QPProblem.copy` keeps one).
        """
        return self._current().problem
