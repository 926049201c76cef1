"""Library input checks: hands, URDFs, make_controller, and observations the
controller must refuse without raising (step NaN, absurd joint speeds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from handqp.control.controller import make_controller
from handqp.control.inner_map import Status
from handqp.errors import InvalidInput
from handqp.hand_model import ABSURD_SPEED_FACTOR, HandModel
from handqp.hands import TRIFINGER_TIPS, urdf_path
from handqp.observation import Observation, check_step
from handqp.rrc.trajectory import sample_trajectory


def test_urdf_folder_is_named_as_a_folder(tmp_path):
    with pytest.raises(InvalidInput, match="is a folder; give the .urdf file"):
        HandModel.from_urdf(tmp_path, TRIFINGER_TIPS)


def test_malformed_urdf_is_one_clear_error(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(InvalidInput, match="cannot be parsed as a robot model") as info:
        HandModel.from_urdf(path, ["a"])
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_urdf_without_joints(tmp_path):
    path = tmp_path / "rigid.urdf"
    path.write_text("<robot name='rigid'><link name='base'/></robot>")
    with pytest.raises(InvalidInput, match="needs at least one joint"):
        HandModel.from_urdf(path, ["base"])


@pytest.mark.parametrize("radius", [-1.0, float("nan"), float("inf"), 2.0, "0.01", None])
def test_bad_tip_radius(radius):
    with pytest.raises(InvalidInput, match="tip_radius"):
        HandModel.from_urdf(urdf_path("pro"), TRIFINGER_TIPS, tip_radius=radius)


def test_repeated_tip_frames():
    tips = [TRIFINGER_TIPS[0], TRIFINGER_TIPS[1], TRIFINGER_TIPS[0]]
    with pytest.raises(InvalidInput, match="finger_tip_link_0 repeats"):
        HandModel.from_urdf(urdf_path("pro"), tips)


def test_a_hand_from_a_model_in_memory_still_loads():
    model = pin.buildModelFromUrdf(str(urdf_path("pro")))
    hand = HandModel(model, TRIFINGER_TIPS, tip_radius=np.float32(0.01))
    assert hand.nv == 9 and hand.tip_radius == pytest.approx(0.01)


@pytest.mark.parametrize("hand", [None, "trifingerpro", 3])
def test_make_controller_needs_a_hand_model(hand):
    with pytest.raises(InvalidInput, match="needs a HandModel as its first argument"):
        make_controller(hand)


@pytest.mark.parametrize("inner", ["pinv", "qp"])
def test_make_controller_names_unknown_options(pro, inner):
    with pytest.raises(InvalidInput, match="unknown option\\(s\\) bogus") as info:
        make_controller(pro, inner=inner, bogus=1)
    assert "damping" in str(info.value)  # an option it does take is listed


@pytest.mark.parametrize("step", [5, np.int64(5), 5.0])
def test_check_step_accepts_integers(step):
    assert check_step(step) == 5


@pytest.mark.parametrize("step", [float("nan"), float("inf"), -1, 2.5, None, "3", True])
def test_check_step_refuses_the_rest(step):
    with pytest.raises(InvalidInput, match="observation.step must be an integer >= 0"):
        check_step(step)


def _observation(pro, **fields) -> Observation:
    base = Observation(
        t=0.1,
        step=100,
        q=pro.q_default.copy(),
        dq=np.zeros(9),
        tau=np.zeros(9),
        cube_position=np.array([0.0, 0.0, 0.0325]),
        cube_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        tip_forces=np.zeros((3, 3)),
    )
    return dataclasses.replace(base, **fields)


@pytest.fixture(scope="module", params=["pinv", "qp"])
def controller(request, pro):
    c = make_controller(pro, inner=request.param)
    c.reset(sample_trajectory(np.random.default_rng(0)))
    return c


@pytest.mark.parametrize("step", [float("nan"), -3, 1.5])
def test_a_bad_step_gives_gravity_hold_and_never_raises(pro, controller, step):
    before = controller.stats.invalid_observations
    tau = controller.step(_observation(pro, step=step))
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= pro.tau_max)
    np.testing.assert_allclose(tau, pro.clip_torque(pro.state(pro.q_default).h))
    assert controller.stats.invalid_observations == before + 1
    assert controller.last_result.status is Status.INVALID_OBSERVATION
    assert "observation.step" in controller.last_result.detail


def test_absurd_joint_speeds_are_invalid_observations(pro, controller):
    limit = ABSURD_SPEED_FACTOR * pro.v_max
    dq = np.zeros(9)
    dq[4] = 1e8
    before = controller.stats.invalid_observations
    tau = controller.step(_observation(pro, dq=dq))
    np.testing.assert_array_equal(tau, np.zeros(9))
    assert controller.stats.invalid_observations == before + 1
    assert controller.last_result.status is Status.INVALID_OBSERVATION
    assert "dq[4]" in controller.last_result.detail
    # at the bound it is still a measurement, just beyond it is not
    dq[4] = limit[4]
    controller.step(_observation(pro, dq=dq))
    assert controller.stats.invalid_observations == before + 1
    with pytest.raises(InvalidInput, match="more than 10 x"):
        pro.state(pro.q_default, -np.nextafter(limit, np.inf))
