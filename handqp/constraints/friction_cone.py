r"""FrictionCone: keep each grasp contact force in an inscribed friction pyramid."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.errors import InvalidInput
from handqp.rrc.world import TIP_CUBE_FRICTION

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = [
    "FrictionCone",
    "add_friction_rows",
    "pyramid_row",
    "pyramid_rows",
    "tangent_basis",
]


def tangent_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents t1, t2 with (t1, t2, n) orthonormal and right-handed, per row.

    Branch-free construction of Duff et al. (2017, "Building an orthonormal basis,
    revisited"), row by row in compiled code.

    Args:
        normals: unit normals, shape (3,) or (k, 3).

    Returns:
        t1, t2 of the same shape.
    """
    n = np.asarray(normals, dtype=float)
    single = n.ndim == 1
    n = np.atleast_2d(n)
    n = n / np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
    basis = _tangents(np.ascontiguousarray(n))
    if single:
        return basis[0, 0], basis[1, 0]
    return basis[0], basis[1]


@kernel(error_model="numpy")
def _duff_tangents(x: float, y: float, z: float) -> tuple:
    """t1 and t2 of the unit normal (x, y, z) (Duff et al. 2017), as two 3-tuples."""
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return (1.0 + sign * x * x * a, sign * b, -sign * x), (b, sign + y * y * a, -y)


@kernel(error_model="numpy")
def _tangents(n: np.ndarray) -> np.ndarray:
    """t1 and t2 of unit normals n (k, 3), stacked as shape (2, k, 3)."""
    basis = np.empty((2, n.shape[0], 3))
    for i in range(n.shape[0]):
        t1, t2 = _duff_tangents(n[i, 0], n[i, 1], n[i, 2])
        for a in range(3):
            basis[0, i, a] = t1[a]
            basis[1, i, a] = t2[a]
    return basis


@kernel(error_model="numpy")
def pyramid_row(
    r: int, x: float, y: float, z: float, cos: np.ndarray, sin: np.ndarray, slope: float
) -> tuple:
    """Row r of a contact's force rows C (n_faces + 2 rows, on f): the faces
    d_r - mu' n for r < n_faces, then -n and n, for the normal (x, y, z) (any non-zero
    length; normalised here). Returns the row's three entries."""
    length = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / length, y / length, z / length
    n_faces = cos.shape[0]
    if r == n_faces:
        return -x, -y, -z
    if r == n_faces + 1:
        return x, y, z
    (t1x, t1y, t1z), (t2x, t2y, t2z) = _duff_tangents(x, y, z)
    c, s = cos[r], sin[r]
    return (
        (c * t1x + s * t2x) - slope * x,
        (c * t1y + s * t2y) - slope * y,
        (c * t1z + s * t2z) - slope * z,
    )


@kernel(error_model="numpy")
def pyramid_rows(
    normals: np.ndarray, cos: np.ndarray, sin: np.ndarray, slope: float, out: np.ndarray
) -> None:
    """FrictionCone's rows on the tip force of each contact, written into ``out``.

    Args:
        normals: contact normals (k, 3), any non-zero length (normalised here).
        cos, sin: cos and sin of the face angles 2 pi j / n_faces (n_faces,).
        slope: the pyramid's slope mu'.
        out: (k, n_faces + 2, 3): per contact the faces d_j - mu' n, then -n and n.
    """
    for i in range(normals.shape[0]):
        for r in range(cos.shape[0] + 2):
            out[i, r, 0], out[i, r, 1], out[i, r, 2] = pyramid_row(
                r, normals[i, 0], normals[i, 1], normals[i, 2], cos, sin, slope
            )


