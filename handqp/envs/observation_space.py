"""Observation space: what the environment observes, as the official
``CubeTrajectoryEnv`` names it (``trifinger_simulation`` 2.0.0), float64 throughout.

- ``observation``: ``position`` (joint angles [rad], shape (9,)), ``velocity`` (joint
  velocities [rad/s]), ``torque`` (the torque applied at the last control step, after
  the platform's clip [N m]) and ``tip_force`` (the fingertip push sensor of each
  finger, in [0, 1], shape (3,); see :mod:`handqp.tip_sensor`);
- ``desired_goal``: the goal active at the next control step [m], shape (3,);
- ``achieved_goal``: the cube centre as the controller sees it [m], shape (3,): through
  the official camera protocol (refreshed every 100 steps, 90 steps late), or the
  world's perturbed pose model; exact only in the ``exact-pose`` world;
- ``object_orientation``: the cube orientation seen with it, quaternion (x, y, z, w);
- ``trajectory`` (only with ``trajectory_observation=True``): the episode's
  waypoints, one row ``(start step, x, y, z)`` each [control steps, m], shape (10, 4).

Every value is clipped to its space's bounds (joint angles to :data:`POSITION_BOUND`,
velocities to :data:`VELOCITY_BOUND`, the cube centre to :data:`CUBE_BOUND`, the
quaternion to [-1, 1]), so an observation is always in the space; the controllers see
the unclipped values.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from handqp.compiled import kernel
from handqp.hand_model import HandModel
from handqp.linalg import clip
from handqp.observation import Observation
from handqp.rrc.goal_space import GOAL_RADIUS, GOAL_TOLERANCE, GOAL_Z_MAX, GOAL_Z_MIN
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory
from handqp.tip_sensor import reading

__all__ = [
    "CUBE_BOUND",
    "POSITION_BOUND",
    "TRAJECTORY_WAYPOINTS",
    "VELOCITY_BOUND",
    "observation_dict",
    "observation_space",
]

TRAJECTORY_WAYPOINTS = 10
"""Waypoints of a sampled trajectory (first goal 30 000 steps, then one per 10 000)."""

POSITION_BOUND = 2 * np.pi
"""Bound of the observed joint angles [rad] (the joints' range lies well inside)."""

VELOCITY_BOUND = 100.0
"""Bound of the observed joint velocities [rad/s] (the TriFingerPro's limit: 10)."""

CUBE_BOUND = 1.0
"""Bound of each coordinate of the observed cube centre [m] (the arena: 0.2 m)."""


def _box(low: object, high: object, shape: tuple[int, ...]) -> gym.spaces.Box:
    return gym.spaces.Box(
        np.broadcast_to(np.asarray(low, dtype=np.float64), shape).copy(),
        np.broadcast_to(np.asarray(high, dtype=np.float64), shape).copy(),
        dtype=np.float64,
    )


def observation_space(hand: HandModel, trajectory: bool = False) -> gym.spaces.Dict:
    """The ``Dict`` space of the observations (see the module)."""
    nv, m = hand.nv, hand.n_fingers
    tau_max = np.asarray(hand.tau_max, dtype=np.float64)
    r = GOAL_RADIUS + GOAL_TOLERANCE
    spaces: dict[str, gym.spaces.Space] = {
        "observation": gym.spaces.Dict(
            {
                "position": _box(-POSITION_BOUND, POSITION_BOUND, (nv,)),
                "velocity": _box(-VELOCITY_BOUND, VELOCITY_BOUND, (nv,)),
                "torque": _box(-tau_max, tau_max, (nv,)),
                "tip_force": _box(0.0, 1.0, (m,)),
            }
        ),
        "desired_goal": _box(
            [-r, -r, GOAL_Z_MIN - GOAL_TOLERANCE], [r, r, GOAL_Z_MAX + GOAL_TOLERANCE], (3,)
        ),
        "achieved_goal": _box(-CUBE_BOUND, CUBE_BOUND, (3,)),
        "object_orientation": _box(-1.0, 1.0, (4,)),
    }
    if trajectory:
        low = [0.0, -r, -r, GOAL_Z_MIN - GOAL_TOLERANCE]
        high = [float(EPISODE_LENGTH), r, r, GOAL_Z_MAX + GOAL_TOLERANCE]
        spaces["trajectory"] = _box(low, high, (TRAJECTORY_WAYPOINTS, 4))
    return gym.spaces.Dict(spaces)


@kernel
def _fill_observation(
    q: np.ndarray,
    dq: np.ndarray,
    tau: np.ndarray,
    normal_forces: np.ndarray,
    goal: np.ndarray,
    cube_position: np.ndarray,
    cube_orientation: np.ndarray,
    position_bound: float,
    velocity_bound: float,
    cube_bound: float,
    out: np.ndarray,
) -> None:
    """The observation's values, one after the other, into ``out`` (3 nv + m + 10,):
    ``q``, ``dq`` clipped to ± their bound, ``tau``, the sensor readings of
    ``normal_forces`` [N] (:func:`handqp.tip_sensor.reading`), ``goal``,
    ``cube_position`` clipped to ± ``cube_bound`` and ``cube_orientation`` clipped to
    [-1, 1] (:func:`handqp.linalg.clip`: a NaN stays NaN)."""
    nv = q.shape[0]
    for i in range(nv):
        out[i] = clip(q[i], -position_bound, position_bound)
        out[nv + i] = clip(dq[i], -velocity_bound, velocity_bound)
        out[2 * nv + i] = tau[i]
    j = 3 * nv
    for i in range(normal_forces.shape[0]):
        out[j] = reading(normal_forces[i])
        j += 1
    for i in range(3):
        out[j + i] = goal[i]
        out[j + 3 + i] = clip(cube_position[i], -cube_bound, cube_bound)
    for i in range(4):
        out[j + 6 + i] = clip(cube_orientation[i], -1.0, 1.0)


def observation_dict(
    observation: Observation,
    tip_normal_forces: np.ndarray,
    goal: np.ndarray,
    trajectory: Trajectory | None = None,
) -> dict[str, object]:
    """The observation of ``observation`` (the simulator's, after a control step), the
    fingertips' summed normal forces ``tip_normal_forces`` [N] (read as the tip sensor
    does, :func:`handqp.tip_sensor.reading`) and the active ``goal`` [m]; with
    ``trajectory`` its waypoints too (see the module).

    The arrays are new at every call: views into one new float64 array, filled in
    one compiled call (:func:`_fill_observation`); only ``trajectory`` is an array of
    its own.
    """
    q = observation.q
    nv, m = q.shape[0], tip_normal_forces.shape[0]
    flat = np.empty(3 * nv + m + 10)
    _fill_observation(
        q,
        observation.dq,
        observation.tau,
        tip_normal_forces,
        goal,
        observation.cube_position,
        observation.cube_orientation,
        POSITION_BOUND,
        VELOCITY_BOUND,
        CUBE_BOUND,
        flat,
    )
    j = 3 * nv + m
    values: dict[str, object] = {
        "observation": {
            "position": flat[:nv],
            "velocity": flat[nv : 2 * nv],
            "torque": flat[2 * nv : 3 * nv],
            "tip_force": flat[3 * nv : j],
        },
        "desired_goal": flat[j : j + 3],
        "achieved_goal": flat[j + 3 : j + 6],
        "object_orientation": flat[j + 6 : j + 10],
    }
    if trajectory is not None:
        rows = np.zeros((TRAJECTORY_WAYPOINTS, 4))
        n = min(len(trajectory), TRAJECTORY_WAYPOINTS)
        rows[:n, 0] = trajectory.start_steps[:n]
        rows[:n, 1:] = trajectory.goals[:n]
        # fewer waypoints (never with the sampled trajectories): repeat the last
        rows[n:] = rows[n - 1]
        values["trajectory"] = rows
    return values
