"""Command line: ``handqp run`` runs one seeded RRC 2021 episode in MuJoCo.

Examples::

    handqp run                       # 120 s, seed 0, pseudo-inverse, triangle grasp
    handqp run --controller qp --grasp chuck --steps 20000
    handqp render --controller qp --steps 5000 --out episode.mp4   # offscreen video
    handqp view --controller qp      # interactive MuJoCo viewer (needs a display)
    handqp plot out.npz              # cost, tip forces, torques, cube path (PNG)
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

    hand, trajectory, controller = _episode_setup(args)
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


def _episode_setup(args: argparse.Namespace) -> tuple:
    """Hand, trajectory and controller from the shared episode options."""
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
        yaw_aware=getattr(args, "yaw_aware", False),
        **({"solver": args.solver} if args.controller == "qp" else {}),
    )
    return hand, trajectory, controller


def _render(args: argparse.Namespace) -> int:
    from handqp.sim import EpisodeLog, Simulator, run_episode
    from handqp.sim.render import CameraView, render_log, select_gl_backend

    backend = select_gl_backend()
    hand, trajectory, controller = _episode_setup(args)
    sim = Simulator(hand)
    if args.from_log:
        log = EpisodeLog.load(args.from_log)
        print(f"handqp render: {args.from_log} ({len(log)} steps)")
    else:
        print(
            f"handqp render: {args.controller} / {args.grasp} grasp, seed {args.seed}, "
            f"{args.steps} steps"
        )
        result = run_episode(sim, controller, trajectory, steps=args.steps)
        log = result.log
        print(f"cumulative reward  {result.summary.cumulative_reward:10.1f}")
    camera = CameraView(azimuth=args.azimuth, elevation=args.elevation, distance=args.distance)
    frames = render_log(
        sim,
        log,
        args.out,
        fps=args.fps,
        speed=args.speed,
        width=args.width,
        height=args.height,
        camera=camera,
    )
    print(f"{frames} frames ({args.width} x {args.height}, MUJOCO_GL={backend}) -> {args.out}")
    return 0


def _view(args: argparse.Namespace) -> int:
    from handqp.sim import Simulator
    from handqp.sim.render import view_episode

    hand, trajectory, controller = _episode_setup(args)
    view_episode(Simulator(hand), controller, trajectory, steps=args.steps)
    return 0


def _plot(args: argparse.Namespace) -> int:
    from handqp.hands import TRIFINGERPRO_TORQUE_LIMIT
    from handqp.plots import write_episode_plot

    bounds = tuple(float(v) for v in args.force_bounds.split(",")) if args.force_bounds else None
    if bounds is not None and len(bounds) != 2:
        raise HandQPError(f"--force-bounds takes f_min,f_max, got {args.force_bounds!r}")
    out = write_episode_plot(
        args.log, args.out, tau_max=TRIFINGERPRO_TORQUE_LIMIT, force_bounds=bounds
    )
    print(f"plot written to {out}")
    return 0


def _episode_options(
    parser: argparse.ArgumentParser, steps: int | None, controller: str = "qp"
) -> None:
    parser.add_argument("--seed", type=int, default=0, help="trajectory seed (default 0)")
    parser.add_argument("--steps", type=int, default=steps, help="control steps")
    parser.add_argument("--controller", choices=INNER_MAPS, default=controller)
    parser.add_argument("--grasp", choices=GRASPS, default="triangle")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear")
    parser.add_argument(
        "--solver", default="goldfarb-idnani", help="QP backend (with --controller qp)"
    )
    parser.add_argument("--trajectory", help="RRC trajectory JSON instead of a sampled one")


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
            engine=args.engine,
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
    _episode_options(run, EPISODE_LENGTH, controller="pinv")
    run.add_argument("--yaw-aware", action="store_true", help="grasp faces from the cube yaw")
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
        help="comma-separated stress variants: nominal, torque-0.6, mass-2x, mu-0.5, "
        "perimeter, exact-pose",
    )
    bench.add_argument(
        "--engine",
        choices=("mujoco", "pybullet"),
        default="mujoco",
        help="simulator: handqp's MuJoCo scene, or the official RRC simulator "
        "(pip install 'handqp[pybullet]')",
    )
    bench.add_argument("--no-resume", action="store_true", help="rerun finished episodes")
    bench.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    bench.add_argument(
        "--perturb",
        action="store_true",
        help="also run every episode under the default sim-to-real Perturbation (seeded "
        "from the episode seed), reported as variant '<variant>+perturb'",
    )
    render = sub.add_parser("render", help="render an episode offscreen to .mp4 or .gif")
    _episode_options(render, 5000)
    render.add_argument("--out", default="episode.mp4", help="output .mp4 or .gif")
    render.add_argument("--from-log", help="render this episode log (.npz) instead of running")
    render.add_argument("--fps", type=float, default=30.0, help="video frames per second")
    render.add_argument("--speed", type=float, default=1.0, help="playback speed (1: real time)")
    render.add_argument("--width", type=int, default=480, help="frame width [pixels]")
    render.add_argument("--height", type=int, default=352, help="frame height [pixels]")
    render.add_argument("--azimuth", type=float, default=90.0, help="camera azimuth [deg]")
    render.add_argument("--elevation", type=float, default=-42.0, help="camera elevation [deg]")
    render.add_argument("--distance", type=float, default=0.75, help="camera distance [m]")
    view = sub.add_parser("view", help="run an episode in the interactive MuJoCo viewer")
    _episode_options(view, None)
    plot = sub.add_parser("plot", help="plot an episode log written by 'handqp run --log'")
    plot.add_argument("log", help="episode log (.npz)")
    plot.add_argument("--out", help="PNG path (default: the log's path with .png)")
    plot.add_argument(
        "--force-bounds",
        default="0.3,5.0",
        help="f_min,f_max normal-force bounds to draw [N] (default: the QP's); '' for none",
    )
    args = parser.parse_args(argv)
    args.argv = None if argv is None else list(argv)[1:]
    commands = {"bench": _bench, "render": _render, "view": _view, "plot": _plot}
    try:
        return commands.get(args.command, _run)(args)
    except HandQPError as err:
        print(f"handqp: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
