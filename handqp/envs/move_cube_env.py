"""MoveCubeOnTrajectoryEnv: the RRC 2021 cube-trajectory task as a Gymnasium environment.

One episode is one benchmark episode: the world's simulator and the seed's trajectory
are the benchmark's (:class:`~handqp.envs.world.World`), and the control steps run in
the benchmark's loop (:class:`~handqp.sim.episode_stepper.EpisodeStepper`), driving
the action space's controller. An action lasts ``step_size`` control steps (1 kHz);
its reward is the sum of the official per-step rewards
(:func:`~handqp.rrc.reward.step_reward`) of those steps, of the cube position the task
scores. The episode is truncated (never terminated) after ``max_steps`` control steps
(120 000 by default, an RRC episode); the last action of an episode runs the steps
left, which may be fewer than ``step_size``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from handqp.envs.action_space import ACTION_TYPES, make_action_space
from handqp.envs.observation_space import observation_dict, observation_space
from handqp.envs.world import World
from handqp.errors import InvalidInput
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory
from handqp.sim.episode_log import EpisodeLog
from handqp.sim.episode_stepper import EpisodeStepper
from handqp.sim.render import render_frames
from handqp.sim.simulator import Simulator

__all__ = ["ENV_ID", "MoveCubeOnTrajectoryEnv"]

ENV_ID = "handqp/MoveCubeOnTrajectory-v0"
"""The environment's Gymnasium id."""

_SEED_BOUND = 2**31
"""Episode seeds drawn from the environment's generator are below this."""


def _positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidInput(f"{name} must be an int >= 1 [control steps], got {value!r}")
    return int(value)


