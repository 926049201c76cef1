r"""EqualityQP: a QP with equality rows, and its reduction to an inequality-only QP.

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad A x = b, \quad G x \le h,
    \quad lb \le x \le ub.

:func:`build_equality_qp` assembles it from tasks (``compute_objective``), inequality
constraints (``compute``) and equality constraints (``compute``) over one decision
vector of n entries. :func:`eliminate_equalities` removes the equalities by the
null-space method: :math:`x = x_0 + Z y` with :math:`x_0` the least-norm solution of
A x = b and Z an orthonormal basis of A's null space, from the Householder QR of
:math:`A^T` (:func:`~handqp.linalg.null_space`) when A has full row rank, else from
its SVD :math:`A = U \Sigma V^T` of numerical rank r (:math:`x_0 = V_r \Sigma_r^{-1}
U_r^T b`, Z the last n - r columns of V). The QP in y reads

.. math::

    \min_y \tfrac12 y^T (Z^T P Z) y + (Z^T (P x_0 + q))^T y \quad \text{s.t.} \quad
    G Z y \le h - G x_0, \quad lb \le x_0 + Z y \le ub,

a :class:`~handqp.solvers.qp_problem.QPProblem` any backend solves (the bounds on the
variables that appear in A become rows; the other variables are kept as they are).
When b is not in the range of A the equalities cannot hold; the reduction then reports
their least-squares residual.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint
from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.errors import InvalidInput
from handqp.linalg import null_space
from handqp.solvers.qp_problem import QPProblem
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState

__all__ = [
    "EqualityQP",
    "ReducedQP",
    "build_equality_qp",
    "eliminate",
    "eliminate_equalities",
]

RANK_TOLERANCE = 1e-10
"""A singular value below this times the largest one counts as zero."""


@dataclass
class EqualityQP:
    """A QP with equalities: the inequality part as a QPProblem (n_u = n) and A x = b."""

    problem: QPProblem
    equality: LinearEquality


@dataclass
class ReducedQP:
    """The QP in y after :func:`eliminate_equalities`, and the map x = x0 + Z y.

    Attributes:
        problem: the QP over y.
        x0: least-norm solution of A x = b, shape (n,).
        Z: orthonormal basis of the null space of A, shape (n, n - r).
        residual: largest entry of |A x0 - b| (0 when the equalities are consistent).
        rank: the numerical rank r of A.
    """

    problem: QPProblem
    x0: np.ndarray
    Z: np.ndarray
    residual: float
    rank: int

    def x(self, y: np.ndarray) -> np.ndarray:
        """The full decision vector x0 + Z y."""
        return self.x0 + self.Z @ y


def build_equality_qp(
    state: HandState,
    step: object,
    n: int,
    tasks: Sequence[Task],
    constraints: Sequence[Constraint],
    equalities: Sequence[EqualityConstraint],
) -> EqualityQP:
    """Assemble tasks, inequality and equality constraints over x (n entries).

    A constraint with a ``slack_block`` attribute names the block of x (in
    ``step.variables.blocks``) that holds its slack variables; the penalty
    ``slack_weight * ||s||^2`` of that block is added to the objective here.

    Raises:
        InvalidInput: a term's shape does not match n, or the bounds are empty.
    """
    P = np.zeros((n, n))
    q = np.zeros(n)
    for task in tasks:
        if not task.is_active(step):
            continue
        objective = task.compute_objective(state, step)
        P += objective.H
        q += objective.c
    rows_G, rows_h = [], []
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    for constraint in constraints:
        if not constraint.is_active(step):
            continue
        lin = constraint.compute(state, step)
        if lin.G.shape != (lin.n_rows, n):
            raise InvalidInput(f"{constraint!r}: G has shape {lin.G.shape}, expected (r, {n})")
        rows_G.append(lin.G)
        rows_h.append(lin.h)
        if lin.lb is not None:
            np.maximum(lb, lin.lb, out=lb)
        if lin.ub is not None:
            np.minimum(ub, lin.ub, out=ub)
        block_name = getattr(constraint, "slack_block", None)
        if block_name is not None:
            block = step.variables.blocks[block_name]  # type: ignore[attr-defined]
            index = np.arange(block.start, block.stop)
            P[index, index] += 2.0 * constraint.slack_weight
    if np.any(lb > ub):
        raise InvalidInput("hard variable bounds are empty (lb > ub)")
    rows_A, rows_b = [], []
    for equality in equalities:
        eq = equality.compute(state, step)
        if eq.A.shape != (eq.b.shape[0], n):
            raise InvalidInput(f"{equality!r}: A has shape {eq.A.shape}, expected (r, {n})")
        rows_A.append(eq.A)
        rows_b.append(eq.b)
    G = np.vstack(rows_G) if rows_G else np.zeros((0, n))
    h = np.concatenate(rows_h) if rows_h else np.zeros(0)
    A = np.vstack(rows_A) if rows_A else np.zeros((0, n))
    b = np.concatenate(rows_b) if rows_b else np.zeros(0)
    P = 0.5 * (P + P.T)
    return EqualityQP(QPProblem(P, q, G, h, lb, ub, n_u=n), LinearEquality(A, b))


@kernel
def eliminate(P, q, G, h, lb, ub, A, b):
    """The null-space reduction of the module, compiled: (P_y, q_y, G_y, h_y, lb_y,
    ub_y, x0, Z, residual, rank) for the QP (P, q, G, h, lb, ub) over x with A x = b
    (see :func:`eliminate_equalities`; A, b finite)."""
    n = q.shape[0]
    used = np.zeros(n, dtype=np.bool_)
    for r in range(A.shape[0]):
        for j in range(n):
            if A[r, j] != 0.0:
                used[j] = True
    used_idx = np.flatnonzero(used)
    free_idx = np.flatnonzero(~used)
    x0 = np.zeros(n)
    rank = 0
    k_used = 0
    Z_used = np.zeros((used_idx.shape[0], 0))
    if used_idx.shape[0] > 0:
        A_used = np.ascontiguousarray(A[:, used_idx])
        full_rank, x_used, Z_used = null_space(A_used, b, RANK_TOLERANCE)
        if full_rank:
            rank = A.shape[0]
        else:  # rank deficient: the SVD's rank and least-norm solution
            U, S, Vt = np.linalg.svd(A_used)
            if S.shape[0] > 0 and S[0] > 0:
                for value in S:
                    if value > RANK_TOLERANCE * S[0]:
                        rank += 1
            coefficients = (np.ascontiguousarray(U[:, :rank].T) @ b) / S[:rank]
            x_used = np.ascontiguousarray(Vt[:rank].T) @ coefficients
            Z_used = np.ascontiguousarray(Vt[rank:].T)
        x0[used_idx] = x_used
        k_used = Z_used.shape[1]
    k = k_used + free_idx.shape[0]
    Z = np.zeros((n, k))
    for a in range(used_idx.shape[0]):
        for c in range(k_used):
            Z[used_idx[a], c] = Z_used[a, c]
    for a in range(free_idx.shape[0]):
        Z[free_idx[a], k_used + a] = 1.0
    residual = 0.0
    if A.shape[0] > 0:
        residual = np.max(np.abs(A @ x0 - b))
    # Z = [Z_used 0; 0 I] (up to the order of x's entries): a product's columns of Z's
    # identity columns are the other factor's columns, copied; only Z's first k_used
    # columns go through the products P Z and G Z
    Z_u = np.ascontiguousarray(Z[:, :k_used])
    PZ = np.empty((n, k))
    PZ[:, :k_used] = P @ Z_u
    for a in range(free_idx.shape[0]):
        PZ[:, k_used + a] = P[:, free_idx[a]]
    P_y = Z.T @ PZ
    P_y = 0.5 * (P_y + P_y.T)
    q_y = Z.T @ (P @ x0 + q)
    lower = used_idx[np.isfinite(lb[used_idx])]
    upper = used_idx[np.isfinite(ub[used_idx])]
    r = G.shape[0]
    G_y = np.empty((r + lower.shape[0] + upper.shape[0], k))
    h_y = np.empty(G_y.shape[0])
    G_y[:r, :k_used] = G @ Z_u
    for a in range(free_idx.shape[0]):
        G_y[:r, k_used + a] = G[:, free_idx[a]]
    h_y[:r] = h - G @ x0
    for a in range(lower.shape[0]):
        G_y[r + a] = -Z[lower[a]]
        h_y[r + a] = x0[lower[a]] - lb[lower[a]]
    r += lower.shape[0]
    for a in range(upper.shape[0]):
        G_y[r + a] = Z[upper[a]]
        h_y[r + a] = ub[upper[a]] - x0[upper[a]]
    lb_y = np.full(k, -np.inf)
    ub_y = np.full(k, np.inf)
    lb_y[k_used:] = lb[free_idx]
    ub_y[k_used:] = ub[free_idx]
    return P_y, q_y, G_y, h_y, lb_y, ub_y, x0, Z, residual, rank


def eliminate_equalities(qp: EqualityQP) -> ReducedQP:
    """The QP in y = the null-space coordinates of A x = b (see the module), by
    :func:`eliminate`.

    Only the variables that appear in A are transformed: the others (slack variables,
    say) stay as they are, y's last entries, with their bounds kept as bounds.

    Raises:
        InvalidInput: A or b is not finite.
    """
    A, b = qp.equality
    p = qp.problem
    if not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise InvalidInput("the equality rows A x = b are not finite")
    P, q, G, h, lb, ub, x0, Z, residual, rank = eliminate(
        *(np.ascontiguousarray(a, dtype=float) for a in (p.P, p.q, p.G, p.h, p.lb, p.ub, A, b))
    )
    return ReducedQP(QPProblem(P, q, G, h, lb, ub, n_u=q.shape[0]), x0, Z, float(residual), rank)
