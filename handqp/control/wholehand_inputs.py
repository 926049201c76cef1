"""The inputs of a held whole-hand step, read from an :class:`ObjectCommand`.

:func:`cube_inputs` gives the command's fields as the
:class:`~handqp.solvers.wholehand_step.CubeInputs` of the compiled step (their
finiteness is checked in compiled code); :func:`held_step` checks every field and builds
the :class:`~handqp.wholehand_variables.WholeHandStep` the task and constraint classes
read, with specific errors; :func:`step_of_inputs` builds the same step from inputs the
compiled step checks (for a user's terms beside it); :func:`tip_bias_accelerations` is
the tips' dJ dq (:func:`state_tip_bias`: the state's own where it has them).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from handqp.compiled import kernel
from handqp.control.object_command import ObjectCommand
from handqp.errors import InvalidInput
from handqp.hand_model import HandModel
from handqp.hand_state import HandState, frame_tip_bias
from handqp.solvers.wholehand_step import CubeInputs
from handqp.tasks.object_wrench_task import grasp_matrix, write_grasp_matrix
from handqp.wholehand_variables import WholeHandStep, WholeHandVariables

__all__ = [
    "check_plan_model",
    "command_layout_fields",
    "cube_inputs",
    "held_step",
    "state_tip_bias",
    "step_of_inputs",
    "tip_bias_accelerations",
]


def tip_bias_accelerations(hand: HandModel, data: pin.Data, q, dq) -> np.ndarray:
    r"""Each tip's acceleration at zero joint acceleration, :math:`\dot J_i \dot q`,
    world frame, shape (m, 3) [m/s^2] (the classical acceleration of the tip frame's
    origin, Pinocchio, LOCAL_WORLD_ALIGNED), by a forward pass of its own in ``data``
    (:func:`~handqp.hand_state.frame_tip_bias`)."""
    pin.forwardKinematics(hand.model, data, q, dq, np.zeros(hand.nv))
    return frame_tip_bias(hand, data)


def state_tip_bias(hand: HandModel, data: pin.Data, state: HandState) -> np.ndarray:
    """The state's :attr:`~handqp.hand_state.HandState.tip_bias` where it was computed
    with it (from the state's own Pinocchio pass), else :func:`tip_bias_accelerations`
    in ``data``: the same values, (m, 3) [m/s^2]."""
    tip_bias = state.tip_bias
    if tip_bias is None:
        return tip_bias_accelerations(hand, data, state.q, state.dq)
    return tip_bias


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


def cube_inputs(
    command: ObjectCommand,
    n_fingers: int,
    mass: float,
    body_inertia: np.ndarray,
    slope: float,
) -> CubeInputs:
    """The command's cube, contacts and references as float64 arrays of their shapes
    (not checked for finiteness), with the plan's cube ``mass`` [kg], ``body_inertia``
    (cube frame, (3, 3) [kg m^2]) and friction pyramid ``slope``.

    Raises:
        InvalidInput: a field has the wrong shape.
    """
    m = n_fingers
    squeeze = command.squeeze
    if isinstance(squeeze, (int, float)):
        squeeze_per_finger = np.array([float(squeeze)] * m)  # np.full's, cheaper
    else:
        squeeze_per_finger = np.broadcast_to(np.asarray(squeeze, dtype=float), (m,)).copy()
    vector, stack = (3,), (m, 3)
    return CubeInputs(  # positional: the fields in order
        _array(command.cube_position, vector, "cube_position"),
        _array(command.cube_rotation, (3, 3), "cube_rotation"),
        _array(command.cube_velocity, vector, "cube_velocity"),
        _array(command.cube_angular_velocity, vector, "cube_angular_velocity"),
        _array(command.contact_normals, stack, "contact_normals"),
        squeeze_per_finger,
        _array(command.acceleration, vector, "acceleration"),
        _array(command.angular_acceleration, vector, "angular_acceleration"),
        _array(command.tip_targets, stack, "tip_targets"),
        mass,
        body_inertia,
        slope,
    )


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
        tip_bias=state_tip_bias(hand, data, state),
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


@kernel
def step_geometry(
    tips: np.ndarray,
    normals: np.ndarray,
    radius: float,
    center: np.ndarray,
    rotation: np.ndarray,
    body_inertia: np.ndarray,
) -> tuple:
    """(unit normals (m, 3), contact points tip + radius * unit (m, 3) [m], grasp matrix
    (6, 3 m) about ``center``, the inertia R I_body R^T in the world (3, 3) [kg m^2])
    of the tip centres ``tips`` (m, 3), the face normals ``normals`` (m, 3, any non-zero
    length; a zero row gives a non-finite unit normal), the cube's ``rotation`` (cube
    frame to world) and its cube-frame ``body_inertia``."""
    m = tips.shape[0]
    unit = np.empty((m, 3))
    points = np.empty((m, 3))
    for i in range(m):
        length = np.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
        for k in range(3):
            unit[i, k] = normals[i, k] / length if length > 0.0 else np.nan
            points[i, k] = tips[i, k] + radius * unit[i, k]
    grasp = np.empty((6, 3 * m))
    write_grasp_matrix(points, center, grasp)
    return unit, points, grasp, rotation @ body_inertia @ rotation.T


def step_of_inputs(
    variables: WholeHandVariables,
    tip_positions: np.ndarray,
    tip_radius: float,
    cube: CubeInputs,
    tip_bias: np.ndarray,
    friction: float | None,
    grasp_stiffness: float,
    grasp_damping: float,
    joint_damping: np.ndarray,
) -> WholeHandStep:
    """The :class:`~handqp.wholehand_variables.WholeHandStep` of a held step's
    :class:`~handqp.solvers.wholehand_step.CubeInputs` (the plan's mass, inertia turned
    to the world by the cube's rotation), the tip centres (m, 3) [m] and their dJ dq
    ``tip_bias`` (m, 3) [m/s^2]: what a user's task or constraint reads beside the
    compiled step. Not checked (the compiled step checks the same inputs): a non-finite
    input gives a step with non-finite entries, not an error."""
    unit, points, grasp, inertia = step_geometry(
        tip_positions,
        cube.contact_normals,
        tip_radius,
        cube.position,
        cube.rotation,
        cube.body_inertia,
    )
    return WholeHandStep(
        variables=variables,
        cube_position=cube.position,
        cube_velocity=cube.velocity,
        cube_angular_velocity=cube.angular_velocity,
        cube_mass=cube.mass,
        cube_inertia=inertia,
        tip_bias=tip_bias,
        contact_points=points,
        contact_normals=unit,
        grasp_matrix=grasp,
        tip_targets=cube.tip_targets,
        acceleration_ref=cube.acceleration_ref,
        angular_acceleration_ref=cube.angular_acceleration_ref,
        squeeze=cube.squeeze,
        grasp_stiffness=grasp_stiffness,
        grasp_damping=grasp_damping,
        joint_damping=joint_damping,
        friction=friction,
    )


def check_plan_model(mass: object, friction: object) -> None:
    """Raise :class:`~handqp.errors.InvalidInput` unless the command's cube mass [kg]
    and friction coefficient are each None or a finite number > 0."""
    if mass is None and friction is None:
        return
    for name, value in (("cube_mass", mass), ("friction", friction)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise InvalidInput(f"{name} must be a number > 0 or None, got {value!r}")
        if not (np.isfinite(value) and value > 0):
            raise InvalidInput(f"{name} must be finite and > 0, got {value!r}")


_FLOAT64 = np.dtype(np.float64)
"""numpy's float64 dtype (the arrays numpy makes share it: an identity test first)."""


def _array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """value as a float64 array of ``shape`` (its finiteness is checked in compiled code)."""
    array = value
    if type(array) is not np.ndarray or array.dtype is not _FLOAT64:
        array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise InvalidInput(f"{name} must be finite with shape {shape}, got {value!r:.80}")
    return array


def _vector(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.isfinite(array).all():
        raise InvalidInput(f"{name} must be finite with shape {shape}, got {value!r:.80}")
    return array
