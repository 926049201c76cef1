"""The Real Robot Challenge 2021 stage-1 task ``move_cube_on_trajectory``.

A TriFingerPro moves a 65 mm cube so that its centre follows a goal trajectory for
an episode of :data:`EPISODE_LENGTH` = 120 000 steps (2 min at 1 kHz). The
trajectory (:class:`Trajectory`) is a list of ``(t, [x, y, z])``: the goal [m]
active from step ``t``. The first goal lasts 30 000 steps, then a new one starts
every 10 000 steps (10 goals). Goals are sampled (:func:`sample_trajectory`) with
x, y area-uniform in the disc of radius ``GOAL_RADIUS = 0.195 - 0.065 * sqrt(3) / 2``
[m] and z uniform in ``[0.0325, 0.1]`` [m].

Each step costs (:func:`step_cost`)::

    cost = (||goal_xy - cube_xy|| / 0.39 + |goal_z - cube_z| / 0.1) / 2

the step reward is ``-cost`` and the score of an episode is the sum of its step
rewards (:func:`cumulative_reward`).
"""

from handqp.rrc.goal_space import (
    ARENA_RADIUS,
    GOAL_RADIUS,
    GOAL_TOLERANCE,
    GOAL_Z_MAX,
    GOAL_Z_MIN,
    sample_goal,
)
from handqp.rrc.reward import XY_RANGE, Z_RANGE, cumulative_reward, step_cost, step_reward
from handqp.rrc.trajectory import (
    EPISODE_LENGTH,
    FIRST_GOAL_DURATION,
    GOAL_DURATION,
    Trajectory,
    sample_trajectory,
)

__all__ = [
    "ARENA_RADIUS",
    "EPISODE_LENGTH",
    "FIRST_GOAL_DURATION",
    "GOAL_DURATION",
    "GOAL_RADIUS",
    "GOAL_TOLERANCE",
    "GOAL_Z_MAX",
    "GOAL_Z_MIN",
    "Trajectory",
    "XY_RANGE",
    "Z_RANGE",
    "cumulative_reward",
    "sample_goal",
    "sample_trajectory",
    "step_cost",
    "step_reward",
]
