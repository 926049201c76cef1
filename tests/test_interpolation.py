"""Sub-goal interpolators: none, the paper's N equidistant points, the moving sub-goal."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control.interpolation import LinearInterpolation, MovingSubgoal, NoInterpolation
from handqp.errors import InvalidInput

START = np.array([0.0, 0.0, 0.0325])
GOAL = np.array([0.1, 0.05, 0.08])


def test_no_interpolation_returns_the_goal():
    interp = NoInterpolation()
    np.testing.assert_array_equal(interp.subgoal(START, GOAL), GOAL)


def test_linear_points_are_equidistant_and_end_on_the_waypoint():
    goal = np.array([0.1, 0.1 / 3.0, 0.07])  # values that do not sum exactly in floats
    interp = LinearInterpolation(n_points=7)
    first = interp.subgoal(START, goal)
    points = interp.points
    assert points.shape == (7, 3)
    np.testing.assert_array_equal(points[-1], goal)  # exactly, not up to rounding
    steps = np.diff(np.vstack([START, points]), axis=0)
    np.testing.assert_allclose(steps, np.tile((goal - START) / 7, (7, 1)), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1), np.linalg.norm(goal - START) / 7)
    np.testing.assert_allclose(first, START + (goal - START) / 7, atol=1e-15)
    # all on the segment
    for p in points:
        cross = np.cross(p - START, goal - START)
        assert np.linalg.norm(cross) < 1e-15


def test_linear_advances_when_the_cube_arrives():
    interp = LinearInterpolation(n_points=4, tolerance=0.01)
    p = interp.subgoal(START, GOAL)
    points = interp.points
    np.testing.assert_array_equal(p, points[0])
    # 1.5 cm away from the first sub-goal: stay
    np.testing.assert_array_equal(
        interp.subgoal(points[0] + np.array([0.015, 0, 0]), GOAL), points[0]
    )
    # within 1 cm: advance to the second
    np.testing.assert_array_equal(
        interp.subgoal(points[0] + np.array([0.005, 0, 0]), GOAL), points[1]
    )
    assert interp.index == 1
    # the cube on the second, then on the third: advance one at a time (3 cm apart)
    np.testing.assert_array_equal(interp.subgoal(points[1], GOAL), points[2])
    np.testing.assert_array_equal(interp.subgoal(points[2], GOAL), points[3])
    # the last one stays, even when reached
    np.testing.assert_array_equal(interp.subgoal(GOAL, GOAL), GOAL)
    assert interp.index == 3


def test_linear_restarts_from_the_cube_on_goal_change_and_reset():
    interp = LinearInterpolation(n_points=2)
    interp.subgoal(START, GOAL)
    cube = np.array([0.02, 0.0, 0.05])
    new_goal = np.array([-0.1, 0.0, 0.05])
    p = interp.subgoal(cube, new_goal)
    np.testing.assert_allclose(p, (cube + new_goal) / 2)
    interp.reset()
    p = interp.subgoal(new_goal, GOAL)
    np.testing.assert_allclose(p, (new_goal + GOAL) / 2)


def test_linear_time_schedule():
    interp = LinearInterpolation(n_points=3, tolerance=0.0, max_steps_per_point=3)
    got = [interp.subgoal(START, GOAL) for _ in range(8)]
    points = interp.points
    for k, p in enumerate(got):
        np.testing.assert_array_equal(p, points[min(k // 3, 2)])


def test_single_point_is_the_goal():
    interp = LinearInterpolation(n_points=1)
    np.testing.assert_array_equal(interp.subgoal(START, GOAL), GOAL)


def test_moving_subgoal_caps_the_distance():
    interp = MovingSubgoal()
    assert interp.max_distance == 0.07
    cube = START
    far = np.array([0.13, 0.0, 0.0325])
    s = interp.subgoal(cube, far)
    assert np.linalg.norm(s - cube) == pytest.approx(0.07, abs=1e-15)
    np.testing.assert_allclose(s, cube + np.array([0.07, 0.0, 0.0]), atol=1e-15)
    near = cube + np.array([0.03, 0.04, 0.0])  # 5 cm away: the goal itself
    np.testing.assert_array_equal(interp.subgoal(cube, near), near)
    # direction toward the goal, in 3D
    s = interp.subgoal(START, GOAL)
    direction = (GOAL - START) / np.linalg.norm(GOAL - START)
    np.testing.assert_allclose(s, START + 0.07 * direction, atol=1e-15)


def test_interpolator_validation():
    with pytest.raises(InvalidInput):
        LinearInterpolation(n_points=0)
    with pytest.raises(InvalidInput):
        LinearInterpolation(n_points=2.5)  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        LinearInterpolation(max_steps_per_point=0)
    with pytest.raises(InvalidInput):
        MovingSubgoal(max_distance=0.0)
    with pytest.raises(InvalidInput):
        NoInterpolation().subgoal(START, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InvalidInput):
        MovingSubgoal().subgoal(START[:2], GOAL)


def test_goal_change_test_is_the_norm_test():
    from handqp.control.vectors import moved as _moved
    from handqp.linalg import norm as _norm

    rng = np.random.default_rng(2)
    a = rng.normal(size=3)
    assert not _moved(a, a.copy(), 0.0)
    assert not _moved(np.array([0.0, -0.0, 1.0]), np.array([-0.0, 0.0, 1.0]), 0.0)
    assert not _moved(np.full(3, np.nan), np.full(3, np.nan), 0.0)  # NaN norm: not "moved"
    for _ in range(100):
        b = a + rng.normal(scale=1e-6, size=3)
        assert _moved(a, b, 1e-6) == (_norm(a - b) > 1e-6)
