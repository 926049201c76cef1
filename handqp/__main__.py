"""Command line: ``handqp run`` runs one seeded RRC 2021 episode in MuJoCo.

Examples::

    handqp run                       # 120 s, seed 0, pseudo-inverse, triangle grasp
    handqp run --controller qp --grasp chuck --steps 20000
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from handqp.control.controller import GRASPS, INNER_MAPS, INTERPOLATIONS, make_controller
from handqp.errors import HandQPError
from handqp.hands import trifingerpro
from handqp.rrc.trajectory import EPISODE_LENGTH, Trajectory, sample_trajectory


def _run(args: argparse.Namespace) -> int:
    from handqp.sim import Simulator, run_episode

    hand = trifingerpro()
    if args.trajectory:
        trajectory = Trajectory.load_json(args.trajectory)
    else:
        trajectory = sample_trajectory(np.random.default_rng(args.seed))
    controller = make_controller(
        hand,
        inner=args.controller,
        grasp=args.grasp,
        interpolation=args.interpolation,
        yaw_aware=args.yaw_aware,
        **({"solver": args.solver} if args.controller == "qp" else {}),
    )
    sim = Simulator(hand)
    print(
        f"handqp run: {args.controller} / {args.grasp} grasp / {args.interpolation} "
        f"interpolation, seed {args.seed}, {args.steps} steps ({args.steps / 1000:.0f} s)"
    )
    result = run_episode(sim, controller, trajectory, steps=args.steps)
    s, info = result.summary, result.info
    print(f"cumulative reward  {s.cumulative_reward:10.1f}")
    print(f"drops / regrasps   {info['drops']} / {info['regrasps']}")
    print(f"clipped steps      {100 * float(info['clipped_fraction']):.1f} %")  # type: ignore[arg-type]
    print(f"real-time factor   {s.real_time_factor:.2f}")
    if args.log:
        result.log.save(args.log)
        print(f"log written to {args.log}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from handqp.bench import aggregate, run_benchmark, write_report

    configs = args.configs.split(",")
    variants = args.variant.split(",")
    total = args.episodes * len(configs) * len(variants) * (2 if args.perturb else 1)
    command = "handqp bench " + " ".join(sys.argv[2:] if args.argv is None else args.argv)
    with tqdm(total=total, unit="episode", desc="benchmark") as bar:

        def done(metrics: dict[str, object]) -> None:
            bar.set_postfix_str(f"{metrics['config']}: {float(metrics['cumulative_reward']):.0f}")  # type: ignore[arg-type]
            bar.update()

        episodes = run_benchmark(
            Path(args.out),
            configs=configs,
            variants=variants,
            episodes=args.episodes,
            seed=args.seed,
            steps=args.steps,
            workers=args.workers,
            resume=not args.no_resume,
            perturb=args.perturb,
            on_done=done,
        )
    table = aggregate(episodes)
    written = write_report(
        Path(args.out), episodes, table, command.strip(), plots=not args.no_plots
    )
    print(written["markdown"].read_text())
    print("written:", ", ".join(str(p) for p in written.values()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``handqp`` console script."""
    parser = argparse.ArgumentParser(prog="handqp", description="QP control of robot hands")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one simulated RRC 2021 episode")
    run.add_argument("--seed", type=int, default=0, help="trajectory seed (default 0)")
    run.add_argument("--steps", type=int, default=EPISODE_LENGTH, help="control steps")
    run.add_argument("--controller", choices=INNER_MAPS, default="pinv")
    run.add_argument("--grasp", choices=GRASPS, default="triangle")
    run.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear")
    run.add_argument("--yaw-aware", action="store_true", help="grasp faces from the cube yaw")
    run.add_argument("--solver", default="daqp", help="QP backend (with --controller qp)")
    run.add_argument("--trajectory", help="RRC trajectory JSON instead of a sampled one")
    run.add_argument("--log", help="save the episode log (.npz) here")
    from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS

    bench = sub.add_parser("bench", help="pseudo-inverse vs QP benchmark")
    bench.add_argument("--episodes", type=int, default=10, help="episodes per configuration")
    bench.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    bench.add_argument("--steps", type=int, default=EPISODE_LENGTH, help="steps per episode")
    bench.add_argument("--workers", type=int, default=2, help="worker processes")
    bench.add_argument("--out", default="bench_out", help="output folder")
    bench.add_argument(
        "--configs",
        default=",".join(DEFAULT_CONFIGS),
        help=f"comma-separated names from: {', '.join(CONFIGS)}",
    )
    bench.add_argument(
        "--variant",
        default="nominal",
        help="comma-separated stress variants: nominal, torque-0.6, mass-2x, mu-0.5, perimeter",
    )
    bench.add_argument("--no-resume", action="store_true", help="rerun finished episodes")
    bench.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    bench.add_argument(
        "--perturb",
        action="store_true",
        help="also run every episode under the default sim-to-real Perturbation (seeded "
        "from the episode seed), reported as variant '<variant>+perturb'",
    )
    args = parser.parse_args(argv)
    args.argv = None if argv is None else list(argv)[1:]
    try:
        if args.command == "bench":
            return _bench(args)
        return _run(args)
    except HandQPError as err:
        print(f"handqp: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
