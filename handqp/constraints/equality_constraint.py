"""EqualityConstraint: linear equations A x = b on a QP's decision vector x."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from handqp.hand_state import HandState

__all__ = ["EqualityConstraint", "LinearEquality"]


class LinearEquality(NamedTuple):
    """Rows A x = b.

    Attributes:
        A: row matrix, shape (r, n).
        b: right-hand side, shape (r,).
    """

    A: np.ndarray
    b: np.ndarray

    def residual(self, x: np.ndarray) -> np.ndarray:
        """A x - b, shape (r,) (zero when the equations hold)."""
        return self.A @ x - self.b


class EqualityConstraint(ABC):
    """Equations that hold exactly: subclasses implement :meth:`compute`."""

    @abstractmethod
    def compute(self, state: HandState, step: object) -> LinearEquality:
        """The rows A x = b at this state and step."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
