"""The QP step composes the kernels of its tasks and constraints: checked against the
readable route (build_qp of the class methods) and against the terms' own math."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import Status
from handqp.control.qp_inner_map import QPInnerMap
from handqp.solvers import qp_step
from handqp.solvers.qp_step import StepInputs, solve_step
from handqp.solvers.status import SolveStatus
from handqp.tasks.task import Task


def _cases(hand, rng, n=12):
    """(state, command) pairs around the default pose, half of them with a grasp."""
    out = []
    for k in range(n):
        q = np.clip(hand.q_default + rng.normal(0, 0.2, hand.nv), hand.q_min, hand.q_max)
        dq = rng.normal(0, 0.5, hand.nv)
        state = hand.state(q, dq)
        tips = state.tip_positions
        centre = tips.mean(axis=0)
        normals = centre - tips
        forces = 0.18 * normals / np.linalg.norm(normals) + rng.normal(0, 0.05, 3)
        out.append(
            (
                state,
                CartesianCommand(
                    forces=forces,
                    grasp_held=k % 2 == 1,
                    contact_normals=normals,
                    cube_position=centre,
                    contact_torque=rng.normal(0, 0.05, hand.nv),
                ),
            )
        )
    return out


class JointTorqueTask(Task):
    """w (u_j - target)^2: pulls one joint's torque offset toward a target [N m]."""

    def __init__(self, joint: int, target: float, weight: float) -> None:
        super().__init__(weight)
        self.joint, self.target = joint, target

    def compute_error(self, state, command, contacts=None):
        return np.array([self.target])

    def compute_jacobian(self, state, command, contacts=None):
        row = np.zeros((1, state.q.shape[0]))
        row[0, self.joint] = 1.0
        return row


class JointTorqueCap(Constraint):
    """u_j <= cap [N m], hard or soft."""

    def __init__(self, joint: int, cap: float, soft: bool = False) -> None:
        super().__init__(soft=soft, slack_weight=1e3)
        self.joint, self.cap = joint, cap

    def compute(self, state, command, contacts=None):
        G = np.zeros((1, state.q.shape[0]))
        G[0, self.joint] = 1.0
        if self.soft:
            return LinearConstraint(
                G, np.array([self.cap]), slack_index=np.zeros(1, int), n_slack=1
            )
        return LinearConstraint(G, np.array([self.cap]))


@pytest.mark.parametrize("solver", ["goldfarb-idnani", "daqp"])
@pytest.mark.parametrize("metric", ["joint", "cartesian"])
def test_composed_step_equals_build_qp_of_the_class_methods(pro, solver, metric):
    """The kernels composed in the compiled step give the QP (and torque) of build_qp
    over the same tasks' and constraints' class methods, to 1e-9 relative."""
    kwargs = dict(metric=metric, posture_weight=0.01)
    fast = QPInnerMap(pro, solver, **kwargs)
    readable = QPInnerMap(pro, solver, block_structure=False, **kwargs)
    for state, command in _cases(pro, np.random.default_rng(1)):
        a = fast.torque(state, command)
        b = readable.torque(state, command)
        assert a.status == b.status and not a.fallback
        np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(
            fast.last_result.x, readable.last_result.x, rtol=1e-8, atol=1e-10
        )


def test_user_task_composes_into_the_step_and_moves_the_solution(pro):
    """A task added through the public API enters the same step: the torque equals the
    readable route's, and a heavy task on joint 2 brings u_2 to its target while the
    other joints keep the default solution (the fingers share no joint)."""
    target = 0.05
    task = JointTorqueTask(2, target, weight=1e6)
    fast = QPInnerMap(pro, tasks=[task])
    readable = QPInnerMap(pro, tasks=[task], block_structure=False)
    plain = QPInnerMap(pro)
    state = pro.state(pro.q_default, np.zeros(pro.nv))
    command = CartesianCommand(forces=np.full((3, 3), 0.01))
    a = fast.torque(state, command)
    np.testing.assert_allclose(a.tau, readable.torque(state, command).tau, rtol=1e-9, atol=1e-12)
    u = a.tau - state.h
    assert u[2] == pytest.approx(target, abs=1e-6)
    base = plain.torque(state, command).tau
    np.testing.assert_allclose(a.tau[3:], base[3:], atol=1e-12)  # other fingers untouched


@pytest.mark.parametrize("soft", [False, True])
def test_user_constraint_composes_into_the_step(pro, soft):
    """A user constraint's rows bind in the composed step as in the readable route."""
    state = pro.state(pro.q_default, np.zeros(pro.nv))
    command = CartesianCommand(forces=np.full((3, 3), 0.002))
    free = QPInnerMap(pro).torque(state, command).tau - state.h
    assert np.all(np.abs(free + state.h) < pro.tau_max - 0.02)  # no torque limit active
    cap = free[0] - 0.01
    fast = QPInnerMap(pro, constraints=[JointTorqueCap(0, cap, soft)])
    readable = QPInnerMap(pro, constraints=[JointTorqueCap(0, cap, soft)], block_structure=False)
    a = fast.torque(state, command)
    np.testing.assert_allclose(a.tau, readable.torque(state, command).tau, rtol=1e-9, atol=1e-12)
    if soft:
        assert a.tau[0] - state.h[0] > cap  # the soft row gives a little
        assert a.slack > 0
    else:
        assert a.tau[0] - state.h[0] <= cap + 1e-9


