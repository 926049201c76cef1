"""Episode runner: drives any controller in the simulator along an RRC trajectory.

Each control step runs, in this order: observe -> controller.step -> check torque ->
simulator.step (apply, physics) -> log (state after the step, the goal active at
that step, and the RRC reward of the cube position the task scores: the simulator's
``scored_cube_position()`` where it has one, the logged true position otherwise).
The loop is :class:`~handqp.sim.episode_stepper.EpisodeStepper`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from handqp.control.controller import Controller
from handqp.rrc.trajectory import Trajectory
from handqp.sim.episode_log import (
    LOG_KEYS,
    OPTIONAL_LOG_KEYS,
    EpisodeLog,
    log_path,
    read_log_arrays,
)
from handqp.sim.episode_stepper import EpisodeStepper
from handqp.sim.simulator import Simulator

__all__ = [
    "LOG_KEYS",
    "OPTIONAL_LOG_KEYS",
    "EpisodeLog",
    "EpisodeResult",
    "EpisodeSummary",
    "episode_result",
    "log_path",
    "read_log_arrays",
    "run_episode",
]


@dataclass(frozen=True)
class EpisodeSummary:
    """Scalar results of an episode.

    Attributes:
        cumulative_reward: sum of the per-step RRC rewards.
        steps: control steps run.
        wall_time: wall-clock time of the loop [s].
        real_time_factor: simulated time / wall time.
    """

    cumulative_reward: float
    steps: int
    wall_time: float
    real_time_factor: float


@dataclass
class EpisodeResult:
    """Log and summary of one episode, and whatever the controller reports."""

    log: EpisodeLog
    summary: EpisodeSummary
    info: dict[str, object] = field(default_factory=dict)


def run_episode(
    sim: Simulator,
    controller: Controller,
    trajectory: Trajectory,
    steps: int | None = None,
    *,
    cube_position: np.ndarray | None = None,
    cube_yaw: float = 0.0,
    q_initial: np.ndarray | None = None,
) -> EpisodeResult:
    """Run ``controller`` for ``steps`` control steps (default: a full RRC episode).

    The loop is :class:`~handqp.sim.episode_stepper.EpisodeStepper`'s, run as one chunk.

    Raises:
        InvalidInput: ``steps`` below 1, or so many that the log does not fit in memory.
        ControllerError: the controller raised or returned a torque of the wrong shape
            or with NaN/inf; the error names the step and carries the log so far.
    """
    stepper = EpisodeStepper(
        sim,
        controller,
        trajectory,
        steps,
        cube_position=cube_position,
        cube_yaw=cube_yaw,
        q_initial=q_initial,
    )
    stepper.run(stepper.steps)
    return episode_result(stepper)


def episode_result(stepper: EpisodeStepper) -> EpisodeResult:
    """The result of the steps ``stepper`` has run: its log (truncated to them), the
    summary (cumulative reward summed over the logged step rewards) and the
    controller's ``episode_info()``."""
    log = stepper.log if stepper.done else stepper.log.truncated(stepper.k)
    wall = stepper.wall_time
    sim_time = stepper.k * stepper.sim.control_dt
    summary = EpisodeSummary(
        cumulative_reward=float(np.sum(log.reward)),
        steps=stepper.k,
        wall_time=wall,
        real_time_factor=sim_time / wall if wall > 0 else float("inf"),
    )
    controller = stepper.controller
    info = controller.episode_info() if hasattr(controller, "episode_info") else {}
    return EpisodeResult(log=log, summary=summary, info=dict(info))
