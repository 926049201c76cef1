"""The compiled Goldfarb-Idnani solver and the QP step that calls it from compiled code."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from qp_cases import random_case

from handqp.control.qp_controller import QPInnerMap
from handqp.errors import InvalidInput
from handqp.solvers import QPProblem, get_backend
from handqp.solvers.goldfarb_idnani import (
    INFEASIBLE,
    ITERATION_LIMIT,
    NOT_FINITE,
    NOT_POSITIVE_DEFINITE,
    OPTIMAL,
    GoldfarbIdnaniBackend,
    solve_dense,
    workspace,
)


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
        assert status == OPTIMAL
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
    assert status == status2 == OPTIMAL
    np.testing.assert_allclose(x2, x, atol=1e-10)


def test_failures_have_a_status():
    one = np.eye(1)
    # x <= -1 and x >= 0: no point
    infeasible = QPProblem(one, np.zeros(1), one, -np.ones(1), np.zeros(1), np.full(1, np.inf), 1)
    assert _solve(infeasible)[0] == INFEASIBLE
    indefinite = replace(infeasible, P=-one, h=np.ones(1))
    assert _solve(indefinite)[0] == NOT_POSITIVE_DEFINITE
    dense_indefinite = replace(
        indefinite, P=np.array([[1.0, 2.0], [2.0, 1.0]]), q=np.zeros(2), G=np.zeros((1, 2)),
        lb=np.full(2, -np.inf), ub=np.full(2, np.inf),
    )  # fmt: skip
    assert _solve(dense_indefinite)[0] == NOT_POSITIVE_DEFINITE
    assert _solve(replace(infeasible, G=np.full((1, 1), np.nan)))[0] == NOT_FINITE
    assert _solve(replace(infeasible, lb=np.ones(1), ub=np.zeros(1)))[0] == NOT_FINITE
    assert _solve(replace(infeasible, q=np.full(1, np.inf)))[0] == NOT_FINITE
    wide = _random_qp(np.random.default_rng(6), 8, 30, diagonal=False)
    for row, bad in ((5, np.inf), (29, np.nan)):  # in a block of four rows, in the tail
        G = wide.G.copy()
        G[row, 2] = bad
        assert _solve(replace(wide, G=G))[0] == NOT_FINITE
    rng = np.random.default_rng(1)
    problem = _random_qp(rng, 8, 30, diagonal=True)
    status, iterations, *_ = _solve(problem)
    assert status == OPTIMAL and iterations >= 2
    assert _solve(problem, max_iter=1)[0] == ITERATION_LIMIT
    backend = GoldfarbIdnaniBackend()
    result = backend.solve(infeasible)
    assert not result.found and result.status == "infeasible" and np.all(np.isnan(result.x))


def test_bad_settings_raise():
    with pytest.raises(InvalidInput, match="tol"):
        GoldfarbIdnaniBackend(tol=0.0)
    for bad in (-1, 2.5, float("nan")):
        with pytest.raises(InvalidInput, match="max_iter"):
            GoldfarbIdnaniBackend(max_iter=bad)


def test_compiled_step_equals_the_general_path_bit_for_bit(pro):
    """QPInnerMap's compiled step (assembly, solve and clip in one call) against the
    same solver through the general path (BlockQP.prepare, build, backend.solve),
    which the step takes when the forces are not a float64 array."""
    rng = np.random.default_rng(21)
    fast, general = QPInnerMap(pro), QPInnerMap(pro)
    assert isinstance(fast.backend, GoldfarbIdnaniBackend)
    partial = compiled = 0
    for k in range(120):
        state, command = random_case(pro, rng, grasp=k % 3 != 0, scale=(0.3, 1.0, 3.0)[k % 3])
        command = replace(command, contact_torque=rng.normal(0.0, 0.1, pro.nv))
        if k % 5 == 4:  # one finger off the cube: another contact set
            normals = command.contact_normals.copy()
            normals[k % 3] = 0.0
            command = replace(command, contact_normals=normals)
            partial += command.grasp_held
        result = fast.torque(state, command)
        compiled += fast._last_raw is not None  # set by the compiled step only
        problem = fast.block.build(state).copy()
        expected = general.torque(state, replace(command, forces=command.forces.tolist()))
        assert not result.fallback and result.status == expected.status
        np.testing.assert_array_equal(result.tau, expected.tau)
        np.testing.assert_array_equal(fast.last_result.x, general.last_result.x)
        assert fast.last_result.iterations == general.last_result.iterations
        assert fast.last_result.max_slack == general.last_result.max_slack
        assert fast.last_result.objective == pytest.approx(problem.objective(fast.last_result.x))
        # the step's QP is the one the general path assembles
        np.testing.assert_array_equal(problem.G, general.block.build(state).G)
    assert partial > 0 and compiled == 120 - partial
    assert fast.stats == general.stats


def test_compiled_step_failures_fall_back_with_a_status(pro):
    rng = np.random.default_rng(4)
    state, command = random_case(pro, rng, grasp=True, scale=3.0)
    qp = QPInnerMap(pro, GoldfarbIdnaniBackend(max_iter=1))
    result = qp.torque(state, command)
    assert result.fallback and result.status == "fallback: goldfarb-idnani: iteration limit"
    assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
    assert not qp.last_result.found
    qp = QPInnerMap(pro)
    bad = command.forces.copy()
    bad[1, 2] = np.nan
    result = qp.torque(state, replace(command, forces=bad))
    assert result.fallback and result.status == "fallback: invalid command"
    torque = np.full(pro.nv, np.inf)
    result = qp.torque(state, replace(command, contact_torque=torque))
    assert result.fallback and "contact_torque" in result.status


def test_construction_loads_the_compiled_step(pro):
    """QPInnerMap compiles (or loads) its step when built, so that no control step,
    with or without a grasp, compiles a new specialisation."""
    from handqp.solvers.block_kernel import solve_step

    qp = QPInnerMap(pro)
    known = len(solve_step.signatures)
    assert known >= 1  # loaded by the constructor
    rng = np.random.default_rng(9)
    for grasp in (True, False):
        state, command = random_case(pro, rng, grasp=grasp)
        command = replace(command, contact_torque=np.zeros(pro.nv))
        qp.torque(state, command)
        assert qp._last_raw is not None  # the compiled step ran
    assert len(solve_step.signatures) == known


def test_compiled_step_declines_other_types_and_shapes(pro):
    """Forces of another dtype, order or shape leave the compiled step (its one type
    signature raises TypeError, its shape check declines) for the general path, which
    converts or names them; nothing compiles a new specialisation."""
    from handqp.solvers.block_kernel import solve_step

    rng = np.random.default_rng(5)
    state, command = random_case(pro, rng, grasp=True)
    command = replace(command, contact_torque=np.zeros(pro.nv))
    qp = QPInnerMap(pro)
    reference = qp.torque(state, command)
    assert qp._last_raw is not None
    for forces in (
        command.forces.astype(np.float32),
        np.asfortranarray(command.forces),
        command.forces.tolist(),
    ):
        result = qp.torque(state, replace(command, forces=forces))
        assert qp._last_raw is None  # the general path ran
        np.testing.assert_allclose(result.tau, reference.tau, rtol=0, atol=1e-6)
    result = qp.torque(state, replace(command, forces=np.zeros((pro.n_fingers, 4))))
    assert qp._last_raw is None
    assert result.fallback and result.status == "fallback: invalid command"
    result = qp.torque(state, replace(command, contact_torque=np.zeros(pro.nv + 1)))
    assert qp._last_raw is None and result.fallback and "contact_torque" in result.status
    assert np.all(np.abs(result.tau) <= pro.tau_max)
    assert solve_step.signatures == [solve_step.signatures[0]]


def test_setting_changes_reach_the_compiled_step(pro):
    """Tasks and constraints are read through handqp.revision: a weight, a slack
    weight, a friction coefficient or a posture weight set between two steps changes
    the compiled step's torque exactly as it changes the general path's."""
    rng = np.random.default_rng(9)
    fast, general = QPInnerMap(pro), QPInnerMap(pro)
    state, command = random_case(pro, rng, grasp=True, scale=1.0)
    command = replace(command, contact_torque=np.zeros(pro.nv))
    listed = replace(command, forces=command.forces.tolist())
    changes = [
        lambda qp: setattr(qp.fingertip_tasks[1], "weight", 4.0),
        lambda qp: setattr(qp.friction_cone, "friction", 0.3),
        lambda qp: setattr(qp.friction_cone, "slack_weight", 10.0),
        lambda qp: setattr(qp.posture_task, "weight", 0.5),
    ]
    fast.torque(state, command)
    before = fast.last_result.x
    for change in changes:
        change(fast)
        change(general)
        result = fast.torque(state, command)
        assert fast._last_raw is not None
        np.testing.assert_array_equal(result.tau, general.torque(state, listed).tau)
        np.testing.assert_array_equal(fast.last_result.x, general.last_result.x)
        assert not np.array_equal(fast.last_result.x, before)  # the change changed the QP
        before = fast.last_result.x


def test_revision_moves_with_public_settings_only():
    from handqp.revision import revision
    from handqp.tasks import DampingTask

    task = DampingTask(1.0)
    start = revision()
    task._cache = None
    assert revision() == start
    task.weight = 2.0
    assert revision() > start


def test_inertia_inverse_by_blocks_and_dense():
    """M^-1 per finger block (groups in any order) and, when fingers are coupled,
    by the dense factor; both equal numpy's inverse; not SPD gives False."""
    from handqp.solvers.block_kernel import _inertia_inverse

    rng = np.random.default_rng(2)
    group = np.array([1, 0, 2, 1, 0, 2, 1, 0], dtype=np.int64)
    M = np.zeros((8, 8))
    for g in range(3):
        joints = np.flatnonzero(group == g)
        A = rng.normal(size=(joints.size, joints.size))
        M[np.ix_(joints, joints)] = A @ A.T + 0.5 * np.eye(joints.size)
    out = np.empty((8, 8))
    work, joints = np.empty(3 * 64), np.empty(8, dtype=np.int64)
    assert _inertia_inverse(M, group, out, work, joints)
    np.testing.assert_allclose(out, np.linalg.inv(M), rtol=0, atol=1e-10)
    assert np.all(out[group[:, None] != group[None, :]] == 0.0)
    coupled = M.copy()
    coupled[0, 1] = coupled[1, 0] = 0.1
    assert _inertia_inverse(coupled, group, out, work, joints)
    np.testing.assert_allclose(out, np.linalg.inv(coupled), rtol=0, atol=1e-10)
    bad = M.copy()
    bad[3, 3] = -1.0
    assert not _inertia_inverse(bad, group, out, work, joints)


