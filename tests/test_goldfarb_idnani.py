"""The compiled Goldfarb-Idnani solver and the QP step that calls it from compiled code."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from handqp.errors import InvalidInput
from handqp.solvers import QPProblem, get_backend
from handqp.solvers.goldfarb_idnani import (
    GoldfarbIdnaniBackend,
    solve_dense,
    workspace,
)
from handqp.solvers.status import SolveStatus


def _random_qp(rng: np.random.Generator, n: int, r: int, diagonal: bool) -> QPProblem:
    """A strictly convex QP whose feasible set holds a known point (x0), with rows
    that cut the unconstrained minimiser away and some infinite bounds."""
    if diagonal:
        P = np.diag(rng.uniform(0.1, 10.0, n))
    else:
        A = rng.normal(size=(n, n))
        P = A @ A.T + 0.1 * np.eye(n)
    q = rng.normal(0.0, 3.0, n)
    G = rng.normal(size=(r, n))
    x0 = rng.normal(0.0, 0.3, n)
    h = G @ x0 + rng.uniform(0.0, 0.5, r)
    lb = np.where(rng.random(n) < 0.3, -np.inf, x0 - rng.uniform(0.0, 1.0, n))
    ub = np.where(rng.random(n) < 0.3, np.inf, x0 + rng.uniform(0.0, 1.0, n))
    return QPProblem(P, q, G, h, lb, ub, n_u=n)


def _solve(problem: QPProblem, **kw) -> tuple[int, int, float, np.ndarray]:
    x = np.empty(problem.n)
    work, iwork = workspace(problem.n, problem.n_rows)
    status, iterations, objective = solve_dense(
        problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub, x, work, iwork,
        kw.get("tol", 1e-12), kw.get("max_iter", 0),
    )  # fmt: skip
    return status, iterations, objective, x


@pytest.mark.parametrize("diagonal", [True, False], ids=["diagonal", "dense"])
def test_random_qps_match_daqp_and_satisfy_the_kkt_conditions(diagonal):
    rng = np.random.default_rng(5)
    daqp = get_backend("daqp", warm_start=False)
    active_total = 0
    for _ in range(100):
        problem = _random_qp(rng, int(rng.integers(2, 16)), int(rng.integers(0, 40)), diagonal)
        status, iterations, objective, x = _solve(problem)
        assert status == SolveStatus.OK
        reference = daqp.solve(problem)
        assert reference.found
        np.testing.assert_allclose(x, reference.x, atol=1e-8)
        assert objective == pytest.approx(problem.objective(x), rel=1e-10, abs=1e-12)
        assert problem.max_violation(x) <= 1e-10
        # KKT: P x + q = -A^T lambda with lambda >= 0 on the active rows and bounds only
        rows = np.flatnonzero(problem.G @ x - problem.h > -1e-9)
        upper = np.flatnonzero(x - problem.ub > -1e-9)
        lower = np.flatnonzero(problem.lb - x > -1e-9)
        normals = np.vstack([problem.G[rows], np.eye(problem.n)[upper], -np.eye(problem.n)[lower]])
        gradient = problem.P @ x + problem.q
        if normals.shape[0]:
            multipliers = np.linalg.lstsq(normals.T, -gradient, rcond=None)[0]
            assert np.all(multipliers >= -1e-7)
            gradient = gradient + normals.T @ multipliers
        assert np.max(np.abs(gradient)) <= 1e-7
        active_total += normals.shape[0]
        assert iterations >= normals.shape[0]  # every active constraint was added once
    assert active_total > 200  # the table exercises the active set


def test_duplicate_rows_are_harmless():
    rng = np.random.default_rng(8)
    problem = _random_qp(rng, 6, 10, diagonal=False)
    doubled = replace(
        problem, G=np.vstack([problem.G, problem.G]), h=np.concatenate([problem.h] * 2)
    )
    status, _, objective, x = _solve(problem)
    status2, _, objective2, x2 = _solve(doubled)
    assert status == status2 == SolveStatus.OK
    np.testing.assert_allclose(x2, x, atol=1e-10)


def test_failures_have_a_status():
    one = np.eye(1)
    # x <= -1 and x >= 0: no point
    infeasible = QPProblem(one, np.zeros(1), one, -np.ones(1), np.zeros(1), np.full(1, np.inf), 1)
    assert _solve(infeasible)[0] == SolveStatus.INFEASIBLE
    indefinite = replace(infeasible, P=-one, h=np.ones(1))
    assert _solve(indefinite)[0] == SolveStatus.NOT_POSITIVE_DEFINITE
    dense_indefinite = replace(
        indefinite, P=np.array([[1.0, 2.0], [2.0, 1.0]]), q=np.zeros(2), G=np.zeros((1, 2)),
        lb=np.full(2, -np.inf), ub=np.full(2, np.inf),
    )  # fmt: skip
    assert _solve(dense_indefinite)[0] == SolveStatus.NOT_POSITIVE_DEFINITE
    assert _solve(replace(infeasible, G=np.full((1, 1), np.nan)))[0] == SolveStatus.NOT_FINITE
    assert _solve(replace(infeasible, lb=np.ones(1), ub=np.zeros(1)))[0] == SolveStatus.NOT_FINITE
    assert _solve(replace(infeasible, q=np.full(1, np.inf)))[0] == SolveStatus.NOT_FINITE
    wide = _random_qp(np.random.default_rng(6), 8, 30, diagonal=False)
    for row, bad in ((5, np.inf), (29, np.nan)):  # in a block of four rows, in the tail
        G = wide.G.copy()
        G[row, 2] = bad
        assert _solve(replace(wide, G=G))[0] == SolveStatus.NOT_FINITE
    rng = np.random.default_rng(1)
    problem = _random_qp(rng, 8, 30, diagonal=True)
    status, iterations, *_ = _solve(problem)
    assert status == SolveStatus.OK and iterations >= 2
    assert _solve(problem, max_iter=1)[0] == SolveStatus.ITERATION_LIMIT
    backend = GoldfarbIdnaniBackend()
    result = backend.solve(infeasible)
    assert not result.found and result.status == "infeasible" and np.all(np.isnan(result.x))


def test_bad_settings_raise():
    with pytest.raises(InvalidInput, match="tol"):
        GoldfarbIdnaniBackend(tol=0.0)
    for bad in (-1, 2.5, float("nan")):
        with pytest.raises(InvalidInput, match="max_iter"):
            GoldfarbIdnaniBackend(max_iter=bad)
