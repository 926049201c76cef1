"""Small dense linear algebra shared by the QP's tasks and its assembly.

At the sizes of a hand (3 x 3 to 12 x 12) the wrappers of ``np.linalg.solve`` and
``np.linalg.inv`` cost several times the factorisation itself, so these helpers call
LAPACK through ``scipy.linalg.lapack`` directly.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["damped_least_squares", "spd_solve"]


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
