"""Tasks and the contact map: objectives, the seed identity, finite-difference checks."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import four_finger_hand, random_case

from handqp.control.pseudo_inverse import damped_pseudo_inverse_torque
from handqp.errors import InvalidInput
from handqp.tasks import (
    ContactForceTask,
    ContactMap,
    DampingTask,
    FingertipTask,
    Objective,
    ObjectWrenchTask,
    PostureTask,
    Task,
    grasp_matrix,
)


class _LineTask(Task):
    def compute_error(self, state, command, contacts=None):
        return np.array([1.0, -2.0])

    def compute_jacobian(self, state, command, contacts=None):
        A = np.zeros((2, state.q.shape[0]))
        A[0, 0] = 3.0
        A[1, 1] = 0.5
        return A


def test_objective_matches_weighted_least_squares(pro):
    rng = np.random.default_rng(1)
    state, command = random_case(pro, rng, grasp=False)
    task = _LineTask(weight=2.5)
    objective = task.compute_objective(state, command)
    A = task.compute_jacobian(state, command)
    e = task.compute_error(state, command)
    for _ in range(5):
        u = rng.normal(size=pro.nv)
        expected = 2.5 * np.sum((A @ u - e) ** 2) - 2.5 * e @ e
        assert objective.value(u) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_zero_weight_task_is_inactive(pro):
    rng = np.random.default_rng(2)
    state, command = random_case(pro, rng, grasp=False)
    objective = FingertipTask(0, weight=0.0).compute_objective(state, command)
    assert np.all(objective.H == 0) and np.all(objective.c == 0)
    assert Objective.inactive(3).H.shape == (3, 3)


@pytest.mark.parametrize("weight", [-1.0, float("nan"), "heavy"])
def test_invalid_weight_raises(weight):
    with pytest.raises(InvalidInput):
        DampingTask(weight)


def test_invalid_finger_raises():
    with pytest.raises(InvalidInput):
        FingertipTask(-1)


@pytest.mark.parametrize("hand_name", ["pro", "four"])
def test_fingertip_and_damping_minimiser_is_the_seed_pseudo_inverse(hand_name, pro):
    hand = pro if hand_name == "pro" else four_finger_hand()
    rng = np.random.default_rng(3)
    tasks = [FingertipTask(i) for i in range(hand.n_fingers)] + [DampingTask(1e-6)]
    for _ in range(10):
        state, command = random_case(hand, rng, grasp=False)
        H = sum(t.compute_objective(state, command).H for t in tasks)
        c = sum(t.compute_objective(state, command).c for t in tasks)
        u = np.linalg.solve(H, -c)
        seed = damped_pseudo_inverse_torque(state.jacobian, command.forces, 1e-6)
        np.testing.assert_allclose(u, seed, rtol=1e-8, atol=1e-10 * np.abs(seed).max())


@pytest.mark.parametrize("hand_name", ["pro", "edu", "four"])
def test_tip_jacobians_match_finite_differences(hand_name, pro, edu):
    hand = {"pro": pro, "edu": edu}.get(hand_name) or four_finger_hand()
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(3):
        q = hand.q_default + rng.uniform(-0.3, 0.3, hand.nv)
        state = hand.state(q)
        for j in range(hand.nv):
            dq = np.zeros(hand.nv)
            dq[j] = eps
            fd = (hand.tip_positions(q + dq) - hand.tip_positions(q - dq)) / (2 * eps)
            np.testing.assert_allclose(state.tip_jacobians[:, :, j], fd, atol=1e-7)


def test_contact_map_inverts_square_jacobians(pro):
    rng = np.random.default_rng(5)
    for _ in range(10):
        state, _ = random_case(pro, rng, grasp=True)
        contacts = ContactMap.from_state(state, pro.finger_joints)
        u = rng.normal(0.0, 0.2, pro.nv)
        forces = contacts.forces(u)
        for i, idx in enumerate(pro.finger_joints):
            J = state.tip_jacobians[i][:, idx]
            np.testing.assert_allclose(J.T @ forces[i], u[idx], rtol=1e-6, atol=1e-9)


def test_contact_map_matches_virtual_work_by_finite_differences(pro):
    """f . dp = u . dq for each finger: D checked against finite-difference tip motion."""
    rng = np.random.default_rng(6)
    eps = 1e-6
    state, _ = random_case(pro, rng, grasp=True, speed=0.0)
    contacts = ContactMap.from_state(state, pro.finger_joints)
    u = rng.normal(0.0, 0.2, pro.nv)
    forces = contacts.forces(u)
    for _ in range(5):
        dq = rng.normal(size=pro.nv)
        dp = (pro.tip_positions(state.q + eps * dq) - pro.tip_positions(state.q - eps * dq)) / (
            2 * eps
        )
        for i, idx in enumerate(pro.finger_joints):
            assert forces[i] @ dp[i] == pytest.approx(u[idx] @ dq[idx], rel=1e-5, abs=1e-8)


def test_contact_map_of_redundant_fingers_is_least_squares():
    hand = four_finger_hand()
    rng = np.random.default_rng(7)
    state, _ = random_case(hand, rng, grasp=True)
    contacts = ContactMap.from_state(state, hand.finger_joints, fingers=[0, 2])
    assert contacts.fingers == (0, 2) and contacts.matrix.shape == (6, hand.nv)
    u = rng.normal(0.0, 0.2, hand.nv)
    forces = contacts.forces(u)
    for row, i in enumerate((0, 2)):
        idx = hand.finger_joints[i]
        J = state.tip_jacobians[i][:, idx]
        residual = J.T @ forces[row] - u[idx]
        np.testing.assert_allclose(J @ residual, 0.0, atol=1e-7)  # normal equations (eps damping)
    # the other fingers' joints do not enter
    assert np.all(contacts.matrix[:, hand.finger_joints[1]] == 0)


def test_contact_map_rejects_bad_fingers(pro):
    state = pro.state(pro.q_default)
    with pytest.raises(InvalidInput):
        ContactMap.from_state(state, pro.finger_joints, fingers=[3])


@pytest.mark.parametrize("weight", [0.0, 1e-6, 2.5])
def test_identity_tasks_kernel_objective_is_the_least_squares_one(pro, weight):
    """DampingTask and PostureTask fill their objective with the compiled kernel; it is
    the one the base builds from A = I and e, and zero at weight 0."""
    rng = np.random.default_rng(7)
    state, command = random_case(pro, rng, grasp=False)
    q_ref = pro.q_default + rng.normal(0.0, 0.3, pro.nv)
    for task in (DampingTask(weight), PostureTask(q_ref, weight=weight, kp=0.4, kd=0.02)):
        kernel = task.compute_objective(state, command)
        if weight == 0.0:
            assert np.all(kernel.H == 0) and np.all(kernel.c == 0)
            continue
        generic = Task.active_objective(task, state, command)
        np.testing.assert_allclose(kernel.H, generic.H, rtol=1e-14, atol=0)
        np.testing.assert_allclose(kernel.c, generic.c, rtol=1e-12, atol=1e-18)
        assert np.abs(kernel.c).max() > 0 or isinstance(task, DampingTask)


def test_posture_task_error(pro):
    q_ref = pro.q_default + 0.1
    task = PostureTask(q_ref, kp=2.0, kd=0.5)
    state = pro.state(pro.q_default, np.full(pro.nv, 0.2))
    np.testing.assert_allclose(task.compute_error(state, None), 2.0 * 0.1 - 0.5 * 0.2)
    np.testing.assert_allclose(task.compute_jacobian(state, None), np.eye(pro.nv))


def test_object_wrench_task_sums_forces_and_torques(pro):
    rng = np.random.default_rng(8)
    state, command = random_case(pro, rng, grasp=True)
    contacts = ContactMap.from_state(
        state, pro.finger_joints, points=command.contact_points, normals=command.contact_normals
    )
    task = ObjectWrenchTask(object_mass=0.094)
    assert task.is_active(command, contacts)
    u = rng.normal(0.0, 0.1, pro.nv)
    forces = contacts.forces(u)
    wrench = task.compute_jacobian(state, command, contacts) @ u
    np.testing.assert_allclose(wrench[:3], forces.sum(axis=0), atol=1e-12)
    torque = sum(
        np.cross(p - command.cube_position, f)
        for p, f in zip(command.contact_points, forces, strict=True)
    )
    np.testing.assert_allclose(wrench[3:], torque, atol=1e-12)
    target = task.compute_error(state, command, contacts)
    np.testing.assert_allclose(target, [0.0, 0.0, 0.094 * 9.81, 0.0, 0.0, 0.0])
    assert grasp_matrix(command.contact_points, command.cube_position).shape == (6, 9)
    assert not task.is_active(command, None)


def test_contact_force_task_penalises_tip_forces(pro):
    rng = np.random.default_rng(9)
    state, command = random_case(pro, rng, grasp=True)
    contacts = ContactMap.from_state(state, pro.finger_joints)
    task = ContactForceTask(weight=0.3)
    objective = task.compute_objective(state, command, contacts)
    u = rng.normal(0.0, 0.1, pro.nv)
    assert objective.value(u) == pytest.approx(0.3 * np.sum(contacts.forces(u) ** 2), rel=1e-10)
    assert np.all(task.compute_objective(state, command, None).H == 0)


def test_contact_blocks_are_exact_when_regular_and_bounded_when_singular(pro):
    from handqp.tasks import contact_blocks

    rng = np.random.default_rng(10)
    state, _ = random_case(pro, rng, grasp=True)
    jac = np.stack([state.tip_jacobians[i][:, idx] for i, idx in enumerate(pro.finger_joints)])
    exact = np.linalg.solve(jac @ jac.transpose(0, 2, 1) + 1e-10 * np.eye(3), jac)
    np.testing.assert_allclose(contact_blocks(jac), exact, rtol=1e-12, atol=1e-12)
    q = pro.q_default.copy()
    q[0:3] = 0.0  # finger 0 stretched
    singular = pro.state(q).tip_jacobians[0][:, pro.finger_joints[0]]
    blocks = contact_blocks(np.stack([singular, jac[1]]), singular_damping=1e-4)
    gain = np.linalg.svd(blocks[0], compute_uv=False).max()
    assert np.isfinite(gain) and gain <= 1.0 / (2.0 * np.sqrt(1e-4)) + 1e-9
    np.testing.assert_allclose(blocks[1], exact[1], rtol=1e-12, atol=1e-12)  # per finger
