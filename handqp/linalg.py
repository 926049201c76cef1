"""Small dense linear algebra shared by the inner maps, the QP's tasks and its assembly.

At the sizes of a hand (3 x 3 to 12 x 12) the wrappers of ``np.linalg.solve`` and
``np.linalg.inv`` cost several times the factorisation itself, so these helpers call
LAPACK through ``scipy.linalg.lapack`` directly (:func:`spd_solve`,
:func:`damped_least_squares`), or are compiled by numba for use inside other compiled
functions (:func:`cholesky`, :func:`cholesky_solve`: a per-step kernel calls them
without any Python in between).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import lapack

__all__ = ["cholesky", "cholesky_solve", "damped_least_squares", "spd_solve"]


@njit(cache=True)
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


@njit(cache=True)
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
