r"""The default QP of a hand with disjoint fingers, assembled and solved in one call.

:func:`assemble` writes the default QP of :class:`~handqp.control.qp_inner_map.QPInnerMap`
by composing the kernels of its tasks and constraints, the same functions their
classes call:

* :func:`~handqp.tasks.fingertip_task.add_fingertip_objective` per finger, then
  :func:`~handqp.tasks.damping_task.add_damping_objective` and
  :func:`~handqp.tasks.posture_task.add_posture_objective`;
* :func:`~handqp.constraints.joint_limit.add_joint_limit_rows` (rows 0 .. 2 nv) with
  one slack per finger;
* per finger in contact, :func:`~handqp.tasks.contact_map.contact_block` (its rows of
  the contact map D) and :func:`~handqp.constraints.friction_cone.add_friction_rows`
  (n_faces + 2 rows), one slack per contact;
* :func:`~handqp.constraints.torque_limit.torque_bounds`;
* the slack blocks by :func:`~handqp.constraints.slack.add_slack`.

The variables are x = [u (nv); joint-limit slacks (m); friction slacks (k)], the rows
2 nv joint-limit rows, then n_faces + 2 per contact, as :func:`~handqp.solvers.
build_qp.build_qp` orders the same tasks and constraints. :func:`solve_step` adds the
solve (:func:`~handqp.solvers.separable.solve_separable` when the inertia is block
diagonal by finger, else :func:`~handqp.solvers.goldfarb_idnani.solve_dense`) and the
clipped torque, so that a control step crosses from Python into compiled code once.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.friction_cone import add_friction_rows
from handqp.constraints.joint_limit import add_joint_limit_rows
from handqp.constraints.slack import add_slack
from handqp.constraints.torque_limit import torque_bounds
from handqp.linalg import block_diagonal
from handqp.solvers.goldfarb_idnani import solve_dense
from handqp.solvers.separable import separable_size, solve_separable
from handqp.tasks.contact_map import contact_block
from handqp.tasks.damping_task import add_damping_objective
from handqp.tasks.fingertip_task import add_fingertip_objective
from handqp.tasks.posture_task import add_posture_objective

__all__ = [
    "NOT_FINITE_INPUT",
    "NOT_POSITIVE_DEFINITE",
    "OK",
    "add_terms",
    "assemble",
    "clip_command",
    "contact_fingers",
    "qp_shape",
    "solve_step",
    "solve_step_with_terms",
    "solver_workspace_size",
]

OK = 0
"""The QP is written (and, for :func:`solve_step`, solved)."""
NOT_POSITIVE_DEFINITE = 1
"""M or a tip's J J^T is not numerically positive definite: no QP."""
NOT_FINITE_INPUT = 2
"""The forces or the external torque are not finite: no QP."""


@kernel
def contact_fingers(normals: np.ndarray) -> np.ndarray:
    """The fingers whose row of ``normals`` (m, 3) is a contact normal: finite and
    longer than 1e-9 (int64, in finger order)."""
    count = 0
    for i in range(normals.shape[0]):
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        length_sq = x * x + y * y + z * z
        if length_sq > 1e-18 and np.isfinite(length_sq):
            count += 1
    fingers = np.empty(count, dtype=np.int64)
    count = 0
    for i in range(normals.shape[0]):
        x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
        length_sq = x * x + y * y + z * z
        if length_sq > 1e-18 and np.isfinite(length_sq):
            fingers[count] = i
            count += 1
    return fingers


@kernel
def solver_workspace_size(n: int, r: int) -> tuple:
    """(floats, ints) of :func:`~handqp.solvers.goldfarb_idnani.solve_dense`'s
    workspace, the sizes :func:`~handqp.solvers.goldfarb_idnani.workspace` allocates."""
    return 3 * n * n + 5 * n + r, 3 * n + r


