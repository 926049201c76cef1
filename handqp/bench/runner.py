"""Benchmark runner: episodes of every configuration under every variant.

Each finished episode is written to ``OUT/episodes/<variant>/<config>/seed<N>.json``
at once (``<variant>+perturb`` for episodes under the default
:class:`~handqp.sim.perturbation.Perturbation`), so an interrupted run keeps what it
finished and a rerun with the same arguments resumes (finished episodes are read back, not rerun).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS, VARIANTS, variant_trajectory
from handqp.bench.metrics import (
    joint_limit_excess,
    reward_statistics,
    time_to_first_goal,
    torque_limit_excess,
)
from handqp.control.controller import make_controller
from handqp.errors import InvalidInput

__all__ = ["EpisodeJob", "aggregate", "perturbation_rng", "run_benchmark", "run_job"]


@dataclass(frozen=True)
class EpisodeJob:
    """One episode of the benchmark."""

    config: str
    variant: str
    seed: int
    steps: int
    save_log: bool = False
    perturb: bool = False
    engine: str = "mujoco"

    @property
    def variant_key(self) -> str:
        """The variant's name in results: ``<variant>`` or ``<variant>+perturb``, with
        ``@pybullet`` appended for the pybullet engine."""
        key = f"{self.variant}+perturb" if self.perturb else self.variant
        return key if self.engine == "mujoco" else f"{key}@{self.engine}"

    def path(self, out: Path) -> Path:
        """Where this episode's result is written."""
        return out / "episodes" / self.variant_key / self.config / f"seed{self.seed}.json"


def perturbation_rng(seed: int) -> np.random.Generator:
    """The perturbation generator of episode ``seed``: a stream apart from the trajectory's."""
    return np.random.default_rng([seed, PERTURBATION_STREAM])


PERTURBATION_STREAM = 1
"""Second word of the perturbation seed ``[seed, 1]`` (the trajectory uses ``seed``)."""


def run_job(job: EpisodeJob, out: Path | None = None) -> dict[str, object]:
    """Run one episode and return its metrics (and save its log if asked)."""
    from handqp.sim import run_episode
    from handqp.sim.engine import benchmark_simulator

    variant = VARIANTS[job.variant]
    config = CONFIGS[job.config]
    hand = variant.hand()
    sim = benchmark_simulator(job.engine, variant, hand, job.perturb, perturbation_rng(job.seed))
    controller = make_controller(hand, **config.controller_kwargs())  # type: ignore[arg-type]
    trajectory = variant_trajectory(variant, job.seed)
    result = run_episode(sim, controller, trajectory, steps=job.steps)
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
        **info,
    }
    if job.save_log and out is not None:
        log_dir = out / "logs"
        log_dir.mkdir(parents=True, exist_ok=True)
        log.save(log_dir / f"{job.variant_key}_{job.config}_seed{job.seed}.npz")
    return metrics


def _load_compiled_code(inner_maps: set[str]) -> None:
    """Build a controller per inner map and step a simulator once, in this process.

    The first use after installation compiles the numba functions of the control step
    and the simulator (some 10 s) and caches them; done here, before the worker
    processes start, the workers load them from the cache instead of each compiling
    them at the same time.
    """
    from handqp.sim import Simulator

    hand = VARIANTS["nominal"].hand()
    for inner in sorted(inner_maps):
        make_controller(hand, inner=inner)
    Simulator(hand).step(hand.clip_torque(hand.state(hand.q_default).h))


def _run_and_store(job: EpisodeJob, out: Path) -> dict[str, object]:
    metrics = run_job(job, out)
    path = job.path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(metrics, indent=1, default=float))
    tmp.replace(path)
    return metrics


