"""Tests of handqp.rrc.reward: the RRC 2021 per-step cost and cumulative reward."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from handqp.errors import InvalidInput
from handqp.rrc.reward import (
    XY_RANGE,
    Z_RANGE,
    cumulative_reward,
    step_cost,
    step_reward,
    step_rewards,
)
from handqp.rrc.trajectory import EPISODE_LENGTH, sample_trajectory


def test_ranges() -> None:
    assert XY_RANGE == 0.39
    assert Z_RANGE == 0.1


@pytest.mark.parametrize(
    ("goal", "cube", "expected"),
    [
        # xy distance 0.39 -> 0.39 / 0.39 = 1; z equal -> 0; cost (1 + 0) / 2 = 0.5.
        ((0.0, 0.0, 0.1), (0.39, 0.0, 0.1), 0.5),
        # xy equal; z off by 0.05 - 0.0325 = 0.0175 -> 0.175; cost 0.175 / 2 = 0.0875.
        ((0.1, 0.0, 0.05), (0.1, 0.0, 0.0325), 0.0875),
        # xy distance hypot(0.03, 0.04) = 0.05 -> 0.05 / 0.39 = 5/39; cost 5/78 = 0.0641026.
        ((0.0, 0.0, 0.05), (0.03, 0.04, 0.05), 5 / 78),
        # xy 0.05 -> 5/39, z 0.02 -> 0.2 = 1/5; cost (5/39 + 1/5) / 2 = 32/195 = 0.1641026.
        ((0.03, 0.04, 0.1), (0.0, 0.0, 0.08), 32 / 195),
        # z off by 0.1 -> 1; cost 1/2, independent of the sign of the offset.
        ((0.0, 0.0, 0.0325), (0.0, 0.0, 0.1325), 0.5),
        # xy (-0.078, 0) -> 0.078 / 0.39 = 0.2; z 0.01 -> 0.1; cost 0.3 / 2 = 0.15.
        ((-0.05, 0.02, 0.06), (0.028, 0.02, 0.05), 0.15),
        # On the goal: cost 0.
        ((0.05, -0.05, 0.07), (0.05, -0.05, 0.07), 0.0),
    ],
)
def test_step_cost_hand_computed(goal: tuple, cube: tuple, expected: float) -> None:
    cost = step_cost(np.array(goal), np.array(cube))
    assert isinstance(cost, float)
    assert cost == pytest.approx(expected, abs=1e-12)
    assert step_reward(np.array(goal), np.array(cube)) == pytest.approx(-expected, abs=1e-12)


def test_step_cost_reference_values_numeric() -> None:
    assert step_cost([0, 0, 0.1], [0.39, 0, 0.1]) == pytest.approx(0.5)
    assert step_cost([0.1, 0, 0.05], [0.1, 0, 0.0325]) == pytest.approx(0.0875)
    assert 5 / 78 == pytest.approx(0.0641026, abs=1e-7)
    assert 32 / 195 == pytest.approx(0.1641026, abs=1e-7)


def test_step_cost_is_not_squared_or_swapped() -> None:
    # xy and z terms scale linearly with distance and use their own range.
    assert step_cost([0, 0, 0.05], [0.078, 0, 0.05]) == pytest.approx(0.1)  # 0.2 / 2
    assert step_cost([0, 0, 0.05], [0.156, 0, 0.05]) == pytest.approx(0.2)  # 0.4 / 2
    assert step_cost([0, 0, 0.05], [0, 0, 0.07]) == pytest.approx(0.1)  # 0.2 / 2
    # xy uses the Euclidean norm, not the sum of |dx| + |dy|: hypot(0.039*3, 0.039*4).
    assert step_cost([0, 0, 0.05], [0.117, 0.156, 0.05]) == pytest.approx(0.25)  # 0.5 / 2


def test_step_cost_batched() -> None:
    goals = np.array([[0.0, 0.0, 0.1], [0.1, 0.0, 0.05], [0.0, 0.0, 0.05]])
    cubes = np.array([[0.39, 0.0, 0.1], [0.1, 0.0, 0.0325], [0.03, 0.04, 0.05]])
    cost = step_cost(goals, cubes)
    assert isinstance(cost, np.ndarray)
    assert cost.shape == (3,)
    np.testing.assert_allclose(cost, [0.5, 0.0875, 5 / 78], atol=1e-12)
    np.testing.assert_allclose(step_reward(goals, cubes), [-0.5, -0.0875, -5 / 78], atol=1e-12)
    # the episode loop's unchecked path gives the same values, bit for bit
    np.testing.assert_array_equal(step_rewards(goals, cubes), step_reward(goals, cubes))
    for i in range(3):
        assert cost[i] == pytest.approx(step_cost(goals[i], cubes[i]))


def test_cumulative_reward_of_constant_offset() -> None:
    goals = np.tile([0.0, 0.0, 0.05], (EPISODE_LENGTH, 1))
    # Offset 0.01 in z: cost 0.01 / 0.1 / 2 = 0.05 per step; 120 000 steps -> -6000.
    cubes = goals + [0.0, 0.0, 0.01]
    assert cumulative_reward(goals, cubes) == pytest.approx(-6000.0, rel=1e-9)
    # Offset (0.039, 0, 0.01): (0.1 + 0.1) / 2 = 0.1 per step -> -12000.
    cubes = goals + [0.039, 0.0, 0.01]
    assert cumulative_reward(goals, cubes) == pytest.approx(-12_000.0, rel=1e-9)
    # On the goal the whole episode: 0.
    assert cumulative_reward(goals, goals) == 0.0


def test_cumulative_reward_single_step_and_empty() -> None:
    assert cumulative_reward([0, 0, 0.1], [0.39, 0, 0.1]) == pytest.approx(-0.5)
    assert isinstance(cumulative_reward([0, 0, 0.1], [0.39, 0, 0.1]), float)
    assert cumulative_reward(np.zeros((0, 3)), np.zeros((0, 3))) == 0.0


def test_cumulative_reward_of_resting_cube_on_trajectory() -> None:
    # A cube resting at its start (0, 0, 0.0325) for a whole sampled episode: the score
    # is the sum over goals of (active steps) * (-cost of that goal).
    traj = sample_trajectory(np.random.default_rng(0))
    steps = np.arange(EPISODE_LENGTH)
    cube = np.array([0.0, 0.0, 0.0325])
    goals = traj.goals_for_steps(steps)
    total = cumulative_reward(goals, np.tile(cube, (EPISODE_LENGTH, 1)))
    durations = np.diff([*traj.start_steps.tolist(), EPISODE_LENGTH])
    expected = 0.0
    for goal, duration in zip(traj.goals, durations, strict=True):
        r_xy = math.hypot(goal[0], goal[1])
        expected -= duration * (r_xy / 0.39 + (goal[2] - 0.0325) / 0.1) / 2
    assert total == pytest.approx(expected, rel=1e-9)
    assert total < 0.0


@pytest.mark.parametrize(
    ("goal", "cube"),
    [
        (np.zeros(3), np.zeros((2, 3))),
        (np.zeros((2, 3)), np.zeros((3, 3))),
        (np.zeros(2), np.zeros(2)),
        (np.zeros((2, 4)), np.zeros((2, 4))),
        (np.zeros((1, 2, 3)), np.zeros((1, 2, 3))),
        (np.zeros(()), np.zeros(())),
    ],
)
def test_mismatched_or_wrong_shapes_rejected(goal: np.ndarray, cube: np.ndarray) -> None:
    with pytest.raises(InvalidInput, match="shape"):
        step_cost(goal, cube)
    with pytest.raises(InvalidInput, match="shape"):
        step_reward(goal, cube)
    with pytest.raises(InvalidInput, match="shape"):
        cumulative_reward(goal, cube)


@pytest.mark.parametrize(
    "cube", [[math.nan, 0, 0.05], [0, math.inf, 0.05], ["a", 0, 0.05], [None, 0, 0.05]]
)
def test_non_finite_or_non_numeric_rejected(cube: list) -> None:
    with pytest.raises(InvalidInput):
        step_cost([0, 0, 0.05], cube)
    with pytest.raises(InvalidInput):
        cumulative_reward([0, 0, 0.05], cube)


coordinate = st.floats(min_value=-0.5, max_value=0.5, allow_nan=False)
position = st.tuples(coordinate, coordinate, coordinate)


@settings(max_examples=200, deadline=None)
@given(goal=position, cube=position, other=position)
def test_cost_properties(goal: tuple, cube: tuple, other: tuple) -> None:
    c = step_cost(goal, cube)
    assert c >= 0.0
    assert c == pytest.approx(step_cost(cube, goal), abs=1e-15)  # symmetric
    # Triangle inequality (it is a weighted sum of two norms).
    assert c <= step_cost(goal, other) + step_cost(other, cube) + 1e-12
    # Reward is exactly the negated cost.
    assert step_reward(goal, cube) == -c