def test_joints_outside_their_limits_report_slack(pro):
    """q 1 rad beyond its limit: the joint-limit rows need slack, and the status says so
    (the torque stays finite and in its limits)."""
    q = pro.q_default.copy()
    q[1] = pro.q_max[1] + 1.0
    state = pro.state(q, np.zeros(pro.nv))
    qp = QPInnerMap(pro)
    result = qp.torque(state, CartesianCommand(forces=np.zeros((3, 3))))
    assert result.status == Status.SLACK and "slack" in result.detail
    assert np.all(np.abs(result.tau) <= pro.tau_max + 1e-12)
    inside = qp.torque(
        pro.state(pro.q_default, np.zeros(pro.nv)), CartesianCommand(forces=np.zeros((3, 3)))
    )
    assert inside.status == Status.OK


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_bad_inputs_fall_back_finite_and_in_limits(pro, bad):
    qp = QPInnerMap(pro)
    state = pro.state(pro.q_default, np.zeros(pro.nv))
    forces = np.full((3, 3), 0.1)
    forces[1, 2] = bad
    result = qp.torque(state, CartesianCommand(forces=forces))
    assert result.fallback and result.status == Status.FALLBACK
    assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
    torque = np.full(pro.nv, bad)
    result = qp.torque(state, CartesianCommand(forces=np.zeros((3, 3)), contact_torque=torque))
    assert result.fallback and np.all(np.abs(result.tau) <= pro.tau_max)


def test_settings_changed_after_construction_reach_the_step(pro):
    """A weight set on a task object changes the next step's torque as the readable
    route with that weight does."""
    state, command = _cases(pro, np.random.default_rng(3))[1]
    qp = QPInnerMap(pro)
    before = qp.torque(state, command).tau
    qp.posture_task.weight = 1.0
    qp.friction_cone.f_min = 1.0
    after = qp.torque(state, command).tau
    readable = QPInnerMap(pro, block_structure=False, posture_weight=1.0, f_min=1.0)
    np.testing.assert_allclose(after, readable.torque(state, command).tau, rtol=1e-9, atol=1e-12)
    assert np.abs(after - before).max() > 1e-6


def test_the_solver_settings_reach_the_compiled_step(pro):
    """The backend's iteration cap is read by the compiled step: with one iteration the
    grasp step's QP (whose rows bind) stops at the limit and falls back, saying why."""
    state, command = _cases(pro, np.random.default_rng(3))[1]
    qp = QPInnerMap(pro)
    assert not qp.torque(state, command).fallback
    qp.backend.max_iter = 1
    result = qp.torque(state, command)
    assert result.fallback and "iteration limit" in result.detail


def test_compiled_steps_take_few_positional_arguments():
    """The settings cross as one structure, the user's terms as another: no kernel of
    the step takes more than those two, the nine per-step arrays and the two outputs."""
    kernels = [
        kernel
        for kernel in vars(qp_step).values()
        if getattr(getattr(kernel, "py_func", None), "__module__", None) == qp_step.__name__
    ]
    assert len(kernels) >= 7
    for kernel in kernels:
        parameters = inspect.signature(kernel.py_func).parameters
        assert len(parameters) <= 13, f"{kernel.__name__} takes {len(parameters)}"


def test_step_inputs_are_read_by_name(pro):
    """solve_step reads each named input: the same step with the posture error or the
    external torque changed (posture task on) gives another torque, and NaN in either
    gives NOT_FINITE_INPUT."""
    qp = QPInnerMap(pro, posture_weight=1.0)
    state, command = _cases(pro, np.random.default_rng(5))[0]
    forces = np.ascontiguousarray(command.forces, dtype=float)
    zeros = np.zeros(pro.nv)
    inputs = StepInputs(
        state.jacobian,
        state.M,
        state.h,
        state.q,
        state.dq,
        forces,
        np.zeros((0, 3)),
        zeros,
        zeros,
    )
    settings = qp.default.compiled()

    def tau_of(step_inputs):
        x, tau = np.empty(pro.nv + 2 * pro.n_fingers), np.empty(pro.nv)
        return solve_step(settings, *step_inputs, x, tau)[0], tau

    status, base = tau_of(inputs)
    assert status == SolveStatus.OK
    error = np.full(pro.nv, 0.01)
    status, moved = tau_of(inputs._replace(posture_error=error))
    assert status == SolveStatus.OK
    # the posture term pulls u toward its error: u moves by about w e / (w + 1) per joint
    assert np.all(moved - base > 0)
    for field in ("posture_error", "external_torque"):
        bad = inputs._replace(**{field: np.full(pro.nv, np.nan)})
        assert tau_of(bad)[0] == SolveStatus.NOT_FINITE_INPUT
