"""The RRC 2021 task as a Gymnasium environment: one environment, then two in parallel.

``main(max_steps)`` runs one episode of ``max_steps`` control steps with the zero
residual action (the ``wholehand-triangle`` controller alone), then steps two
environments in an ``AsyncVectorEnv``; it returns the episode's summed reward.
"""

from __future__ import annotations

import gymnasium
import numpy as np

import handqp.envs  # noqa: F401  (registers handqp/MoveCubeOnTrajectory-v0)


def main(max_steps: int = 3000) -> float:
    """Run the episode of seed 0 and a vector step (see the module); the reward."""
    env = gymnasium.make(
        "handqp/MoveCubeOnTrajectory-v0",
        action_type="residual",  # or "torque", "tip-position"
        step_size=100,  # control steps (1 ms each) per action
        world="nominal",  # the official scene and camera protocol
        max_steps=max_steps,  # 120 000 by default, an RRC episode
    )
    obs, info = env.reset(seed=0)
    print("observation keys:", list(obs), "goal:", obs["desired_goal"])
    total, truncated = 0.0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(np.zeros(4))
        total += float(reward)
    print(f"seed {info['seed']}: reward {total:.1f} over {info['control_step']} control steps")
    env.close()

    def factory() -> gymnasium.Env:
        return gymnasium.make(
            "handqp/MoveCubeOnTrajectory-v0", action_type="torque", step_size=10, max_steps=100
        )

    envs = gymnasium.vector.AsyncVectorEnv([factory, factory])  # one process each
    obs, _ = envs.reset(seed=[1, 2])
    obs, rewards, terminated, truncated, _ = envs.step(np.zeros((2, 9)))
    print("two environments, one action each: rewards", rewards)
    envs.close()
    return total


if __name__ == "__main__":
    main()
