"""The Goldfarb-Idnani solver on degenerate and ill-conditioned QPs: equal bounds,
duplicate and opposite rows, degenerate vertices, far unconstrained minimisers, against
a KKT check and against DAQP."""

from __future__ import annotations

import daqp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from solver_cases import FALSE_INFEASIBLE, kkt_residuals, objective_scale

from handqp.solvers import QPProblem
from handqp.solvers.goldfarb_idnani import (
    GoldfarbIdnaniBackend,
    solve_dense,
    solve_dense_duals,
    workspace,
)
from handqp.solvers.status import SolveStatus


def _solve(problem: QPProblem, tol: float = 1e-10) -> tuple[int, np.ndarray, np.ndarray, float]:
    n, r = problem.n, problem.n_rows
    x, y = np.full(n, np.nan), np.full(r + n, np.nan)
    status, _, objective = solve_dense_duals(
        problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub, x, y,
        *workspace(n, r), tol, 0,
    )  # fmt: skip
    return status, x, y, objective


def _daqp(problem: QPProblem) -> tuple[int, np.ndarray, float]:
    """DAQP at its default settings: (exitflag, x, the objective at x)."""
    n = problem.n
    upper = np.concatenate([problem.ub, problem.h])
    lower = np.concatenate([problem.lb, np.full(problem.n_rows, -np.inf)])
    G = np.ascontiguousarray(problem.G)
    x, _, exitflag, _ = daqp.solve(problem.P, problem.q, G, upper, lower)
    x = np.asarray(x, dtype=float).reshape(n)
    return exitflag, x, problem.objective(x) if exitflag == 1 else np.nan


@pytest.mark.parametrize("name", sorted(FALSE_INFEASIBLE))
def test_false_infeasible_reproducers_solve_to_kkt_residuals_of_1e_9(name):
    problem = FALSE_INFEASIBLE[name]
    status, x, y, objective = _solve(problem)
    assert status == SolveStatus.OK
    residuals = kkt_residuals(problem, x, y)
    assert max(residuals.values()) <= 1e-9, residuals
    exitflag, x_daqp, objective_daqp = _daqp(problem)
    assert exitflag == 1
    np.testing.assert_allclose(x, x_daqp, rtol=0, atol=1e-9 * max(1.0, np.abs(x_daqp).max()))
    assert abs(objective - objective_daqp) <= 1e-9 * objective_scale(problem, x_daqp)
    assert GoldfarbIdnaniBackend().solve(problem).found
    # the same x without the multipliers
    x_plain = np.empty(problem.n)
    arrays = (problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub)
    assert solve_dense(*arrays, x_plain, *workspace(problem.n, problem.n_rows))[0] == SolveStatus.OK
    np.testing.assert_array_equal(x_plain, x)


def test_fixed_variables_hold_exactly_with_a_multiplier_of_either_sign():
    """lb == ub (or within tol (|lb| + |ub|)) is an equality: x_j is the bound exactly,
    its multiplier pushes whichever way the gradient needs; an interval wider than that
    is two bounds again, and lb > ub beyond it is an error."""
    P = np.diag([1.0, 2.0, 3.0])
    q = np.array([-100.0, 100.0, 1.0])  # pulls x0 up, x1 down
    G, h = np.ones((1, 3)), np.array([1e3])
    lb = np.array([0.5, 0.25, -np.inf])
    ub = np.array([0.5, 0.25 * (1 + 1e-12), np.inf])
    problem = QPProblem(P, q, G, h, lb, ub, n_u=3)
    status, x, y, _ = _solve(problem)
    assert status == SolveStatus.OK
    assert x[0] == 0.5 and lb[1] <= x[1] <= ub[1]
    assert y[1] > 0 and y[2] < 0  # at the "upper" side of x0, the "lower" side of x1
    assert max(kkt_residuals(problem, x, y).values()) <= 1e-12
    wide = QPProblem(P, q, G, h, lb, np.array([0.5 + 1e-6, 0.25, np.inf]), n_u=3)
    status, x, y, _ = _solve(wide)
    assert status == SolveStatus.OK and x[0] == 0.5 + 1e-6 and y[1] > 0
    crossed = QPProblem(P, q, G, h, lb, np.array([0.5 - 1e-6, 0.25, np.inf]), n_u=3)
    assert _solve(crossed)[0] == SolveStatus.NOT_FINITE


