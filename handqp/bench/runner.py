"""Benchmark runner: episodes of every configuration under every variant.

Each finished episode is written to ``OUT/episodes/<variant>/<config>/seed<N>.json``
at once (``<variant>+perturb`` for episodes under the default
:class:`~handqp.sim.perturbation.Perturbation`; see
:mod:`handqp.bench.episode_file`), so an interrupted run keeps what it finished and
a rerun with the same arguments resumes: finished episodes are read back, not rerun,
and a damaged file is set aside and its episode rerun. The files are the same
whichever executor (:mod:`handqp.bench.executors`) computed them, so a sweep can
move between the process pool and Ray and resume.

Before any episode runs, every argument is checked, ``OUT`` is created and
test-written, its free space compared with what the run writes, and ``OUT`` locked
(:class:`~handqp.bench.folder_lock.FolderLock`). Workers compute; only this process
writes files, each atomically (:mod:`handqp.files`). The run stops at the first
error or on Ctrl-C, with the episodes finished so far stored.
"""

from __future__ import annotations

import math
import shutil
import warnings
from collections.abc import Callable, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS, VARIANTS, variant_trajectory
from handqp.bench.episode_file import read_episode, set_aside, write_episode
from handqp.bench.executors import EXECUTORS, ray_available, run_jobs
from handqp.bench.folder_lock import FolderLock
from handqp.bench.metrics import (
    joint_limit_excess,
    reward_statistics,
    time_to_first_goal,
    torque_limit_excess,
)
from handqp.control.controller import make_controller
from handqp.errors import DamagedEpisodeFile, InvalidInput, OutputError
from handqp.files import check_writable_folder
from handqp.rrc.trajectory import EPISODE_LENGTH
from handqp.sim.engine import ENGINES

__all__ = [
    "ENGINES",
    "MAX_EPISODES",
    "MAX_SEED",
    "MAX_STEPS",
    "EpisodeJob",
    "aggregate",
    "check_benchmark_arguments",
    "perturbation_rng",
    "run_benchmark",
    "run_job",
    "stored_episodes",
]

MAX_EPISODES = 100_000
"""Most episodes per configuration and variant in one benchmark."""

MAX_SEED = 2**32 - 1
"""Largest trajectory seed (``seed + episodes - 1`` must not exceed it)."""

MAX_STEPS = EPISODE_LENGTH
"""Most steps per benchmark episode: one RRC 2021 episode (120 000 steps, 2 min)."""

LOG_BYTES_PER_STEP = 600
"""Upper bound of an episode log's size per step [bytes]: the TriFingerPro's log holds
66 float64 values per step, 528 bytes before compression."""

EPISODE_FILE_BYTES = 4096
"""Upper estimate of one episode file plus its share of the report [bytes]."""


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
        engine: simulation engine, one of :data:`ENGINES`.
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
    sim = benchmark_simulator(job.engine, variant, hand, job.perturb, perturbation_rng(job.seed))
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
        **info,
    }
    if job.save_log:
        metrics["log"] = log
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


def aggregate(episodes: Sequence[dict[str, object]]) -> dict[str, dict[str, dict[str, object]]]:
    """Per variant and configuration: reward statistics and the other metrics."""
    grouped: dict[tuple[str, str], list[dict[str, object]]] = {}
    for e in episodes:
        grouped.setdefault((str(e["variant"]), str(e["config"])), []).append(e)
    table: dict[str, dict[str, dict[str, object]]] = {}
    for (variant, config), rows in sorted(grouped.items()):
        rows = sorted(rows, key=lambda r: int(r["seed"]))  # type: ignore[call-overload]

        def column(key: str, rows: list[dict[str, object]] = rows) -> np.ndarray:
            values = [r.get(key) for r in rows]
            return np.array([math.nan if v is None else float(v) for v in values])  # type: ignore[arg-type]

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
            "seeds": [int(r["seed"]) for r in rows],  # type: ignore[call-overload]
        }
    return table


def _unique_names(names: Sequence[str], valid: dict[str, object], what: str) -> list[str]:
    names = list(names)
    if not names:
        raise InvalidInput(f"{what}: give at least one name; valid: {', '.join(valid)}")
    for name in names:
        if name not in valid:
            raise InvalidInput(f"{what}: unknown {name!r}; valid: {', '.join(valid)}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InvalidInput(
            f"{what}: {', '.join(repr(n) for n in twice)} given more than once; give each name once"
        )
    return names


