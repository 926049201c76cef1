"""Task: a weighted least-squares term of the QP objective over the torque offset u."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = ["IdentityTask", "Objective", "Task", "check_weight", "least_squares_objective"]


class Objective(NamedTuple):
    r"""A quadratic objective :math:`\frac12 u^T H u + c^T u` over u, shape (nv,) [N m].

    Attributes:
        H: Hessian, symmetric positive semi-definite, shape (nv, nv).
        c: linear term, shape (nv,).
    """

    H: np.ndarray
    c: np.ndarray

    @classmethod
    def inactive(cls, nv: int) -> Objective:
        """The zero objective (a task that contributes nothing this step)."""
        return cls(np.zeros((nv, nv)), np.zeros(nv))

    def value(self, u: np.ndarray) -> float:
        """Objective value at u (without the constant term of the task)."""
        return float(0.5 * u @ self.H @ u + self.c @ u)


def check_weight(weight: float, name: str = "weight") -> float:
    """Return ``weight`` as a float, or raise :class:`InvalidInput` if negative or not finite."""
    try:
        value = float(weight)
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"{name} must be a number, got {weight!r}") from err
    if not np.isfinite(value) or value < 0.0:
        raise InvalidInput(f"{name} must be finite and >= 0, got {weight!r}")
    return value


@kernel
def least_squares_objective(
    A: np.ndarray, e: np.ndarray, weight: float, H: np.ndarray, c: np.ndarray
) -> None:
    """Write H = 2 w A^T A (nv, nv) and c = -2 w A^T e (nv,) for A (k, nv), e (k,): the
    objective of w ||A u - e||^2 without its constant."""
    k, nv = A.shape
    w2 = 2.0 * weight
    for a in range(nv):
        total = 0.0
        for r in range(k):
            total += A[r, a] * e[r]
        c[a] = -w2 * total
        for b in range(a, nv):
            total = 0.0
            for r in range(k):
                total += A[r, a] * A[r, b]
            H[a, b] = H[b, a] = w2 * total


class Task(ABC):
    r"""A soft task :math:`w \, \|A u - e\|^2` on the torque offset u (tau = h + u).

    Subclasses implement :meth:`compute_error` (e) and :meth:`compute_jacobian` (A);
    the base turns them into an :class:`Objective` once:

    .. math::

        w \|A u - e\|^2 = \tfrac12 u^T (2 w A^T A) u - (2 w A^T e)^T u + w \|e\|^2.

    Args:
        weight: task weight w >= 0 (0 switches the task off).
    """

    def __init__(self, weight: float = 1.0) -> None:
        self.weight = check_weight(weight)

    @abstractmethod
    def compute_error(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Task target e, shape (k,)."""

    @abstractmethod
    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Task matrix A over u, shape (k, nv)."""

    def is_active(self, command: object, contacts: ContactMap | None = None) -> bool:
        """Whether the task contributes this step (default: a positive weight)."""
        return self.weight > 0.0

    def n_variables(self, state: HandState, command: object) -> int:
        """Length of the vector the task's Jacobian acts on (nv: the torque offset u)."""
        return int(state.q.shape[0])

    def compute_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The task's objective this step: :meth:`active_objective`, or
        :meth:`Objective.inactive` (of :meth:`n_variables` variables) while the task is
        not :meth:`is_active`."""
        if not self.is_active(command, contacts):
            return Objective.inactive(self.n_variables(state, command))
        return self.active_objective(state, command, contacts)

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """The task as ``Objective(H = 2 w A^T A, c = -2 w A^T e)`` from
        :meth:`compute_error` and :meth:`compute_jacobian` (:func:`least_squares_objective`;
        a task with a compiled kernel overrides it with that kernel)."""
        nv = self.n_variables(state, command)
        error = np.ascontiguousarray(self.compute_error(state, command, contacts), dtype=float)
        jacobian = np.ascontiguousarray(
            self.compute_jacobian(state, command, contacts), dtype=float
        )
        if jacobian.ndim != 2 or jacobian.shape != (error.shape[0], nv):
            raise InvalidInput(
                f"{type(self).__name__}: Jacobian shape {jacobian.shape} does not match "
                f"error shape {error.shape} and nv={nv}"
            )
        H = np.empty((nv, nv))
        c = np.empty(nv)
        least_squares_objective(jacobian, error, self.weight, H, c)
        return Objective(H, c)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(weight={self.weight})"


class IdentityTask(Task):
    r"""A task on u itself, A = I (nv, nv): :math:`w \, \|u - e\|^2`.

    Its objective is ``Objective(2 w I, -2 w e)``; a subclass adds it to zeroed
    arrays in :meth:`add_objective` (with the compiled kernel the fused QP step
    composes) and implements :meth:`compute_error`.
    """

    def compute_jacobian(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> np.ndarray:
        """Identity, shape (nv, nv)."""
        return np.eye(state.q.shape[0])

    def active_objective(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> Objective:
        """``Objective(2 w I, -2 w e)``, by :meth:`add_objective` on zeros."""
        nv = state.q.shape[0]
        objective = Objective(np.zeros((nv, nv)), np.zeros(nv))
        self.add_objective(objective, state, command, contacts)
        return objective

    @abstractmethod
    def add_objective(
        self, objective: Objective, state: HandState, command: object, contacts: ContactMap | None
    ) -> None:
        """Add 2 w I to ``objective.H`` (nv, nv) and -2 w e to ``objective.c`` (nv,)."""
