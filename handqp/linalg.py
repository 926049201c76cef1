"""Small dense linear algebra shared by the inner maps, the QP's tasks and its assembly.

At the sizes of a hand (3 x 3 to 12 x 12) the wrappers of ``np.linalg.solve`` and
``np.linalg.inv`` cost several times the factorisation itself, so these helpers call
LAPACK through ``scipy.linalg.lapack`` directly (:func:`spd_solve`,
:func:`damped_least_squares`), or are compiled kernels (:mod:`handqp.compiled`) for use
inside other compiled functions (:func:`cholesky`, :func:`cholesky_solve`,
:func:`smallest_eigenvalue_3x3`: a per-step kernel calls them without any Python in
between).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from handqp.compiled import kernel

__all__ = [
    "cholesky",
    "cholesky_solve",
    "damped_least_squares",
    "smallest_eigenvalue_3x3",
    "spd_solve",
]


@kernel
def cholesky(A: np.ndarray, L: np.ndarray) -> bool:
    """Lower Cholesky factor of the symmetric matrix A (its lower triangle is read) into
    L, upper triangle zeroed; False, L partly written, if A is not numerically positive
    definite (a pivot <= 0 or NaN)."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@kernel
def cholesky_solve(L: np.ndarray, B: np.ndarray) -> None:
    """Overwrite B (n x p) with A^-1 B given A = L L^T (L from :func:`cholesky`)."""
    n, p = B.shape
    for c in range(p):
        for i in range(n):
            t = B[i, c]
            for k in range(i):
                t -= L[i, k] * B[k, c]
            B[i, c] = t / L[i, i]
        for i in range(n - 1, -1, -1):
            t = B[i, c]
            for k in range(i + 1, n):
                t -= L[k, i] * B[k, c]
            B[i, c] = t / L[i, i]


@kernel(inline="always")
def _jacobi_rotation(app: float, aqq: float, apq: float) -> tuple:
    """(t, c, s) of the Jacobi rotation that zeroes a_pq (t = tan of its angle)."""
    theta = (aqq - app) / (2.0 * apq)
    if abs(theta) > 1e150:  # theta^2 would overflow; t ~ 1 / (2 theta)
        t = 0.5 / theta
    else:
        t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
    c = 1.0 / math.sqrt(t * t + 1.0)
    return t, c, t * c


@kernel
def smallest_eigenvalue_3x3(A: np.ndarray) -> float:
    """The smallest eigenvalue of the symmetric 3 x 3 matrix A (its upper triangle is
    read) by cyclic Jacobi rotations, with no allocation: absolute error a few ulps of
    the largest eigenvalue, as LAPACK's (the closed form of the characteristic cubic
    loses half the digits near a double eigenvalue, e.g. a rank-1 Gram matrix)."""
    a00, a11, a22 = A[0, 0], A[1, 1], A[2, 2]
    a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
    scale = abs(a00) + abs(a11) + abs(a22) + abs(a01) + abs(a02) + abs(a12)
    for _ in range(50):
        if abs(a01) + abs(a02) + abs(a12) <= 1e-18 * scale:
            break
        if a01 != 0.0:  # rotate (0, 1)
            t, c, s = _jacobi_rotation(a00, a11, a01)
            a00, a11 = a00 - t * a01, a11 + t * a01
            a02, a12 = c * a02 - s * a12, s * a02 + c * a12
            a01 = 0.0
        if a02 != 0.0:  # rotate (0, 2)
            t, c, s = _jacobi_rotation(a00, a22, a02)
            a00, a22 = a00 - t * a02, a22 + t * a02
            a01, a12 = c * a01 - s * a12, s * a01 + c * a12
            a02 = 0.0
        if a12 != 0.0:  # rotate (1, 2)
            t, c, s = _jacobi_rotation(a11, a22, a12)
            a11, a22 = a11 - t * a12, a22 + t * a12
            a01, a02 = c * a01 - s * a02, s * a01 + c * a02
            a12 = 0.0
    return min(a00, min(a11, a22))


def spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve A X = B for a symmetric positive definite A (Cholesky, LAPACK ``posv``).

    Falls back to a general LU solve when A is not numerically positive definite.
    """
    _, x, info = lapack.dposv(A, B)
    if info != 0:
        return np.linalg.solve(A, B)
    return x


def damped_least_squares(jacobian: np.ndarray, target: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + damping I)^-1 target: the damped pseudo-inverse applied to ``target``.

    This is the seed's inner map for a stacked Jacobian, evaluated by Cholesky; the
    seed's own controller (:mod:`handqp.control.pseudo_inverse`) keeps its LU-based
    evaluation so that its results stay bit for bit those of the seed's formula.
    """
    jjt = jacobian @ jacobian.T
    jjt.flat[:: jjt.shape[0] + 1] += damping
    return jacobian.T @ spd_solve(jjt, target)
