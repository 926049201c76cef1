"""Constraint semantics: torque and joint limits, friction pyramid, soft rows and slack."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from qp_cases import random_case

import handqp
from handqp.constraints import FrictionCone, JointLimit, LinearConstraint, TorqueLimit
from handqp.constraints.friction_cone import tangent_basis
from handqp.control.qp_inner_map import QPInnerMap
from handqp.errors import InvalidInput
from handqp.tasks import ContactMap


def test_torque_limit_bounds_and_violation(pro):
    rng = np.random.default_rng(10)
    state, command = random_case(pro, rng, grasp=False)
    limit = TorqueLimit(pro).compute(state, command)
    np.testing.assert_allclose(limit.lb + state.h, -pro.tau_max)
    np.testing.assert_allclose(limit.ub + state.h, pro.tau_max)
    assert np.all(limit.lb < limit.ub) and limit.n_rows == 0
    constraint = TorqueLimit(pro)
    u_inside = -state.h
    assert constraint.violation(u_inside, state, command) < 0
    u_outside = u_inside.copy()
    u_outside[4] += 1.0
    assert constraint.violation(u_outside, state, command) == pytest.approx(1.0 - pro.tau_max)


def test_joint_limit_keeps_position_and_speed_over_the_horizon(pro):
    rng = np.random.default_rng(11)
    limit = JointLimit(pro, horizon=0.05)
    T = limit.horizon
    for _ in range(50):
        state, _ = random_case(pro, rng, grasp=False, speed=2.0)
        lower, upper = limit.acceleration_bounds(state)
        inside = (np.abs(state.dq) <= pro.v_max) & (state.q >= pro.q_min) & (state.q <= pro.q_max)
        for a in (lower, upper):
            q_end = state.q + state.dq * T + 0.5 * a * T * T
            dq_end = state.dq + a * T
            ok = (np.abs(dq_end) <= pro.v_max + 1e-9) & (q_end <= pro.q_max + 1e-9)
            ok &= q_end >= pro.q_min - 1e-9
            assert np.all(ok[inside & (lower < upper)])


def test_joint_limit_rows_are_never_empty_outside_the_limits(pro):
    rng = np.random.default_rng(12)
    limit = JointLimit(pro, horizon=0.02)
    for _ in range(100):
        q = rng.uniform(pro.q_min - 0.5, pro.q_max + 0.5)
        dq = rng.normal(0.0, 30.0, pro.nv)  # far beyond v_max
        state = pro.state(q, dq)
        lower, upper = limit.acceleration_bounds(state)
        assert np.all(lower <= upper)
        rows = limit.compute(state, None)
        # ddq = (lower + upper) / 2 satisfies every row with zero slack
        u = state.M @ (0.5 * (lower + upper))
        assert np.max(rows.G @ u - rows.h) <= 1e-9 * np.max(np.abs(rows.h))


def test_joint_limit_rows_are_soft_with_one_slack_per_finger(pro):
    state = pro.state(pro.q_default)
    rows = JointLimit(pro).compute(state, None)
    assert rows.n_slack == 3 and rows.slack_index.shape == (2 * pro.nv,)
    assert set(rows.slack_index.tolist()) == {0, 1, 2}
    hard = JointLimit(pro, soft=False).compute(state, None)
    assert hard.slack_index is None


def test_joint_limit_rows_predict_with_the_measured_tip_forces(pro):
    """Rows with measured forces f: G u <= h holds iff the contact-free rows hold at
    u + J^T f (the dynamics M ddq = u + J^T f), and f = 0 or the switch off changes
    nothing."""
    rng = np.random.default_rng(14)
    aware = JointLimit(pro, horizon=0.02)
    free = JointLimit(pro, horizon=0.02, measured_forces=False)
    for _ in range(30):
        state, command = random_case(pro, rng, grasp=True)
        forces = rng.normal(0.0, 2.0, (3, 3))
        measured = replace(command, tip_forces=forces)
        rows = aware.compute(state, measured)
        reference = free.compute(state, measured)
        u = rng.normal(0.0, 0.3, pro.nv)
        tau_ext = state.jacobian.T @ forces.ravel()
        np.testing.assert_allclose(rows.G, reference.G)
        np.testing.assert_allclose(
            rows.G @ u - rows.h, reference.G @ (u + tau_ext) - reference.h, atol=1e-9
        )
        assert aware.violation(u, state, measured) == pytest.approx(
            free.violation(u + tau_ext, state, measured), abs=1e-9
        )
        zero = aware.compute(state, replace(command, tip_forces=np.zeros((3, 3))))
        np.testing.assert_allclose(zero.h, reference.h, atol=1e-12)
        np.testing.assert_allclose(aware.compute(state, command).h, reference.h, atol=1e-12)
        # a measured contact torque takes the place of J^T f
        torque = rng.normal(0.0, 0.2, pro.nv)
        both = replace(measured, contact_torque=torque)
        rows = aware.compute(state, both)
        np.testing.assert_allclose(
            rows.G @ u - rows.h, reference.G @ (u + torque) - reference.h, atol=1e-9
        )


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("tip_forces", np.full((3, 3), np.nan)),
        ("tip_forces", np.zeros((2, 3))),
        ("contact_torque", np.full(9, np.inf)),
        ("contact_torque", np.zeros(3)),
    ],
)
def test_joint_limit_rejects_bad_measurements(pro, field, bad):
    state, command = random_case(pro, np.random.default_rng(15), grasp=True)
    with pytest.raises(InvalidInput, match=field):
        JointLimit(pro).compute(state, replace(command, **{field: bad}))
    # inside the control loop the QP falls back instead, and says why
    result = QPInnerMap(pro).torque(state, replace(command, **{field: bad}))
    assert result.fallback and field in result.detail
    assert np.all(np.abs(result.tau) <= pro.tau_max)


def test_joint_limit_rejects_bad_horizon(pro):
    with pytest.raises(InvalidInput):
        JointLimit(pro, horizon=0.0)


def test_joint_limit_margin_is_the_limits_moved_inward(pro):
    # rows with a margin are the rows of the same hand with its limits narrowed by it
    rng = np.random.default_rng(14)
    margin = np.linspace(0.001, 0.004, pro.nv)
    narrowed = handqp.trifingerpro()
    narrowed.q_min = pro.q_min + margin
    narrowed.q_max = pro.q_max - margin
    with_margin = JointLimit(pro, horizon=0.02, margin=margin)
    plain = JointLimit(narrowed, horizon=0.02)
    assert np.array_equal(with_margin.margin, margin)
    for _ in range(20):
        state, command = random_case(pro, rng, grasp=False, speed=2.0)
        a, b = with_margin.compute(state, command), plain.compute(state, command)
        np.testing.assert_allclose(a.h, b.h, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(a.G, b.G)
    # a joint at its limit, at rest: the margin asks for acceleration back inside
    q = pro.q_default.copy()
    q[0] = pro.q_max[0]
    state = pro.state(q, np.zeros(pro.nv))
    assert JointLimit(pro, margin=0.002).acceleration_bounds(state)[1][0] < 0
    assert JointLimit(pro).acceleration_bounds(state)[1][0] == pytest.approx(0.0, abs=1e-6)


def test_joint_limit_braking_stops_a_fast_joint_before_its_limit(pro):
    """A joint running at 3 rad/s toward its upper limit, driven at the largest
    acceleration the rows allow but braked at most by beta tau_max (M^-1)_jj: with the
    braking bound it stops inside the limit; with the 5 ms horizon alone it overshoots
    by millimetres (the held-out QP episodes' case)."""
    j, dt = 4, 1e-3

    def worst_excess(limit: JointLimit) -> float:
        q = pro.q_default.copy()
        q[j] = pro.q_max[j] - 0.1
        dq = np.zeros(pro.nv)
        dq[j] = 3.0
        worst = -np.inf
        for _ in range(200):
            state = pro.state(q, dq)
            brake = 0.5 * pro.tau_max[j] * np.linalg.inv(state.M)[j, j]
            a = max(limit.acceleration_bounds(state)[1][j], -brake)
            dq[j] += a * dt
            q[j] += dq[j] * dt
            worst = max(worst, q[j] - pro.q_max[j])
        return worst

    assert worst_excess(JointLimit(pro)) <= 1e-4
    assert worst_excess(JointLimit(pro, braking=np.inf)) > 2e-3
    assert JointLimit(pro).braking == 0.5
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(InvalidInput, match="braking"):
            JointLimit(pro, braking=bad)


@pytest.mark.parametrize("margin", [-0.001, np.nan, 10.0, [0.001, 0.002]])
def test_joint_limit_rejects_bad_margin(pro, margin):
    with pytest.raises(InvalidInput, match="margin"):
        JointLimit(pro, margin=margin)


def test_tangent_basis_is_orthonormal():
    rng = np.random.default_rng(13)
    normals = rng.normal(size=(20, 3))
    normals[0] = [1.0, 0.0, 0.0]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    t1, t2 = tangent_basis(normals)
    for a, b in ((t1, t2), (t1, normals), (t2, normals)):
        np.testing.assert_allclose(np.sum(a * b, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t1, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(np.cross(t1, t2) * normals, axis=1), 1.0)


def test_friction_pyramid_rows_accept_inside_and_reject_outside_forces():
    cone = FrictionCone(friction=0.8, n_faces=4, f_min=0.3, f_max=5.0)
    n = np.array([[0.0, 0.0, 1.0]])
    C, b = cone.force_rows(n)
    t1, _ = tangent_basis(n[0])
    mu_inscribed = 0.8 * np.cos(np.pi / 4)
    inside = 2.0 * n[0] + 0.99 * mu_inscribed * 2.0 * t1
    outside = 2.0 * n[0] + 1.2 * 0.8 * 2.0 * t1
    assert np.all(C[0] @ inside <= b)
    assert np.max(C[0] @ outside - b) > 0
    assert np.max(C[0] @ (0.1 * n[0]) - b) == pytest.approx(0.2)  # below f_min
    assert np.max(C[0] @ (6.0 * n[0]) - b) == pytest.approx(1.0)  # above f_max
    assert cone.slope == pytest.approx(mu_inscribed)


def test_friction_cone_only_while_grasp_held(pro):
    rng = np.random.default_rng(14)
    state, command = random_case(pro, rng, grasp=False)
    contacts = ContactMap.from_state(state, pro.finger_joints, normals=command.contact_normals)
    cone = FrictionCone()
    assert not cone.is_active(command, contacts)
    assert cone.compute(state, command, contacts).n_rows == 0
    _, held = random_case(pro, rng, grasp=True)
    rows = cone.compute(state, held, contacts)
    assert rows.n_rows == 3 * 6 and rows.n_slack == 3


@pytest.mark.parametrize("kwargs", [{"friction": 0.0}, {"n_faces": 2}, {"f_min": 2, "f_max": 1}])
def test_friction_cone_rejects_bad_parameters(kwargs):
    with pytest.raises(InvalidInput):
        FrictionCone(**kwargs)


def test_linear_constraint_violation():
    rows = LinearConstraint(np.array([[1.0, 0.0]]), np.array([1.0]), lb=np.zeros(2))
    assert rows.violation(np.array([0.5, 0.5])) == pytest.approx(-0.5)
    assert rows.violation(np.array([2.0, 0.5])) == pytest.approx(1.0)
    assert rows.violation(np.array([0.5, -0.25])) == pytest.approx(0.25)


def _grasp_forces(qp, state, command):
    result = qp.torque(state, command)
    contacts = qp.contact_map(state, command)
    return result, contacts.forces(result.tau - state.h), contacts.normals


def test_qp_keeps_feasible_grasps_in_the_pyramid_and_above_f_min(pro):
    rng = np.random.default_rng(15)
    # a heavy friction slack weight: the rows hold wherever the torque limits allow
    qp = QPInnerMap(pro, "daqp", friction=1.0, f_min=0.3, friction_slack_weight=1e5)
    slope = qp.friction_cone.slope
    checked = 0
    for _ in range(40):
        state, command = random_case(pro, rng, grasp=True, scale=0.3, speed=0.0)
        result, forces, normals = _grasp_forces(qp, state, command)
        assert not result.fallback and np.all(np.abs(result.tau) <= pro.tau_max)
        if result.slack > 1e-6:
            continue  # not feasible with these torque limits
        checked += 1
        f_n = np.sum(forces * normals, axis=1)
        f_t = np.linalg.norm(forces - f_n[:, None] * normals, axis=1)
        assert np.all(f_n >= 0.3 - 1e-6)
        assert np.all(f_t <= slope * np.sqrt(2) * f_n + 1e-6)  # inside the circumscribing cone
    assert checked >= 20


def test_default_weights_report_the_friction_violation_as_slack(pro):
    """With the default (lighter) friction slack weight the rows may give a little;
    the largest row violation of the implied forces is then the reported slack."""
    rng = np.random.default_rng(15)
    qp = QPInnerMap(pro, "daqp")
    worst_gap = 0.0
    violated = 0
    for _ in range(40):
        state, command = random_case(pro, rng, grasp=True, scale=0.3, speed=0.0)
        result, forces, normals = _grasp_forces(qp, state, command)
        C, b = qp.friction_cone.force_rows(normals)
        C_rows = (C @ forces[:, :, None])[:, :, 0] - b  # (k, rows) violation per row
        friction_slack = qp.last_result.x[qp.last_result.n_u + pro.n_fingers :]
        violation = C_rows.max(axis=1)  # per contact
        violated += bool(violation.max() > 1e-6)
        np.testing.assert_array_less(violation, friction_slack + 1e-7)
        worst_gap = max(worst_gap, float(np.max(friction_slack - np.maximum(violation, 0))))
    assert violated > 0  # the case the test is about does occur
    assert worst_gap <= 1e-6  # the slack is exactly the violation, not more


def test_unreachable_f_min_gives_in_limit_torque_and_slack(pro):
    rng = np.random.default_rng(16)
    qp = QPInnerMap(pro, "daqp", f_min=50.0, f_max=60.0)
    state, command = random_case(pro, rng, grasp=True, scale=0.1)
    result = qp.torque(state, command)
    assert not result.fallback and result.status == "ok"
    assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
    assert result.slack > 1.0  # 50 N cannot be pushed with 0.397 N m
