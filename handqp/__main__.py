"""Command line: ``handqp run`` runs one seeded RRC 2021 episode in MuJoCo.

Examples::

    handqp run                       # 120 s, seed 0, pseudo-inverse, triangle grasp
    handqp run --controller qp --grasp chuck --steps 20000
    handqp render --controller qp --steps 5000 --out episode.mp4   # offscreen video
    handqp view --controller qp      # interactive MuJoCo viewer (needs a display)
    handqp plot out.npz              # cost, tip forces, torques, cube path (PNG)
    handqp bench --episodes 10 --out bench_out          # the benchmark (resumable)
    handqp bench --executor ray --address auto          # the same, as Ray tasks
    handqp bench --report bench_out                     # the report of stored episodes

Every option is checked before anything is simulated; a bad one ends the command with
a one-line message naming it and what is valid, and exit status 2 (``--debug`` shows
the traceback). Ctrl-C ends a command with exit status 130.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TypeVar

from handqp.control.controller import GRASPS, INNER_MAPS, INTERPOLATIONS, make_controller
from handqp.errors import HandQPError, InvalidInput, OutputError
from handqp.rrc.trajectory import EPISODE_LENGTH

if TYPE_CHECKING:
    from handqp.rrc.trajectory import Trajectory

T = TypeVar("T")

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
"""File types ``handqp plot --out`` writes."""

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class _UsageError(Exception):
    """A command-line option that argparse refused (printed as one line)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, without the usage block."""

    def error(self, message: str) -> NoReturn:
        raise _UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def _int_in(low: int, high: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer in {low}..{high}, got {text!r}"
            ) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {value}")
        return value

    return parse


def _float_in(low: float, high: float, open_low: bool = False) -> Callable[[str], float]:
    bracket = "(" if open_low else "["

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number in {bracket}{low:g}, {high:g}], got {text!r}"
            ) from None
        inside = (low < value if open_low else low <= value) and value <= high
        if not (math.isfinite(value) and inside):
            raise argparse.ArgumentTypeError(
                f"must be a finite number in {bracket}{low:g}, {high:g}], got {text}"
            )
        return value

    return parse


def _output_file(text: str, what: str, suffixes: Sequence[str]) -> Path:
    """An output file path whose folder exists (created) and is writable."""
    from handqp.files import check_writable_folder

    path = Path(text)
    if text.endswith(("/", "\\")) or path.is_dir() or path.name in ("", ".", ".."):
        raise OutputError(
            f"{what}: {text!r} is a folder; give a file name such as run{suffixes[0]}"
        )
    if path.suffix.lower() not in suffixes:
        raise OutputError(f"{what}: {text!r} must end in {' or '.join(suffixes)}")
    check_writable_folder(path.parent, what)
    return path


def _names(text: str, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if any(not n for n in names):
        raise InvalidInput(f"{what}: empty name in {text!r}; give comma-separated names")
    return names


def _for_option(option: str, load: Callable[[], T]) -> T:
    """``load()``, with a HandQPError's message prefixed by the option it concerns."""
    try:
        return load()
    except HandQPError as err:
        raise InvalidInput(f"{option}: {err}") from err


def _trajectory(args: argparse.Namespace) -> Trajectory:
    import numpy as np

    from handqp.rrc.trajectory import Trajectory, sample_trajectory

    if args.trajectory:
        return _for_option("--trajectory", lambda: Trajectory.load_json(args.trajectory))
    return sample_trajectory(np.random.default_rng(args.seed))


def _controller(args: argparse.Namespace, hand: object) -> object:
    return _for_option(
        "--solver" if args.controller == "qp" else "--controller",
        lambda: make_controller(
            hand,  # type: ignore[arg-type]
            inner=args.controller,
            grasp=args.grasp,
            interpolation=args.interpolation,
            yaw_aware=getattr(args, "yaw_aware", False),
            **({"solver": args.solver} if args.controller == "qp" else {}),
        ),
    )