def _whole(value: object, what: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InvalidInput(f"{what} must be an integer in {low}..{high}, got {value!r}")
    if not low <= int(value) <= high:
        raise InvalidInput(f"{what} must be in {low}..{high}, got {value}")
    return int(value)


def check_benchmark_arguments(
    *,
    configs: Sequence[str],
    variants: Sequence[str],
    episodes: int,
    seed: int,
    steps: int,
    workers: int,
    executor: str = "process",
    address: str | None = None,
    engine: str = "mujoco",
) -> None:
    """Check the arguments of :func:`run_benchmark` (names, ranges, executor).

    Raises:
        InvalidInput: the first argument out of its range, an unknown or repeated
            name, or an executor that is not available; the message names the
            command-line option and what is valid.
    """
    _unique_names(configs, CONFIGS, "--configs")  # type: ignore[arg-type]
    _unique_names(variants, VARIANTS, "--variant")  # type: ignore[arg-type]
    _whole(episodes, "--episodes", 1, MAX_EPISODES)
    _whole(seed, "--seed", 0, MAX_SEED)
    if seed + episodes - 1 > MAX_SEED:
        raise InvalidInput(
            f"--seed + --episodes - 1 must be at most {MAX_SEED}, got {seed + episodes - 1}"
        )
    _whole(steps, "--steps", 1, MAX_STEPS)
    _whole(workers, "--workers", 1, 256)
    if executor not in EXECUTORS:
        raise InvalidInput(f"--executor: unknown {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise InvalidInput("--address: a Ray cluster address needs --executor ray")
    if address is not None and not (isinstance(address, str) and address.strip()):
        raise InvalidInput(f"--address must be a Ray address such as 'auto', got {address!r}")
    if executor == "ray" and not ray_available():
        raise InvalidInput("--executor ray needs Ray: pip install 'handqp[ray]'")
    if engine not in ENGINES:
        raise InvalidInput(f"--engine: unknown {engine!r}; valid: {', '.join(ENGINES)}")


def _check_free_space(out: Path, todo: Sequence[EpisodeJob]) -> None:
    """Refuse to start when ``out`` cannot hold what the run writes (an estimate)."""
    need = EPISODE_FILE_BYTES * (len(todo) + 1) + sum(
        LOG_BYTES_PER_STEP * job.steps for job in todo if job.save_log
    )
    free = shutil.disk_usage(out).free
    if free < need:
        raise OutputError(
            f"--out: {str(out)!r} has {free / 1e6:.2f} MB free, the run writes up to "
            f"{need / 1e6:.2f} MB; free some space or choose another folder"
        )


def _compute(job: EpisodeJob) -> dict[str, object]:
    """The worker's task: run the episode (a module-level function, for pickling)."""
    return run_job(job)


def _note(on_message: Callable[[str], None] | None, message: str) -> None:
    if on_message is None:
        warnings.warn(message, stacklevel=3)
    else:
        on_message(message)


def _read_stored(
    job: EpisodeJob, out: Path, on_message: Callable[[str], None] | None
) -> dict[str, object] | None:
    """The stored metrics of ``job``, or None (absent, another run's, or damaged)."""
    path = job.path(out)
    if not path.is_file():
        return None
    try:
        stored = read_episode(path, job.config, job.variant_key, job.seed)
    except DamagedEpisodeFile as err:
        aside = set_aside(path)
        _note(on_message, f"{err}; moved to {str(aside)!r}, the episode runs again")
        return None
    return stored if job.matches(stored) else None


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
    executor: str = "process",
    address: str | None = None,
    engine: str = "mujoco",
    on_start: Callable[[int], None] | None = None,
    on_done: Callable[[dict[str, object]], None] | None = None,
    on_message: Callable[[str], None] | None = None,
) -> list[dict[str, object]]:
    """Run (or resume) the benchmark and return every episode's metrics.

    Episode ``i`` uses trajectory seed ``seed + i`` for every configuration. With
    ``perturb``, every episode is also run under the default
    :class:`~handqp.sim.perturbation.Perturbation` (generator
    :func:`perturbation_rng` of the episode seed, so reproducible), stored under the
    variant ``<variant>+perturb`` beside the unperturbed one.

    Args:
        out: output folder (created; locked for the run).
        configs, variants: names in :data:`CONFIGS` and :data:`VARIANTS`, each once.
        episodes: episodes per configuration and variant (1 .. :data:`MAX_EPISODES`).
        seed: seed of the first episode (0 .. :data:`MAX_SEED`).
        steps: control steps per episode (1 .. :data:`MAX_STEPS`).
        workers: worker processes, or the CPUs of a local Ray instance.
        resume: read finished episodes back instead of rerunning them.
        perturb: also run every episode under the default perturbation.
        executor: "process" or "ray" (:mod:`handqp.bench.executors`).
        address: Ray cluster address (None: a local Ray instance).
        engine: simulation engine of every episode (:data:`ENGINES`).
        on_start: called with the number of episodes once every check has passed,
            before the stored episodes are read back and any episode runs.
        on_done: called with each episode's metrics as it is stored or read back.
        on_message: called with each notice (a damaged file set aside); default: a
            :class:`UserWarning`.

    Raises:
        InvalidInput: an argument out of range (before anything runs).
        OutputError: ``out`` is not a writable folder or too full (before anything
            runs), or a file cannot be written (the run stops there).
        FolderLocked: another benchmark is writing into ``out``.
        ControllerError: an episode failed; the run stops at the first one.
    """
    check_benchmark_arguments(
        configs=configs,
        variants=variants,
        episodes=episodes,
        seed=seed,
        steps=steps,
        workers=workers,
        executor=executor,
        address=address,
        engine=engine,
    )
    out = check_writable_folder(out, "--out")
    jobs = [
        EpisodeJob(c, v, seed + i, steps, save_log=(i == 0), perturb=p, engine=engine)
        for v in variants
        for p in ((False, True) if perturb else (False,))
        for i in range(episodes)
        for c in configs
    ]
    results: list[dict[str, object]] = []
    with FolderLock(out):
        stored = {job: _read_stored(job, out, on_message) if resume else None for job in jobs}
        todo = [job for job in jobs if stored[job] is None]
        _check_free_space(out, todo)
        if on_start:
            on_start(len(jobs))
        for job in jobs:
            metrics = stored[job]
            if metrics is not None:
                results.append(metrics)
                if on_done:
                    on_done(metrics)
        if todo and executor == "process" and workers > 1:
            _load_compiled_code({CONFIGS[job.config].inner for job in todo})
        # the slower QP episodes first, so that the last episodes to finish (while the
        # other workers may already idle) are the shorter ones
        todo.sort(key=lambda job: CONFIGS[job.config].inner != "qp")
        with closing(
            run_jobs(todo, _compute, executor=executor, workers=workers, address=address)
        ) as finished:
            for job, metrics in finished:
                log = metrics.pop("log", None)
                if log is not None:
                    job.log_path(out).parent.mkdir(parents=True, exist_ok=True)
                    log.save(job.log_path(out))  # type: ignore[attr-defined]
                write_episode(job.path(out), metrics)
                results.append(metrics)
                if on_done:
                    on_done(metrics)
    order = {(j.variant_key, j.config, j.seed): k for k, j in enumerate(jobs)}
    results.sort(key=lambda r: order[(str(r["variant"]), str(r["config"]), int(r["seed"]))])  # type: ignore[call-overload]
    return results


def stored_episodes(
    out: Path, on_message: Callable[[str], None] | None = None
) -> list[dict[str, object]]:
    """Every episode stored under ``out/episodes`` (for ``handqp bench --report``).

    A damaged file is named through ``on_message`` (default: a warning) and skipped;
    nothing is moved or run.

    Raises:
        OutputError: ``out`` has no ``episodes`` folder or it holds no episode file.
    """
    out = Path(out)
    folder = out / "episodes"
    if not folder.is_dir():
        raise OutputError(
            f"--report: {str(out)!r} holds no benchmark episodes (no folder "
            f"{str(folder)!r}); give the --out folder of a handqp bench run"
        )
    episodes = []
    for path in sorted(folder.glob("*/*/seed*.json")):
        variant, config = path.parent.parent.name, path.parent.name
        try:
            episodes.append(read_episode(path, config, variant))
        except DamagedEpisodeFile as err:
            _note(on_message, f"{err}; skipped")
    if not episodes:
        raise OutputError(f"--report: no readable episode file under {str(folder)!r}")
    episodes.sort(key=lambda e: (str(e["variant"]), int(e["seed"]), str(e["config"])))  # type: ignore[call-overload]
    return episodes
