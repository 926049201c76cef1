"""Executors: run benchmark jobs in this process, a process pool, or as Ray tasks.

:func:`run_jobs` yields ``(job, result)`` pairs as the jobs finish. Only the caller
writes files; the workers compute and return. Each executor keeps a bounded window
of jobs in flight, so that on the first error, on Ctrl-C (``KeyboardInterrupt``) or
when the caller stops iterating, the jobs not started are cancelled and the running
ones abandoned at once: within about a second, whatever the episode length.

- ``"process"``: a :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers``
  processes started with ``spawn`` (``workers == 1``: in this process). Each worker
  ignores SIGINT (the parent decides), asks Linux to kill it when its parent dies
  (``prctl(PR_SET_PDEATHSIG, SIGKILL)``) and also watches its parent's process id,
  so that no worker outlives a killed benchmark. The parent records every process the
  pool spawns (SIGINT is held back while a job is submitted, so a process is never
  half-started), and on an error or Ctrl-C kills them all, also the ones still
  starting, so that the interpreter's exit never waits for a worker.
- ``"ray"``: Ray tasks (``pip install 'handqp[ray]'``) on a local Ray instance of
  ``workers`` CPUs started for the run and shut down after it, or on a running
  cluster given by ``address`` (e.g. ``"auto"`` or ``"ray://head:10001"``), which is
  left running. When Ray is already initialised in this process, that session is
  used and left running.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import TypeVar

from handqp.errors import InvalidInput, WorkerLost

__all__ = ["EXECUTORS", "ray_available", "run_jobs"]

EXECUTORS: tuple[str, ...] = ("process", "ray")
"""Executor names accepted by :func:`run_jobs` (``handqp bench --executor``)."""

J = TypeVar("J")
R = TypeVar("R")

_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
_PARENT_POLL_S = 0.5


def ray_available() -> bool:
    """Whether the optional ``ray`` package can be imported."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(_PARENT_POLL_S)


def _worker_start(parent: int) -> None:
    """Initialiser of a pool worker: ignore SIGINT and die with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # spawned while the parent held SIGINT back (inherited mask): ignored from now on
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _in_process(
    jobs: Sequence[J], task: Callable[[J], R], on_started: Callable[[], None] | None
) -> Generator[tuple[J, R], None, None]:
    if on_started is not None:
        on_started()
    for job in jobs:
        yield job, task(job)


class _SigintHeld:
    """Hold SIGINT back (in the main thread) while the block runs; a Ctrl-C pressed
    meanwhile is delivered when it ends."""

    def __enter__(self) -> None:
        self.held = threading.current_thread() is threading.main_thread()
        if self.held:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})

    def __exit__(self, *exc: object) -> None:
        if self.held:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _process_pool(
    jobs: Sequence[J], task: Callable[[J], R], workers: int, on_started: Callable[[], None] | None
) -> Generator[tuple[J, R], None, None]:
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_worker_start,
        initargs=(os.getpid(),),
    )
    spawned: set[multiprocessing.process.BaseProcess] = set()
    queue = iter(jobs)
    running: dict[Future[R], J] = {}
    finished = False

    def submit() -> None:
        job = next(queue, None)
        if job is not None:
            # the pool spawns its worker processes in submit (start method "spawn")
            with _SigintHeld():
                before = set(multiprocessing.active_children())
                running[pool.submit(task, job)] = job
                spawned.update(set(multiprocessing.active_children()) - before)

    try:
        for _ in range(workers):
            submit()
        if on_started is not None:
            on_started()
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                job = running.pop(future)
                try:
                    result = future.result()  # raises the job's error
                except BrokenProcessPool as err:
                    raise WorkerLost(
                        f"a worker process died while running {job!r} (killed or out of "
                        "memory); the finished episodes are kept, rerun to resume"
                    ) from err
                submit()
                yield job, result
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _abandon(pool, spawned)


def _abandon(pool: ProcessPoolExecutor, workers: set[multiprocessing.process.BaseProcess]) -> None:
    """Cancel the queued jobs and kill the pool's workers, the running and the starting
    ones (their jobs are abandoned)."""
    with _SigintHeld():
        pool.shutdown(wait=False, cancel_futures=True)
        for process in workers:
            if process.is_alive():
                process.kill()
        for process in workers:
            process.join(timeout=5.0)


def _ray_tasks(
    jobs: Sequence[J],
    task: Callable[[J], R],
    workers: int,
    address: str | None,
    on_started: Callable[[], None] | None,
) -> Generator[tuple[J, R], None, None]:
    try:
        import ray
    except ImportError as err:
        raise InvalidInput("--executor ray needs Ray: pip install 'handqp[ray]'") from err
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(task)
    queue = iter(jobs)
    running: dict[object, J] = {}
    window = max(2 * workers, 2 * int(ray.cluster_resources().get("CPU", workers)))
    finished = False

    def submit() -> None:
        job = next(queue, None)
        if job is not None:
            running[remote.remote(job)] = job

    try:
        for _ in range(window):
            submit()
        if on_started is not None:
            on_started()
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            job = running.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError as err:  # the job's own error
                cause = getattr(err, "cause", None)
                if isinstance(cause, Exception):
                    raise cause from None
                raise
            except ray.exceptions.RayError as err:  # a worker or node died
                raise WorkerLost(
                    f"a Ray worker died while running {job!r} ({type(err).__name__}); the "
                    "finished episodes are kept, rerun to resume"
                ) from err
            submit()
            yield job, result
        finished = True
    finally:
        if not finished:
            for ref in running:
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


def run_jobs(
    jobs: Sequence[J],
    task: Callable[[J], R],
    *,
    executor: str = "process",
    workers: int = 1,
    address: str | None = None,
    on_started: Callable[[], None] | None = None,
) -> Generator[tuple[J, R], None, None]:
    """Run ``task(job)`` for every job; yield ``(job, result)`` as each one finishes.

    Args:
        jobs: the jobs (picklable).
        task: a module-level function (the workers import it by name).
        executor: "process" or "ray" (see the module docstring).
        workers: worker processes, or the CPUs of a local Ray instance.
        address: the Ray cluster's address (``executor="ray"`` only; None: a local
            instance).
        on_started: called once the first jobs are handed to the workers (at the
            generator's first step), before any result is waited for.

    Raises:
        InvalidInput: an unknown executor, an address without Ray, Ray not installed.
        WorkerLost: a worker process died.
        Exception: the first error a job raised; the other jobs are stopped first.
    """
    if executor not in EXECUTORS:
        raise InvalidInput(f"--executor: unknown {executor!r}; valid: {', '.join(EXECUTORS)}")
    if address is not None and executor != "ray":
        raise InvalidInput("--address: a Ray cluster address needs --executor ray")
    if not jobs:
        return _in_process(jobs, task, on_started)
    if executor == "ray":
        return _ray_tasks(jobs, task, workers, address, on_started)
    if workers == 1:
        return _in_process(jobs, task, on_started)
    return _process_pool(jobs, task, min(workers, len(jobs)), on_started)
