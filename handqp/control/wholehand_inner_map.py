r"""WholeHandInnerMap: hand and cube as one system, with the contact forces as variables.

While a grasp is held (an :class:`~handqp.control.object_command.ObjectCommand`), one QP
over x = [ddq; f; a; alpha; f_t; s_c; s_q]
(:class:`~handqp.wholehand_variables.WholeHandVariables`) plans the joint
accelerations, the forces f_i each tip exerts on the cube, the cube's accelerations and
the table's support:

.. math::

    \min_x \; w_a \|a - a_{ref}\|^2 + w_r \|\alpha - \alpha_{ref}\|^2
        + w_f \sum_i \|f_i - s_i n_i\|^2 + w_q \|\ddot q\|^2 + w_t f_t^2
        + \rho_c \|s_c\|^2 + \rho_q \|s_q\|^2

subject to

- the cube's Newton-Euler equations (:class:`~handqp.constraints.CubeDynamics`),
- every tip moving with the cube (:class:`~handqp.constraints.ContactKinematics`),
- the friction pyramids and normal-force bounds on f
  (:class:`~handqp.constraints.ContactForceCone`, soft),
- the torque limits on :math:`\tau = M \ddot q + h + J^T f`
  (:class:`~handqp.constraints.DynamicTorqueLimit`, hard),
- the joint limits through bounds on ddq
  (:class:`~handqp.constraints.JointAccelerationLimit`, soft),
- at the floor, unless the reference lifts the cube, :math:`f_t \ge 0` and
  :math:`a_z \ge 0` (:class:`~handqp.constraints.TableSupport`).

Sign convention: f_i is the force of tip i on the cube; the cube pushes the tip back
with -f_i, so the finger dynamics read :math:`M \ddot q + h = \tau - J^T f`. The
equalities are eliminated (:func:`~handqp.solvers.equality_qp.eliminate`) and the
remaining QP is solved: with the default solver all of it is one compiled call
(:func:`~handqp.solvers.wholehand_step.solve_wholehand`, which reads the tasks' and
constraints' settings from one
:class:`~handqp.solvers.wholehand_settings.CompiledWholeHandSettings`), with any other
backend the same QP (:meth:`WholeHandInnerMap.problem`) goes to that backend. The command is
:math:`\tau = M \ddot q + h + D \dot q + J^T f` of the solution (D: the joints' viscous
friction, ``joint_damping``).
A user's tasks and constraints on x (``tasks``, ``constraints``: the
:class:`~handqp.tasks.Task` and :class:`~handqp.constraints.Constraint` classes, reading
the step's :class:`~handqp.wholehand_variables.WholeHandStep`) add their objective, rows
and bounds to the same QP before the elimination (:meth:`WholeHandInnerMap.user_terms`;
with the default solver in the same compiled call,
:func:`~handqp.solvers.wholehand_step.solve_wholehand_with_terms`).
Any failure (a failed solve, inconsistent equations, bad data, a user's term that
raises or does not fit) gives the clipped closed form of the step's fingertip command,
``Status.FALLBACK``.

Any other command (the approach phases' :class:`~handqp.control.command.CartesianCommand`)
goes to a :class:`~handqp.control.qp_inner_map.QPInnerMap` (the fingertip tasks); the
derivation is in ``docs/guides/wholehand.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from time import perf_counter

import numpy as np

from handqp.constraints.constraint import Constraint
from handqp.constraints.contact_force_cone import ContactForceCone
from handqp.constraints.contact_kinematics import ContactKinematics
from handqp.constraints.cube_dynamics import CubeDynamics
from handqp.constraints.dynamic_torque_limit import DynamicTorqueLimit, joint_torque
from handqp.constraints.equality_constraint import LinearEquality
from handqp.constraints.joint_acceleration_limit import JointAccelerationLimit
from handqp.constraints.table_support import TableSupport
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import Status, TorqueResult
from handqp.control.object_command import ObjectCommand
from handqp.control.qp_inner_map import QPInnerMap
from handqp.control.wholehand_inputs import (
    check_plan_model,
    command_layout_fields,
    cube_inputs,
    held_step,
    state_tip_bias,
    step_of_inputs,
)
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.rrc import world
from handqp.solvers.backend import QPBackend
from handqp.solvers.equality_qp import EqualityQP, ReducedQP, eliminate_equalities
from handqp.solvers.goldfarb_idnani import TOL, GoldfarbIdnaniBackend
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_step import QPTerms
from handqp.solvers.registry import get_backend
from handqp.solvers.status import SolveStatus
from handqp.solvers.wholehand_settings import CompiledWholeHandSettings, WholeHandSettings
from handqp.solvers.wholehand_step import (
    CONSISTENCY,
    CubeInputs,
    HandInputs,
    assemble_wholehand,
    assemble_wholehand_with_terms,
    solve_wholehand,
    solve_wholehand_with_terms,
)
from handqp.tasks.object_acceleration_task import ObjectAccelerationTask
from handqp.tasks.regularization_task import RegularizationTask
from handqp.tasks.squeeze_task import SqueezeTask
from handqp.tasks.task import Task, check_weight
from handqp.wholehand_variables import PlanBlocks, WholeHandStep, WholeHandVariables

__all__ = ["WholeHandInnerMap"]


class WholeHandInnerMap:
    """The whole-hand QP inner map; ``torque(state, command) -> TorqueResult``.

    Args:
        hand: the hand.
        solver: backend name or a :class:`~handqp.solvers.backend.QPBackend` (default
            "goldfarb-idnani": the compiled step
            :func:`~handqp.solvers.wholehand_step.solve_wholehand`; any other backend
            solves the same reduced QP from Python).
        cube_mass: the model's cube mass m_o [kg].
        cube_inertia: the cube's moment of inertia about each axis [kg m^2], or its
            (3, 3) inertia in the cube frame.
        cube_half_size: half the cube's edge [m].
        friction: tip-cube friction coefficient mu of the pyramid (official: 0.5).
        friction_margin: factor on the pyramid's slope (planning inside the cone).
        n_faces: pyramid faces.
        f_min, f_max: normal-force bounds [N].
        acceleration_weight: w_a [(m/s^2)^-2].
        angular_weight: w_r [(rad/s^2)^-2].
        squeeze_weight: w_f [1/N^2].
        regularization: w_q [(rad/s^2)^-2].
        table_weight: w_t [1/N^2].
        contact_slack_weight: rho_c [1/N^2].
        joint_slack_weight: rho_q [1/(N m)^2].
        grasp_stiffness, grasp_damping: k_g [1/s^2] and d_g [1/s] of the
            grasp-holding term (:class:`~handqp.constraints.ContactKinematics`).
        table_margin: the table force is a variable while the cube centre is at most
            this far above its resting height ``cube_half_size`` [m] and the reference
            does not lift it (a_ref_z <= 0).
        horizon, joint_margin, joint_braking: of the
            :class:`~handqp.constraints.JointAccelerationLimit`.
        slack_tolerance: a plan whose slack exceeds this (N or N m) reports
            ``Status.SLACK``.
        joint_damping: the joints' viscous friction D [N m s/rad], a number or shape
            (nv,): the torque includes D dq to overcome it (the RRC simulator subtracts
            [0.08, 0.08, 0.04] dq per finger from the command).
        fingertip_options: keyword arguments of the :class:`QPInnerMap` that serves
            every other command.
        tasks: a user's :class:`~handqp.tasks.Task` objects on x, added to the built-in
            objective while a grasp is held: each is asked ``is_active(step)`` and
            ``active_objective(state, step)`` with the step's
            :class:`~handqp.wholehand_variables.WholeHandStep` (its ``variables`` name
            the blocks of x) and must give H (n, n) and c (n,) over x (``n_variables``:
            ``step.variables.n``).
        constraints: a user's :class:`~handqp.constraints.Constraint` objects on x, their
            ``compute(state, step)`` rows G x <= h (G (r, n)) and bounds added to the
            built-in ones; soft rows (a ``slack_index``) get slack variables after x,
            penalised by the constraint's ``slack_weight``.

    Attributes:
        state_tip_bias: True: the map reads the tips' dJ dq from a state computed with
            them (``hand.state(q, dq, tip_bias=True)``, as
            :class:`~handqp.control.controller.HandController` computes it for an inner
            map that says so) rather than by a second Pinocchio pass.
        stats: counters: steps, plans (whole-hand QPs solved), fallbacks.
        last_plan: the named blocks of the last plan's x, a read-only mapping of views
            (:class:`~handqp.wholehand_variables.PlanBlocks`: the blocks of
            :meth:`WholeHandVariables.split`, and "terms_slack" with a user's soft
            constraints), or None before the first plan or after a fallback.
    """

    state_tip_bias = True

    def __init__(
        self,
        hand: HandModel,
        solver: str | QPBackend = "goldfarb-idnani",
        *,
        cube_mass: float = world.CUBE_MASS,
        cube_inertia: float | np.ndarray = world.CUBE_INERTIA,
        cube_half_size: float = world.CUBE_HALF_SIZE,
        friction: float = world.TIP_CUBE_FRICTION,
        friction_margin: float = 0.8,
        n_faces: int = 8,
        f_min: float = 0.3,
        f_max: float = 5.0,
        acceleration_weight: float = 1.0,
        angular_weight: float = 0.1,
        squeeze_weight: float = 1e-3,
        regularization: float = 1e-6,
        table_weight: float = 1.0,
        contact_slack_weight: float = 1e3,
        joint_slack_weight: float = 1e5,
        grasp_stiffness: float = 0.0,
        grasp_damping: float = 0.0,
        table_margin: float = 0.004,
        horizon: float = 0.005,
        joint_margin: float = 0.002,
        joint_braking: float = 0.5,
        slack_tolerance: float = 1e-3,
        joint_damping: float | np.ndarray = 0.0,
        fingertip_options: Mapping[str, object] | None = None,
        tasks: Sequence[Task] = (),
        constraints: Sequence[Constraint] = (),
    ) -> None:
        self.hand = hand
        self.backend = solver if isinstance(solver, QPBackend) else get_backend(solver)
        self.cube_mass = check_weight(cube_mass, "cube_mass")
        if self.cube_mass <= 0:
            raise InvalidInput(f"cube_mass must be > 0 [kg], got {cube_mass}")
        inertia = np.asarray(cube_inertia, dtype=float)
        if inertia.ndim == 0:
            inertia = float(inertia) * np.eye(3)
        if (
            inertia.shape != (3, 3)
            or not np.isfinite(inertia).all()
            or not np.allclose(inertia, inertia.T)
            or np.linalg.eigvalsh(inertia).min() <= 0
        ):
            raise InvalidInput(
                "cube_inertia must be a positive number [kg m^2] or a symmetric positive "
                f"definite (3, 3) matrix, got {cube_inertia!r}"
            )
        self.cube_inertia = inertia
        self.cube_half_size = check_weight(cube_half_size, "cube_half_size")
        self.table_margin = check_weight(table_margin, "table_margin")
        self.grasp_stiffness = check_weight(grasp_stiffness, "grasp_stiffness")
        self.grasp_damping = check_weight(grasp_damping, "grasp_damping")
        self.slack_tolerance = check_weight(slack_tolerance, "slack_tolerance")
        self.object_task = ObjectAccelerationTask(acceleration_weight, angular_weight)
        self.squeeze_task = SqueezeTask(squeeze_weight)
        self.regularization_task = RegularizationTask(regularization, table_weight)
        self.cube_dynamics = CubeDynamics()
        self.contact_kinematics = ContactKinematics()
        self.force_cone = ContactForceCone(
            friction=friction,
            n_faces=n_faces,
            f_min=f_min,
            f_max=f_max,
            margin=friction_margin,
            slack_weight=contact_slack_weight,
        )
        self.torque_limit = DynamicTorqueLimit(hand)
        self.joint_limit = JointAccelerationLimit(
            hand,
            horizon=horizon,
            margin=joint_margin,
            braking=joint_braking,
            slack_weight=joint_slack_weight,
        )
        self.table = TableSupport()
        damping = np.broadcast_to(np.asarray(joint_damping, dtype=float), (hand.nv,)).copy()
        if not (np.isfinite(damping).all() and np.all(damping >= 0)):
            raise InvalidInput(f"joint_damping must be >= 0 [N m s/rad], got {joint_damping!r}")
        self.joint_damping = damping
        self.fingertip = QPInnerMap(hand, **dict(fingertip_options or {}))  # type: ignore[arg-type]
        self._data = hand.model.createData()
        self._variables: dict[bool, WholeHandVariables] = {}
        self.stats = {"steps": 0, "plans": 0, "fallbacks": 0}
        self.last_plan: PlanBlocks | None = None
        self.last_reduced: ReducedQP | None = None
        # (settings key, the key's arrays, compiled settings), see compiled_settings
        self._compiled: tuple = ((), (), None)
        for task in tasks:
            if not isinstance(task, Task):
                raise InvalidInput(f"tasks: {task!r} is not a handqp.tasks.Task")
        for constraint in constraints:
            if not isinstance(constraint, Constraint):
                raise InvalidInput(
                    f"constraints: {constraint!r} is not a handqp.constraints.Constraint"
                )
        self.extra_tasks: tuple[Task, ...] = tuple(tasks)
        """The user's tasks, added to the built-in ones."""
        self.extra_constraints: tuple[Constraint, ...] = tuple(constraints)
        """The user's constraints, added to the built-in ones."""
        self._constants: dict[tuple, np.ndarray] = {}  # _constant's arrays

    @property
    def tasks(self) -> list:
        """The whole-hand QP's tasks: the built-in ones, then the user's."""
        return [self.object_task, self.squeeze_task, self.regularization_task, *self.extra_tasks]

    @property
    def constraints(self) -> list:
        """The whole-hand QP's inequality constraints: the built-in ones, then the user's."""
        return [
            self.force_cone,
            self.torque_limit,
            self.joint_limit,
            self.table,
            *self.extra_constraints,
        ]

    @property
    def equalities(self) -> list:
        """The whole-hand QP's equality constraints."""
        return [self.cube_dynamics, self.contact_kinematics]

    def reset(self) -> None:
        """Start an episode (forget the last plan)."""
        self.last_plan = None
        self.last_reduced = None

    def settings(self) -> WholeHandSettings:
        """The compiled step's settings, read from the tasks, the constraints and the
        backend now."""
        task = self.object_task
        active = task.weight > 0.0
        regularization = self.regularization_task
        cone = self.force_cone.cone
        cos, sin = cone.face_angles
        c_pos, c_vel, table = self.joint_limit.limits.constants
        backend = self.backend
        tol, max_iter = (
            (backend.tol, backend.max_iter)
            if isinstance(backend, GoldfarbIdnaniBackend)
            else (TOL, 0)
        )
        return WholeHandSettings(
            tip_radius=self.hand.tip_radius,
            gravity=self.cube_dynamics.gravity,
            grasp_stiffness=self.grasp_stiffness,
            grasp_damping=self.grasp_damping,
            acceleration_weight=task.weight if active else 0.0,
            angular_weight=task.angular_weight if active else 0.0,
            squeeze_weight=self.squeeze_task.weight,
            regularization=regularization.weight,
            table_weight=regularization.table_weight if regularization.weight > 0.0 else 0.0,
            face_cos=cos,
            face_sin=sin,
            f_min=cone.f_min,
            f_max=cone.f_max,
            contact_slack_index=self.force_cone.slack_index(self.hand.n_fingers),
            contact_slack_weight=self.force_cone.slack_weight,
            c_pos=c_pos,
            c_vel=c_vel,
            limit_table=table,
            joint_group=self.joint_limit.limits.group,
            joint_slack_index=self.joint_limit.slack_index,
            joint_slack_weight=self.joint_limit.slack_weight,
            tau_max=self.torque_limit.tau_max,
            tol=tol,
            max_iter=max_iter,
        )

    def compiled_settings(self) -> CompiledWholeHandSettings:
        """The :class:`~handqp.solvers.wholehand_settings.CompiledWholeHandSettings` of
        :meth:`settings`, rebuilt only when a setting changed (an array setting counts
        as changed when the attribute holds another array)."""
        key, arrays = self._settings_key()
        cached_key, _, compiled = self._compiled
        if compiled is None or key != cached_key:
            compiled = self.settings().compiled()
            # the key's arrays are kept with it: an id is not reused while it is cached
            self._compiled = (key, arrays, compiled)
        return compiled

    def _settings_key(self) -> tuple[tuple, tuple]:
        """(key, arrays): the values :meth:`settings` derives from, each array by its
        ``id`` (a tuple that compares by value), and those arrays."""
        task = self.object_task
        regularization = self.regularization_task
        force_cone = self.force_cone
        cone = force_cone.cone
        joint_limit = self.joint_limit
        limits = joint_limit.limits
        c_pos, c_vel, table = limits.constants
        backend = self.backend
        gravity, group = self.cube_dynamics.gravity, limits.group
        slack_index, tau_max = joint_limit.slack_index, self.torque_limit.tau_max
        arrays = (gravity, table, group, slack_index, tau_max)
        key = (
            self.hand.tip_radius,
            self.grasp_stiffness,
            self.grasp_damping,
            task.weight,
            task.angular_weight,
            self.squeeze_task.weight,
            regularization.weight,
            regularization.table_weight,
            cone.n_faces,
            cone.f_min,
            cone.f_max,
            force_cone.slack_weight,
            c_pos,
            c_vel,
            joint_limit.slack_weight,
            getattr(backend, "tol", None),
            getattr(backend, "max_iter", None),
            id(gravity),
            id(table),
            id(group),
            id(slack_index),
            id(tau_max),
        )
        return key, arrays

    def plan_model(
        self, mass: float | None, friction: float | None, body_inertia: np.ndarray | None = None
    ) -> tuple[float, np.ndarray, float]:
        """(mass [kg], body inertia (3, 3) [kg m^2], pyramid slope) the plan takes: a
        command's ``cube_mass`` (None: :attr:`cube_mass`), the cube-frame inertia
        ``body_inertia`` (None: :attr:`cube_inertia` scaled by the mass's ratio to
        :attr:`cube_mass`), the cone's slope at the command's ``friction`` (None: the
        cone's own).

        Raises:
            InvalidInput: the mass or the friction is not None nor a finite number > 0.
        """
        check_plan_model(mass, friction)
        cone = self.force_cone.cone
        slope = cone.slope if friction is None else cone.slope_at(friction)
        if body_inertia is None:
            body_inertia = self.cube_inertia
            if mass is not None:
                body_inertia = body_inertia * (mass / self.cube_mass)
        return (self.cube_mass if mass is None else mass), body_inertia, slope

    def hand_inputs(self, state: HandState, tip_bias: np.ndarray) -> HandInputs:
        """The :class:`~handqp.solvers.wholehand_step.HandInputs` of a hand state, its
        bias with the joints' viscous friction, h + D dq [N m]; ``tip_bias``: the tips'
        dJ dq, (m, 3) [m/s^2]."""
        dq = state.dq
        return HandInputs(  # positional: the fields in order
            state.M,
            state.h + self.joint_damping * dq,
            state.jacobian,
            state.q,
            dq,
            state.tip_positions,
            tip_bias,
        )

    def step_data(self, state: HandState, command: ObjectCommand) -> WholeHandStep:
        """The :class:`~handqp.wholehand_variables.WholeHandStep` of a command
        (:func:`~handqp.control.wholehand_inputs.held_step`).

        Raises:
            InvalidInput: a field of the command is not finite or has the wrong shape.
        """
        variables = self._layout(*command_layout_fields(command))
        return held_step(
            self.hand,
            self._data,
            state,
            command,
            variables,
            self.cube_mass,
            self.cube_inertia,
            self.grasp_stiffness,
            self.grasp_damping,
            self.joint_damping,
        )

    def problem(self, state: HandState, step: WholeHandStep) -> EqualityQP:
        """The step's QP with its equalities (before elimination), by
        :func:`~handqp.solvers.wholehand_step.assemble_wholehand` (with the user's
        terms, :meth:`user_terms`:
        :func:`~handqp.solvers.wholehand_step.assemble_wholehand_with_terms`, their
        slack variables after x): the same QP as
        :func:`~handqp.solvers.equality_qp.build_equality_qp` of :attr:`tasks`,
        :attr:`constraints` and :attr:`equalities` when no user constraint is soft.

        Raises:
            InvalidInput: a field is not finite, M is not positive definite, or a user's
                term has the wrong shape.
        """
        mass, body_inertia, slope = self.plan_model(
            step.cube_mass, step.friction, body_inertia=step.cube_inertia
        )
        cube = CubeInputs(
            position=step.cube_position,
            rotation=np.eye(3),  # the step's inertia is in the world frame already
            velocity=step.cube_velocity,
            angular_velocity=step.cube_angular_velocity,
            contact_normals=step.contact_normals,
            squeeze=step.squeeze,
            acceleration_ref=step.acceleration_ref,
            angular_acceleration_ref=step.angular_acceleration_ref,
            tip_targets=step.tip_targets,
            mass=mass,
            body_inertia=body_inertia,
            slope=slope,
        )
        settings = self.compiled_settings()
        offsets = step.variables.offsets
        hand = tuple(self.hand_inputs(state, step.tip_bias))
        if self.extra_tasks or self.extra_constraints:
            terms = tuple(self.user_terms(state, step))
            assembled = assemble_wholehand_with_terms(settings, offsets, hand, tuple(cube), terms)
        else:
            assembled = assemble_wholehand(settings, offsets, hand, tuple(cube))
        status, P, q, G, h, lb, ub, A, b = assembled
        if status == SolveStatus.NOT_POSITIVE_DEFINITE:
            raise InvalidInput("M is not numerically positive definite")
        if status != SolveStatus.OK:
            raise InvalidInput("the whole-hand step's data (or the user's terms) are not finite")
        return EqualityQP(QPProblem(P, q, G, h, lb, ub, n_u=q.shape[0]), LinearEquality(A, b))

    def user_terms(self, state: HandState, step: WholeHandStep) -> QPTerms:
        """The user's tasks and constraints (``tasks``, ``constraints``) at this step,
        by their class methods, as :class:`~handqp.solvers.qp_step.QPTerms` on x (n =
        ``step.variables.n``): the active tasks' objectives summed, the active
        constraints' rows stacked in order (a soft constraint's rows on slack variables
        of their own, numbered after the earlier constraints'), their bounds
        intersected.

        Raises:
            InvalidInput: a task's objective is not (n, n) and (n,), a constraint's G is
                not (r, n), its h not (r,), its bounds not (n,), or a soft row names a
                slack outside its ``n_slack``.
        """
        n = step.variables.n
        H = c = None
        for task in self.extra_tasks:
            if not task.is_active(step):
                continue
            objective = task.active_objective(state, step)
            if objective.H.shape != (n, n) or objective.c.shape != (n,):
                raise InvalidInput(
                    f"{task!r}: objective of shapes {objective.H.shape} and "
                    f"{objective.c.shape}, expected ({n}, {n}) and ({n},) (x of the step)"
                )
            if H is None:
                H, c = objective.H, objective.c
            else:
                H, c = H + objective.H, c + objective.c
        G = h = slack_index = None
        rows_G: list[np.ndarray] = []
        rows_h: list[np.ndarray] = []
        rows_slack: list[np.ndarray] = []
        weights: list[float] = []
        lb = ub = None
        for constraint in self.extra_constraints:
            if not constraint.is_active(step):
                continue
            lin = constraint.compute(state, step)
            r = lin.n_rows
            if lin.G.shape != (r, n) or lin.h.shape != (r,):
                raise InvalidInput(
                    f"{constraint!r}: G of shape {lin.G.shape} and h of shape "
                    f"{lin.h.shape}, expected (r, {n}) and (r,) (x of the step)"
                )
            rows_G.append(lin.G)
            rows_h.append(lin.h)
            if lin.slack_index is None:
                rows_slack.append(self._constant("hard rows", r))
            else:
                index = np.asarray(lin.slack_index, dtype=np.int64)
                if index.shape != (r,) or (r and (index.min() < 0 or index.max() >= lin.n_slack)):
                    raise InvalidInput(
                        f"{constraint!r}: slack_index must give each of the {r} rows a "
                        f"slack in [0, {lin.n_slack})"
                    )
                rows_slack.append(len(weights) + index if weights else index)
                weights.extend([constraint.slack_weight] * lin.n_slack)
            if lin.lb is not None:
                if np.shape(lin.lb) != (n,):
                    raise InvalidInput(f"{constraint!r}: lb must have shape ({n},)")
                lb = np.array(lin.lb, dtype=float) if lb is None else np.maximum(lb, lin.lb)
            if lin.ub is not None:
                if np.shape(lin.ub) != (n,):
                    raise InvalidInput(f"{constraint!r}: ub must have shape ({n},)")
                ub = np.array(lin.ub, dtype=float) if ub is None else np.minimum(ub, lin.ub)
        if len(rows_G) == 1:
            G, h, slack_index = rows_G[0], rows_h[0], rows_slack[0]
        elif rows_G:
            G, h = np.vstack(rows_G), np.concatenate(rows_h)
            slack_index = np.concatenate(rows_slack)
        return QPTerms(
            H=self._constant("zeros", n, n) if H is None else np.ascontiguousarray(H, dtype=float),
            c=self._constant("zeros", n) if c is None else np.ascontiguousarray(c, dtype=float),
            G=self._constant("zeros", 0, n) if G is None else np.ascontiguousarray(G, dtype=float),
            h=self._constant("zeros", 0) if h is None else np.ascontiguousarray(h, dtype=float),
            slack_index=self._constant("hard rows", 0) if slack_index is None else slack_index,
            slack_weights=np.array(weights, dtype=float) if weights else self._constant("zeros", 0),
            lb=self._constant("-inf", n) if lb is None else lb,
            ub=self._constant("inf", n) if ub is None else ub,
        )

    def _constant(self, kind: str, *shape: int) -> np.ndarray:
        """An array of ``shape`` filled by ``kind``: "zeros", "-inf", "inf" (float64) or
        "hard rows" (-1, int64), made once per kind and shape and only ever read (not
        flagged read-only: numba would compile the step again for that type)."""
        key = (kind, *shape)
        array = self._constants.get(key)
        if array is None:
            if kind == "hard rows":
                array = np.full(shape, -1, dtype=np.int64)
            else:
                array = np.full(shape, {"zeros": 0.0, "-inf": -np.inf, "inf": np.inf}[kind])
            self._constants[key] = array
        return array

    def plan(self, state: HandState, step: WholeHandStep) -> tuple[np.ndarray | None, str]:
        """Solve the step's QP with the backend: (x, "") or (None, what went wrong)."""
        reduced = eliminate_equalities(self.problem(state, step))
        self.last_reduced = reduced
        scale = 1.0 + float(np.max(np.abs(reduced.x0)))
        if reduced.residual > CONSISTENCY * scale:
            return None, f"contact equations inconsistent (residual {reduced.residual:.3g})"
        result = self.backend.solve(reduced.problem)
        if not result.found:
            return None, f"{self.backend.name}: {result.status}"
        return reduced.x(result.x), ""

    def torque(self, state: HandState, command: object) -> TorqueResult:
        """The torque for this step; never raises (failures fall back, see the module)."""
        if not isinstance(command, ObjectCommand):
            self.last_plan = None
            return self.fingertip.torque(state, command)  # type: ignore[arg-type]
        self.stats["steps"] += 1
        self.last_plan = None
        start = perf_counter()
        try:
            solve = (
                self._solve_compiled
                if isinstance(self.backend, GoldfarbIdnaniBackend)
                else self._solve_backend
            )
            variables, x, tau, clipping, slacks, reason = solve(state, command)
        except Exception as err:  # the control loop must never see an exception
            x, reason = None, f"{type(err).__name__}: {err}"
        solve_time = perf_counter() - start
        if x is None:
            return self._fallback(state, command, reason)
        self.stats["plans"] += 1
        self.last_plan = PlanBlocks(variables, x)
        contact_slack, joint_slack, terms_slack = slacks
        slack = max(contact_slack, joint_slack, terms_slack)
        if clipping > 1e-9:
            return TorqueResult(tau, Status.CLIPPED, True, False, slack, solve_time)
        if slack > self.slack_tolerance:
            if terms_slack > max(contact_slack, joint_slack):
                detail = f"the user constraints' rows needed {terms_slack:.3g} of slack"
            elif contact_slack >= joint_slack:
                detail = f"the contact-force rows needed {contact_slack:.3g} N of slack"
            else:
                detail = f"the joint-limit rows needed {joint_slack:.3g} N m of slack"
            return TorqueResult(tau, Status.SLACK, False, False, slack, solve_time, detail)
        return TorqueResult(tau, Status.OK, False, False, slack, solve_time)

    def _solve_compiled(self, state: HandState, command: ObjectCommand) -> tuple:
        """The held step by :func:`~handqp.solvers.wholehand_step.solve_wholehand` (with
        the user's terms: :func:`~handqp.solvers.wholehand_step.solve_wholehand_with_terms`):
        (variables, x, tau, clipping, (contact slack, joint slack, terms' slack), "") or,
        when it cannot plan, x = None and the reason last."""
        mass, body_inertia, slope = self.plan_model(command.cube_mass, command.friction)
        cube = cube_inputs(command, self.hand.n_fingers, mass, body_inertia, slope)
        variables = self._layout(cube.position, cube.acceleration_ref)
        tip_bias = state_tip_bias(self.hand, self._data, state)
        hand = self.hand_inputs(state, tip_bias)
        tau = np.empty(self.hand.nv)
        settings = self.compiled_settings()
        # plain tuples: numba types them faster than named ones
        if self.extra_tasks or self.extra_constraints:
            step = step_of_inputs(
                variables,
                state.tip_positions,
                self.hand.tip_radius,
                cube,
                tip_bias,
                command.friction,
                self.grasp_stiffness,
                self.grasp_damping,
                self.joint_damping,
            )
            terms = self.user_terms(state, step)
            x = np.empty(variables.n + terms.slack_weights.shape[0])
            status, solver, residual, clipping, *slacks = solve_wholehand_with_terms(
                settings, variables.offsets, tuple(hand), tuple(cube), tuple(terms), x, tau
            )
        else:
            x = np.empty(variables.n)
            status, solver, residual, clipping, *slacks = solve_wholehand(
                settings, variables.offsets, tuple(hand), tuple(cube), x, tau
            )
        if status == SolveStatus.OK:
            return variables, x, tau, clipping, slacks, ""
        if status == SolveStatus.INCONSISTENT:
            reason = f"contact equations inconsistent (residual {residual:.3g})"
        elif status == SolveStatus.SOLVER_FAILED:
            reason = f"{self.backend.name}: {SolveStatus(solver).message}"
        elif status == SolveStatus.NOT_POSITIVE_DEFINITE:
            reason = "M is not numerically positive definite"
        elif status == SolveStatus.NOT_FINITE_PLAN:
            reason = "non-finite plan"
        else:
            self.step_data(state, command)  # raises the specific InvalidInput
            reason = (
                "the hand state or the user's terms are not finite"
                if self.extra_tasks or self.extra_constraints
                else "the hand state is not finite"
            )
        return variables, None, None, 0.0, (0.0, 0.0, 0.0), reason

    def _solve_backend(self, state: HandState, command: ObjectCommand) -> tuple:
        """The held step by :meth:`plan` with the backend: what :meth:`_solve_compiled`
        returns."""
        step = self.step_data(state, command)
        x, reason = self.plan(state, step)
        none = (0.0, 0.0, 0.0)
        if x is None or not np.isfinite(x).all():
            return step.variables, None, None, 0.0, none, reason or "non-finite plan"
        parts = step.variables.split(x)
        raw = joint_torque(state, parts["ddq"], parts["forces"], self.joint_damping)
        if not np.isfinite(raw).all():
            return step.variables, None, None, 0.0, none, "non-finite torque"
        tau = self.hand.clip_torque(raw)
        slacks = (
            float(np.max(parts["contact_slack"], initial=0.0)),
            float(np.max(parts["joint_slack"], initial=0.0)),
            float(np.max(x[step.variables.n :], initial=0.0)),
        )
        return step.variables, x, tau, float(np.max(np.abs(tau - raw))), slacks, ""

    def _layout(self, center: np.ndarray, acceleration: np.ndarray) -> WholeHandVariables:
        """The step's variables: with f_t at the floor unless the reference lifts (a_z > 0)."""
        table = bool(
            center[2] <= self.cube_half_size + self.table_margin and acceleration[2] <= 0.0
        )
        variables = self._variables.get(table)
        if variables is None:
            variables = self._variables[table] = WholeHandVariables(
                self.hand.nv, self.hand.n_fingers, table
            )
        return variables

    def _fallback(self, state: HandState, command: CartesianCommand, reason: str) -> TorqueResult:
        self.stats["fallbacks"] += 1
        self.last_plan = None
        return self.fingertip.fallback(state, command, f"whole-hand QP: {reason}")
