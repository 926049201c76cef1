"""``handqp run``: one seeded RRC 2021 episode in MuJoCo, with its summary."""

from __future__ import annotations

import argparse
from pathlib import Path

from handqp.cli import arguments
from handqp.cli.arguments import (
    controller_name,
    episode_options,
    load_controller,
    load_trajectory,
    output_file,
)
from handqp.errors import OutputError
from handqp.rrc.trajectory import EPISODE_LENGTH


def add_parser(sub: argparse._SubParsersAction[arguments.Parser], common: arguments.Parser) -> None:
    """Add the ``run`` subcommand and its options to ``sub``."""
    parser = sub.add_parser("run", help="run one simulated RRC 2021 episode", parents=[common])
    episode_options(parser, EPISODE_LENGTH)
    parser.add_argument("--yaw-aware", action="store_true", help="grasp faces from the cube yaw")
    parser.add_argument("--log", help="save the episode log here (.npz appended if missing)")


def command(args: argparse.Namespace) -> int:
    """Run the episode, print its summary and save its log; returns the exit status."""
    from handqp.hands import trifingerpro
    from handqp.sim import Simulator, run_episode
    from handqp.sim.episode import log_path

    log = None
    if args.log is not None:
        if Path(args.log).is_dir() or Path(args.log).name in ("", ".", ".."):
            raise OutputError(f"--log: {args.log!r} is a folder; give a file name such as run.npz")
        log = output_file(str(log_path(args.log)), "--log", (".npz",))
    trajectory = load_trajectory(args)
    hand = trifingerpro()
    controller = load_controller(args, hand)
    sim = Simulator(hand)
    print(
        f"handqp run: {controller_name(args)}, seed {args.seed}, {args.steps} steps"
        f" ({args.steps / 1000:.0f} s)"
    )
    result = run_episode(sim, controller, trajectory, steps=args.steps)  # type: ignore[arg-type]
    s, info = result.summary, result.info
    print(f"cumulative reward  {s.cumulative_reward:10.1f}")
    print(f"drops / regrasps   {info['drops']} / {info['regrasps']}")
    print(f"clipped steps      {100 * float(info['clipped_fraction']):.1f} %")  # type: ignore[arg-type]
    print(f"real-time factor   {s.real_time_factor:.2f}")
    if log is not None:
        written = result.log.save(log)
        print(f"log written to {written}")
    return 0
