"""A user's tasks and constraints in the whole-hand QP: each changes the held step's plan
as its math says, checked against the QP written out in numpy and solved by another
solver (proxqp through qpsolvers, equalities kept as equalities); the compiled settings
are built once; a broken user term falls back and never raises."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from test_wholehand_step import moving_grasps

from handqp.constraints import Constraint
from handqp.constraints.constraint import LinearConstraint
from handqp.control.controller import make_controller
from handqp.control.inner_map import Status
from handqp.control.wholehand_inner_map import WholeHandInnerMap
from handqp.errors import InvalidInput
from handqp.rrc.world import JOINT_DAMPING
from handqp.solvers.equality_qp import build_equality_qp
from handqp.tasks import Task


class LevelCubeTask(Task):
    """w ||alpha||^2: the cube's angular acceleration toward zero."""

    def n_variables(self, state, step):
        return step.variables.n

    def compute_error(self, state, step, contacts=None):
        return np.zeros(3)

    def compute_jacobian(self, state, step, contacts=None):
        A = np.zeros((3, step.variables.n))
        A[:, step.variables.angular_acceleration] = np.eye(3)
        return A


class JointPostureTask(Task):
    """w ||ddq - (kp (q_ref - q) - kd dq)||^2 on the joint accelerations."""

    def __init__(self, q_ref, weight=1e-2, kp=100.0, kd=20.0):
        super().__init__(weight)
        self.q_ref, self.kp, self.kd = np.asarray(q_ref, dtype=float), kp, kd

    def n_variables(self, state, step):
        return step.variables.n

    def compute_error(self, state, step, contacts=None):
        return self.kp * (self.q_ref - state.q) - self.kd * state.dq

    def compute_jacobian(self, state, step, contacts=None):
        A = np.zeros((state.q.shape[0], step.variables.n))
        A[:, step.variables.ddq] = np.eye(state.q.shape[0])
        return A


class NormalForceLimit(Constraint):
    """n_i . f_i <= f_max [N] on finger i's normal force (soft: with one slack)."""

    def __init__(self, finger, f_max, soft=False, slack_weight=1e3):
        super().__init__(soft=soft, slack_weight=slack_weight)
        self.finger, self.f_max = finger, f_max

    def compute(self, state, step, contacts=None):
        G = np.zeros((1, step.variables.n))
        G[0, step.variables.force(self.finger)] = step.contact_normals[self.finger]
        if self.soft:
            return LinearConstraint(G, np.array([self.f_max]), slack_index=np.zeros(1), n_slack=1)
        return LinearConstraint(G, np.array([self.f_max]))


class JointAccelerationBound(Constraint):
    """ddq_j <= bound [rad/s^2], as a variable bound."""

    def __init__(self, joint, bound):
        super().__init__()
        self.joint, self.bound = joint, bound

    def compute(self, state, step, contacts=None):
        n = step.variables.n
        ub = np.full(n, np.inf)
        ub[self.joint] = self.bound
        return LinearConstraint(np.zeros((0, n)), np.zeros(0), ub=ub)


def reference_plan(inner, state, step, add):
    """The built-in QP of ``inner`` (no user term) with ``add(P, q, G, h, lb, ub)``'s
    numpy terms, solved with its equalities by proxqp: x."""
    qp = inner.problem(state, step)
    p = qp.problem
    P, q, G, h, lb, ub = add(p.P.copy(), p.q.copy(), p.G, p.h, p.lb.copy(), p.ub.copy())
    A, b = qp.equality.A, qp.equality.b
    if A.shape[1] < P.shape[0]:  # user slacks: no equality reads them
        A = np.hstack([A, np.zeros((A.shape[0], P.shape[0] - A.shape[1]))])
    x = qpsolvers.solve_qp(
        P, q, G, h, A, b, lb, ub, solver="proxqp", eps_abs=1e-11, eps_rel=0.0, max_iter=100000
    )
    assert x is not None
    return x


def normal_force(plan, command, i):
    n = command.contact_normals[i]
    return float(plan["forces"][i] @ (n / np.linalg.norm(n)))


@pytest.fixture(scope="module")
def grasps(pro):
    return moving_grasps(pro, 6, seed=3)


