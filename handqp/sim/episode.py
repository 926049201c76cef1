"""Episode runner: drives any controller in the simulator along an RRC trajectory.

Each control step runs, in this order: observe -> controller.step -> check torque ->
simulator.step (apply, physics) -> log (state after the step, the goal active at
that step, and the RRC reward of the cube position the task scores: the simulator's
``scored_cube_position()`` where it has one, the logged true position otherwise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from handqp.checks import all_finite
from handqp.control.controller import Controller
from handqp.errors import ControllerError, InvalidInput
from handqp.rrc.reward import step_reward
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory
from handqp.sim.episode_log import (
    LOG_KEYS,
    OPTIONAL_LOG_KEYS,
    EpisodeLog,
    log_path,
    read_log_arrays,
)
from handqp.sim.simulator import Simulator

__all__ = [
    "LOG_KEYS",
    "OPTIONAL_LOG_KEYS",
    "EpisodeLog",
    "EpisodeResult",
    "EpisodeSummary",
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
        InvalidInput: ``steps`` below 1, or so many that the log does not fit in memory.
        ControllerError: the controller raised or returned a torque of the wrong shape
            or with NaN/inf; the error names the step and carries the log so far.
    """
    steps = EPISODE_LENGTH if steps is None else int(steps)
    if steps < 1:
        raise InvalidInput(f"steps must be >= 1, got {steps}")
    nv = sim.hand.nv
    try:
        log = EpisodeLog.allocate(steps, nv, sim.hand.n_fingers)
        goals = trajectory.goals_for_steps(np.arange(steps))
    except MemoryError as err:
        per_step = 8 * (4 * nv + 3 * sim.hand.n_fingers + 15)
        raise InvalidInput(
            f"steps={steps}: the episode log needs {steps * per_step / 1e9:.3g} GB, more "
            f"memory than there is; run fewer steps (an RRC episode is {EPISODE_LENGTH})"
        ) from err
    obs = sim.reset(q=q_initial, cube_position=cube_position, cube_yaw=cube_yaw)
    controller.reset(trajectory)
    # a perturbed simulator or a camera observes a noisy, delayed cube: log the true one
    perturbed = (
        getattr(sim, "perturbation", None) is not None or getattr(sim, "camera", None) is not None
    )
    scored_position = getattr(sim, "scored_cube_position", None)
    scored = np.full((steps, 3), np.nan) if scored_position is not None else None
    # Simulator.step rejects a torque of the wrong shape or with NaN/inf (InvalidInput)
    # before it changes anything, by the same test as here: with it, the test below
    # runs only when the step refuses the torque (other simulators: on every step).
    checked_by_step = type(sim) is Simulator
    # The loop runs millions of times per benchmark: look the log arrays and the
    # bound methods up once.
    set_goal_marker, sim_step, controller_step = sim.set_goal_marker, sim.step, controller.step
    log_t, log_q, log_dq, log_tau, log_applied = log.t, log.q, log.dq, log.tau, log.tau_applied
    log_cube_position, log_cube_orientation, log_tip_forces = (
        log.cube_position,
        log.cube_orientation,
        log.tip_forces,
    )
    closure = getattr(controller, "force_closure", None)
    log_closure, log_force_error = log.force_closure, log.force_error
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
        if closure is not None:
            log_closure[k] = closure.last_closed
            log_force_error[k] = closure.last_error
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
        log_applied[k] = obs.tau
        if perturbed:
            log_cube_position[k], log_cube_orientation[k] = sim.cube_pose()
        else:
            log_cube_position[k] = obs.cube_position
            log_cube_orientation[k] = obs.cube_orientation
        if obs.tip_forces is not None:
            log_tip_forces[k] = obs.tip_forces
        if scored is not None and scored_position is not None:
            scored[k] = scored_position()
    wall = time.perf_counter() - start
    log.goal[:] = goals
    log.reward[:] = step_reward(goals, log.cube_position if scored is None else scored)
    sim_time = steps * sim.control_dt
    summary = EpisodeSummary(
        cumulative_reward=float(np.sum(log.reward)),
        steps=steps,
        wall_time=wall,
        real_time_factor=sim_time / wall if wall > 0 else float("inf"),
    )
    info = controller.episode_info() if hasattr(controller, "episode_info") else {}
    return EpisodeResult(log=log, summary=summary, info=dict(info))
