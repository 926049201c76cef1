"""QPInnerMap: the seed identity, failures, limits, other hands."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import four_finger_hand, random_case, tips_command

from handqp.control.command import CartesianCommand
from handqp.control.pseudo_inverse import PseudoInverseInnerMap
from handqp.control.qp_inner_map import QPInnerMap
from handqp.solvers import available_backends

BACKENDS = available_backends()


def _quiet_cases(hand, n, seed):
    """States at rest with small commands: no constraint is active."""
    rng = np.random.default_rng(seed)
    return [random_case(hand, rng, grasp=False, scale=0.01, speed=0.0) for _ in range(n)]


@pytest.mark.parametrize("metric", ["cartesian", "joint"])
@pytest.mark.parametrize("closed_form_first", [True, False], ids=["shortcut", "backend"])
@pytest.mark.parametrize("solver", BACKENDS)
def test_unconstrained_qp_equals_the_seed_pseudo_inverse(pro, solver, closed_form_first, metric):
    qp = QPInnerMap(pro, solver, closed_form_first=closed_form_first, metric=metric)
    seed = PseudoInverseInnerMap(pro)
    for state, command in _quiet_cases(pro, 15, seed=1):
        expected = seed.torque(state, command)
        result = qp.torque(state, command)
        assert not expected.clipped and not result.fallback and result.status == "ok"
        np.testing.assert_allclose(result.tau, expected.tau, rtol=1e-8, atol=0)
        if not closed_form_first:
            assert qp.last_result is not None and qp.last_result.found
    assert qp.stats["qp_solves"] == (0 if closed_form_first else 15)


@pytest.mark.parametrize("solver", ["goldfarb-idnani", "daqp"])
@pytest.mark.parametrize("metric", ["cartesian", "joint"])
@pytest.mark.parametrize("hand_name", ["edu", "four"])
def test_other_hands(hand_name, metric, solver, edu):
    hand = edu if hand_name == "edu" else four_finger_hand()
    rng = np.random.default_rng(2)
    horizon = 0.05 if hand_name == "edu" else 0.01  # the synthetic fingers are light
    qp = QPInnerMap(hand, solver, horizon=horizon, metric=metric, closed_form_first=True)
    forced = QPInnerMap(hand, solver, horizon=horizon, metric=metric)
    seed = PseudoInverseInnerMap(hand)
    for state, command in _quiet_cases(hand, 5, seed=3):
        expected = seed.torque(state, command).tau
        np.testing.assert_allclose(qp.torque(state, command).tau, expected, rtol=1e-8)
        np.testing.assert_allclose(forced.torque(state, command).tau, expected, rtol=1e-8)
    for k in range(20):
        state, command = random_case(hand, rng, grasp=k % 2 == 0, scale=2.0, speed=1.0)
        result = qp.torque(state, command)
        assert not result.fallback, result.status
        assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= hand.tau_max)
    assert qp.stats["qp_solves"] > 0 and qp.stats["final_clips"] == 0


def test_large_commands_stay_in_limits_without_final_clipping(pro):
    rng = np.random.default_rng(4)
    qp = QPInnerMap(pro, "daqp")
    for k in range(60):
        state, command = random_case(pro, rng, grasp=k % 2 == 0, scale=3.0, speed=2.0)
        result = qp.torque(state, command)
        assert not result.fallback and not result.clipped
        assert np.all(np.abs(result.tau) <= pro.tau_max)
    assert qp.stats["final_clips"] == 0 and qp.stats["qp_solves"] > 30


def test_cartesian_qp_keeps_the_command_direction_better_than_clipping(pro):
    """Where the closed form clips, the Cartesian-metric QP's J u stays closer to F.

    The clipped torque is feasible for the QP, so the QP's tracking error can only be
    smaller (joint limits are switched off by a tiny horizon, at rest)."""
    rng = np.random.default_rng(5)
    qp = QPInnerMap(pro, "daqp", horizon=1e-3, metric="cartesian")
    seed = PseudoInverseInnerMap(pro)
    better = 0
    for _ in range(30):
        state, command = random_case(pro, rng, grasp=False, scale=2.0, speed=0.0)
        clipped = seed.torque(state, command)
        if not clipped.clipped:
            continue
        u_qp = qp.torque(state, command).tau - state.h
        u_seed = clipped.tau - state.h
        error_qp = np.linalg.norm(state.jacobian @ u_qp - command.forces.ravel())
        error_seed = np.linalg.norm(state.jacobian @ u_seed - command.forces.ravel())
        assert error_qp <= error_seed + 1e-6
        better += error_qp < error_seed - 1e-6
    assert better > 5


def test_singular_configuration(pro):
    q = pro.q_default.copy()
    q[0:3] = 0.0  # finger 0 stretched: its Jacobian loses rank
    state = pro.state(q)
    for grasp in (False, True):
        command = tips_command(state, grasp)
        for solver in BACKENDS:
            result = QPInnerMap(pro, solver).torque(state, command)
            assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
            assert isinstance(result.status, str) and result.status


def test_infeasible_combination_gives_in_limit_torque_and_slack(pro):
    """Joint rows demanding more deceleration than the torque allows, plus f_min."""
    q = pro.q_max - 1e-3
    dq = np.full(pro.nv, 9.0)  # rushing into the upper limits
    state = pro.state(q, dq)
    _, command = random_case(pro, np.random.default_rng(6), grasp=True, scale=1.0)
    for solver in BACKENDS:
        qp = QPInnerMap(pro, solver, f_min=20.0, f_max=30.0)
        result = qp.torque(state, command)
        assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
        if solver in ("daqp", "quadprog"):  # the active-set ones solve it exactly
            assert not result.fallback, f"{solver}: {result.status}"
            assert result.slack > 0.1
            assert result.status == "slack"  # the joint rows could not hold
        else:
            assert result.status in ("ok", "slack") or result.status.startswith("fallback")


@pytest.mark.parametrize("failure", ["raise", "nan", "not_found"])
def test_failing_backend_falls_back_to_the_clipped_closed_form(pro, monkeypatch, failure):
    qp = QPInnerMap(pro, "daqp")
    real = qp.backend._solve

    def broken(problem):
        if failure == "raise":
            raise RuntimeError("solver exploded")
        raw = real(problem)
        if failure == "nan":
            raw.x = np.full(problem.n, np.nan)
        else:
            raw.solved = False
            raw.status = "infeasible"
        return raw

    monkeypatch.setattr(qp.backend, "_solve", broken)
    seed = PseudoInverseInnerMap(pro)
    rng = np.random.default_rng(7)
    fallbacks = 0
    for k in range(10):
        state, command = random_case(pro, rng, grasp=k % 2 == 0, scale=3.0)
        result = qp.torque(state, command)
        assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
        if qp.last_result is not None or result.fallback:
            assert result.fallback and result.status.startswith("fallback")
            np.testing.assert_allclose(result.tau, seed.torque(state, command).tau)
            fallbacks += 1
    assert fallbacks > 0 and qp.stats["fallbacks"] == fallbacks


def test_invalid_command_falls_back(pro):
    qp = QPInnerMap(pro)
    state = pro.state(pro.q_default)
    result = qp.torque(state, CartesianCommand(forces=np.full((3, 3), np.nan)))
    assert result.fallback and np.all(np.abs(result.tau) <= pro.tau_max)
    result = qp.torque(state, CartesianCommand(forces=np.zeros((2, 3))))
    assert result.fallback


def test_wrench_and_contact_force_tasks_couple_the_fingers(pro):
    rng = np.random.default_rng(8)
    plain = QPInnerMap(pro, "daqp")
    wrench = QPInnerMap(pro, "daqp", wrench_weight=1.0, contact_force_weight=1e-3)
    state, command = random_case(pro, rng, grasp=True, scale=0.5, speed=0.0)
    a = plain.torque(state, command)
    b = wrench.torque(state, command)
    assert not b.fallback and np.all(np.abs(b.tau) <= pro.tau_max)
    assert np.max(np.abs(a.tau - b.tau)) > 1e-6
    # the wrench task pulls the net tip force toward m g upward
    contacts = wrench.contact_map(state, command)
    net_a = contacts.forces(a.tau - state.h).sum(axis=0)
    net_b = contacts.forces(b.tau - state.h).sum(axis=0)
    target = np.array([0.0, 0.0, 0.094 * 9.81])
    assert np.linalg.norm(net_b - target) < np.linalg.norm(net_a - target)


def test_posture_task_moves_the_unconstrained_solution(pro):
    state, command = _quiet_cases(pro, 1, seed=9)[0]
    base = QPInnerMap(pro).torque(state, command).tau
    posture = QPInnerMap(pro, posture_weight=1.0, posture_reference=state.q + 0.1)
    moved = posture.torque(state, command).tau
    forced = QPInnerMap(
        pro, posture_weight=1.0, posture_reference=state.q + 0.1, closed_form_first=False
    ).torque(state, command)
    assert np.max(np.abs(moved - base)) > 1e-4
    np.testing.assert_allclose(moved, forced.tau, rtol=1e-8)


@pytest.mark.parametrize("solver", BACKENDS)
def test_joint_metric_with_only_torque_limits_active_is_the_seed_clip(pro, solver):
    """The Euclidean projection onto the torque box is the per-joint clip."""
    rng = np.random.default_rng(9)
    # a long horizon keeps the joint-limit rows far from active at rest (speed 0)
    qp = QPInnerMap(pro, solver, metric="joint", horizon=1e-4)
    seed = PseudoInverseInnerMap(pro)
    clipped = 0
    for _ in range(20):
        state, command = random_case(pro, rng, grasp=False, scale=1.0, speed=0.0)
        expected = seed.torque(state, command)
        clipped += expected.clipped
        result = qp.torque(state, command)
        assert not result.fallback and qp.last_result.max_slack <= 1e-9
        np.testing.assert_allclose(result.tau, expected.tau, rtol=0, atol=1e-7)
    assert clipped >= 10  # the case that matters: the seed does clip


def test_joint_metric_needs_the_finger_joints():
    from handqp.errors import InvalidInput
    from handqp.tasks import FingertipTask

    with pytest.raises(InvalidInput, match="joints"):
        FingertipTask(0, metric="joint")
    with pytest.raises(InvalidInput, match="cartesian, joint"):
        FingertipTask(0, metric="torque")


def test_grasp_term_off_leaves_only_the_limits(pro):
    rng = np.random.default_rng(12)
    on = QPInnerMap(pro)
    off = QPInnerMap(pro, grasp_term=False)
    rows = []
    for _ in range(10):
        state, command = random_case(pro, rng, grasp=True, scale=1.0, speed=0.5)
        on.torque(state, command)
        off.torque(state, command)
        rows.append((on.last_result.x.size, off.last_result.x.size))
    # the grasp term adds one slack per contact; without it the QP has none of those
    assert all(n_on == n_off + 3 for n_on, n_off in rows)
