"""The pybullet engine (the official TriFingerPlatform) and the engine selection.

Tests that need ``trifinger_simulation`` skip cleanly without it
(``pip install 'handqp[pybullet]'``).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

import handqp
from handqp.bench.configs import VARIANTS, variant_trajectory
from handqp.control.controller import make_controller
from handqp.errors import EngineNotAvailable, InvalidInput
from handqp.rrc.reward import step_reward
from handqp.sim import SceneConfig, Simulator, run_episode
from handqp.sim.camera import OFFICIAL_CAMERA, CubeTracker
from handqp.sim.engine import benchmark_simulator, make_simulator
from handqp.sim.pybullet import PyBulletSimulator, pybullet_available

needs_pybullet = pytest.mark.skipif(
    not pybullet_available(), reason="needs the official simulator: pip install 'handqp[pybullet]'"
)


@pytest.fixture(scope="module")
def hand() -> handqp.HandModel:
    return VARIANTS["nominal"].hand()


def test_unknown_engine_and_unsupported_options(hand: handqp.HandModel) -> None:
    with pytest.raises(InvalidInput, match="valid: mujoco, pybullet"):
        make_simulator("bullet", hand)
    with pytest.raises(InvalidInput, match="scene"):
        make_simulator("pybullet", hand, scene=SceneConfig())
    with pytest.raises(InvalidInput, match="official world only"):
        benchmark_simulator("pybullet", VARIANTS["mass-2x"], hand)
    with pytest.raises(InvalidInput, match="perturb"):
        benchmark_simulator("pybullet", VARIANTS["nominal"], hand, perturb=True)
    sim = benchmark_simulator("mujoco", VARIANTS["nominal"], hand)
    assert isinstance(sim, Simulator) and sim.camera == OFFICIAL_CAMERA
    assert benchmark_simulator("mujoco", VARIANTS["exact-pose"], hand).camera is None


def test_missing_package_names_the_pip_command(
    hand: handqp.HandModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "trifinger_simulation", None)  # import fails
    assert not pybullet_available()
    with pytest.raises(EngineNotAvailable, match=r"pip install 'handqp\[pybullet\]'"):
        PyBulletSimulator(hand)


@needs_pybullet
def test_platform_internals_the_engine_relies_on() -> None:
    """Pinned trifinger-simulation 2.0.0 internals: the per-step log list (emptied)
    and SimFinger's disconnect (called on reset)."""
    import trifinger_simulation
    from trifinger_simulation.trifinger_platform import TriFingerPlatform

    assert trifinger_simulation.__version__ == "2.0.0"
    platform = TriFingerPlatform()
    assert isinstance(platform._action_log["actions"], list)
    assert callable(platform.simfinger._disconnect_from_pybullet)
    assert platform.simfinger.max_motor_torque == 0.396
    platform.simfinger._disconnect_from_pybullet()


@needs_pybullet
def test_camera_protocol_matches_the_platform_step_by_step() -> None:
    """The cube is moved before every action; the pose the platform delivers at step k
    equals what CubeTracker delivers for the same true poses."""
    from trifinger_simulation.trifinger_platform import TriFingerPlatform

    platform = TriFingerPlatform()
    try:
        tracker = CubeTracker(OFFICIAL_CAMERA)
        position, orientation = (np.array(x) for x in platform.cube.get_state())
        tracker.reset(position, orientation)
        action = platform.Action(torque=np.zeros(9))
        delivered, expected = [], []
        for k in range(450):
            platform.cube.set_state([0.001 * k, 0.0, 0.0325], [0.0, 0.0, 0.0, 1.0])
            position, orientation = (np.array(x) for x in platform.cube.get_state())
            t = platform.append_desired_action(action)
            assert t == k
            delivered.append(platform.get_camera_observation(t).object_pose.position)
            expected.append(tracker.observe(k, position, orientation)[0])
        np.testing.assert_allclose(delivered, expected, atol=1e-12)
        # the schedule is not trivial: three different poses were delivered
        assert len({round(float(p[0]), 6) for p in delivered}) >= 4
    finally:
        platform.simfinger._disconnect_from_pybullet()


@needs_pybullet
def test_observation_is_what_the_platform_delivers(hand: handqp.HandModel) -> None:
    sim = PyBulletSimulator(hand)
    obs = sim.reset()
    np.testing.assert_allclose(obs.q, hand.q_default)
    assert obs.tip_forces is None and obs.contact_torque is None
    np.testing.assert_allclose(obs.tip_force_sensor, 0.05)  # no contact
    tau = np.full(9, 1.0)
    for _ in range(3):
        obs = sim.step(tau)
    robot = sim.platform.get_robot_observation(sim.platform.get_current_timeindex())
    np.testing.assert_array_equal(obs.q, robot.position)
    # the platform clips at 0.396 and subtracts its damping: never above the clip
    assert np.all(obs.tau <= 0.396) and obs.step == 3


@needs_pybullet
def test_episode_reward_equals_evaluate_state(hand: handqp.HandModel) -> None:
    """run_episode's per-step reward in the pybullet engine is minus the official
    move_cube_on_trajectory.evaluate_state of the platform's camera pose."""
    from trifinger_simulation.tasks import move_cube_on_trajectory as mct

    trajectory = variant_trajectory(VARIANTS["nominal"], 1)
    official = [
        (int(t), list(goal))
        for t, goal in zip(trajectory.start_steps, trajectory.goals, strict=True)
    ]

    class Recording(PyBulletSimulator):
        def step(self, tau: np.ndarray) -> handqp.Observation:
            obs = super().step(tau)
            t = self.platform.get_current_timeindex()
            pose = self.platform.get_camera_observation(t).filtered_object_pose
            self.rewards.append(-mct.evaluate_state(official, t, pose.position))
            return obs

    sim = Recording(hand)
    sim.rewards = []
    controller = make_controller(hand, inner="pinv", grasp="triangle")
    result = run_episode(sim, controller, trajectory, steps=2500)
    np.testing.assert_allclose(result.log.reward, sim.rewards, rtol=0, atol=1e-12)
    assert result.summary.cumulative_reward == pytest.approx(sum(sim.rewards), abs=1e-9)
    # the scored pose is the delayed one, not the true one the log keeps (the cube moved)
    assert controller.outer.state_machine.grasps == 1
    true_reward = step_reward(result.log.goal, result.log.cube_position)
    assert np.max(np.abs(true_reward - result.log.reward)) > 1e-4
