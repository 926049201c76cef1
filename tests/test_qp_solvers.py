"""QP assembly and backends: every installed backend agrees on two tables of problems
(random realistic states, and closed-loop steps recorded in MuJoCo)."""

from __future__ import annotations

import importlib.util
from dataclasses import replace

import numpy as np
import pytest
from qp_cases import random_case, tips_command

import handqp
from handqp.bench.configs import VARIANTS
from handqp.control.controller import make_controller
from handqp.control.qp_inner_map import QPInnerMap
from handqp.errors import NoSolutionFound, SolverNotFound
from handqp.rrc import sample_trajectory
from handqp.sim import SceneConfig, Simulator
from handqp.solvers import (
    QPProblem,
    QPWorkspace,
    available_backends,
    build_qp,
    get_backend,
    registry,
    solve_qp,
)

BACKENDS = available_backends()
N_PROBLEMS = 240
# proxsuite's real-time iteration cap (1e3) falls back on problems of both tables; at
# its eps_abs of 1e-9 one problem of each table needs more than 1e5 iterations, at 1e-8
# none (u within 1.4e-7 of DAQP's on the random table)
SETTINGS = {"proxsuite": {"max_iter": 100_000, "eps_abs": 1e-8}}
CLOSED_LOOP_SETTINGS = {"proxsuite": {"max_iter": 100_000, "eps_abs": 1e-8}}


def _problem_table() -> list[QPProblem]:
    """Random realistic TriFingerPro QPs, grasp on/off, commands large enough that
    torque limits, joint limits and friction rows become active."""
    hand = handqp.trifingerpro()
    qp = QPInnerMap(hand, horizon=0.05)  # a long horizon: more active joint rows and slack
    rng = np.random.default_rng(2021)
    problems = []
    for k in range(N_PROBLEMS):
        scale = (0.05, 0.3, 1.0, 3.0)[k % 4]
        state, command = random_case(hand, rng, grasp=k % 2 == 0, scale=scale, speed=1.0)
        contacts = qp.contact_map(state, command)
        problems.append(build_qp(state, command, qp.tasks, qp.constraints, contacts).copy())
    return problems


PROBLEMS = _problem_table()


def _reference(index: int) -> np.ndarray:
    return _REFERENCE[index]


# cold DAQP solves: the "daqp" backend under test warm-starts from the previous problem
_REFERENCE = [get_backend("daqp", warm_start=False).solve(p).x for p in PROBLEMS]


def test_problem_table_has_active_constraints():
    active_bounds = sum(
        bool(np.any(np.isclose(x[:9], p.lb[:9], atol=1e-9) | np.isclose(x[:9], p.ub[:9])))
        for p, x in zip(PROBLEMS, _REFERENCE, strict=True)
    )
    with_slack = sum(float(np.max(x[9:], initial=0.0)) > 1e-6 for x in _REFERENCE)
    active_rows = sum(
        bool(np.any(p.G @ x - p.h > -1e-9)) for p, x in zip(PROBLEMS, _REFERENCE, strict=True)
    )
    assert active_bounds >= N_PROBLEMS // 5
    assert active_rows >= N_PROBLEMS // 5
    assert with_slack >= 5
    assert any(p.n_rows > 2 * 9 for p in PROBLEMS)  # friction rows present


_TABLE_SCENE = SceneConfig(
    tip_friction=1.0,
    link_friction=1.0,
    boundary_friction=1.0,
    cube_inertia=None,
    motor_torque_limit=None,
)


def _closed_loop_table() -> list[QPProblem]:
    """QPs of two closed-loop QP-triangle episodes in MuJoCo (approach, squeeze, lift
    and carry): every 30th of the first 4500 steps with the real torque limits and the
    default (soft) friction rows, every 40th of the first 6000 with 60 % of the torque
    limits and nearly hard friction rows (where the limits and the slack bind)."""
    problems = []
    for variant, steps, every, weight in (
        ("nominal", 4500, 30, None),
        ("torque-0.6", 6000, 40, 1e2),
    ):
        # a fixed world for the table: every cube contact at friction 1.0, the URDF's
        # cube inertia, the hand's 0.397 N m limit
        hand = handqp.trifingerpro(tau_max=0.397 * VARIANTS[variant].torque_scale)
        options = {} if weight is None else {"friction_slack_weight": weight}
        controller = make_controller(hand, inner="qp", grasp="triangle", **options)
        sim = Simulator(hand, _TABLE_SCENE)
        observation = sim.reset()
        controller.reset(sample_trajectory(np.random.default_rng(3)))
        for k in range(steps):
            tau = controller.step(observation)
            if k % every == 0:
                problems.append(controller.inner.last_problem())
            observation = sim.step(tau)
    return problems


CLOSED_LOOP = _closed_loop_table()
_CLOSED_LOOP_REFERENCE = [get_backend("daqp", warm_start=False).solve(p) for p in CLOSED_LOOP]


