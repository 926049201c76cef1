r"""GoldfarbIdnaniBackend: a compiled dense dual active-set QP solver.

The dual method of Goldfarb and Idnani (Math. Programming 27, 1983) for a strictly
convex QP (P symmetric positive definite), written for the small dense problems of a
hand and compiled by numba:

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad G x \le h,
    \quad lb \le x \le ub.

Constraint k is written :math:`c_k^T x \ge b_k` (a row: :math:`-G_k, -h_k`; an upper
bound: :math:`-e_j, -ub_j`; a lower one: :math:`e_j, lb_j`; infinite bounds are
skipped). From the unconstrained minimiser :math:`-P^{-1} q` it fixes the variables
with equal bounds (equalities, never dropped), then adds the most violated constraint
at each step and drops active ones whose multiplier would turn negative, updating
:math:`J^T N = [R; 0]` (:math:`J = L^{-T}`, :math:`P = L L^T`, N the active normals) by
Givens rotations: O(n^2) per step plus a pass over the rows. Every iterate is dual
feasible, the last primal feasible. It allocates nothing (compiled code can call it with
a :func:`workspace`); there is no warm start.

One dimensionless tolerance :math:`\epsilon` (``tol``) scales with the terms rounding
acts on, :math:`\sigma_k = |b_k| + \sum_a |c_{ka} x_a|`:

- constraint k is violated when :math:`c_k^T x - b_k < -\epsilon \sigma_k`;
- variable j is fixed when :math:`|ub_j - lb_j| \le \epsilon (|lb_j| + |ub_j|)`;
- a violated constraint linearly dependent on the active ones,
  :math:`c_p = \sum_i r_i c_i`, holds on their face if
  :math:`b_p - \sum_i r_i b_i \le \epsilon (|b_p| + \sum_i |r_i b_i|)`: it is left out
  (until a constraint is dropped); else the dual step drops the first active multiplier
  to reach zero, and with none that can fall the set is empty (INFEASIBLE).
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import cholesky as _cholesky
from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem
from handqp.solvers.status import SolveStatus

__all__ = [
    "STATUS",
    "TOL",
    "GoldfarbIdnaniBackend",
    "solve_dense",
    "solve_dense_duals",
    "workspace",
    "workspace_size",
]


STATUS = {status: status.message for status in SolveStatus}
"""Status code -> the :class:`~handqp.solvers.status.SolveStatus` message (for callers
that hold the code as an int)."""

TOL = 1e-10
"""Default relative tolerance of :func:`solve_dense` (see the module)."""

# is_active: free, active, active equality, implied by the active set (left out), a fixed
# variable's bound that is not its equality (both, until it is fixed: the upper _TO_FIX)
_FREE, _ACTIVE, _EQUALITY, _IMPLIED, _TWIN, _TO_FIX = 0, 1, 2, 3, 4, 5


@kernel(inline="always")
def _slack(G, h, lb, ub, k, x) -> float:
    """Constraint k's slack c_k^T x - b_k at x (>= 0 when it holds)."""
    r, n = h.shape[0], x.shape[0]
    if k >= r:
        return x[k - r - n] - lb[k - r - n] if k >= r + n else ub[k - r] - x[k - r]
    s = h[k]
    for a in range(n):
        s -= G[k, a] * x[a]
    return s


@kernel(inline="always")
def _rhs(h, lb, ub, k) -> float:
    """b_k of constraint k (-h_k, -ub_j or lb_j)."""
    r, n = h.shape[0], lb.shape[0]
    return -h[k] if k < r else (-ub[k - r] if k < r + n else lb[k - r - n])


@kernel(inline="always")
def _rotate_rows(T, a, b, cs, sn, start) -> None:
    """Rows (a, b) of T, from column start on, <- (cs T_a + sn T_b, -sn T_a + cs T_b)."""
    for i in range(start, T.shape[1]):
        ta, tb = T[a, i], T[b, i]
        T[a, i], T[b, i] = cs * ta + sn * tb, -sn * ta + cs * tb


@kernel(inline="always")
def _givens(a, b) -> tuple:
    """(rho, cos, sin) of the rotation that takes (a, b) to (rho, 0)."""
    rho = np.sqrt(a * a + b * b)
    return rho, a / rho, b / rho


@kernel(inline="always")
def _back_substitute(R, d, k, out) -> None:
    """out[:k] = R[:k, :k]^-1 d[:k] (R upper triangular)."""
    for i in range(k - 1, -1, -1):
        s = d[i]
        for j in range(i + 1, k):
            s -= R[i, j] * out[j]
        out[i] = s / R[i, i]


