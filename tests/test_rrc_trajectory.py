"""Tests of handqp.rrc.trajectory: RRC 2021 goal sampling, validation and JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import handqp.rrc as rrc
from handqp.errors import (
    EmptyTrajectory,
    FirstTimeNotZero,
    GoalOutOfRange,
    HandQPError,
    InvalidInput,
    InvalidTrajectory,
    NonIncreasingTime,
)
from handqp.rrc.trajectory import (
    ARENA_RADIUS,
    EPISODE_LENGTH,
    FIRST_GOAL_DURATION,
    GOAL_DURATION,
    GOAL_RADIUS,
    GOAL_Z_MAX,
    GOAL_Z_MIN,
    Trajectory,
    sample_goal,
    sample_trajectory,
)
from handqp.rrc.world import CUBE_SIZE

RRC_STARTS = [0, 30_000, 40_000, 50_000, 60_000, 70_000, 80_000, 90_000, 100_000, 110_000]


def three_goals() -> Trajectory:
    """A small valid trajectory: goals A, B, C active from steps 0, 100, 250."""
    return Trajectory(
        start_steps=np.array([0, 100, 250]),
        goals=np.array([[0.0, 0.0, 0.05], [0.1, 0.0, 0.0325], [0.0, -0.1, 0.1]]),
    )


def assert_exact_class(excinfo: pytest.ExceptionInfo, cls: type) -> None:
    """The raised error is exactly ``cls``, not a sibling subclass."""
    assert type(excinfo.value) is cls, f"raised {type(excinfo.value).__name__}: {excinfo.value}"


# --- constants ------------------------------------------------------------------


def test_constants_match_rrc_2021() -> None:
    assert EPISODE_LENGTH == 120_000
    assert FIRST_GOAL_DURATION == 30_000
    assert GOAL_DURATION == 10_000
    assert ARENA_RADIUS == 0.195
    assert CUBE_SIZE == 0.065
    # 0.195 - 0.065 * 0.8660254 = 0.195 - 0.0562917 = 0.1387083
    assert GOAL_RADIUS == pytest.approx(0.1387083, abs=1e-7)
    assert GOAL_Z_MIN == 0.0325
    assert GOAL_Z_MAX == 0.1


def test_package_all_is_sorted_and_importable() -> None:
    assert rrc.__all__ == sorted(rrc.__all__)
    for name in rrc.__all__:
        assert hasattr(rrc, name), name
    assert rrc.Trajectory is Trajectory
    assert "cost" in rrc.__doc__ and "0.39" in rrc.__doc__


# --- sampling -------------------------------------------------------------------


def test_default_trajectory_has_rrc_timing() -> None:
    traj = sample_trajectory(np.random.default_rng(1))
    assert len(traj) == 10
    assert traj.start_steps.tolist() == RRC_STARTS
    assert traj.start_steps.dtype == np.int64
    assert traj.goals.shape == (10, 3)
    # First goal lasts 30 000 steps, every other one 10 000, the last one until the end.
    durations = np.diff([*traj.start_steps.tolist(), EPISODE_LENGTH])
    assert durations.tolist() == [30_000] + [10_000] * 9


@pytest.mark.parametrize("seed", range(200))
def test_sampled_goals_are_inside_goal_space(seed: int) -> None:
    traj = sample_trajectory(np.random.default_rng(seed))
    assert traj.start_steps.tolist() == RRC_STARTS
    radius = np.hypot(traj.goals[:, 0], traj.goals[:, 1])
    assert np.all(radius <= GOAL_RADIUS)
    assert np.all(traj.goals[:, 2] >= GOAL_Z_MIN)
    assert np.all(traj.goals[:, 2] <= GOAL_Z_MAX)


def test_custom_timing() -> None:
    traj = sample_trajectory(
        np.random.default_rng(0), episode_length=1000, first_duration=300, goal_duration=200
    )
    # 0, then 300, 500, 700, 900 (1100 is past the end).
    assert traj.start_steps.tolist() == [0, 300, 500, 700, 900]
    single = sample_trajectory(np.random.default_rng(0), episode_length=100, first_duration=100)
    assert single.start_steps.tolist() == [0]


def test_same_seed_same_trajectory_and_different_seed_differs() -> None:
    a = sample_trajectory(np.random.default_rng(42))
    b = sample_trajectory(np.random.default_rng(42))
    c = sample_trajectory(np.random.default_rng(43))
    assert np.array_equal(a.goals, b.goals)
    assert np.array_equal(a.start_steps, b.start_steps)
    assert a == b
    assert hash(a) == hash(b)
    assert not np.allclose(a.goals, c.goals)
    assert a != c


def test_goals_within_a_trajectory_differ() -> None:
    traj = sample_trajectory(np.random.default_rng(7))
    assert len(np.unique(traj.goals, axis=0)) == len(traj)


def test_sample_goal_is_area_uniform_in_disc_and_z_uniform() -> None:
    rng = np.random.default_rng(2021)
    n = 20_000
    samples = np.array([sample_goal(rng) for _ in range(n)])
    assert samples.shape == (n, 3)
    r = np.hypot(samples[:, 0], samples[:, 1])
    assert r.max() <= GOAL_RADIUS
    # Area-uniform: P(r < R / sqrt(2)) = 1/2 (half the area). A radius-uniform
    # sampler would give 1/sqrt(2) = 0.707. Std of the fraction: sqrt(0.25 / n) = 0.0035.
    inner = np.mean(r < GOAL_RADIUS / math.sqrt(2))
    assert abs(inner - 0.5) < 0.02
    # P(r < R / 2) = 1/4 for area-uniform (0.5 for radius-uniform).
    assert abs(np.mean(r < GOAL_RADIUS / 2) - 0.25) < 0.02
    # Angle uniform: each quadrant holds a quarter of the samples.
    for sx, sy in [(1, 1), (-1, 1), (-1, -1), (1, -1)]:
        quadrant = np.mean((sx * samples[:, 0] > 0) & (sy * samples[:, 1] > 0))
        assert abs(quadrant - 0.25) < 0.02
    # z uniform in [0.0325, 0.1]: mean 0.06625, half the samples below it.
    z = samples[:, 2]
    assert z.min() >= GOAL_Z_MIN and z.max() <= GOAL_Z_MAX
    assert abs(z.mean() - 0.06625) < 0.001
    assert abs(np.mean(z < 0.06625) - 0.5) < 0.02
    # It actually covers the range (not a constant or a narrow band).
    assert r.max() > 0.99 * GOAL_RADIUS
    assert z.min() < GOAL_Z_MIN + 0.001 and z.max() > GOAL_Z_MAX - 0.001


@pytest.mark.parametrize("bad_rng", [0, None, np.random.RandomState(0), "seed"])
def test_sampling_rejects_non_generator(bad_rng: object) -> None:
    with pytest.raises(InvalidInput, match="Generator"):
        sample_goal(bad_rng)  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="Generator"):
        sample_trajectory(bad_rng)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"episode_length": 0},
        {"first_duration": -1},
        {"goal_duration": 0},
        {"goal_duration": 2.5},
        {"episode_length": True},
    ],
)
def test_sampling_rejects_bad_durations(kwargs: dict) -> None:
    with pytest.raises(InvalidInput, match="positive integer"):
        sample_trajectory(np.random.default_rng(0), **kwargs)


# --- validation: one test per rule ----------------------------------------------


def test_empty_trajectory() -> None:
    with pytest.raises(EmptyTrajectory, match="no waypoint") as excinfo:
        Trajectory(start_steps=np.array([], dtype=np.int64), goals=np.zeros((0, 3)))
    assert_exact_class(excinfo, EmptyTrajectory)
    with pytest.raises(EmptyTrajectory):
        Trajectory.from_list([])


def test_first_time_not_zero() -> None:
    with pytest.raises(FirstTimeNotZero, match="step 5.*must start at step 0") as excinfo:
        Trajectory(start_steps=[5, 10], goals=[[0, 0, 0.05], [0, 0, 0.05]])
    assert_exact_class(excinfo, FirstTimeNotZero)


def test_non_increasing_time_names_index() -> None:
    goals = [[0, 0, 0.05]] * 4
    with pytest.raises(NonIncreasingTime, match="waypoint 2 starts at step 100") as excinfo:
        Trajectory(start_steps=[0, 100, 100, 200], goals=goals)
    assert_exact_class(excinfo, NonIncreasingTime)
    assert "strictly increasing" in str(excinfo.value)
    with pytest.raises(NonIncreasingTime, match="waypoint 3 starts at step 150"):
        Trajectory(start_steps=[0, 100, 200, 150], goals=goals)


def test_goal_xy_outside_disc() -> None:
    # (0.1, 0.1) has radius 0.1414 > 0.1387.
    with pytest.raises(GoalOutOfRange, match="goal 1") as excinfo:
        Trajectory(start_steps=[0, 10], goals=[[0, 0, 0.05], [0.1, 0.1, 0.05]])
    assert_exact_class(excinfo, GoalOutOfRange)
    message = str(excinfo.value)
    assert "0.141421" in message  # the offending radius
    assert "0.138708" in message  # the valid radius


def test_goal_z_below_floor_and_above_max() -> None:
    with pytest.raises(GoalOutOfRange, match=r"goal 0 .*z = 0\.03 m.*\[0\.0325, 0\.1\]") as excinfo:
        Trajectory(start_steps=[0], goals=[[0, 0, 0.03]])
    assert_exact_class(excinfo, GoalOutOfRange)
    with pytest.raises(GoalOutOfRange, match=r"goal 1 .*z = 0\.11 m"):
        Trajectory(start_steps=[0, 1], goals=[[0, 0, 0.05], [0, 0, 0.11]])


def test_goal_on_boundary_and_within_tolerance_is_accepted() -> None:
    edge = GOAL_RADIUS / math.sqrt(2)
    traj = Trajectory(
        start_steps=[0, 1, 2, 3],
        goals=[
            [GOAL_RADIUS, 0, GOAL_Z_MIN],
            [edge, -edge, GOAL_Z_MAX],
            [0, GOAL_RADIUS + 5e-10, GOAL_Z_MIN - 5e-10],
            [0, 0, GOAL_Z_MAX + 5e-10],
        ],
    )
    assert len(traj) == 4
    with pytest.raises(GoalOutOfRange):
        Trajectory(start_steps=[0], goals=[[GOAL_RADIUS + 1e-6, 0, 0.05]])
    with pytest.raises(GoalOutOfRange):
        Trajectory(start_steps=[0], goals=[[0, 0, GOAL_Z_MAX + 1e-6]])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_goal_is_invalid_not_out_of_range(bad: float) -> None:
    with pytest.raises(InvalidTrajectory, match="goal 1 .*not finite") as excinfo:
        Trajectory(start_steps=[0, 10], goals=[[0, 0, 0.05], [bad, 0, 0.05]])
    assert_exact_class(excinfo, InvalidTrajectory)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_time_is_invalid(bad: float) -> None:
    with pytest.raises(InvalidTrajectory, match="entry 1") as excinfo:
        Trajectory(start_steps=[0.0, bad], goals=[[0, 0, 0.05]] * 2)
    assert_exact_class(excinfo, InvalidTrajectory)


def test_non_integer_time_is_invalid() -> None:
    with pytest.raises(InvalidTrajectory, match="entry 1 is 10.5, not a whole number") as excinfo:
        Trajectory(start_steps=[0.0, 10.5], goals=[[0, 0, 0.05]] * 2)
    assert_exact_class(excinfo, InvalidTrajectory)
    # Whole floats are fine and stored as int64.
    traj = Trajectory(start_steps=[0.0, 10.0], goals=[[0, 0, 0.05]] * 2)
    assert traj.start_steps.dtype == np.int64
    assert traj.start_steps.tolist() == [0, 10]


def test_negative_time_is_invalid() -> None:
    with pytest.raises(InvalidTrajectory, match="entry 1 is -5.*non-negative") as excinfo:
        Trajectory(start_steps=[0, -5], goals=[[0, 0, 0.05]] * 2)
    assert_exact_class(excinfo, InvalidTrajectory)


@pytest.mark.parametrize(
    ("steps", "goals", "pattern"),
    [
        ([[0, 1]], [[0, 0, 0.05], [0, 0, 0.05]], r"start_steps must have shape \(n,\)"),
        ([0, 1], [[0, 0, 0.05]], r"shape \(n, 3\) = \(2, 3\).*got shape \(1, 3\)"),
        ([0], [0, 0, 0.05], r"got shape \(3,\)"),
        ([0], [[0, 0]], r"got shape \(1, 2\)"),
        ([0], [[0, 0, 0.05, 1]], r"got shape \(1, 4\)"),
    ],
)
def test_wrong_shapes_are_invalid(steps: object, goals: object, pattern: str) -> None:
    with pytest.raises(InvalidTrajectory, match=pattern) as excinfo:
        Trajectory(start_steps=steps, goals=goals)  # type: ignore[arg-type]
    assert_exact_class(excinfo, InvalidTrajectory)


@pytest.mark.parametrize(
    ("steps", "goals"),
    [
        (["0"], [[0, 0, 0.05]]),
        ([0], [["a", 0, 0.05]]),
        ([True], [[0, 0, 0.05]]),
        ([0], [[None, 0, 0.05]]),
        ([0], [[0, [0, 1], 0.05]]),
        ([0 + 1j], [[0, 0, 0.05]]),
    ],
)
def test_non_numeric_data_is_invalid(steps: object, goals: object) -> None:
    with pytest.raises(InvalidTrajectory) as excinfo:
        Trajectory(start_steps=steps, goals=goals)  # type: ignore[arg-type]
    assert_exact_class(excinfo, InvalidTrajectory)


def test_errors_are_handqp_errors() -> None:
    for cls in (EmptyTrajectory, FirstTimeNotZero, NonIncreasingTime, GoalOutOfRange):
        assert issubclass(cls, InvalidTrajectory)
    assert issubclass(InvalidTrajectory, HandQPError)


# --- immutability ---------------------------------------------------------------


def test_trajectory_is_immutable_and_copies_inputs() -> None:
    steps = np.array([0, 100])
    goals = np.array([[0.0, 0.0, 0.05], [0.1, 0.0, 0.05]])
    traj = Trajectory(start_steps=steps, goals=goals)
    steps[1] = 5
    goals[0, 0] = 9.0
    assert traj.start_steps.tolist() == [0, 100]
    assert traj.goals[0, 0] == 0.0
    with pytest.raises(ValueError):
        traj.goals[0, 0] = 1.0
    with pytest.raises(ValueError):
        traj.start_steps[0] = 1
    with pytest.raises(AttributeError):
        traj.goals = np.zeros((2, 3))  # type: ignore[misc]
    # goal_at returns a copy the caller may modify.
    g = traj.goal_at(0)
    g[0] = 5.0
    assert traj.goals[0, 0] == 0.0


# --- lookup ---------------------------------------------------------------------


def test_active_index_and_goal_at_boundaries() -> None:
    traj = three_goals()
    expected = {0: 0, 1: 0, 99: 0, 100: 1, 101: 1, 249: 1, 250: 2, 10**9: 2}
    for step, index in expected.items():
        assert traj.active_index(step) == index, step
        np.testing.assert_array_equal(traj.goal_at(step), traj.goals[index])
    assert traj.goal_at(100).shape == (3,)
    np.testing.assert_array_equal(traj.goal_at(99), [0.0, 0.0, 0.05])
    np.testing.assert_array_equal(traj.goal_at(100), [0.1, 0.0, 0.0325])
    assert traj.active_index(np.int64(250)) == 2
    assert isinstance(traj.active_index(np.int32(7)), int)


def test_rrc_goal_switches() -> None:
    traj = sample_trajectory(np.random.default_rng(3))
    assert traj.active_index(29_999) == 0
    assert traj.active_index(30_000) == 1
    assert traj.active_index(39_999) == 1
    assert traj.active_index(40_000) == 2
    assert traj.active_index(EPISODE_LENGTH - 1) == 9


def test_goals_for_steps_matches_goal_at() -> None:
    traj = three_goals()
    steps = np.array([250, 0, 99, 100, 249, 5000, 1])
    result = traj.goals_for_steps(steps)
    assert result.shape == (7, 3)
    expected_index = [2, 0, 0, 1, 1, 2, 0]
    np.testing.assert_array_equal(result, traj.goals[expected_index])
    for row, step in zip(result, steps, strict=True):
        np.testing.assert_array_equal(row, traj.goal_at(int(step)))
    assert traj.goals_for_steps(np.array([], dtype=np.int64)).shape == (0, 3)


def test_goals_for_steps_over_full_episode_counts_durations() -> None:
    traj = sample_trajectory(np.random.default_rng(5))
    all_goals = traj.goals_for_steps(np.arange(EPISODE_LENGTH))
    assert all_goals.shape == (EPISODE_LENGTH, 3)
    counts = [int(np.all(all_goals == g, axis=1).sum()) for g in traj.goals]
    assert counts == [30_000] + [10_000] * 9


@pytest.mark.parametrize("step", [-1, 1.5, "3", None, True, math.nan])
def test_active_index_rejects_bad_step(step: object) -> None:
    with pytest.raises(InvalidInput):
        three_goals().active_index(step)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "steps", [np.array([0, -1]), np.array([0.5]), np.array([[0, 1]]), np.array(["a"])]
)
def test_goals_for_steps_rejects_bad_steps(steps: np.ndarray) -> None:
    with pytest.raises(InvalidInput):
        three_goals().goals_for_steps(steps)


# --- list and JSON --------------------------------------------------------------


def test_to_list_format() -> None:
    data = three_goals().to_list()
    assert data == [
        [0, [0.0, 0.0, 0.05]],
        [100, [0.1, 0.0, 0.0325]],
        [250, [0.0, -0.1, 0.1]],
    ]
    assert type(data[1][0]) is int
    assert all(type(c) is float for c in data[1][1])
    json.dumps(data)  # plain Python types only


def test_from_list_round_trip() -> None:
    traj = sample_trajectory(np.random.default_rng(11))
    again = Trajectory.from_list(traj.to_list())
    assert again == traj
    assert Trajectory.from_list([(0, (0.0, 0.0, 0.05))]).goals.tolist() == [[0.0, 0.0, 0.05]]


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ([[0, [0, 0, 0.05]], [10, [0, 0]]], "entry 1 has goal"),
        ([[0, [0, 0, 0.05]], [10]], "entry 1 is"),
        ([[0, [0, 0, 0.05]], [10, [0, 0, 0.05], 3]], "entry 1 is"),
        ([[0, [0, 0, 0.05]], "abc"], "entry 1 is"),
        ([[0, [0, 0, 0.05]], 7], "entry 1 is"),
        ([["0", [0, 0, 0.05]]], "entry 0 has start step"),
        ([[None, [0, 0, 0.05]]], "entry 0 has start step"),
        ([[0, [0, "x", 0.05]]], "entry 0 has goal"),
        ([[0, "xyz"]], "entry 0 has goal"),
        ([[0, {"x": 0, "y": 0, "z": 0.05}]], "entry 0 has goal"),
        ({"0": [0, 0, 0.05]}, "list of"),
        ("[[0, [0, 0, 0.05]]]", "list of"),
    ],
)
def test_from_list_malformed_entries(data: object, pattern: str) -> None:
    with pytest.raises(InvalidTrajectory, match=pattern) as excinfo:
        Trajectory.from_list(data)  # type: ignore[arg-type]
    assert_exact_class(excinfo, InvalidTrajectory)


def test_from_list_applies_the_rules() -> None:
    with pytest.raises(FirstTimeNotZero):
        Trajectory.from_list([[1, [0, 0, 0.05]]])
    with pytest.raises(NonIncreasingTime):
        Trajectory.from_list([[0, [0, 0, 0.05]], [0, [0, 0, 0.05]]])
    with pytest.raises(GoalOutOfRange):
        Trajectory.from_list([[0, [0.2, 0, 0.05]]])


def test_json_round_trip(tmp_path) -> None:
    traj = sample_trajectory(np.random.default_rng(99))
    path = tmp_path / "goal.json"
    traj.save_json(path)
    raw = json.loads(path.read_text())
    assert [entry[0] for entry in raw] == RRC_STARTS
    assert len(raw[0][1]) == 3
    loaded = Trajectory.load_json(path)
    assert loaded == traj
    np.testing.assert_array_equal(loaded.goals, traj.goals)  # exact: repr of floats
    assert Trajectory.load_json(str(path)) == traj


def test_load_rrc_style_json_file(tmp_path) -> None:
    path = tmp_path / "rrc.json"
    path.write_text("[[0, [0.0, 0.0, 0.0325]], [30000, [0.05, -0.02, 0.07]]]")
    traj = Trajectory.load_json(path)
    assert traj.start_steps.tolist() == [0, 30_000]
    np.testing.assert_array_equal(traj.goal_at(30_000), [0.05, -0.02, 0.07])


def test_load_json_missing_file(tmp_path) -> None:
    path = tmp_path / "nope.json"
    with pytest.raises(InvalidTrajectory, match="nope.json") as excinfo:
        Trajectory.load_json(path)
    assert_exact_class(excinfo, InvalidTrajectory)


def test_load_json_bad_json(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("[[0, [0, 0, 0.05]")
    with pytest.raises(InvalidTrajectory, match="bad.json.*not valid JSON") as excinfo:
        Trajectory.load_json(path)
    assert_exact_class(excinfo, InvalidTrajectory)


def test_load_json_rule_violation_keeps_class_and_names_path(tmp_path) -> None:
    path = tmp_path / "late.json"
    path.write_text("[[5, [0, 0, 0.05]]]")
    with pytest.raises(FirstTimeNotZero, match="late.json.*step 5"):
        Trajectory.load_json(path)
    path.write_text("[]")
    with pytest.raises(EmptyTrajectory, match="late.json"):
        Trajectory.load_json(path)


def test_save_json_to_missing_directory(tmp_path) -> None:
    with pytest.raises(InvalidInput, match="cannot write"):
        three_goals().save_json(tmp_path / "no" / "such" / "dir.json")


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_round_trip_property(seed: int) -> None:
    traj = sample_trajectory(np.random.default_rng(seed))
    assert Trajectory.from_list(json.loads(json.dumps(traj.to_list()))) == traj