def test_closed_loop_table_holds_grasps_and_active_constraints():
    assert len(CLOSED_LOOP) == 300 and all(r.found for r in _CLOSED_LOOP_REFERENCE)
    grasped = sum(p.n_rows > 2 * 9 for p in CLOSED_LOOP)
    active = sum(
        bool(np.any(p.G @ r.x - p.h > -1e-9) or np.any(np.isclose(r.u, p.ub[:9], atol=1e-9)))
        for p, r in zip(CLOSED_LOOP, _CLOSED_LOOP_REFERENCE, strict=True)
    )
    with_slack = sum(r.max_slack > 1e-6 for r in _CLOSED_LOOP_REFERENCE)
    assert grasped >= 150 and active >= 80 and with_slack >= 20, (grasped, active, with_slack)


@pytest.mark.parametrize("solver", BACKENDS)
def test_backends_agree_on_the_closed_loop_table(solver):
    backend = get_backend(solver, **CLOSED_LOOP_SETTINGS.get(solver, {}))
    worst = 0.0
    for index, problem in enumerate(CLOSED_LOOP):
        result = backend.solve(problem)
        assert result.found, f"{solver} problem {index}: {result.status}"
        reference = _CLOSED_LOOP_REFERENCE[index]
        worst = max(worst, float(np.max(np.abs(result.u - reference.u))))
        assert problem.max_violation(result.x) <= 1e-6
    assert worst <= 1e-6, f"{solver}: max |u - u_daqp| = {worst:.2e}"


@pytest.mark.parametrize("solver", BACKENDS)
def test_backends_agree_on_the_problem_table(solver):
    backend = get_backend(solver, **SETTINGS.get(solver, {}))  # one persistent object
    worst = 0.0
    for index, problem in enumerate(PROBLEMS):
        result = backend.solve(problem)
        assert result.found, f"{solver} problem {index}: {result.status}"
        reference = _reference(index)
        worst = max(worst, float(np.max(np.abs(result.u - reference[:9]))))
        assert result.max_slack == pytest.approx(float(np.max(reference[9:])), abs=1e-6)
        assert problem.max_violation(result.x) <= 1e-6
    assert worst <= 1e-6, f"{solver}: max |u - u_daqp| = {worst:.2e}"


def test_build_qp_layout_and_preallocation(pro):
    rng = np.random.default_rng(3)
    qp = QPInnerMap(pro)
    workspace = QPWorkspace()
    state, command = random_case(pro, rng, grasp=True)
    contacts = qp.contact_map(state, command)
    first = build_qp(state, command, qp.tasks, qp.constraints, contacts, workspace)
    assert first.n_u == 9 and first.n == 9 + 3 + 3  # u, joint slack, friction slack
    assert first.n_rows == 2 * 9 + 3 * (qp.friction_cone.n_faces + 2)
    assert sorted(first.slack_layout) == ["1:JointLimit", "2:FrictionCone"]
    assert np.all(first.lb[9:] == 0) and np.all(np.isinf(first.ub[9:]))
    np.testing.assert_allclose(first.P, first.P.T)
    state2, command2 = random_case(pro, rng, grasp=True)
    second = build_qp(state2, command2, qp.tasks, qp.constraints, contacts, workspace)
    assert second.P is first.P and second.G is first.G  # reused buffers
    off = build_qp(state2, random_case(pro, rng, grasp=False)[1], qp.tasks, qp.constraints)
    assert off.n == 12 and off.n_rows == 18


def test_unknown_solver_lists_valid_names():
    with pytest.raises(SolverNotFound, match="daqp") as info:
        get_backend("no_such_solver")
    assert "no_such_solver" in str(info.value)


def test_missing_solver_names_the_pip_command(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        registry.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "osqp" else real(name, *a),
    )
    with pytest.raises(SolverNotFound, match="pip install osqp"):
        get_backend("osqp")
    monkeypatch.setattr(registry, "_qpsolvers_installed", lambda: [])
    with pytest.raises(SolverNotFound, match="pip install highspy"):
        get_backend("highs")


def test_solve_qp_raises_with_the_problem_when_the_backend_fails(monkeypatch):
    backend = get_backend("daqp")
    monkeypatch.setattr(backend, "_daqp", None)  # any call now raises
    with pytest.raises(NoSolutionFound) as info:
        solve_qp(PROBLEMS[0], backend)
    assert info.value.problem is PROBLEMS[0]
    result = solve_qp(PROBLEMS[1], "daqp")
    assert result.found and result.solve_time >= 0 and result.iterations >= 0


def test_nan_solution_is_not_found(monkeypatch):
    backend = get_backend("daqp")
    real = backend._solve

    def nan_solve(problem):
        raw = real(problem)
        raw.x = np.full(problem.n, np.nan)
        return raw

    monkeypatch.setattr(backend, "_solve", nan_solve)
    result = backend.solve(PROBLEMS[0])
    assert not result.found and np.all(np.isnan(result.x))
    with pytest.raises(NoSolutionFound):
        solve_qp(PROBLEMS[0], backend)


