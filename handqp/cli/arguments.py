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


def int_in(low: int, high: int) -> Callable[[str], int]:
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


def float_in(low: float, high: float, open_low: bool = False) -> Callable[[str], float]:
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
    import numpy as np

    from handqp.rrc.trajectory import Trajectory, sample_trajectory

    if args.trajectory:
        return for_option("--trajectory", lambda: Trajectory.load_json(args.trajectory))
    return sample_trajectory(np.random.default_rng(args.seed))


def load_controller(args: argparse.Namespace, hand: object) -> object:
    return for_option(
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


def episode_options(
    parser: argparse.ArgumentParser, steps: int | None, controller: str = "qp"
) -> None:
    from handqp.bench.arguments import MAX_SEED, MAX_STEPS

    parser.add_argument(
        "--seed", type=int_in(0, MAX_SEED), default=0, help=f"trajectory seed, 0..{MAX_SEED}"
    )
    parser.add_argument(
        "--steps", type=int_in(1, MAX_STEPS), default=steps, help=f"control steps, 1..{MAX_STEPS}"
    )
    parser.add_argument("--controller", choices=INNER_MAPS, default=controller)
    parser.add_argument("--grasp", choices=GRASPS, default="triangle")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS, default="linear")
    parser.add_argument(
        "--solver", default="goldfarb-idnani", help="QP backend (with --controller qp)"
    )
    parser.add_argument("--trajectory", help="RRC trajectory JSON instead of a sampled one")
