r"""ForceClosure: is a held grasp closed by the forces the fingertips really exert?

On every held step whose observation carries measured tip force vectors, each finger's
force on the cube is :math:`f_i = -F_i` (the observation gives the force :math:`F_i` on
the tip). With :math:`n_i` the inward normal of its face, the step counts as *closed*
when every finger presses with at least half the plan's minimum normal force and
stays inside its friction cone:

.. math::

    f_{n,i} = f_i \cdot n_i \ge f_{min} / 2, \qquad
    \| f_i - f_{n,i} n_i \| \le \mu f_{n,i} \quad \text{for every finger } i.

When the inner map planned contact forces (the whole-hand QP's ``last_plan``), the
error of a step is the largest :math:`\|f_i - f_i^{plan}\|` over the fingers, against
the plan of the step before (the measured force results from that step's torque).
:class:`~handqp.control.controller.HandController` owns one and reports its
:meth:`ForceClosure.summary` with the episode.
"""

from __future__ import annotations

import math

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.rrc.world import TIP_CUBE_FRICTION

__all__ = ["ForceClosure", "closes_grasp", "friction_usage", "largest_force_error"]


@kernel
def friction_usage(tip_forces: np.ndarray, normals: np.ndarray, f_min: float) -> float:
    """The largest ratio |f_t| / f_n over the fingers, where f_n and f_t are the normal
    (along normals[i], unit, inward) and tangential parts of the finger's force on the
    cube, -tip_forces[i] (both (m, 3) [N]); +inf when a finger presses with less than
    f_min [N] (or pulls). A grasp slides at a finger whose usage reaches mu."""
    worst = 0.0
    for i in range(tip_forces.shape[0]):
        fx, fy, fz = -tip_forces[i, 0], -tip_forces[i, 1], -tip_forces[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        normal = fx * nx + fy * ny + fz * nz
        if not (normal >= f_min and normal > 0.0):
            return np.inf
        tx, ty, tz = fx - normal * nx, fy - normal * ny, fz - normal * nz
        worst = max(worst, math.sqrt(tx * tx + ty * ty + tz * tz) / normal)
    return worst


@kernel
def closes_grasp(
    tip_forces: np.ndarray, normals: np.ndarray, friction: float, f_min: float
) -> bool:
    """True when every finger's force on the cube, -tip_forces[i] (m, 3) [N], has a
    normal part along normals[i] (unit, inward) of at least f_min [N] and a tangential
    part of at most ``friction`` times it (:func:`friction_usage` <= friction)."""
    return friction_usage(tip_forces, normals, f_min) <= friction


@kernel
def largest_force_error(tip_forces: np.ndarray, planned: np.ndarray) -> float:
    """max_i ||-tip_forces[i] - planned[i]|| [N]: the largest distance between a
    finger's measured force on the cube and its planned one (both (m, 3))."""
    worst = 0.0
    for i in range(tip_forces.shape[0]):
        ex = -tip_forces[i, 0] - planned[i, 0]
        ey = -tip_forces[i, 1] - planned[i, 1]
        ez = -tip_forces[i, 2] - planned[i, 2]
        worst = max(worst, math.sqrt(ex * ex + ey * ey + ez * ez))
    return worst


@kernel
def _closed_and_error(
    tip_forces: np.ndarray, normals: np.ndarray, friction: float, f_min: float, planned: np.ndarray
) -> tuple:
    """(:func:`closes_grasp`, :func:`largest_force_error` against ``planned`` [N]) of
    one held step, in one compiled call."""
    return closes_grasp(tip_forces, normals, friction, f_min), largest_force_error(
        tip_forces, planned
    )


class ForceClosure:
    """Counts the held steps whose measured forces close the grasp (see the module).

    Args:
        friction: mu of the check (the official tip-cube friction, 0.5).
        f_min: the plan's minimum normal force [N]; the check asks for half of it.

    Attributes:
        held_steps: held steps with measured tip force vectors since :meth:`reset`.
        closed_steps: those of them whose measured forces close the grasp.
        last_closed: 1.0 (closed) or 0.0 (open) for the last step, NaN when it was
            not held or had no force measurement.
        last_error: the last step's largest planned-force error [N], NaN without a
            plan of the step before.
    """

    def __init__(self, friction: float = TIP_CUBE_FRICTION, f_min: float = 0.3) -> None:
        if not (math.isfinite(friction) and friction > 0 and math.isfinite(f_min) and f_min >= 0):
            raise InvalidInput(
                f"ForceClosure needs friction > 0 and f_min >= 0 [N], got {friction}, {f_min}"
            )
        self.friction = float(friction)
        self.f_min = float(f_min)
        self.reset()

    def reset(self) -> None:
        """Start an episode."""
        self.held_steps = 0
        self.closed_steps = 0
        self.last_closed = math.nan
        self.last_error = math.nan
        self._errors: list[float] = []
        self._planned: np.ndarray | None = None

    def update(
        self,
        tip_forces: np.ndarray | None,
        normals: np.ndarray | None,
        held: bool,
        planned: np.ndarray | None = None,
    ) -> None:
        """Count one step.

        Args:
            tip_forces: the observed force on each tip, world frame (m, 3) [N], or None
                (no force vector measured).
            normals: the grasp's inward unit contact normals (m, 3), or None.
            held: whether the grasp is held at this step.
            planned: the forces (m, 3) [N] the inner map planned at this step for the
                next, or None.
        """
        self.last_closed = self.last_error = math.nan
        previous, self._planned = self._planned, planned
        if not held or tip_forces is None or normals is None:
            return
        self.held_steps += 1
        f_min = 0.5 * self.f_min
        if previous is None:
            closed = closes_grasp(tip_forces, normals, self.friction, f_min)
        else:
            closed, self.last_error = _closed_and_error(
                tip_forces, normals, self.friction, f_min, previous
            )
            self._errors.append(self.last_error)
        self.closed_steps += closed
        self.last_closed = float(closed)

    @property
    def fraction(self) -> float | None:
        """Fraction of held steps whose measured forces close the grasp (None: none)."""
        return self.closed_steps / self.held_steps if self.held_steps else None

    def summary(self) -> dict[str, float | int | None]:
        """The episode's figures: the closed fraction and its number of steps, and the
        median and 95th percentile of the planned-force error [N] (None without them)."""
        errors = np.asarray(self._errors)
        return {
            "force_closure_fraction": self.fraction,
            "force_closure_steps": self.held_steps,
            "force_error_median": float(np.median(errors)) if errors.size else None,
            "force_error_p95": float(np.percentile(errors, 95)) if errors.size else None,
        }