def _run(args: argparse.Namespace) -> int:
    from handqp.hands import trifingerpro
    from handqp.sim import Simulator, run_episode
    from handqp.sim.episode import log_path

    log = None
    if args.log is not None:
        if Path(args.log).is_dir() or Path(args.log).name in ("", ".", ".."):
            raise OutputError(f"--log: {args.log!r} is a folder; give a file name such as run.npz")
        log = _output_file(str(log_path(args.log)), "--log", (".npz",))
    trajectory = _trajectory(args)
    hand = trifingerpro()
    controller = _controller(args, hand)
    sim = Simulator(hand)
    print(
        f"handqp run: {args.controller} / {args.grasp} grasp / {args.interpolation} "
        f"interpolation, seed {args.seed}, {args.steps} steps ({args.steps / 1000:.0f} s)"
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


def _render(args: argparse.Namespace) -> int:
    if Path(args.out).suffix.lower() == ".mp4" and (args.width % 2 or args.height % 2):
        raise InvalidInput(
            f"--width and --height must be even for .mp4 (H.264), got {args.width} x "
            f"{args.height}; use even sizes or a .gif"
        )
    out = _output_file(args.out, "--out", (".mp4", ".gif"))
    from handqp.hands import trifingerpro
    from handqp.sim import EpisodeLog, Simulator, run_episode
    from handqp.sim.render import CameraView, render_log, select_gl_backend

    log = (
        _for_option("--from-log", lambda: EpisodeLog.load(args.from_log)) if args.from_log else None
    )
    trajectory = None if log is not None else _trajectory(args)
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
        controller = _controller(args, hand)
        print(
            f"handqp render: {args.controller} / {args.grasp} grasp, seed {args.seed}, "
            f"{args.steps} steps"
        )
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


def _view(args: argparse.Namespace) -> int:
    from handqp.hands import trifingerpro
    from handqp.sim import Simulator
    from handqp.sim.render import view_episode

    trajectory = _trajectory(args)
    hand = trifingerpro()
    controller = _controller(args, hand)
    view_episode(Simulator(hand), controller, trajectory, steps=args.steps)  # type: ignore[arg-type]
    return 0


def _force_bounds(text: str) -> tuple[float, float] | None:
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


def _plot(args: argparse.Namespace) -> int:
    from handqp.hands import TRIFINGERPRO_TORQUE_LIMIT
    from handqp.plots import write_episode_plot
    from handqp.sim.episode import EpisodeLog

    bounds = _force_bounds(args.force_bounds)
    log_file = Path(args.log)
    out = _output_file(args.out, "--out", PLOT_SUFFIXES) if args.out else None
    if out is None:
        _output_file(str(log_file.with_suffix(".png")), "--out", PLOT_SUFFIXES)
    log = _for_option("log", lambda: EpisodeLog.load(log_file))
    if len(log) == 0:
        raise InvalidInput(f"log: {args.log!r} holds no step; nothing to plot")
    written = write_episode_plot(
        log_file, out, tau_max=TRIFINGERPRO_TORQUE_LIMIT, force_bounds=bounds, log=log
    )
    print(f"plot written to {written}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from handqp.bench import aggregate, write_report
    from handqp.bench.runner import check_benchmark_arguments, run_benchmark, stored_episodes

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
    configs = _names(args.configs, "--configs")
    variants = _names(args.variant, "--variant")
    check_benchmark_arguments(
        configs=configs,
        variants=variants,
        episodes=args.episodes,
        seed=args.seed,
        steps=args.steps,
        workers=args.workers,
        executor=args.executor,
        address=args.address,
        engine=args.engine,
    )
    bar = None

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


def _episode_options(
    parser: argparse.ArgumentParser, steps: int | None, controller: str = "qp"
) -> None:
    from handqp.bench.runner import MAX_SEED, MAX_STEPS

    parser.add_argument(
        "--seed", type=_int_in(0, MAX_SEED), default=0, help=f"trajectory seed, 0..{MAX_SEED}"
    )
    parser.add_argument(
        "--steps", type=_int_in(1, MAX_STEPS), default=steps, help=f"control steps, 1..{MAX_STEPS}"
    )
    parser.add_argument("--controller", choices=INNER_MAPS, default=controller)
    parser.add_argument("--grasp", choices=GRASPS, default="triangle")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear")
    parser.add_argument(
        "--solver", default="goldfarb-idnani", help="QP backend (with --controller qp)"
    )
    parser.add_argument("--trajectory", help="RRC trajectory JSON instead of a sampled one")


def _parser() -> argparse.ArgumentParser:
    from handqp.bench.configs import CONFIGS, DEFAULT_CONFIGS, VARIANTS
    from handqp.bench.executors import EXECUTORS
    from handqp.bench.runner import MAX_EPISODES, MAX_SEED, MAX_STEPS
    from handqp.sim.engine import ENGINES
    from handqp.sim.render import MAX_FRAME_SIZE

    common = _Parser(add_help=False)
    common.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (for bug reports)"
    )
    parser = _Parser(prog="handqp", description="QP control of robot hands")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run one simulated RRC 2021 episode", parents=[common])
    _episode_options(run, EPISODE_LENGTH, controller="pinv")
    run.add_argument("--yaw-aware", action="store_true", help="grasp faces from the cube yaw")
    run.add_argument("--log", help="save the episode log here (.npz appended if missing)")

    bench = sub.add_parser("bench", help="pseudo-inverse vs QP benchmark", parents=[common])
    bench.add_argument(
        "--episodes",
        type=_int_in(1, MAX_EPISODES),
        default=10,
        help=f"episodes per configuration, 1..{MAX_EPISODES}",
    )
    bench.add_argument(
        "--seed",
        type=_int_in(0, MAX_SEED),
        default=0,
        help=f"seed of the first episode, 0..{MAX_SEED}",
    )
    bench.add_argument(
        "--steps",
        type=_int_in(1, MAX_STEPS),
        default=EPISODE_LENGTH,
        help=f"steps per episode, 1..{MAX_STEPS}",
    )
    bench.add_argument(
        "--workers",
        type=_int_in(1, 256),
        default=2,
        help="worker processes (or CPUs of a local Ray instance), 1..256",
    )
    bench.add_argument("--out", default="bench_out", help="output folder")
    bench.add_argument(
        "--configs",
        default=",".join(DEFAULT_CONFIGS),
        help=f"comma-separated names from: {', '.join(CONFIGS)}",
    )
    bench.add_argument(
        "--variant",
        default="nominal",
        help=f"comma-separated stress variants from: {', '.join(VARIANTS)}",
    )
    bench.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="process",
        help="run episodes in a process pool or as Ray tasks (pip install 'handqp[ray]')",
    )
    bench.add_argument(
        "--address",
        help="Ray cluster address (with --executor ray), e.g. auto; default: a local instance",
    )
    bench.add_argument(
        "--report",
        metavar="DIR",
        help="write the report of every episode stored in DIR, running nothing",
    )
    bench.add_argument(
        "--engine",
        choices=ENGINES,
        default=ENGINES[0],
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
    render = sub.add_parser(
        "render", help="render an episode offscreen to .mp4 or .gif", parents=[common]
    )
    _episode_options(render, 5000)
    render.add_argument("--out", default="episode.mp4", help="output .mp4 or .gif")
    render.add_argument("--from-log", help="render this episode log (.npz) instead of running")
    render.add_argument(
        "--fps", type=_float_in(0, 240, open_low=True), default=30.0, help="frames per second"
    )
    render.add_argument(
        "--speed",
        type=_float_in(0, 1000, open_low=True),
        default=1.0,
        help="playback speed (1: real time), (0, 1000]",
    )
    size = _int_in(16, MAX_FRAME_SIZE)
    render.add_argument(
        "--width", type=size, default=480, help=f"frame width [pixels], 16..{MAX_FRAME_SIZE}"
    )
    render.add_argument(
        "--height", type=size, default=352, help=f"frame height [pixels], 16..{MAX_FRAME_SIZE}"
    )
    render.add_argument(
        "--azimuth", type=_float_in(-360, 360), default=90.0, help="camera azimuth [deg]"
    )
    render.add_argument(
        "--elevation", type=_float_in(-90, 90), default=-42.0, help="camera elevation [deg]"
    )
    render.add_argument(
        "--distance",
        type=_float_in(0, 10, open_low=True),
        default=0.75,
        help="camera distance [m], (0, 10]",
    )
    view = sub.add_parser(
        "view", help="run an episode in the interactive MuJoCo viewer", parents=[common]
    )
    _episode_options(view, None)
    plot = sub.add_parser(
        "plot", help="plot an episode log written by 'handqp run --log'", parents=[common]
    )
    plot.add_argument("log", help="episode log (.npz)")
    plot.add_argument(
        "--out", help=f"figure path, {'/'.join(PLOT_SUFFIXES)} (default: the log's with .png)"
    )
    plot.add_argument(
        "--force-bounds",
        default="0.3,5.0",
        help="f_min,f_max normal-force bounds to draw [N] (default: the QP's); '' for none",
    )
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


EXTRA_OF_MODULE = {
    "mujoco": "sim",
    "tqdm": "bench",
    "matplotlib": "bench",
    "imageio": "render",
    "imageio_ffmpeg": "render",
    "pybullet": "pybullet",
    "trifinger_simulation": "pybullet",
    "ray": "ray",
}
"""The optional extra (``pip install 'handqp[EXTRA]'``) that installs each module."""

EXTRA_OF_COMMAND = {
    "run": "sim",
    "view": "sim",
    "bench": "bench",
    "plot": "bench",
    "render": "render",
}
"""The extra that installs everything a command needs."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``handqp`` console script; returns the exit status."""
    try:
        return _main(argv)
    except ModuleNotFoundError as err:
        extra = EXTRA_OF_MODULE.get((err.name or "").split(".")[0])
        if extra is None:
            raise
        words = sys.argv[1:] if argv is None else list(argv)
        command = next((w for w in words if not w.startswith("-")), "")
        if extra in ("sim", "bench", "render"):
            extra = EXTRA_OF_COMMAND.get(command, extra)
        print(
            f"handqp: this command needs {err.name}, which is not installed: "
            f"pip install 'handqp[{extra}]'",
            file=sys.stderr,
        )
        return EXIT_USAGE


def _main(argv: Sequence[str] | None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as err:
        print(_one_line(str(err)), file=sys.stderr)
        return EXIT_USAGE
    args.argv = None if argv is None else list(argv)[1:]
    commands = {"bench": _bench, "render": _render, "view": _view, "plot": _plot}
    prog = f"handqp {args.command}"
    try:
        return commands.get(args.command, _run)(args)
    except HandQPError as err:
        if args.debug:
            raise
        print(f"{prog}: error: {_one_line(str(err))}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as err:
        if args.debug:
            raise
        detail = f": {_one_line(str(err))}" if str(err) else ""
        print(f"{prog}: interrupted{detail}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
