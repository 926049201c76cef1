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

import shutil
import warnings
from collections.abc import Callable, Sequence
from contextlib import closing
from pathlib import Path

from handqp.bench.aggregation import aggregate
from handqp.bench.arguments import MAX_EPISODES, MAX_SEED, MAX_STEPS, check_benchmark_arguments
from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS, VARIANTS
from handqp.bench.episode_file import read_episode, set_aside, write_episode
from handqp.bench.episode_job import EpisodeJob, perturbation_rng, run_job
from handqp.bench.executors import run_jobs
from handqp.bench.folder_lock import FolderLock
from handqp.control.controller import make_controller
from handqp.errors import DamagedEpisodeFile, OutputError
from handqp.files import check_writable_folder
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

LOG_BYTES_PER_STEP = 600
"""Upper bound of an episode log's size per step [bytes]: the TriFingerPro's log holds
66 float64 values per step, 528 bytes before compression."""

EPISODE_FILE_BYTES = 4096
"""Upper estimate of one episode file plus its share of the report [bytes]."""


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
    on_running: Callable[[int], None] | None = None,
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
        on_running: called with the number of episodes to run once the compiled code
            is loaded and the first of them are handed to the workers (not called when
            every episode is stored).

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
        started = None if on_running is None else lambda: on_running(len(todo))
        with closing(
            run_jobs(
                todo,
                _compute,
                executor=executor,
                workers=workers,
                address=address,
                on_started=started if todo else None,
            )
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
