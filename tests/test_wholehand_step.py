"""The compiled whole-hand step: the same QP as the term classes, the same plan as a
backend, its null-space kernel, and its failures."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import four_finger_hand
from test_wholehand import centred_grasp, in_limits

from handqp.control.inner_map import Status
from handqp.control.wholehand_inner_map import WholeHandInnerMap
from handqp.linalg import null_space
from handqp.rrc.world import JOINT_DAMPING
from handqp.solvers.equality_qp import build_equality_qp, eliminate
from handqp.solvers.goldfarb_idnani import GoldfarbIdnaniBackend


def moving_grasps(hand, count, seed=0):
    """Held states with joint velocities, cube motion and references, some at the floor."""
    rng = np.random.default_rng(seed)
    cases = []
    for k in range(count):
        q = hand.q_default + rng.normal(scale=0.1, size=hand.nv)
        dq = rng.normal(scale=0.5, size=hand.nv)
        fields = {
            "cube_velocity": rng.normal(scale=0.05, size=3),
            "cube_angular_velocity": rng.normal(scale=0.5, size=3),
            "acceleration": rng.normal(scale=0.5, size=3),
            "angular_acceleration": rng.normal(scale=1.0, size=3),
        }
        state, command = centred_grasp(hand, q, dq, squeeze=rng.uniform(0.5, 2.0), **fields)
        if k % 3 == 0:  # at the floor, pushed down: the table force is a variable
            centre = command.cube_position.copy()
            centre[2] = 0.0325
            command = command.__class__(
                **{**command.__dict__, "cube_position": centre,
                   "acceleration": np.array([0.1, 0.0, -0.3])}
            )  # fmt: skip
        cases.append((state, command))
    return cases


@pytest.mark.parametrize("which", ["pro", "four_finger"])
def test_compiled_qp_is_the_term_classes_qp(pro, which):
    """assemble_wholehand composes the kernels the tasks and constraints call: its QP
    equals build_equality_qp of those classes."""
    hand = pro if which == "pro" else four_finger_hand()
    inner = WholeHandInnerMap(hand, joint_damping=0.05, grasp_stiffness=50.0, grasp_damping=5.0)
    tables = set()
    for state, command in moving_grasps(hand, 12):
        step = inner.step_data(state, command)
        tables.add(step.variables.table)
        compiled = inner.problem(state, step)
        terms = build_equality_qp(
            state, step, step.variables.n, inner.tasks, inner.constraints, inner.equalities
        )
        for name in ("P", "q", "G", "h", "lb", "ub"):
            np.testing.assert_allclose(
                getattr(compiled.problem, name), getattr(terms.problem, name), atol=1e-12,
                err_msg=name,
            )  # fmt: skip
        np.testing.assert_allclose(compiled.equality.A, terms.equality.A, atol=1e-12)
        np.testing.assert_allclose(compiled.equality.b, terms.equality.b, atol=1e-12)
    assert tables == {True, False}


def test_compiled_step_plans_as_a_backend_does(pro):
    """The fused Goldfarb-Idnani step and daqp on the same reduced QP give the same
    torque and plan."""
    compiled = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
    assert isinstance(compiled.backend, GoldfarbIdnaniBackend)
    daqp = WholeHandInnerMap(pro, "daqp", joint_damping=JOINT_DAMPING)
    for state, command in moving_grasps(pro, 30, seed=1):
        a, b = compiled.torque(state, command), daqp.torque(state, command)
        assert a.status == b.status, (a.detail, b.detail)
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-7)
        for name, value in compiled.last_plan.items():
            np.testing.assert_allclose(value, daqp.last_plan[name], atol=1e-6, err_msg=name)
        assert in_limits(pro, a.tau)


def test_null_space_of_a_full_rank_matrix():
    rng = np.random.default_rng(0)
    for r, k in ((3, 8), (15, 24), (6, 6)):
        A = rng.normal(size=(r, k))
        b = rng.normal(size=r)
        ok, x0, Z = null_space(A, b, 1e-10)
        assert ok
        np.testing.assert_allclose(x0, np.linalg.pinv(A) @ b, atol=1e-10)
        assert Z.shape == (k, k - r)
        np.testing.assert_allclose(A @ Z, 0.0, atol=1e-10)
        np.testing.assert_allclose(Z.T @ Z, np.eye(k - r), atol=1e-10)


def test_rank_deficient_equalities_fall_back_to_the_svd():
    """A repeated row: the QR kernel reports it, eliminate still gives the least-norm
    x0 and a null-space basis of the right size."""
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 7))
    A[3] = A[1]
    b = A @ rng.normal(size=7)
    assert not null_space(A, b, 1e-10)[0]
    n = 7
    P, q = np.eye(n), np.zeros(n)
    G, h = np.zeros((0, n)), np.zeros(0)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    *_, x0, Z, residual, rank = eliminate(P, q, G, h, lb, ub, A, b)
    assert rank == 3 and residual < 1e-12
    np.testing.assert_allclose(x0, np.linalg.pinv(A) @ b, atol=1e-10)
    assert Z.shape == (7, 4)
    np.testing.assert_allclose(A @ Z, 0.0, atol=1e-10)


def test_a_failing_compiled_solve_falls_back(pro):
    """The solver stopped after one iteration: a fallback torque in the limits and a
    reason."""
    inner = WholeHandInnerMap(pro, GoldfarbIdnaniBackend(max_iter=1))
    # a squeeze above f_max: the three normal-force bounds become active
    state, command = centred_grasp(pro, pro.q_default, squeeze=10.0)
    result = inner.torque(state, command)
    assert result.status == Status.FALLBACK, result.detail
    assert "iteration limit" in result.detail
    assert in_limits(pro, result.tau)
    assert inner.last_plan is None
