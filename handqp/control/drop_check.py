"""The drop check: the grasp carried with the cube, compared with the actual tips.

At grasp time the state machine stores the tips, contact points and normals in the
cube frame; at every held step :func:`carry_grasp` carries them to the world with the
cube pose and :func:`grasp_matches` compares the carried tips with the actual ones
(the seed's check: centroid within 7 cm, Frobenius norm within 0.10 by default, see
:class:`~handqp.control.phases.StateMachineConfig`).
"""

from __future__ import annotations

import numpy as np

from handqp.compiled import kernel

__all__ = ["carry_grasp", "grasp_in_cube_frame", "grasp_matches"]


def grasp_in_cube_frame(
    tips: np.ndarray,
    contact_normals: np.ndarray,
    tip_radius: float,
    cube: np.ndarray,
    rotation: np.ndarray,
) -> np.ndarray:
    """The grasp-time tips p, contact points p + r n and inward normals n, each (m, 3)
    world frame, stacked in the cube frame (3 m, 3): rows R^T (p - c), R^T (p + r n - c),
    R^T n for the cube centre c [m] and rotation R (cube to world)."""
    contacts = tips + tip_radius * contact_normals
    return np.concatenate(
        [
            (tips - cube) @ rotation,
            (contacts - cube) @ rotation,
            contact_normals @ rotation,
        ]
    )


@kernel
def carry_grasp(local: np.ndarray, cube: np.ndarray, rotation: np.ndarray, out: np.ndarray) -> None:
    """The grasp stored in the cube frame carried to the world, into ``out`` (3 m, 3).

    ``local`` stacks the grasp-time tips, contact points (both relative to the cube
    centre) and normals, each (m, 3), in the cube frame: rows ``R p + c`` for the
    points, ``R n`` for the normals.
    """
    rows = local.shape[0]
    m = rows // 3
    for i in range(rows):
        a, b, c = local[i, 0], local[i, 1], local[i, 2]
        for j in range(3):
            v = rotation[j, 0] * a + rotation[j, 1] * b + rotation[j, 2] * c
            out[i, j] = v + cube[j] if i < 2 * m else v


@kernel
def grasp_matches(
    tips: np.ndarray, expected: np.ndarray, centroid_tolerance: float, frobenius_tolerance: float
) -> bool:
    """The drop check: the tip centroids within ``centroid_tolerance`` and the (m, 3)
    difference within ``frobenius_tolerance`` (Frobenius norm) [m]."""
    m = tips.shape[0]
    c = np.zeros(3)
    total = 0.0
    for i in range(m):
        for j in range(3):
            d = expected[i, j] - tips[i, j]
            c[j] += d
            total += d * d
    c /= m
    if not np.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) < centroid_tolerance:
        return False
    return np.sqrt(total) < frobenius_tolerance