@pytest.mark.skipif("proxsuite" not in BACKENDS, reason="proxsuite not installed")
def test_proxsuite_warm_start_detects_bad_warm_starts():
    from handqp.solvers.proxsuite_backend import ProxsuiteBackend

    backend = ProxsuiteBackend(warm_start=True, max_iter=100_000, eps_abs=1e-10)
    # problem 0 needs more than 1e5 iterations at 1e-10 even from a cold start
    for index, problem in enumerate(PROBLEMS[1:121], start=1):
        result = backend.solve(problem)
        assert result.found
        np.testing.assert_allclose(result.u, _reference(index)[:9], atol=1e-6)
    assert backend.cold_restarts > 0  # the table does contain bad warm starts


@pytest.mark.parametrize("friction_slack_weight", [1e5, 10.0])
@pytest.mark.parametrize("metric", ["cartesian", "joint"])
def test_block_assembly_equals_the_generic_build(pro, metric, friction_slack_weight):
    rng = np.random.default_rng(11)
    qp = QPInnerMap(
        pro, posture_weight=0.3, metric=metric, friction_slack_weight=friction_slack_weight
    )
    for k in range(40):
        state, command = random_case(pro, rng, grasp=k % 2 == 0, scale=1.0, speed=1.0)
        if k % 4 == 2:  # measured tip forces in the joint-limit rows
            command = replace(command, tip_forces=rng.normal(0.0, 2.0, (3, 3)))
        if k % 4 == 3:  # a measured contact torque
            command = replace(command, contact_torque=rng.normal(0.0, 0.2, pro.nv))
        contacts = qp.contact_map(state, command)
        generic = build_qp(state, command, qp.tasks, qp.constraints, contacts)
        found = None if contacts is None else (np.array(contacts.fingers), contacts.normals)
        measured = qp.joint_limit.external_torque(state, command)
        assert (measured is None) == (k % 4 < 2)
        block = qp.problem(state, command)
        assert found is None or len(found[0]) == 3
        assert block.slack_layout == generic.slack_layout
        for name in ("P", "q", "G", "h", "lb", "ub"):
            np.testing.assert_allclose(
                getattr(block, name), getattr(generic, name), rtol=1e-12, atol=1e-12, err_msg=name
            )


def test_block_assembly_equals_the_generic_build_at_a_singular_finger(pro):
    """A finger stretched toward its singularity while in contact: the contact map's
    variable damping (the smallest eigenvalue of J J^T) agrees to 1e-12."""
    qp = QPInnerMap(pro)
    q = pro.q_default.copy()
    damped = 0
    for bend in (0.0, 1e-4, 0.003, 0.01, 0.03):
        q[0:3] = bend
        state = pro.state(q)
        command = tips_command(state, grasp=True)
        normals = command.contact_normals
        J0 = state.tip_jacobians[0]
        damped += np.linalg.eigvalsh(J0 @ J0.T)[0] < 0.02**2  # the variable damping is on
        contacts = qp.contact_map(state, command)
        generic = build_qp(state, command, qp.tasks, qp.constraints, contacts)
        assert normals.shape == (3, 3)
        block = qp.problem(state, command)
        for name in ("P", "G", "h", "lb", "ub"):
            np.testing.assert_allclose(
                getattr(block, name), getattr(generic, name), rtol=1e-12, atol=1e-12, err_msg=name
            )
        # q holds J^T (J J^T + 1e-6 I)^-1 F, whose condition number here is ~1e5: the
        # two Cholesky codes agree to rounding times that
        np.testing.assert_allclose(block.q, generic.q, rtol=1e-10, atol=1e-10)
    assert damped >= 3


def test_daqp_failed_warm_start_is_repeated_cold():
    from handqp.solvers.daqp_backend import DaqpBackend

    backend = DaqpBackend()
    problem = PROBLEMS[1]
    assert backend.solve(problem).found  # sets up the shape's model

    class Failing:
        def update(self, **data):
            pass

        def solve(self):
            return np.zeros(problem.n), 0.0, -1, {}

    backend._models[(problem.n, problem.n_rows)] = Failing()
    result = backend.solve(problem)
    assert result.found and backend.cold_restarts == 1
    np.testing.assert_allclose(result.x, _reference(1), atol=1e-9)
    assert (problem.n, problem.n_rows) not in backend._models  # the failed state is dropped


def test_daqp_warm_updates_follow_hessian_changes():
    """The persistent model skips an unchanged Hessian; a changed one must reach DAQP."""
    from handqp.solvers.daqp_backend import DaqpBackend

    warm, cold = DaqpBackend(), DaqpBackend(warm_start=False)
    for index, problem in enumerate(PROBLEMS[:60]):
        changed = problem.copy()
        if index % 3 == 1:  # every third problem of a shape gets another Hessian
            changed.P[:9, :9] *= 4.0
        expected = cold.solve(changed)
        result = warm.solve(changed)
        assert result.found and expected.found
        np.testing.assert_allclose(result.x, expected.x, atol=1e-8)
