"""The episode runner: hook order, log contents, reward and controller faults."""

from __future__ import annotations

import numpy as np
import pytest

import handqp
from handqp.errors import ControllerError
from handqp.rrc.reward import step_reward
from handqp.rrc.trajectory import Trajectory
from handqp.sim.episode import EpisodeLog, run_episode
from handqp.sim.simulator import Simulator

TRAJECTORY = Trajectory(
    start_steps=np.array([0, 50]), goals=np.array([[0, 0, 0.05], [0.05, 0, 0.08]])
)


class GravityHold:
    def __init__(self, hand: handqp.HandModel) -> None:
        self.hand = hand
        self.calls: list[str] = []
        self.seen_steps: list[int] = []

    def reset(self, trajectory: Trajectory) -> None:
        self.calls.append("reset")

    def step(self, observation) -> np.ndarray:
        self.calls.append("step")
        self.seen_steps.append(observation.step)
        return self.hand.state(observation.q, observation.dq).g


@pytest.fixture(scope="module")
def sim(pro: handqp.HandModel) -> Simulator:
    return Simulator(pro)


def test_log_and_summary(sim: Simulator, pro: handqp.HandModel) -> None:
    controller = GravityHold(pro)
    result = run_episode(sim, controller, TRAJECTORY, steps=100)
    log = result.log
    assert controller.calls[0] == "reset" and controller.calls.count("step") == 100
    assert controller.seen_steps == list(range(100))  # observe before each control step
    assert len(log) == 100 and np.all(np.isfinite(log.q))
    np.testing.assert_allclose(log.t, 0.001 * np.arange(1, 101))
    np.testing.assert_array_equal(log.goal[49], [0, 0, 0.05])
    np.testing.assert_array_equal(log.goal[50], [0.05, 0, 0.08])
    np.testing.assert_allclose(log.reward, step_reward(log.goal, log.cube_position))
    assert result.summary.cumulative_reward == pytest.approx(log.reward.sum())
    assert result.summary.steps == 100 and result.summary.real_time_factor > 0


def test_log_round_trip(sim: Simulator, pro: handqp.HandModel, tmp_path) -> None:
    log = run_episode(sim, GravityHold(pro), TRAJECTORY, steps=20).log
    log.save(tmp_path / "log.npz")
    back = EpisodeLog.load(tmp_path / "log.npz")
    for key, value in log.__dict__.items():
        np.testing.assert_array_equal(getattr(back, key), value)


class FailsAt:
    def __init__(self, step: int, mode: str) -> None:
        self.fail_step, self.mode = step, mode

    def reset(self, trajectory: Trajectory) -> None:
        pass

    def step(self, observation) -> np.ndarray:
        if observation.step < self.fail_step:
            return np.zeros(9)
        if self.mode == "raise":
            raise RuntimeError("boom")
        if self.mode == "nan":
            return np.full(9, np.nan)
        return np.zeros(4)


@pytest.mark.parametrize(
    ("mode", "match"),
    [
        ("raise", "raised at step 7"),
        ("nan", "invalid torque at step 7"),
        ("shape", "invalid torque at step 7"),
    ],
)
def test_controller_fault_names_step_and_keeps_log(sim: Simulator, mode: str, match: str) -> None:
    with pytest.raises(ControllerError, match=match) as info:
        run_episode(sim, FailsAt(7, mode), TRAJECTORY, steps=30)
    assert info.value.step == 7
    log = info.value.log
    assert isinstance(log, EpisodeLog) and len(log) == 7
    assert np.all(np.isfinite(log.q))


def test_same_inputs_same_log(sim: Simulator, pro: handqp.HandModel) -> None:
    a = run_episode(sim, GravityHold(pro), TRAJECTORY, steps=50).log
    b = run_episode(sim, GravityHold(pro), TRAJECTORY, steps=50).log
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.cube_position, b.cube_position)
