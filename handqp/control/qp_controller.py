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
(:class:`~handqp.control.pseudo_inverse.PseudoInverseController`); the map can first
compute that unconstrained minimiser in closed form and return it when it
satisfies every constraint (it is then the QP optimum; ``closed_form_first``). A
failing backend gives the clipped closed form with ``fallback=True``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from time import perf_counter

import numpy as np

from handqp.constraints.constraint import Constraint
from handqp.constraints.friction_cone import FrictionCone
from handqp.constraints.joint_limit import JointLimit
from handqp.constraints.torque_limit import TorqueLimit
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import TorqueResult
from handqp.control.pseudo_inverse import damped_pseudo_inverse_torque
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.revision import revision
from handqp.solvers.backend import QPBackend
from handqp.solvers.block_kernel import OK as BLOCK_OK
from handqp.solvers.block_kernel import clip_command, contact_mask, solve_step
from handqp.solvers.block_qp import BlockQP
from handqp.solvers.build_qp import QPWorkspace, build_qp
from handqp.solvers.goldfarb_idnani import OPTIMAL as GI_OPTIMAL
from handqp.solvers.goldfarb_idnani import STATUS as GI_STATUS
from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend
from handqp.solvers.qp_result import QPResult
from handqp.solvers.registry import get_backend
from handqp.tasks.contact_force_task import ContactForceTask
from handqp.tasks.contact_map import ContactMap
from handqp.tasks.damping_task import DampingTask
from handqp.tasks.fingertip_task import FingertipTask
from handqp.tasks.object_wrench_task import ObjectWrenchTask
from handqp.tasks.posture_task import PostureTask
from handqp.tasks.task import Task, check_weight

__all__ = ["QPInnerMap"]

_STALE = (-1,)  # a plan that revision() never matches


def _couples_contacts(mode: int, wrench: bool, command: CartesianCommand) -> bool:
    """Whether a task couples the fingers in contact, so that a grasp step cannot take
    the block path: a contact-force task (plan mode 2) or an object-wrench task while
    the cube's position is known (``wrench``: its weight is > 0)."""
    return mode == 2 or (wrench and command.cube_position is not None)


