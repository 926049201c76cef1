"""Slip of a held grasp: the drift estimate, the guard's signs and answers, and a
scripted slip in MuJoCo that the guard holds and the drop check alone loses."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control.controller import make_controller
from handqp.control.cube_estimator import CubeEstimator
from handqp.control.slip import SlipGuard, SlipSettings
from handqp.errors import InvalidInput
from handqp.hands import trifingerpro
from handqp.rrc.trajectory import Trajectory
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim import Simulator

NORMALS = np.array([[1.0, 0.0, 0.0], [-0.5, np.sqrt(3) / 2, 0.0], [-0.5, -np.sqrt(3) / 2, 0.0]])
TIPS = 0.04 * -NORMALS + np.array([0.0, 0.0, 0.05])


def on_the_cone_edge(usage: float) -> np.ndarray:
    """Tip forces of 1 N normal and ``usage`` N vertical friction on every finger."""
    return -(NORMALS + usage * np.array([0.0, 0.0, 1.0]))


@pytest.mark.parametrize(
    "settings",
    [
        {"drift_tolerance": -0.01},
        {"usage_steps": True},
        {"hold_time": np.inf},
        {"regrasp_drift": 0.005},  # below drift_tolerance
        {"friction": 0.0},
        {"slowdown": 1.5},
    ],
)
def test_bad_settings_are_refused(settings):
    with pytest.raises(InvalidInput, match="SlipSettings"):
        SlipSettings(**settings)


def test_drift_starts_a_slip_episode_that_squeezes_and_slows():
    guard = SlipGuard(SlipSettings(drift_tolerance=0.01, regrasp_drift=0.03, hold_time=1.0))
    guard.update(0.0, 0.005, None, NORMALS)
    assert not guard.active and guard.squeeze(1.0) == 1.0 and guard.cap_scale() == 1.0
    guard.update(0.1, 0.015, None, NORMALS)
    assert guard.active and guard.slips == 1
    assert guard.squeeze(1.0) == 2.0 and guard.cap_scale() == 0.5
    guard.update(0.9, 0.005, None, NORMALS)  # within hold_time of the last sign
    assert guard.active and guard.slips == 1
    guard.update(1.2, 0.005, None, NORMALS)
    assert not guard.active
    guard.update(1.3, 0.035, None, NORMALS)  # beyond regrasp_drift: end the grasp
    assert guard.release and guard.releases == 1 and guard.slips == 2
    guard.reset()
    assert (guard.slips, guard.releases, guard.release, guard.active) == (0, 0, False, False)


def test_a_grasp_that_shifted_once_gives_one_sign_and_a_creeping_one_many():
    shifted = SlipGuard(SlipSettings(drift_tolerance=0.01, hold_time=1.0))
    for k in range(3000):  # 1.2 cm shift at t = 0.1 s, then held still
        shifted.update(k * 1e-3, 0.0 if k < 100 else 0.012, None, NORMALS)
    assert shifted.slips == 1 and not shifted.active
    creeping = SlipGuard(SlipSettings(drift_tolerance=0.01, regrasp_drift=0.1, hold_time=0.2))
    for k in range(3000):  # 1 cm/s for 3 s: a sign at 1 cm and at 2 cm of drift
        creeping.update(k * 1e-3, 0.01 * k * 1e-3, None, NORMALS)
    assert creeping.slips == 2


def test_measured_forces_at_the_cone_edge_are_a_slip_after_usage_steps():
    guard = SlipGuard(SlipSettings(usage=0.9, usage_steps=20, friction=0.5))
    for k in range(19):
        guard.update(k * 1e-3, 0.0, on_the_cone_edge(0.48), NORMALS)
    assert not guard.active
    guard.update(0.019, 0.0, on_the_cone_edge(0.48), NORMALS)
    assert guard.active and guard.slips == 1
    other = SlipGuard(SlipSettings(usage=0.9, usage_steps=20, friction=0.5))
    for k in range(100):  # inside the cone (0.4 < 0.45) or interrupted: no slip
        forces = on_the_cone_edge(0.4 if k % 10 else 0.48)
        other.update(k * 1e-3, 0.0, forces, NORMALS)
    assert not other.active and other.slips == 0


def test_estimator_drift_is_the_cube_moving_within_the_grasp():
    estimator = CubeEstimator(pose_delay_steps=0)
    zero = np.zeros((3, 3))
    cube = np.array([0.0, 0.0, 0.05])
    estimator.update(0, cube, np.eye(3), TIPS, zero, True)
    # hand and cube move together by 3 cm: no drift
    estimator.update(1, cube + [0.03, 0.0, 0.0], np.eye(3), TIPS + [0.03, 0.0, 0.0], zero, True)
    assert estimator.slip == pytest.approx(0.0, abs=1e-12)
    # the cube slides 2 cm down through the fingers
    estimator.update(2, cube + [0.03, 0.0, -0.02], np.eye(3), TIPS + [0.03, 0.0, 0.0], zero, True)
    assert estimator.slip == pytest.approx(0.02)
    estimator.update(3, cube, np.eye(3), TIPS, zero, False)
    assert estimator.slip == 0.0


def scripted_slip(slip: SlipSettings | None, push: float = 1.0, after: int = 800):
    """The whole-hand controller lifts the cube (exact pose); ``after`` held steps a
    constant downward push of ``push`` [N] acts on the cube, more than the tips'
    friction at the default 1 N squeeze holds. Returns per step after the push: the
    drift, the commanded squeeze (NaN when not held), and the controller."""
    hand = trifingerpro(tau_max=0.396)
    sim = Simulator(hand)
    controller = make_controller(
        hand,
        inner="wholehand",
        grasp="triangle",
        joint_damping=JOINT_DAMPING,
        estimator=CubeEstimator(pose_delay_steps=0),
        slip=slip,
    )
    controller.reset(Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.08]])))
    obs = sim.reset()
    held_at, trace = None, []
    cube_body = sim.model.body("cube").id
    for k in range(4000):
        tau = controller.step(obs)
        assert np.all(np.abs(tau) <= hand.tau_max + 1e-12)
        obs = sim.step(tau)
        if held_at is None and controller.outer.grasp_held:
            held_at = k
        if held_at is not None and k == held_at + after:
            sim.data.xfrc_applied[cube_body, 2] = -push
        if held_at is not None and k > held_at + after:
            squeeze = getattr(controller.last_command, "squeeze", np.nan)
            trace.append((controller.outer.estimator.slip, float(np.max(squeeze))))
        if held_at is not None and k > held_at + after + 700:
            break
    assert held_at is not None, "the grasp did not close"
    return np.array(trace), controller


def test_a_scripted_slip_is_held_by_the_guard_and_lost_without_it():
    """1 N of push on the cube: the guard reads the measured forces on the cone's edge
    within a few tens of steps, doubles the squeeze, and the cube stays in the grasp
    (drift below 5 mm, no drop); without the guard the cube slides out of the fingers
    (drift beyond 2 cm) and only the drop check ends the grasp."""
    trace, guarded = scripted_slip(SlipSettings())
    assert guarded.outer.slip_guard.slips >= 1
    assert np.nanmax(trace[:, 1]) == 2.0  # the answer: twice the 1 N squeeze
    assert np.nanmax(trace[:, 0]) < 0.005
    info = guarded.episode_info()
    assert info["drops"] == 0 and info["slips"] >= 1 and info["slip_releases"] == 0

    trace, unguarded = scripted_slip(None)
    assert np.nanmax(trace[:, 0]) > 0.02
    assert unguarded.outer.drops == 1 and unguarded.episode_info()["slips"] is None


def test_the_estimator_centroid_is_numpys_mean_bit_for_bit() -> None:
    from handqp.control.cube_estimator import centroid_of

    rng = np.random.default_rng(6)
    for m in (1, 2, 3, 4, 5):
        for _ in range(200):
            points = rng.normal(size=(m, 3)) * 10.0 ** rng.integers(-6, 3)
            np.testing.assert_array_equal(centroid_of(points), points.sum(axis=0) / m)
    zeros = np.full((3, 3), -0.0)
    assert np.signbit(zeros.sum(axis=0) / 3).tolist() == np.signbit(centroid_of(zeros)).tolist()


def test_drift_signs_are_counted_within_an_episode_and_usage_alone_is_not_drifting():
    guard = SlipGuard(SlipSettings(usage=0.9, usage_steps=20, friction=0.5, hold_time=1.0))
    for k in range(50):  # forces on the cone's edge, no drift: active, not drifting
        guard.update(k * 1e-3, 0.0, on_the_cone_edge(0.48), NORMALS)
    assert guard.active and not guard.drifting and guard.drift_signs == 0
    guard.update(0.05, 0.012, on_the_cone_edge(0.48), NORMALS)  # 1.2 cm: a drift sign
    assert guard.drifting and guard.drift_signs == 1 and guard.slips == 1
    guard.update(0.06, 0.025, on_the_cone_edge(0.48), NORMALS)  # 1.3 cm more: another
    assert guard.drift_signs == 2 and guard.slips == 1  # the same episode
    guard.update(1.2, 0.025, None, NORMALS)  # 1.14 s after the last drift sign
    assert not guard.drifting and not guard.active
    guard.reset()
    assert (guard.drift_signs, guard.drifting) == (0, False)
