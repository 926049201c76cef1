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

from collections.abc import Sequence
from time import perf_counter

import numpy as np

from handqp.constraints.constraint import Constraint
from handqp.constraints.friction_cone import FrictionCone
from handqp.constraints.joint_limit import JointLimit
from handqp.constraints.torque_limit import TorqueLimit
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import TorqueResult
from handqp.control.qp_terms import StepTerms, fallback, solve_problem, step_result, step_terms
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.rrc import world
from handqp.solvers.backend import QPBackend
from handqp.solvers.build_qp import QPWorkspace, build_qp
from handqp.solvers.default_qp import DefaultQP
from handqp.solvers.goldfarb_idnani import OPTIMAL as GI_OPTIMAL
from handqp.solvers.goldfarb_idnani import STATUS as GI_STATUS
from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_result import QPResult
from handqp.solvers.qp_step import OK, solve_step, solve_step_with_terms
from handqp.solvers.registry import get_backend
from handqp.tasks.contact_force_task import ContactForceTask
from handqp.tasks.damping_task import DampingTask
from handqp.tasks.fingertip_task import FingertipTask
from handqp.tasks.object_wrench_task import ObjectWrenchTask
from handqp.tasks.posture_task import PostureTask
from handqp.tasks.task import Task, check_weight

__all__ = ["QPInnerMap"]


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
        # the joints of each set of fingers in contact (qp_terms.contact_map)
        self._contact_joints: dict[tuple[int, ...], tuple[np.ndarray, ...]] = {}
        self._zeros = np.zeros(hand.nv)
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
                return self._assembled(state, command, forces, step_terms(self, state, command))
            # the compiled step checks the inputs' finiteness
            terms = step_terms(self, state, command, check_finite=False)
            nv = state.q.shape[0]
            x = np.empty(nv + 2 * forces.shape[0] + terms.n_slack)
            tau = np.empty(nv)
            # the fused step runs only with goldfarb-idnani (_fused), whose settings these are
            backend: GoldfarbIdnaniBackend = self.backend  # type: ignore[assignment]
            settings = self.default.arguments()
            start = perf_counter()
            if terms.extra is None:
                answer = solve_step(
                    state.jacobian, state.M, state.h, state.q, state.dq, forces, terms.normals,
                    terms.external_torque, terms.posture_error, *settings,
                    backend.tol, backend.max_iter, x, tau,
                )  # fmt: skip
            else:
                answer = solve_step_with_terms(
                    state.jacobian, state.M, state.h, state.q, state.dq, forces, terms.normals,
                    terms.external_torque, terms.posture_error, *settings, *terms.extra,
                    backend.tol, backend.max_iter, x, tau,
                )  # fmt: skip
            solve_time = perf_counter() - start
            status, k, code, iterations, objective, slack, joint_slack, excess = answer
            if status != OK:
                return fallback(
                    self,
                    state,
                    command,
                    "M or a tip's J J^T is not positive definite"
                    if status == 1
                    else "non-finite command.forces or command.contact_torque",
                )
            stats["qp_solves"] += 1
            self._last = (x, nv + forces.shape[0] + k + terms.n_slack, code, objective, slack,
                          iterations, solve_time)  # fmt: skip
            if code != GI_OPTIMAL:
                return fallback(self, state, command, f"{self.backend.name}: {GI_STATUS[code]}")
            return step_result(self, state, command, tau, excess, slack, joint_slack, solve_time)
        except Exception as err:  # the control loop must never see an exception
            return fallback(self, state, command, f"{type(err).__name__}: {err}")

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
        return step_terms(self, state, command).problem(self, state, forces)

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
        found = code == GI_OPTIMAL
        self._last = QPResult(
            found, x if found else np.full(x.shape[0], np.nan), self.hand.nv, GI_STATUS[code],
            self.backend.name, objective, slack, iterations, 0.0, solve_time,
        )  # fmt: skip
        return self._last

    @last_result.setter
    def last_result(self, result: QPResult | None) -> None:
        self._last = result

    def _general(self, state: HandState, command: CartesianCommand, forces) -> TorqueResult:
        """The step by :func:`~handqp.solvers.build_qp.build_qp` of every task and
        constraint (hands whose fingers share joints, or ``block_structure=False``)."""
        if not np.isfinite(forces).all():
            return fallback(self, state, command, "invalid command")
        contacts = self.contact_map(state, command) if self.grasp_term else None
        problem = build_qp(state, command, self.tasks, self.constraints, contacts, self.workspace)
        return solve_problem(self, state, command, problem)

    def _assembled(
        self, state: HandState, command: CartesianCommand, forces, terms: StepTerms
    ) -> TorqueResult:
        """The step by the default kernels and the backend's solve (another backend, or
        ``closed_form_first``)."""
        if not np.isfinite(forces).all():
            return fallback(self, state, command, "invalid command")
        return solve_problem(self, state, command, terms.problem(self, state, forces))

    def contact_map(self, state: HandState, command: CartesianCommand):
        """The contact map of the fingers in contact while a grasp is held, else None
        (:func:`~handqp.control.qp_terms.contact_map`)."""
        from handqp.control.qp_terms import contact_map

        return contact_map(self, state, command)
