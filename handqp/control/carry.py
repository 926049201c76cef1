r"""CarryLaw: the object-level carry of a held cube, a PID in cube-acceleration units.

With the estimated cube centre c, orientation R, velocity v_c and angular velocity
omega, and the interpolated reference x_ref (the outer loop's sub-goal), e = x_ref - c,

.. math::

    v_{des} = \mathrm{cap}(k_x e, s\, v_{max}), \qquad
    a_{ref} = \mathrm{cap}\big(k_v (v_{des} - v_c) + k_i \textstyle\sum e \,\Delta t,
        s\, a_{max}\big),

(unsaturated: k_p = k_v k_x [1/s^2], k_d = k_v [1/s]; cap(x, r): x scaled down to norm
r; s in (0, 1] the slip guard's scale of the caps). The integral runs only within
``integral_zone`` of the reference (anti-windup) and restarts when the goal moves.
While the cube is more than ``integral_zone`` from the goal horizontally, the reference
is raised to ``clearance`` above the table. The orientation is held at the grasp-time
one R_0:

.. math:: \alpha_{ref} = \mathrm{cap}(k_R \log(R_0 R^T) - d_R \omega, \alpha_{max}),

(log: the rotation vector). The grasp-time tips and face normals, stored in the cube
frame when the grasp closes, are carried with the estimated pose: the inner map's
grasp-holding targets and contact normals.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from handqp.checks import check_nonnegative
from handqp.compiled import kernel
from handqp.control.stall import Stall
from handqp.linalg import norm
from handqp.rotations import rotation_vector
from handqp.rrc.world import CUBE_HALF_SIZE

__all__ = ["CarryLaw", "ObjectGains"]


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


@kernel
def _cap(x: np.ndarray, limit: float) -> np.ndarray:
    """cap(x, limit): x scaled down to norm ``limit`` where its norm exceeds it."""
    size = norm(x)
    return x * (limit / size) if size > limit else x


@kernel
def _reference(
    position: np.ndarray,
    goal: np.ndarray,
    target: np.ndarray,
    integral: np.ndarray,
    integral_goal: np.ndarray,
    fresh: bool,
    dt: float,
    zone: float,
    floor: float,
) -> tuple:
    """(x_ref, e = x_ref - c [m], ||e|| [m], whether the integral restarted) of the
    cube centre c ``position``, the trajectory's ``goal`` and the interpolated
    ``target``; ``integral`` (the integral of e [m s]) and ``integral_goal`` (the goal
    it runs for) are updated in place: restarted when ``fresh`` or the goal moved more
    than 1 cm, then advanced by e ``dt`` within ``zone`` [m] of the reference; x_ref is
    raised to the height ``floor`` [m] while the cube is more than ``zone`` from the
    goal horizontally."""
    restart = fresh or norm(goal - integral_goal) > 0.01
    if restart:
        for k in range(3):
            integral[k] = 0.0
            integral_goal[k] = goal[k]
    if norm(goal[:2] - position[:2]) > zone:
        target = target.copy()
        if floor > target[2]:  # max(target[2], floor)
            target[2] = floor
    error = target - position
    distance = norm(error)
    if distance < zone:
        step = error * dt
        for k in range(3):
            integral[k] = integral[k] + step[k]
    return target, error, distance, restart


@kernel
def _accelerations(
    error: np.ndarray,
    velocity: np.ndarray,
    R: np.ndarray,
    angular_velocity: np.ndarray,
    hold_rotation: np.ndarray,
    integral: np.ndarray,
    scale: float,
    gains: np.ndarray,
) -> tuple:
    """(a_ref [m/s^2], alpha_ref [rad/s^2]) of the module's laws; ``gains``: k_x,
    v_max, k_v, k_i, a_max, k_R, d_R, alpha_max (:func:`_law_gains`)."""
    v_des = _cap(gains[0] * error, scale * gains[1])
    acceleration = _cap(gains[2] * (v_des - velocity) + gains[3] * integral, scale * gains[4])
    angular = _cap(
        gains[5] * rotation_vector(hold_rotation @ R.T) - gains[6] * angular_velocity, gains[7]
    )
    return acceleration, angular


@kernel
def _carried(local: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Cube-frame rows (m, 3) turned to the world by R: ``local @ R.T``."""
    return local @ R.T