def aggregate(episodes: Sequence[dict[str, object]]) -> dict[str, dict[str, dict[str, object]]]:
    """Per variant and configuration: reward statistics and the other metrics."""
    grouped: dict[tuple[str, str], list[dict[str, object]]] = {}
    for e in episodes:
        grouped.setdefault((str(e["variant"]), str(e["config"])), []).append(e)
    table: dict[str, dict[str, dict[str, object]]] = {}
    for (variant, config), rows in sorted(grouped.items()):
        rows = sorted(rows, key=lambda r: int(r["seed"]))  # type: ignore[arg-type]

        def column(key: str, rows: list[dict[str, object]] = rows) -> np.ndarray:
            return np.array([float(r.get(key, math.nan)) for r in rows])  # type: ignore[arg-type]

        first = column("time_to_first_goal_s")
        reached = first[np.isfinite(first)]
        table.setdefault(variant, {})[config] = {
            "reward": reward_statistics(column("cumulative_reward")),
            "drops": int(column("drops").sum()),
            "regrasps": int(column("regrasps").sum()),
            "first_goal_reached": int(reached.size),
            "time_to_first_goal_s_median": float(np.median(reached)) if reached.size else None,
            "clipped_fraction": float(column("clipped_fraction").mean()),
            "fallbacks": int(column("fallbacks").sum()),
            "max_slack": float(column("max_slack").max()),
            "joint_limit_excess_rad": float(column("joint_limit_excess_rad").max()),
            "torque_limit_excess_Nm": float(column("torque_limit_excess_Nm").max()),
            "step_time_median_us": float(np.median(column("step_time_median_us"))),
            "step_time_p99_us": float(np.median(column("step_time_p99_us"))),
            "real_time_factor": float(np.median(column("real_time_factor"))),
            "seeds": [int(r["seed"]) for r in rows],  # type: ignore[arg-type]
        }
    return table


def run_benchmark(
    out: Path,
    *,
    configs: Sequence[str] = DEFAULT_CONFIGS,
    variants: Sequence[str] = ("nominal",),
    episodes: int = 10,
    seed: int = 0,
    steps: int = 120_000,
    workers: int = 1,
    resume: bool = True,
    perturb: bool = False,
    on_done: Callable[[dict[str, object]], None] | None = None,
    engine: str = "mujoco",
) -> list[dict[str, object]]:
    """Run (or resume) the benchmark and return every episode's metrics.

    Episode ``i`` uses trajectory seed ``seed + i`` for every configuration. With
    ``perturb``, every episode is also run under the default
    :class:`~handqp.sim.perturbation.Perturbation` (generator
    :func:`perturbation_rng` of the episode seed, so reproducible), stored under the
    variant ``<variant>+perturb`` beside the unperturbed one.
    """
    for name in configs:
        if name not in CONFIGS:
            raise InvalidInput(f"unknown configuration {name!r}; valid: {', '.join(CONFIGS)}")
    for name in variants:
        if name not in VARIANTS:
            raise InvalidInput(f"unknown variant {name!r}; valid: {', '.join(VARIANTS)}")
    if episodes < 1 or steps < 1 or workers < 1:
        raise InvalidInput(
            f"episodes, steps and workers must be >= 1, got {episodes}, {steps}, {workers}"
        )
    out = Path(out)
    from handqp.sim.engine import ENGINES

    if engine not in ENGINES:
        raise InvalidInput(f"unknown engine {engine!r}; valid: {', '.join(ENGINES)}")
    jobs = [
        EpisodeJob(c, v, seed + i, steps, save_log=(i == 0), perturb=p, engine=engine)
        for v in variants
        for p in ((False, True) if perturb else (False,))
        for i in range(episodes)
        for c in configs
    ]
    results: list[dict[str, object]] = []
    todo: list[EpisodeJob] = []
    for job in jobs:
        path = job.path(out)
        if resume and path.is_file():
            stored = json.loads(path.read_text())
            if stored.get("steps") == steps:
                results.append(stored)
                if on_done:
                    on_done(stored)
                continue
        todo.append(job)
    if workers == 1:
        for job in todo:
            metrics = _run_and_store(job, out)
            results.append(metrics)
            if on_done:
                on_done(metrics)
    else:
        _load_compiled_code({CONFIGS[job.config].inner for job in todo})
        # the slower QP episodes first, so that the last episodes to finish (while the
        # other workers may already idle) are the shorter ones
        by_cost = sorted(todo, key=lambda job: CONFIGS[job.config].inner != "qp")
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_run_and_store, job, out) for job in by_cost]
            for future in as_completed(futures):
                metrics = future.result()
                results.append(metrics)
                if on_done:
                    on_done(metrics)
    order = {(j.variant_key, j.config, j.seed): k for k, j in enumerate(jobs)}
    results.sort(key=lambda r: order[(str(r["variant"]), str(r["config"]), int(r["seed"]))])  # type: ignore[arg-type]
    return results
