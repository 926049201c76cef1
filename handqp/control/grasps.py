"""Grasps: where the fingertips go around the cube, phase by phase.

A grasp maps the cube pose to :class:`GraspTargets`: tip targets above the cube
(Align), the same targets lowered to the cube centre height (Lower), the contact
points on the cube faces with the faces' inward unit normals, and the fingertip centre
positions at contact (the contact point moved out by the tip radius along the face
normal). Fingers are ordered as the hand's (TriFinger: 0, 120, 240).

Geometry of the seed (``python/cpc/states/base_states.py`` of madan96/benchmark-rrc,
h = 0.0325 m the cube half size): the triangle grasp's above targets are
``c + h (1.6 cos a, 1.6 sin a, 2)`` at a = 90, -30, 210 deg (radius 5.2 cm, 6.5 cm
up); the three-jaw chuck's are ``c + h (0, 1.6, 2)``, ``c + h (0.15, -1.6, 2)``,
``c + h (-0.15, -1.6, 2)``: finger 0 on the +y face centre, fingers 120 and 240 on the
-y face, 4.9 mm (0.15 h) to the +x and -x side of its centre. The seed aims every
phase at fixed world directions (it ignores the cube's yaw); ``yaw_aware=True``
rotates the pattern about the vertical by the cube's yaw reduced to [-45, 45) deg,
so the tips meet the faces the pattern was designed for.

The contact model assumes the cube rests upright (one face up): the contacted faces
are vertical and their normals horizontal.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from handqp.checks import all_finite
from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.rrc.world import CUBE_HALF_SIZE

__all__ = [
    "Grasp",
    "GraspTargets",
    "PerimeterGrasp",
    "ThreeJawChuckGrasp",
    "TriangleGrasp",
    "TurnedGrasp",
    "cube_yaw",
    "rotation_from_quaternion",
]


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix (cube to world), shape (3, 3), of a quaternion (x, y, z, w).

    The quaternion is normalised; a non-finite or zero quaternion raises
    :class:`~handqp.errors.InvalidInput`.
    """
    q = np.asarray(quaternion, dtype=float)
    if q.shape != (4,) or not all_finite(q):
        raise InvalidInput(f"quaternion must be finite (x, y, z, w) of shape (4,), got {q!r}")
    return _rotation(q)


@kernel
def quaternion_rotation(q: np.ndarray, out: np.ndarray) -> bool:
    """Write the rotation matrix (cube to world) of the quaternion q = (x, y, z, w),
    normalised, into ``out`` (3, 3); False (nothing written) if ||q|| < 1e-12."""
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not norm >= 1e-12:
        return False
    x, y, z, w = q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - z * w)
    out[0, 2] = 2 * (x * z + y * w)
    out[1, 0] = 2 * (x * y + z * w)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - x * w)
    out[2, 0] = 2 * (x * z - y * w)
    out[2, 1] = 2 * (y * z + x * w)
    out[2, 2] = 1 - 2 * (x * x + y * y)
    return True


def _rotation(q: np.ndarray) -> np.ndarray:
    """:func:`rotation_from_quaternion` of a float array of shape (4,) already checked finite."""
    out = np.empty((3, 3))
    if not quaternion_rotation(q, out):
        raise InvalidInput("quaternion has zero norm; expected a unit quaternion (x, y, z, w)")
    return out


def cube_yaw(quaternion: np.ndarray) -> float:
    """Yaw of the cube's vertical faces, reduced to [-pi/4, pi/4) [rad].

    The cube is symmetric under quarter turns, so the yaw is defined modulo 90 deg.
    The body axis closest to the world vertical is taken as "up"; the yaw is the
    heading of the next body axis projected on the horizontal plane.
    """
    return _yaw_of_rotation(rotation_from_quaternion(quaternion))


def _yaw_of_rotation(rotation: np.ndarray) -> float:
    """:func:`cube_yaw` from the cube's rotation matrix."""
    up = int(np.argmax(np.abs(rotation[2])))
    side = rotation[:, (up + 1) % 3]
    yaw = math.atan2(side[1], side[0])
    quarter = math.pi / 2
    return (yaw + quarter / 2) % quarter - quarter / 2


