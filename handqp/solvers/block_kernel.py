r"""The compiled per-step assembly of :class:`~handqp.solvers.block_qp.BlockQP`.

One call writes the whole step's QP (objective, joint-limit rows, friction rows,
torque bounds) into BlockQP's preallocated arrays. At the size of a hand every numpy
call costs about as much as its arithmetic (0.5-1 us each, some 40 per step), so the
assembly is one function compiled by numba (``cache=True``: compiled once per
installation, then loaded). The math is that of the task and constraint classes, term
by term (see BlockQP and :func:`~handqp.solvers.build_qp.build_qp`, which the tests
compare it with to 1e-12):

* fingertip tasks, joint metric: :math:`P_{uu} = 2\,\mathrm{diag}(w_j + d)`,
  :math:`q_u = -2 (w \odot u^* + r)` with :math:`u^*_i = J_i^T (J_i J_i^T +
  \lambda I)^{-1} F_i` per finger; Cartesian metric: :math:`P_{uu} = 2 (\sum_i w_i
  J_i^T J_i + d I)`, :math:`q_u = -2 (\sum_i w_i J_i^T F_i + r)`; d is the damping
  and posture weight, r the posture term;
* joint limits: rows :math:`\pm S M^{-1}` with :math:`S = \mathrm{diag}(M_{jj})`,
  right-hand sides from :func:`~handqp.constraints.joint_limit.acceleration_bounds`
  less the acceleration :math:`M^{-1} \tau_{ext}` of the measured contact torque;
* friction rows :math:`C_c D_c u \le b` (C_c from
  :func:`~handqp.constraints.friction_cone.pyramid_rows`) with the contact map
  :math:`D_c = (J_c J_c^T + \epsilon_c I)^{-1} J_c` and ContactMap's variable damping
  :math:`\epsilon_c = \epsilon_0 + \max(0, 1 - \lambda_{min}(J_c J_c^T) / \sigma_0^2)
  \,\epsilon_{sing}`;
* torque bounds :math:`-\tau_{max} - h \le u \le \tau_{max} - h`.

Every finger's tip block of J is its 3 rows over all nv columns (exact zeros outside
its joints), so nothing here assumes where a finger's joints are.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.friction_cone import pyramid_rows
from handqp.constraints.joint_limit import acceleration_bounds
from handqp.linalg import cholesky as _cholesky
from handqp.linalg import cholesky_solve as _cholesky_solve
from handqp.linalg import smallest_eigenvalue_3x3
from handqp.solvers.goldfarb_idnani import OPTIMAL, solve_dense, workspace

__all__ = [
    "CONTACTS_CHANGED",
    "INVALID_SHAPE",
    "NOT_FINITE_INPUT",
    "NOT_POSITIVE_DEFINITE",
    "OK",
    "assemble",
    "clip_command",
    "contact_mask",
    "pack_parameters",
    "qp_size",
    "scratch_size",
    "separable_size",
    "solve_separable",
    "solve_step",
    "step_layout",
]

OK = 0
NOT_POSITIVE_DEFINITE = 1
NOT_FINITE_INPUT = 2
CONTACTS_CHANGED = 3
INVALID_SHAPE = 4


def pack_parameters(
    tip_weights: np.ndarray,
    joint_weights: np.ndarray,
    diagonal: float,
    damping: float,
    joint_metric: bool,
    limit_constants: np.ndarray,
    upper_pos: np.ndarray,
    lower_pos: np.ndarray,
    v_over_T: np.ndarray,
    brake_torque: np.ndarray,
    tau_max: np.ndarray,
    face_cos: np.ndarray,
    face_sin: np.ndarray,
    friction_slope: float,
    friction_rhs: np.ndarray,
    contact_options: np.ndarray,
) -> np.ndarray:
    """The constant parameters of :func:`assemble` as one float64 array, in this order.

    Args:
        tip_weights: w_i per finger (m,); joint_weights: w of each joint's finger (nv,);
        diagonal: damping task plus posture weight d; damping: lambda of the joint
        metric; joint_metric: the fingertip tasks' metric (stored as 1.0 or 0.0);
        limit_constants, upper_pos, lower_pos, v_over_T, brake_torque: JointLimit's
            constants (:attr:`JointLimit.constants`);
        tau_max: torque limits (nv,);
        face_cos, face_sin, friction_slope, friction_rhs: FrictionCone's face angles,
        slope and per-contact right-hand side (:meth:`FrictionCone.bounds`);
        contact_options: (eps_0, sigma_0, eps_sing) of the contact map.
    """
    return np.concatenate(
        [
            np.asarray(tip_weights, dtype=float),
            np.asarray(joint_weights, dtype=float),
            [float(diagonal), float(damping), 1.0 if joint_metric else 0.0],
            np.asarray(limit_constants, dtype=float).reshape(-1),
            np.asarray(upper_pos, dtype=float),
            np.asarray(lower_pos, dtype=float),
            np.asarray(v_over_T, dtype=float),
            np.asarray(brake_torque, dtype=float),
            np.asarray(tau_max, dtype=float),
            np.asarray(face_cos, dtype=float),
            np.asarray(face_sin, dtype=float),
            [float(friction_slope)],
            np.asarray(friction_rhs, dtype=float),
            np.asarray(contact_options, dtype=float),
        ]
    )


@kernel
def _tip_gram(J: np.ndarray, row: int, eps: float, out: np.ndarray) -> None:
    """out = J_r J_r^T + eps I for the 3 rows of J starting at ``row``."""
    nv = J.shape[1]
    for a in range(3):
        for b in range(a, 3):
            s = 0.0
            for j in range(nv):
                s += J[row + a, j] * J[row + b, j]
            out[a, b] = s
            out[b, a] = s
        out[a, a] += eps


@kernel
def _block_diagonal(M: np.ndarray, group: np.ndarray) -> bool:
    """Whether M is block diagonal by ``group`` (exact zeros between groups)."""
    for a in range(M.shape[0]):
        for b in range(a):
            if group[a] != group[b] and M[a, b] != 0.0:
                return False
    return True


@kernel
def _joints_of(group: np.ndarray, g: int, out: np.ndarray) -> int:
    """Write the joints of finger g (those with ``group`` == g) into out, in order;
    returns how many."""
    size = 0
    for a in range(group.shape[0]):
        if group[a] == g:
            out[size] = a
            size += 1
    return size


@kernel
def _inertia_inverse(
    M: np.ndarray, group: np.ndarray, out: np.ndarray, work: np.ndarray, joints: np.ndarray
) -> bool:
    """out = M^-1 by Cholesky, one block per finger when M is block diagonal by
    ``group`` (the finger of each joint; exact zeros between fingers, as for fingers
    on a fixed base), else the dense factor; False if M is not numerically SPD.

    ``work`` (>= 3 nv^2 floats) and ``joints`` (nv ints) are scratch. The blocks'
    factors have the values of the dense factor (which only adds exact zeros to them)
    at a ninth of its cost on three fingers.
    """
    nv = M.shape[0]
    out[:, :] = 0.0
    n_groups = 0
    for a in range(nv):
        n_groups = max(n_groups, group[a] + 1)
    if not _block_diagonal(M, group):
        L = work[: nv * nv].reshape((nv, nv))
        if not _cholesky(M, L):
            return False
        for a in range(nv):
            out[a, a] = 1.0
        _cholesky_solve(L, out)
        return True
    for g in range(n_groups):
        size = _joints_of(group, g, joints)
        if size == 0:
            continue
        sq = size * size
        sub = work[:sq].reshape((size, size))
        for i in range(size):
            for j in range(size):
                sub[i, j] = M[joints[i], joints[j]]
        L = work[sq : 2 * sq].reshape((size, size))
        if not _cholesky(sub, L):
            return False
        X = work[2 * sq : 3 * sq].reshape((size, size))
        X[:, :] = 0.0
        for i in range(size):
            X[i, i] = 1.0
        _cholesky_solve(L, X)
        for i in range(size):
            for j in range(size):
                out[joints[i], joints[j]] = X[i, j]
    return True


@kernel
def separable_size(nv: int, n_rows: int) -> tuple[int, int]:
    """(floats, ints) of :func:`solve_separable`'s workspace for nv joints and n_rows
    friction rows per contact (room for a finger with every joint)."""
    ns = nv + 2
    rs = 2 * nv + n_rows
    return ns * ns + 4 * ns + rs * ns + rs + 3 * ns * ns + 5 * ns + rs, ns + rs + 3 * ns + rs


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
    """Solve the step's QP finger by finger, as :func:`~handqp.solvers.goldfarb_idnani.
    solve_dense` would solve it whole, when it is separable: M block diagonal by the
    fingers' joints, so that every row and every block of P involves one finger's
    variables only (its joints' torques, its joint-limit slack, its friction slack).

    Finger g's QP takes those columns and the rows that hold them (its joints' upper
    and lower joint-limit rows, its contact's friction rows), in their order in the
    whole QP; on the TriFingerPro's grasp step each is the dense solver on a third of
    the rows and of the columns, and the three cost about half the whole solve. The
    solution is the whole QP's (strictly convex: one optimum), and the iterates are the
    same numbers: in the whole solve the other fingers' entries only add exact zeros,
    and its Givens rotations against a zero entry are exact swaps (x equal bit for bit
    on the 4000 states of benchmarks/step_timing.py and in the tests).

    Args:
        P, qvec, G, h, lb, ub: the whole QP (:func:`solve_step`'s layout: nv torques,
            m joint slacks, k friction slacks; 2 nv joint rows, then n_rows per
            contact); x: its solution, written;
        joint_group: the finger of each joint (nv,); fingers: the fingers in contact
            (k,); m: fingers; n_rows: friction rows per contact;
        work, iwork: :func:`separable_size` floats and ints; tol, max_iter: the solver's.

    Returns:
        (status, iterations, objective) as ``solve_dense``'s: the first finger's status
        that is not OPTIMAL, else OPTIMAL; iterations and objective summed over fingers.
    """
    nv = joint_group.shape[0]
    k = fingers.shape[0]
    ns_max = nv + 2
    rs_max = 2 * nv + n_rows
    cols = iwork[:ns_max]
    rows = iwork[ns_max : ns_max + rs_max]
    sub_iwork = iwork[ns_max + rs_max :]
    status = OPTIMAL
    iterations = 0
    objective = 0.0
    for g in range(m):
        ns = _joints_of(joint_group, g, cols)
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
        if solved != OPTIMAL:
            if status == OPTIMAL:
                status = solved
            objective = np.nan
            continue
        objective += value
        for i in range(ns):
            x[cols[i]] = sub_x[i]
    if status != OPTIMAL:
        objective = np.nan
    return status, iterations, objective


@kernel
def scratch_size(nv: int, k: int, n_faces: int) -> int:
    """Entries of :func:`assemble`'s float scratch for nv joints and k contacts."""
    return 30 + 4 * nv * nv + 6 * nv + 3 * k * (n_faces + 2)


@kernel
def assemble(
    J: np.ndarray,
    M: np.ndarray,
    bias: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    forces: np.ndarray,
    extra_rhs: np.ndarray,
    external_torque: np.ndarray,
    contact_fingers: np.ndarray,
    contact_normals: np.ndarray,
    joint_group: np.ndarray,
    params: np.ndarray,
    n_faces: int,
    P: np.ndarray,
    qvec: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    scratch: np.ndarray,
    joints: np.ndarray,
) -> int:
    """Write the step's QP into P, qvec, G, h, lb, ub (their u parts); a status code.

    Args:
        J: stacked tip Jacobians (3 m, nv); M: joint-space inertia (nv, nv), SPD;
        bias: h = nle (nv,); q, dq: joint positions and velocities (nv,);
        forces: tip forces F (m, 3); extra_rhs: the posture term r (nv,);
        external_torque: measured joint torque of the contacts tau_ext (nv,) [N m];
        contact_fingers: fingers in contact (k,), contact_normals: their normals (k, 3);
        joint_group: the finger of each joint (nv,) (M^-1 per finger where M allows);
        params: the step's constant parameters, packed by :func:`pack_parameters`
            (one array: each numba argument costs about 50 ns to pass);
        n_faces: faces of the friction pyramid;
        scratch: :func:`scratch_size` floats, joints: nv ints, both workspace.

    Returns:
        OK, NOT_POSITIVE_DEFINITE when M or a 3 x 3 solve is not numerically SPD
        (then the arrays are partly written and must not be used), or INVALID_SHAPE
        when the workspace is too small (nothing written).
    """
    nv = J.shape[1]
    m = J.shape[0] // 3
    # unpack params (views), in pack_parameters' order
    tip_weights = params[:m]
    o = m
    joint_weights = params[o : o + nv]
    o += nv
    diagonal = params[o]
    damping = params[o + 1]
    joint_metric = params[o + 2] != 0.0
    limit_constants = params[o + 3 : o + 5]
    o += 5
    upper_pos = params[o : o + nv]
    lower_pos = params[o + nv : o + 2 * nv]
    v_over_T = params[o + 2 * nv : o + 3 * nv]
    brake_torque = params[o + 3 * nv : o + 4 * nv]
    tau_max = params[o + 4 * nv : o + 5 * nv]
    o += 5 * nv
    face_cos = params[o : o + n_faces]
    face_sin = params[o + n_faces : o + 2 * n_faces]
    o += 2 * n_faces
    friction_slope = params[o]
    friction_rhs = params[o + 1 : o + n_faces + 3]
    contact_options = params[o + n_faces + 3 : o + n_faces + 6]
    k = contact_fingers.shape[0]
    n_rows = n_faces + 2
    if scratch.shape[0] < scratch_size(nv, k, n_faces) or joints.shape[0] < nv:
        return INVALID_SHAPE
    # workspace (scratch_size's layout)
    gram = scratch[:9].reshape((3, 3))
    factor = scratch[9:18].reshape((3, 3))
    rhs3 = scratch[18:21].reshape((3, 1))
    inverse = scratch[21:30].reshape((3, 3))
    o = 30
    m_inv = scratch[o : o + nv * nv].reshape((nv, nv))
    o += nv * nv
    mobility = scratch[o : o + nv]
    lower = scratch[o + nv : o + 2 * nv]
    upper = scratch[o + 2 * nv : o + 3 * nv]
    D = scratch[o + 3 * nv : o + 6 * nv].reshape((3, nv))
    o += 6 * nv
    friction_rows = scratch[o : o + 3 * k * n_rows].reshape((k, n_rows, 3))
    o += 3 * k * n_rows
    inertia_work = scratch[o : o + 3 * nv * nv]
    # objective
    for a in range(nv):
        for b in range(nv):
            P[a, b] = 0.0
        qvec[a] = -2.0 * extra_rhs[a]
    if joint_metric:
        for a in range(nv):
            P[a, a] = 2.0 * (joint_weights[a] + diagonal)
        for i in range(m):
            row = 3 * i
            _tip_gram(J, row, damping, gram)
            if not _cholesky(gram, factor):
                return NOT_POSITIVE_DEFINITE
            for a in range(3):
                rhs3[a, 0] = forces[i, a]
            _cholesky_solve(factor, rhs3)
            w2 = 2.0 * tip_weights[i]
            for j in range(nv):
                s = J[row, j] * rhs3[0, 0] + J[row + 1, j] * rhs3[1, 0] + J[row + 2, j] * rhs3[2, 0]
                qvec[j] -= w2 * s
    else:
        for a in range(nv):
            P[a, a] = 2.0 * diagonal
        for i in range(m):
            row = 3 * i
            w2 = 2.0 * tip_weights[i]
            for a in range(nv):
                ja0 = J[row, a]
                ja1 = J[row + 1, a]
                ja2 = J[row + 2, a]
                if ja0 == 0.0 and ja1 == 0.0 and ja2 == 0.0:
                    continue  # a joint of another finger
                qvec[a] -= w2 * (ja0 * forces[i, 0] + ja1 * forces[i, 1] + ja2 * forces[i, 2])
                for b in range(nv):
                    P[a, b] += w2 * (ja0 * J[row, b] + ja1 * J[row + 1, b] + ja2 * J[row + 2, b])
    # joint limits: [S M^-1; -S M^-1] u <= [S a_up; -S a_low]
    if not _inertia_inverse(M, joint_group, m_inv, inertia_work, joints):
        return NOT_POSITIVE_DEFINITE
    for a in range(nv):
        mobility[a] = m_inv[a, a]
    acceleration_bounds(
        q, dq, mobility, limit_constants, upper_pos, lower_pos, v_over_T, brake_torque,
        lower, upper,
    )  # fmt: skip
    for a in range(nv):
        scale = M[a, a]
        shift = 0.0
        for b in range(nv):
            value = scale * m_inv[a, b]
            G[a, b] = value
            G[nv + a, b] = -value
            shift += m_inv[a, b] * external_torque[b]
        h[a] = scale * (upper[a] - shift)
        h[nv + a] = -scale * (lower[a] - shift)
        lb[a] = -tau_max[a] - bias[a]
        ub[a] = tau_max[a] - bias[a]
    # friction rows of the fingers in contact: C_c D_c
    eps0 = contact_options[0]
    sigma0_sq = contact_options[1] * contact_options[1]
    eps_sing = contact_options[2]
    pyramid_rows(contact_normals, face_cos, face_sin, friction_slope, friction_rows)
    for c in range(k):
        row = 3 * contact_fingers[c]
        _tip_gram(J, row, eps0, gram)
        if not _cholesky(gram, factor):
            return NOT_POSITIVE_DEFINITE
        inverse[:, :] = 0.0
        for a in range(3):
            inverse[a, a] = 1.0
        _cholesky_solve(factor, inverse)
        # lambda_min(J J^T + eps_0 I) >= 1 / ||inverse||_F: when that clears sigma_0^2
        # (the usual case) the variable damping is zero without an eigenvalue
        norm_sq = 0.0
        for a in range(3):
            for b in range(3):
                norm_sq += inverse[a, b] * inverse[a, b]
        if norm_sq * sigma0_sq * sigma0_sq > 1.0:
            _tip_gram(J, row, 0.0, gram)
            smallest = smallest_eigenvalue_3x3(gram)
            extra = max(0.0, 1.0 - smallest / sigma0_sq) * eps_sing
            for a in range(3):
                gram[a, a] += eps0 + extra
            if not _cholesky(gram, factor):
                return NOT_POSITIVE_DEFINITE
            inverse[:, :] = 0.0
            for a in range(3):
                inverse[a, a] = 1.0
            _cholesky_solve(factor, inverse)
        for a in range(3):
            for j in range(nv):
                D[a, j] = (
                    inverse[a, 0] * J[row, j]
                    + inverse[a, 1] * J[row + 1, j]
                    + inverse[a, 2] * J[row + 2, j]
                )
        base = 2 * nv + c * n_rows
        for r in range(n_rows):
            c0 = friction_rows[c, r, 0]
            c1 = friction_rows[c, r, 1]
            c2 = friction_rows[c, r, 2]
            for j in range(nv):
                G[base + r, j] = c0 * D[0, j] + c1 * D[1, j] + c2 * D[2, j]
            h[base + r] = friction_rhs[r]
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
def contact_mask(normals: np.ndarray) -> int:
    """Bit i set when row i of ``normals`` (m, 3) is a contact normal: finite and longer
    than 1e-9 (x x + y y + z z > 1e-18 and finite, evaluated as in Python)."""
    mask = 0
    for i in range(normals.shape[0]):
        x = normals[i, 0]
        y = normals[i, 1]
        z = normals[i, 2]
        length_sq = x * x + y * y + z * z
        if length_sq > 1e-18 and np.isfinite(length_sq):
            mask |= 1 << i
    return mask


# the one type signature of solve_step: compiled when this module is imported (then
# loaded from numba's cache), never inside a control step; arguments of other types
# (a list, float32, a non-contiguous array) raise TypeError instead of compiling
_STEP_SIGNATURE = (
    "Tuple((int64, int64, int64, float64, float64, float64))("
    "float64[::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], "
    "float64[::1], int64[::1], float64[::1], float64[::1], float64, int64)"
)


def step_layout(
    offsets: np.ndarray, n_faces: int, fingers: np.ndarray, joint_group: np.ndarray, m: int
) -> tuple[np.ndarray, int, int, int, slice, slice]:
    """The integer array :func:`solve_step` reads its sizes from, (n, r), the length of
    its float array and where :func:`assemble`'s workspace lies in the two.

    Args:
        offsets: :meth:`HandModel._state_offsets` (6,); n_faces: faces of the pyramid;
        fingers: the fingers in contact (k,); joint_group: the finger of each joint
        (nv,); m: fingers.

    Returns:
        (ints, n, r, size, scratch, joints): ``ints`` = offsets, n_faces, n, k, fingers,
        joint_group, then room for the solver's integer workspace, :func:`assemble`'s
        (nv: ``ints[joints]``) and :func:`solve_separable`'s; n = nv + m + k variables,
        r = 2 nv + k (n_faces + 2) rows. The float array of the same step (``size``
        entries) holds the QP's arrays, flat (P, q, G, h, lb, ub: :func:`qp_size`
        entries), the solver's workspace, the contact normals (k, 3), :func:`assemble`'s
        scratch (:func:`scratch_size` entries: ``floats[scratch]``) and
        :func:`solve_separable`'s (:func:`separable_size`), in this order, as
        :func:`solve_step` reads them.
    """
    k = fingers.shape[0]
    nv = joint_group.shape[0]
    n = nv + m + k
    r = 2 * nv + k * (n_faces + 2)
    head = np.concatenate(
        [np.asarray(offsets, dtype=np.int64), [n_faces, n, k], fingers, joint_group]
    )
    work, iwork = workspace(n, r)
    separable_floats, separable_ints = separable_size(nv, n_faces + 2)
    ints = np.concatenate([head, iwork, np.zeros(nv + separable_ints)]).astype(np.int64)
    start = qp_size(n, r) + work.shape[0] + 3 * k
    scratch = slice(start, start + scratch_size(nv, k, n_faces))
    joints = slice(head.shape[0] + iwork.shape[0], head.shape[0] + iwork.shape[0] + nv)
    return ints, n, r, scratch.stop + separable_floats, scratch, joints


@kernel
def qp_size(n: int, r: int) -> int:
    """Entries of the flat QP arrays P (n, n), q (n), G (r, n), h (r), lb (n), ub (n)."""
    return n * n + n + r * n + r + 2 * n


@kernel(_STEP_SIGNATURE)
def solve_step(
    state: np.ndarray,
    forces: np.ndarray,
    normals: np.ndarray,
    external_torque: np.ndarray,
    extra_rhs: np.ndarray,
    params: np.ndarray,
    ints: np.ndarray,
    floats: np.ndarray,
    out: np.ndarray,
    tol: float,
    max_iter: int,
):
    """One whole QP step: checks, :func:`assemble`,
    :func:`~handqp.solvers.goldfarb_idnani.solve_dense` and the clipped command.

    Args:
        state: a HandState's flat array (q, dq, h, g, tips, J, M at the offsets in
            ``ints``);
        forces (m, 3); normals: the command's contact normals (m, 3), or (0, 3) when
            no grasp is held; external_torque (nv,); extra_rhs: the posture term (nv,);
        params: as :func:`assemble`;
        ints, floats: the step's layout (:func:`step_layout`: sizes, the fingers in
            contact k the QP's arrays are laid out for, integer workspace) and the QP's
            arrays followed by the float workspace;
        out: (n + nv,): x, then the torque tau = clip(h + u);
        tol, max_iter: the solver's settings.

    Returns:
        (status, solver status, iterations, objective, largest slack, torque excess):
        status OK, NOT_POSITIVE_DEFINITE, NOT_FINITE_INPUT (forces or external torque),
        INVALID_SHAPE (an argument's shape does not fit the layout) or CONTACTS_CHANGED
        (the normals' valid rows are not the layout's fingers: the caller needs the QP
        of another contact set); the rest as
        :func:`~handqp.solvers.goldfarb_idnani.solve_dense`, the excess
        max(|h + u| - tau_max) [N m] (the solver's figures are 0 and NaN unless OK).
    """
    nv = extra_rhs.shape[0]
    s_dq, s_h, s_g, s_jac, s_m = ints[0], ints[1], ints[2], ints[4], ints[5]  # ints[3]: tips
    n_faces, n, k = ints[6], ints[7], ints[8]
    m = (s_m - s_jac) // (3 * nv)
    r = 2 * nv + k * (n_faces + 2)
    o = qp_size(n, r)
    n_work = 3 * n * n + 5 * n + r  # the solver's workspace
    i_work = 9 + k + nv  # where its integer workspace starts
    n_scratch = scratch_size(nv, k, n_faces)
    separable_floats, separable_ints = separable_size(nv, n_faces + 2)
    if (
        forces.shape[0] != m
        or forces.shape[1] != 3
        or normals.shape[1] != 3
        or (normals.shape[0] != m and normals.shape[0] != 0)
        or external_torque.shape[0] != nv
        or state.shape[0] < s_m + nv * nv
        or out.shape[0] != n + nv
        or ints.shape[0] < i_work + 3 * n + r + nv + separable_ints
        or floats.shape[0] < o + n_work + 3 * k + n_scratch + separable_floats
    ):
        return INVALID_SHAPE, 0, 0, np.nan, np.nan, np.nan
    fingers = ints[9 : 9 + k]
    joint_group = ints[9 + k : i_work]
    iwork = ints[i_work : i_work + 3 * n + r]
    joints = ints[i_work + 3 * n + r : i_work + 3 * n + r + nv]
    separable_iwork = ints[i_work + 3 * n + r + nv :]
    work = floats[o : o + n_work]
    o += n_work
    contact_normals = floats[o : o + 3 * k].reshape((k, 3))
    o += 3 * k
    scratch = floats[o : o + n_scratch]
    separable_work = floats[o + n_scratch :]
    total = 0.0
    for i in range(m):
        total += forces[i, 0] + forces[i, 1] + forces[i, 2]
    for j in range(nv):
        total += external_torque[j]
    if not np.isfinite(total):
        return NOT_FINITE_INPUT, 0, 0, np.nan, np.nan, np.nan
    # the contact set: rows of the normals that are finite and longer than 1e-9
    expected = 0
    for c in range(k):
        expected |= 1 << fingers[c]
    if contact_mask(normals) != expected:
        return CONTACTS_CHANGED, 0, 0, np.nan, np.nan, np.nan
    for c in range(k):
        for a in range(3):
            contact_normals[c, a] = normals[fingers[c], a]
    J = state[s_jac:s_m].reshape((3 * m, nv))
    M = state[s_m : s_m + nv * nv].reshape((nv, nv))
    P = floats[: n * n].reshape((n, n))
    o = n * n
    qvec = floats[o : o + n]
    G = floats[o + n : o + n + r * n].reshape((r, n))
    o += n + r * n
    h = floats[o : o + r]
    lb = floats[o + r : o + r + n]
    ub = floats[o + r + n : o + r + 2 * n]
    status = assemble(
        J,
        M,
        state[s_h:s_g],
        state[:s_dq],
        state[s_dq:s_h],
        forces,
        extra_rhs,
        external_torque,
        fingers,
        contact_normals,
        joint_group,
        params,
        n_faces,
        P[:nv, :nv],
        qvec[:nv],
        G[:, :nv],
        h,
        lb[:nv],
        ub[:nv],
        scratch,
        joints,
    )
    if status != OK:
        return status, 0, 0, np.nan, np.nan, np.nan
    x = out[:n]
    if _block_diagonal(M, joint_group):  # one QP per finger (solve_separable)
        solved, iterations, objective = solve_separable(
            P, qvec, G, h, lb, ub, x, joint_group, fingers, m, n_faces + 2,
            separable_work, separable_iwork, tol, max_iter,
        )  # fmt: skip
    else:
        solved, iterations, objective = solve_dense(
            P, qvec, G, h, lb, ub, x, work, iwork, tol, max_iter
        )
    slack = 0.0
    for a in range(nv, n):
        slack = max(slack, x[a])
    o = m + nv + 5 + 4 * nv  # tau_max's place in params (pack_parameters' order)
    excess = clip_command(state[s_h:s_g], x, params[o : o + nv], out[n:])
    return OK, solved, iterations, objective, slack, excess