def test_inner_map_settings_switch_the_compiled_step(pro):
    """Setting the backend, closed_form_first or extra tasks of a QPInnerMap takes
    effect at the next step (the compiled step's plan is rebuilt); extra tasks and
    constraints are tuples, so no in-place change can go unseen."""
    from handqp.tasks import PostureTask

    rng = np.random.default_rng(3)
    state, command = random_case(pro, rng, grasp=True)
    command = replace(command, contact_torque=np.zeros(pro.nv))
    qp = QPInnerMap(pro)
    qp.torque(state, command)
    assert qp._last_raw is not None
    changes = [
        ("closed_form_first", True),
        ("backend", get_backend("daqp")),
        ("extra_tasks", [PostureTask(pro.q_default, weight=0.1)]),
    ]
    for name, value in changes:
        qp = QPInnerMap(pro)
        qp.torque(state, command)
        setattr(qp, name, value)
        result = qp.torque(state, command)
        assert qp._last_raw is None and not result.fallback  # the general path ran
    assert isinstance(qp.extra_tasks, tuple)
    with pytest.raises(AttributeError):
        qp.extra_tasks.append(None)
    qp.extra_tasks = ()
    qp.torque(state, command)
    assert qp._last_raw is not None


def test_coupling_tasks_send_grasp_steps_to_the_general_path(pro):
    """A contact-force task, or an object-wrench task with the cube known, couples the
    fingers in contact: those grasp steps leave the compiled step; steps without a
    grasp keep it."""
    rng = np.random.default_rng(12)
    state, command = random_case(pro, rng, grasp=True)
    command = replace(command, contact_torque=np.zeros(pro.nv))
    for kwargs in ({"contact_force_weight": 1e-3}, {"wrench_weight": 1.0}):
        qp = QPInnerMap(pro, **kwargs)
        result = qp.torque(state, command)
        assert qp._last_raw is None and not result.fallback
        qp.torque(state, replace(command, grasp_held=False))
        assert qp._last_raw is not None
    qp = QPInnerMap(pro, wrench_weight=1.0)
    qp.torque(state, replace(command, cube_position=None))
    assert qp._last_raw is not None  # no cube pose: the wrench task is off