def _rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _check_pose(cube_position: np.ndarray, cube_orientation: np.ndarray) -> np.ndarray:
    position = np.asarray(cube_position, dtype=float)
    if position.shape != (3,) or not np.all(np.isfinite(position)):
        raise InvalidInput(f"cube_position must be finite, shape (3,) [m], got {position!r}")
    rotation_from_quaternion(cube_orientation)  # validates
    return position


@dataclass(frozen=True)
class GraspTargets:
    """Fingertip targets of one grasp for one cube pose, world frame.

    Attributes:
        above: tip targets above the cube (Align phase), shape (m, 3) [m].
        lowered: the above targets lowered to the cube centre height (Lower phase),
            shape (m, 3) [m].
        contact_points: points on the cube faces the tips touch, shape (m, 3) [m].
        contact_normals: inward unit normals of the touched faces (from the tip into
            the cube), shape (m, 3).
        tip_targets: fingertip centres at contact,
            ``contact_points - tip_radius * contact_normals``, shape (m, 3) [m].
        name: the grasp that produced them ("triangle", "three_jaw_chuck").
    """

    above: np.ndarray
    lowered: np.ndarray
    contact_points: np.ndarray
    contact_normals: np.ndarray
    tip_targets: np.ndarray
    name: str


class Grasp(ABC):
    """A grasp pattern for a cube: :meth:`targets` turns a cube pose into targets.

    Subclasses describe the pattern in the cube's yaw frame (x, y horizontal, origin
    at the cube centre) by implementing :meth:`_pattern`; the base class rotates it by
    the yaw (when ``yaw_aware``) and moves it to the cube.

    Args:
        yaw_aware: rotate the pattern with the cube's yaw (mod 90 deg); False is the
            seed's behaviour (fixed world directions).
        half_size: cube half size [m].
        tip_radius: the hand's fingertip radius [m], ``hand.tip_radius``.
    """

    name: str = "grasp"
    n_fingers: int = 3

    def __init__(
        self,
        yaw_aware: bool = False,
        half_size: float = CUBE_HALF_SIZE,
        *,
        tip_radius: float,
    ) -> None:
        if not isinstance(yaw_aware, bool):
            raise InvalidInput(f"yaw_aware must be a bool, got {yaw_aware!r}")
        if not isinstance(half_size, (int, float)) or not 0 < half_size < math.inf:
            raise InvalidInput(f"half_size must be a finite number > 0 [m], got {half_size!r}")
        if not isinstance(tip_radius, (int, float)) or not 0 <= tip_radius < math.inf:
            raise InvalidInput(f"tip_radius must be a finite number >= 0 [m], got {tip_radius!r}")
        self.yaw_aware = yaw_aware
        self.half_size = float(half_size)
        self.tip_radius = float(tip_radius)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(yaw_aware={self.yaw_aware})"

    @abstractmethod
    def _pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (above offsets, contact offsets, outward face normals), each (m, 3).

        Offsets are from the cube centre in the cube's yaw frame [m]; normals are
        horizontal unit vectors pointing out of the touched faces.
        """

    def choose(self, cube_position: np.ndarray, cube_orientation: np.ndarray) -> Grasp:
        """The concrete grasp to use for this cube pose (itself; see PerimeterGrasp)."""
        _check_pose(cube_position, cube_orientation)
        return self

    def targets(self, cube_position: np.ndarray, cube_orientation: np.ndarray) -> GraspTargets:
        """Targets for the cube at ``cube_position`` [m] with quaternion (x, y, z, w)."""
        centre = _check_pose(cube_position, cube_orientation)
        return self._targets(centre, rotation_from_quaternion(cube_orientation))

    def _targets(self, centre: np.ndarray, cube_rotation: np.ndarray) -> GraspTargets:
        """:meth:`targets` for a checked cube centre and the cube's rotation matrix.

        The grasp state machine calls this once per step with the rotation it already
        computed; subclasses that change :meth:`targets` override this method.
        """
        if self.yaw_aware:
            offsets = self._offsets(_rotation_z(_yaw_of_rotation(cube_rotation)))
        else:
            # fixed world directions: the rotated pattern is the same at every step
            # (a grasp's geometry is fixed at construction), so it is computed once
            cached = self.__dict__.get("_fixed_offsets")
            if cached is None:
                cached = self.__dict__["_fixed_offsets"] = self._offsets(_rotation_z(0.0))
            offsets = cached
        above, lowered, contact, normals, tip_offsets = offsets
        contact_world = centre + contact
        return GraspTargets(
            above=centre + above,
            lowered=centre + lowered,
            contact_points=contact_world,
            contact_normals=normals.copy(),
            tip_targets=contact_world - tip_offsets,
            name=self.name,
        )

    def _offsets(
        self, rotation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The pattern turned by ``rotation`` (about the vertical): above, lowered and
        contact offsets from the cube centre [m], inward face normals, and the tip
        offsets ``tip_radius * normals`` [m], each (m, 3)."""
        above, contact, outward = self._pattern()
        lowered = above.copy()
        lowered[:, 2] = 0.0
        normals = 0.0 - outward @ rotation.T  # 0.0 - avoids signed zeros
        return (
            above @ rotation.T,
            lowered @ rotation.T,
            contact @ rotation.T,
            normals,
            self.tip_radius * normals,
        )