@kernel
def qp_shape(nv: int, m: int, k: int, n_faces: int) -> tuple:
    """(n, r): variables and rows of the default QP with k contacts."""
    return nv + m + k, 2 * nv + k * (n_faces + 2)


@kernel
def assemble(
    J, M, bias, q, dq, forces, normals, fingers, external_torque, posture_error,
    tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
    c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
    face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
    contact_damping, singular_threshold, singular_damping,
    P, qv, G, h, lb, ub,
) -> int:  # fmt: skip
    """Write the default QP (see the module) into P, qv, G, h, lb, ub; a status.

    Args:
        J, M, bias, q, dq: the :class:`~handqp.hand_state.HandState` (jacobian, M, h, q,
            dq); forces: commands F (m, 3); normals: contact normals (m, 3) (the rows
            of ``fingers`` are read); fingers: the fingers in contact (k,);
        external_torque: tau_ext of the joint-limit rows (nv,) [N m];
        posture_error: the posture task's e (nv,) [N m] (read when its weight is > 0);
        tip_weights (m,), joint_finger (nv,), joint_metric, tip_damping: the fingertip
            tasks; damping_weight, posture_weight: those tasks' weights;
        c_pos, c_vel, limit_table, joint_slack_weight: the joint limit
            (:attr:`~handqp.constraints.JointLimit.constants`, its slack weight);
        tau_max: torque limits (nv,) [N m];
        face_cos, face_sin, slope, f_min, f_max, friction_slack_weight: the friction
            cone; contact_damping, singular_threshold, singular_damping: the contact
            map's eps_0, sigma_0, eps_sing;
        P, qv, G, h, lb, ub: the QP of :func:`qp_shape` (n, r), overwritten.

    Returns:
        OK, or NOT_POSITIVE_DEFINITE (the arrays partly written).
    """
    nv = q.shape[0]
    m = forces.shape[0]
    k = fingers.shape[0]
    n_rows = face_cos.shape[0] + 2
    P[:, :] = 0.0
    qv[:] = 0.0
    G[:, :] = 0.0
    lb[:] = -np.inf
    ub[:] = np.inf
    for i in range(m):
        if tip_weights[i] > 0.0 and not add_fingertip_objective(
            J, forces, i, tip_weights[i], joint_metric, tip_damping, joint_finger, P, qv
        ):
            return NOT_POSITIVE_DEFINITE
    add_damping_objective(damping_weight, nv, P)
    if posture_weight > 0.0:
        add_posture_objective(posture_weight, posture_error, P, qv)
    if not add_joint_limit_rows(
        M, q, dq, external_torque, c_pos, c_vel, limit_table, joint_finger, G, h, 0
    ):
        return NOT_POSITIVE_DEFINITE
    slack_index = np.empty(2 * nv, dtype=np.int64)
    for a in range(nv):
        slack_index[a] = joint_finger[a]
        slack_index[nv + a] = joint_finger[a]
    add_slack(0, slack_index, nv, m, joint_slack_weight, P, G, lb, ub)
    D = np.empty((3, nv))
    contact_slack = np.zeros(n_rows, dtype=np.int64)
    for c in range(k):
        if not contact_block(
            J, 3 * fingers[c], contact_damping, singular_threshold, singular_damping, D, 0
        ):
            return NOT_POSITIVE_DEFINITE
        row = 2 * nv + c * n_rows
        add_friction_rows(
            normals, fingers[c], D, 0, face_cos, face_sin, slope, f_min, f_max, G, h, row
        )
        add_slack(row, contact_slack, nv + m + c, 1, friction_slack_weight, P, G, lb, ub)
    torque_bounds(bias, tau_max, lb, ub)
    return OK


@kernel
def clip_command(bias: np.ndarray, u: np.ndarray, tau_max: np.ndarray, tau: np.ndarray) -> float:
    """tau = clip(bias + u) to +-tau_max (the first nv entries of u), written into tau;
    returns the excess max(|bias + u| - tau_max) [N m], NaN when bias + u is not finite
    (tau is then meaningless)."""
    excess = -np.inf
    for j in range(bias.shape[0]):
        raw = bias[j] + u[j]
        if not np.isfinite(raw):
            return np.nan
        limit = tau_max[j]
        excess = max(excess, abs(raw) - limit)
        tau[j] = min(max(raw, -limit), limit)
    return excess