@kernel(inline="always")
def _residuals(c, A, v, out) -> None:
    """out[i] = c[i] - A[i] . v, the products subtracted in column order, four rows at
    a time (four independent sums, the bits of the row-by-row loop)."""
    rows = A.shape[0]
    n = v.shape[0]
    i = 0
    while i + 4 <= rows:
        s0, s1, s2, s3 = c[i], c[i + 1], c[i + 2], c[i + 3]
        for a in range(n):
            va = v[a]
            s0 -= A[i, a] * va
            s1 -= A[i + 1, a] * va
            s2 -= A[i + 2, a] * va
            s3 -= A[i + 3, a] * va
        out[i], out[i + 1], out[i + 2], out[i + 3] = s0, s1, s2, s3
        i += 4
    while i < rows:
        s = c[i]
        for a in range(n):
            s -= A[i, a] * v[a]
        out[i] = s
        i += 1


@kernel
def workspace_size(n: int, r: int) -> tuple[int, int]:
    """(floats, ints): the lengths of the ``work`` and ``iwork`` arrays
    :func:`solve_dense` needs for n variables and r rows, 3 n^2 + 5 n + r and 3 n + r
    (the layout of the workspace is :func:`solve_dense_duals`')."""
    return 3 * n * n + 5 * n + r, 3 * n + r


