"""The ``handqp`` parser of every subcommand, and the console script's entry point.

Exit status 2 for a refused option, an error of the input or a missing optional
dependency (named with the extra that installs it), 130 on Ctrl-C (see
:mod:`handqp.cli`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from handqp.cli import bench, plot, render, run, view
from handqp.cli.arguments import Parser, UsageError
from handqp.errors import HandQPError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

COMMANDS = {"run": run, "bench": bench, "render": render, "view": view, "plot": plot}
"""The module of each subcommand (``add_parser`` and ``command``), in the order of ``--help``."""


def parser() -> Parser:
    """The ``handqp`` argument parser with every subcommand."""
    common = Parser(add_help=False)
    common.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (for bug reports)"
    )
    top = Parser(prog="handqp", description="QP control of robot hands")
    sub = top.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in COMMANDS.values():
        module.add_parser(sub, common)
    return top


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
    try:
        args = parser().parse_args(argv)
    except UsageError as err:
        print(_one_line(str(err)), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # while the subcommands' modules load
        print("handqp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    args.argv = None if argv is None else list(argv)[1:]
    prog = f"handqp {args.command}"
    try:
        return COMMANDS[args.command].command(args)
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
