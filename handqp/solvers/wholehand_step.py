r"""The whole-hand QP of a held grasp, assembled, reduced and solved in one call.

:func:`assemble_wholehand` writes the QP of
:class:`~handqp.control.wholehand_inner_map.WholeHandInnerMap` over
x = [ddq; f; a; alpha; f_t; s_c; s_q] (:class:`~handqp.wholehand_variables.WholeHandVariables`)
by composing the kernels its tasks and constraints call, in the order
:func:`~handqp.solvers.equality_qp.build_equality_qp` adds them:

* objective: :func:`~handqp.tasks.object_acceleration_task.add_object_acceleration_objective`,
  :func:`~handqp.tasks.squeeze_task.add_squeeze_objective`,
  :func:`~handqp.tasks.regularization_task.add_regularization_objective`;
* rows: :func:`~handqp.constraints.contact_force_cone.force_cone_rows`,
  :func:`~handqp.constraints.dynamic_torque_limit.dynamic_torque_rows`,
  :func:`~handqp.constraints.joint_acceleration_limit.joint_acceleration_rows`, the
  slack blocks by :func:`~handqp.constraints.slack.add_slack`, then
  :func:`~handqp.constraints.table_support.table_bounds`;
* equalities: :func:`~handqp.constraints.cube_dynamics.cube_dynamics_rows`, then
  :func:`~handqp.constraints.contact_kinematics.contact_kinematics_rows` (with
  :func:`~handqp.constraints.contact_kinematics.grasp_holding`).

:func:`solve_wholehand` adds the reduction (:func:`~handqp.solvers.equality_qp.eliminate`),
the solve (:func:`~handqp.solvers.goldfarb_idnani.solve_dense`) and the joint torque
(:func:`~handqp.constraints.dynamic_torque_limit.write_joint_torque`), so that a held
step crosses from Python into compiled code once.

A user's tasks and constraints on x (computed by their class methods, as
:class:`~handqp.solvers.qp_step.QPTerms`) join the same call:
:func:`assemble_wholehand_with_terms` and :func:`solve_wholehand_with_terms` add their
objective (H, c), their rows G x <= h (soft rows with slack variables after x) and their
bounds to the built-in QP before the reduction
(:func:`~handqp.solvers.qp_step.add_terms`).

The kernels read the settings by name from one
:class:`~handqp.solvers.wholehand_settings.CompiledWholeHandSettings`, the step's
arrays from a :class:`HandInputs` (the hand state) and a :class:`CubeInputs` (the
command's cube, contacts and references); they report a
:class:`~handqp.solvers.status.SolveStatus`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.contact_force_cone import force_cone_rows
from handqp.constraints.contact_kinematics import contact_kinematics_rows, grasp_holding
from handqp.constraints.cube_dynamics import cube_dynamics_rows
from handqp.constraints.dynamic_torque_limit import dynamic_torque_rows, write_joint_torque
from handqp.constraints.joint_acceleration_limit import joint_acceleration_rows
from handqp.constraints.slack import add_slack
from handqp.constraints.table_support import table_bounds
from handqp.linalg import clip
from handqp.solvers.equality_qp import eliminate
from handqp.solvers.goldfarb_idnani import solve_dense, workspace_size
from handqp.solvers.qp_step import QPTerms, add_terms
from handqp.solvers.status import SolveStatus
from handqp.tasks.object_acceleration_task import add_object_acceleration_objective
from handqp.tasks.object_wrench_task import write_grasp_matrix
from handqp.tasks.regularization_task import add_regularization_objective
from handqp.tasks.squeeze_task import add_squeeze_objective
from handqp.wholehand_variables import CONTACT_SLACK, FORCES, JOINT_SLACK, SIZE

__all__ = [
    "CONSISTENCY",
    "CubeInputs",
    "HandInputs",
    "assemble_wholehand",
    "assemble_wholehand_with_terms",
    "solve_wholehand",
    "solve_wholehand_with_terms",
]

CONSISTENCY = 1e-8
"""The equalities hold when their residual is at most this times 1 + max |x0|."""


class HandInputs(NamedTuple):
    """The per-step arrays of the hand state, world frame.

    Attributes:
        M: the joint-space inertia, (nv, nv).
        bias: h + D dq, the nonlinear effects and the joints' viscous friction, (nv,)
            [N m].
        jacobian: the stacked tip Jacobians J, (3 m, nv).
        q, dq: joint positions [rad] and velocities [rad/s], (nv,).
        tip_positions: the tip centres, (m, 3) [m].
        tip_bias: each tip's dJ_i dq, (m, 3) [m/s^2].
    """

    M: np.ndarray
    bias: np.ndarray
    jacobian: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tip_positions: np.ndarray
    tip_bias: np.ndarray


class CubeInputs(NamedTuple):
    """The per-step cube, contacts and references of a held step, world frame.

    Attributes:
        position: the cube centre c, (3,) [m].
        rotation: the cube's orientation, (3, 3) (cube frame to world).
        velocity: the centre's velocity, (3,) [m/s].
        angular_velocity: omega, (3,) [rad/s].
        contact_normals: the inward face normals, (m, 3), any non-zero length.
        squeeze: each finger's target normal force, (m,) [N].
        acceleration_ref: a_ref, (3,) [m/s^2].
        angular_acceleration_ref: alpha_ref, (3,) [rad/s^2].
        tip_targets: the grasp-time tip centres p_i*, (m, 3) [m].
        mass: the cube mass m_o the plan takes [kg].
        body_inertia: its inertia about the centre in the cube frame, (3, 3) [kg m^2].
        slope: the friction pyramid's slope mu' the plan takes.
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    contact_normals: np.ndarray
    squeeze: np.ndarray
    acceleration_ref: np.ndarray
    angular_acceleration_ref: np.ndarray
    tip_targets: np.ndarray
    mass: float
    body_inertia: np.ndarray
    slope: float


