"""``python -m handqp``: the ``handqp`` command line (:mod:`handqp.cli`)."""

from __future__ import annotations

import sys

from handqp.cli.main import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
