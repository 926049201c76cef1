"""Train a policy on the residual action space with stable-baselines3 (PPO).

The whole-hand controller (``wholehand-triangle``) grasps and carries the cube; every
``step_size`` control steps the policy adds a bounded offset to its cube-acceleration
reference and squeeze (``action_type="residual"``). An episode is the first
``max_steps`` control steps of an RRC episode; the training episodes' seeds follow
from ``seed``, the evaluation seeds are others. Needs the extra ``handqp[train]``
(docs/guides/gym.md).

``main()`` trains for ``timesteps`` actions on ``envs`` processes, evaluates the
trained policy (deterministic) and the zero action (the controller alone) on
``eval_seeds``, draws the learning curve to ``plot``, writes the numbers to ``json``
and returns them. The defaults are the run shown in the docs:

    python docs/examples/train_residual.py
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import gymnasium
import numpy as np

import handqp.envs  # registers handqp/MoveCubeOnTrajectory-v0

PACKAGES = ("handqp", "gymnasium", "mujoco", "stable_baselines3", "torch", "numpy")
"""Packages whose versions the results record."""


def make_env(step_size: int, max_steps: int) -> gymnasium.Env:
    """The residual environment with its observation flattened to one vector (what an
    MLP policy reads)."""
    env = gymnasium.make(
        handqp.envs.ENV_ID, action_type="residual", step_size=step_size, max_steps=max_steps
    )
    return gymnasium.wrappers.FlattenObservation(env)


def episode_return(
    env: gymnasium.Env, seed: int, policy: Callable[[np.ndarray], np.ndarray] | None = None
) -> float:
    """The summed reward of episode ``seed``: the policy's actions, or zero ones."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action = np.zeros(env.action_space.shape) if policy is None else policy(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def main(
    timesteps: int = 2400,
    step_size: int = 50,
    max_steps: int = 4000,
    envs: int = 2,
    eval_seeds: tuple[int, ...] = (1000, 1001, 1002),
    plot: str | None = "docs/assets/train_residual.png",
    json_path: str | None = "docs/results/train_residual.json",
    seed: int = 0,
) -> dict[str, object]:
    """Train, evaluate, plot and record (see the module); ``timesteps`` counts actions,
    ``step_size`` and ``max_steps`` are in control steps (1 ms each). The record's
    ``train_time_s`` is PPO's training, ``total_time_s`` the whole call, wall-clock
    [s], and ``cpu_time_s`` the processor time of this process and its environment
    processes [s]."""
    run_start = time.perf_counter()
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import (
        DummyVecEnv,
        SubprocVecEnv,
        VecMonitor,
        VecNormalize,
    )

    class Curve(BaseCallback):
        """Collects the return of every finished training episode (VecMonitor's)."""

        def __init__(self) -> None:
            super().__init__()
            self.returns: list[float] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.returns.append(float(info["episode"]["r"]))
            return True

    def factory() -> gymnasium.Env:
        return make_env(step_size, max_steps)

    vec_cls = SubprocVecEnv if envs > 1 else DummyVecEnv
    vec = VecNormalize(VecMonitor(vec_cls([factory] * envs)), norm_obs=True, norm_reward=True)
    vec.seed(seed)
    actions_per_episode = -(-max_steps // step_size)
    n_steps = 2 * actions_per_episode  # two episodes per environment per update
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=n_steps,
        batch_size=actions_per_episode,
        learning_rate=3e-4,
        policy_kwargs={"log_std_init": -1.0},  # explore with offsets of about 0.4
        seed=seed,
        device="cpu",
        verbose=0,
    )
    callback = Curve()
    start = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=callback)
    train_time = time.perf_counter() - start
    vec.training = False

    def policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
        return action  # type: ignore[no-any-return]

    env = make_env(step_size, max_steps)
    trained = [episode_return(env, s, policy) for s in eval_seeds]
    baseline = [episode_return(env, s) for s in eval_seeds]
    env.close()
    vec.close()
    result: dict[str, object] = {
        # the command line that runs these settings
        "command": (
            f"python docs/examples/train_residual.py --timesteps {timesteps} "
            f"--step-size {step_size} --max-steps {max_steps} --envs {envs}"
        ),
        "timesteps": timesteps,
        "step_size": step_size,
        "max_steps": max_steps,
        "envs": envs,
        "seed": seed,
        "control_steps": model.num_timesteps * step_size,
        "train_time_s": train_time,
        "total_time_s": time.perf_counter() - run_start,
        "cpu_time_s": cpu_time(),
        "curve": callback.returns,
        "eval_seeds": list(eval_seeds),
        "trained_returns": trained,
        "zero_action_returns": baseline,
        "environment": environment(),
    }
    print(
        f"{model.num_timesteps} actions ({model.num_timesteps * step_size} control steps, "
        f"{len(callback.returns)} episodes) in {train_time:.0f} s; evaluation on seeds "
        f"{list(eval_seeds)}: policy {np.mean(trained):.1f}, zero action "
        f"{np.mean(baseline):.1f}; {result['total_time_s']:.0f} s in all"
    )
    if plot:
        save_plot(result, plot)
    if json_path:
        Path(json_path).write_text(json.dumps(result, indent=1) + "\n")
    return result