@pytest.mark.parametrize("metric", ["joint", "cartesian"])
def test_separable_solve_is_the_dense_solve_bit_for_bit(pro, metric):
    """On the block layout (M block diagonal by finger) the finger-by-finger solve
    gives the dense solve's x and iterations bit for bit, with and without contacts,
    with active torque bounds, joint rows and friction rows, and a failed finger's
    status (here: infeasible) where the dense solve fails too."""
    from handqp.solvers.block_kernel import separable_size, solve_separable

    rng = np.random.default_rng(31)
    qp = QPInnerMap(pro, metric=metric, n_faces=4 if metric == "cartesian" else 8)
    n_rows = qp.friction_cone.n_faces + 2
    group = qp.block.joint_group
    work = np.empty(separable_size(pro.nv, n_rows)[0])
    iwork = np.empty(separable_size(pro.nv, n_rows)[1], dtype=np.int64)
    active = 0
    for k in range(120):
        state, command = random_case(pro, rng, grasp=k % 2 == 0, scale=1.5, speed=1.0)
        contacts = qp._contacts(command)
        qp.block.prepare(state, command.forces, contacts, None)
        problem = qp.block.build(state)
        if k % 10 == 9:  # an infeasible row: its finger's solve fails, as the dense one
            problem = problem.copy()
            problem.G[0, :] = 0.0
            problem.h[0] = -1.0
        fingers = np.zeros(0, np.int64) if contacts is None else contacts[0]
        n, r = problem.q.shape[0], problem.h.shape[0]
        arrays = (problem.P, problem.q, problem.G, problem.h, problem.lb, problem.ub)
        x_dense, x_split = np.empty(n), np.full(n, np.nan)
        dense = solve_dense(*arrays, x_dense, *workspace(n, r), 1e-12, 0)
        split = solve_separable(
            *arrays, x_split, group, fingers, pro.n_fingers, n_rows, work, iwork, 1e-12, 0
        )
        assert split[0] == dense[0]
        if dense[0] == OPTIMAL:
            assert np.array_equal(x_split, x_dense)
            assert split[1] == dense[1]
            assert split[2] == pytest.approx(dense[2], rel=1e-12, abs=1e-12)
            active += dense[1] > 0
        else:
            assert dense[0] == INFEASIBLE and np.isnan(split[2])
    assert active > 60


