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
(:func:`~handqp.solvers.wholehand_step.solve_wholehand`), with any other backend the
same QP (:meth:`WholeHandInnerMap.problem`) goes to that backend. The command is
:math:`\tau = M \ddot q + h + D \dot q + J^T f` of the solution (D: the joints' viscous
friction, ``joint_damping``).
Any failure (a failed solve, inconsistent equations, bad data) gives the clipped
closed form of the step's fingertip command, ``Status.FALLBACK``.

Any other command (the approach phases' :class:`~handqp.control.command.CartesianCommand`)
goes to a :class:`~handqp.control.qp_inner_map.QPInnerMap` (the fingertip tasks); the
derivation is in ``docs/guides/wholehand.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from time import perf_counter
from typing import cast

import numpy as np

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
    command_arrays,
    command_layout_fields,
    held_step,
    kernel_arguments,
    tip_bias_accelerations,
)
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.rrc import world
from handqp.solvers.backend import QPBackend
from handqp.solvers.equality_qp import EqualityQP, ReducedQP, eliminate_equalities
from handqp.solvers.goldfarb_idnani import STATUS, GoldfarbIdnaniBackend
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.registry import get_backend
from handqp.solvers.wholehand_step import (
    CONSISTENCY,
    INCONSISTENT,
    NOT_FINITE_PLAN,
    NOT_POSITIVE_DEFINITE,
    OK,
    SOLVER_FAILED,
    assemble_wholehand,
    solve_wholehand,
)
from handqp.tasks.object_acceleration_task import ObjectAccelerationTask
from handqp.tasks.regularization_task import RegularizationTask
from handqp.tasks.squeeze_task import SqueezeTask
from handqp.tasks.task import check_weight
from handqp.wholehand_variables import WholeHandStep, WholeHandVariables