class TriangleGrasp(Grasp):
    """The seed's triangle grasp (RRC 2020 and the RRC 2021 real-robot entry).

    Tips start 1.6 h from the cube axis at 90, -30 and 210 deg (fingers 0, 120, 240)
    and 2 h above the centre (h the half size), are lowered to the centre height and
    pushed toward the centre. Along those lines finger 0 meets the +y face at its
    centre, finger 120 the +x face and finger 240 the -x face, both off centre (at
    y = -(h + r) tan 30 deg): the contact is where the tip sphere moving toward the
    cube centre first touches the face plane.
    """

    name = "triangle"
    angles_deg: tuple[float, float, float] = (90.0, -30.0, 210.0)
    radius_factor: float = 1.6
    height_factor: float = 2.0

    def _pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, r = self.half_size, self.tip_radius
        above = np.empty((3, 3))
        contact = np.empty((3, 3))
        outward = np.zeros((3, 3))
        for i, angle in enumerate(np.radians(self.angles_deg)):
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            above[i] = h * (self.radius_factor * direction)
            above[i, 2] = h * self.height_factor
            axis = 0 if abs(direction[0]) >= abs(direction[1]) else 1
            outward[i, axis] = math.copysign(1.0, direction[axis])
            # tip centre on the approach line when its distance to the face plane is r
            touch = (h + r) / abs(direction[axis]) * direction
            contact[i] = touch - r * outward[i]
        return above, contact, outward


class ThreeJawChuckGrasp(Grasp):
    """The seed's three-jaw chuck grasp (its best grasp in simulation).

    Finger 0 (the "thumb", whose workspace is on the +y side) on the +y face centre,
    fingers 120 and 240 on the -y face at +offset and -offset along x (finger 240's
    base is on the -x side). Above targets at 1.6 h from the face plane's parallel
    through the centre and 2 h up, as in the seed.

    Args:
        offset: x offset of the two -y contacts from the face centre [m]
            (0.15 h = 4.875 mm in the seed).
        yaw_aware, half_size, tip_radius: see :class:`Grasp`.
    """

    name = "three_jaw_chuck"

    def __init__(
        self,
        yaw_aware: bool = False,
        offset: float | None = None,
        half_size: float = CUBE_HALF_SIZE,
        *,
        tip_radius: float,
    ) -> None:
        super().__init__(yaw_aware=yaw_aware, half_size=half_size, tip_radius=tip_radius)
        offset = 0.15 * self.half_size if offset is None else offset
        if not isinstance(offset, (int, float)) or not 0 <= offset < self.half_size:
            raise InvalidInput(f"offset must be in [0, half_size) [m], got {offset!r}")
        self.offset = float(offset)

    def _pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, d = self.half_size, self.offset
        above = h * np.array([[0.0, 1.6, 2.0], [0.0, -1.6, 2.0], [0.0, -1.6, 2.0]])
        above[1, 0], above[2, 0] = d, -d
        contact = np.array([[0.0, h, 0.0], [d, -h, 0.0], [-d, -h, 0.0]])
        outward = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, -1.0, 0.0]])
        return above, contact, outward


