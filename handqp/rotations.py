"""Rotations: quaternions (x, y, z, w), rotation matrices and rotation vectors.

A rotation matrix maps a body's frame to the world; a quaternion is (x, y, z, w), the
order of the RRC's cube pose; a rotation vector is the axis times the angle [rad].
"""

from __future__ import annotations

import math

import numpy as np

from handqp.checks import all_finite
from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import norm

__all__ = [
    "quaternion_from_rotation_vector",
    "quaternion_multiply",
    "quaternion_rotation",
    "rotation_from_quaternion",
    "rotation_matrix",
    "rotation_vector",
    "rotation_z",
]


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix (cube to world), shape (3, 3), of a quaternion (x, y, z, w).

    The quaternion is normalised; a non-finite or zero quaternion raises
    :class:`~handqp.errors.InvalidInput`.
    """
    q = np.asarray(quaternion, dtype=float)
    if q.shape != (4,) or not all_finite(q):
        raise InvalidInput(f"quaternion must be finite (x, y, z, w) of shape (4,), got {q!r}")
    return rotation_matrix(q)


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


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """:func:`rotation_from_quaternion` of a float array of shape (4,) already checked finite."""
    out = np.empty((3, 3))
    if not quaternion_rotation(q, out):
        raise InvalidInput("quaternion has zero norm; expected a unit quaternion (x, y, z, w)")
    return out


def rotation_z(angle: float) -> np.ndarray:
    """The rotation about the world vertical by ``angle`` [rad], (3, 3)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@kernel
def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle [rad]) of a rotation matrix (3, 3)."""
    trace = 0.0 + R[0, 0] + R[1, 1] + R[2, 2]  # np.trace's sum, in its order
    cos = 0.5 * (trace - 1.0)
    cos = cos if cos < 1.0 else 1.0  # min(1.0, cos), NaN to 1
    cos = cos if cos > -1.0 else -1.0  # max(-1.0, cos)
    angle = math.acos(cos)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return 0.5 * axis
    sin = math.sin(angle)
    if sin < 1e-6:  # a half turn: the axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        k = 0  # np.argmax of the diagonal: the first largest, the first NaN
        for i in range(1, 3):
            if not math.isnan(B[k, k]) and (B[i, i] > B[k, k] or math.isnan(B[i, i])):
                k = i
        largest = B[k, k] if not 1e-12 > B[k, k] else 1e-12  # max(B[k, k], 1e-12)
        v = B[:, k] / math.sqrt(largest)
        return angle * v / norm(v)
    return angle * axis / (2.0 * sin)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quaternion_from_rotation_vector(v: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of the rotation by ``|v|`` [rad] about ``v``."""
    angle = float(np.sqrt(v @ v))
    if angle < 1e-12:
        return np.array([0.5 * v[0], 0.5 * v[1], 0.5 * v[2], 1.0]) / math.sqrt(
            1.0 + 0.25 * angle * angle
        )
    s = math.sin(0.5 * angle) / angle
    return np.array([s * v[0], s * v[1], s * v[2], math.cos(0.5 * angle)])