__all__ = ["WholeHandInnerMap", "tip_bias_accelerations"]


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

    Attributes:
        stats: counters: steps, plans (whole-hand QPs solved), fallbacks.
        last_plan: the named blocks of the last plan's x (None before the first or
            after a fallback), see :meth:`WholeHandVariables.split`.
    """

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
        self.last_plan: dict[str, np.ndarray] | None = None
        self.last_reduced: ReducedQP | None = None

    @property
    def tasks(self) -> list:
        """The whole-hand QP's tasks."""
        return [self.object_task, self.squeeze_task, self.regularization_task]

    @property
    def constraints(self) -> list:
        """The whole-hand QP's inequality constraints."""
        return [self.force_cone, self.torque_limit, self.joint_limit, self.table]

    @property
    def equalities(self) -> list:
        """The whole-hand QP's equality constraints."""
        return [self.cube_dynamics, self.contact_kinematics]

    def reset(self) -> None:
        """Start an episode (forget the last plan)."""
        self.last_plan = None
        self.last_reduced = None

    def step_data(self, state: HandState, command: ObjectCommand) -> WholeHandStep:
        """The :class:`~handqp.wholehand_variables.WholeHandStep` of a command
        (:func:`~handqp.control.wholehand_inputs.held_step`).

        Raises:
            InvalidInput: a field of the command is not finite or has the wrong shape.
        """
        variables = self._layout(*command_layout_fields(command))
        return held_step(
            self.hand, self._data, state, command, variables, self.cube_mass,
            self.cube_inertia, self.grasp_stiffness, self.grasp_damping, self.joint_damping,
        )  # fmt: skip

    def problem(self, state: HandState, step: WholeHandStep) -> EqualityQP:
        """The step's QP with its equalities (before elimination), by
        :func:`~handqp.solvers.wholehand_step.assemble_wholehand`: the same QP as
        :func:`~handqp.solvers.equality_qp.build_equality_qp` of :attr:`tasks`,
        :attr:`constraints` and :attr:`equalities`.

        Raises:
            InvalidInput: a field is not finite, or M is not positive definite.
        """
        arguments = kernel_arguments(
            self, state, step.variables, step.cube_position, np.eye(3), step.cube_velocity,
            step.cube_angular_velocity, step.contact_normals, step.squeeze,
            step.acceleration_ref, step.angular_acceleration_ref, step.tip_targets,
            step.tip_bias, body_inertia=step.cube_inertia, mass=step.cube_mass,
            friction=step.friction,
        )  # fmt: skip
        status, P, q, G, h, lb, ub, A, b = assemble_wholehand(*arguments)
        if status == NOT_POSITIVE_DEFINITE:
            raise InvalidInput("M is not numerically positive definite")
        if status != OK:
            raise InvalidInput("the whole-hand step's data are not finite")
        return EqualityQP(QPProblem(P, q, G, h, lb, ub, n_u=q.shape[0]), LinearEquality(A, b))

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
            variables, x, tau, clipping, contact_slack, joint_slack, reason = solve(state, command)
        except Exception as err:  # the control loop must never see an exception
            x, reason = None, f"{type(err).__name__}: {err}"
        solve_time = perf_counter() - start
        if x is None:
            return self._fallback(state, command, reason)
        self.stats["plans"] += 1
        self.last_plan = variables.split(x)
        slack = max(contact_slack, joint_slack)
        if clipping > 1e-9:
            return TorqueResult(tau, Status.CLIPPED, True, False, slack, solve_time)
        if slack > self.slack_tolerance:
            detail = (
                f"the contact-force rows needed {contact_slack:.3g} N of slack"
                if contact_slack >= joint_slack
                else f"the joint-limit rows needed {joint_slack:.3g} N m of slack"
            )
            return TorqueResult(tau, Status.SLACK, False, False, slack, solve_time, detail)
        return TorqueResult(tau, Status.OK, False, False, slack, solve_time)

    def _solve_compiled(self, state: HandState, command: ObjectCommand) -> tuple:
        """The held step by :func:`~handqp.solvers.wholehand_step.solve_wholehand`:
        (variables, x, tau, clipping, contact slack, joint slack, "") or, when it
        cannot plan, x = None and the reason last."""
        fields = command_arrays(command, self.hand.n_fingers)
        variables = self._layout(fields[0], fields[6])
        arguments = kernel_arguments(
            self, state, variables, *fields,
            tip_bias_accelerations(self.hand, self._data, state.q, state.dq),
            mass=command.cube_mass, friction=command.friction,
        )  # fmt: skip
        backend = cast(GoldfarbIdnaniBackend, self.backend)
        x = np.empty(variables.n)
        tau = np.empty(self.hand.nv)
        status, solver, residual, clipping, contact_slack, joint_slack = solve_wholehand(
            arguments, backend.tol, backend.max_iter, x, tau
        )
        if status == OK:
            return variables, x, tau, clipping, contact_slack, joint_slack, ""
        if status == INCONSISTENT:
            reason = f"contact equations inconsistent (residual {residual:.3g})"
        elif status == SOLVER_FAILED:
            reason = f"{backend.name}: {STATUS[solver]}"
        elif status == NOT_POSITIVE_DEFINITE:
            reason = "M is not numerically positive definite"
        elif status == NOT_FINITE_PLAN:
            reason = "non-finite plan"
        else:
            self.step_data(state, command)  # raises the specific InvalidInput
            reason = "the hand state is not finite"
        return variables, None, None, 0.0, 0.0, 0.0, reason

    def _solve_backend(self, state: HandState, command: ObjectCommand) -> tuple:
        """The held step by :meth:`plan` with the backend: what :meth:`_solve_compiled`
        returns."""
        step = self.step_data(state, command)
        x, reason = self.plan(state, step)
        if x is None or not np.isfinite(x).all():
            return step.variables, None, None, 0.0, 0.0, 0.0, reason or "non-finite plan"
        parts = step.variables.split(x)
        raw = joint_torque(state, parts["ddq"], parts["forces"], self.joint_damping)
        if not np.isfinite(raw).all():
            return step.variables, None, None, 0.0, 0.0, 0.0, "non-finite torque"
        tau = self.hand.clip_torque(raw)
        return (
            step.variables, x, tau, float(np.max(np.abs(tau - raw))),
            float(np.max(parts["contact_slack"], initial=0.0)),
            float(np.max(parts["joint_slack"], initial=0.0)), "",
        )  # fmt: skip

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
