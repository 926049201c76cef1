r"""EqualityQP: a QP with equality rows, and its reduction to an inequality-only QP.

.. math::

    \min_x \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad A x = b, \quad G x \le h,
    \quad lb \le x \le ub.

:func:`build_equality_qp` assembles it from tasks (``compute_objective``), inequality
constraints (``compute``) and equality constraints (``compute``) over one decision
vector of n entries. :func:`eliminate_equalities` removes the equalities by the
null-space method: with the SVD :math:`A = U \Sigma V^T` of rank r,
:math:`x = x_0 + Z y`, :math:`x_0 = V_r \Sigma_r^{-1} U_r^T b` (the least-norm
solution) and Z the last n - r columns of V, the QP in y reads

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

from handqp.constraints.constraint import Constraint
from handqp.constraints.equality_constraint import EqualityConstraint, LinearEquality
from handqp.errors import InvalidInput
from handqp.solvers.qp_problem import QPProblem
from handqp.tasks.task import Task

if TYPE_CHECKING:
    from handqp.hand_state import HandState

__all__ = ["EqualityQP", "ReducedQP", "build_equality_qp", "eliminate_equalities"]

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


def eliminate_equalities(qp: EqualityQP) -> ReducedQP:
    """The QP in y = the null-space coordinates of A x = b (see the module).

    Only the variables that appear in A are transformed: the others (slack variables,
    say) stay as they are, y's last entries, with their bounds kept as bounds.

    Raises:
        InvalidInput: A or b is not finite.
    """
    A, b = qp.equality
    p = qp.problem
    n = p.q.shape[0]
    if not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise InvalidInput("the equality rows A x = b are not finite")
    in_A = np.any(A != 0.0, axis=0)
    used, free = np.flatnonzero(in_A), np.flatnonzero(~in_A)
    x0 = np.zeros(n)
    rank = 0
    if used.size:
        U, S, Vt = np.linalg.svd(A[:, used], full_matrices=True)
        rank = int(np.sum(S > RANK_TOLERANCE * S[0])) if S[0] > 0 else 0
        x0[used] = Vt[:rank].T @ ((U[:, :rank].T @ b) / S[:rank])
        Z_used = Vt[rank:].T
    else:
        Z_used = np.zeros((0, 0))
    k_used = Z_used.shape[1]
    Z = np.zeros((n, k_used + free.size))
    Z[used, :k_used] = Z_used
    Z[free, k_used + np.arange(free.size)] = 1.0
    residual = float(np.max(np.abs(A @ x0 - b))) if A.shape[0] else 0.0
    P = Z.T @ p.P @ Z
    P = 0.5 * (P + P.T)
    q = Z.T @ (p.P @ x0 + p.q)
    # bounds on the transformed variables become rows; the others stay bounds
    lower = used[np.isfinite(p.lb[used])]
    upper = used[np.isfinite(p.ub[used])]
    G = np.ascontiguousarray(np.vstack([p.G @ Z, -Z[lower], Z[upper]]))
    h = np.concatenate([p.h - p.G @ x0, x0[lower] - p.lb[lower], p.ub[upper] - x0[upper]])
    k = Z.shape[1]
    lb, ub = np.full(k, -np.inf), np.full(k, np.inf)
    lb[k_used:] = p.lb[free]
    ub[k_used:] = p.ub[free]
    reduced = QPProblem(P, q, G, h, lb, ub, n_u=k)
    return ReducedQP(reduced, x0, Z, residual, rank)