@kernel(error_model="numpy")
def add_friction_rows(
    normals: np.ndarray,
    contact: int,
    D: np.ndarray,
    d_row: int,
    cos: np.ndarray,
    sin: np.ndarray,
    slope: float,
    f_min: float,
    f_max: float,
    G: np.ndarray,
    h: np.ndarray,
    g_row: int,
) -> None:
    """The rows C D_c u <= b of one contact, into G[g_row:g_row + n_faces + 2, :nv] and
    h: C from :func:`pyramid_row` for the normal ``normals[contact]``, D_c =
    D[d_row:d_row + 3] (the contact map's rows of that finger), b = (0 .. 0, -f_min,
    f_max)."""
    x, y, z = normals[contact, 0], normals[contact, 1], normals[contact, 2]
    n_faces = cos.shape[0]
    for r in range(n_faces + 2):
        c0, c1, c2 = pyramid_row(r, x, y, z, cos, sin, slope)
        for j in range(D.shape[1]):
            G[g_row + r, j] = c0 * D[d_row, j] + c1 * D[d_row + 1, j] + c2 * D[d_row + 2, j]
        h[g_row + r] = 0.0
    h[g_row + n_faces] = -f_min
    h[g_row + n_faces + 1] = f_max


class FrictionCone(Constraint):
    r"""Friction pyramid and normal-force bounds on the tip forces f_i = D_i u_i.

    For each finger in contact with inward unit normal n_i and k face directions
    :math:`d_j = \cos(2\pi j/k) t_1 + \sin(2\pi j/k) t_2`:

    .. math::

        d_j \cdot f_i \le \mu' \, n_i \cdot f_i, \quad j = 1..k, \qquad
        f_{min} \le n_i \cdot f_i \le f_{max},

    with :math:`\mu' = \text{margin} \cdot \mu \cos(\pi / k)`, the pyramid inscribed in
    the cone :math:`\|f_t\| \le \mu f_n` (margin < 1 shrinks it further). f_min > 0
    keeps the grasp closed (force-closure maintenance). Active only while
    ``command.grasp_held`` and a contact map with normals is given. The rows are soft
    (the squeeze can conflict with the torque limits): one slack per finger, in [N].

    Args:
        friction: Coulomb friction coefficient mu (1.0, the RRC cube).
        n_faces: number of pyramid faces k >= 3.
        f_min: minimum normal force [N]; 0.3 N: with mu = 1, three fingers at f_min
            carry about the 0.92 N weight of the 94 g cube.
        f_max: maximum normal force [N]; 5 N is above what the TriFingerPro's
            0.397 N m can push, so it only guards against runaway squeezing.
        margin: extra factor in (0, 1] on the pyramid's slope.
        soft: whether the rows get slack (default True).
        slack_weight: penalty on the slack [1/N^2].
    """

    def __init__(
        self,
        friction: float = TIP_CUBE_FRICTION,
        n_faces: int = 4,
        f_min: float = 0.3,
        f_max: float = 5.0,
        margin: float = 1.0,
        soft: bool = True,
        slack_weight: float = 1e5,
    ) -> None:
        super().__init__(soft=soft, slack_weight=slack_weight)
        if not np.isfinite(friction) or friction <= 0:
            raise InvalidInput(f"friction must be finite and > 0, got {friction}")
        if int(n_faces) != n_faces or n_faces < 3:
            raise InvalidInput(f"n_faces must be an integer >= 3, got {n_faces}")
        if not (np.isfinite(f_min) and np.isfinite(f_max)) or not 0 <= f_min <= f_max:
            raise InvalidInput(f"need 0 <= f_min <= f_max (finite) [N], got {f_min}, {f_max}")
        if not 0 < margin <= 1:
            raise InvalidInput(f"margin must be in (0, 1], got {margin}")
        self.friction = float(friction)
        self.n_faces = int(n_faces)
        self.f_min = float(f_min)
        self.f_max = float(f_max)
        self.margin = float(margin)
        self._faces: tuple[int, np.ndarray, np.ndarray] = (0, np.zeros(0), np.zeros(0))
        self._inscribed: tuple[int, float] = (0, 1.0)  # (n_faces, cos(pi / n_faces))
        self._cache: tuple[tuple, np.ndarray, np.ndarray] | None = None

    @property
    def slope(self) -> float:
        """mu' = margin * mu * cos(pi / k), the inscribed pyramid's slope."""
        return self.slope_at(self.friction)

    def slope_at(self, friction: float) -> float:
        """The pyramid's slope mu' = margin * friction * cos(pi / k) for another
        coefficient ``friction`` (an online estimate)."""
        n_faces, cos = self._inscribed
        if n_faces != self.n_faces:
            n_faces, cos = self._inscribed = (self.n_faces, float(np.cos(np.pi / self.n_faces)))
        return self.margin * friction * cos

    @property
    def face_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the face angles 2 pi j / n_faces, as :func:`pyramid_rows` takes."""
        n_faces, cos, sin = self._faces
        if n_faces != self.n_faces:
            angles = 2.0 * np.pi * np.arange(self.n_faces) / self.n_faces
            n_faces, cos, sin = self._faces = (self.n_faces, np.cos(angles), np.sin(angles))
        return cos, sin

    def bounds(self) -> np.ndarray:
        """The rows' right-hand side b per contact: zeros, then -f_min and f_max."""
        b = np.zeros(self.n_faces + 2)
        b[self.n_faces] = -self.f_min
        b[self.n_faces + 1] = self.f_max
        return b

    def is_active(self, command: object, contacts: ContactMap | None = None) -> bool:
        """Active while a grasp is held and the contact map has normals."""
        return (
            bool(getattr(command, "grasp_held", False))
            and contacts is not None
            and contacts.n_contacts > 0
            and contacts.normals is not None
        )

    def force_rows(self, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows on one f_i per contact: (k, k_faces + 2, 3) matrices C and offsets b.

        C_i f_i <= b holds the pyramid faces, then -n.f <= -f_min and n.f <= f_max.
        The result is cached for the last normals and settings (the normals are constant
        during a grasp).
        """
        normals = np.asarray(normals, dtype=float)
        key = (normals.tobytes(), self.friction, self.margin, self.n_faces, self.f_min, self.f_max)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1], self._cache[2]
        C = np.empty((normals.shape[0], self.n_faces + 2, 3))
        cos, sin = self.face_angles
        pyramid_rows(np.ascontiguousarray(normals), cos, sin, self.slope, C)
        b = self.bounds()
        self._cache = (key, C, b)
        return C, b

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """Rows C_i D_i u <= b per finger in contact, one slack per finger."""
        nv = state.q.shape[0]
        if not self.is_active(command, contacts):
            return LinearConstraint.inactive(nv)
        normals = np.ascontiguousarray(contacts.normals, dtype=float)  # type: ignore[union-attr]
        D = np.ascontiguousarray(contacts.matrix)  # type: ignore[union-attr]
        k, n_rows = normals.shape[0], self.n_faces + 2
        G = np.empty((k * n_rows, nv))
        h = np.empty(k * n_rows)
        slope = self.slope
        cos, sin = self.face_angles
        for c in range(k):
            add_friction_rows(
                normals,
                c,
                D,
                3 * c,
                cos,
                sin,
                slope,
                self.f_min,
                self.f_max,
                G,
                h,
                c * n_rows,
            )
        if not self.soft:
            return LinearConstraint(G, h)
        slack_index = np.repeat(np.arange(k), n_rows)
        return LinearConstraint(G, h, slack_index=slack_index, n_slack=k)

    def violation(
        self, u: np.ndarray, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> float:
        """Largest row violation at u [N], computed on the forces f = D u."""
        if not self.is_active(command, contacts):
            return -np.inf
        forces = contacts.forces(u)  # type: ignore[union-attr]
        normals = np.asarray(contacts.normals, dtype=float)  # type: ignore[union-attr]
        C, b = self.force_rows(normals)
        return float(np.max((C @ forces[:, :, None])[:, :, 0] - b))
