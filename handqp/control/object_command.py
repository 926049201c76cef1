"""ObjectCommand: an object-level target for the whole-hand inner map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handqp.control.command import CartesianCommand

__all__ = ["ObjectCommand"]


@dataclass(frozen=True)
class ObjectCommand:
    """What the object-level outer loop asks of a held grasp. World frame throughout.

    Attributes:
        cartesian: the fingertip command of the same step (the seed's PID), which the
            inner map falls back to (its clipped closed form) when it cannot plan.
        cube_position: estimated cube centre c, shape (3,) [m].
        cube_rotation: estimated cube orientation (cube to world), shape (3, 3).
        cube_velocity: estimated cube velocity v_c, shape (3,) [m/s].
        cube_angular_velocity: estimated angular velocity omega, shape (3,) [rad/s].
        acceleration: desired cube acceleration a_ref, shape (3,) [m/s^2].
        angular_acceleration: desired angular acceleration alpha_ref, shape (3,)
            [rad/s^2].
        squeeze: target normal force of every finger [N], a number or shape (m,).
        contact_normals: inward unit normals of the grasped faces (tip into cube),
            shape (m, 3).
        tip_targets: the grasp-time tip centres carried with the estimated cube pose,
            shape (m, 3) [m] (the grasp-holding term's p_i*).
    """

    cartesian: CartesianCommand
    cube_position: np.ndarray
    cube_rotation: np.ndarray
    cube_velocity: np.ndarray
    cube_angular_velocity: np.ndarray
    acceleration: np.ndarray
    angular_acceleration: np.ndarray
    squeeze: float | np.ndarray
    contact_normals: np.ndarray
    tip_targets: np.ndarray

    @property
    def phase(self) -> str:
        """The state-machine phase (the fingertip command's)."""
        return self.cartesian.phase

    @property
    def grasp_held(self) -> bool:
        """True: an object command is given while a grasp is held."""
        return True
