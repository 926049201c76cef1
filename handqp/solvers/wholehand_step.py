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
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.contact_force_cone import force_cone_rows
from handqp.constraints.contact_kinematics import contact_kinematics_rows, grasp_holding
from handqp.constraints.cube_dynamics import cube_dynamics_rows
from handqp.constraints.dynamic_torque_limit import dynamic_torque_rows, write_joint_torque
from handqp.constraints.joint_acceleration_limit import joint_acceleration_rows
from handqp.constraints.slack import add_slack
from handqp.constraints.table_support import table_bounds
from handqp.solvers.equality_qp import eliminate
from handqp.solvers.goldfarb_idnani import solve_dense, workspace_size
from handqp.solvers.status import SolveStatus
from handqp.tasks.object_acceleration_task import add_object_acceleration_objective
from handqp.tasks.object_wrench_task import write_grasp_matrix
from handqp.tasks.regularization_task import add_regularization_objective
from handqp.tasks.squeeze_task import add_squeeze_objective
from handqp.wholehand_variables import CONTACT_SLACK, FORCES, JOINT_SLACK, SIZE

__all__ = [
    "INCONSISTENT", "NOT_FINITE_INPUT", "NOT_FINITE_PLAN", "NOT_POSITIVE_DEFINITE", "OK",
    "SOLVER_FAILED", "assemble_wholehand", "solve_wholehand",
]  # fmt: skip

# the statuses of this module's kernels, also read by their caller
OK = SolveStatus.OK.value
NOT_POSITIVE_DEFINITE = SolveStatus.NOT_POSITIVE_DEFINITE.value
NOT_FINITE_INPUT = SolveStatus.NOT_FINITE_INPUT.value
INCONSISTENT = SolveStatus.INCONSISTENT.value
SOLVER_FAILED = SolveStatus.SOLVER_FAILED.value
NOT_FINITE_PLAN = SolveStatus.NOT_FINITE_PLAN.value

CONSISTENCY = 1e-8
"""The equalities hold when their residual is at most this times 1 + max |x0|."""


@kernel
def _finite(a: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(a)))


@kernel
def assemble_wholehand(
    offsets, M, bias, J, q, dq, tips, tip_bias, tip_radius,
    center, rotation, velocity, omega, normals, squeeze, acceleration_ref,
    angular_acceleration_ref, targets, mass, body_inertia, gravity, stiffness, damping,
    acceleration_weight, angular_weight, squeeze_weight, regularization, table_weight,
    face_cos, face_sin, slope, f_min, f_max, contact_slack_index, contact_slack_weight,
    c_pos, c_vel, limit_table, joint_group, joint_slack_index, joint_slack_weight, tau_max,
):  # fmt: skip
    """The whole-hand QP of the module: (status, P, q, G, h, lb, ub, A, b).

    Args:
        offsets: :attr:`~handqp.wholehand_variables.WholeHandVariables.offsets`;
        M, bias, J, q, dq, tips: the hand state (M, h + D dq, the stacked tip Jacobian,
            q, dq, the tip centres (m, 3)); tip_bias: dJ_i dq (m, 3); tip_radius [m];
        center, rotation, velocity, omega: the cube's estimated centre, orientation
            (3, 3), velocity and angular velocity; normals: the inward face normals (m,
            3), any non-zero length; squeeze (m,) [N]; acceleration_ref,
            angular_acceleration_ref; targets: the tip targets p_i* (m, 3);
        mass, body_inertia (cube frame, 3 x 3), gravity, stiffness, damping: the cube
            and the grasp-holding term; the five weights of the tasks;
        face_cos .. contact_slack_weight: the friction pyramid (the contact slack
            index: :meth:`~handqp.constraints.ContactForceCone.slack_index`);
        c_pos .. joint_slack_weight: the joint-acceleration rows; tau_max (nv,).

    Returns:
        status (OK, NOT_FINITE_INPUT or NOT_POSITIVE_DEFINITE) and the arrays.
    """
    nv = q.shape[0]
    m = tips.shape[0]
    n = offsets[SIZE]
    n_faces = face_cos.shape[0]
    r = m * (n_faces + 2) + 4 * nv
    P, qv = np.zeros((n, n)), np.zeros(n)
    G, h = np.zeros((r, n)), np.zeros(r)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    A, b = np.zeros((6 + 3 * m, n)), np.zeros(6 + 3 * m)
    finite = (
        _finite(M) and _finite(bias) and _finite(J) and _finite(q) and _finite(dq)
        and _finite(tips) and _finite(tip_bias) and _finite(center) and _finite(rotation)
        and _finite(velocity) and _finite(omega) and _finite(normals) and _finite(squeeze)
        and _finite(acceleration_ref) and _finite(angular_acceleration_ref)
        and _finite(targets)
    )  # fmt: skip
    status = OK if finite else NOT_FINITE_INPUT
    unit = np.empty((m, 3))
    points = np.empty((m, 3))
    for i in range(m):
        length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        if not length >= 1e-9:
            status = NOT_FINITE_INPUT
            length = 1.0
        for k in range(3):
            unit[i, k] = normals[i, k] / length
            points[i, k] = tips[i, k] + tip_radius * unit[i, k]
    if status != OK:
        return status, P, qv, G, h, lb, ub, A, b
    grasp = np.empty((6, 3 * m))
    write_grasp_matrix(points, center, grasp)
    inertia = rotation @ body_inertia @ rotation.T
    add_object_acceleration_objective(
        P, qv, offsets, acceleration_weight, angular_weight, acceleration_ref,
        angular_acceleration_ref,
    )  # fmt: skip
    add_squeeze_objective(P, qv, offsets, squeeze_weight, grasp, unit, squeeze)
    add_regularization_objective(P, offsets, nv, regularization, table_weight)
    force_cone_rows(G, h, 0, offsets, unit, face_cos, face_sin, slope, f_min, f_max)
    add_slack(0, contact_slack_index, offsets[CONTACT_SLACK], m, contact_slack_weight,
              P, G, lb, ub)  # fmt: skip
    row = m * (n_faces + 2)
    dynamic_torque_rows(G, h, row, offsets, M, J, bias, tau_max)
    row += 2 * nv
    if not joint_acceleration_rows(G, h, row, M, q, dq, c_pos, c_vel, limit_table, joint_group):
        return NOT_POSITIVE_DEFINITE, P, qv, G, h, lb, ub, A, b
    add_slack(row, joint_slack_index, offsets[JOINT_SLACK], nv, joint_slack_weight,
              P, G, lb, ub)  # fmt: skip
    table_bounds(lb, offsets)
    cube_dynamics_rows(A, b, 0, offsets, grasp, mass, inertia, omega, gravity)
    holding = np.empty((m, 3))
    grasp_holding(J, dq, tips, targets, center, velocity, omega, stiffness, damping, holding)
    contact_kinematics_rows(A, b, 6, offsets, J, tips, center, omega, tip_bias, holding)
    return OK, P, qv, G, h, lb, ub, A, b


