"""The observation says when its cube pose was captured, and the whole-hand carry's
cube estimate uses that step instead of an assumed camera delay."""

import numpy as np
import pytest

import handqp
from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.control.grasps import rotation_from_quaternion

pytest.importorskip("mujoco")
from handqp.sim.engine import benchmark_simulator  # noqa: E402


def _run(variant_name, steps):
    variant = VARIANTS[variant_name]
    hand = variant.hand()
    sim = benchmark_simulator("mujoco", variant, hand, seed=0)
    controller = handqp.make_controller(hand, **CONFIGS["wholehand-triangle"].controller_kwargs())
    observation = sim.reset()
    controller.reset(variant_trajectory(variant, 0))
    for _ in range(steps):
        tau = controller.step(observation)
        yield observation, controller
        observation = sim.step(tau)


def test_the_camera_protocol_captures_every_100_steps_and_delivers_90_later():
    seen = {}
    for observation, _ in _run("nominal", 400):
        seen[observation.step] = observation.cube_pose_step
    assert seen[0] == 0 and seen[89] == 0 and seen[90] == 0
    assert seen[189] == 0 and seen[190] == 100 and seen[290] == 200 and seen[399] == 300


def test_with_the_exact_pose_the_estimate_is_the_delivered_pose():
    held = 0
    for observation, controller in _run("exact-pose", 2500):
        assert observation.cube_pose_step == observation.step
        command = controller.last_command
        if command is None or not command.grasp_held:
            continue
        held += 1
        estimator = controller.outer.estimator
        np.testing.assert_array_equal(estimator.position, observation.cube_position)
        np.testing.assert_array_equal(
            estimator.rotation, rotation_from_quaternion(observation.cube_orientation)
        )
    assert held > 1000, "the grasp did not hold"
