"""Steps per second of handqp's Gymnasium environment and of the official one.

Usage: python benchmarks/env_speed.py [--control-steps N] [--step-sizes 1 10] [--repeats R]
[--json PATH]

Both environments get the same random torque actions (uniform in +-0.396 N m, one
seeded stream per worker), with the same ``step_size``, in one run of this script:

- ``handqp``: ``handqp/MoveCubeOnTrajectory-v0`` with ``action_type="torque"`` in the
  official world (``world="nominal"``: MuJoCo, the official camera protocol), made
  with ``gymnasium.make`` (which wraps it in Gymnasium's ``PassiveEnvChecker`` and
  ``OrderEnforcing``; the official environment is built without wrappers);
- ``official``: ``trifinger_simulation``'s ``CubeTrajectoryEnv`` (PyBullet, ``gym``),
  ``ActionType.TORQUE`` with a random trajectory (extra ``handqp[pybullet]``).

"1 env" is one process stepping one environment; "2 envs" is two processes, each
stepping its own, started together (the rate is the sum of theirs). The rows
``handqp SyncVectorEnv`` and ``handqp AsyncVectorEnv`` step two handqp environments
through ``gymnasium.vector.SyncVectorEnv`` (one process) and ``AsyncVectorEnv`` (a
worker process each, driven from this one). Each worker first resets and runs a few
actions (not timed), then times ``N / step_size`` actions. Each rate is the best of
``R`` measurements, taken in turn with the other environment's (handqp, official,
handqp, ...), so that a load from other processes on a shared machine slows both
alike and the least disturbed run counts.

The wrappers' cost is measured apart, in one process and in processor time
(``time.thread_time``, which other processes' load does not count): the made
environment's ``step`` against its ``env.unwrapped.step``, with the physics taken out
(:func:`wrapper_cost`), beside the unwrapped step's own time per action [us].

The table is printed in Markdown; ``--json PATH`` also writes the rows, the
wrappers' cost, the command, the date, the machine and the package versions, which
``python benchmarks/publish.py render`` turns into the table of docs/guides/gym.md
(the published run is docs/results/env_speed.json).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time
import warnings
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np

TORQUE = 0.396
"""Bound of the random torques [N m] (inside both environments' torque limits)."""

WARM_UP_ACTIONS = 5

WRAPPER_CALLS = 100_000
"""Calls timed per variant (wrapped, unwrapped) in :func:`wrapper_cost`."""


def _handqp_env(step_size: int, unwrapped: bool = False):  # noqa: ANN202 (a gymnasium.Env)
    import gymnasium

    import handqp.envs

    env = gymnasium.make(handqp.envs.ENV_ID, action_type="torque", step_size=step_size)
    env.reset(seed=0)
    return env.unwrapped if unwrapped else env


def _official_env(step_size: int):  # noqa: ANN202 (a gym.Env)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from trifinger_simulation.gym_wrapper.envs import cube_trajectory_env as cte

    env = cte.CubeTrajectoryEnv(cte.RandomInitializer(), cte.ActionType.TORQUE, step_size=step_size)
    env.reset()
    return env


def _worker(args: tuple[str, int, int, int, object]) -> tuple[int, float]:
    """Build the environment, wait for the others, time the actions: (actions, seconds)."""
    kind, step_size, actions, seed, barrier = args
    env = _handqp_env(step_size) if kind == "handqp" else _official_env(step_size)
    rng = np.random.default_rng(seed)
    torques = rng.uniform(-TORQUE, TORQUE, (actions + WARM_UP_ACTIONS, 9))
    for tau in torques[:WARM_UP_ACTIONS]:
        env.step(tau)
    if barrier is not None:
        barrier.wait()  # type: ignore[attr-defined]
    start = time.perf_counter()
    for tau in torques[WARM_UP_ACTIONS:]:
        env.step(tau)
    return actions, time.perf_counter() - start


def processes_rate(kind: str, n_envs: int, step_size: int, actions: int) -> float:
    """Actions per second of ``n_envs`` processes, each stepping its own environment."""
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        barrier = manager.Barrier(n_envs) if n_envs > 1 else None
        with ctx.Pool(n_envs) as pool:
            results = pool.map(
                _worker, [(kind, step_size, actions, seed, barrier) for seed in range(n_envs)]
            )
    return sum(n / seconds for n, seconds in results)


def vector_rate(vector: str, step_size: int, actions: int) -> float:
    """Actions per second of two handqp environments in ``gymnasium.vector.<vector>``
    (``"SyncVectorEnv"`` or ``"AsyncVectorEnv"``; each of its steps is one action of
    each)."""
    import gymnasium

    import handqp.envs

    def factory():  # noqa: ANN202
        return gymnasium.make(handqp.envs.ENV_ID, action_type="torque", step_size=step_size)

    envs = getattr(gymnasium.vector, vector)([factory, factory])
    try:
        envs.reset(seed=[0, 1])
        rng = np.random.default_rng(0)
        torques = rng.uniform(-TORQUE, TORQUE, (actions + WARM_UP_ACTIONS, 2, 9))
        for tau in torques[:WARM_UP_ACTIONS]:
            envs.step(tau)
        start = time.perf_counter()
        for tau in torques[WARM_UP_ACTIONS:]:
            envs.step(tau)
        return 2 * actions / (time.perf_counter() - start)
    finally:
        envs.close()


def wrapper_cost(step_size: int, actions: int) -> dict[str, float]:
    """Processor time per action [us]: ``step_us``, handqp's environment's own step
    (``env.unwrapped.step``, ``actions`` random torques after a reset and a few
    untimed ones), and
    ``wrappers_us``, what ``gymnasium.make``'s wrappers add to it: the made environment's
    ``step`` less the unwrapped one's, with the unwrapped step replaced by one that
    returns its last result (so the difference is the wrappers' alone, without the
    physics' variation), over :data:`WRAPPER_CALLS` calls each."""
    wrapped = _handqp_env(step_size)
    env = wrapped.unwrapped
    rng = np.random.default_rng(0)
    torques = rng.uniform(-TORQUE, TORQUE, (actions + WARM_UP_ACTIONS, 9))
    for tau in torques[:WARM_UP_ACTIONS]:
        env.step(tau)
    start = time.thread_time()
    for tau in torques[WARM_UP_ACTIONS:]:
        last = env.step(tau)
    step_us = (time.thread_time() - start) / actions * 1e6
    env.step = lambda action: last  # an instance attribute: the wrappers call it
    try:
        calls: dict[str, float] = {}
        for name, step in (("wrapped", wrapped.step), ("unwrapped", env.step)):
            start = time.thread_time()
            for _ in range(WRAPPER_CALLS):
                step(tau)
            calls[name] = (time.thread_time() - start) / WRAPPER_CALLS * 1e6
    finally:
        del env.step
    return {"step_us": step_us, "wrappers_us": calls["wrapped"] - calls["unwrapped"]}


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def main(
    control_steps: int = 5000, step_sizes: tuple[int, ...] = (1, 10), repeats: int = 3
) -> dict:
    """Measure every row (see the module); the results, as ``--json`` writes them."""
    rows: list[dict] = []
    wrappers: list[dict] = []
    load = os.getloadavg()[0]
    for step_size in step_sizes:
        actions = max(1, control_steps // step_size)
        wrappers.append({"step_size": step_size, **wrapper_cost(step_size, actions)})
        measured: dict[tuple[str, int], list[float]] = {}
        for _ in range(repeats):
            for n_envs in (1, 2):
                for kind in ("handqp", "official"):
                    rate = processes_rate(kind, n_envs, step_size, actions)
                    measured.setdefault((kind, n_envs), []).append(rate)
            for vector in ("SyncVectorEnv", "AsyncVectorEnv"):
                rate = vector_rate(vector, step_size, actions)
                measured.setdefault((f"handqp {vector}", 2), []).append(rate)
        for kind, n_envs in (
            ("handqp", 1),
            ("official", 1),
            ("handqp", 2),
            ("official", 2),
            ("handqp SyncVectorEnv", 2),
            ("handqp AsyncVectorEnv", 2),
        ):
            rate = max(measured[kind, n_envs])
            rows.append(
                {
                    "env": kind,
                    "envs": n_envs,
                    "step_size": step_size,
                    "actions_per_s": rate,
                    "control_steps_per_s": rate * step_size,
                    "vs_official": rate / max(measured["official", n_envs]),
                    "measured_actions_per_s": measured[kind, n_envs],
                }
            )
    packages = ("handqp", "gymnasium", "mujoco", "trifinger-simulation", "pybullet", "gym")
    results = {
        "command": " ".join(
            ["python benchmarks/env_speed.py", f"--control-steps {control_steps}"]
            + ["--step-sizes", *map(str, step_sizes), f"--repeats {repeats}"]
        ),
        "control_steps": control_steps,
        "rows": rows,
        "wrappers": wrappers,
        "environment": {
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "python": platform.python_version(),
            "cores": os.cpu_count(),
            "cpu": _cpu_model(),
            # other processes' load when the run started (the machine may be shared)
            "load_average_1min": load,
            "packages": {p: _version(p) for p in packages},
        },
    }
    # the table as the docs show it (run as a script, this folder is on the path)
    from publish import env_speed_table

    print(env_speed_table(results))
    return results


def _cpu_model() -> str:
    """The processor's model name (Linux), else the platform's word for it."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--control-steps", type=int, default=5000, help="control steps timed per worker"
    )
    parser.add_argument("--step-sizes", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--repeats", type=int, default=3, help="measurements per rate")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args()
    results = main(args.control_steps, tuple(args.step_sizes), args.repeats)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
