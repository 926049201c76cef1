"""EpisodeStepper: the episode loop of :func:`~handqp.sim.episode.run_episode`, a chunk
of control steps at a time.

Each control step runs, in this order: observe -> controller.step -> check torque ->
simulator.step (apply, physics) -> log (state after the step, the goal active at
that step). At the end of a chunk the RRC reward of each of its steps is computed
from the cube position the task scores: the simulator's ``scored_cube_position()``
where it has one, the logged true position otherwise. :func:`run_episode` runs the
whole episode as one chunk; the Gymnasium environment (:mod:`handqp.envs`) runs one
chunk per action.
"""

from __future__ import annotations

import time

import numpy as np

from handqp.checks import all_finite
from handqp.control.controller import Controller
from handqp.errors import ControllerError, InvalidInput
from handqp.observation import Observation
from handqp.rrc.reward import record_rewards
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory
from handqp.sim.episode_log import EpisodeLog
from handqp.sim.simulator import Simulator

__all__ = ["EpisodeStepper"]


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


class EpisodeStepper:
    """One episode of ``controller`` in ``sim`` along ``trajectory``, stepped in chunks.

    Building it resets the simulator (hand at ``q_initial``, cube at ``cube_position``
    with ``cube_yaw`` [rad]) and the controller; :meth:`run` then advances it.

    Args:
        sim: the simulator (a :class:`~handqp.sim.Simulator` or any object with its
            ``reset``, ``step``, ``set_goal_marker``, ``hand`` and ``control_dt``).
        controller: any :class:`~handqp.control.controller.Controller`.
        trajectory: the goals.
        steps: control steps of the episode (default: a full RRC episode, 120 000).

    Attributes:
        log: the :class:`~handqp.sim.episode_log.EpisodeLog`, written up to :attr:`k`.
        steps: the episode's length [control steps].
        k: control steps run so far.
        observation: the simulator's observation after the last step (after the reset
            before the first).
        goals: the goal active at each step of the episode, shape (steps, 3) [m].
        wall_time: wall-clock time spent inside :meth:`run` [s].

    Raises:
        InvalidInput: ``steps`` below 1, or so many that the log does not fit in memory.
    """

    def __init__(
        self,
        sim: Simulator,
        controller: Controller,
        trajectory: Trajectory,
        steps: int | None = None,
        *,
        cube_position: np.ndarray | None = None,
        cube_yaw: float = 0.0,
        q_initial: np.ndarray | None = None,
    ) -> None:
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
        self.sim = sim
        self.controller = controller
        self.trajectory = trajectory
        self.steps = steps
        self.log = log
        self.goals = goals
        self.k = 0
        self.wall_time = 0.0
        self.observation: Observation = sim.reset(
            q=q_initial, cube_position=cube_position, cube_yaw=cube_yaw
        )
        controller.reset(trajectory)
        # the world's cube as the simulator has it after reset (a perturbation draws it)
        log.cube_mass[:] = getattr(sim, "cube_mass", np.nan)
        log.tip_cube_friction[:] = getattr(sim, "tip_cube_friction", np.nan)
        # a perturbed simulator or a camera observes a noisy, delayed cube: log the true one
        self._perturbed = (
            getattr(sim, "perturbation", None) is not None
            or getattr(sim, "camera", None) is not None
        )
        self._scored_position = getattr(sim, "scored_cube_position", None)
        self._scored = np.full((steps, 3), np.nan) if self._scored_position is not None else None
        # Simulator.step rejects a torque of the wrong shape or with NaN/inf (InvalidInput)
        # before it changes anything, by the same test as here: with it, the test below
        # runs only when the step refuses the torque (other simulators: on every step).
        self._checked_by_step = type(sim) is Simulator
        # the goal changes a few times an episode: move the marker only then (reset put
        # it back to the model's default, so step 0 always sets it)
        self._goal_moves = [True, *np.any(goals[1:] != goals[:-1], axis=1).tolist()]
        # The loop runs millions of times per benchmark and once per action in the
        # Gymnasium environment: the bound methods and the log arrays are looked up once.
        # An adaptive outer loop's estimates (the whole-hand carry's) are logged too.
        outer = getattr(controller, "outer", None)
        self._loop_bindings = (
            sim.set_goal_marker,
            sim.step,
            controller.step,
            getattr(controller, "force_closure", None),
            outer if hasattr(outer, "planning_mass") else None,
            log.t,
            log.q,
            log.dq,
            log.tau,
            log.tau_applied,
            log.cube_position,
            log.cube_orientation,
            log.tip_forces,
            log.force_closure,
            log.force_error,
            log.mass_estimate,
            log.friction_estimate,
        )

    @property
    def done(self) -> bool:
        """True when all :attr:`steps` steps have run."""
        return self.k >= self.steps

    def scored_positions(self) -> np.ndarray:
        """The cube position the task scored at each step run so far, shape (k, 3) [m]."""
        positions = self.log.cube_position if self._scored is None else self._scored
        return positions[: self.k]

    def run(self, n: int) -> float:
        """Run the next ``n`` control steps (fewer if the episode ends first) and return
        the sum of their RRC rewards (0.0 when none is left).

        Raises:
            InvalidInput: ``n`` below 1; or the simulator refused a torque for a reason
                of its own.
            ControllerError: the controller raised or returned a torque of the wrong
                shape or with NaN/inf; the error names the step and carries the log so
                far.
        """
        n = int(n)
        if n < 1:
            raise InvalidInput(f"n must be >= 1 control steps, got {n}")
        first = self.k
        last = min(first + n, self.steps)
        if last == first:
            return 0.0
        sim, log, nv = self.sim, self.log, self.sim.hand.nv
        (
            set_goal_marker,
            sim_step,
            controller_step,
            closure,
            estimates,
            log_t,
            log_q,
            log_dq,
            log_tau,
            log_applied,
            log_cube_position,
            log_cube_orientation,
            log_tip_forces,
            log_closure,
            log_force_error,
            log_mass,
            log_friction,
        ) = self._loop_bindings
        goals, goal_moves = self.goals, self._goal_moves
        perturbed, checked_by_step = self._perturbed, self._checked_by_step
        scored, scored_position = self._scored, self._scored_position
        obs = self.observation
        k = first
        start = time.perf_counter()
        try:
            for k in range(first, last):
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
                if estimates is not None:
                    mass, friction = estimates.planning_mass, estimates.planning_friction
                    if mass is not None:
                        log_mass[k] = mass
                    if friction is not None:
                        log_friction[k] = friction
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
        finally:
            self.wall_time += time.perf_counter() - start
            self.k = k  # the step that raised, if one did
        self.k = last
        self.observation = obs
        positions = log.cube_position if scored is None else scored
        rewards = log.reward
        record_rewards(goals, positions, first, last, log.goal, rewards)
        if last - first == 1:
            return float(rewards[first])
        return float(rewards[first:last].sum())  # np.sum's value, without its wrapper
