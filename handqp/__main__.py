"""``python -m handqp``: the ``handqp`` command line (:mod:`handqp.cli`)."""

from __future__ import annotations

import sys
from collections.abc import Sequence

__all__ = ["main"]

EXIT_INTERRUPTED = 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``handqp`` console script; returns the exit status.

    The command line's modules are imported here, so that a Ctrl-C while they load
    ends the command like one later on: a line on stderr and exit status 130.
    """
    try:
        from handqp.cli.main import main as command_line
    except KeyboardInterrupt:
        print("handqp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return command_line(argv)


if __name__ == "__main__":
    sys.exit(main())
