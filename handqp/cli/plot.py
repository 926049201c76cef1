"""``handqp plot``: cost, tip forces, torques and cube path of an episode log, as a figure."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from handqp.cli import arguments
from handqp.cli.arguments import for_option, output_file
from handqp.errors import InvalidInput

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
"""File types ``handqp plot --out`` writes."""


def force_bounds(text: str) -> tuple[float, float] | None:
    """The ``--force-bounds`` f_min,f_max [N], or None for ''."""
    if not text.strip():
        return None
    parts = text.split(",")
    try:
        bounds = tuple(float(v) for v in parts)
    except ValueError:
        bounds = ()
    if (
        len(bounds) != 2
        or not all(math.isfinite(b) for b in bounds)
        or not 0 <= bounds[0] < bounds[1]
    ):
        raise InvalidInput(
            f"--force-bounds takes f_min,f_max [N], two finite numbers with "
            f"0 <= f_min < f_max (e.g. 0.3,5.0), or '' for none; got {text!r}"
        )
    return bounds  # type: ignore[return-value]


def add_parser(sub: argparse._SubParsersAction[arguments.Parser], common: arguments.Parser) -> None:
    """Add the ``plot`` subcommand and its options to ``sub``."""
    parser = sub.add_parser(
        "plot", help="plot an episode log written by 'handqp run --log'", parents=[common]
    )
    parser.add_argument("log", help="episode log (.npz)")
    parser.add_argument(
        "--out", help=f"figure path, {'/'.join(PLOT_SUFFIXES)} (default: the log's with .png)"
    )
    parser.add_argument(
        "--force-bounds",
        default="0.3,5.0",
        help="f_min,f_max normal-force bounds to draw [N] (default: the QP's); '' for none",
    )


def command(args: argparse.Namespace) -> int:
    """Write the figure of the log; returns the exit status."""
    from handqp.plots import write_episode_plot
    from handqp.rrc.world import TORQUE_CLIP
    from handqp.sim.episode import EpisodeLog

    bounds = force_bounds(args.force_bounds)
    log_file = Path(args.log)
    out = output_file(args.out, "--out", PLOT_SUFFIXES) if args.out else None
    if out is None:
        output_file(str(log_file.with_suffix(".png")), "--out", PLOT_SUFFIXES)
    log = for_option("log", lambda: EpisodeLog.load(log_file))
    if len(log) == 0:
        raise InvalidInput(f"log: {args.log!r} holds no step; nothing to plot")
    written = write_episode_plot(log_file, out, tau_max=TORQUE_CLIP, force_bounds=bounds, log=log)
    print(f"plot written to {written}")
    return 0
