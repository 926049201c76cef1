"""The inputs of a held whole-hand step, read from an :class:`ObjectCommand`.

:func:`command_arrays` gives the command's fields as the float64 arrays
:func:`~handqp.solvers.wholehand_step.assemble_wholehand` takes (their finiteness is
checked in compiled code); :func:`held_step` checks every field and builds the
:class:`~handqp.wholehand_variables.WholeHandStep` the task and constraint classes read,
with specific errors; :func:`tip_bias_accelerations` is the tips' dJ dq.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from handqp.control.object_command import ObjectCommand
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.tasks.object_wrench_task import grasp_matrix
from handqp.wholehand_variables import WholeHandStep, WholeHandVariables

if TYPE_CHECKING:
    from handqp.control.wholehand_inner_map import WholeHandInnerMap

__all__ = [
    "command_arrays", "command_layout_fields", "held_step", "kernel_arguments",
    "tip_bias_accelerations",
]  # fmt: skip


def tip_bias_accelerations(hand: HandModel, data: pin.Data, q, dq) -> np.ndarray:
    r"""Each tip's acceleration at zero joint acceleration, :math:`\dot J_i \dot q`,
    world frame, shape (m, 3) [m/s^2] (the classical acceleration of the tip frame's
    origin, Pinocchio, LOCAL_WORLD_ALIGNED)."""
    model = hand.model
    pin.forwardKinematics(model, data, q, dq, np.zeros(hand.nv))
    out = np.empty((hand.n_fingers, 3))
    for i, fid in enumerate(hand.tip_frame_ids):
        out[i] = pin.getFrameClassicalAcceleration(
            model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).linear
    return out


def command_layout_fields(command: ObjectCommand) -> tuple[np.ndarray, np.ndarray]:
    """(cube_position, acceleration): what decides whether the table force is a
    variable.

    Raises:
        InvalidInput: either field is not finite with shape (3,).
    """
    return (
        _vector(command.cube_position, (3,), "cube_position"),
        _vector(command.acceleration, (3,), "acceleration"),
    )


CommandArrays = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray,
]  # fmt: skip
"""What :func:`command_arrays` returns."""


def command_arrays(command: ObjectCommand, n_fingers: int) -> CommandArrays:
    """(cube_position, cube_rotation, cube_velocity, cube_angular_velocity,
    contact_normals, squeeze (m,), acceleration, angular_acceleration, tip_targets) as
    float64 arrays of their shapes, not checked for finiteness.

    Raises:
        InvalidInput: a field has the wrong shape.
    """
    m = n_fingers
    squeeze = command.squeeze
    return (
        _array(command.cube_position, (3,), "cube_position"),
        _array(command.cube_rotation, (3, 3), "cube_rotation"),
        _array(command.cube_velocity, (3,), "cube_velocity"),
        _array(command.cube_angular_velocity, (3,), "cube_angular_velocity"),
        _array(command.contact_normals, (m, 3), "contact_normals"),
        np.full(m, float(squeeze)) if isinstance(squeeze, int | float)
        else np.broadcast_to(np.asarray(squeeze, dtype=float), (m,)).copy(),
        _array(command.acceleration, (3,), "acceleration"),
        _array(command.angular_acceleration, (3,), "angular_acceleration"),
        _array(command.tip_targets, (m, 3), "tip_targets"),
    )  # fmt: skip


def held_step(
    hand: HandModel,
    data: pin.Data,
    state: HandState,
    command: ObjectCommand,
    variables: WholeHandVariables,
    cube_mass: float,
    cube_inertia: np.ndarray,
    grasp_stiffness: float,
    grasp_damping: float,
    joint_damping: np.ndarray,
) -> WholeHandStep:
    """The :class:`~handqp.wholehand_variables.WholeHandStep` of a command (cube
    inertia given in the cube frame, turned to the world by the command's rotation;
    where the command gives a ``cube_mass``, that mass and the inertia scaled by its
    ratio to ``cube_mass``; its ``friction`` where it gives one).

    Raises:
        InvalidInput: a field of the command is not finite or has the wrong shape, or
            its cube mass or friction is not a number > 0.
    """
    m = hand.n_fingers
    c = _vector(command.cube_position, (3,), "cube_position")
    rotation = _vector(command.cube_rotation, (3, 3), "cube_rotation")
    normals = _vector(command.contact_normals, (m, 3), "contact_normals")
    lengths = np.linalg.norm(normals, axis=1)
    if np.any(lengths < 1e-9):
        raise InvalidInput("contact_normals must be non-zero (one per finger)")
    normals = normals / lengths[:, None]
    squeeze = np.broadcast_to(np.asarray(command.squeeze, dtype=float), (m,)).copy()
    if not np.isfinite(squeeze).all():
        raise InvalidInput(f"squeeze must be finite [N], got {command.squeeze!r}")
    points = state.tip_positions + hand.tip_radius * normals
    check_plan_model(command.cube_mass, command.friction)
    if command.cube_mass is not None:
        cube_inertia = cube_inertia * (command.cube_mass / cube_mass)
        cube_mass = command.cube_mass
    return WholeHandStep(
        variables=variables,
        cube_position=c,
        cube_velocity=_vector(command.cube_velocity, (3,), "cube_velocity"),
        cube_angular_velocity=_vector(command.cube_angular_velocity, (3,), "cube_angular_velocity"),
        cube_mass=cube_mass,
        cube_inertia=rotation @ cube_inertia @ rotation.T,
        tip_bias=tip_bias_accelerations(hand, data, state.q, state.dq),
        contact_points=points,
        contact_normals=normals,
        grasp_matrix=grasp_matrix(points, c),
        tip_targets=_vector(command.tip_targets, (m, 3), "tip_targets"),
        acceleration_ref=_vector(command.acceleration, (3,), "acceleration"),
        angular_acceleration_ref=_vector(
            command.angular_acceleration, (3,), "angular_acceleration"
        ),
        squeeze=squeeze,
        grasp_stiffness=grasp_stiffness,
        grasp_damping=grasp_damping,
        joint_damping=joint_damping,
        friction=command.friction,
    )


def kernel_arguments(
    inner: WholeHandInnerMap, state: HandState, variables: WholeHandVariables, center,
    rotation, velocity, omega, normals, squeeze, acceleration, angular_acceleration,
    targets, tip_bias, body_inertia: np.ndarray | None = None, mass: float | None = None,
    friction: float | None = None,
) -> tuple:  # fmt: skip
    """The arguments of :func:`~handqp.solvers.wholehand_step.assemble_wholehand` for a
    step of ``inner``, the weights and settings read from its tasks and constraints now
    (the cube's inertia in its frame: ``body_inertia``, default ``inner.cube_inertia``
    scaled by ``mass / inner.cube_mass``; ``mass`` default ``inner.cube_mass``; the
    cone's slope at ``friction``, default the cone's own); the other arguments:
    :func:`command_arrays`' fields and the tips' dJ dq."""
    check_plan_model(mass, friction)
    task = inner.object_task
    active = task.weight > 0.0
    regularization = inner.regularization_task
    cone = inner.force_cone.cone
    cos, sin = cone.face_angles
    limits = inner.joint_limit.limits
    slope = cone.slope if friction is None else cone.slope_at(friction)
    if body_inertia is None:
        body_inertia = inner.cube_inertia
        if mass is not None:
            body_inertia = body_inertia * (mass / inner.cube_mass)
    return (
        variables.offsets, state.M, state.h + inner.joint_damping * state.dq,
        state.jacobian, state.q, state.dq, state.tip_positions, tip_bias,
        inner.hand.tip_radius, center, rotation, velocity, omega, normals, squeeze,
        acceleration, angular_acceleration, targets,
        inner.cube_mass if mass is None else mass, body_inertia,
        inner.cube_dynamics.gravity, inner.grasp_stiffness, inner.grasp_damping,
        task.weight if active else 0.0, task.angular_weight if active else 0.0,
        inner.squeeze_task.weight, regularization.weight,
        regularization.table_weight if regularization.weight > 0.0 else 0.0,
        cos, sin, slope, cone.f_min, cone.f_max,
        inner.force_cone.slack_index(inner.hand.n_fingers), inner.force_cone.slack_weight,
        *limits.constants, limits.group, inner.joint_limit.slack_index,
        inner.joint_limit.slack_weight, inner.torque_limit.tau_max,
    )  # fmt: skip


def check_plan_model(mass: object, friction: object) -> None:
    """Raise :class:`~handqp.errors.InvalidInput` unless the command's cube mass [kg]
    and friction coefficient are each None or a finite number > 0."""
    for name, value in (("cube_mass", mass), ("friction", friction)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise InvalidInput(f"{name} must be a number > 0 or None, got {value!r}")
        if not (np.isfinite(value) and value > 0):
            raise InvalidInput(f"{name} must be finite and > 0, got {value!r}")


def _array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """value as a float64 array of ``shape`` (its finiteness is checked in compiled code)."""
    array = value if type(value) is np.ndarray and value.dtype == np.float64 else (
        np.asarray(value, dtype=float)
    )  # fmt: skip
    if array.shape != shape:
        raise InvalidInput(f"{name} must be finite with shape {shape}, got {value!r:.80}")
    return array


def _vector(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.isfinite(array).all():
        raise InvalidInput(f"{name} must be finite with shape {shape}, got {value!r:.80}")
    return array
