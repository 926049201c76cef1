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

The kernels read the tasks' and constraints' settings by name from one
:class:`~handqp.solvers.default_qp.CompiledSettings`, the step's arrays from a
:class:`StepInputs` and the terms of other tasks and constraints from a
:class:`QPTerms`; they report a :class:`~handqp.solvers.status.SolveStatus`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.friction_cone import add_friction_rows
from handqp.constraints.joint_limit import add_joint_limit_rows
from handqp.constraints.slack import add_slack
from handqp.constraints.torque_limit import torque_bounds
from handqp.linalg import block_diagonal, clip
from handqp.solvers.goldfarb_idnani import solve_dense, workspace_size
from handqp.solvers.separable import separable_size, solve_separable
from handqp.solvers.status import SolveStatus
from handqp.tasks.contact_map import contact_block
from handqp.tasks.damping_task import add_damping_objective
from handqp.tasks.fingertip_task import add_fingertip_objective
from handqp.tasks.posture_task import add_posture_objective

__all__ = [
    "QPTerms",
    "StepInputs",
    "add_terms",
    "assemble",
    "clip_command",
    "contact_fingers",
    "qp_shape",
    "solve_step",
    "solve_step_with_terms",
]


class StepInputs(NamedTuple):
    """The per-step arrays of the default QP: the hand state's and the command's.

    Attributes:
        jacobian: the stacked tip Jacobians J, (3 m, nv).
        M: the joint-space inertia, (nv, nv).
        bias: the nonlinear effects h, (nv,) [N m].
        q, dq: joint positions [rad] and velocities [rad/s], (nv,).
        forces: the Cartesian commands F, (m, 3) [N].
        normals: contact normals (m, 3): a finger is in contact when its row is finite
            and non-zero (:func:`contact_fingers`); (0, 3) for no contact.
        external_torque: tau_ext of the joint-limit rows, (nv,) [N m].
        posture_error: the posture task's e, (nv,) [N m] (read when its weight is > 0).
    """

    jacobian: np.ndarray
    M: np.ndarray
    bias: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    forces: np.ndarray
    normals: np.ndarray
    external_torque: np.ndarray
    posture_error: np.ndarray


class QPTerms(NamedTuple):
    """Terms computed outside the default set (a user's tasks and constraints, by their
    class methods), on the QP's leading variables u (nv,): the objective (H, c), rows
    G u <= h, soft where ``slack_index`` >= 0, and bounds lb <= u <= ub. In the default
    QP u is the torque offset; in the whole-hand QP
    (:func:`~handqp.solvers.wholehand_step.solve_wholehand_with_terms`) it is the whole
    x (nv there reads n).

    Attributes:
        H: (nv, nv); c: (nv,).
        G: (r, nv); h: (r,).
        slack_index: (r,) int64: row j uses the slack variable ``slack_index[j]`` of
            these terms (-1: a hard row).
        slack_weights: (s,), the weight of each slack variable.
        lb, ub: (nv,) bounds on u (+-inf: none), in u's units.
    """

    H: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    slack_index: np.ndarray
    slack_weights: np.ndarray
    lb: np.ndarray
    ub: np.ndarray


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
def qp_shape(nv: int, m: int, k: int, n_faces: int) -> tuple:
    """(n, r): variables and rows of the default QP with k contacts."""
    return nv + m + k, 2 * nv + k * (n_faces + 2)


