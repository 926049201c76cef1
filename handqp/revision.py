"""One process-wide revision number of the settings of tasks and constraints.

:class:`~handqp.tasks.Task` and :class:`~handqp.constraints.Constraint` derive from
:class:`Revised`: assigning a public attribute of any of them (``task.weight = 2.0``,
``cone.friction = 0.5``; a property setter counts) bumps the number. Code that derives
constants from their settings, such as :class:`~handqp.solvers.block_qp.BlockQP`'s
packed parameters, compares one integer per control step instead of reading every
setting. Private attributes (a leading underscore: caches, derived values) do not bump
it, and neither does changing an array attribute in place.
"""

from __future__ import annotations

__all__ = ["Revised", "revision"]

_revision = 0


def revision() -> int:
    """The current revision: it changes whenever a setting of a task or constraint does."""
    return _revision


class Revised:
    """Base of objects whose public attributes are settings (see the module)."""

    def __setattr__(self, name: str, value: object) -> None:
        global _revision
        object.__setattr__(self, name, value)
        if not name.startswith("_"):
            _revision += 1