@kernel
def add_terms(
    H, c, G_x, h_x, slack_x, slack_weights, lb_x, ub_x, nv, n0, r0, P, qv, G, h, lb, ub
) -> None:  # fmt: skip
    """Add terms computed outside (the tasks and constraints of a user, by their class
    methods) to a QP whose first n0 variables and r0 rows are written: the objective
    (H, c) on u, rows G_x u <= h_x (r_x, nv) at rows r0.., soft where ``slack_x`` >= 0
    (row j then uses the slack x[n0 + slack_x[j]], weight ``slack_weights[..]``, by
    :func:`~handqp.constraints.slack.add_slack`), and the bounds lb_x <= u <= ub_x."""
    for a in range(nv):
        qv[a] += c[a]
        for b in range(nv):
            P[a, b] += H[a, b]
        lb[a] = max(lb[a], lb_x[a])
        ub[a] = min(ub[a], ub_x[a])
    one = np.zeros(1, dtype=np.int64)
    for j in range(h_x.shape[0]):
        for b in range(nv):
            G[r0 + j, b] = G_x[j, b]
        h[r0 + j] = h_x[j]
        if slack_x[j] >= 0:
            add_slack(r0 + j, one, n0 + slack_x[j], 1, slack_weights[slack_x[j]], P, G, lb, ub)


@kernel
def _step(
    J, M, bias, q, dq, forces, normals, external_torque, posture_error,
    tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
    c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
    face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
    contact_damping, singular_threshold, singular_damping,
    H, c, G_x, h_x, slack_x, slack_weights, lb_x, ub_x, with_terms,
    tol, max_iter, x, tau,
) -> tuple:  # fmt: skip
    """:func:`solve_step_with_terms`, or :func:`solve_step` when ``with_terms`` is
    False (the term arrays are then not read)."""
    nv = q.shape[0]
    m = forces.shape[0]
    total = 0.0
    for i in range(m):
        total += forces[i, 0] + forces[i, 1] + forces[i, 2]
    for j in range(nv):
        total += external_torque[j] + posture_error[j]
    if not np.isfinite(total):
        return NOT_FINITE_INPUT, 0, 0, 0, np.nan, np.nan, np.nan, np.nan
    fingers = contact_fingers(normals)
    k = fingers.shape[0]
    n_faces = face_cos.shape[0]
    n, r = qp_shape(nv, m, k, n_faces)
    n0, r0 = n, r
    if with_terms:
        n += slack_weights.shape[0]
        r += h_x.shape[0]
    P = np.empty((n, n))
    qv = np.empty(n)
    G = np.empty((r, n))
    h = np.empty(r)
    lb = np.empty(n)
    ub = np.empty(n)
    status = assemble(
        J, M, bias, q, dq, forces, normals, fingers, external_torque, posture_error,
        tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
        c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
        face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
        contact_damping, singular_threshold, singular_damping,
        P, qv, G, h, lb, ub,
    )  # fmt: skip
    if status != OK:
        return status, k, 0, 0, np.nan, np.nan, np.nan, np.nan
    if with_terms:
        add_terms(
            H, c, G_x, h_x, slack_x, slack_weights, lb_x, ub_x, nv, n0, r0, P, qv, G, h, lb, ub
        )
    separable = block_diagonal(M, joint_finger)
    if with_terms:  # the terms keep it separable if they add objective blocks per finger only
        separable = separable and h_x.shape[0] == 0 and block_diagonal(H, joint_finger)
    if separable:  # one QP per finger
        n_work, n_iwork = separable_size(nv, n_faces + 2)
        solved, iterations, objective = solve_separable(
            P, qv, G, h, lb, ub, x[:n], joint_finger, fingers, m, n_faces + 2,
            np.empty(n_work), np.empty(n_iwork, dtype=np.int64), tol, max_iter,
        )  # fmt: skip
    else:  # M or the terms couple the fingers: one QP
        n_work, n_iwork = solver_workspace_size(n, r)
        solved, iterations, objective = solve_dense(
            P, qv, G, h, lb, ub, x[:n], np.empty(n_work), np.empty(n_iwork, dtype=np.int64),
            tol, max_iter,
        )  # fmt: skip
    joint_slack = 0.0
    for a in range(nv, nv + m):
        joint_slack = max(joint_slack, x[a])
    slack = joint_slack
    for a in range(nv + m, n):
        slack = max(slack, x[a])
    excess = clip_command(bias, x, tau_max, tau)
    return OK, k, solved, iterations, objective, slack, joint_slack, excess