class PerimeterGrasp(Grasp):
    """Use ``inner`` near the arena centre and ``outer`` beyond ``radius``.

    The seed's pre-stage variant: the chuck fails to regrasp a cube near the arena
    perimeter, the triangle grasp does better there. The choice is made from the cube's
    horizontal distance to the arena centre, ``hypot(x, y) > radius`` selecting
    ``outer``. Call :meth:`choose` once when a grasp starts (the state machine does)
    so the grasp does not flip while the cube moves; :meth:`targets` chooses anew.

    Args:
        inner: grasp used within ``radius`` (e.g. ThreeJawChuckGrasp()).
        outer: grasp used beyond it (default: a :class:`TriangleGrasp` with inner's
            tip radius).
        radius: switching distance from the arena centre [m].
    """

    name = "perimeter"

    def __init__(self, inner: Grasp, outer: Grasp | None = None, radius: float = 0.12) -> None:
        if not isinstance(inner, Grasp) or not (outer is None or isinstance(outer, Grasp)):
            raise InvalidInput("inner and outer must be Grasp instances")
        if outer is None:
            outer = TriangleGrasp(tip_radius=inner.tip_radius)
        if outer.tip_radius != inner.tip_radius:
            raise InvalidInput(
                f"inner and outer grasps differ in tip_radius ({inner.tip_radius} m, "
                f"{outer.tip_radius} m); both are the hand's"
            )
        if not isinstance(radius, (int, float)) or not math.isfinite(radius) or radius < 0:
            raise InvalidInput(f"radius must be a finite number >= 0 [m], got {radius!r}")
        self.inner = inner
        self.outer = outer
        self.radius = float(radius)
        self.yaw_aware = inner.yaw_aware
        self.half_size = inner.half_size
        self.tip_radius = inner.tip_radius

    def __repr__(self) -> str:
        return f"PerimeterGrasp(inner={self.inner!r}, outer={self.outer!r}, radius={self.radius})"

    def _pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError("PerimeterGrasp delegates to inner or outer")

    def choose(self, cube_position: np.ndarray, cube_orientation: np.ndarray) -> Grasp:
        """``outer.choose(...)`` if the cube is beyond ``radius``, else ``inner.choose``."""
        position = _check_pose(cube_position, cube_orientation)
        chosen = self.outer if math.hypot(position[0], position[1]) > self.radius else self.inner
        return chosen.choose(position, cube_orientation)

    def targets(self, cube_position: np.ndarray, cube_orientation: np.ndarray) -> GraspTargets:
        """Targets of the grasp :meth:`choose` picks for this pose."""
        return self.choose(cube_position, cube_orientation).targets(cube_position, cube_orientation)

    def _targets(self, centre: np.ndarray, cube_rotation: np.ndarray) -> GraspTargets:
        chosen = self.outer if math.hypot(centre[0], centre[1]) > self.radius else self.inner
        return chosen._targets(centre, cube_rotation)


class TurnedGrasp(Grasp):
    """``base``'s pattern turned about the vertical by ``angle``: the same contacts on
    other faces (the grasp state machine plans a turned grasp after a failed attempt).

    Args:
        base: a grasp with a pattern (not a :class:`PerimeterGrasp`; turn the grasp its
            ``choose`` returns).
        angle: turn about the vertical, counter-clockwise seen from above [rad].
    """

    def __init__(self, base: Grasp, angle: float) -> None:
        if not isinstance(base, Grasp) or isinstance(base, PerimeterGrasp):
            raise InvalidInput(f"base must be a Grasp with a pattern, got {base!r}")
        if not isinstance(angle, (int, float)) or not math.isfinite(angle):
            raise InvalidInput(f"angle must be a finite number [rad], got {angle!r}")
        self.base = base
        self.angle = float(angle)
        self.name = base.name
        self.n_fingers = base.n_fingers
        self.yaw_aware = base.yaw_aware
        self.half_size = base.half_size
        self.tip_radius = base.tip_radius

    def __repr__(self) -> str:
        return f"TurnedGrasp({self.base!r}, angle={self.angle})"

    def _pattern(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        turn = _rotation_z(self.angle).T
        above, contact, outward = self.base._pattern()
        return above @ turn, contact @ turn, outward @ turn
