"""``handqp bench``: the pseudo-inverse vs QP benchmark, or the report of stored episodes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from handqp.cli import arguments
from handqp.cli.arguments import int_in, names
from handqp.errors import OutputError
from handqp.rrc.trajectory import EPISODE_LENGTH


def add_parser(sub: argparse._SubParsersAction[arguments.Parser], common: arguments.Parser) -> None:
    """Add the ``bench`` subcommand and its options to ``sub``."""
    from handqp.bench.arguments import MAX_EPISODES, MAX_SEED, MAX_STEPS
    from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS, VARIANTS
    from handqp.bench.executors import EXECUTORS
    from handqp.sim.engine import ENGINES

    parser = sub.add_parser("bench", help="pseudo-inverse vs QP benchmark", parents=[common])
    parser.add_argument(
        "--episodes",
        type=int_in(1, MAX_EPISODES),
        default=10,
        help=f"episodes per configuration, 1..{MAX_EPISODES}",
    )
    parser.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        help=f"seed of the first episode, 0..{MAX_SEED}",
    )
    parser.add_argument(
        "--steps",
        type=int_in(1, MAX_STEPS),
        default=EPISODE_LENGTH,
        help=f"steps per episode, 1..{MAX_STEPS}",
    )
    parser.add_argument(
        "--workers",
        type=int_in(1, 256),
        default=2,
        help="worker processes (or CPUs of a local Ray instance), 1..256",
    )
    parser.add_argument("--out", default="bench_out", help="output folder")
    parser.add_argument(
        "--configs",
        default=",".join(DEFAULT_CONFIGS),
        help=f"comma-separated names from: {', '.join(CONFIGS)}",
    )
    parser.add_argument(
        "--variant",
        default="nominal",
        help=f"comma-separated stress variants from: {', '.join(VARIANTS)}",
    )
    parser.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="run episodes in a process pool or as Ray tasks (pip install 'handqp[ray]')",
    )
    parser.add_argument(
        "--address",
        help="Ray cluster address (with --executor ray), e.g. auto; default: a local instance",
    )
    parser.add_argument(
        "--report",
        metavar="DIR",
        help="write the report of every episode stored in DIR, running nothing",
    )
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default=ENGINES[0],
        help="simulator: handqp's MuJoCo scene, or the official RRC simulator "
        "(pip install 'handqp[pybullet]')",
    )
    parser.add_argument("--no-resume", action="store_true", help="rerun finished episodes")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--perturb",
        action="store_true",
        help="also run every episode under the default sim-to-real Perturbation (seeded "
        "from the episode seed), reported as variant '<variant>+perturb'",
    )


def command(args: argparse.Namespace) -> int:
    """Run (or resume) the benchmark, or report stored episodes; returns the exit status."""
    from tqdm import tqdm

    from handqp.bench import aggregate, write_report
    from handqp.bench.runner import run_benchmark, stored_episodes

    def note(message: str) -> None:
        tqdm.write(f"handqp bench: {message}", file=sys.stderr)

    command = "handqp bench " + " ".join(sys.argv[2:] if args.argv is None else args.argv)
    if args.report is not None:
        from handqp.bench.folder_lock import FolderLock
        from handqp.files import check_writable_folder

        folder = Path(args.report)
        if not folder.is_dir():
            raise OutputError(f"--report: {args.report!r} is not a folder")
        episodes = stored_episodes(folder, on_message=note)
        check_writable_folder(folder, "--report", create=False)
        with FolderLock(folder, "--report"):
            table = aggregate(episodes)
            written = write_report(
                folder, episodes, table, command.strip(), plots=not args.no_plots, on_message=note
            )
        print(written["markdown"].read_text())
        print(
            f"{len(episodes)} stored episodes; written:",
            ", ".join(str(p) for p in written.values()),
        )
        return 0
    configs = names(args.configs, "--configs")
    variants = names(args.variant, "--variant")
    bar = None  # created once run_benchmark has checked every argument (on_start)

    def start(total: int) -> None:
        nonlocal bar
        bar = tqdm(total=total, unit="episode", desc="benchmark")

    def done(metrics: dict[str, object]) -> None:
        if bar is not None:
            bar.set_postfix_str(f"{metrics['config']}: {float(metrics['cumulative_reward']):.0f}")  # type: ignore[arg-type]
            bar.update()

    try:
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
            executor=args.executor,
            address=args.address,
            on_start=start,
            on_done=done,
            on_message=note,
            on_running=lambda n: note(f"running {n} episodes, {args.workers} at a time"),
            engine=args.engine,
        )
    except KeyboardInterrupt:
        kept = 0 if bar is None else bar.n
        raise KeyboardInterrupt(
            f"{kept} finished episodes are kept in {args.out!r}; rerun the same command to resume"
        ) from None
    finally:
        if bar is not None:
            bar.close()
    table = aggregate(episodes)
    written = write_report(
        Path(args.out), episodes, table, command.strip(), plots=not args.no_plots, on_message=note
    )
    print(written["markdown"].read_text())
    print("written:", ", ".join(str(p) for p in written.values()))
    return 0
