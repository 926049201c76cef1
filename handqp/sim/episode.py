"""Episode runner: drives any controller in the simulator along an RRC trajectory.

Each control step runs, in this order: observe -> controller.step -> check torque ->
simulator.step (apply, physics) -> log (state after the step, the goal active at
that step, and the RRC reward of that state).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from handqp.checks import all_finite
from handqp.control.controller import Controller
from handqp.errors import ControllerError, InvalidInput
from handqp.rrc.reward import step_reward
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory
from handqp.sim.simulator import Simulator

__all__ = ["EpisodeLog", "EpisodeResult", "EpisodeSummary", "run_episode"]


@dataclass
class EpisodeLog:
    """Arrays over the steps of an episode (first axis: step).

    Attributes:
        t: time after each step [s].
        q, dq: joint positions [rad] and velocities [rad/s] after each step.
        tau: torque command returned by the controller [N m].
        cube_position: cube centre [m]; cube_orientation: quaternion (x, y, z, w); the
            true pose, also when a perturbed simulator observes a noisy one.
        goal: goal active at each step [m].
        reward: RRC reward of each step.
        tip_forces: contact force on each fingertip [N], shape (steps, m, 3).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    cube_position: np.ndarray
    cube_orientation: np.ndarray
    goal: np.ndarray
    reward: np.ndarray
    tip_forces: np.ndarray

    @classmethod
    def allocate(cls, steps: int, nv: int, n_fingers: int) -> EpisodeLog:
        """Preallocate a log for ``steps`` steps (NaN until written)."""
        nan = np.nan
        return cls(
            t=np.full(steps, nan),
            q=np.full((steps, nv), nan),
            dq=np.full((steps, nv), nan),
            tau=np.full((steps, nv), nan),
            cube_position=np.full((steps, 3), nan),
            cube_orientation=np.full((steps, 4), nan),
            goal=np.full((steps, 3), nan),
            reward=np.full(steps, nan),
            tip_forces=np.full((steps, n_fingers, 3), nan),
        )

    def truncated(self, steps: int) -> EpisodeLog:
        """The first ``steps`` entries (a copy-free view)."""
        return EpisodeLog(**{k: v[:steps] for k, v in self.__dict__.items()})

    def __len__(self) -> int:
        return len(self.t)

    def save(self, path: str | Path) -> None:
        """Save as a compressed ``.npz`` file."""
        np.savez_compressed(path, **self.__dict__)

    @classmethod
    def load(cls, path: str | Path) -> EpisodeLog:
        """Load a log written by :meth:`save`."""
        with np.load(path) as data:
            return cls(**{k: data[k] for k in data.files})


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


def _valid_torque(tau: np.ndarray, nv: int) -> bool:
    """True if ``tau`` is a torque a controller may return: nv finite values."""
    return tau.shape == (nv,) and all_finite(tau)


def _invalid_torque(k: int, tau: np.ndarray, log: EpisodeLog) -> ControllerError:
    """The error for an invalid torque returned at step ``k``, with the log so far."""
    nv = log.tau.shape[1]
    return ControllerError(
        f"controller returned an invalid torque at step {k}: expected {nv} finite "
        f"values, got {tau!r}",
        step=k,
        log=log.truncated(k),
    )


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

    Raises:
        ControllerError: the controller raised or returned a torque of the wrong shape
            or with NaN/inf; the error names the step and carries the log so far.
    """
    steps = EPISODE_LENGTH if steps is None else int(steps)
    if steps < 1:
        raise InvalidInput(f"steps must be >= 1, got {steps}")
    nv = sim.hand.nv
    log = EpisodeLog.allocate(steps, nv, sim.hand.n_fingers)
    goals = trajectory.goals_for_steps(np.arange(steps))
    obs = sim.reset(q=q_initial, cube_position=cube_position, cube_yaw=cube_yaw)
    controller.reset(trajectory)
    # a perturbed simulator observes a noisy, delayed cube: log and score the true one
    perturbed = getattr(sim, "perturbation", None) is not None
    # Simulator.step rejects a torque of the wrong shape or with NaN/inf (InvalidInput)
    # before it changes anything, by the same test as here: with it, the test below
    # runs only when the step refuses the torque (other simulators: on every step).
    checked_by_step = type(sim) is Simulator
    # The loop runs millions of times per benchmark: look the log arrays and the
    # bound methods up once.
    set_goal_marker, sim_step, controller_step = sim.set_goal_marker, sim.step, controller.step
    log_t, log_q, log_dq, log_tau = log.t, log.q, log.dq, log.tau
    log_cube_position, log_cube_orientation, log_tip_forces = (
        log.cube_position,
        log.cube_orientation,
        log.tip_forces,
    )
    # the goal changes a few times an episode: move the marker only then (reset put
    # it back to the model's default, so step 0 always sets it)
    goal_moves = [True, *np.any(goals[1:] != goals[:-1], axis=1).tolist()]
    start = time.perf_counter()
    for k in range(steps):
        if goal_moves[k]:
            set_goal_marker(goals[k])
        try:
            tau = controller_step(obs)
        except Exception as err:
            raise ControllerError(
                f"controller raised at step {k}: {type(err).__name__}: {err}",
                step=k,
                log=log.truncated(k),
            ) from err
        tau = np.asarray(tau, dtype=float) if tau is not None else np.full(nv, np.nan)
        if not checked_by_step and not _valid_torque(tau, nv):
            raise _invalid_torque(k, tau, log)
        try:
            obs = sim_step(tau)
        except InvalidInput:
            if checked_by_step and not _valid_torque(tau, nv):
                raise _invalid_torque(k, tau, log) from None
            raise
        log_t[k] = obs.t
        log_q[k] = obs.q
        log_dq[k] = obs.dq
        log_tau[k] = tau
        if perturbed:
            log_cube_position[k], log_cube_orientation[k] = sim.cube_pose()
        else:
            log_cube_position[k] = obs.cube_position
            log_cube_orientation[k] = obs.cube_orientation
        log_tip_forces[k] = obs.tip_forces
    wall = time.perf_counter() - start
    log.goal[:] = goals
    log.reward[:] = step_reward(goals, log.cube_position)
    sim_time = steps * sim.control_dt
    summary = EpisodeSummary(
        cumulative_reward=float(np.sum(log.reward)),
        steps=steps,
        wall_time=wall,
        real_time_factor=sim_time / wall if wall > 0 else float("inf"),
    )
    info = controller.episode_info() if hasattr(controller, "episode_info") else {}
    return EpisodeResult(log=log, summary=summary, info=dict(info))