@kernel
def solve_dense_duals(P, q, G, h, lb, ub, x, y, work, iwork, tol=TOL, max_iter=0):
    """Solve the QP of the module into x (n,) and, if y has r + n entries, y.

    Args:
        P, q, G, h, lb, ub: P (n, n) symmetric positive definite (its lower triangle is
            read), q (n,), G (r, n), h (r,) (+inf: no row), lb, ub (n,) (inf: no bound).
        x, y: outputs: x (n,); y (r + n,) the rows' multipliers (>= 0), then the
            bounds' (> 0 at an upper bound, < 0 at a lower one), P x + q + G^T y[:r] +
            y[r:] = 0; or y empty (no multipliers).
        work, iwork: float and int64 arrays of at least :func:`workspace_size` (n, r)
            entries (:func:`workspace` allocates them); tol: the module's (relative);
        max_iter: cap on added plus dropped constraints (0: 10 (n + r + 2 n)).

    Returns:
        (status, iterations, objective): a :class:`~handqp.solvers.status.SolveStatus`,
        OK, INFEASIBLE, ITERATION_LIMIT, NOT_POSITIVE_DEFINITE, NOT_FINITE (also lb > ub,
        lb = +inf, ub = -inf) or INVALID_WORKSPACE (nothing written); the added plus
        dropped constraints; the objective at x (NaN unless OK).
    """
    n, r = q.shape[0], h.shape[0]
    floats, ints = workspace_size(n, r)
    if work.shape[0] < floats or iwork.shape[0] < ints:
        return SolveStatus.INVALID_WORKSPACE.value, 0, np.nan
    m = r + 2 * n
    max_iter = max_iter if max_iter > 0 else 10 * (n + m)
    active, is_active = iwork[:n], iwork[n : n + m]
    is_active[:] = _FREE
    # finite data (a sum is finite iff every term is, or it overflows: equally bad),
    # whether P is diagonal (needs no factorisation), the fixed variables
    total, diagonal = 0.0, True
    for a in range(n):
        total += q[a]
        for b in range(a):
            total += P[a, b]
            diagonal = diagonal and P[a, b] == 0.0
        total += P[a, a]
        low, high = lb[a], ub[a]
        if np.isnan(low) or np.isnan(high) or low == np.inf or high == -np.inf:
            return SolveStatus.NOT_FINITE.value, 0, np.nan
        if low > -np.inf and high < np.inf and abs(high - low) <= tol * (abs(low) + abs(high)):
            is_active[r + a], is_active[r + n + a] = _TO_FIX, _TWIN
        elif low > high:
            return SolveStatus.NOT_FINITE.value, 0, np.nan
    L = work[: n * n].reshape((n, n))
    # T = J^T = L^-1 (lower triangular, T^T T = P^-1): J's columns in rows, contiguous
    T = work[n * n : 2 * n * n].reshape((n, n))
    R = work[2 * n * n : 3 * n * n].reshape((n, n))
    o = 3 * n * n
    d = work[o : o + n]
    z = work[o + n : o + 2 * n]
    step = work[o + 2 * n : o + 3 * n]
    u = work[o + 3 * n : o + 4 * n]  # multipliers of the active constraints
    zeros = work[o + 4 * n : o + 5 * n]
    zeros[:] = 0.0
    slacks = work[o + 5 * n : o + 5 * n + r]  # h - G x
    # G's row sums (minus), by the scan's own loop: finite iff every entry is
    z[:], slacks[:] = 1.0, 0.0
    _residuals(slacks, G, z, slacks)
    for k in range(r):
        total += slacks[k]
        if np.isnan(h[k]) or h[k] == -np.inf:
            return SolveStatus.NOT_FINITE.value, 0, np.nan
    if not np.isfinite(total):
        return SolveStatus.NOT_FINITE.value, 0, np.nan
    T[:, :] = 0.0  # and x = -T^T T q, the unconstrained minimiser
    if diagonal:
        for a in range(n):
            if not P[a, a] > 0.0:
                return SolveStatus.NOT_POSITIVE_DEFINITE.value, 0, np.nan
            T[a, a] = 1.0 / np.sqrt(P[a, a])
            x[a] = 0.0 - (T[a, a] * q[a]) * T[a, a]
    elif not _cholesky(P, L):
        return SolveStatus.NOT_POSITIVE_DEFINITE.value, 0, np.nan
    else:
        for c in range(n):
            T[c, c] = 1.0 / L[c, c]
            for i in range(c + 1, n):
                t = 0.0
                for k in range(c, i):
                    t -= L[i, k] * T[k, c]
                T[i, c] = t / L[i, i]
        x[:] = 0.0
        for i in range(n):
            s = 0.0
            for a in range(n):
                s += T[i, a] * q[a]
            for a in range(n):
                x[a] -= s * T[i, a]
    R[:, :] = 0.0
    n_active = iterations = 0
    while True:
        # a variable to fix (the bound on x's side), else the most violated constraint
        p = -1
        for j in range(n):
            if is_active[r + j] == _TO_FIX:
                p = r + j if x[j] > ub[j] else r + n + j
                is_active[r + j] = is_active[r + n + j] = _TWIN
                break
        if p < 0:
            worst = 0.0
            _residuals(h, G, x, slacks)
            for k in range(r):
                if slacks[k] < worst and is_active[k] == _FREE:
                    size = abs(h[k])
                    for a in range(n):
                        size += abs(G[k, a] * x[a])
                    if slacks[k] < -tol * size:
                        worst, p = slacks[k], k
            for j in range(n):  # bounds (an infinite one has an infinite slack)
                for k, s, bound in ((r + j, ub[j] - x[j], ub[j]), (r + n + j, x[j] - lb[j], lb[j])):
                    if s < worst and is_active[k] == _FREE and s < -tol * (abs(bound) + abs(x[j])):
                        worst, p = s, k
        if p < 0:
            break
        u_p, first = 0.0, True
        while True:
            if iterations >= max_iter:
                return SolveStatus.ITERATION_LIMIT.value, iterations + 1, np.nan
            # d = J^T c_p; primal direction z = J2 d2, dual one step = R^-1 d1
            if p < r:
                _residuals(zeros, T, G[p], d)
            else:
                sign, j = (-1.0, p - r) if p < r + n else (1.0, p - r - n)
                for i in range(n):
                    d[i] = sign * T[i, j]
            z[:] = 0.0
            for i in range(n_active, n):
                di = d[i]
                if di != 0.0:
                    for a in range(n):
                        z[a] += di * T[i, a]
            _back_substitute(R, d, n_active, step)
            zz, dd = 0.0, 0.0  # t2: the full step, after which p holds with equality
            for i in range(n):
                dd += d[i] * d[i]
                if i >= n_active:
                    zz += d[i] * d[i]
            t2 = np.inf
            if zz > 1e-14 * dd:
                t2 = max(0.0, -_slack(G, h, lb, ub, p, x) / zz)
            elif first:  # c_p = N step: does p hold on the active set's face?
                gap = _rhs(h, lb, ub, p)
                size = abs(gap)
                for i in range(n_active):
                    term = step[i] * _rhs(h, lb, ub, active[i])
                    gap -= term
                    size += abs(term)
                if gap <= tol * size:
                    is_active[p] = _IMPLIED
                    break
            first = False
            # partial (dual) step: the first active inequality's multiplier to reach 0
            t1, drop = np.inf, -1
            for i in range(n_active):
                if step[i] > 0.0 and is_active[active[i]] == _ACTIVE:
                    ratio = u[i] / step[i]
                    if ratio < t1:
                        t1, drop = ratio, i
            t = min(t1, t2)
            if t == np.inf:
                return SolveStatus.INFEASIBLE.value, iterations, np.nan
            iterations += 1
            if t2 < np.inf:
                for a in range(n):
                    x[a] += t * z[a]
            for i in range(n_active):
                u[i] -= t * step[i]
            u_p += t
            if t2 <= t1:
                # add p: rotate d[n_active + 1:] into d[n_active], J's columns with it
                for i in range(n - 1, n_active, -1):
                    if d[i] == 0.0:
                        continue
                    rho, cs, sn = _givens(d[i - 1], d[i])
                    d[i - 1], d[i] = rho, 0.0
                    _rotate_rows(T, i - 1, i, cs, sn, 0)
                for i in range(n_active + 1):
                    R[i, n_active] = d[i]
                active[n_active], u[n_active] = p, u_p
                is_active[p] = _EQUALITY if is_active[p] == _TWIN else _ACTIVE
                n_active += 1
                break
            # drop the blocker, free the implied; R: delete its column, rotate rows back
            is_active[active[drop]] = _FREE
            for k in range(r + 2 * n):
                if is_active[k] == _IMPLIED:
                    is_active[k] = _FREE
            for c in range(drop, n_active - 1):
                active[c], u[c] = active[c + 1], u[c + 1]
                for i in range(n_active):
                    R[i, c] = R[i, c + 1]
            for i in range(n_active):
                R[i, n_active - 1] = 0.0
            n_active -= 1
            for c in range(drop, n_active):
                if R[c + 1, c] == 0.0:
                    continue
                _, cs, sn = _givens(R[c, c], R[c + 1, c])
                _rotate_rows(R, c, c + 1, cs, sn, c)  # (R's columns from n_active on are 0)
                _rotate_rows(T, c, c + 1, cs, sn, 0)
    for i in range(n_active):  # an active bound holds exactly
        k = active[i]
        if k >= r:
            x[(k - r) % n] = ub[k - r] if k < r + n else lb[k - r - n]
    if y.shape[0] == r + n:  # the multipliers at x: [R; 0] u = T (P x + q)
        for a in range(n):
            s = -q[a]
            for b in range(n):
                s -= P[max(a, b), min(a, b)] * x[b]
            z[a] = s
        _residuals(zeros, T, z, d)
        _back_substitute(R, d, n_active, u)
        y[:] = 0.0
        for i in range(n_active):
            k = active[i]
            y[k if k < r + n else k - n] = u[i] if k < r + n else -u[i]
    objective = 0.0
    for a in range(n):
        s = 0.5 * P[a, a] * x[a]
        for b in range(a):
            s += P[a, b] * x[b]
        objective += x[a] * (s + q[a])
    return SolveStatus.OK.value, iterations, objective


