"""The per-step inputs of a QPInnerMap step beside the hand state: contacts, measured
torque, posture error, and the terms of the tasks and constraints outside the default
set (computed by their class methods, then added to the default QP)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from handqp.constraints.constraint import active_rows
from handqp.control.inner_map import Status, TorqueResult
from handqp.errors import InvalidInput
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.qp_step import (
    NOT_POSITIVE_DEFINITE,
    OK,
    add_terms,
    assemble,
    clip_command,
    contact_fingers,
    qp_shape,
)
from handqp.tasks.contact_map import ContactMap

if TYPE_CHECKING:
    from handqp.control.command import CartesianCommand
    from handqp.control.qp_inner_map import QPInnerMap
    from handqp.hand_state import HandState

__all__ = [
    "StepTerms",
    "fallback",
    "closed_form",
    "contact_map",
    "solve_problem",
    "step_result",
    "step_terms",
]


class StepTerms(NamedTuple):
    """What a step of the default QP reads beside the state and the forces.

    Attributes:
        normals: the command's contact normals (m, 3) while a grasp is held and the
            grasp term is on, else (0, 3).
        external_torque: tau_ext of the joint-limit rows (nv,) [N m] (zeros: none).
        posture_error: the posture task's e (nv,) [N m] (zeros while it is off).
        extra: the other tasks' and constraints' terms as
            :func:`~handqp.solvers.qp_step.add_terms` takes them, or None.
        n_slack: slack variables of ``extra``.
        layout: their slack blocks, by constraint name (columns after the default QP's).
    """

    normals: np.ndarray
    external_torque: np.ndarray
    posture_error: np.ndarray
    extra: tuple | None = None
    n_slack: int = 0
    layout: dict | None = None

    def problem(self, qp: QPInnerMap, state: HandState, forces: np.ndarray) -> QPProblem:
        """The step's QP as a :class:`QPProblem` (for a backend's solve or inspection).

        Raises:
            InvalidInput: M or a tip's J J^T is not numerically positive definite.
        """
        hand = qp.hand
        nv, m = hand.nv, hand.n_fingers
        fingers = contact_fingers(self.normals)
        k = fingers.shape[0]
        n0, r0 = qp_shape(nv, m, k, qp.friction_cone.n_faces)
        n, r = n0 + self.n_slack, r0 + (0 if self.extra is None else self.extra[3].shape[0])
        P, q, G, h = np.empty((n, n)), np.empty(n), np.empty((r, n)), np.empty(r)
        lb, ub = np.empty(n), np.empty(n)
        normals = self.normals if k else np.zeros((m, 3))
        status = assemble(
            state.jacobian, state.M, state.h, state.q, state.dq, forces, normals, fingers,
            self.external_torque, self.posture_error, *qp.default.arguments(),  # type: ignore[union-attr]
            P, q, G, h, lb, ub,
        )  # fmt: skip
        if status == NOT_POSITIVE_DEFINITE or status != OK:
            raise InvalidInput("M or a tip's J J^T is not numerically positive definite")
        if self.extra is not None:
            add_terms(*self.extra, nv, n0, r0, P, q, G, h, lb, ub)
        layout = {"1:JointLimit": slice(nv, nv + m)}
        if k:
            layout["2:FrictionCone"] = slice(nv + m, n0)
        for name, block in (self.layout or {}).items():
            layout[name] = slice(n0 + block.start, n0 + block.stop)
        return QPProblem(P, q, G, h, lb, ub, n_u=nv, slack_layout=layout)


def _normals(qp: QPInnerMap, command: CartesianCommand) -> np.ndarray:
    """The command's contact normals (m, 3) while a grasp is held, else (0, 3)."""
    normals = command.contact_normals
    if not (qp.grasp_term and command.grasp_held) or normals is None:
        return qp._no_normals
    if type(normals) is not np.ndarray or normals.dtype != np.float64:
        normals = np.asarray(normals, dtype=float)
    if normals.shape != qp._forces_shape:
        raise InvalidInput(f"contact_normals must have shape ({qp.hand.n_fingers}, 3)")
    if not normals.flags.c_contiguous:
        normals = np.ascontiguousarray(normals)
    return normals


def contact_map(
    qp: QPInnerMap,
    state: HandState,
    command: CartesianCommand,
    normals: np.ndarray | None = None,
) -> ContactMap | None:
    """The contact map of the fingers in contact while a grasp is held, else None.

    A finger is in contact when its row of ``command.contact_normals`` is finite and
    non-zero; its point is the row of ``command.contact_points`` (or its tip). D, the
    points and the unit normals are computed when a task or constraint first reads them.
    ``normals``: the step's checked contact normals when the caller has them.
    """
    if normals is None:
        normals = _normals(qp, command)
    fingers = contact_fingers(normals)
    if fingers.shape[0] == 0:
        return None
    listed = tuple(fingers.tolist())
    joints = qp._contact_joints.get(listed)
    if joints is None:  # at most 2^m keys
        joints = qp._contact_joints[listed] = tuple(qp.hand.finger_joints[i] for i in listed)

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
            qp.hand.finger_joints,
            fingers,  # type: ignore[arg-type]
            damping=qp.contact_damping,
        ).matrix

    return ContactMap(matrix, fingers, joints, points=points, normals=unit_normals)  # type: ignore[arg-type]


_NO_TERMS: dict[int, tuple[np.ndarray, ...]] = {}


def _no_terms(nv: int) -> tuple[np.ndarray, ...]:
    """The empty terms of nv joints, made once and only ever read: no rows (0, nv), an
    empty float and int vector, bounds -inf and +inf (nv,)."""
    terms = _NO_TERMS.get(nv)
    if terms is None:
        terms = _NO_TERMS[nv] = (
            np.zeros((0, nv)), np.zeros(0), np.zeros(0, dtype=np.int64),
            np.full(nv, -np.inf), np.full(nv, np.inf),
        )  # fmt: skip
    return terms