class MoveCubeOnTrajectoryEnv(gym.Env):
    """Carry the cube along the RRC 2021 goal trajectory with the simulated TriFingerPro.

    Args:
        action_type: ``"torque"`` (:mod:`handqp.envs.torque_action`), ``"tip-position"``
            (:mod:`handqp.envs.tip_position_action`) or ``"residual"``
            (:mod:`handqp.envs.residual_action`).
        step_size: control steps (1 ms each) one action lasts.
        world: a world name (:mod:`handqp.envs.world`): a benchmark variant such as
            ``"nominal"`` (the official scene and camera protocol), optionally with
            ``"+perturb"``.
        max_steps: control steps of an episode, at most 120 000 (the RRC's).
        trajectory_observation: add the episode's waypoints to the observation.
        render_mode: None or ``"rgb_array"`` (:meth:`render` returns an RGB frame,
            shape (height, width, 3) uint8; headless with ``MUJOCO_GL=egl``).
        render_size: (width, height) of a frame [pixels].

    Attributes:
        seed_used: the episode seed of the current episode (trajectory and
            perturbation), as ``handqp bench`` numbers its episodes.
        stepper: the current episode's loop (its ``log`` holds every step so far).

    ``reset(seed=s)`` starts benchmark episode ``s``; ``reset()`` without a seed draws
    the episode seed from the environment's generator (seeded by the last seed given),
    so a seeded sequence of episodes repeats.

    Raises:
        InvalidInput: an unknown action type, world or render mode, or a step size or
            episode length that is not a positive int.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        action_type: str = "torque",
        step_size: int = 1,
        world: str = "nominal",
        max_steps: int = EPISODE_LENGTH,
        trajectory_observation: bool = False,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (320, 240),
    ) -> None:
        if action_type not in ACTION_TYPES:
            raise InvalidInput(
                f"unknown action_type {action_type!r}; valid: {', '.join(ACTION_TYPES)}"
            )
        self.step_size = _positive_int(step_size, "step_size")
        self.max_steps = _positive_int(max_steps, "max_steps")
        if self.max_steps > EPISODE_LENGTH:
            raise InvalidInput(
                f"max_steps must be at most {EPISODE_LENGTH} (an RRC episode), got {max_steps}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidInput(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.world = World.named(world)
        self.hand = self.world.hand()
        self.action_type = action_type
        self.actions = make_action_space(action_type, self.hand)
        self.action_space = self.actions.space
        self.trajectory_observation = bool(trajectory_observation)
        self.observation_space = observation_space(self.hand, self.trajectory_observation)
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.seed_used: int | None = None
        self.stepper: EpisodeStepper | None = None
        self._sim: Simulator | None = None
        self._trajectory: Trajectory | None = None
        self._render_sim: Simulator | None = None

    # --- the Gymnasium interface -------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, object], dict[str, object]]:
        """Start an episode: the benchmark's episode ``seed`` (see the class).

        Returns:
            The first observation and the info dict (``seed``, ``control_step``).

        Raises:
            InvalidInput: a seed that is not a non-negative int.
        """
        if seed is not None and (
            isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
        ):
            raise InvalidInput(f"seed must be a non-negative int or None, got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(_SEED_BOUND))
        self.seed_used = episode_seed
        sim = self.world.simulator(self.hand, episode_seed)
        trajectory = self.world.trajectory(episode_seed)
        controller = self.actions.new_controller()
        self._sim, self._trajectory = sim, trajectory
        self.stepper = EpisodeStepper(sim, controller, trajectory, self.max_steps)
        return self._observation(), self._info()

    def step(
        self, action: object
    ) -> tuple[dict[str, object], float, bool, bool, dict[str, object]]:
        """Run ``action`` for ``step_size`` control steps (fewer at the episode's end).

        Returns:
            observation, reward (sum of the steps' RRC rewards), terminated (always
            False), truncated (the episode's last step has run), info (``seed``,
            ``control_step``).

        Raises:
            InvalidInput: :meth:`reset` was not called, the episode is over, or the
                action is not the space's shape or not finite (nothing is simulated;
                values out of the space's bounds are clipped, not refused).
        """
        stepper = self.stepper
        if stepper is None:
            raise InvalidInput("call reset() before step()")
        if stepper.done:
            raise InvalidInput(
                f"the episode ended after {stepper.steps} control steps; call reset()"
            )
        self.actions.set(action)
        reward = stepper.run(self.step_size)
        return self._observation(), reward, False, stepper.done, self._info()

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The current state as an RGB frame (``render_mode="rgb_array"``), else None."""
        if self.render_mode is None:
            return None
        if self.stepper is None or self._sim is None:
            raise InvalidInput("call reset() before render()")
        if self._render_sim is None:
            # a simulator of its own: drawing writes the shown state into its data
            self._render_sim = self.world.simulator(self.hand, 0)
        sim, hand = self._sim, self.hand
        frame_log = EpisodeLog.allocate(1, hand.nv, hand.n_fingers)
        frame_log.q[0] = self.stepper.observation.q
        frame_log.cube_position[0], frame_log.cube_orientation[0] = sim.cube_pose()
        frame_log.goal[0] = self._goal()
        width, height = self.render_size
        frames = list(render_frames(self._render_sim, frame_log, width=width, height=height))
        return frames[0]

    def close(self) -> None:
        """Drop the episode and the simulators."""
        self.stepper = None
        self._sim = None
        self._render_sim = None

    # --- helpers ----------------------------------------------------------------------

    @property
    def trajectory(self) -> Trajectory | None:
        """The goal trajectory of the current episode (None before the first reset)."""
        return self._trajectory

    def _goal(self) -> np.ndarray:
        """The goal active at the next control step [m] (the last one at the end)."""
        stepper = self.stepper
        assert stepper is not None
        return stepper.goals[min(stepper.k, stepper.steps - 1)]

    def _observation(self) -> dict[str, object]:
        assert self.stepper is not None and self._sim is not None
        sim = self._sim
        normals = sim.last_tip_normal_forces
        return observation_dict(
            self.stepper.observation,
            sim.tip_normal_forces() if normals is None else normals,
            self._goal(),
            self._trajectory if self.trajectory_observation else None,
        )

    def _info(self) -> dict[str, object]:
        assert self.stepper is not None
        return {"seed": self.seed_used, "control_step": self.stepper.k}