@kernel
def _carried_points(local: np.ndarray, position: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Cube-frame points (m, 3) carried to the world with the pose (position [m], R):
    ``position + local @ R.T`` [m]."""
    return position + local @ R.T


def _law_gains(gains: ObjectGains) -> np.ndarray:
    """The gains :func:`_accelerations` reads, in its order."""
    return np.array(
        [
            gains.position_gain,
            gains.max_speed,
            gains.velocity_gain,
            gains.integral_gain,
            gains.max_acceleration,
            gains.orientation_gain,
            gains.orientation_damping,
            gains.max_angular_acceleration,
        ],
        dtype=float,
    )


class CarryLaw:
    """The carry of one held grasp (see the module): its integral, the grasp in the
    cube frame, the grasp-time orientation and whether the carry has stalled.

    Per held step: :meth:`hold` (stores the grasp at its first step), :meth:`advance`
    (the reference and its error, the integral, the stall), then :meth:`accelerations`;
    :meth:`reset` when the grasp ends.

    Args:
        gains: the carry's gains and caps.
    """

    def __init__(self, gains: ObjectGains) -> None:
        self.gains = gains
        self._gains = _law_gains(gains)
        self._floor = gains.rest_height + gains.clearance
        self._stall = Stall(gains.stall_time, 0.005)
        self.stalled = False
        """Whether the last :meth:`advance` found the carry stalled: the cube more than
        ``stall_distance`` from the reference without progress for ``stall_time``."""
        self.reset()

    def reset(self) -> None:
        """Forget the grasp (it ended)."""
        self._integral = np.zeros(3)
        self._integral_goal = np.zeros(3)
        self._fresh = True  # no integral goal yet
        self._local: tuple[np.ndarray, np.ndarray] | None = None  # tips, normals in cube frame
        self._hold_rotation = np.eye(3)
        self._t: float | None = None
        self._stall.reset()

    def hold(
        self, tips: np.ndarray, contact_normals: np.ndarray, position: np.ndarray, R: np.ndarray
    ) -> None:
        """Store the grasp in the cube frame, once per grasp: the tip centres (m, 3) [m]
        and inward face normals (m, 3) with the cube's centre [m] and orientation (3, 3)
        at the grasp's first held step."""
        if self._local is None:
            self._local = ((tips - position) @ R, contact_normals @ R)
            self._hold_rotation = R.copy()

    def contact_normals(self, R: np.ndarray) -> np.ndarray:
        """The grasp's face normals carried with the cube orientation R, (m, 3)."""
        assert self._local is not None, "hold() first"
        return _carried(self._local[1], R)

    def tip_targets(self, position: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The grasp-time tip centres carried with the cube pose, (m, 3) [m]."""
        assert self._local is not None, "hold() first"
        return _carried_points(self._local[0], position, R)

    def advance(
        self, t: float, position: np.ndarray, goal: np.ndarray, subgoal: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The step's reference x_ref and its error e = x_ref - c [m], at time ``t``
        [s] with the cube centre ``position``, the trajectory's ``goal`` and the
        interpolator's ``subgoal`` (None: the goal); the integral of e and the stall
        advance by the time since the last step."""
        gains = self.gains
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        target, error, distance, restart = _reference(
            position,
            goal,
            subgoal if subgoal is not None else goal,
            self._integral,
            self._integral_goal,
            self._fresh,
            dt,
            gains.integral_zone,
            self._floor,
        )
        self._fresh = False
        if restart:
            self._stall.reset()
        if gains.stall_time > 0 and distance > gains.stall_distance:
            self.stalled = self._stall.update(distance, t)
        else:
            self.stalled = False
            self._stall.reset()
        return target, error

    def accelerations(
        self,
        error: np.ndarray,
        velocity: np.ndarray,
        R: np.ndarray,
        angular_velocity: np.ndarray,
        scale: float = 1.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(a_ref [m/s^2], alpha_ref [rad/s^2]) of the error of :meth:`advance`, the
        cube's velocity [m/s], orientation and angular velocity [rad/s], with the
        speed and acceleration caps times ``scale``."""
        return _accelerations(
            error,
            velocity,
            R,
            angular_velocity,
            self._hold_rotation,
            self._integral,
            scale,
            self._gains,
        )
