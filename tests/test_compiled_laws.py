"""The compiled laws of the outer loop (rotation, drop check, sub-goals, PID) against
their numpy formulas."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control.drop_check import carry_grasp, grasp_matches
from handqp.control.interpolation import LinearInterpolation, MovingSubgoal, NoInterpolation
from handqp.control.pid import CubePID, PIDGains
from handqp.errors import InvalidInput
from handqp.rotations import quaternion_rotation

RNG_SEED = 11


def _rotation_numpy(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_quaternion_rotation_is_the_formula_and_refuses_zero():
    rng = np.random.default_rng(RNG_SEED)
    out = np.empty((3, 3))
    for _ in range(200):
        q = rng.normal(size=4) * 10 ** rng.uniform(-3, 2)
        assert quaternion_rotation(q, out)
        np.testing.assert_allclose(out, _rotation_numpy(q), rtol=0, atol=1e-15)
        np.testing.assert_allclose(out @ out.T, np.eye(3), atol=1e-14)
    out[:] = 7.0
    assert not quaternion_rotation(np.zeros(4), out)
    assert not quaternion_rotation(np.full(4, np.nan), out)
    assert np.all(out == 7.0)  # nothing written


def test_carry_grasp_moves_points_and_rotates_normals():
    rng = np.random.default_rng(RNG_SEED)
    m = 3
    local = rng.normal(size=(3 * m, 3))
    cube = rng.normal(size=3)
    rotation = _rotation_numpy(rng.normal(size=4))
    out = np.empty_like(local)
    carry_grasp(local, cube, rotation, out)
    want = local @ rotation.T
    want[: 2 * m] += cube
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-15)


@pytest.mark.parametrize("m", [1, 3, 4])
def test_grasp_matches_is_the_drop_check(m):
    rng = np.random.default_rng(m)
    agree = 0
    for _ in range(400):
        expected = rng.normal(scale=0.05, size=(m, 3))
        tips = expected + rng.normal(scale=0.04, size=(m, 3))
        centroid = np.linalg.norm(expected.mean(axis=0) - tips.mean(axis=0))
        want = centroid < 0.03 and np.linalg.norm(expected - tips) < 0.08
        got = grasp_matches(tips, expected, 0.03, 0.08)
        assert got == want
        agree += want
    assert 0 < agree < 400  # both answers occur


def test_compiled_interpolators_follow_their_definitions():
    cube = np.array([0.0, 0.0, 0.0325])
    goal = np.array([0.1, 0.0, 0.0325])
    linear = LinearInterpolation(n_points=4, tolerance=0.01)
    assert linear.points.shape == (0, 3)
    assert np.array_equal(linear.subgoal(cube, goal), cube + 0.25 * (goal - cube))
    np.testing.assert_array_equal(linear.points[-1], goal)  # the goal exactly
    # the cube within tolerance of the current sub-goal: advance to the next
    near = cube + 0.25 * (goal - cube) + np.array([0.0, 0.005, 0.0])
    np.testing.assert_allclose(linear.subgoal(near, goal), cube + 0.5 * (goal - cube))
    assert linear.index == 1
    moving = MovingSubgoal(max_distance=0.03)
    np.testing.assert_allclose(moving.subgoal(cube, goal), cube + [0.03, 0.0, 0.0], atol=1e-17)
    np.testing.assert_array_equal(moving.subgoal(goal - [0.02, 0, 0], goal), goal)
    assert np.array_equal(NoInterpolation().subgoal(cube, goal), goal)


def _held_inputs(rng: np.random.Generator, m: int = 3):
    cube = np.array([0.0, 0.0, 0.06]) + rng.normal(scale=0.002, size=3)
    quaternion = np.array([0.0, 0.0, 0.1, 1.0]) + rng.normal(scale=0.01, size=4)
    rotation = _rotation_numpy(quaternion)
    local = rng.normal(scale=0.04, size=(3 * m, 3))
    carried = local @ rotation.T
    tips = carried[:m] + cube + rng.normal(scale=0.001, size=(m, 3))
    return cube, quaternion, local, tips


def test_parameters_set_after_construction_reach_the_compiled_law():
    # the compiled functions read packed copies; the attributes must write them
    cube = np.array([0.0, 0.0, 0.0325])
    goal = np.array([0.1, 0.0, 0.0325])
    moving = MovingSubgoal(max_distance=0.05)
    moving.max_distance = 0.01
    np.testing.assert_allclose(moving.subgoal(cube, goal), cube + [0.01, 0.0, 0.0], atol=1e-17)
    linear = LinearInterpolation(n_points=4, tolerance=0.0)
    linear.tolerance = 0.03  # the first sub-goal (2.5 cm away) now counts as reached
    np.testing.assert_allclose(linear.subgoal(cube, goal), cube + 0.5 * (goal - cube))
    linear.max_steps_per_point = 2
    assert linear.max_steps_per_point == 2 and linear.n_points == 4
    with pytest.raises(InvalidInput):
        linear.tolerance = -1.0
    tips = cube + np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    pid = CubePID()
    pid.gains = PIDGains(k_into=0.0, k_i=0.0, gain_factor=1.0)
    np.testing.assert_allclose(pid.command(tips, cube, goal), np.tile(0.5 * (goal - cube), (3, 1)))
    with pytest.raises(InvalidInput):
        pid.gains = "fast"
