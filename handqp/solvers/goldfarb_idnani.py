r"""GoldfarbIdnaniBackend: a compiled dense dual active-set QP solver.

The dual method of Goldfarb and Idnani (Math. Programming 27, 1983) for a strictly
convex QP, written for the small dense problems of a hand and compiled by numba:

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad G x \le h,
    \quad lb \le x \le ub,

with P symmetric positive definite. It starts at the unconstrained minimiser
:math:`-P^{-1} q` and adds the most violated constraint at each step, dropping active
ones whose multiplier would turn negative; the factorisation :math:`J^T N = [R; 0]`
(:math:`J = L^{-T}`, :math:`P = L L^T`, N the active constraints' normals) is updated
by Givens rotations, so an iteration costs O(n^2) plus one pass over the rows. Every
iterate is dual feasible and the last one primal feasible, so the answer is exact up to
rounding: an inactive row is violated by at most ``tol``, an active one by rounding
only. Bounds are constraints of their own (one pass over x, no row of G), infinite
bounds are skipped.

Why a solver of its own: on the closed-loop problems of the TriFingerPro (15
variables, 48 rows, 24 bounds) the whole solve costs about what passing the arrays to a
solver's Python API costs (benchmarks/step_timing.py), and as a compiled function it
can be called from other compiled code with no Python in between. There is no warm
start: each solve starts from the unconstrained minimiser.
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import cholesky as _cholesky
from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.qp_problem import QPProblem

__all__ = [
    "INFEASIBLE",
    "ITERATION_LIMIT",
    "NOT_FINITE",
    "NOT_POSITIVE_DEFINITE",
    "OPTIMAL",
    "STATUS",
    "GoldfarbIdnaniBackend",
    "solve_dense",
    "workspace",
]

OPTIMAL = 1
INFEASIBLE = -1
ITERATION_LIMIT = -2
NOT_POSITIVE_DEFINITE = -3
NOT_FINITE = -4

STATUS = {
    OPTIMAL: "optimal",
    INFEASIBLE: "infeasible",
    ITERATION_LIMIT: "iteration limit",
    NOT_POSITIVE_DEFINITE: "P is not positive definite",
    NOT_FINITE: "non-finite data or lb > ub",
}
"""Status code of :func:`solve_dense` -> status string."""


@kernel(inline="always")
def _slack(G, h, lb, ub, k, x) -> float:
    """Constraint k's slack at x: >= 0 when it holds. k < r: row k of G (h - G x);
    r <= k < r + n: upper bound of x[k - r]; then lower bounds."""
    r = h.shape[0]
    n = x.shape[0]
    if k < r:
        s = h[k]
        for a in range(n):
            s -= G[k, a] * x[a]
        return s
    if k < r + n:
        return ub[k - r] - x[k - r]
    return x[k - r - n] - lb[k - r - n]


@kernel(inline="always")
def _rotate_rows(T, a, b, cs, sn) -> None:
    """Rows (a, b) of T <- (cs T_a + sn T_b, -sn T_a + cs T_b)."""
    for i in range(T.shape[1]):
        ta = T[a, i]
        tb = T[b, i]
        T[a, i] = cs * ta + sn * tb
        T[b, i] = -sn * ta + cs * tb


@kernel(inline="always")
def _residuals(c, A, v, out) -> None:
    """out[i] = c[i] - A[i] . v, the products subtracted in column order, four rows at
    a time: four independent sums where one would wait on each subtraction, with the
    bits of the row-by-row loop."""
    rows = A.shape[0]
    n = v.shape[0]
    i = 0
    while i + 4 <= rows:
        s0 = c[i]
        s1 = c[i + 1]
        s2 = c[i + 2]
        s3 = c[i + 3]
        for a in range(n):
            va = v[a]
            s0 -= A[i, a] * va
            s1 -= A[i + 1, a] * va
            s2 -= A[i + 2, a] * va
            s3 -= A[i + 3, a] * va
        out[i] = s0
        out[i + 1] = s1
        out[i + 2] = s2
        out[i + 3] = s3
        i += 4
    while i < rows:
        s = c[i]
        for a in range(n):
            s -= A[i, a] * v[a]
        out[i] = s
        i += 1


@kernel
def solve_dense(P, q, G, h, lb, ub, x, work, iwork, tol=1e-12, max_iter=0):
    """Solve the QP of the module into x (n,); returns (status, iterations, objective).

    Args:
        P: (n, n), symmetric positive definite (its lower triangle is read).
        q: (n,).
        G: (r, n).
        h: (r,).
        lb, ub: (n,); infinite entries are no bound.
        x: output, (n,).
        work, iwork: the workspace of :func:`workspace` for (n, r).
        tol: largest violation an inactive constraint may keep.
        max_iter: iteration cap (0: 10 (n + r + 2 n)).

    Returns:
        OPTIMAL, INFEASIBLE (a violated constraint no step can reach: the set is empty),
        ITERATION_LIMIT, NOT_POSITIVE_DEFINITE or NOT_FINITE (also for lb > ub); the
        iterations (added or dropped constraints); the objective at x (NaN unless
        OPTIMAL).
    """
    n = q.shape[0]
    r = h.shape[0]
    m = r + 2 * n
    if max_iter <= 0:
        max_iter = 10 * (n + m)
    # finite data (a sum is finite iff every term is, or it overflows: equally bad);
    # h may hold +inf (a row that never binds), bounds may be infinite, not NaN
    # (and whether P is diagonal, the joint metric's: then it needs no factorisation)
    total = 0.0
    diagonal = True
    for a in range(n):
        total += q[a]
        for b in range(a):
            value = P[a, b]
            total += value
            if value != 0.0:
                diagonal = False
        total += P[a, a]
        if np.isnan(lb[a]) or np.isnan(ub[a]) or lb[a] > ub[a]:
            return NOT_FINITE, 0, np.nan
    for k in range(r):
        if np.isnan(h[k]) or h[k] == -np.inf:
            return NOT_FINITE, 0, np.nan
    L = work[: n * n].reshape((n, n))
    # T = J^T with J = L^-T, so T = L^-1 (lower triangular) and T^T T = P^-1; row i
    # of T is column i of J, kept in rows so that every loop below runs over
    # contiguous memory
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
    active = iwork[:n]
    is_active = iwork[n : n + m]
    # G's row sums (minus), by the scan's own loop: finite iff every entry is
    z[:] = 1.0
    slacks[:] = 0.0
    _residuals(slacks, G, z, slacks)
    for k in range(r):
        total += slacks[k]
    if not np.isfinite(total):
        return NOT_FINITE, 0, np.nan
    T[:, :] = 0.0
    if diagonal:
        for a in range(n):
            if not P[a, a] > 0.0:
                return NOT_POSITIVE_DEFINITE, 0, np.nan
            T[a, a] = 1.0 / np.sqrt(P[a, a])
    else:
        if not _cholesky(P, L):
            return NOT_POSITIVE_DEFINITE, 0, np.nan
        for c in range(n):
            T[c, c] = 1.0 / L[c, c]
            for i in range(c + 1, n):
                t = 0.0
                for k in range(c, i):
                    t -= L[i, k] * T[k, c]
                T[i, c] = t / L[i, i]
    # unconstrained minimiser x = -T^T T q
    if diagonal:
        for a in range(n):
            x[a] = 0.0 - (T[a, a] * q[a]) * T[a, a]
    else:
        for a in range(n):
            x[a] = 0.0
        for i in range(n):
            s = 0.0
            for a in range(n):
                s += T[i, a] * q[a]
            for a in range(n):
                x[a] -= s * T[i, a]
    R[:, :] = 0.0
    is_active[:] = 0
    n_active = 0
    iterations = 0
    while True:
        # the most violated constraint
        p = -1
        worst = -tol
        _residuals(h, G, x, slacks)
        for k in range(r):
            if slacks[k] < worst and not is_active[k]:
                worst = slacks[k]
                p = k
        for j in range(n):
            if not is_active[r + j] and ub[j] < np.inf:
                s = ub[j] - x[j]
                if s < worst:
                    worst = s
                    p = r + j
            if not is_active[r + n + j] and lb[j] > -np.inf:
                s = x[j] - lb[j]
                if s < worst:
                    worst = s
                    p = r + n + j
        if p < 0:
            break
        u_p = 0.0
        while True:
            iterations += 1
            if iterations > max_iter:
                return ITERATION_LIMIT, iterations, np.nan
            # d = J^T c_p with c_p the inward normal (-G[p], -e_j for an upper bound,
            # e_j for a lower one); primal direction z = J2 d2, dual one R^-1 d1
            if p < r:
                _residuals(zeros, T, G[p], d)
            elif p < r + n:
                for i in range(n):
                    d[i] = -T[i, p - r]
            else:
                for i in range(n):
                    d[i] = T[i, p - r - n]
            for a in range(n):
                z[a] = 0.0
            for i in range(n_active, n):
                di = d[i]
                if di != 0.0:
                    for a in range(n):
                        z[a] += di * T[i, a]
            for i in range(n_active - 1, -1, -1):
                s = d[i]
                for k in range(i + 1, n_active):
                    s -= R[i, k] * step[k]
                step[i] = s / R[i, i]
            # partial (dual) step: the first active multiplier to reach zero
            t1 = np.inf
            drop = -1
            for i in range(n_active):
                if step[i] > 0.0:
                    ratio = u[i] / step[i]
                    if ratio < t1:
                        t1 = ratio
                        drop = i
            # full step: the one that makes constraint p hold with equality
            zz = 0.0
            dd = 0.0
            for i in range(n):
                dd += d[i] * d[i]
                if i >= n_active:
                    zz += d[i] * d[i]
            t2 = np.inf
            if zz > 1e-14 * dd:
                t2 = max(0.0, -_slack(G, h, lb, ub, p, x) / zz)
            t = min(t1, t2)
            if t == np.inf:
                return INFEASIBLE, iterations, np.nan
            if t2 < np.inf:
                for a in range(n):
                    x[a] += t * z[a]
            for i in range(n_active):
                u[i] -= t * step[i]
            u_p += t
            if t2 <= t1:
                # add p: rotate d[n_active + 1:] into d[n_active], J's columns with it
                for i in range(n - 1, n_active, -1):
                    b = d[i]
                    if b == 0.0:
                        continue
                    a_ = d[i - 1]
                    rho = np.sqrt(a_ * a_ + b * b)
                    cs = a_ / rho
                    sn = b / rho
                    d[i - 1] = rho
                    d[i] = 0.0
                    _rotate_rows(T, i - 1, i, cs, sn)
                for i in range(n_active + 1):
                    R[i, n_active] = d[i]
                active[n_active] = p
                u[n_active] = u_p
                is_active[p] = 1
                n_active += 1
                break
            # drop the blocking constraint: delete its column of R and restore the
            # triangle by rotations on rows (and J's columns)
            is_active[active[drop]] = 0
            for c in range(drop, n_active - 1):
                active[c] = active[c + 1]
                u[c] = u[c + 1]
                for i in range(n_active):
                    R[i, c] = R[i, c + 1]
            for i in range(n_active):
                R[i, n_active - 1] = 0.0
            n_active -= 1
            for c in range(drop, n_active):
                a_ = R[c, c]
                b = R[c + 1, c]
                if b == 0.0:
                    continue
                rho = np.sqrt(a_ * a_ + b * b)
                cs = a_ / rho
                sn = b / rho
                for k in range(c, n_active):
                    ra = R[c, k]
                    rb = R[c + 1, k]
                    R[c, k] = cs * ra + sn * rb
                    R[c + 1, k] = -sn * ra + cs * rb
                _rotate_rows(T, c, c + 1, cs, sn)
    objective = 0.0
    for a in range(n):
        s = 0.5 * P[a, a] * x[a]
        for b in range(a):
            s += P[a, b] * x[b]
        objective += x[a] * (s + q[a])
    return OPTIMAL, iterations, objective


def workspace(n: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    """The (work, iwork) arrays :func:`solve_dense` needs for n variables and r rows."""
    return np.empty(3 * n * n + 5 * n + r), np.empty(3 * n + r, dtype=np.int64)


class GoldfarbIdnaniBackend(QPBackend):
    """The compiled Goldfarb-Idnani solver of this module as a backend, name
    ``"goldfarb-idnani"``; needs nothing beyond handqp's own dependencies.

    Args:
        tol: largest violation an inactive constraint may keep (default 1e-12).
        max_iter: iteration cap (0: 10 (n + rows + 2 n)).
    """

    name = "goldfarb-idnani"

    def __init__(self, tol: float = 1e-12, max_iter: int = 0) -> None:
        if not (np.isfinite(tol) and tol > 0):
            raise InvalidInput(f"tol must be finite and > 0, got {tol}")
        if not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
            raise InvalidInput(f"max_iter must be an integer >= 0 (0: automatic), got {max_iter!r}")
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self._workspaces: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        # load (or compile, the first time after installation) the solver now, not in
        # a control step
        one = np.ones(1)
        self._solve(QPProblem(np.eye(1), one, np.ones((1, 1)), one, -one, one, n_u=1))
        self._workspaces.clear()

    def _solve(self, problem: QPProblem) -> RawSolution:
        key = problem.G.shape
        work = self._workspaces.get(key)
        if work is None:
            work = self._workspaces.setdefault(key, workspace(*key[::-1]))
        x = np.empty(problem.q.shape[0])
        status, iterations, objective = solve_dense(
            problem.P,
            problem.q,
            problem.G,
            problem.h,
            problem.lb,
            problem.ub,
            x,
            work[0],
            work[1],
            self.tol,
            self.max_iter,
        )
        return RawSolution(x, status == OPTIMAL, STATUS[status], iterations, 0.0, 0.0, objective)
