r"""QPInnerMap: the inner map F -> tau as a quadratic program.

.. math::

    \min_{u, s \ge 0} \; \sum_i w_i \, T_i(u) + \lambda_c \|u\|^2
        + w_p \|u - u_{posture}\|^2 + w_o \|G D u - w_{des}\|^2 + \rho \|s\|^2

with the seed's fingertip term :math:`T_i` in the joint metric (default,
:math:`\|S_i u - u^*_i\|^2`, u*_i the seed's torque of finger i) or the Cartesian one
(:math:`\|J_i u - F_i\|^2` with the damping :math:`\lambda_c = \lambda`), see
:class:`~handqp.tasks.FingertipTask`,
subject to the torque limits (hard bounds), the joint limits at torque level (soft)
and, while a grasp is held, the friction pyramids and normal-force bounds of the
contact forces f = D u (soft). The command is tau = h + u.

With no constraint active the minimiser is the seed's damped pseudo-inverse
(:class:`~handqp.control.pseudo_inverse.PseudoInverseInnerMap`); the map can first
compute that unconstrained minimiser in closed form and return it when it
satisfies every constraint (it is then the QP optimum; ``closed_form_first``). A
failing backend gives the clipped closed form with ``fallback=True``.

How a step is assembled: on a hand whose fingers share no joint, the default tasks
and constraints are written by their kernels, composed in
:func:`~handqp.solvers.qp_step.assemble`; every other task or constraint (the object
wrench and contact-force tasks, and any added through ``tasks`` and ``constraints``)
contributes through its class methods (``compute_objective``, ``compute``), added to
the same QP (:func:`~handqp.solvers.qp_step.add_terms`). With the default solver the
assembly, the solve and the clip are one compiled call. On other hands every term goes
through :func:`~handqp.solvers.build_qp.build_qp`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from time import perf_counter
from typing import NamedTuple

import numpy as np

from handqp.constraints.constraint import Constraint, active_rows
from handqp.constraints.friction_cone import FrictionCone
from handqp.constraints.joint_limit import JointLimit
from handqp.constraints.torque_limit import TorqueLimit
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import Status, TorqueResult
from handqp.control.pseudo_inverse import damped_pseudo_inverse_torque
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.rrc import world
from handqp.solvers.backend import QPBackend
from handqp.solvers.build_qp import QPWorkspace, build_qp
from handqp.solvers.default_qp import DefaultQP
from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_result import QPResult
from handqp.solvers.qp_step import (
    QPTerms,
    add_terms,
    assemble,
    clip_command,
    contact_fingers,
    qp_shape,
    solve_step,
    solve_step_with_terms,
)
from handqp.solvers.registry import get_backend
from handqp.solvers.status import SolveStatus
from handqp.tasks.contact_force_task import ContactForceTask
from handqp.tasks.contact_map import ContactMap
from handqp.tasks.damping_task import DampingTask
from handqp.tasks.fingertip_task import FingertipTask
from handqp.tasks.object_wrench_task import ObjectWrenchTask
from handqp.tasks.posture_task import PostureTask
from handqp.tasks.task import Task, check_weight

__all__ = ["QPInnerMap"]


class _StepTerms(NamedTuple):
    """What a step of the default QP reads beside the state and the forces.

    Attributes:
        normals: the command's contact normals (m, 3) while a grasp is held and the
            grasp term is on, else (0, 3).
        external_torque: tau_ext of the joint-limit rows (nv,) [N m] (zeros: none).
        posture_error: the posture task's e (nv,) [N m] (zeros while it is off).
        extra: the other tasks' and constraints' :class:`~handqp.solvers.qp_step.QPTerms`,
            or None.
        n_slack: slack variables of ``extra``.
        layout: their slack blocks, by constraint name (columns after the default QP's).
    """

    normals: np.ndarray
    external_torque: np.ndarray
    posture_error: np.ndarray
    extra: QPTerms | None = None
    n_slack: int = 0
    layout: dict | None = None


class QPInnerMap:
    """The QP inner map; same ``torque(state, command)`` interface as the pseudo-inverse.

    Args:
        hand: the hand (limits, finger joints).
        solver: backend name ("goldfarb-idnani", the default; "daqp", "proxsuite",
            "osqp" or a qpsolvers name) or a :class:`~handqp.solvers.backend.QPBackend`.
            With "goldfarb-idnani" a step is one compiled call
            (:func:`~handqp.solvers.qp_step.solve_step`).
        damping: the seed's lambda (1e-6): in the pseudo-inverse of the joint-metric
            fingertip tasks, or the weight of the :class:`~handqp.tasks.DampingTask`
            with the Cartesian metric.
        metric: metric of the :class:`~handqp.tasks.FingertipTask`: "joint" (the
            torque-space distance to the seed's torque; the default) or "cartesian"
            (``||J_i u - F_i||^2``). Same minimiser; see the task.
        fingertip_weight: weight w_i of every :class:`~handqp.tasks.FingertipTask`.
        posture_weight: weight of the :class:`~handqp.tasks.PostureTask` (0: off).
        posture_reference: its q_ref [rad] (default ``hand.q_default``).
        wrench_weight: weight of the :class:`~handqp.tasks.ObjectWrenchTask` while a
            grasp is held (0: off).
        object_mass: the object's mass for the wrench task [kg].
        contact_force_weight: weight of the :class:`~handqp.tasks.ContactForceTask`
            while a grasp is held (0: off).
        friction: mu of the :class:`~handqp.constraints.FrictionCone`.
        n_faces: faces of the friction pyramid.
        grasp_term: switch the grasp term (friction and normal-force rows, and the
            contact tasks) on while a grasp is held; False only for ablations.
        f_min, f_max: normal-force bounds [N].
        horizon: horizon T of the :class:`~handqp.constraints.JointLimit` [s].
        joint_margin: the JointLimit rows keep the joints this far inside their
            position limits [rad].
        joint_braking: the fraction of the torque limit the JointLimit rows count on to
            brake a joint before its limit (:class:`~handqp.constraints.JointLimit`
            ``braking``; ``inf``: no braking bound).
        measured_forces: the joint-limit rows predict the joint accelerations with the
            measured joint torque of the contacts (``command.contact_torque``, else J^T
            ``command.tip_forces``) as well as the torque; False: contact-free
            prediction (see :class:`~handqp.constraints.JointLimit`).
        slack_weight: penalty weight of the joint-limit rows' slack [1/(N m)^2].
        friction_slack_weight: penalty weight of the friction and normal-force rows'
            slack [1/N^2]: soft rows by default, 1 N of violation costing what 0.1 N m
            of torque change costs; the joint limits weigh far more (1e5), so where the
            two conflict the QP gives up squeeze, not joint range.
        contact_damping: epsilon [m^2] of the contact map D.
        closed_form_first: first compute the unconstrained minimiser and return it
            when it is feasible (exact; off by default).
        block_structure: compose the default terms' kernels
            (:class:`~handqp.solvers.default_qp.DefaultQP`) when the hand allows it
            (False: :func:`~handqp.solvers.build_qp.build_qp` of the class methods).
        tasks, constraints: extra tasks and constraints added to the defaults.
        slack_tolerance: a step whose joint-limit rows needed more slack than this [N m]
            reports the status ``Status.SLACK`` (e.g. joints outside their limits).

    Why these defaults: ``docs/guides/qp_defaults.md``.

    Attributes:
        stats: counters: steps, qp_solves, fallbacks, final_clips.
    """

    def __init__(
        self,
        hand: HandModel,
        solver: str | QPBackend = "goldfarb-idnani",
        *,
        damping: float = 1e-6,
        metric: str = "joint",
        fingertip_weight: float = 1.0,
        posture_weight: float = 0.0,
        posture_reference: Sequence[float] | np.ndarray | None = None,
        wrench_weight: float = 0.0,
        object_mass: float = world.CUBE_MASS,
        contact_force_weight: float = 0.0,
        friction: float = world.TIP_CUBE_FRICTION,
        n_faces: int = 8,
        f_min: float = 0.3,
        f_max: float = 5.0,
        horizon: float = 0.005,
        measured_forces: bool = True,
        joint_margin: float = 0.002,
        joint_braking: float = 0.5,
        slack_weight: float = 1e5,
        friction_slack_weight: float = 1e-2,
        contact_damping: float = 1e-10,
        grasp_term: bool = True,
        closed_form_first: bool = False,
        block_structure: bool = True,
        tasks: Sequence[Task] = (),
        constraints: Sequence[Constraint] = (),
        slack_tolerance: float = 1e-6,
    ) -> None:
        self.hand = hand
        # anything but a QPBackend goes through get_backend, which names the valid solvers
        self.backend = solver if isinstance(solver, QPBackend) else get_backend(solver)
        self.damping = check_weight(damping, "damping")
        self.metric = metric
        self.fingertip_tasks = [
            FingertipTask(
                i, fingertip_weight, metric=metric, joints=hand.finger_joints[i], damping=damping
            )
            for i in range(hand.n_fingers)
        ]
        # The joint metric carries lambda inside the tasks; a joint that moves no tip (or
        # zero fingertip weights) would leave the Hessian singular, so it then keeps the
        # damping task.
        covered = np.unique(np.concatenate(hand.finger_joints)).size == hand.nv
        regular = metric == "joint" and covered and fingertip_weight > 0
        self.damping_task = DampingTask(0.0 if regular else damping)
        q_ref = hand.q_default if posture_reference is None else posture_reference
        self.posture_task = PostureTask(q_ref, weight=posture_weight)
        self.wrench_task = ObjectWrenchTask(wrench_weight, object_mass=object_mass)
        self.contact_force_task = ContactForceTask(contact_force_weight)
        self.extra_tasks: tuple[Task, ...] = tuple(tasks)
        """The tasks added to the defaults."""
        self.torque_limit = TorqueLimit(hand)
        self.joint_limit = JointLimit(
            hand,
            horizon=horizon,
            slack_weight=slack_weight,
            measured_forces=measured_forces,
            margin=joint_margin,
            braking=joint_braking,
        )
        self.friction_cone = FrictionCone(
            friction=friction,
            n_faces=n_faces,
            f_min=f_min,
            f_max=f_max,
            slack_weight=friction_slack_weight,
        )
        self.extra_constraints: tuple[Constraint, ...] = tuple(constraints)
        """The constraints added to the defaults."""
        if not np.isfinite(contact_damping) or contact_damping < 0:
            raise InvalidInput(f"contact_damping must be finite and >= 0, got {contact_damping}")
        self.contact_damping = float(contact_damping)
        self.closed_form_first = bool(closed_form_first)
        self.grasp_term = bool(grasp_term)
        self.slack_tolerance = check_weight(slack_tolerance, "slack_tolerance")
        self.workspace = QPWorkspace()
        self._last: QPResult | tuple | None = None
        self._last_inputs: tuple | None = None
        self.stats = {"steps": 0, "qp_solves": 0, "fallbacks": 0, "final_clips": 0}
        self._forces_shape = (hand.n_fingers, 3)
        self._no_normals = np.zeros((0, 3))
        # the joints of each set of fingers in contact (contact_map)
        self._contact_joints: dict[tuple[int, ...], tuple[np.ndarray, ...]] = {}
        self._zeros = np.zeros(hand.nv)
        # the empty terms (only ever read): no rows, no slack, bounds -inf and +inf
        nv = hand.nv
        self._no_terms = QPTerms(
            H=np.zeros((nv, nv)),
            c=self._zeros,
            G=np.zeros((0, nv)),
            h=np.zeros(0),
            slack_index=np.zeros(0, dtype=np.int64),
            slack_weights=np.zeros(0),
            lb=np.full(nv, -np.inf),
            ub=np.full(nv, np.inf),
        )
        self.default: DefaultQP | None = None
        if block_structure and DefaultQP.supports(hand):
            self.default = DefaultQP(
                hand,
                self.fingertip_tasks,
                self.damping_task,
                self.posture_task,
                self.joint_limit,
                self.friction_cone,
                self.torque_limit,
                self.contact_damping,
                self.backend if isinstance(self.backend, GoldfarbIdnaniBackend) else None,
            )
        self._warm_up()

    def _warm_up(self) -> None:
        """Load (or compile, the first time after installation) the compiled step now,
        at the default pose with and without contacts, rather than inside the first
        control steps."""
        hand = self.hand
        state = hand.state(hand.q_default, np.zeros(hand.nv))
        normals = np.tile([0.0, 0.0, 1.0], (hand.n_fingers, 1))
        for grasp in (True, False):
            command = CartesianCommand(
                forces=np.zeros(self._forces_shape),
                grasp_held=grasp,
                contact_normals=normals,
                contact_torque=np.zeros(hand.nv),
            )
            self.torque(state, command)
        self.stats.update(steps=0, qp_solves=0, fallbacks=0, final_clips=0)
        self.last_result = None
        self._last_inputs = None

    @property
    def tasks(self) -> list[Task]:
        """All tasks, in assembly order."""
        return [
            *self.fingertip_tasks,
            self.damping_task,
            self.posture_task,
            self.wrench_task,
            self.contact_force_task,
            *self.extra_tasks,
        ]

    @property
    def constraints(self) -> list[Constraint]:
        """All constraints, in assembly order."""
        return [self.torque_limit, self.joint_limit, self.friction_cone, *self.extra_constraints]

    def _fused(self) -> bool:
        """Whether the step is the one compiled call of the default solver."""
        return (
            self.default is not None
            and type(self.backend) is GoldfarbIdnaniBackend
            and not self.closed_form_first
            and self.joint_limit.soft
            and self.friction_cone.soft
        )

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Map the command to a torque; never raises (failures fall back, see the class)."""
        stats = self.stats
        stats["steps"] += 1
        self._last = None
        self._last_inputs = (state, command)
        try:
            forces = command.forces
            if (
                type(forces) is not np.ndarray
                or forces.dtype != np.float64
                or forces.shape != self._forces_shape
                or not forces.flags.c_contiguous
            ):
                forces = np.ascontiguousarray(forces, dtype=float).reshape(self._forces_shape)
            if self.default is None:
                return self._general(state, command, forces)
            if not self._fused():
                terms = self._step_terms(state, command)
                return self._assembled(state, command, forces, terms)
            # the compiled step checks the inputs' finiteness
            terms = self._step_terms(state, command, check_finite=False)
            settings = self.default.compiled()
            nv = state.q.shape[0]
            x, tau = np.empty(nv + 2 * forces.shape[0] + terms.n_slack), np.empty(nv)
            start = perf_counter()
            inputs = _step_inputs(state, forces, terms.normals, terms)
            if terms.extra is None:
                answer = solve_step(settings, inputs, x, tau)
            else:
                answer = solve_step_with_terms(settings, inputs, tuple(terms.extra), x, tau)
            status, k, code, iterations, objective, slack, joint_slack, excess = answer
            solve_time = perf_counter() - start
            if status != _OK:
                if status == SolveStatus.NOT_POSITIVE_DEFINITE:
                    reason = "M or a tip's J J^T is not positive definite"
                else:
                    reason = "non-finite command.forces or command.contact_torque"
                return self.fallback(state, command, reason)
            stats["qp_solves"] += 1
            n = state.q.shape[0] + forces.shape[0] + k + terms.n_slack
            self._last = (x, n, code, objective, slack, iterations, solve_time)
            if code != _OK:
                message = SolveStatus(code).message
                return self.fallback(state, command, f"{self.backend.name}: {message}")
            return self._step_result(state, command, tau, excess, slack, joint_slack, solve_time)
        except Exception as err:  # the control loop must never see an exception
            return self.fallback(state, command, f"{type(err).__name__}: {err}")

    def problem(self, state: HandState, command: CartesianCommand) -> QPProblem:
        """The QP of a step at ``state`` for ``command`` (what :meth:`torque` solves).

        Raises:
            InvalidInput: the command or state cannot give a QP.
        """
        forces = np.ascontiguousarray(command.forces, dtype=float)
        if forces.shape != self._forces_shape or not np.isfinite(forces).all():
            raise InvalidInput(f"command.forces must be finite with shape {self._forces_shape}")
        if self.default is None:
            contacts = self.contact_map(state, command) if self.grasp_term else None
            return build_qp(state, command, self.tasks, self.constraints, contacts)
        return self._problem(state, forces, self._step_terms(state, command))

    def last_problem(self) -> QPProblem | None:
        """The QP of the last :meth:`torque` step (rebuilt), or None before the first."""
        if self._last_inputs is None:
            return None
        return self.problem(*self._last_inputs)

    @property
    def last_result(self) -> QPResult | None:
        """The backend's :class:`~handqp.solvers.qp_result.QPResult` of the last step,
        or None when no QP was solved (built when read)."""
        last = self._last
        if last is None or isinstance(last, QPResult):
            return last
        x, n, code, objective, slack, iterations, solve_time = last
        x = x[:n].copy()
        found = code == SolveStatus.OK
        self._last = QPResult(
            found,
            x if found else np.full(x.shape[0], np.nan),
            self.hand.nv,
            SolveStatus(code).message,
            self.backend.name,
            objective,
            slack,
            iterations,
            0.0,
            solve_time,
        )
        return self._last

    @last_result.setter
    def last_result(self, result: QPResult | None) -> None:
        self._last = result

    def fallback(self, state: HandState, command: CartesianCommand, reason: str) -> TorqueResult:
        """The step's fallback: the clipped closed form of the seed (zero torque if that
        is not finite), counted in ``stats["fallbacks"]``, with ``reason`` as detail."""
        self.stats["fallbacks"] += 1
        forces = np.asarray(command.forces, dtype=float)
        raw = state.h.copy()
        if forces.shape == self._forces_shape and np.isfinite(forces).all():
            try:
                u = damped_pseudo_inverse_torque(state.jacobian, forces, self.damping)
            except np.linalg.LinAlgError:
                u = np.zeros(self.hand.nv)
            if np.isfinite(u).all():
                raw += u
        tau = self.hand.clip_torque(raw) if np.isfinite(raw).all() else np.zeros(self.hand.nv)
        return TorqueResult(
            tau=tau,
            status=Status.FALLBACK,
            clipped=bool(np.any(tau != raw)),
            fallback=True,
            detail=reason,
        )

    def contact_map(
        self,
        state: HandState,
        command: CartesianCommand,
        normals: np.ndarray | None = None,
    ) -> ContactMap | None:
        """The contact map of the fingers in contact while a grasp is held, else None.

        A finger is in contact when its row of ``command.contact_normals`` is finite and
        non-zero; its point is the row of ``command.contact_points`` (or its tip). D, the
        points and the unit normals are computed when a task or constraint first reads
        them. ``normals``: the step's checked contact normals when the caller has them.
        """
        if normals is None:
            normals = self._normals(command)
        fingers = contact_fingers(normals)
        if fingers.shape[0] == 0:
            return None
        listed = tuple(fingers.tolist())
        joints = self._contact_joints.get(listed)
        if joints is None:  # at most 2^m keys
            joints = tuple(self.hand.finger_joints[i] for i in listed)
            self._contact_joints[listed] = joints

        def unit_normals() -> np.ndarray:
            rows = normals[fingers]
            return rows / np.sqrt((rows * rows).sum(axis=1))[:, None]

        def points() -> np.ndarray:
            if command.contact_points is not None:
                return np.asarray(command.contact_points, dtype=float)[fingers]
            return state.tip_positions[fingers]

        def matrix() -> np.ndarray:
            return ContactMap.from_state(
                state,
                self.hand.finger_joints,
                fingers,  # type: ignore[arg-type]
                damping=self.contact_damping,
            ).matrix

        return ContactMap(matrix, fingers, joints, points=points, normals=unit_normals)  # type: ignore[arg-type]

    def _normals(self, command: CartesianCommand) -> np.ndarray:
        """The command's contact normals (m, 3) while a grasp is held, else (0, 3).

        Raises:
            InvalidInput: the normals have another shape.
        """
        normals = command.contact_normals
        if not (self.grasp_term and command.grasp_held) or normals is None:
            return self._no_normals
        if type(normals) is not np.ndarray or normals.dtype != np.float64:
            normals = np.asarray(normals, dtype=float)
        if normals.shape != self._forces_shape:
            raise InvalidInput(f"contact_normals must have shape ({self.hand.n_fingers}, 3)")
        if not normals.flags.c_contiguous:
            normals = np.ascontiguousarray(normals)
        return normals

    def _step_terms(
        self, state: HandState, command: CartesianCommand, check_finite: bool = True
    ) -> _StepTerms:
        """The step's inputs beside the state and the forces, and the terms of the tasks
        and constraints outside the default set (by their class methods).

        ``check_finite=False`` leaves the finiteness of the measured contact torque to the
        caller (the compiled step checks it).

        Raises:
            InvalidInput: a measurement or the normals are malformed, or a task or
                constraint rejects the step.
        """
        normals = self._normals(command)
        torque = self.joint_limit.external_torque(state, command, check_finite)
        torque = self._zeros if torque is None else torque
        posture = self.posture_task
        error = posture.compute_error(state, command) if posture.weight > 0 else self._zeros
        constraints = self.extra_constraints
        if not (
            constraints
            or self.extra_tasks
            or self.wrench_task.weight > 0
            or self.contact_force_task.weight > 0
        ):
            return _StepTerms(normals, torque, error)
        tasks = [
            t
            for t in (self.wrench_task, self.contact_force_task, *self.extra_tasks)
            if t.weight > 0
        ]
        contacts = self.contact_map(state, command, normals)
        H = c = None
        for task in tasks:
            if task.is_active(command, contacts):
                objective = task.active_objective(state, command, contacts)
                if H is None:
                    H, c = objective.H, objective.c
                else:
                    H, c = H + objective.H, c + objective.c
        none = self._no_terms
        H = none.H if H is None else np.ascontiguousarray(H, dtype=float)
        c = none.c if c is None else np.ascontiguousarray(c, dtype=float)
        if not constraints:
            extra = QPTerms(
                H, c, none.G, none.h, none.slack_index, none.slack_weights, none.lb, none.ub
            )
            return _StepTerms(normals, torque, error, extra, 0, {})
        rows_G: list[np.ndarray] = []
        rows_h: list[np.ndarray] = []
        rows_slack: list[np.ndarray] = []
        weights: list[float] = []
        lb, ub = none.lb.copy(), none.ub.copy()
        layout = {}
        for index, constraint, lin in active_rows(constraints, state, command, contacts):
            rows_G.append(lin.G)
            rows_h.append(lin.h)
            if lin.slack_index is None:
                rows_slack.append(np.full(lin.n_rows, -1, dtype=np.int64))
            else:
                rows_slack.append(len(weights) + np.asarray(lin.slack_index, dtype=np.int64))
                layout[f"{index + 3}:{type(constraint).__name__}"] = slice(
                    len(weights), len(weights) + lin.n_slack
                )
                weights.extend([constraint.slack_weight] * lin.n_slack)
            if lin.lb is not None:
                np.maximum(lb, lin.lb, out=lb)
            if lin.ub is not None:
                np.minimum(ub, lin.ub, out=ub)
        extra = QPTerms(
            H=H,
            c=c,
            G=np.ascontiguousarray(np.vstack(rows_G)) if rows_G else none.G,
            h=np.concatenate(rows_h) if rows_h else none.h,
            slack_index=np.concatenate(rows_slack) if rows_slack else none.slack_index,
            slack_weights=np.array(weights, dtype=float),
            lb=lb,
            ub=ub,
        )
        return _StepTerms(normals, torque, error, extra, len(weights), layout)

    def _problem(self, state: HandState, forces: np.ndarray, terms: _StepTerms) -> QPProblem:
        """The step's QP as a :class:`QPProblem` (for a backend's solve or inspection).

        Raises:
            InvalidInput: M or a tip's J J^T is not numerically positive definite.
        """
        nv, m = self.hand.nv, self.hand.n_fingers
        fingers = contact_fingers(terms.normals)
        k = fingers.shape[0]
        n0, r0 = qp_shape(nv, m, k, self.friction_cone.n_faces)
        n = n0 + terms.n_slack
        r = r0 + (0 if terms.extra is None else terms.extra.h.shape[0])
        P, q, G, h = np.empty((n, n)), np.empty(n), np.empty((r, n)), np.empty(r)
        lb, ub = np.empty(n), np.empty(n)
        inputs = _step_inputs(state, forces, terms.normals if k else np.zeros((m, 3)), terms)
        settings = self.default.compiled()  # type: ignore[union-attr]
        if assemble(settings, inputs, fingers, P, q, G, h, lb, ub) != _OK:
            raise InvalidInput("M or a tip's J J^T is not numerically positive definite")
        if terms.extra is not None:
            add_terms(tuple(terms.extra), nv, n0, r0, P, q, G, h, lb, ub)
        layout = {"1:JointLimit": slice(nv, nv + m)}
        if k:
            layout["2:FrictionCone"] = slice(nv + m, n0)
        for name, block in (terms.layout or {}).items():
            layout[name] = slice(n0 + block.start, n0 + block.stop)
        return QPProblem(P, q, G, h, lb, ub, n_u=nv, slack_layout=layout)

    def _general(self, state: HandState, command: CartesianCommand, forces) -> TorqueResult:
        """The step by :func:`~handqp.solvers.build_qp.build_qp` of every task and
        constraint (hands whose fingers share joints, or ``block_structure=False``)."""
        if not np.isfinite(forces).all():
            return self.fallback(state, command, "invalid command")
        contacts = self.contact_map(state, command) if self.grasp_term else None
        problem = build_qp(state, command, self.tasks, self.constraints, contacts, self.workspace)
        return self._solve_problem(state, command, problem)

    def _assembled(
        self, state: HandState, command: CartesianCommand, forces, terms: _StepTerms
    ) -> TorqueResult:
        """The step by the default kernels and the backend's solve (another backend, or
        ``closed_form_first``)."""
        if not np.isfinite(forces).all():
            return self.fallback(state, command, "invalid command")
        return self._solve_problem(state, command, self._problem(state, forces, terms))

    def _solve_problem(
        self, state: HandState, command: CartesianCommand, problem: QPProblem
    ) -> TorqueResult:
        """The step by the backend's solve of ``problem`` (or the feasible closed form,
        with ``closed_form_first``), clipped."""
        u = _feasible_closed_form(problem) if self.closed_form_first else None
        slack = joint_slack = solve_time = 0.0
        if u is None:
            self.stats["qp_solves"] += 1
            start = perf_counter()
            result = self.backend.solve(problem)
            solve_time = perf_counter() - start
            self.last_result = result
            if not result.found:
                return self.fallback(state, command, f"{self.backend.name}: {result.status}")
            u = result.x[: result.n_u]
            slack = result.max_slack
            block = problem.slack_layout.get("1:JointLimit")
            if block is not None and block.stop > block.start:
                joint_slack = float(np.max(result.x[block]))
        tau = np.empty(self.hand.nv)
        excess = clip_command(state.h, np.ascontiguousarray(u), self.hand.tau_max, tau)
        return self._step_result(state, command, tau, excess, slack, joint_slack, solve_time)

    def _step_result(
        self,
        state: HandState,
        command: CartesianCommand,
        tau: np.ndarray,
        excess: float,
        slack: float,
        joint_slack: float,
        solve_time: float,
    ) -> TorqueResult:
        """The step's result from the clipped torque and the QP's slacks."""
        if not math.isfinite(excess):
            return self.fallback(state, command, "non-finite torque")
        if excess > 1e-9:
            self.stats["final_clips"] += 1
            return TorqueResult(tau, Status.CLIPPED, True, False, slack, solve_time)
        if joint_slack > self.slack_tolerance:
            detail = f"the joint-limit rows needed {joint_slack:.3g} N m of slack"
            return TorqueResult(tau, Status.SLACK, False, False, slack, solve_time, detail)
        return TorqueResult(tau, Status.OK, False, False, slack, solve_time)


_OK = SolveStatus.OK.value  # read once, not per step


def _feasible_closed_form(problem: QPProblem) -> np.ndarray | None:
    """The unconstrained minimiser of ``problem``'s u block when it meets every row and
    bound with zero slack (it is then the QP's optimum), else None."""
    nv = problem.n_u
    u0 = np.linalg.solve(problem.P[:nv, :nv], -problem.q[:nv])
    feasible = (
        np.isfinite(u0).all()
        and not (u0 < problem.lb[:nv]).any()
        and not (u0 > problem.ub[:nv]).any()
        and not (problem.G[:, :nv] @ u0 > problem.h).any()
    )
    return u0 if feasible else None


def _step_inputs(
    state: HandState, forces: np.ndarray, normals: np.ndarray, terms: _StepTerms
) -> tuple:
    """:class:`~handqp.solvers.qp_step.StepInputs`' fields for a step, as a plain tuple
    (numba types it faster than the named one): the state's arrays, the command's
    ``forces`` (m, 3), the contact ``normals`` (m, 3) and the terms' external torque and
    posture error."""
    return (
        state.jacobian,
        state.M,
        state.h,
        state.q,
        state.dq,
        forces,
        normals,
        terms.external_torque,
        terms.posture_error,
    )
