"""Option types and checks shared by the ``handqp`` subcommands.

Each type parses one option's text and raises :class:`argparse.ArgumentTypeError`
with the valid range; the loaders prefix a :class:`~handqp.errors.HandQPError` with
the option it concerns.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TypeVar

from handqp.control.controller import GRASPS, INNER_MAPS, INTERPOLATIONS, make_controller
from handqp.errors import HandQPError, InvalidInput, OutputError

if TYPE_CHECKING:
    from handqp.rrc.trajectory import Trajectory

T = TypeVar("T")


class UsageError(Exception):
    """A command-line option that argparse refused (printed as one line)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, without the usage block."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def _converted(text: str, convert: Callable[[str], T], expected: str) -> T:
    """``convert(text)``, or an :class:`argparse.ArgumentTypeError` naming ``expected``."""
    try:
        return convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None


def int_in(low: int, high: int) -> Callable[[str], int]:
    """The option type of an integer in ``low..high``."""

    def parse(text: str) -> int:
        value = _converted(text, int, f"an integer in {low}..{high}")
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in {low}..{high}, got {value}")
        return value

    return parse


def float_in(low: float, high: float, open_low: bool = False) -> Callable[[str], float]:
    """The option type of a finite number in ``[low, high]`` (``(low, high]`` with
    ``open_low``)."""
    bracket = "(" if open_low else "["

    def parse(text: str) -> float:
        value = _converted(text, float, f"a number in {bracket}{low:g}, {high:g}]")
        inside = (low < value if open_low else low <= value) and value <= high
        if not (math.isfinite(value) and inside):
            raise argparse.ArgumentTypeError(
                f"must be a finite number in {bracket}{low:g}, {high:g}], got {text}"
            )
        return value

    return parse


def output_file(text: str, what: str, suffixes: Sequence[str]) -> Path:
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


def names(text: str, what: str) -> list[str]:
    """The comma-separated names of option ``what`` (none empty)."""
    names = [n.strip() for n in text.split(",")]
    if any(not n for n in names):
        raise InvalidInput(f"{what}: empty name in {text!r}; give comma-separated names")
    return names


def for_option(option: str, load: Callable[[], T]) -> T:
    """``load()``, with a HandQPError's message prefixed by the option it concerns."""
    try:
        return load()
    except HandQPError as err:
        raise InvalidInput(f"{option}: {err}") from err


def load_trajectory(args: argparse.Namespace) -> Trajectory:
    """The ``--trajectory`` file, or the trajectory sampled from ``--seed``."""
    import numpy as np

    from handqp.rrc.trajectory import Trajectory, sample_trajectory

    if args.trajectory:
        return for_option("--trajectory", lambda: Trajectory.load_json(args.trajectory))
    return sample_trajectory(np.random.default_rng(args.seed))


DEFAULT_CONFIG = "wholehand-triangle"
"""The benchmark configuration an episode command runs when no ``--controller`` is
given: the whole-hand QP as the benchmark runs it."""


def load_controller(args: argparse.Namespace, hand: object) -> object:
    """The controller of ``--config`` (a benchmark configuration, with ``--grasp``,
    ``--interpolation``, ``--solver`` and ``--yaw-aware`` overriding its parts), or,
    with ``--controller``, the one built by ``--controller``, ``--grasp`` (default
    triangle), ``--interpolation`` (default linear), ``--solver`` and ``--yaw-aware``,
    for ``hand``."""
    from handqp.bench.configs import CONFIGS

    if args.controller is not None and args.config is not None:
        raise InvalidInput(
            f"--config {args.config} and --controller {args.controller}: give one, a"
            " benchmark configuration or an inner map built by its parts"
        )
    if args.controller is None:
        name = args.config or DEFAULT_CONFIG
        if name not in CONFIGS:
            raise InvalidInput(
                f"--config: unknown configuration {name!r}; valid: {', '.join(CONFIGS)}"
            )
        kwargs = CONFIGS[name].controller_kwargs()
    else:
        kwargs = {"inner": args.controller, "grasp": "triangle", "interpolation": "linear"}
    for option in ("grasp", "interpolation"):
        if getattr(args, option) is not None:
            kwargs[option] = getattr(args, option)
    if getattr(args, "yaw_aware", False):
        kwargs["yaw_aware"] = True
    if args.solver is not None:
        if kwargs["inner"] == "pinv":
            raise InvalidInput(
                f"--solver {args.solver}: the pseudo-inverse solves no QP; a solver goes"
                " with a QP inner map (qp, wholehand)"
            )
        kwargs["solver"] = args.solver
    return for_option(
        "--solver"
        if args.solver is not None
        else ("--controller" if args.controller else "--config"),
        lambda: make_controller(hand, **kwargs),  # type: ignore[arg-type]
    )


def controller_name(args: argparse.Namespace) -> str:
    """A one-line name of the controller :func:`load_controller` builds."""
    if args.controller is None:
        parts = [args.config or DEFAULT_CONFIG]
    else:
        parts = [
            args.controller,
            f"{args.grasp or 'triangle'} grasp",
            f"{args.interpolation or 'linear'} interpolation",
        ]
        return " / ".join(parts)
    overrides = [
        f"{option} {getattr(args, option)}"
        for option in ("grasp", "interpolation", "solver")
        if getattr(args, option) is not None
    ]
    return parts[0] + (f" ({', '.join(overrides)})" if overrides else "")


def episode_options(parser: argparse.ArgumentParser, steps: int | None) -> None:
    """Add the options of a command that runs one episode (seed, steps, controller) to
    ``parser``, with ``steps`` as default."""
    from handqp.bench.arguments import MAX_SEED, MAX_STEPS

    parser.add_argument(
        "--seed", type=int_in(0, MAX_SEED), default=0, help=f"trajectory seed, 0..{MAX_SEED}"
    )
    parser.add_argument(
        "--steps", type=int_in(1, MAX_STEPS), default=steps, help=f"control steps, 1..{MAX_STEPS}"
    )
    parser.add_argument(
        "--config",
        help=f"a benchmark configuration (handqp bench --help lists them); default:"
        f" {DEFAULT_CONFIG} unless --controller is given",
    )
    parser.add_argument(
        "--controller",
        choices=INNER_MAPS,
        help="build the controller by its parts instead: the inner map",
    )
    parser.add_argument(
        "--grasp", choices=GRASPS, help="the grasp (default: the configuration's, or triangle)"
    )
    parser.add_argument(
        "--interpolation",
        choices=INTERPOLATIONS,
        help="sub-goal interpolation (default: the configuration's, or linear)",
    )
    parser.add_argument("--solver", help="QP backend (with a QP inner map)")
    parser.add_argument("--trajectory", help="RRC trajectory JSON instead of a sampled one")
