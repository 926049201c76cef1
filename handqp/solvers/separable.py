r"""Solve the default QP finger by finger when it separates into one QP per finger.

On a hand whose fingers share no joint and whose inertia is block diagonal by finger
(a fixed base), every row and every block of the default QP (:mod:`handqp.solvers.
qp_step`) involves one finger's variables only: its joints' torques, its joint-limit
slack and its friction slack. Each finger's QP is then solved on its own by
:func:`~handqp.solvers.goldfarb_idnani.solve_dense`; on the TriFingerPro's grasp step
the three cost about half the whole solve. The QP is strictly convex, so the solution
is the whole QP's.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.solvers.goldfarb_idnani import solve_dense, workspace_size
from handqp.solvers.status import SolveStatus

__all__ = ["joints_of", "separable_size", "solve_separable"]


@kernel
def joints_of(group: np.ndarray, g: int, out: np.ndarray) -> int:
    """Write the joints of finger g (those with ``group`` == g) into out, in order;
    returns how many."""
    size = 0
    for a in range(group.shape[0]):
        if group[a] == g:
            out[size] = a
            size += 1
    return size


@kernel
def separable_size(nv: int, n_rows: int) -> tuple[int, int]:
    """(floats, ints) of :func:`solve_separable`'s workspace for nv joints and n_rows
    friction rows per contact (room for a finger with every joint): one finger's QP
    (ns = nv + 2 variables, rs = 2 nv + n_rows rows) and its column and row indices,
    then :func:`~handqp.solvers.goldfarb_idnani.workspace_size` (ns, rs)."""
    ns = nv + 2
    rs = 2 * nv + n_rows
    solver_floats, solver_ints = workspace_size(ns, rs)
    return ns * ns + 4 * ns + rs * ns + rs + solver_floats, ns + rs + solver_ints


@kernel
def solve_separable(
    P: np.ndarray,
    qvec: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    x: np.ndarray,
    joint_group: np.ndarray,
    fingers: np.ndarray,
    m: int,
    n_rows: int,
    work: np.ndarray,
    iwork: np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[int, int, float]:
    """Solve the default QP finger by finger (see the module), as
    :func:`~handqp.solvers.goldfarb_idnani.solve_dense` would solve it whole.

    Finger g's QP takes its columns and the rows that hold them (its joints' upper
    and lower joint-limit rows, its contact's friction rows), in their order in the
    whole QP.

    Args:
        P, qvec, G, h, lb, ub: the whole QP (the layout of
            :func:`~handqp.solvers.qp_step.assemble`: nv torques, m joint slacks, k
            friction slacks; 2 nv joint rows, then n_rows per contact); x: its
            solution, written;
        joint_group: the finger of each joint (nv,); fingers: the fingers in contact
            (k,); m: fingers; n_rows: friction rows per contact;
        work, iwork: :func:`separable_size` floats and ints; tol, max_iter: the solver's.

    Returns:
        (status, iterations, objective) as ``solve_dense``'s: the first finger's status
        that is not OK, else OK; iterations and objective summed over fingers.
    """
    nv = joint_group.shape[0]
    k = fingers.shape[0]
    ns_max = nv + 2
    rs_max = 2 * nv + n_rows
    cols = iwork[:ns_max]
    rows = iwork[ns_max : ns_max + rs_max]
    sub_iwork = iwork[ns_max + rs_max :]
    status = SolveStatus.OK.value
    iterations = 0
    objective = 0.0
    for g in range(m):
        ns = joints_of(joint_group, g, cols)
        if ns == 0:
            continue
        joints = ns
        contact = -1
        for c in range(k):
            if fingers[c] == g:
                contact = c
        cols[ns] = nv + g  # its joint-limit slack
        ns += 1
        if contact >= 0:
            cols[ns] = nv + m + contact  # its friction slack
            ns += 1
        rs = 0
        for half in range(2):
            for i in range(joints):
                rows[rs] = half * nv + cols[i]
                rs += 1
        if contact >= 0:
            for r in range(n_rows):
                rows[rs] = 2 * nv + contact * n_rows + r
                rs += 1
        o = 0
        sub_P = work[o : o + ns * ns].reshape((ns, ns))
        o += ns * ns
        sub_q = work[o : o + ns]
        sub_lb = work[o + ns : o + 2 * ns]
        sub_ub = work[o + 2 * ns : o + 3 * ns]
        sub_x = work[o + 3 * ns : o + 4 * ns]
        o += 4 * ns
        sub_G = work[o : o + rs * ns].reshape((rs, ns))
        o += rs * ns
        sub_h = work[o : o + rs]
        o += rs
        for i in range(ns):
            ci = cols[i]
            for j in range(ns):
                sub_P[i, j] = P[ci, cols[j]]
            sub_q[i] = qvec[ci]
            sub_lb[i] = lb[ci]
            sub_ub[i] = ub[ci]
        for r in range(rs):
            row = rows[r]
            for j in range(ns):
                sub_G[r, j] = G[row, cols[j]]
            sub_h[r] = h[row]
        solved, its, value = solve_dense(
            sub_P, sub_q, sub_G, sub_h, sub_lb, sub_ub, sub_x, work[o:], sub_iwork, tol, max_iter
        )
        iterations += its
        if solved != SolveStatus.OK:
            if status == SolveStatus.OK:
                status = solved
            objective = np.nan
            continue
        objective += value
        for i in range(ns):
            x[cols[i]] = sub_x[i]
    if status != SolveStatus.OK:
        objective = np.nan
    return status, iterations, objective
