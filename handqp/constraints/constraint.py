"""Constraint: linear rows G u <= h (and bounds lb <= u <= ub) on the torque offset u."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from handqp.errors import InvalidInput

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["Constraint", "LinearConstraint", "active_rows"]


class LinearConstraint(NamedTuple):
    """Rows G u <= h and optional variable bounds lb <= u <= ub.

    Attributes:
        G: row matrix, shape (r, nv).
        h: right-hand side, shape (r,).
        lb: lower bound on u, shape (nv,), or None.
        ub: upper bound on u, shape (nv,), or None.
        slack_index: for soft rows, the slack variable each row uses, shape (r,) with
            values in [0, n_slack); None for hard rows. A soft row reads
            ``G_j u - s_{slack_index[j]} <= h_j`` with s >= 0.
        n_slack: number of slack variables of this constraint.
    """

    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    slack_index: np.ndarray | None = None
    n_slack: int = 0

    @classmethod
    def inactive(cls, nv: int) -> LinearConstraint:
        """No row, no bound."""
        return cls(np.zeros((0, nv)), np.zeros(0))

    @property
    def n_rows(self) -> int:
        """Number of rows r."""
        return int(self.h.shape[0])

    def violation(self, u: np.ndarray) -> float:
        """Largest violation at u with zero slack (<= 0 when satisfied) [row units]."""
        worst = -np.inf
        if self.h.shape[0]:
            worst = float(np.max(self.G @ u - self.h))
        if self.lb is not None:
            worst = max(worst, float(np.max(self.lb - u)))
        if self.ub is not None:
            worst = max(worst, float(np.max(u - self.ub)))
        return worst


class Constraint(ABC):
    """A constraint on u: subclasses implement :meth:`compute` returning its rows.

    Soft constraints (``soft=True``) get slack variables s >= 0 with the penalty
    ``slack_weight * ||s||^2`` so the QP is never infeasible; the solution reports
    the slack.

    Args:
        soft: whether the rows may be relaxed with slack.
        slack_weight: penalty weight of the slack (per unit of the row's units squared).
    """

    soft: bool = False

    def __init__(self, soft: bool = False, slack_weight: float = 1e5) -> None:
        self.soft = bool(soft)
        slack_weight = float(slack_weight)
        if not np.isfinite(slack_weight) or slack_weight <= 0:
            raise InvalidInput(f"slack_weight must be finite and > 0, got {slack_weight}")
        self.slack_weight = slack_weight

    def is_active(self, command: object, contacts: ContactMap | None = None) -> bool:
        """Whether the constraint applies this step (default: always)."""
        return True

    @abstractmethod
    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """The rows (and bounds) of this constraint at the state."""

    def violation(
        self, u: np.ndarray, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> float:
        """Largest violation at u with zero slack (<= 0 when satisfied).

        Subclasses may override it with a cheaper check; it must agree with
        :meth:`compute` (the closed-form-first shortcut relies on it).
        """
        if not self.is_active(command, contacts):
            return -np.inf
        return self.compute(state, command, contacts).violation(u)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(soft={self.soft}, slack_weight={self.slack_weight})"


def active_rows(
    constraints: Sequence[Constraint],
    state: HandState,
    command: object,
    contacts: ContactMap | None,
) -> list[tuple[int, Constraint, LinearConstraint]]:
    """(index, constraint, its rows) of the active constraints, in order.

    Raises:
        InvalidInput: a constraint's G is not (r, nv).
    """
    nv = state.q.shape[0]
    active = []
    for index, constraint in enumerate(constraints):
        if not constraint.is_active(command, contacts):
            continue
        lin = constraint.compute(state, command, contacts)
        if lin.G.shape != (lin.n_rows, nv):
            raise InvalidInput(f"{constraint!r}: G has shape {lin.G.shape}, expected (r, {nv})")
        active.append((index, constraint, lin))
    return active
