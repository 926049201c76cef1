"""One status enumeration and one workspace layout for every compiled solve."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

import handqp
from handqp.control.pseudo_inverse import damped_command
from handqp.control.qp_inner_map import QPInnerMap
from handqp.solvers.goldfarb_idnani import solve_dense, workspace, workspace_size
from handqp.solvers.qp_step import solve_step
from handqp.solvers.status import SolveStatus

ROOT = Path(handqp.__file__).parent


def test_the_status_codes_are_defined_once():
    """No module but handqp.solvers.status binds a status name to an integer literal,
    and no comparison reads a status against an integer literal."""
    names = set(SolveStatus.__members__) | {"OPTIMAL", "UNCLIPPED"}
    found = []
    for path in ROOT.rglob("*.py"):
        if path.name == "status.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
                if type(node.value.value) is not int:
                    continue
                for target in node.targets:
                    if isinstance(target, ast.Name) and target.id in names:
                        found.append(f"{path.name}:{node.lineno} {target.id}")
            if isinstance(node, ast.Compare) and isinstance(node.left, ast.Name):
                literal = [c for c in node.comparators if isinstance(c, ast.Constant)]
                if "status" in node.left.id and any(type(c.value) is int for c in literal):
                    found.append(f"{path.name}:{node.lineno} {node.left.id} == literal")
    assert found == []


def test_every_kernel_reports_the_same_code_for_the_same_failure(pro):
    """A matrix that is not positive definite gives NOT_POSITIVE_DEFINITE from the
    dense solver (P) and from the seed's closed form (J J^T); a NaN force gives
    NOT_FINITE_INPUT from the fingertip QP's step."""
    indefinite = -np.eye(2)
    x = np.zeros(2)
    status = solve_dense(
        indefinite,
        np.zeros(2),
        np.zeros((0, 2)),
        np.zeros(0),
        np.full(2, -np.inf),
        np.full(2, np.inf),
        x,
        *workspace(2, 0),
    )[0]
    assert status == SolveStatus.NOT_POSITIVE_DEFINITE
    nv = pro.nv
    closed_form = damped_command(
        np.zeros((9, nv)),
        np.ones((3, 3)),
        np.zeros(nv),
        0.0,
        pro.tau_max,
        np.empty(nv),
        np.empty(2 * 81 + 9),
    )
    assert closed_form == SolveStatus.NOT_POSITIVE_DEFINITE
    state = pro.state(pro.q_default, np.zeros(nv))
    forces = np.full((3, 3), np.nan)
    settings = QPInnerMap(pro).default.compiled()
    answer = solve_step(
        settings,
        state.jacobian,
        state.M,
        state.h,
        state.q,
        state.dq,
        forces,
        np.zeros((0, 3)),
        np.zeros(nv),
        np.zeros(nv),
        np.empty(nv + 6),
        np.empty(nv),
    )
    assert answer[0] == SolveStatus.NOT_FINITE_INPUT
    assert len({int(s) for s in SolveStatus}) == len(SolveStatus)


def test_a_short_workspace_is_refused_not_overrun():
    """solve_dense checks its workspace against workspace_size (numba does not check
    bounds): one float or one int short gives INVALID_WORKSPACE with x untouched; the
    exact sizes solve."""
    rng = np.random.default_rng(0)
    n, r = 5, 7
    A = rng.normal(size=(n, n))
    P, q = A @ A.T + np.eye(n), rng.normal(size=n)
    G, h = rng.normal(size=(r, n)), rng.uniform(0.1, 1.0, r)
    lb, ub = np.full(n, -1.0), np.full(n, 1.0)
    floats, ints = workspace_size(n, r)
    work, iwork = workspace(n, r)
    assert (work.shape[0], iwork.shape[0]) == (floats, ints)
    for short_work, short_iwork in ((work[:-1], iwork), (work, iwork[:-1])):
        x = np.full(n, 7.0)
        status = solve_dense(P, q, G, h, lb, ub, x, short_work, short_iwork)[0]
        assert status == SolveStatus.INVALID_WORKSPACE
        assert np.all(x == 7.0)
    x = np.empty(n)
    assert solve_dense(P, q, G, h, lb, ub, x, np.empty(floats), iwork)[0] == SolveStatus.OK
    assert np.all(G @ x <= h + 1e-9) and np.all(np.abs(x) <= 1.0 + 1e-12)