def test_level_cube_task_plans_as_the_written_out_qp(pro, grasps):
    """w ||alpha||^2 with w = 10 beside the built-in w_r ||alpha - alpha_ref||^2 (w_r =
    0.1): the plan equals the numpy QP's with 2 w I added on alpha, and alpha shrinks
    toward w_r / (w_r + w) alpha_ref."""
    w = 10.0
    base = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
    user = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING, tasks=[LevelCubeTask(w)])
    for state, command in grasps:
        assert base.torque(state, command).status is not Status.FALLBACK
        assert user.torque(state, command).status is not Status.FALLBACK
        step = base.step_data(state, command)
        alpha = step.variables.angular_acceleration

        def add(P, q, G, h, lb, ub, alpha=alpha):
            P[alpha, alpha] += 2.0 * w * np.eye(3)
            return P, q, G, h, lb, ub

        x = reference_plan(base, state, step, add)
        np.testing.assert_allclose(user.last_plan["angular_acceleration"], x[alpha], atol=1e-6)
        np.testing.assert_allclose(
            user.last_plan["forces"].ravel(), x[step.variables.forces], atol=1e-6
        )
        np.testing.assert_allclose(user.last_plan["ddq"], x[step.variables.ddq], atol=1e-5)
        ratio = 0.1 / (0.1 + w)
        planned = user.last_plan["angular_acceleration"]
        assert np.linalg.norm(planned) < 0.05 * np.linalg.norm(
            base.last_plan["angular_acceleration"]
        )
        np.testing.assert_allclose(planned, ratio * command.angular_acceleration, atol=0.02)


def test_joint_posture_task_plans_as_the_written_out_qp(pro, grasps):
    """w ||ddq - ddq*||^2 with ddq* = kp (q_ref - q) - kd dq: the numpy QP's plan, with
    2 w I and -2 w ddq* added on ddq."""
    task = JointPostureTask(pro.q_default, weight=1e-2)
    base = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
    user = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING, tasks=[task])
    for state, command in grasps[:3]:
        assert user.torque(state, command).status is not Status.FALLBACK
        step = base.step_data(state, command)
        ddq = step.variables.ddq
        target = task.kp * (task.q_ref - state.q) - task.kd * state.dq

        def add(P, q, G, h, lb, ub, ddq=ddq, target=target):
            P[ddq, ddq] += 2.0 * task.weight * np.eye(pro.nv)
            q[ddq] -= 2.0 * task.weight * target
            return P, q, G, h, lb, ub

        x = reference_plan(base, state, step, add)
        np.testing.assert_allclose(user.last_plan["ddq"], x[ddq], atol=1e-5)
        np.testing.assert_allclose(
            user.last_plan["forces"].ravel(), x[step.variables.forces], atol=1e-6
        )


@pytest.mark.parametrize("soft", [False, True])
def test_normal_force_limit_plans_as_the_written_out_qp(pro, grasps, soft):
    """n_0 . f_0 <= 0.8 N: where the built-in plan pushes harder, the user's plan
    presses with exactly 0.8 N (hard) or 0.8 N plus the slack s that minimises
    rho s^2 (soft), as the numpy QP with the row [n_0 on f_0] (and the slack column)
    solved by proxqp."""
    f_max = 0.8
    base = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
    user = WholeHandInnerMap(
        pro, joint_damping=JOINT_DAMPING, constraints=[NormalForceLimit(0, f_max, soft=soft)]
    )
    active = 0
    for state, command in grasps:
        result = user.torque(state, command)
        assert result.status is not Status.FALLBACK, result.detail
        base.torque(state, command)
        step = base.step_data(state, command)
        var = step.variables
        row = np.zeros(var.n)
        row[var.force(0)] = step.contact_normals[0]

        def add(P, q, G, h, lb, ub, row=row):
            if soft:  # one slack after x: G x - s <= h, s >= 0, rho s^2
                P = np.pad(P, ((0, 1), (0, 1)))
                P[-1, -1] = 2.0 * 1e3
                q, lb, ub = np.append(q, 0.0), np.append(lb, 0.0), np.append(ub, np.inf)
                G = np.vstack([np.pad(G, ((0, 0), (0, 1))), np.append(row, -1.0)])
            else:
                G = np.vstack([G, row])
            return P, q, G, np.append(h, f_max), lb, ub

        x = reference_plan(base, state, step, add)
        plan = user.last_plan
        np.testing.assert_allclose(plan["forces"].ravel(), x[var.forces], atol=1e-6)
        np.testing.assert_allclose(plan["ddq"], x[var.ddq], atol=1e-5)
        pressed = normal_force(plan, command, 0)
        if normal_force(base.last_plan, command, 0) > f_max + 1e-3:
            active += 1
            if soft:
                assert plan["terms_slack"].shape == (1,)
                assert pressed == pytest.approx(f_max + plan["terms_slack"][0], abs=1e-9)
                assert plan["terms_slack"][0] == pytest.approx(x[-1], abs=1e-6)
            else:
                assert pressed == pytest.approx(f_max, abs=1e-9)
        assert pressed <= f_max + (plan["terms_slack"][0] if soft else 0.0) + 1e-9
    assert active >= 3  # the limit binds on most of these grasps


