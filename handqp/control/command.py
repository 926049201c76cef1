"""CartesianCommand: what the outer loop hands to an inner map (pseudo-inverse or QP)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

__all__ = ["CartesianCommand"]

_Command = TypeVar("_Command", bound="CartesianCommand")


@dataclass(frozen=True)
class CartesianCommand:
    """The outer loop's output for one step.

    Attributes:
        forces: Cartesian command F_i per finger, shape (m, 3). The seed maps it to
            torques with a damped pseudo-inverse, so it acts like a tip displacement
            command scaled by the PID gains, not a force in newtons.
        phase: name of the state-machine phase that produced it.
        grasp_held: True while the state machine holds a grasp (force closure on).
        contact_points: grasp contact points on the cube faces, world frame,
            shape (m, 3) [m]; meaningful when ``grasp_held``.
        contact_normals: inward unit normals of the contacted faces (pointing from
            the fingertip into the cube), world frame, shape (m, 3).
        cube_position: cube centre used for the command, shape (3,) [m].
        object_acceleration: desired cube acceleration for a wrench task, shape (3,)
            [m/s^2] (zero: hold the cube against gravity).
        tip_forces: measured contact force acting on each fingertip, world frame,
            shape (m, 3) [N] (the observation's), or None.
        contact_torque: measured joint torque of every contact on the hand, shape
            (nv,) [N m] (the observation's), or None. The QP's joint-limit rows predict
            the joint accelerations with it, or with J^T ``tip_forces`` without it
            (:class:`~handqp.constraints.JointLimit`).
    """

    forces: np.ndarray
    phase: str = "none"
    grasp_held: bool = False
    contact_points: np.ndarray | None = None
    contact_normals: np.ndarray | None = None
    cube_position: np.ndarray | None = None
    object_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_forces: np.ndarray | None = None
    contact_torque: np.ndarray | None = None

    @classmethod
    def _from_fields(
        cls: type[_Command],
        *,
        forces: np.ndarray,
        phase: str,
        grasp_held: bool,
        contact_points: np.ndarray | None,
        contact_normals: np.ndarray | None,
        cube_position: np.ndarray | None,
        tip_forces: np.ndarray | None = None,
        contact_torque: np.ndarray | None = None,
        **subclass_fields: object,
    ) -> _Command:
        """Build a command with a zero ``object_acceleration``, skipping ``__init__``
        (``subclass_fields``: the fields a subclass adds, every one of them).

        A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``;
        the outer loop builds one command per control step, so it fills the instance
        dictionary at once instead (same object, a fraction of the cost).
        """
        command = object.__new__(cls)
        command.__dict__.update(
            forces=forces,
            phase=phase,
            grasp_held=grasp_held,
            contact_points=contact_points,
            contact_normals=contact_normals,
            cube_position=cube_position,
            object_acceleration=np.zeros(3),
            tip_forces=tip_forces,
            contact_torque=contact_torque,
            **subclass_fields,
        )
        return command
