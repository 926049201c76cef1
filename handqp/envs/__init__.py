"""Gymnasium environments of handqp (extra ``handqp[gym]``).

Importing this package registers :data:`~handqp.envs.move_cube_env.ENV_ID`,
``"handqp/MoveCubeOnTrajectory-v0"``, with Gymnasium::

    import gymnasium
    import handqp.envs  # registers the environment

    env = gymnasium.make("handqp/MoveCubeOnTrajectory-v0", action_type="residual")

(``gymnasium.make("handqp.envs:handqp/MoveCubeOnTrajectory-v0")`` imports it in the
same call.) Keyword arguments of ``make`` go to
:class:`~handqp.envs.move_cube_env.MoveCubeOnTrajectoryEnv`.
"""

from __future__ import annotations

import gymnasium

from handqp.envs.action_space import ACTION_TYPES
from handqp.envs.move_cube_env import ENV_ID, MoveCubeOnTrajectoryEnv
from handqp.envs.world import world_names

__all__ = ["ACTION_TYPES", "ENV_ID", "MoveCubeOnTrajectoryEnv", "register_envs", "world_names"]


def register_envs() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done at import; again is a no-op)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="handqp.envs.move_cube_env:MoveCubeOnTrajectoryEnv",
            # the environment truncates its episodes itself (max_steps, control steps)
            max_episode_steps=None,
        )


register_envs()