def test_joint_acceleration_bound_plans_as_the_written_out_qp(pro, grasps):
    """ub on ddq_0 at half the built-in plan's (when positive) or a bound above it: the
    numpy QP with that bound, and ddq_0 at the bound when it binds."""
    for state, command in grasps[:3]:
        base = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
        base.torque(state, command)
        free = base.last_plan["ddq"][0]
        bound = 0.5 * free if free > 0 else 0.5 * free - 1.0
        user = WholeHandInnerMap(
            pro, joint_damping=JOINT_DAMPING, constraints=[JointAccelerationBound(0, bound)]
        )
        assert user.torque(state, command).status is not Status.FALLBACK
        step = base.step_data(state, command)

        def add(P, q, G, h, lb, ub, bound=bound):
            ub[0] = min(ub[0], bound)
            return P, q, G, h, lb, ub

        x = reference_plan(base, state, step, add)
        np.testing.assert_allclose(user.last_plan["ddq"], x[step.variables.ddq], atol=1e-5)
        assert user.last_plan["ddq"][0] == pytest.approx(bound, abs=1e-7)


def test_user_terms_are_the_term_classes_qp(pro, grasps):
    """problem() with a user task and a hard user constraint is build_equality_qp of
    the tasks and constraints properties (which list the user's after the built-in)."""
    user = WholeHandInnerMap(
        pro, tasks=[LevelCubeTask(2.0)], constraints=[NormalForceLimit(1, 0.9)]
    )
    assert isinstance(user.tasks[-1], LevelCubeTask)
    assert isinstance(user.constraints[-1], NormalForceLimit)
    for state, command in grasps[:3]:
        step = user.step_data(state, command)
        compiled = user.problem(state, step)
        terms = build_equality_qp(
            state, step, step.variables.n, user.tasks, user.constraints, user.equalities
        )
        for name in ("P", "q", "G", "h", "lb", "ub"):
            np.testing.assert_allclose(
                getattr(compiled.problem, name), getattr(terms.problem, name), atol=1e-12
            )
        np.testing.assert_allclose(compiled.equality.A, terms.equality.A, atol=1e-12)


def test_a_backend_plans_the_user_terms_as_the_compiled_step(pro, grasps):
    """daqp on the reduced QP of problem() and the compiled step with terms agree."""
    terms = {"tasks": [LevelCubeTask(1.0)], "constraints": [NormalForceLimit(0, 0.8, soft=True)]}
    compiled = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING, **terms)
    daqp = WholeHandInnerMap(pro, "daqp", joint_damping=JOINT_DAMPING, **terms)
    for state, command in grasps:
        a, b = compiled.torque(state, command), daqp.torque(state, command)
        assert a.status == b.status, (a.detail, b.detail)
        np.testing.assert_allclose(a.tau, b.tau, atol=1e-7)
        np.testing.assert_allclose(
            compiled.last_plan["terms_slack"], daqp.last_plan["terms_slack"], atol=1e-6
        )


def test_make_controller_passes_the_user_terms(pro):
    task, constraint = LevelCubeTask(1.0), NormalForceLimit(0, 1.0)
    controller = make_controller(
        pro, inner="wholehand", tasks=[task], constraints=[constraint], joint_damping=0.05
    )
    assert controller.inner.extra_tasks == (task,)
    assert controller.inner.extra_constraints == (constraint,)


def test_terms_must_be_tasks_and_constraints(pro):
    with pytest.raises(InvalidInput, match="Task"):
        WholeHandInnerMap(pro, tasks=[object()])
    with pytest.raises(InvalidInput, match="Constraint"):
        WholeHandInnerMap(pro, constraints=[LevelCubeTask()])