def step_terms(
    qp: QPInnerMap, state: HandState, command: CartesianCommand, check_finite: bool = True
) -> StepTerms:
    """The step's :class:`StepTerms`.

    ``check_finite=False`` leaves the finiteness of the measured contact torque to the
    caller (the compiled step checks it).

    Raises:
        InvalidInput: a measurement or the normals are malformed, or a task or
            constraint rejects the step.
    """
    normals = _normals(qp, command)
    torque = qp.joint_limit.external_torque(state, command, check_finite)
    posture = qp.posture_task
    error = posture.compute_error(state, command) if posture.weight > 0 else qp._zeros
    constraints = qp.extra_constraints
    if not (
        constraints
        or qp.extra_tasks
        or qp.wrench_task.weight > 0
        or qp.contact_force_task.weight > 0
    ):
        return StepTerms(normals, qp._zeros if torque is None else torque, error)
    tasks = [t for t in (qp.wrench_task, qp.contact_force_task, *qp.extra_tasks) if t.weight > 0]
    contacts = contact_map(qp, state, command, normals)
    nv = state.q.shape[0]
    H = c = None
    for task in tasks:
        if task.is_active(command, contacts):
            objective = task.active_objective(state, command, contacts)
            if H is None:
                H, c = objective.H, objective.c
            else:
                H, c = H + objective.H, c + objective.c
    if H is None:
        H, c = np.zeros((nv, nv)), qp._zeros
    torque = qp._zeros if torque is None else torque
    H = np.ascontiguousarray(H, dtype=float)
    c = np.ascontiguousarray(c, dtype=float)
    no_rows, empty, no_slack, lower, upper = _no_terms(nv)
    if not constraints:
        extra = (H, c, no_rows, empty, no_slack, empty, lower, upper)
        return StepTerms(normals, torque, error, extra, 0, {})
    rows_G: list[np.ndarray] = []
    rows_h: list[np.ndarray] = []
    rows_slack: list[np.ndarray] = []
    weights: list[float] = []
    lb, ub = lower.copy(), upper.copy()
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
    G = np.vstack(rows_G) if rows_G else no_rows
    h = np.concatenate(rows_h) if rows_h else np.zeros(0)
    slack = np.concatenate(rows_slack) if rows_slack else np.zeros(0, dtype=np.int64)
    extra = (H, c, np.ascontiguousarray(G), h, slack, np.array(weights, dtype=float), lb, ub)
    return StepTerms(normals, torque, error, extra, len(weights), layout)


def closed_form(problem: QPProblem) -> np.ndarray | None:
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


def solve_problem(
    qp: QPInnerMap, state: HandState, command: CartesianCommand, problem: QPProblem
) -> TorqueResult:
    """A step of ``qp`` by its backend's solve of ``problem`` (or the feasible closed
    form, with ``closed_form_first``), clipped."""
    from time import perf_counter

    u = closed_form(problem) if qp.closed_form_first else None
    slack = joint_slack = solve_time = 0.0
    if u is None:
        qp.stats["qp_solves"] += 1
        start = perf_counter()
        result = qp.backend.solve(problem)
        solve_time = perf_counter() - start
        qp.last_result = result
        if not result.found:
            return fallback(qp, state, command, f"{qp.backend.name}: {result.status}")
        u = result.x[: result.n_u]
        slack = result.max_slack
        block = problem.slack_layout.get("1:JointLimit")
        if block is not None and block.stop > block.start:
            joint_slack = float(np.max(result.x[block]))
    tau = np.empty(qp.hand.nv)
    excess = clip_command(state.h, np.ascontiguousarray(u), qp.hand.tau_max, tau)
    return step_result(qp, state, command, tau, excess, slack, joint_slack, solve_time)


def fallback(
    qp: QPInnerMap, state: HandState, command: CartesianCommand, reason: str
) -> TorqueResult:
    """The clipped closed form (zero torque if that is not finite)."""
    from handqp.control.pseudo_inverse import damped_pseudo_inverse_torque

    qp.stats["fallbacks"] += 1
    forces = np.asarray(command.forces, dtype=float)
    raw = state.h.copy()
    if forces.shape == qp._forces_shape and np.isfinite(forces).all():
        try:
            u = damped_pseudo_inverse_torque(state.jacobian, forces, qp.damping)
        except np.linalg.LinAlgError:
            u = np.zeros(qp.hand.nv)
        if np.isfinite(u).all():
            raw += u
    tau = qp.hand.clip_torque(raw) if np.isfinite(raw).all() else np.zeros(qp.hand.nv)
    return TorqueResult(
        tau=tau,
        status=Status.FALLBACK,
        clipped=bool(np.any(tau != raw)),
        fallback=True,
        detail=reason,
    )


def step_result(
    qp: QPInnerMap,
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
        return fallback(qp, state, command, "non-finite torque")
    if excess > 1e-9:
        qp.stats["final_clips"] += 1
        return TorqueResult(tau, _CLIPPED, True, False, slack, solve_time)
    if joint_slack > qp.slack_tolerance:
        return TorqueResult(
            tau, _SLACK, False, False, slack, solve_time,
            f"the joint-limit rows needed {joint_slack:.3g} N m of slack",
        )  # fmt: skip
    return TorqueResult(tau, _OK, False, False, slack, solve_time)


_OK, _CLIPPED, _SLACK = Status.OK, Status.CLIPPED, Status.SLACK  # read once, not per step
