r"""ObjectOuterLoop: the seed's outer loop, with an object-level carry while a grasp holds.

The approach phases (GoToInit .. Into) and the drop check are the
:class:`~handqp.control.outer_loop.OuterLoop`'s, unchanged. In MoveToGoal the command
becomes an :class:`~handqp.control.object_command.ObjectCommand` for the whole-hand
inner map: with the estimated cube centre c and velocity v_c
(:class:`~handqp.control.cube_estimator.CubeEstimator`) and the interpolated reference
x_ref (the outer loop's sub-goal), e = x_ref - c,

.. math::

    v_{des} = \mathrm{cap}(k_x e, v_{max}), \qquad
    a_{ref} = \mathrm{cap}\big(k_v (v_{des} - v_c) + k_i \textstyle\sum e \,\Delta t,
        a_{max}\big),

a PID in cube-acceleration units (unsaturated: k_p = k_v k_x [1/s^2], k_d = k_v [1/s])
whose caps bound the carry's speed and acceleration (cap(x, r): x scaled down to norm
r). The integral runs only within ``integral_zone`` of the reference (anti-windup) and
restarts when the goal moves. While the cube is more than ``integral_zone`` from the
goal horizontally, the reference is raised to ``clearance`` above the table. The
orientation is held at the grasp-time one R_0:

.. math:: \alpha_{ref} = \mathrm{cap}(k_R \log(R_0 R^T) - d_R \omega, \alpha_{max}),

(log: the rotation vector), and every finger is asked for the normal force
``squeeze``. The grasp-time tips and face normals, stored in the cube frame when the
grasp closes, are carried with the estimated pose (the inner map's grasp-holding
targets and contact normals). A :class:`~handqp.control.slip.SlipGuard` watches the
held grasp: during a slip it raises the squeeze and lowers v_max and a_max, and a large
drift ends the grasp at the next step for a fresh one.

The plan adapts to the cube it holds: a
:class:`~handqp.estimation.MassEstimator` gives the mass the command asks the inner
map to plan with (from the tip forces once the cube is off the table), a
:class:`~handqp.estimation.FrictionEstimator` the friction coefficient of the plan's
pyramids (lowered at each slip episode the guard starts while the cube is off the
table or asked up, recovering while the grasp sticks; the guard reads the forces' usage against
it too). With a lower coefficient the pyramids ask more normal force for the same
load. Optionally (``stall_time`` > 0), a grasp that holds but cannot carry (the cube
more than ``stall_distance`` from the reference, no 5 mm of progress for
``stall_time``) is ended for a fresh one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from handqp.checks import check_nonnegative
from handqp.control.command import CartesianCommand
from handqp.control.cube_estimator import CubeEstimator
from handqp.control.force_closure import friction_usage
from handqp.control.grasps import rotation_from_quaternion
from handqp.control.object_command import ObjectCommand
from handqp.control.outer_loop import OuterLoop
from handqp.control.slip import DEFAULT_SLIP, SlipGuard, SlipSettings
from handqp.control.stall import Stall
from handqp.errors import InvalidInput
from handqp.estimation.friction_estimator import (
    FrictionEstimator,
    FrictionSettings,
)
from handqp.estimation.mass_estimator import (
    MassEstimator,
    MassSettings,
)
from handqp.linalg import norm as _norm
from handqp.rrc.world import CUBE_HALF_SIZE, CUBE_MASS, TIP_CUBE_FRICTION

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.observation import Observation

__all__ = ["ObjectGains", "ObjectOuterLoop", "rotation_vector"]


@dataclass(frozen=True)
class ObjectGains:
    """Gains and caps of the object-level carry (see the module).

    Attributes:
        position_gain: k_x [1/s].
        max_speed: v_max [m/s].
        velocity_gain: k_v [1/s].
        integral_gain: k_i [1/s^3].
        integral_zone: the integral runs within this distance of the reference [m].
        max_acceleration: a_max [m/s^2].
        orientation_gain: k_R [1/s^2].
        orientation_damping: d_R [1/s].
        max_angular_acceleration: alpha_max [rad/s^2].
        squeeze: target normal force of each finger [N].
        clearance: while the reference is more than ``integral_zone`` away
            horizontally, its height is at least ``rest_height + clearance`` [m], so
            the cube is carried above the table instead of dragged along it.
        rest_height: the cube centre's height resting on the table [m].
        lift_margin: the cube is off the table when its centre is this far above
            ``rest_height``, and the carry asks it up when the reference is this far
            above the centre [m].
        stall_distance: a grasp whose cube stays farther than this from the
            reference [m] ...
        stall_time: ... without 5 mm of progress for this long is ended for a fresh
            one [s] (0: never, the default).
    """

    position_gain: float = 3.0
    max_speed: float = 0.2
    velocity_gain: float = 20.0
    integral_gain: float = 20.0
    integral_zone: float = 0.02
    max_acceleration: float = 2.0
    orientation_gain: float = 100.0
    orientation_damping: float = 20.0
    max_angular_acceleration: float = 50.0
    squeeze: float = 1.0
    clearance: float = 0.01
    rest_height: float = CUBE_HALF_SIZE
    lift_margin: float = 0.005
    stall_distance: float = 0.03
    stall_time: float = 0.0

    def __post_init__(self) -> None:
        for item in fields(self):
            check_nonnegative(item.name, getattr(self, item.name))


def _cap(x: np.ndarray, limit: float) -> np.ndarray:
    norm = _norm(x)
    return x * (limit / norm) if norm > limit else x


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle [rad]) of a rotation matrix (3, 3)."""
    cos = max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0)))
    angle = math.acos(cos)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return 0.5 * axis
    sin = math.sin(angle)
    if sin < 1e-6:  # a half turn: the axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        v = B[:, k] / math.sqrt(max(B[k, k], 1e-12))
        return angle * v / np.linalg.norm(v)
    return angle * axis / (2.0 * sin)