class _Raises(LevelCubeTask):
    def compute_error(self, state, step, contacts=None):
        raise RuntimeError("broken task")


class _WrongShape(LevelCubeTask):
    def compute_jacobian(self, state, step, contacts=None):
        return np.zeros((3, 4))


class _NotFinite(LevelCubeTask):
    def compute_error(self, state, step, contacts=None):
        return np.full(3, np.nan)


class _BadSlack(NormalForceLimit):
    def compute(self, state, step, contacts=None):
        G, h = super().compute(state, step)[:2]
        return LinearConstraint(G, h, slack_index=np.array([3]), n_slack=1)


class _Contradiction(Constraint):
    """ddq_0 <= -1 and ddq_0 >= 1, hard: infeasible."""

    def compute(self, state, step, contacts=None):
        G = np.zeros((2, step.variables.n))
        G[0, 0], G[1, 0] = 1.0, -1.0
        return LinearConstraint(G, np.array([-1.0, -1.0]))


@pytest.mark.parametrize(
    "terms",
    [
        {"tasks": [_Raises()]},
        {"tasks": [_WrongShape()]},
        {"tasks": [_NotFinite()]},
        {"constraints": [_BadSlack(0, 1.0)]},
        {"constraints": [_Contradiction()]},
    ],
)
def test_a_broken_user_term_falls_back(pro, grasps, terms):
    inner = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING, **terms)
    state, command = grasps[0]
    result = inner.torque(state, command)
    assert result.status is Status.FALLBACK and result.fallback
    assert "whole-hand QP" in result.detail
    assert np.isfinite(result.tau).all() and np.all(np.abs(result.tau) <= pro.tau_max + 1e-12)
    assert inner.stats["fallbacks"] == 1


def test_the_settings_are_built_once_and_again_on_a_change(pro, grasps):
    inner = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING)
    state, command = grasps[0]
    inner.torque(state, command)
    first = inner.compiled_settings()
    inner.torque(state, command)
    assert inner.compiled_settings() is first
    inner.squeeze_task.weight = 2e-3
    second = inner.compiled_settings()
    assert second is not first and inner.settings().squeeze_weight == 2e-3
    assert inner.compiled_settings() is second
    inner.squeeze_task.weight = 1  # an int: the compiled settings hold it as a float
    assert inner.torque(state, command).status is not Status.FALLBACK
    assert inner.compiled_settings() is not second
    third = inner.compiled_settings()
    # an array setting counts as changed when the attribute holds another array
    inner.torque_limit.tau_max = inner.torque_limit.tau_max.copy()
    fourth = inner.compiled_settings()
    assert fourth is not third and inner.compiled_settings() is fourth


def test_several_constraints_stack_in_order_with_their_own_slacks(pro, grasps):
    """Soft, hard, soft: the rows in order, the soft rows on slacks 0 and 1, each
    finger's normal force at most its cap plus its slack, as daqp plans it."""
    caps = (0.8, 0.9, 0.7)
    constraints = [
        NormalForceLimit(0, caps[0], soft=True, slack_weight=1e3),
        NormalForceLimit(1, caps[1]),
        NormalForceLimit(2, caps[2], soft=True, slack_weight=2e3),
    ]
    inner = WholeHandInnerMap(pro, joint_damping=JOINT_DAMPING, constraints=constraints)
    daqp = WholeHandInnerMap(pro, "daqp", joint_damping=JOINT_DAMPING, constraints=constraints)
    for state, command in grasps[:3]:
        step = inner.step_data(state, command)
        terms = inner.user_terms(state, step)
        np.testing.assert_array_equal(terms.slack_index, [0, -1, 1])
        np.testing.assert_array_equal(terms.slack_weights, [1e3, 2e3])
        np.testing.assert_array_equal(terms.h, caps)
        for i in range(3):
            np.testing.assert_array_equal(
                terms.G[i, step.variables.force(i)], step.contact_normals[i]
            )
        assert inner.torque(state, command).status is not Status.FALLBACK
        daqp.torque(state, command)
        plan = inner.last_plan
        slack = plan["terms_slack"]
        assert slack.shape == (2,) and np.all(slack >= -1e-12)
        np.testing.assert_allclose(slack, daqp.last_plan["terms_slack"], atol=1e-6)
        allowed = (caps[0] + slack[0], caps[1], caps[2] + slack[1])
        for i in range(3):
            assert normal_force(plan, command, i) <= allowed[i] + 1e-9
