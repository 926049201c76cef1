"""The episode runner: hook order, log contents, reward and controller faults."""

from __future__ import annotations

import numpy as np
import pytest

import handqp
from handqp.errors import ControllerError, InvalidInput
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


class CountingSimulator:
    """Another simulator: delegates to a Simulator and counts the steps it is asked for."""

    def __init__(self, sim: Simulator) -> None:
        self.sim, self.steps = sim, 0
        self.hand, self.control_dt = sim.hand, sim.control_dt

    def __getattr__(self, name: str):
        return getattr(self.sim, name)

    def step(self, tau: np.ndarray):
        self.steps += 1
        return self.sim.step(tau)


@pytest.mark.parametrize("mode", ["nan", "shape"])
def test_an_invalid_torque_never_reaches_another_simulator(sim: Simulator, mode: str) -> None:
    other = CountingSimulator(sim)
    with pytest.raises(ControllerError, match="invalid torque at step 7") as info:
        run_episode(other, FailsAt(7, mode), TRAJECTORY, steps=30)
    assert other.steps == 7 and len(info.value.log) == 7


def test_a_simulator_error_on_a_valid_torque_is_not_the_controllers(pro: handqp.HandModel) -> None:
    sim = Simulator(pro)
    step = sim.step

    def refuses_step_3(tau: np.ndarray):
        if sim.step_count == 3:
            raise InvalidInput("the simulator's own fault")
        return step(tau)

    sim.step = refuses_step_3  # type: ignore[method-assign]
    with pytest.raises(InvalidInput, match="own fault"):
        run_episode(sim, GravityHold(pro), TRAJECTORY, steps=10)