@kernel
def solve_dense(P, q, G, h, lb, ub, x, work, iwork, tol=TOL, max_iter=0):
    """:func:`solve_dense_duals` without the multipliers: the same arguments but y."""
    return solve_dense_duals(P, q, G, h, lb, ub, x, work[:0], work, iwork, tol, max_iter)


def workspace(n: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    """The (work, iwork) arrays :func:`solve_dense` needs for n variables and r rows,
    of :func:`workspace_size` entries."""
    floats, ints = workspace_size(n, r)
    return np.empty(floats), np.empty(ints, dtype=np.int64)


class GoldfarbIdnaniBackend(QPBackend):
    """The compiled Goldfarb-Idnani solver of this module as a backend, name
    ``"goldfarb-idnani"``; needs nothing beyond handqp's own dependencies.

    Args:
        tol: the module's relative tolerance (dimensionless, default :data:`TOL`).
        max_iter: cap on added plus dropped constraints (0: 10 (n + rows + 2 n)).
    """

    name = "goldfarb-idnani"

    def __init__(self, tol: float = TOL, max_iter: int = 0) -> None:
        if not (np.isfinite(tol) and 0 < tol < 1):
            raise InvalidInput(f"tol must be finite, > 0 and < 1, got {tol}")
        if not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
            raise InvalidInput(f"max_iter must be an integer >= 0 (0: automatic), got {max_iter!r}")
        self.tol, self.max_iter = float(tol), int(max_iter)
        self._workspaces: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        # load (or compile, the first time after installation) the solver now, not in
        # a control step
        one = np.ones(1)
        self._solve(QPProblem(np.eye(1), one, np.ones((1, 1)), one, -one, one, n_u=1))
        self._workspaces.clear()

    def _solve(self, problem: QPProblem) -> RawSolution:
        work = self._workspaces.get(problem.G.shape)
        if work is None:
            work = self._workspaces.setdefault(problem.G.shape, workspace(*problem.G.shape[::-1]))
        x = np.empty(problem.q.shape[0])
        status, iterations, objective = solve_dense(
            problem.P,
            problem.q,
            problem.G,
            problem.h,
            problem.lb,
            problem.ub,
            x,
            *work,
            self.tol,
            self.max_iter,
        )
        status = SolveStatus(status)
        return RawSolution(
            x, status == SolveStatus.OK, status.message, iterations, 0.0, 0.0, objective
        )