@kernel
def solve_step(
    J, M, bias, q, dq, forces, normals, external_torque, posture_error,
    tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
    c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
    face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
    contact_damping, singular_threshold, singular_damping,
    tol, max_iter, x, tau,
) -> tuple:  # fmt: skip
    """One QP step: :func:`assemble` (with the fingers in contact found from
    ``normals``, (m, 3), or none when it has no rows), the solve and the clipped
    command, in one call.

    The arguments are :func:`assemble`'s (but ``fingers``), then:

    Args:
        tol: the solver's relative tolerance.
        max_iter: the solver's iteration limit.
        x: (nv + 2 m,), the solution is written into its first n entries.
        tau: (nv,), the torque clip(h + u) [N m] is written into it.

    Returns:
        (status, k, solver status, iterations, objective, largest slack, largest
        joint-limit slack, excess): status OK, NOT_POSITIVE_DEFINITE or
        NOT_FINITE_INPUT; k the contacts (n = nv + m + k); then as
        :func:`~handqp.solvers.goldfarb_idnani.solve_dense`; the slacks; the excess
        max(|h + u| - tau_max) [N m] (the figures after k are 0 and NaN unless OK).
    """
    none2 = np.empty((0, 0))
    none1 = np.empty(0)
    return _step(
        J, M, bias, q, dq, forces, normals, external_torque, posture_error,
        tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
        c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
        face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
        contact_damping, singular_threshold, singular_damping,
        none2, none1, none2, none1, np.empty(0, dtype=np.int64), none1, none1, none1, False,
        tol, max_iter, x, tau,
    )  # fmt: skip


@kernel
def solve_step_with_terms(
    J, M, bias, q, dq, forces, normals, external_torque, posture_error,
    tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
    c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
    face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
    contact_damping, singular_threshold, singular_damping,
    H, c, G_x, h_x, slack_x, slack_weights, lb_x, ub_x,
    tol, max_iter, x, tau,
) -> tuple:  # fmt: skip
    """:func:`solve_step` with terms added by :func:`add_terms` (H (nv, nv), c (nv,),
    G_x (r_x, nv), h_x, slack_x (r_x,) ints, slack_weights (s,), lb_x, ub_x (nv,)).
    ``x`` has nv + 2 m + s entries; the
    slacks of the terms follow the default QP's; returns as :func:`solve_step`. Solved
    finger by finger when the terms add no row and H is block diagonal by finger, else
    whole."""
    return _step(
        J, M, bias, q, dq, forces, normals, external_torque, posture_error,
        tip_weights, joint_finger, joint_metric, tip_damping, damping_weight, posture_weight,
        c_pos, c_vel, limit_table, joint_slack_weight, tau_max,
        face_cos, face_sin, slope, f_min, f_max, friction_slack_weight,
        contact_damping, singular_threshold, singular_damping,
        H, c, G_x, h_x, slack_x, slack_weights, lb_x, ub_x, True,
        tol, max_iter, x, tau,
    )  # fmt: skip
