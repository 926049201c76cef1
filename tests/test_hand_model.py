"""HandModel and HandState on the real TriFinger URDFs."""

from __future__ import annotations

import numpy as np
import pytest

import handqp
from handqp.errors import InvalidFrame, InvalidInput, InvalidLimits
from handqp.hands import TRIFINGERPRO_DEFAULT_POSE, urdf_path


def test_unknown_tip_frame_lists_available_frames() -> None:
    with pytest.raises(InvalidFrame) as info:
        handqp.HandModel.from_urdf(urdf_path("pro"), ["finger_tip_link_0", "fingertip_7"])
    message = str(info.value)
    assert "'fingertip_7'" in message
    assert "finger_tip_link_120" in message
    assert info.value.available[0] == "universe"


def test_missing_urdf_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(InvalidInput, match="does not exist"):
        handqp.HandModel.from_urdf(tmp_path / "nope.urdf", ["tip"])


def test_trifingerpro_real_limits(pro: handqp.HandModel) -> None:
    assert pro.nv == 9 and pro.n_fingers == 3
    np.testing.assert_array_equal(pro.tau_max, np.full(9, 0.396))
    np.testing.assert_array_equal(pro.v_max, np.full(9, 10.0))
    np.testing.assert_array_equal(pro.q_min, np.tile([-0.33, 0.0, -2.7], 3))
    np.testing.assert_array_equal(pro.q_max, np.tile([1.0, 1.57, 0.0], 3))
    np.testing.assert_array_equal(pro.q_default, TRIFINGERPRO_DEFAULT_POSE)
    assert [list(j) for j in pro.finger_joints] == [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
    assert pro.joint_names[3] == "finger_base_to_upper_joint_120"


def test_limits_can_be_overridden() -> None:
    hand = handqp.trifingerpro(tau_max=0.2, v_max=np.arange(1, 10))
    np.testing.assert_array_equal(hand.tau_max, np.full(9, 0.2))
    np.testing.assert_array_equal(hand.v_max, np.arange(1, 10))
    with pytest.raises(InvalidLimits, match="shape"):
        handqp.trifingerpro(tau_max=[0.1, 0.2])
    with pytest.raises(InvalidLimits, match="positive"):
        handqp.trifingerpro(tau_max=-1.0)
    with pytest.raises(InvalidLimits, match="below"):
        handqp.trifingerpro(q_min=2.0)


def test_trifingeredu_loads(edu: handqp.HandModel) -> None:
    assert edu.nv == 9 and edu.n_fingers == 3
    assert np.all(edu.tau_max == 0.36)
    state = edu.state(edu.q_default)
    assert state.tip_positions.shape == (3, 3)
    assert np.all(state.tip_positions[:, 2] > 0.0)


@pytest.mark.parametrize("bad", [np.zeros(8), np.full(9, np.nan), np.full(9, np.inf), "abc"])
def test_state_rejects_bad_q(pro: handqp.HandModel, bad: object) -> None:
    with pytest.raises(InvalidInput, match="q must"):
        pro.state(bad)  # type: ignore[arg-type]


def test_state_quantities(pro: handqp.HandModel) -> None:
    rng = np.random.default_rng(1)
    q = rng.uniform(pro.q_min, pro.q_max)
    dq = rng.uniform(-2, 2, 9)
    state = pro.state(q, dq)
    assert state.tip_jacobians.shape == (3, 3, 9)
    assert state.jacobian.shape == (9, 9)
    np.testing.assert_allclose(state.M, state.M.T, atol=0)
    assert np.all(np.linalg.eigvalsh(state.M) > 0)
    # h(q, 0) is gravity, and h differs from g when the joints move.
    np.testing.assert_allclose(pro.state(q).h, state.g, atol=1e-12)
    assert np.linalg.norm(state.h - state.g) > 1e-6
    # Fingers are independent: each tip depends only on its own finger's joints.
    for i, joints in enumerate(pro.finger_joints):
        others = np.setdiff1d(np.arange(9), joints)
        assert np.all(state.tip_jacobians[i][:, others] == 0)


@pytest.mark.parametrize("hand_name", ["pro", "edu"])
def test_tip_jacobians_match_finite_differences(hand_name: str, request) -> None:
    hand = request.getfixturevalue(hand_name)
    rng = np.random.default_rng(7)
    eps = 1e-6
    for _ in range(10):
        q = rng.uniform(hand.q_min, hand.q_max)
        jac = hand.state(q).tip_jacobians
        numeric = np.empty_like(jac)
        for j in range(hand.nv):
            dq = np.zeros(hand.nv)
            dq[j] = eps
            numeric[:, :, j] = (hand.tip_positions(q + dq) - hand.tip_positions(q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac, numeric, atol=1e-8)


def test_the_state_tip_bias_is_the_second_pass_bit_for_bit(pro: handqp.HandModel) -> None:
    """HandState.tip_bias (from the state's own Pinocchio pass) equals the tips' dJ dq
    of a forward pass of their own, bit for bit; without tip_bias=True it is None."""
    from handqp.control.wholehand_inputs import tip_bias_accelerations

    data = pro.model.createData()
    rng = np.random.default_rng(3)
    assert pro.state(pro.q_default).tip_bias is None
    for _ in range(200):
        q = np.clip(pro.q_default + rng.uniform(-0.6, 0.6, pro.nv), pro.q_min, pro.q_max)
        dq = rng.normal(0.0, 3.0, pro.nv)
        state = pro.state(q, dq, tip_bias=True)
        assert state.tip_bias is not None and state.tip_bias.shape == (pro.n_fingers, 3)
        np.testing.assert_array_equal(state.tip_bias, tip_bias_accelerations(pro, data, q, dq))


def test_the_tip_velocities_are_the_stacked_jacobians_product_bit_for_bit(
    pro: handqp.HandModel,
) -> None:
    """HandState.tip_velocities (one product of the stacked Jacobian) equals the
    per-tip products tip_jacobians @ dq bit for bit on the hand's states."""
    rng = np.random.default_rng(13)
    for _ in range(2000):
        q = rng.uniform(pro.q_min, pro.q_max)
        dq = np.clip(rng.normal(size=pro.nv) * 10.0 ** rng.uniform(-4.0, 1.5), -50.0, 50.0)
        state = pro.state(q, dq)
        np.testing.assert_array_equal(state.tip_velocities, state.tip_jacobians @ state.dq)


def test_the_tip_bias_is_pinocchios_classical_acceleration_bit_for_bit(
    pro: handqp.HandModel,
) -> None:
    """HandState.tip_bias and frame_tip_bias (compiled, from the parent joints' arrays)
    equal Pinocchio's getFrameClassicalAcceleration (LOCAL_WORLD_ALIGNED) bit for bit,
    in the hand's own data and in another one."""
    import pinocchio as pin

    from handqp.hand_state import frame_tip_bias

    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    data = pro.model.createData()
    rng = np.random.default_rng(11)
    for _ in range(2000):
        q = rng.uniform(pro.q_min, pro.q_max)
        dq = np.clip(rng.normal(size=pro.nv) * 10.0 ** rng.uniform(-4.0, 1.5), -50.0, 50.0)
        state = pro.state(q, dq, tip_bias=True)
        pin.computeAllTerms(pro.model, data, q, dq)
        expected = np.array(
            [
                pin.getFrameClassicalAcceleration(pro.model, data, fid, lwa).linear
                for fid in pro.tip_frame_ids
            ]
        )
        np.testing.assert_array_equal(state.tip_bias, expected)
        np.testing.assert_array_equal(frame_tip_bias(pro, data), expected)
