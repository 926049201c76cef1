"""Soak: N full episodes of the QP controller in a row, memory per episode.

Runs ``--episodes`` episodes (default 20) of the QP controller (triangle grasp,
linear interpolation) in one process, each with its own trajectory seed, and reports
the resident set size (VmRSS from /proc/self/status, else the peak from
``resource.getrusage``) after each. Fails (exit 1) if an episode raises, a torque is
not finite, or RSS grows by 10 MB or more after the first episode.

    python benchmarks/soak.py                          # 20 x 120 000 steps
    python benchmarks/soak.py --episodes 20 --steps 3000
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time

import numpy as np

from handqp.control.controller import make_controller
from handqp.hands import trifingerpro
from handqp.rrc.trajectory import EPISODE_LENGTH, sample_trajectory
from handqp.sim import Simulator, run_episode

GROWTH_LIMIT_MB = 10.0


def rss_mb() -> float:
    """Current resident set size [MB] (peak RSS where /proc is unavailable)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def soak(episodes: int, steps: int, seed: int = 0, out=sys.stdout) -> list[dict[str, float]]:
    """Run the episodes; return per-episode rows (reward, fallbacks, RSS, wall time)."""
    hand = trifingerpro()
    controller = make_controller(hand, inner="qp")
    print(f"solver: {controller.inner.backend.name}", file=out)
    sim = Simulator(hand)
    rows = []
    for k in range(episodes):
        start = time.perf_counter()
        trajectory = sample_trajectory(np.random.default_rng(seed + k))
        result = run_episode(sim, controller, trajectory, steps=steps)
        if not np.isfinite(result.log.tau).all():
            raise RuntimeError(f"episode {k}: non-finite torque in the log")
        row = {
            "episode": k,
            "reward": result.summary.cumulative_reward,
            "fallbacks": float(result.info["fallbacks"]),  # type: ignore[arg-type]
            "wall_s": time.perf_counter() - start,
        }
        # The episode's own log (~60 MB at full length) is data, not a leak: free it
        # before measuring, so the RSS column shows what the loop itself keeps.
        del result
        gc.collect()
        row["rss_mb"] = rss_mb()
        rows.append(row)
        print(
            f"episode {k:3d}  reward {row['reward']:10.1f}  fallbacks {row['fallbacks']:4.0f}  "
            f"RSS {row['rss_mb']:8.1f} MB  wall {row['wall_s']:6.1f} s",
            file=out,
            flush=True,
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=EPISODE_LENGTH, help="steps per episode")
    parser.add_argument("--seed", type=int, default=0, help="trajectory seed of episode 0")
    args = parser.parse_args(argv)
    print(f"soak: {args.episodes} episodes x {args.steps} steps, QP controller (default solver)")
    rows = soak(args.episodes, args.steps, args.seed)
    growth = rows[-1]["rss_mb"] - rows[0]["rss_mb"]
    peak = max(r["rss_mb"] for r in rows) - rows[0]["rss_mb"]
    print(
        f"RSS growth after episode 0: {growth:+.1f} MB (max {peak:+.1f} MB), "
        f"limit {GROWTH_LIMIT_MB} MB"
    )
    if peak >= GROWTH_LIMIT_MB:
        print("FAIL: memory grows", file=sys.stderr)
        return 1
    print("OK: no exception, finite torques, RSS stable")
    return 0


if __name__ == "__main__":
    sys.exit(main())
