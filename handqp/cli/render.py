"""``handqp render``: an episode (run, or read from a log) rendered offscreen to .mp4 or .gif."""

from __future__ import annotations

import argparse
from pathlib import Path

from handqp.cli import arguments
from handqp.cli.arguments import (
    controller_name,
    episode_options,
    float_in,
    for_option,
    int_in,
    load_controller,
    load_trajectory,
    output_file,
)
from handqp.errors import InvalidInput


def add_parser(sub: argparse._SubParsersAction[arguments.Parser], common: arguments.Parser) -> None:
    """Add the ``render`` subcommand and its options to ``sub``."""
    from handqp.sim.render import MAX_FRAME_SIZE

    parser = sub.add_parser(
        "render", help="render an episode offscreen to .mp4 or .gif", parents=[common]
    )
    episode_options(parser, 5000)
    parser.add_argument("--out", default="episode.mp4", help="output .mp4 or .gif")
    parser.add_argument("--from-log", help="render this episode log (.npz) instead of running")
    parser.add_argument(
        "--fps", type=float_in(0, 240, open_low=True), default=30.0, help="frames per second"
    )
    parser.add_argument(
        "--speed",
        type=float_in(0, 1000, open_low=True),
        default=1.0,
        help="playback speed (1: real time), (0, 1000]",
    )
    size = int_in(16, MAX_FRAME_SIZE)
    parser.add_argument(
        "--width", type=size, default=480, help=f"frame width [pixels], 16..{MAX_FRAME_SIZE}"
    )
    parser.add_argument(
        "--height", type=size, default=352, help=f"frame height [pixels], 16..{MAX_FRAME_SIZE}"
    )
    parser.add_argument(
        "--azimuth", type=float_in(-360, 360), default=90.0, help="camera azimuth [deg]"
    )
    parser.add_argument(
        "--elevation", type=float_in(-90, 90), default=-42.0, help="camera elevation [deg]"
    )
    parser.add_argument(
        "--distance",
        type=float_in(0, 10, open_low=True),
        default=0.75,
        help="camera distance [m], (0, 10]",
    )


def command(args: argparse.Namespace) -> int:
    """Render the episode to the video file; returns the exit status."""
    if Path(args.out).suffix.lower() == ".mp4" and (args.width % 2 or args.height % 2):
        raise InvalidInput(
            f"--width and --height must be even for .mp4 (H.264), got {args.width} x "
            f"{args.height}; use even sizes or a .gif"
        )
    out = output_file(args.out, "--out", (".mp4", ".gif"))
    from handqp.hands import trifingerpro
    from handqp.sim import EpisodeLog, Simulator, run_episode
    from handqp.sim.render import CameraView, render_log, select_gl_backend

    log = (
        for_option("--from-log", lambda: EpisodeLog.load(args.from_log)) if args.from_log else None
    )
    trajectory = None if log is not None else load_trajectory(args)
    backend = select_gl_backend()
    hand = trifingerpro()
    sim = Simulator(hand)
    if log is not None:
        if log.q.shape[1] != hand.nv or len(log) == 0:
            raise InvalidInput(
                f"--from-log: {args.from_log!r} holds {len(log)} steps of "
                f"{log.q.shape[1]} joints; expected at least one step of the "
                f"TriFingerPro's {hand.nv}"
            )
        print(f"handqp render: {args.from_log} ({len(log)} steps)")
    else:
        controller = load_controller(args, hand)
        print(f"handqp render: {controller_name(args)}, seed {args.seed}, {args.steps} steps")
        result = run_episode(sim, controller, trajectory, steps=args.steps)  # type: ignore[arg-type]
        log = result.log
        print(f"cumulative reward  {result.summary.cumulative_reward:10.1f}")
    camera = CameraView(azimuth=args.azimuth, elevation=args.elevation, distance=args.distance)
    frames = render_log(
        sim,
        log,
        out,
        fps=args.fps,
        speed=args.speed,
        width=args.width,
        height=args.height,
        camera=camera,
    )
    print(f"{frames} frames ({args.width} x {args.height}, MUJOCO_GL={backend}) -> {out}")
    return 0