@kernel
def assemble(settings, inputs, fingers, P, qv, G, h, lb, ub) -> int:
    """Write the default QP (see the module) into P, qv, G, h, lb, ub; a status.

    Args:
        settings: the :class:`~handqp.solvers.default_qp.CompiledSettings` of the
            tasks and constraints.
        inputs: the step's :class:`StepInputs`, or its fields as a plain tuple (from
            Python numba types a plain tuple faster than a named one); the rows of
            ``normals`` listed in ``fingers`` are read.
        fingers: the fingers in contact, (k,) int64.
        P, qv, G, h, lb, ub: the QP of :func:`qp_shape` (n, r) (or larger), overwritten.

    Returns:
        a :class:`~handqp.solvers.status.SolveStatus`: OK, or NOT_POSITIVE_DEFINITE (M or
        a tip's J J^T; the arrays partly written).
    """
    inputs = StepInputs(*inputs)
    J, M, q = inputs.jacobian, inputs.M, inputs.q
    forces, normals = inputs.forces, inputs.normals
    nv = q.shape[0]
    m = forces.shape[0]
    k = fingers.shape[0]
    n_rows = settings.face_cos.shape[0] + 2
    joint_finger = settings.joint_finger
    P[:, :] = 0.0
    qv[:] = 0.0
    G[:, :] = 0.0
    lb[:] = -np.inf
    ub[:] = np.inf
    for i in range(m):
        weight = settings.tip_weights[i]
        if weight > 0.0 and not add_fingertip_objective(
            J,
            forces,
            i,
            weight,
            settings.joint_metric,
            settings.tip_damping,
            joint_finger,
            P,
            qv,
        ):
            return SolveStatus.NOT_POSITIVE_DEFINITE.value
    add_damping_objective(settings.damping_weight, nv, P)
    if settings.posture_weight > 0.0:
        add_posture_objective(settings.posture_weight, inputs.posture_error, P, qv)
    if not add_joint_limit_rows(
        M,
        q,
        inputs.dq,
        inputs.external_torque,
        settings.c_pos,
        settings.c_vel,
        settings.limit_table,
        joint_finger,
        G,
        h,
        0,
    ):
        return SolveStatus.NOT_POSITIVE_DEFINITE.value
    slack_index = np.empty(2 * nv, dtype=np.int64)
    for a in range(nv):
        slack_index[a] = joint_finger[a]
        slack_index[nv + a] = joint_finger[a]
    add_slack(0, slack_index, nv, m, settings.joint_slack_weight, P, G, lb, ub)
    D = np.empty((3, nv))
    contact_slack = np.zeros(n_rows, dtype=np.int64)
    for c in range(k):
        if not contact_block(
            J,
            3 * fingers[c],
            settings.contact_damping,
            settings.singular_threshold,
            settings.singular_damping,
            D,
            0,
        ):
            return SolveStatus.NOT_POSITIVE_DEFINITE.value
        row = 2 * nv + c * n_rows
        add_friction_rows(
            normals,
            fingers[c],
            D,
            0,
            settings.face_cos,
            settings.face_sin,
            settings.slope,
            settings.f_min,
            settings.f_max,
            G,
            h,
            row,
        )
        weight = settings.friction_slack_weight
        add_slack(row, contact_slack, nv + m + c, 1, weight, P, G, lb, ub)
    torque_bounds(inputs.bias, settings.tau_max, lb, ub)
    return SolveStatus.OK.value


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
        tau[j] = clip(raw, -limit, limit)
    return excess


@kernel
def add_terms(terms, nv, n0, r0, P, qv, G, h, lb, ub) -> None:
    """Add :class:`QPTerms` (or its fields as a plain tuple) to a QP whose first n0
    variables and r0 rows are written: the objective on u, the rows at rows r0.. (a soft
    row j uses the slack x[n0 + terms.slack_index[j]], by
    :func:`~handqp.constraints.slack.add_slack`), and the bounds on u."""
    terms = QPTerms(*terms)
    H, c, G_x, h_x = terms.H, terms.c, terms.G, terms.h
    slack_x, slack_weights = terms.slack_index, terms.slack_weights
    for a in range(nv):
        qv[a] += c[a]
        for b in range(nv):
            P[a, b] += H[a, b]
        lb[a] = max(lb[a], terms.lb[a])
        ub[a] = min(ub[a], terms.ub[a])
    one = np.zeros(1, dtype=np.int64)
    for j in range(h_x.shape[0]):
        for b in range(nv):
            G[r0 + j, b] = G_x[j, b]
        h[r0 + j] = h_x[j]
        if slack_x[j] >= 0:
            weight = slack_weights[slack_x[j]]
            add_slack(r0 + j, one, n0 + slack_x[j], 1, weight, P, G, lb, ub)