def cpu_time() -> float:
    """Processor time (user and system) of this process and of its finished children
    (the environment processes, once closed) [s]."""
    import resource

    usage = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    return sum(u.ru_utime + u.ru_stime for u in usage)


def environment() -> dict[str, object]:
    """Date, Python, cores, the machine's load and package versions of this run."""

    def version(name: str) -> str | None:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    return {
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "cores": os.cpu_count(),
        # other processes' load when the run ended (the machine may be shared)
        "load_average_1min": os.getloadavg()[0],
        "packages": {name: version(name) for name in PACKAGES},
    }


def save_plot(result: dict[str, object], path: str) -> None:
    """The training episodes' returns, their running mean, and the mean evaluation
    returns of the trained policy and of the zero action."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = np.asarray(result["curve"], dtype=float)
    actions = int(result["control_steps"]) // int(result["step_size"])  # type: ignore[call-overload]
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    episodes = np.arange(1, len(curve) + 1)
    ax.plot(episodes, curve, ".", alpha=0.5, label="training episode")
    if len(curve) >= 5:
        window = max(5, len(curve) // 10)
        smooth = np.convolve(curve, np.ones(window) / window, mode="valid")
        ax.plot(episodes[window - 1 :], smooth, "-", label=f"mean of {window}")
    seeds = result["eval_seeds"]
    for key, color, style, label in (
        ("zero_action_returns", "k", "--", "zero action"),
        ("trained_returns", "tab:red", ":", "trained policy (deterministic)"),
    ):
        ax.axhline(
            float(np.mean(result[key])),  # type: ignore[arg-type]
            color=color,
            ls=style,
            lw=1.5,
            label=f"{label}, mean on seeds {seeds}",
        )
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"return over {result['max_steps']} control steps")
    ax.set_title(
        f"PPO on the residual action space: {actions} actions of "
        f"{result['step_size']} ms, {result['envs']} envs"
    )
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=2400, help="actions to train on")
    parser.add_argument("--step-size", type=int, default=50, help="control steps per action")
    parser.add_argument("--max-steps", type=int, default=4000, help="control steps per episode")
    parser.add_argument("--envs", type=int, default=2, help="environment processes")
    parser.add_argument("--plot", default="docs/assets/train_residual.png")
    parser.add_argument("--json", default="docs/results/train_residual.json")
    args = parser.parse_args()
    main(
        args.timesteps,
        args.step_size,
        args.max_steps,
        args.envs,
        plot=args.plot,
        json_path=args.json,
    )
