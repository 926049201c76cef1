"""``handqp view``: an episode in the interactive MuJoCo viewer (needs a display)."""

from __future__ import annotations

import argparse

from handqp.cli import arguments
from handqp.cli.arguments import episode_options, load_controller, load_trajectory


def add_parser(sub: argparse._SubParsersAction[arguments.Parser], common: arguments.Parser) -> None:
    """Add the ``view`` subcommand and its options to ``sub``."""
    parser = sub.add_parser(
        "view", help="run an episode in the interactive MuJoCo viewer", parents=[common]
    )
    episode_options(parser, None)


def command(args: argparse.Namespace) -> int:
    """Run the episode in the viewer; returns the exit status."""
    from handqp.hands import trifingerpro
    from handqp.sim import Simulator
    from handqp.sim.render import view_episode

    trajectory = load_trajectory(args)
    hand = trifingerpro()
    controller = load_controller(args, hand)
    view_episode(Simulator(hand), controller, trajectory, steps=args.steps)  # type: ignore[arg-type]
    return 0