@kernel
def solve_wholehand(arguments, tol, max_iter, x, tau):
    """:func:`assemble_wholehand`, reduced and solved: the plan into x (n,) and its joint
    torque M ddq + bias + J^T f, clipped to +-tau_max, into tau (nv,).

    ``arguments``: the tuple of :func:`assemble_wholehand`'s arguments; ``tol``,
    ``max_iter``: :func:`~handqp.solvers.goldfarb_idnani.solve_dense`'s.

    Returns:
        (status, solver status, equality residual, clipping, contact slack, joint
        slack): status OK, NOT_FINITE_INPUT, NOT_POSITIVE_DEFINITE, INCONSISTENT,
        SOLVER_FAILED (then the solver's status says why) or NOT_FINITE_PLAN; x and tau
        are written only with OK; clipping: the largest |clipped - unclipped| torque [N
        m]; the slacks: the largest s_c [N] and s_q [N m].
    """
    status, P, qv, G, h, lb, ub, A, b = assemble_wholehand(*arguments)
    offsets, M, bias, J, q = arguments[0], arguments[1], arguments[2], arguments[3], arguments[4]
    tau_max = arguments[-1]
    if status != OK:
        return status, 0, 0.0, 0.0, 0.0, 0.0
    P_y, q_y, G_y, h_y, lb_y, ub_y, x0, Z, residual, rank = eliminate(P, qv, G, h, lb, ub, A, b)
    if residual > CONSISTENCY * (1.0 + np.max(np.abs(x0))):
        return INCONSISTENT, 0, residual, 0.0, 0.0, 0.0
    k, rows = q_y.shape[0], h_y.shape[0]
    floats, ints = workspace_size(k, rows)
    work = np.empty(floats)
    iwork = np.empty(ints, dtype=np.int64)
    y = np.empty(k)
    solver, iterations, objective = solve_dense(
        P_y, q_y, G_y, h_y, lb_y, ub_y, y, work, iwork, tol, max_iter
    )
    if solver != OK:
        return SOLVER_FAILED, solver, residual, 0.0, 0.0, 0.0
    plan = x0 + Z @ y
    nv = q.shape[0]
    raw = np.empty(nv)
    write_joint_torque(M, bias, J, plan, offsets[FORCES], raw)
    if not (_finite(plan) and _finite(raw)):
        return NOT_FINITE_PLAN, solver, residual, 0.0, 0.0, 0.0
    x[:] = plan
    clipping = 0.0
    for a in range(nv):
        tau[a] = min(max(raw[a], -tau_max[a]), tau_max[a])
        clipping = max(clipping, abs(tau[a] - raw[a]))
    contact_slack = 0.0
    for a in range(offsets[CONTACT_SLACK], offsets[JOINT_SLACK]):
        contact_slack = max(contact_slack, plan[a])
    joint_slack = 0.0
    for a in range(offsets[JOINT_SLACK], offsets[SIZE]):
        joint_slack = max(joint_slack, plan[a])
    return OK, solver, residual, clipping, contact_slack, joint_slack