class _PlanSetting:
    """An attribute of QPInnerMap that the compiled step's plan depends on: setting it
    marks the plan stale, so the next step rebuilds it."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_" + name

    def __get__(self, obj: object, owner: type | None = None) -> object:
        if obj is None:
            return self
        return obj.__dict__[self.slot]

    def __set__(self, obj: object, value: object) -> None:
        if self.slot in ("_extra_tasks", "_extra_constraints"):
            value = tuple(value)  # no in-place changes the plan would not see
        obj.__dict__[self.slot] = value
        obj.__dict__["_plan"] = _STALE


class QPInnerMap:
    """The QP inner map; same ``torque(state, command)`` interface as the pseudo-inverse.

    Args:
        hand: the hand (limits, finger joints).
        solver: backend name ("goldfarb-idnani", handqp's compiled solver and the
            default, by benchmarks/step_timing.py; "daqp", "proxsuite", "osqp" or a
            qpsolvers name) or a :class:`~handqp.solvers.backend.QPBackend`. With
            "goldfarb-idnani" on the block path a step is one compiled call (assembly,
            solve, clipped command; :meth:`BlockQP.solve_step`).
        damping: the seed's lambda (1e-6): in the pseudo-inverse of the joint-metric
            fingertip tasks, or the weight of the :class:`~handqp.tasks.DampingTask`
            with the Cartesian metric.
        metric: metric of the :class:`~handqp.tasks.FingertipTask`: "joint" (the
            torque-space distance to the seed's torque; the default, by the benchmark)
            or "cartesian" (``||J_i u - F_i||^2``, DESIGN.md 3.2). Same minimiser; see
            the task.
        fingertip_weight: weight w_i of every :class:`~handqp.tasks.FingertipTask`.
        posture_weight: weight of the :class:`~handqp.tasks.PostureTask` (0: off).
        posture_reference: its q_ref [rad] (default ``hand.q_default``).
        wrench_weight: weight of the :class:`~handqp.tasks.ObjectWrenchTask` while a
            grasp is held (0: off).
        object_mass: the object's mass for the wrench task [kg].
        contact_force_weight: weight of the :class:`~handqp.tasks.ContactForceTask`
            while a grasp is held (0: off).
        friction: mu of the :class:`~handqp.constraints.FrictionCone`.
        n_faces: faces of the friction pyramid (8: the inscribed pyramid keeps
            cos(pi/8) = 92 % of the cone's slope, 4 faces only 71 %).
        grasp_term: switch the grasp term (friction and normal-force rows, and the
            contact tasks) on while a grasp is held; False only for ablations.
        f_min, f_max: normal-force bounds [N].
        horizon: horizon T of the :class:`~handqp.constraints.JointLimit` [s].
        joint_margin: the JointLimit rows keep the joints this far inside their
            position limits [rad]. 2 mrad by the benchmark: without it, a load the
            previous step's contact torque does not predict (or the torque limits
            cannot hold) took a QP-triangle joint up to 1.8 mrad past its limit on one
            of 20 episodes (seeds 0-19); with it, at most 0.1 mrad.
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
            of torque change costs. Harder rows (1e2) cost reward: on three sets of 50
            benchmark seeds (10-159) they trailed the pseudo-inverse by 647-1006 on
            average, the soft rows by 106-240 (even within the paired 95 % intervals
            on all three) with fewer drops, every joint within 1e-3 rad of its limits
            in 150 of 150 episodes (hard rows 149); the slack reports how far a step
            leaves the pyramid. The joint limits weigh far more (1e5): where the two
            conflict the QP gives up squeeze, not joint range.
        contact_damping: epsilon [m^2] of the contact map D.
        closed_form_first: first compute the unconstrained minimiser and return it
            when it is feasible (exact). Off by default: the unconstrained minimiser
            violates a constraint on 69 % of closed-loop steps (QP-triangle, seed 0,
            first 30 s) and the default solver starts from it anyway, so the check only
            adds its cost (benchmarks/step_timing.py, ``qp:goldfarb-idnani`` vs
            ``qp:shortcut``).
        block_structure: use the per-finger :class:`~handqp.solvers.block_qp.BlockQP`
            path when the hand allows it (False: generic :func:`build_qp` always).
        tasks, constraints: extra tasks and constraints added to the defaults.

    Attributes:
        last_result: the backend's :class:`~handqp.solvers.qp_result.QPResult` of the
            last step, or None when the closed form was returned.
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
        object_mass: float = 0.094,
        contact_force_weight: float = 0.0,
        friction: float = 1.0,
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
        self._plan: tuple = _STALE  # the compiled step's settings, see _refresh_plan
        self.extra_tasks = tuple(tasks)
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
        self.extra_constraints = tuple(constraints)
        if not np.isfinite(contact_damping) or contact_damping < 0:
            raise InvalidInput(f"contact_damping must be finite and >= 0, got {contact_damping}")
        self.contact_damping = float(contact_damping)
        self.closed_form_first = bool(closed_form_first)
        self.grasp_term = bool(grasp_term)
        self.workspace = QPWorkspace()
        self._last_result: QPResult | None = None
        self.stats = {"steps": 0, "qp_solves": 0, "fallbacks": 0, "final_clips": 0}
        self._finger_sets: dict[int, np.ndarray] = {}  # contact mask -> fingers
        self.block: BlockQP | None = None
        if block_structure and BlockQP.supports(hand):
            self.block = BlockQP(
                hand,
                self.fingertip_tasks,
                self.damping_task,
                self.posture_task,
                self.joint_limit,
                self.friction_cone,
                contact_options=(self.contact_damping, 0.02, 1e-4),
            )
            clip_command(
                hand.tau_max, -hand.tau_max, hand.tau_max, np.empty(hand.nv)
            )  # compiled now
        contact_mask(np.zeros((hand.n_fingers, 3)))
        self._forces_shape = (hand.n_fingers, 3)
        self._last_raw: tuple | None = None
        if self._refresh_plan()[1]:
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

    def _contact_rows(self, command: CartesianCommand) -> tuple[np.ndarray, np.ndarray] | None:
        """(fingers, their rows of ``command.contact_normals``, not normalised) while a
        grasp is held, else None. A finger is in contact when its row is finite and
        longer than 1e-9."""
        if not command.grasp_held or command.contact_normals is None:
            return None
        normals = command.contact_normals
        if type(normals) is not np.ndarray or normals.dtype != np.float64:
            normals = np.asarray(normals, dtype=float)
        if normals.shape != self._forces_shape:
            raise InvalidInput(f"contact_normals must have shape ({self.hand.n_fingers}, 3)")
        if not normals.flags.c_contiguous:
            normals = np.ascontiguousarray(normals)
        # one compiled pass over the rows: the normals change every step in closed loop,
        # and at this size numpy's norm and mask calls cost more than the loop
        mask = contact_mask(normals)
        if not mask:
            return None
        fingers = self._finger_sets.get(mask)
        if fingers is None:
            valid = [i for i in range(self.hand.n_fingers) if mask >> i & 1]
            fingers = self._finger_sets.setdefault(mask, np.array(valid, dtype=np.int64))
        if fingers.shape[0] == self.hand.n_fingers:
            return fingers, normals
        return fingers, normals[fingers]

    def _contacts(self, command: CartesianCommand) -> tuple[np.ndarray, np.ndarray] | None:
        """(fingers, unit normals) in contact while a grasp is held, else None."""
        found = self._contact_rows(command)
        if found is None:
            return None
        fingers, normals = found
        return fingers, normals / np.sqrt(np.einsum("ij,ij->i", normals, normals))[:, None]

    def contact_map(self, state: HandState, command: CartesianCommand) -> ContactMap | None:
        """The contact map of the fingers in contact while a grasp is held, else None.

        A finger is in contact when its row of ``command.contact_normals`` is finite and
        non-zero; its point is the row of ``command.contact_points`` (or its tip).
        """
        found = self._contacts(command)
        if found is None:
            return None
        fingers, normals = found
        if command.contact_points is not None:
            points = np.asarray(command.contact_points, dtype=float)[fingers]
        else:
            points = state.tip_positions[fingers]
        return ContactMap.from_state(
            state,
            self.hand.finger_joints,
            fingers,
            points=points,
            normals=normals,
            damping=self.contact_damping,
        )

    def _coupled(self, command: CartesianCommand, in_contact: bool) -> bool:
        """Whether a term couples the fingers (or is unknown): then no block path."""
        if self.extra_tasks or self.extra_constraints:
            return True
        if not in_contact:
            return False
        return bool(
            self.contact_force_task.weight > 0
            or (self.wrench_task.weight > 0 and command.cube_position is not None)
        )

    def unconstrained(
        self, state: HandState, command: CartesianCommand, contacts: ContactMap | None
    ) -> np.ndarray:
        """The minimiser of the task cost alone, u [N m] (generic: one nv x nv solve)."""
        nv = self.hand.nv
        H = np.zeros((nv, nv))
        c = np.zeros(nv)
        for task in self.tasks:
            if task.is_active(command, contacts):
                objective = task.compute_objective(state, command, contacts)
                H += objective.H
                c += objective.c
        return np.linalg.solve(H, -c)

    def _fallback(self, state: HandState, command: CartesianCommand, reason: str) -> TorqueResult:
        self.stats["fallbacks"] += 1
        forces = np.asarray(command.forces, dtype=float)
        raw = state.h.copy()
        if forces.shape == (self.hand.n_fingers, 3) and np.isfinite(forces).all():
            u = damped_pseudo_inverse_torque(state.jacobian, forces, self.damping)
            if np.isfinite(u).all():
                raw += u
        tau = self.hand.clip_torque(raw) if np.isfinite(raw).all() else np.zeros(self.hand.nv)
        return TorqueResult(
            tau=tau, status=f"fallback: {reason}", clipped=bool(np.any(tau != raw)), fallback=True
        )

    # settings the compiled step's plan depends on: setting one makes the plan stale
    # (the tasks' and constraints' settings move handqp.revision instead)
    backend = _PlanSetting()
    closed_form_first = _PlanSetting()
    grasp_term = _PlanSetting()
    extra_tasks = _PlanSetting()
    extra_constraints = _PlanSetting()

    def _refresh_plan(self) -> tuple:
        """What a step reads before the compiled call, in one tuple: (revision, the
        compiled step's availability, the grasp mode, the wrench task's state, whether
        the joint-limit rows take the measured contact torque, backend, block, whether
        a task can couple the fingers in contact, then :meth:`BlockQP.step_plan`).

        Available with the compiled solver on the block path with the default tasks
        and constraints; grasp mode 0: no friction rows (grasp term off), 1: the
        compiled step takes grasp steps, 2: a contact-force task couples the fingers,
        grasp steps go the general path.
        """
        current = revision()
        backend = self.backend
        available = (
            type(backend) is GoldfarbIdnaniBackend
            and self.block is not None
            and not self.closed_form_first
            and not self.extra_tasks
            and not self.extra_constraints
        )
        mode = 0 if not self.grasp_term else (2 if self.contact_force_task.weight > 0 else 1)
        wrench = self.wrench_task.weight > 0
        self._plan = (
            current,
            available,
            mode,
            wrench,
            self.joint_limit.measured_forces,
            backend,
            self.block,
            mode == 2 or wrench,  # whether _couples_contacts can hold
            *(self.block.step_plan() if available else (None,) * 8),  # type: ignore[union-attr]
        )
        return self._plan

    @property
    def last_result(self) -> QPResult | None:
        """The backend's :class:`~handqp.solvers.qp_result.QPResult` of the last step,
        or None when the closed form was returned (built when read, on the compiled
        step's path)."""
        raw = self._last_raw
        if raw is not None:
            out, n, code, iterations, objective, slack, solve_time = raw
            self._last_result = QPResult._make(
                True, out[:n], self.hand.nv, GI_STATUS[code], self.backend.name, objective,
                slack, iterations, 0.0, solve_time,
            )  # fmt: skip
            self._last_raw = None
        return self._last_result

    @last_result.setter
    def last_result(self, result: QPResult | None) -> None:
        self._last_raw = None
        self._last_result = result

    def torque(self, state: HandState, command: CartesianCommand) -> TorqueResult:
        """Map the command to a torque; never raises (failures fall back, see the class)."""
        plan = self._plan
        if plan[0] != revision():
            plan = self._refresh_plan()
        if plan[1]:
            # the compiled step of the default set (block_kernel.solve_step: checks,
            # assembly, solve and clip in one call, with BlockQP's arrays); it checks
            # types (its one signature), shapes, the contact set and finiteness and
            # declines what it does not take, as does this for a state not from
            # HandState.compute, a measurement it lacks or tasks that couple the fingers
            # in contact: the general path below then takes the step and names what was
            # wrong
            (
                _, _, mode, wrench, measured, backend, block, may_couple,
                state_shape, free, grasp, params, posture, zeros, no_normals, nv,
            ) = plan  # fmt: skip
            normals = command.contact_normals if mode and command.grasp_held else None
            torque = command.contact_torque if measured else zeros
            buffer = state.q.base  # the state's one flat array, which the step reads
            if not (
                torque is None  # measured: J^T tip_forces, or no measurement
                or buffer is None
                or buffer.shape != state_shape
                or state.M.base is not buffer
                or (normals is not None and may_couple and _couples_contacts(mode, wrench, command))
            ):
                if normals is None:
                    layout, n, ints, floats = free
                    normals = no_normals
                else:
                    layout, n, ints, floats = grasp
                extra = block.posture_term(state) if posture else zeros
                out = np.empty(n + nv)  # x, then the torque
                start = perf_counter()
                try:
                    status, code, iterations, objective, slack, excess = solve_step(
                        buffer, command.forces, normals, torque, extra, params, ints, floats,
                        out, backend.tol, backend.max_iter,
                    )  # fmt: skip
                except Exception:  # TypeError: not of the step's type signature
                    status = None
                solve_time = perf_counter() - start
                ok = status == BLOCK_OK
                block.stepped(layout if ok else None)  # the QP BlockQP.build then gives
                if ok:
                    stats = self.stats
                    stats["steps"] += 1
                    stats["qp_solves"] += 1
                    tau = out[n:]
                    if code == GI_OPTIMAL:
                        self._last_raw = (out, n, code, iterations, objective, slack, solve_time)
                        if excess <= 1e-9:
                            return TorqueResult._make(tau, "ok", False, False, slack, solve_time)
                        if math.isfinite(excess):
                            stats["final_clips"] += 1
                            return TorqueResult._make(
                                tau, "clipped", True, False, slack, solve_time
                            )
                        return self._fallback(state, command, "non-finite torque")
                    status = GI_STATUS[code]
                    self.last_result = QPResult(
                        False, np.full(n, np.nan), nv, status, backend.name,
                        iterations=iterations, solve_time=solve_time,
                    )  # fmt: skip
                    return self._fallback(state, command, f"{backend.name}: {status}")
        return self._general_torque(state, command, plan)

    def _general_torque(
        self, state: HandState, command: CartesianCommand, plan: tuple
    ) -> TorqueResult:
        """:meth:`torque` by the assembly of the tasks and constraints and the backend's
        solve, for every step the compiled step does not take."""
        stats = self.stats
        stats["steps"] += 1
        self.last_result = None
        try:
            forces = command.forces
            if type(forces) is not np.ndarray or forces.dtype != np.float64:
                forces = np.asarray(forces, dtype=float)
            # a sum is finite iff every entry is (or it overflows: equally invalid); a
            # Python sum of the few values costs less than numpy's reduction
            if forces.shape != self._forces_shape or not math.isfinite(
                sum(forces.ravel().tolist())
            ):
                return self._fallback(state, command, "invalid command")
            found = self._contact_rows(command) if self.grasp_term else None
            block = self.block
            u = None
            slack = 0.0
            solve_time = 0.0
            if block is not None and not (
                (self.extra_tasks or self.extra_constraints)
                or (found is not None and _couples_contacts(plan[2], plan[3], command))
            ):
                measured = self.joint_limit.external_torque(state, command)
                block.prepare(state, forces, found, measured)
                if self.closed_form_first:
                    u0 = block.unconstrained()
                    if np.isfinite(u0).all() and block.is_feasible(state, u0):
                        u = u0
                if u is None:
                    start = perf_counter()
                    problem = block.build(state)
            else:
                contacts = self.contact_map(state, command) if self.grasp_term else None
                if self.closed_form_first:
                    u0 = self.unconstrained(state, command, contacts)
                    if np.isfinite(u0).all() and all(
                        c.violation(u0, state, command, contacts) <= 0.0 for c in self.constraints
                    ):
                        u = u0
                if u is None:
                    start = perf_counter()
                    problem = build_qp(
                        state, command, self.tasks, self.constraints, contacts, self.workspace
                    )
            if u is None:
                stats["qp_solves"] += 1
                result = self.backend.solve(problem)
                solve_time = perf_counter() - start
                self.last_result = result
                if not result.found:
                    return self._fallback(state, command, f"{self.backend.name}: {result.status}")
                u = result.x[: result.n_u]
                slack = result.max_slack
            tau = np.empty(self.hand.nv)
            excess = clip_command(state.h, u, self.hand.tau_max, tau)
            if not math.isfinite(excess):
                return self._fallback(state, command, "non-finite torque")
            if excess > 1e-9:
                stats["final_clips"] += 1
                return TorqueResult._make(tau, "clipped", True, False, slack, solve_time)
            return TorqueResult._make(tau, "ok", False, False, slack, solve_time)
        except Exception as err:  # the control loop must never see an exception
            return self._fallback(state, command, f"{type(err).__name__}: {err}")