def test_opposite_rows_are_an_equality_and_a_gap_between_them_is_infeasible():
    """g x <= b and -g x <= -b (an equality written as two rows, each dependent on the
    other once active) with a far unconstrained minimiser: optimal on the plane; with
    the second row moved by 1e-6 of b past the first, infeasible."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 5))
    P = A @ A.T + 1e-3 * np.eye(5)
    q = 1e4 * rng.normal(size=5)
    g = rng.normal(size=(1, 5))
    G = np.vstack([g, -g, 2.0 * g, rng.normal(size=(2, 5))])  # and a duplicate, scaled
    h = np.array([1.0, -1.0, 2.0, 3.0, 3.0])
    free = np.full(5, np.inf)
    problem = QPProblem(P, q, G, h, -free, free, n_u=5)
    status, x, y, _ = _solve(problem)
    assert status == SolveStatus.OK
    assert g @ x == pytest.approx(1.0, rel=1e-12)
    assert max(kkt_residuals(problem, x, y).values()) <= 1e-9
    assert _daqp(problem)[0] == 1
    for gap in (1e-6, 1e-3):  # DAQP's default primal tolerance is 1e-6 (absolute)
        apart = QPProblem(P, q, G, h - np.array([0.0, gap, 0.0, 0.0, 0.0]), -free, free, n_u=5)
        assert _solve(apart)[0] == SolveStatus.INFEASIBLE
    assert _daqp(apart)[0] == -1


@st.composite
def _problems(draw):
    """A strictly convex QP built around a point x0, so that it is feasible unless an
    infeasible pair of rows is added: condition number 1 to 1e8, unconstrained minimiser
    up to 1e4 x0's size away, fixed variables (lb == ub == x0_j), rows through x0 (a
    degenerate vertex), duplicate (scaled) rows, opposite rows (an equality)."""
    n = draw(st.integers(1, 8))
    r = draw(st.integers(0, 12))
    log_cond = draw(st.floats(0.0, 8.0))
    log_q = draw(st.floats(-1.0, 4.0))
    n_fixed = draw(st.integers(0, n))
    n_tight = draw(st.integers(0, r))
    n_duplicates = draw(st.integers(0, 3))
    opposite = draw(st.booleans())
    infeasible = draw(st.integers(0, 4)) == 0
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    eigenvalues = np.geomspace(1.0, 10.0**log_cond, n) * 10.0 ** rng.uniform(-3, 2)
    P = (Q * eigenvalues) @ Q.T
    P = 0.5 * (P + P.T)
    x0 = rng.normal(size=n)
    q = rng.normal(size=n) * 10.0**log_q
    G = rng.normal(size=(r, n))
    h = G @ x0 + np.where(np.arange(r) < n_tight, 0.0, rng.uniform(0.0, 1.0, r))
    lb = np.where(rng.random(n) < 0.5, -np.inf, x0 - rng.uniform(0.0, 1.0, n))
    ub = np.where(rng.random(n) < 0.5, np.inf, x0 + rng.uniform(0.0, 1.0, n))
    fixed = rng.permutation(n)[:n_fixed]
    lb[fixed] = ub[fixed] = x0[fixed]
    if r and n_duplicates:
        k = rng.integers(0, r, n_duplicates)
        scale = rng.uniform(0.5, 2.0, n_duplicates)
        G = np.vstack([G, G[k] * scale[:, None]])
        h = np.concatenate([h, h[k] * scale])
    if r and opposite:
        G = np.vstack([G, -G[0]])
        h[0] = G[0] @ x0
        h = np.append(h, -h[0])
    if infeasible:
        g = rng.normal(size=n)
        gap = rng.uniform(1e-3, 1.0) * (1.0 + abs(g @ x0))
        G = np.vstack([G, g, -g])
        h = np.concatenate([h, [g @ x0, -(g @ x0) - gap]])
    return QPProblem(P, q, G, h, lb, ub, n_u=n), not infeasible, float(np.linalg.cond(P))


@settings(
    max_examples=400,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(_problems())
def test_random_qps_agree_with_daqp_on_status_and_solution(case):
    """Status equal to DAQP's (default settings) and to the construction's. Both
    optimal: equal to DAQP's tolerance (primal 1e-6), objectives to 1e-6 of the
    objective's scale (tests/solver_cases.py) and, where cond(P) <= 1e4, x to 1e-6 of
    its size; and the KKT residuals of handqp's answer at most max(1e-9, 1e-15 cond(P))
    (at 1e8: 1e-7)."""
    problem, feasible, cond = case
    status, x, y, objective = _solve(problem)
    exitflag, x_daqp, objective_daqp = _daqp(problem)
    assert status == (SolveStatus.OK if feasible else SolveStatus.INFEASIBLE)
    assert exitflag == (1 if feasible else -1)
    if not feasible:
        return
    assert abs(objective - objective_daqp) <= 1e-6 * objective_scale(problem, x_daqp)
    if cond <= 1e4:
        size = max(1.0, float(np.abs(x_daqp).max()))
        np.testing.assert_allclose(x, x_daqp, rtol=0, atol=1e-6 * size)
    residuals = kkt_residuals(problem, x, y)
    assert max(residuals.values()) <= max(1e-9, 1e-15 * cond), residuals


def test_a_tighter_parallel_row_replaces_the_active_one():
    """A violated row parallel to an active one (c_p = c_i / 2, a positive dual step)
    really cuts the face: the dual step drops the active row and adds the tighter one,
    whose multiplier carries the whole push. (The looser row is added first: its raw
    violation, 9, is the larger; the tighter one's is 4.625.)"""
    P = np.eye(3)
    q = np.array([-10.0, 0.0, 0.0])  # minimiser at x0 = 10
    g = np.array([[1.0, 0.0, 0.0]])
    G = np.vstack([g, 0.5 * g, np.array([[0.0, 1.0, 1.0]])])
    h = np.array([1.0, 0.375, 5.0])  # x0 <= 1, then x0 <= 0.75
    free = np.full(3, np.inf)
    problem = QPProblem(P, q, G, h, -free, free, n_u=3)
    x, y = np.empty(3), np.empty(6)
    status, iterations, _ = solve_dense_duals(P, q, G, h, -free, free, x, y, *workspace(3, 3))
    assert status == SolveStatus.OK and iterations == 3  # add row 0, drop it, add row 1
    np.testing.assert_allclose(x, [0.75, 0.0, 0.0], rtol=0, atol=1e-15)
    assert y[0] == 0.0 and y[1] == pytest.approx(9.25 / 0.5, rel=1e-14) and y[2] == 0.0
    assert max(kkt_residuals(problem, x, y).values()) <= 1e-15