@kernel
def _step(settings, inputs, terms, with_terms, x, tau) -> tuple:
    """:func:`solve_step_with_terms`, or :func:`solve_step` when ``with_terms`` is
    False (``terms`` is then not read)."""
    forces, external_torque, posture_error = (
        inputs.forces,
        inputs.external_torque,
        inputs.posture_error,
    )
    M, joint_finger = inputs.M, settings.joint_finger
    nv = inputs.q.shape[0]
    m = forces.shape[0]
    total = 0.0
    for i in range(m):
        total += forces[i, 0] + forces[i, 1] + forces[i, 2]
    for j in range(nv):
        total += external_torque[j] + posture_error[j]
    if not np.isfinite(total):
        return SolveStatus.NOT_FINITE_INPUT.value, 0, 0, 0, np.nan, np.nan, np.nan, np.nan
    fingers = contact_fingers(inputs.normals)
    k = fingers.shape[0]
    n_faces = settings.face_cos.shape[0]
    n, r = qp_shape(nv, m, k, n_faces)
    n0, r0 = n, r
    if with_terms:
        n += terms.slack_weights.shape[0]
        r += terms.h.shape[0]
    P = np.empty((n, n))
    qv = np.empty(n)
    G = np.empty((r, n))
    h = np.empty(r)
    lb = np.empty(n)
    ub = np.empty(n)
    status = assemble(settings, inputs, fingers, P, qv, G, h, lb, ub)
    if status != SolveStatus.OK:
        return status, k, 0, 0, np.nan, np.nan, np.nan, np.nan
    if with_terms:
        add_terms(terms, nv, n0, r0, P, qv, G, h, lb, ub)
    separable = block_diagonal(M, joint_finger)
    if with_terms:  # the terms keep it separable if they add objective blocks per finger only
        separable = separable and terms.h.shape[0] == 0 and block_diagonal(terms.H, joint_finger)
    tol, max_iter = settings.tol, settings.max_iter
    if separable:  # one QP per finger
        n_work, n_iwork = separable_size(nv, n_faces + 2)
        work, iwork = np.empty(n_work), np.empty(n_iwork, dtype=np.int64)
        solved, iterations, objective = solve_separable(
            P,
            qv,
            G,
            h,
            lb,
            ub,
            x[:n],
            joint_finger,
            fingers,
            m,
            n_faces + 2,
            work,
            iwork,
            tol,
            max_iter,
        )
    else:  # M or the terms couple the fingers: one QP
        n_work, n_iwork = workspace_size(n, r)
        work, iwork = np.empty(n_work), np.empty(n_iwork, dtype=np.int64)
        solved, iterations, objective = solve_dense(
            P, qv, G, h, lb, ub, x[:n], work, iwork, tol, max_iter
        )
    joint_slack = 0.0
    for a in range(nv, nv + m):
        joint_slack = max(joint_slack, x[a])
    slack = joint_slack
    for a in range(nv + m, n):
        slack = max(slack, x[a])
    excess = clip_command(inputs.bias, x, settings.tau_max, tau)
    return SolveStatus.OK.value, k, solved, iterations, objective, slack, joint_slack, excess


@kernel
def solve_step(settings, inputs, x, tau) -> tuple:
    """One QP step: :func:`assemble` (with the fingers in contact found from
    ``normals``), the solve and the clipped command, in one call.

    Args:
        settings: the :class:`~handqp.solvers.default_qp.CompiledSettings` (the tasks'
            and constraints' settings, the solver's ``tol`` and ``max_iter``).
        inputs: the step's arrays, a :class:`StepInputs` or its fields as a plain
            tuple, ``tuple(inputs)``.
        x: (nv + 2 m,), the solution is written into its first n entries.
        tau: (nv,), the torque clip(h + u) [N m] is written into it.

    From Python the inputs cross best as a plain tuple and the outputs are passed in:
    numba types a named tuple argument in Python (1 to 3 us a call) where it types a
    plain tuple of arrays in C, and returning two arrays costs about 0.5 us more than
    filling them.

    Returns:
        (status, k, solver status, iterations, objective, largest slack, largest
        joint-limit slack, excess): status a :class:`~handqp.solvers.status.SolveStatus`,
        OK, NOT_POSITIVE_DEFINITE or NOT_FINITE_INPUT; k the contacts (n = nv + m + k);
        then as :func:`~handqp.solvers.goldfarb_idnani.solve_dense`; the slacks; the
        excess max(|h + u| - tau_max) [N m] (the figures after k are 0 and NaN unless OK).
    """
    inputs = StepInputs(*inputs)
    nv = inputs.q.shape[0]
    no_rows, no_vector = np.empty((0, nv)), np.empty(0)
    none = QPTerms(
        H=np.empty((0, 0)),
        c=no_vector,
        G=no_rows,
        h=no_vector,
        slack_index=np.empty(0, dtype=np.int64),
        slack_weights=no_vector,
        lb=no_vector,
        ub=no_vector,
    )
    return _step(settings, inputs, none, False, x, tau)


@kernel
def solve_step_with_terms(settings, inputs, terms, x, tau) -> tuple:
    """:func:`solve_step` with :class:`QPTerms` added by :func:`add_terms`: ``terms`` is
    a :class:`QPTerms` as a plain tuple, ``tuple(terms)`` (numba types a named tuple
    argument in Python, 2 to 3 us a call, a plain one in C). ``x`` has nv + 2 m + s
    entries (s: the terms' slack variables, after the default QP's); returns as
    :func:`solve_step`. Solved finger by finger when the terms add no row and H is block
    diagonal by finger, else whole."""
    return _step(settings, StepInputs(*inputs), QPTerms(*terms), True, x, tau)