@kernel
def _finite(a: np.ndarray) -> bool:
    """Whether every entry of ``a`` is finite (read in place, no temporary array)."""
    for value in a.flat:
        if not np.isfinite(value):
            return False
    return True


@kernel
def _terms_finite(terms) -> bool:
    """Whether the terms' objective, rows and slack weights are finite (their bounds may
    be infinite, not NaN)."""
    return (
        _finite(terms.H)
        and _finite(terms.c)
        and _finite(terms.G)
        and _finite(terms.h)
        and _finite(terms.slack_weights)
        and not np.any(np.isnan(terms.lb))
        and not np.any(np.isnan(terms.ub))
    )


@kernel
def _no_terms() -> QPTerms:
    """Empty terms (never read: the built-in QP alone)."""
    empty = np.empty(0)
    return QPTerms(
        H=np.empty((0, 0)),
        c=empty,
        G=np.empty((0, 0)),
        h=empty,
        slack_index=np.empty(0, dtype=np.int64),
        slack_weights=empty,
        lb=empty,
        ub=empty,
    )


@kernel
def assemble_wholehand(settings, offsets, hand, cube):
    """The whole-hand QP of the module: (status, P, q, G, h, lb, ub, A, b).

    Args:
        settings: the :class:`~handqp.solvers.wholehand_settings.CompiledWholeHandSettings`
            of the tasks and constraints.
        offsets: :attr:`~handqp.wholehand_variables.WholeHandVariables.offsets`.
        hand: the step's :class:`HandInputs`, or its fields as a plain tuple (from
            Python numba types a plain tuple faster than a named one).
        cube: the step's :class:`CubeInputs`, or its fields as a plain tuple.

    Returns:
        a :class:`~handqp.solvers.status.SolveStatus` (OK, NOT_FINITE_INPUT or
        NOT_POSITIVE_DEFINITE) and the arrays: P (n, n), q (n,), G (r, n), h (r,), lb,
        ub (n,), A (6 + 3 m, n), b; n = ``offsets[SIZE]``, r = m (n_faces + 2) + 4 nv.
    """
    return _assemble(settings, offsets, HandInputs(*hand), CubeInputs(*cube), _no_terms(), False)


@kernel
def assemble_wholehand_with_terms(settings, offsets, hand, cube, terms):
    """:func:`assemble_wholehand` with a user's tasks and constraints added by
    :func:`~handqp.solvers.qp_step.add_terms`.

    ``terms``: a :class:`~handqp.solvers.qp_step.QPTerms` on x (its H (n, n), c (n,), G
    (r_t, n), lb and ub (n,) over the n = ``offsets[SIZE]`` entries of x), or its fields
    as a plain tuple. Its rows follow the built-in ones; its s slack variables follow x
    (the QP has n + s variables, A zero on them). Terms that are not finite (bounds: not
    NaN) give NOT_FINITE_INPUT.
    """
    return _assemble(settings, offsets, HandInputs(*hand), CubeInputs(*cube), QPTerms(*terms), True)


