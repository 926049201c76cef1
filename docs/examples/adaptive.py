"""The whole-hand controller that adapts to its cube, on a cube 30 % heavier than its
model, seen through the official camera protocol (short by default).

The controller plans with the model's 94 g until the grasp closes; while the carry
asks to lift and the cube stays down the mass it plans with grows, and once the cube
is off the table the tip forces give its weight. ``main(steps=120_000)`` runs the
full two-minute episode.
"""

from __future__ import annotations

import numpy as np

import handqp
from handqp.estimation import FrictionSettings, MassSettings
from handqp.rrc import sample_trajectory
from handqp.rrc.world import CUBE_MASS, JOINT_DAMPING
from handqp.sim import OFFICIAL_CAMERA, SceneConfig, Simulator, run_episode


def main(steps: int = 4000, mass_factor: float = 1.3) -> dict[str, float]:
    """Run ``steps`` control steps (1 kHz) of trajectory seed 0 with a cube of
    ``mass_factor`` times the model's mass; return the reward and the estimates."""
    hand = handqp.trifingerpro()
    controller = handqp.make_controller(
        hand,
        inner="wholehand",
        grasp="triangle",
        interpolation="none",
        joint_damping=JOINT_DAMPING,
        force_observer_gain=200.0,  # tip forces from proprioception where none are given
        mass_estimation=MassSettings(),
        friction_estimation=FrictionSettings(),
    )
    scene = SceneConfig(cube_mass=mass_factor * CUBE_MASS)
    sim = Simulator(hand, scene, camera=OFFICIAL_CAMERA)
    trajectory = sample_trajectory(np.random.default_rng(0))
    result = run_episode(sim, controller, trajectory, steps=steps)
    info = result.info
    print(f"cumulative reward {result.summary.cumulative_reward:.1f} over {steps} steps")
    print(f"cube {1e3 * sim.cube_mass:.1f} g, planned with {1e3 * info['mass_estimate']:.1f} g")
    print(f"tip-cube friction {sim.tip_cube_friction:.2f}, planned {info['friction_estimate']:.2f}")
    return {
        "reward": result.summary.cumulative_reward,
        "cube_mass": sim.cube_mass,
        "mass_estimate": info["mass_estimate"],
        "friction_estimate": info["friction_estimate"],
    }


if __name__ == "__main__":
    main()
