"""ObjectCommand: an object-level target for the whole-hand inner map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from handqp.control.command import CartesianCommand

__all__ = ["ObjectCommand"]


@dataclass(frozen=True)
class ObjectCommand(CartesianCommand):
    """A :class:`~handqp.control.command.CartesianCommand` with an object-level target,
    for a held grasp. World frame throughout.

    The inherited fields keep their meaning: ``forces`` is the seed's fingertip command
    of the same step, which the whole-hand inner map falls back to (its clipped closed
    form) when it cannot plan. The fields below have no usable default: the inner map
    checks them and falls back when one is missing.

    Attributes:
        cube_rotation: estimated cube orientation (cube to world), shape (3, 3).
        cube_velocity: estimated cube velocity v_c, shape (3,) [m/s].
        cube_angular_velocity: estimated angular velocity omega, shape (3,) [rad/s].
        acceleration: desired cube acceleration a_ref, shape (3,) [m/s^2].
        angular_acceleration: desired angular acceleration alpha_ref, shape (3,)
            [rad/s^2].
        squeeze: target normal force of every finger [N], a number or shape (m,).
        tip_targets: the grasp-time tip centres carried with the estimated cube pose,
            shape (m, 3) [m] (the grasp-holding term's p_i*).
        cube_mass: the cube mass to plan with [kg] (an online estimate); None: the
            inner map's model.
        friction: the tip-cube friction coefficient to plan with (an online
            estimate); None: the inner map's model.

    ``cube_position`` is the estimated cube centre [m] and ``contact_normals`` the
    inward unit normals of the grasped faces (tip into cube), shape (m, 3).
    """

    cube_rotation: np.ndarray | None = None
    cube_velocity: np.ndarray | None = None
    cube_angular_velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    angular_acceleration: np.ndarray | None = None
    squeeze: float | np.ndarray = 0.0
    tip_targets: np.ndarray | None = None
    cube_mass: float | None = None
    friction: float | None = None

    @classmethod
    def _from_held_fields(
        cls,
        *,
        forces: np.ndarray,
        phase: str,
        contact_points: np.ndarray | None,
        contact_normals: np.ndarray | None,
        cube_position: np.ndarray | None,
        tip_forces: np.ndarray | None,
        contact_torque: np.ndarray | None,
        cube_rotation: np.ndarray,
        cube_velocity: np.ndarray,
        cube_angular_velocity: np.ndarray,
        acceleration: np.ndarray,
        angular_acceleration: np.ndarray,
        squeeze: float | np.ndarray,
        tip_targets: np.ndarray,
        cube_mass: float | None,
        friction: float | None,
    ) -> ObjectCommand:
        """Build a held command (``grasp_held`` True, a zero ``object_acceleration``)
        by :meth:`CartesianCommand._from_fields`, skipping ``__init__``: the carry builds
        one per held control step."""
        return cls._from_fields(
            forces=forces,
            phase=phase,
            grasp_held=True,
            contact_points=contact_points,
            contact_normals=contact_normals,
            cube_position=cube_position,
            tip_forces=tip_forces,
            contact_torque=contact_torque,
            cube_rotation=cube_rotation,
            cube_velocity=cube_velocity,
            cube_angular_velocity=cube_angular_velocity,
            acceleration=acceleration,
            angular_acceleration=angular_acceleration,
            squeeze=squeeze,
            tip_targets=tip_targets,
            cube_mass=cube_mass,
            friction=friction,
        )