@kernel
def _assemble(settings, offsets, hand, cube, terms, with_terms):
    """:func:`assemble_wholehand_with_terms`, or :func:`assemble_wholehand` when
    ``with_terms`` is False (``terms`` is then not read)."""
    M, bias, J, q, dq = hand.M, hand.bias, hand.jacobian, hand.q, hand.dq
    tips, tip_bias = hand.tip_positions, hand.tip_bias
    center, rotation, normals = cube.position, cube.rotation, cube.contact_normals
    velocity, omega, squeeze = cube.velocity, cube.angular_velocity, cube.squeeze
    acceleration_ref = cube.acceleration_ref
    angular_acceleration_ref = cube.angular_acceleration_ref
    targets = cube.tip_targets
    nv = q.shape[0]
    m = tips.shape[0]
    n0 = offsets[SIZE]
    n_faces = settings.face_cos.shape[0]
    r0 = m * (n_faces + 2) + 4 * nv
    n, r = n0, r0
    if with_terms:  # the terms' slack variables after x, their rows after the built-in
        n += terms.slack_weights.shape[0]
        r += terms.h.shape[0]
    P, qv = np.zeros((n, n)), np.zeros(n)
    G, h = np.zeros((r, n)), np.zeros(r)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    A, b = np.zeros((6 + 3 * m, n)), np.zeros(6 + 3 * m)
    finite = (
        _finite(M)
        and _finite(bias)
        and _finite(J)
        and _finite(q)
        and _finite(dq)
        and _finite(tips)
        and _finite(tip_bias)
        and _finite(center)
        and _finite(rotation)
        and _finite(velocity)
        and _finite(omega)
        and _finite(normals)
        and _finite(squeeze)
        and _finite(acceleration_ref)
        and _finite(angular_acceleration_ref)
        and _finite(targets)
    )
    if with_terms:
        finite = finite and _terms_finite(terms)
    status = SolveStatus.OK.value if finite else SolveStatus.NOT_FINITE_INPUT.value
    unit = np.empty((m, 3))
    points = np.empty((m, 3))
    tip_radius = settings.tip_radius
    for i in range(m):
        length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        if not length >= 1e-9:
            status = SolveStatus.NOT_FINITE_INPUT.value
            length = 1.0
        for k in range(3):
            unit[i, k] = normals[i, k] / length
            points[i, k] = tips[i, k] + tip_radius * unit[i, k]
    if status != SolveStatus.OK:
        return status, P, qv, G, h, lb, ub, A, b
    grasp = np.empty((6, 3 * m))
    write_grasp_matrix(points, center, grasp)
    inertia = rotation @ cube.body_inertia @ rotation.T
    add_object_acceleration_objective(
        P,
        qv,
        offsets,
        settings.acceleration_weight,
        settings.angular_weight,
        acceleration_ref,
        angular_acceleration_ref,
    )
    add_squeeze_objective(P, qv, offsets, settings.squeeze_weight, grasp, unit, squeeze)
    add_regularization_objective(P, offsets, nv, settings.regularization, settings.table_weight)
    force_cone_rows(
        G,
        h,
        0,
        offsets,
        unit,
        settings.face_cos,
        settings.face_sin,
        cube.slope,
        settings.f_min,
        settings.f_max,
    )
    add_slack(
        0,
        settings.contact_slack_index,
        offsets[CONTACT_SLACK],
        m,
        settings.contact_slack_weight,
        P,
        G,
        lb,
        ub,
    )
    row = m * (n_faces + 2)
    dynamic_torque_rows(G, h, row, offsets, M, J, bias, settings.tau_max)
    row += 2 * nv
    if not joint_acceleration_rows(
        G,
        h,
        row,
        M,
        q,
        dq,
        settings.c_pos,
        settings.c_vel,
        settings.limit_table,
        settings.joint_group,
    ):
        return SolveStatus.NOT_POSITIVE_DEFINITE.value, P, qv, G, h, lb, ub, A, b
    add_slack(
        row,
        settings.joint_slack_index,
        offsets[JOINT_SLACK],
        nv,
        settings.joint_slack_weight,
        P,
        G,
        lb,
        ub,
    )
    table_bounds(lb, offsets)
    cube_dynamics_rows(A, b, 0, offsets, grasp, cube.mass, inertia, omega, settings.gravity)
    holding = np.empty((m, 3))
    grasp_holding(
        J,
        dq,
        tips,
        targets,
        center,
        velocity,
        omega,
        settings.grasp_stiffness,
        settings.grasp_damping,
        holding,
    )
    contact_kinematics_rows(A, b, 6, offsets, J, tips, center, omega, tip_bias, holding)
    if with_terms:
        add_terms(terms, n0, n0, r0, P, qv, G, h, lb, ub)
    return SolveStatus.OK.value, P, qv, G, h, lb, ub, A, b