def test_compiled_step_solves_densely_when_the_inertia_couples_fingers(pro):
    """With M coupled between two fingers (entries the block path never sees on a
    fixed-base hand), the compiled step solves the whole QP at once and agrees with
    the general path, which takes M as given."""
    rng = np.random.default_rng(4)
    _, command = random_case(pro, rng, grasp=True, scale=1.0)
    command = replace(command, contact_torque=np.zeros(pro.nv))
    # near the upper limits and moving toward them: the joint-limit rows, which hold M,
    # are active
    state = pro.state(pro.q_max - 0.01, np.full(pro.nv, 2.0))
    M = state.M.copy()
    M[0, 3] = M[3, 0] = 0.2 * np.sqrt(M[0, 0] * M[3, 3])
    coupled = pro.state(state.q, state.dq)
    coupled.M[:] = M  # the state's own flat array: the compiled step reads it
    fast, general = QPInnerMap(pro), QPInnerMap(pro, block_structure=False)
    tau = fast.torque(coupled, command).tau
    assert fast._last_raw is not None  # the compiled step took it
    np.testing.assert_allclose(tau, general.torque(coupled, command).tau, rtol=0, atol=1e-9)
    assert not np.allclose(tau, fast.torque(state, command).tau, atol=1e-6)  # M mattered
