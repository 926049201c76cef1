"""CarryLaw against its formulas written out: the capped PID in cube-acceleration units,
the anti-windup zone, the clearance above the table and the held orientation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handqp.control.carry import CarryLaw, ObjectGains
from handqp.rotations import rotation_z

GAINS = ObjectGains()
TIPS = np.array([[0.05, 0.0, 0.03], [-0.025, 0.04, 0.03], [-0.025, -0.04, 0.03]])
NORMALS = np.array([[-1.0, 0.0, 0.0], [0.5, -0.8, 0.0], [0.5, 0.8, 0.0]])


def held_law(position: np.ndarray) -> CarryLaw:
    law = CarryLaw(GAINS)
    law.hold(TIPS, NORMALS, position, np.eye(3))
    return law


def capped(x: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.sqrt(x @ x))
    return x if n <= limit else x * limit / n


def test_far_reference_is_capped_speed_and_acceleration():
    c = np.array([0.0, 0.0, 0.0325])
    goal = np.array([0.1, 0.05, 0.0325])
    law = held_law(c)
    target, error = law.advance(0.0, c, goal, None)
    # 11 cm away horizontally: the reference is raised to the clearance height
    assert target[2] == pytest.approx(GAINS.rest_height + GAINS.clearance)
    np.testing.assert_allclose(error, target - c)
    v = np.array([0.01, 0.0, 0.0])
    a, alpha = law.accelerations(error, v, np.eye(3), np.zeros(3), scale=0.5)
    v_des = capped(GAINS.position_gain * error, 0.5 * GAINS.max_speed)
    expected = capped(GAINS.velocity_gain * (v_des - v), 0.5 * GAINS.max_acceleration)
    np.testing.assert_allclose(a, expected, rtol=1e-12)
    assert float(np.sqrt(a @ a)) == pytest.approx(0.5 * GAINS.max_acceleration)
    np.testing.assert_allclose(alpha, 0.0, atol=1e-12)


def test_integral_runs_only_inside_the_zone_and_restarts_with_the_goal():
    c = np.array([0.0, 0.0, 0.06])
    goal = c + np.array([0.01, 0.0, 0.0])  # inside the 2 cm zone
    law = held_law(c)
    dt = 0.001
    for k in range(5):
        _, error = law.advance(k * dt, c, goal, None)
    a, _ = law.accelerations(error, np.zeros(3), np.eye(3), np.zeros(3))
    # four intervals of dt integrated (the first step has none)
    integral = 4 * dt * error
    expected = GAINS.velocity_gain * GAINS.position_gain * error + GAINS.integral_gain * integral
    np.testing.assert_allclose(a, expected, rtol=1e-12)
    moved = goal + np.array([0.0, 0.015, 0.0])  # a new goal: the integral restarts
    _, error = law.advance(5 * dt, c, moved, None)  # ... from this step's interval alone
    a, _ = law.accelerations(error, np.zeros(3), np.eye(3), np.zeros(3))
    expected = GAINS.velocity_gain * GAINS.position_gain * error + GAINS.integral_gain * dt * error
    np.testing.assert_allclose(a, expected, rtol=1e-12)


def test_orientation_is_held_at_the_grasp_time_one():
    c = np.array([0.0, 0.0, 0.06])
    law = held_law(c)
    turned = rotation_z(0.1)  # the cube turned by 0.1 rad about z since the grasp
    omega = np.array([0.0, 0.0, 0.2])
    _, error = law.advance(0.0, c, c, None)
    _, alpha = law.accelerations(error, np.zeros(3), turned, omega)
    expected = (
        GAINS.orientation_gain * np.array([0.0, 0.0, -0.1]) - GAINS.orientation_damping * omega
    )
    np.testing.assert_allclose(alpha, capped(expected, GAINS.max_angular_acceleration), rtol=1e-9)


def test_grasp_is_carried_with_the_pose():
    c = np.array([0.01, -0.02, 0.0325])
    law = held_law(c)
    law.hold(TIPS + 1.0, NORMALS, c, np.eye(3))  # a second hold() keeps the first grasp
    moved, turn = c + np.array([0.05, 0.0, 0.04]), rotation_z(math.pi / 6)
    np.testing.assert_allclose(law.tip_targets(moved, turn), moved + (TIPS - c) @ turn.T)
    np.testing.assert_allclose(law.contact_normals(turn), NORMALS @ turn.T)
    law.reset()
    law.hold(TIPS + 1.0, NORMALS, c, np.eye(3))
    np.testing.assert_allclose(law.tip_targets(c, np.eye(3)), TIPS + 1.0)


def test_stall_is_reported_after_stall_time_without_progress():
    gains = ObjectGains(stall_time=0.5)
    law = CarryLaw(gains)
    c = np.array([0.0, 0.0, 0.06])
    goal = c + np.array([0.0, 0.0, 0.05])  # 5 cm above: beyond stall_distance
    law.hold(TIPS, NORMALS, c, np.eye(3))
    stalled = [law.advance(0.01 * k, c, goal, None) and law.stalled for k in range(80)]
    assert not any(stalled[:50]) and all(stalled[52:])
    law.advance(0.81, goal, goal, None)  # at the reference: no stall
    assert not law.stalled


def test_the_held_command_fast_path_is_the_dataclass_command() -> None:
    """ObjectCommand._from_held_fields builds the same command as ObjectCommand(...)."""
    import dataclasses

    from handqp.control.object_command import ObjectCommand

    z, Z = np.arange(3.0), np.arange(9.0).reshape(3, 3)
    fields = dict(
        forces=Z,
        phase="move_to_goal",
        contact_points=Z,
        contact_normals=Z,
        cube_position=z,
        tip_forces=None,
        contact_torque=None,
        cube_rotation=Z,
        cube_velocity=z,
        cube_angular_velocity=z,
        acceleration=z,
        angular_acceleration=z,
        squeeze=1.0,
        tip_targets=Z,
        cube_mass=0.1,
        friction=None,
    )
    fast = ObjectCommand._from_held_fields(**fields)
    slow = ObjectCommand(grasp_held=True, **fields)
    assert [f.name for f in dataclasses.fields(ObjectCommand)] == list(vars(fast))
    for f in dataclasses.fields(ObjectCommand):
        np.testing.assert_array_equal(getattr(fast, f.name), getattr(slow, f.name))
        assert type(getattr(fast, f.name)) is type(getattr(slow, f.name))
