"""The TriFingerEdu, the toolbox's second hand, simulated and controlled: its URDF's
inertias are repaired for MuJoCo (with a warning naming the links), and its whole-hand
controller grasps the cube and carries it to the first goal."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from handqp.control.controller import make_controller
from handqp.errors import HandQPError, HandQPWarning, InvalidInput
from handqp.rrc import world
from handqp.rrc.trajectory import Trajectory
from handqp.sim.episode import run_episode
from handqp.sim.scene import INERTIA_FLOOR, repair_inertias
from handqp.sim.simulator import Simulator


def _spec_with_inertia(full: list[float]) -> mujoco.MjSpec:
    """A one-link model whose link has the full inertia (ixx iyy izz ixy ixz iyz)."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="link")
    body.explicitinertial = True
    body.mass = 0.1
    body.fullinertia = full
    body.add_joint(name="hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
    return spec


def test_a_zero_principal_moment_is_raised_with_a_warning():
    """izz = 0 (a rounded URDF): MuJoCo rejects the link; after the repair it compiles,
    the moment is INERTIA_FLOOR times the largest and the others are unchanged."""
    with pytest.raises(ValueError, match="inertia"):
        _spec_with_inertia([1.2e-4, 1.2e-4, 0.0, 0.0, 0.0, 0.0]).compile()
    spec = _spec_with_inertia([1.2e-4, 1.2e-4, 0.0, 0.0, 0.0, 0.0])
    with pytest.warns(HandQPWarning, match="'link'"):
        assert repair_inertias(spec) == ["link"]
    model = spec.compile()
    np.testing.assert_allclose(
        np.sort(model.body_inertia[1]), [INERTIA_FLOOR * 1.2e-4, 1.2e-4, 1.2e-4], rtol=1e-9
    )


def test_an_inertia_it_cannot_repair_names_the_link_and_the_fix():
    """Principal moments that break the triangle inequality are not guessed at."""
    spec = _spec_with_inertia([1e-6, 1e-6, 1e-3, 0.0, 0.0, 0.0])
    with pytest.raises(HandQPError, match="'link'.*triangle.*URDF"):
        repair_inertias(spec)


def test_trifingeredu_whole_hand_controller_carries_the_cube_to_the_first_goal(edu):
    """In MuJoCo, within 3 s, the whole-hand controller (the benchmark's
    wholehand-triangle settings) grasps the cube and brings it from 7 cm away to within
    1 cm of the goal, without a drop or a fallback."""
    with pytest.warns(HandQPWarning, match="finger_lower_link_0"):
        sim = Simulator(edu)
    goal = np.array([0.05, 0.03, 0.07])
    controller = make_controller(
        edu,
        inner="wholehand",
        grasp="triangle",
        interpolation="none",
        joint_damping=world.JOINT_DAMPING,
    )
    result = run_episode(sim, controller, Trajectory(np.array([0]), goal[None]), steps=3000)
    cube = result.log.cube_position
    assert np.linalg.norm(cube[0] - goal) > 0.06
    assert np.linalg.norm(cube[-1] - goal) < 0.01
    info = controller.episode_info()
    assert info["drops"] == 0 and info["fallbacks"] == 0
    assert info["phase"] == "move_to_goal"


def test_sphere_fingertips_need_the_hands_tip_radius():
    """The scene's fingertip spheres have the hand's radius (the grasps plan with the
    same one); a hand without one is refused, saying what to set."""
    import handqp

    pointed = handqp.trifingerpro(tip_radius=0.0)
    with pytest.raises(InvalidInput, match="tip_radius"):
        Simulator(pointed)
    for hand in (handqp.trifingerpro(), handqp.trifingerpro(tip_radius=0.012)):
        model = Simulator(hand).model
        sphere = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tip_geom_0")
        assert model.geom_size[sphere, 0] == hand.tip_radius
