"""QPs that are hard for an active-set solver's tolerances, and a scaled KKT check.

The three problems are feasible (DAQP solves them), and a Goldfarb-Idnani solver with an
absolute violation tolerance of 1e-12 reports each of them infeasible: a variable fixed
by lb == ub with a far unconstrained minimiser (well and ill conditioned), and a
degenerate vertex (five rows in four variables, each loosened by 1e-13 from one point)
with a far unconstrained minimiser.
"""

from __future__ import annotations

import numpy as np

from handqp.solvers import QPProblem

INF = np.inf

EQUAL_BOUND = QPProblem(  # cond(P) 1.43, x[1] fixed, no rows
    P=np.array(
        [[2.189185521898329, -0.3545367363559006], [-0.3545367363559006, 2.679931344685958]]
    ),
    q=np.array([-725.3469895809449, 19866.292957454654]),
    G=np.zeros((0, 2)),
    h=np.zeros(0),
    lb=np.array([-INF, 1.283057839801488]),
    ub=np.array([INF, 1.283057839801488]),
    n_u=2,
)

EQUAL_BOUNDS_ILL_CONDITIONED = QPProblem(  # cond(P) 4.4e7, both variables fixed, no rows
    P=np.array(
        [[0.8765419750307454, -0.32896221396772685], [-0.32896221396772685, 0.1234580478223423]]
    ),
    q=np.array([0.747, -1.847]),
    G=np.zeros((0, 2)),
    h=np.zeros(0),
    lb=np.array([0.57, -0.056]),
    ub=np.array([0.57, -0.056]),
    n_u=2,
)

DEGENERATE_VERTEX = QPProblem(  # cond(P) 109, five rows through one point, no bounds
    P=np.array(
        [
            [0.09827334327334862, -0.03629580610590298, 0.10775474657730211, -0.08961783123921116],
            [-0.03629580610590298, 0.24756953182170074, -0.0829182915317056, 0.3117352010668837],
            [0.10775474657730211, -0.0829182915317056, 0.14272786119694364, -0.1630744736388393],
            [-0.08961783123921116, 0.3117352010668837, -0.1630744736388393, 0.5100450889356681],
        ]
    ),
    q=np.array([72.76116681177618, -7.412932743027506, -78.60450839024796, -6.225085065568018]),
    G=np.array(
        [
            [0.18659709334585828, 2.0541815201937275, -3.646788970974092, -1.4126965523330288],
            [1.147211906425654, 0.5040874410125911, 1.182303504201595, 0.16729001869773977],
            [-1.0288869309920683, -1.8110796991175564, 0.6272222982777997, 0.08729005328466384],
            [-0.47825783807091277, -0.14379119531872686, 1.959541342781036, 0.8465710235277639],
            [0.7642188532493716, -0.86241299712124, 0.7132731967368655, 0.8835496759894224],
        ]
    ),
    h=np.array(
        [
            -6.41327613713056,
            0.7592527522847273,
            1.7313025289340707,
            2.5675013319608135,
            3.4710854781451665,
        ]
    ),  # fmt: skip
    lb=np.full(4, -INF),
    ub=np.full(4, INF),
    n_u=4,
)

FALSE_INFEASIBLE = {
    "equal_bound": EQUAL_BOUND,
    "equal_bounds_ill_conditioned": EQUAL_BOUNDS_ILL_CONDITIONED,
    "degenerate_vertex": DEGENERATE_VERTEX,
}


def objective_scale(problem: QPProblem, x: np.ndarray) -> float:
    """The size of the terms of the objective at x, max(1, |q| |x|, |P| |x|^2) (inf
    norms): what a difference in x of relative size e changes it by, over e."""
    size = float(np.abs(x).max())
    return max(1.0, float(np.abs(problem.q).max()) * size, float(np.abs(problem.P).max()) * size**2)


def kkt_residuals(problem: QPProblem, x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """The four KKT residuals of (x, y), each scaled to be dimensionless.

    y holds the rows' multipliers, then the bounds' (> 0 at an upper bound, < 0 at a
    lower one). With the slack of row k, s_k = h_k - G_k x, and the size of its terms
    sigma_k = max(1, |h_k| + sum_a |G_ka x_a|) (for a bound: max(1, |bound| + |x_j|)):

    - stationarity: ||P x + q + G^T y_rows + y_bounds||_inf over the largest of 1,
      ||q||, ||P x||, ||G^T y_rows||, ||y_bounds|| (inf norms);
    - primal: the largest violation -s_k / sigma_k (0 when feasible);
    - dual: the most negative row multiplier over max(1, ||y||_inf);
    - complementarity: the largest |y_k s_k| / sigma_k over max(1, ||y||_inf) (for a
      bound, its multiplier times the slack of the bound it is at).
    """
    r = problem.n_rows
    rows, bounds = y[:r], y[r:]
    gradient = problem.P @ x + problem.q
    pushed = problem.G.T @ rows
    terms = (problem.q, gradient - problem.q, pushed, bounds)
    scale = max(1.0, *(float(np.max(np.abs(v), initial=0.0)) for v in terms))
    stationarity = float(np.max(np.abs(gradient + pushed + bounds))) / scale
    slack = problem.h - problem.G @ x
    size = np.maximum(1.0, np.abs(problem.h) + np.abs(problem.G * x).sum(axis=1))
    upper = np.where(np.isfinite(problem.ub), problem.ub, 0.0)
    lower = np.where(np.isfinite(problem.lb), problem.lb, 0.0)
    size_upper = np.maximum(1.0, np.abs(upper) + np.abs(x))
    size_lower = np.maximum(1.0, np.abs(lower) + np.abs(x))
    primal = max(
        float(np.max(-slack / size, initial=0.0)),
        float(np.max((x - problem.ub) / size_upper)),
        float(np.max((problem.lb - x) / size_lower)),
    )
    y_scale = max(1.0, float(np.max(np.abs(y), initial=0.0)))
    dual = float(np.max(-rows, initial=0.0)) / y_scale
    with np.errstate(invalid="ignore"):  # inf * 0 where a bound is infinite and idle
        at_upper = np.where(bounds > 0, bounds * np.abs(problem.ub - x) / size_upper, 0.0)
        at_lower = np.where(bounds < 0, -bounds * np.abs(x - problem.lb) / size_lower, 0.0)
    complementarity = (
        max(
            float(np.max(np.abs(rows * slack) / size, initial=0.0)),
            float(np.max(at_upper, initial=0.0)),
            float(np.max(at_lower, initial=0.0)),
        )
        / y_scale
    )
    return {
        "stationarity": stationarity,
        "primal": primal,
        "dual": dual,
        "complementarity": complementarity,
    }
