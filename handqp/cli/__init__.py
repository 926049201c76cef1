"""The ``handqp`` command line: one module per subcommand (``run``, ``bench``, ``render``,
``view``, ``plot``), each with its ``add_parser`` and ``command``; :func:`main` is the
console script's entry point."""

from handqp.cli.main import main

__all__ = ["main"]