class ObjectOuterLoop(OuterLoop):
    r""":class:`OuterLoop` with the object-level carry in MoveToGoal (see the module).

    Args:
        object_gains: the carry's gains and caps.
        estimator: the cube state estimator (default: the official camera's 90-step
            delay).
        slip: the settings of the slip detection and answer
            (:class:`~handqp.control.slip.SlipGuard`), or None for none.
        mass_estimation: the settings of the online mass estimate, or None (the
            default) to plan with ``model_mass``.
        friction_estimation: the settings of the online friction estimate, or None
            (the default) to plan with ``model_friction``.
        model_mass: the model's cube mass [kg].
        model_friction: the model's tip-cube friction coefficient.
        **outer_options: arguments of :class:`~handqp.control.outer_loop.OuterLoop`.
    """

    def __init__(
        self,
        *args: object,
        object_gains: ObjectGains | None = None,
        estimator: CubeEstimator | None = None,
        slip: SlipSettings | None = DEFAULT_SLIP,
        mass_estimation: MassSettings | None = None,
        friction_estimation: FrictionSettings | None = None,
        model_mass: float = CUBE_MASS,
        model_friction: float = TIP_CUBE_FRICTION,
        **outer_options: object,
    ) -> None:
        super().__init__(*args, **outer_options)  # type: ignore[arg-type]
        self.object_gains = ObjectGains() if object_gains is None else object_gains
        if not isinstance(self.object_gains, ObjectGains):
            raise InvalidInput(f"object_gains must be ObjectGains, got {object_gains!r}")
        self.estimator = CubeEstimator() if estimator is None else estimator
        self.slip_guard = None if slip is None else SlipGuard(slip)
        """The :class:`~handqp.control.slip.SlipGuard` of the held grasp, or None."""
        self.mass_estimator = (
            None if mass_estimation is None else MassEstimator(model_mass, mass_estimation)
        )
        """The cube's :class:`~handqp.estimation.MassEstimator`, or None."""
        self.friction_estimator = (
            None
            if friction_estimation is None
            else FrictionEstimator(model_friction, friction_estimation)
        )
        """The grasp's :class:`~handqp.estimation.FrictionEstimator`, or None."""
        self._model_mass = float(model_mass)
        self._model_friction = float(model_friction)
        self._stall = Stall(self.object_gains.stall_time, 0.005)
        self.stall_releases = 0
        self._stall_release = False
        self._reset_carry()

    def _reset_carry(self) -> None:
        self._integral = np.zeros(3)
        self._integral_goal: np.ndarray | None = None
        self._local: tuple[np.ndarray, np.ndarray] | None = None  # tips, normals in cube frame
        self._hold_rotation = np.eye(3)
        self._t: float | None = None
        self._stall.reset()

    def reset(self, trajectory: object) -> None:
        """Start an episode (see :meth:`OuterLoop.reset`)."""
        super().reset(trajectory)  # type: ignore[arg-type]
        self.estimator.reset()
        if self.slip_guard is not None:
            self.slip_guard.reset()
        if self.mass_estimator is not None:
            self.mass_estimator.reset()
        if self.friction_estimator is not None:
            self.friction_estimator.reset()
        self.stall_releases = 0
        self._stall_release = False
        self._reset_carry()

    def episode_info(self) -> dict[str, object]:
        """The slip guard's counters (``slips``, ``slip_releases``; None without one),
        the grasps ended for a stall (``stall_releases``) and the last mass [kg] and
        friction estimates (``mass_estimate``, ``friction_estimate``; None without
        them)."""
        guard = self.slip_guard
        return {
            "slips": None if guard is None else guard.slips,
            "slip_releases": None if guard is None else guard.releases,
            "stall_releases": self.stall_releases,
            "mass_estimate": self.planning_mass,
            "friction_estimate": self.planning_friction,
        }

    @property
    def planning_mass(self) -> float | None:
        """The cube mass the carry asks the plan to take [kg] (None: the model's)."""
        return None if self.mass_estimator is None else self.mass_estimator.mass

    @property
    def planning_friction(self) -> float | None:
        """The friction coefficient the carry asks the plan to take (None: the model's)."""
        return None if self.friction_estimator is None else self.friction_estimator.friction

    def command(self, observation: Observation, state: HandState) -> CartesianCommand:
        """The fingertip command, or in MoveToGoal the object command (see the module)."""
        guard = self.slip_guard
        if guard is not None and guard.release:  # the last step's drift ends the grasp
            guard.release = False
            self.state_machine.release(float(observation.t))
        elif self._stall_release:  # the last step found the grasp stalled
            self._stall_release = False
            self.stall_releases += 1
            self.state_machine.release(float(observation.t))
        cartesian = super().command(observation, state)
        held = self.grasp_held
        tips = state.tip_positions
        velocities = state.tip_jacobians @ state.dq
        observed_rotation = rotation_from_quaternion(observation.cube_orientation)
        assert cartesian.cube_position is not None
        self.estimator.update(
            int(observation.step),
            cartesian.cube_position,
            observed_rotation,
            tips,
            velocities,
            held,
            captured_step=observation.cube_pose_step,
        )
        if not held:
            self._reset_carry()
            if guard is not None:
                guard.grasp_ended()
            if self.mass_estimator is not None:
                self.mass_estimator.grasp_ended()
            return cartesian
        est = self.estimator
        c, R = est.position, est.rotation
        t = float(observation.t)
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        if self._local is None:
            assert cartesian.contact_normals is not None
            self._local = ((tips - c) @ R, cartesian.contact_normals @ R)
            self._hold_rotation = R.copy()
        gains = self.object_gains
        goal = self.goal if self.goal is not None else c
        target = self.subgoal if self.subgoal is not None else goal
        if self._integral_goal is None or _norm(goal - self._integral_goal) > 0.01:
            self._integral = np.zeros(3)
            self._integral_goal = goal.copy()
            self._stall.reset()
        if _norm(goal[:2] - c[:2]) > gains.integral_zone:
            target = target.copy()
            target[2] = max(target[2], gains.rest_height + gains.clearance)
        error = target - c
        if _norm(error) < gains.integral_zone:
            self._integral = self._integral + error * dt
        local_tips, local_normals = self._local
        normals = local_normals @ R.T
        forces = observation.tip_forces
        off_table = c[2] > gains.rest_height + gains.lift_margin
        lifting = target[2] > c[2] + gains.lift_margin
        friction = self._model_friction
        if self.friction_estimator is not None:
            friction = self.friction_estimator.friction
        squeeze, scale = gains.squeeze, 1.0
        if guard is not None:
            episodes = guard.slips
            guard.update(t, est.slip, forces, normals, friction)
            # a slip of a cube the grasp carries or lifts (not one the table holds
            # still) shows the friction is lower than planned
            learn = off_table or lifting
            if guard.slips > episodes and learn and self.friction_estimator is not None:
                usage = np.inf if forces is None else friction_usage(forces, normals, 0.15)
                self.friction_estimator.slipped(usage)
            squeeze, scale = guard.squeeze(squeeze), guard.cap_scale()
        sticking = guard is None or not guard.active
        if self.friction_estimator is not None:
            self.friction_estimator.update(t, sticking)
        if self.mass_estimator is not None:
            # the tip forces carry the whole cube only off the table and sticking (a
            # sliding cube may lean on a finger's link)
            self.mass_estimator.update(t, forces, est.velocity, off_table and sticking, lifting)
        distance = _norm(error)
        if gains.stall_time > 0 and distance > gains.stall_distance:
            self._stall_release = self._stall.update(distance, t)
        else:
            self._stall.reset()
        v_des = _cap(gains.position_gain * error, scale * gains.max_speed)
        acceleration = _cap(
            gains.velocity_gain * (v_des - est.velocity) + gains.integral_gain * self._integral,
            scale * gains.max_acceleration,
        )
        angular = _cap(
            gains.orientation_gain * rotation_vector(self._hold_rotation @ R.T)
            - gains.orientation_damping * est.angular_velocity,
            gains.max_angular_acceleration,
        )
        return ObjectCommand(
            forces=cartesian.forces,
            phase=cartesian.phase,
            grasp_held=True,
            contact_points=cartesian.contact_points,
            contact_normals=normals,
            cube_position=c.copy(),
            tip_forces=cartesian.tip_forces,
            contact_torque=cartesian.contact_torque,
            cube_rotation=R.copy(),
            cube_velocity=est.velocity.copy(),
            cube_angular_velocity=est.angular_velocity.copy(),
            acceleration=acceleration,
            angular_acceleration=angular,
            squeeze=squeeze,
            tip_targets=c + local_tips @ R.T,
            cube_mass=self.planning_mass,
            friction=self.planning_friction,
        )
