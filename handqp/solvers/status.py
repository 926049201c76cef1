"""SolveStatus: the status codes of handqp's compiled solves, one enumeration for all.

Every compiled kernel that reports how a solve or an assembly went returns a member of
:class:`SolveStatus` (numba compiles the members as integer constants): the dense
solver (:func:`~handqp.solvers.goldfarb_idnani.solve_dense`), the fingertip QP's step
(:func:`~handqp.solvers.qp_step.solve_step`), the whole-hand QP's step
(:func:`~handqp.solvers.wholehand_step.solve_wholehand`) and the seed's closed form
(:func:`~handqp.control.pseudo_inverse.damped_command`). Each kernel's docstring lists
the members it can return. ``OK`` is 0 and the only success but for ``CLIPPED`` (a
closed form whose torque was written, then clipped).
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["SolveStatus"]


class SolveStatus(IntEnum):
    """The result of a compiled solve; :attr:`message` says it in words."""

    OK = 0
    """Solved to optimality (a solver), or written (an assembly), or computed."""
    INFEASIBLE = 1
    """The constraints admit no point."""
    ITERATION_LIMIT = 2
    """The solver stopped at its iteration limit."""
    NOT_POSITIVE_DEFINITE = 3
    """A matrix that must be positive definite is not numerically so (the QP's P, the
    inertia M, a tip's J J^T or the closed form's J J^T + lambda I)."""
    NOT_FINITE = 4
    """The solver's data are not finite, or a lower bound exceeds its upper bound."""
    NOT_FINITE_INPUT = 5
    """A step's inputs are not finite (or a contact normal is zero): no QP."""
    INCONSISTENT = 6
    """The equality rows have no solution (least-squares residual too large)."""
    SOLVER_FAILED = 7
    """The step's solver found no solution (its own status is returned beside)."""
    NOT_FINITE_PLAN = 8
    """The solution, or the torque computed from it, is not finite."""
    CLIPPED = 9
    """A closed-form torque was written and clipping changed some entry."""
    INVALID_WORKSPACE = 10
    """The workspace passed is too short: nothing written."""

    @property
    def message(self) -> str:
        """The status in words, e.g. ``"iteration limit"``."""
        return _MESSAGES[self]


_MESSAGES = {
    SolveStatus.OK: "optimal",
    SolveStatus.INFEASIBLE: "infeasible",
    SolveStatus.ITERATION_LIMIT: "iteration limit",
    SolveStatus.NOT_POSITIVE_DEFINITE: "not positive definite",
    SolveStatus.NOT_FINITE: "non-finite data or lb > ub",
    SolveStatus.NOT_FINITE_INPUT: "non-finite input",
    SolveStatus.INCONSISTENT: "inconsistent equalities",
    SolveStatus.SOLVER_FAILED: "solver failed",
    SolveStatus.NOT_FINITE_PLAN: "non-finite solution",
    SolveStatus.CLIPPED: "clipped",
    SolveStatus.INVALID_WORKSPACE: "workspace too short",
}