@kernel
def _solve(settings, offsets, hand, cube, terms, with_terms, x, tau):
    """:func:`solve_wholehand_with_terms`, or :func:`solve_wholehand` when ``with_terms``
    is False (``terms`` is then not read)."""
    status, P, qv, G, h, lb, ub, A, b = _assemble(settings, offsets, hand, cube, terms, with_terms)
    M, bias, J = hand.M, hand.bias, hand.jacobian
    tau_max = settings.tau_max
    if status != SolveStatus.OK:
        return status, 0, 0.0, 0.0, 0.0, 0.0, 0.0
    P_y, q_y, G_y, h_y, lb_y, ub_y, x0, Z, residual, rank = eliminate(P, qv, G, h, lb, ub, A, b)
    if residual > CONSISTENCY * (1.0 + np.max(np.abs(x0))):
        return SolveStatus.INCONSISTENT.value, 0, residual, 0.0, 0.0, 0.0, 0.0
    k, rows = q_y.shape[0], h_y.shape[0]
    floats, ints = workspace_size(k, rows)
    work = np.empty(floats)
    iwork = np.empty(ints, dtype=np.int64)
    y = np.empty(k)
    solver, iterations, objective = solve_dense(
        P_y, q_y, G_y, h_y, lb_y, ub_y, y, work, iwork, settings.tol, settings.max_iter
    )
    if solver != SolveStatus.OK:
        return SolveStatus.SOLVER_FAILED.value, solver, residual, 0.0, 0.0, 0.0, 0.0
    plan = x0 + Z @ y
    nv = hand.q.shape[0]
    raw = np.empty(nv)
    write_joint_torque(M, bias, J, plan, offsets[FORCES], raw)
    if not (_finite(plan) and _finite(raw)):
        return SolveStatus.NOT_FINITE_PLAN.value, solver, residual, 0.0, 0.0, 0.0, 0.0
    x[:] = plan
    clipping = 0.0
    for a in range(nv):
        tau[a] = clip(raw[a], -tau_max[a], tau_max[a])
        clipping = max(clipping, abs(tau[a] - raw[a]))
    contact_slack = 0.0
    for a in range(offsets[CONTACT_SLACK], offsets[JOINT_SLACK]):
        contact_slack = max(contact_slack, plan[a])
    joint_slack = 0.0
    for a in range(offsets[JOINT_SLACK], offsets[SIZE]):
        joint_slack = max(joint_slack, plan[a])
    terms_slack = 0.0
    for a in range(offsets[SIZE], plan.shape[0]):
        terms_slack = max(terms_slack, plan[a])
    return SolveStatus.OK.value, solver, residual, clipping, contact_slack, joint_slack, terms_slack


@kernel
def solve_wholehand(settings, offsets, hand, cube, x, tau):
    """:func:`assemble_wholehand`, reduced and solved: the plan into x (n,) and its joint
    torque M ddq + bias + J^T f, clipped to +-tau_max, into tau (nv,).

    Args:
        settings, offsets, hand, cube: as :func:`assemble_wholehand` takes them (the
            settings' ``tol`` and ``max_iter`` are
            :func:`~handqp.solvers.goldfarb_idnani.solve_dense`'s).
        x: (n,), the plan is written into it.
        tau: (nv,), the clipped torque [N m] is written into it.

    Returns:
        (status, solver status, equality residual, clipping, contact slack, joint
        slack, terms' slack): status a :class:`~handqp.solvers.status.SolveStatus`, OK,
        NOT_FINITE_INPUT, NOT_POSITIVE_DEFINITE, INCONSISTENT, SOLVER_FAILED (then the
        solver's status says why) or NOT_FINITE_PLAN; x and tau are written only with
        OK; clipping: the largest |clipped - unclipped| torque [N m]; the slacks: the
        largest s_c [N] and s_q [N m], and the largest slack of
        :func:`solve_wholehand_with_terms`' terms (0 here).
    """
    return _solve(
        settings, offsets, HandInputs(*hand), CubeInputs(*cube), _no_terms(), False, x, tau
    )


@kernel
def solve_wholehand_with_terms(settings, offsets, hand, cube, terms, x, tau):
    """:func:`solve_wholehand` of :func:`assemble_wholehand_with_terms`: a user's tasks
    and constraints (``terms``, a :class:`~handqp.solvers.qp_step.QPTerms` on x, as a
    plain tuple) composed with the built-in ones in one compiled call. ``x`` has n + s
    entries (s: the terms' slack variables, after x's n); returns as
    :func:`solve_wholehand`, the terms' slack [row units] last."""
    return _solve(
        settings, offsets, HandInputs(*hand), CubeInputs(*cube), QPTerms(*terms), True, x, tau
    )
