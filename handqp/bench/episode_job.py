"""One benchmark episode: the job a worker runs, and the metrics it returns.

An :class:`EpisodeJob` names a configuration, a variant, a seed and the engine; its
paths say where its result (:mod:`handqp.bench.episode_file`) and log are stored.
:func:`run_job` runs it in the calling process, whichever executor
(:mod:`handqp.bench.executors`) called it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.bench.metrics import joint_limit_excess, time_to_first_goal, torque_limit_excess
from handqp.control.controller import make_controller
from handqp.sim.engine import ENGINES

__all__ = ["PERTURBATION_STREAM", "EpisodeJob", "perturbation_rng", "run_job"]


@dataclass(frozen=True)
class EpisodeJob:
    """One episode of the benchmark: everything a worker needs to run it.

    Attributes:
        config: name in :data:`~handqp.bench.configs.CONFIGS`.
        variant: name in :data:`~handqp.bench.configs.VARIANTS`.
        seed: trajectory seed.
        steps: control steps.
        save_log: also return the episode log (written to ``OUT/logs``).
        perturb: run under the default sim-to-real perturbation.
        engine: simulation engine, one of :data:`~handqp.sim.engine.ENGINES`.
    """

    config: str
    variant: str
    seed: int
    steps: int
    save_log: bool = False
    perturb: bool = False
    engine: str = "mujoco"

    @property
    def variant_key(self) -> str:
        """The variant's name in results and paths: ``<variant>``, then ``+perturb``
        under the perturbation and ``@<engine>`` for an engine other than MuJoCo."""
        key = f"{self.variant}+perturb" if self.perturb else self.variant
        return key if self.engine == ENGINES[0] else f"{key}@{self.engine}"

    def path(self, out: Path) -> Path:
        """Where this episode's result is written."""
        return out / "episodes" / self.variant_key / self.config / f"seed{self.seed}.json"

    def log_path(self, out: Path) -> Path:
        """Where this episode's log is written (when :attr:`save_log`)."""
        return out / "logs" / f"{self.variant_key}_{self.config}_seed{self.seed}.npz"

    def matches(self, stored: dict[str, object]) -> bool:
        """Whether a stored episode's metrics are this job's (steps and engine)."""
        return stored.get("steps") == self.steps and stored.get("engine", "mujoco") == self.engine


def perturbation_rng(seed: int) -> np.random.Generator:
    """The perturbation generator of episode ``seed``: a stream apart from the trajectory's."""
    return np.random.default_rng([seed, PERTURBATION_STREAM])


PERTURBATION_STREAM = 1
"""Second word of the perturbation seed ``[seed, 1]`` (the trajectory uses ``seed``)."""


def run_job(job: EpisodeJob) -> dict[str, object]:
    """Run one episode and return its metrics, with its log under ``"log"`` if asked.

    The metrics are those :mod:`handqp.bench.episode_file` stores; ``"log"`` (only
    with ``job.save_log``) is the :class:`~handqp.sim.episode.EpisodeLog`.
    """
    from handqp.sim import run_episode
    from handqp.sim.engine import benchmark_simulator

    variant = VARIANTS[job.variant]
    config = CONFIGS[job.config]
    hand = variant.hand()
    sim = benchmark_simulator(
        job.engine, variant, hand, job.perturb, perturbation_rng(job.seed), seed=job.seed
    )
    controller = make_controller(hand, **config.controller_kwargs())  # type: ignore[arg-type]
    trajectory = variant_trajectory(variant, job.seed)
    result = run_episode(sim, controller, trajectory, steps=job.steps)  # type: ignore[arg-type]
    log, summary, info = result.log, result.summary, result.info
    metrics: dict[str, object] = {
        "config": job.config,
        "variant": job.variant_key,
        "seed": job.seed,
        "perturbed": job.perturb,
        "engine": job.engine,
        "steps": summary.steps,
        "cumulative_reward": summary.cumulative_reward,
        "time_to_first_goal_s": time_to_first_goal(log.t, log.cube_position, log.goal),
        "joint_limit_excess_rad": joint_limit_excess(log.q, hand.q_min, hand.q_max),
        "torque_limit_excess_Nm": torque_limit_excess(log.tau, hand.tau_max),
        "real_time_factor": summary.real_time_factor,
        # the world's cube as the episode had it (drawn in randomised worlds)
        "cube_mass_kg": getattr(sim, "cube_mass", None),
        "cube_friction": getattr(sim, "cube_friction", None),
        **info,
    }
    if job.save_log:
        metrics["log"] = log
    return metrics
