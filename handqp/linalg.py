"""Small dense linear algebra shared by the inner maps, the QP's tasks and its assembly.

At the sizes of a hand (3 x 3 to 12 x 12) the wrappers of ``np.linalg.solve`` and
``np.linalg.inv`` cost several times the factorisation itself, so these helpers call
LAPACK through ``scipy.linalg.lapack`` directly (:func:`spd_solve`,
:func:`damped_least_squares`), or are compiled kernels (:mod:`handqp.compiled`) for use
inside other compiled functions (:func:`clip` and :func:`clip_finite`, the one clip of
the torques, the simulator's actuation and the environments' values; :func:`norm`;
:func:`cholesky`,
:func:`cholesky_solve`, :func:`spd_inverse`, and the 3 x 3 helpers :func:`tip_gram`,
:func:`spd_solve3`, :func:`spd_inverse3` that keep their matrices in scalars).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from handqp.compiled import kernel

__all__ = [
    "block_diagonal",
    "cholesky",
    "clip",
    "clip_finite",
    "cross",
    "cholesky_solve",
    "damped_least_squares",
    "norm",
    "null_space",
    "spd_inverse",
    "spd_inverse3",
    "spd_solve",
    "spd_solve3",
    "tip_gram",
]


@kernel(inline="always")
def clip(x: float, low: float, high: float) -> float:
    """``x`` clipped to [low, high]: ``np.minimum(np.maximum(x, low), high)`` bit for
    bit (a bound replaces x only when x lies beyond it; NaN stays NaN)."""
    if x < low:
        x = low
    if x > high:
        x = high
    return x


@kernel
def clip_finite(x: np.ndarray, low: np.ndarray, high: np.ndarray, out: np.ndarray) -> bool:
    """out = x clipped to [low, high] entry by entry (:func:`clip`) if every entry of
    x is finite; else False, and ``out`` is not touched."""
    n = x.shape[0]
    for i in range(n):
        if not np.isfinite(x[i]):
            return False
    for i in range(n):
        out[i] = clip(x[i], low[i], high[i])
    return True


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


@kernel
def block_diagonal(A: np.ndarray, group: np.ndarray) -> bool:
    """Whether A is block diagonal by ``group`` (exact zeros between entries whose
    indices have different groups)."""
    for a in range(A.shape[0]):
        for b in range(a):
            if group[a] != group[b] and A[a, b] != 0.0:
                return False
    return True


@kernel
def _spd_inverse_dense(A: np.ndarray, out: np.ndarray) -> bool:
    """out = A^-1 by Cholesky; False if A is not numerically positive definite."""
    n = A.shape[0]
    L = np.empty((n, n))
    if not cholesky(A, L):
        return False
    for a in range(n):
        for b in range(n):
            out[a, b] = 0.0
        out[a, a] = 1.0
    cholesky_solve(L, out)
    return True


@kernel
def spd_inverse(A: np.ndarray, out: np.ndarray, group: np.ndarray) -> bool:
    """out = A^-1 for a symmetric positive definite A (Cholesky); False if A is not
    numerically positive definite (out is then partly written).

    When A is block diagonal by ``group`` (:func:`block_diagonal`; e.g. a fixed-base
    hand's inertia by finger) each block is inverted alone, which at 9 x 9 in three
    3 x 3 blocks costs a tenth of the whole matrix; an all-zero ``group`` is one block.
    """
    n = A.shape[0]
    if not block_diagonal(A, group):
        return _spd_inverse_dense(A, out)
    for a in range(n):
        for b in range(n):
            out[a, b] = 0.0
    index = np.empty(n, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    for first in range(n):
        if done[first]:
            continue
        size = 0
        for a in range(first, n):
            if group[a] == group[first]:
                index[size] = a
                done[a] = True
                size += 1
        if size == 3:  # a finger of three joints: in scalars
            i, j, k = index[0], index[1], index[2]
            ok, b00, b01, b02, b11, b12, b22 = spd_inverse3(
                A[i, i], A[i, j], A[i, k], A[j, j], A[j, k], A[k, k]
            )
            if not ok:
                return False
            out[i, i], out[i, j], out[i, k] = b00, b01, b02
            out[j, i], out[j, j], out[j, k] = b01, b11, b12
            out[k, i], out[k, j], out[k, k] = b02, b12, b22
            continue
        block = np.empty((size, size))
        inverse = np.empty((size, size))
        for a in range(size):
            for b in range(size):
                block[a, b] = A[index[a], index[b]]
        if not _spd_inverse_dense(block, inverse):
            return False
        for a in range(size):
            for b in range(size):
                out[index[a], index[b]] = inverse[a, b]
    return True


@kernel
def tip_gram(J: np.ndarray, row: int, eps: float) -> tuple:
    """The upper triangle (a00, a01, a02, a11, a12, a22) of J_r J_r^T + eps I for the
    three rows of J starting at ``row``."""
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    for j in range(J.shape[1]):
        x, y, z = J[row, j], J[row + 1, j], J[row + 2, j]
        a00 += x * x
        a01 += x * y
        a02 += x * z
        a11 += y * y
        a12 += y * z
        a22 += z * z
    return a00 + eps, a01, a02, a11 + eps, a12, a22 + eps


@kernel
def _cholesky3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float):
    """(ok, l00, l10, l11, l20, l21, l22): the lower Cholesky factor of a 3 x 3 SPD
    matrix given by its upper triangle; ok False when a pivot is <= 0 or NaN."""
    l00 = l10 = l11 = l20 = l21 = l22 = 1.0
    if not a00 > 0.0:
        return False, l00, l10, l11, l20, l21, l22
    l00 = math.sqrt(a00)
    l10 = a01 / l00
    l20 = a02 / l00
    s = a11 - l10 * l10
    if not s > 0.0:
        return False, l00, l10, l11, l20, l21, l22
    l11 = math.sqrt(s)
    l21 = (a12 - l20 * l10) / l11
    s = a22 - l20 * l20 - l21 * l21
    if not s > 0.0:
        return False, l00, l10, l11, l20, l21, l22
    l22 = math.sqrt(s)
    return True, l00, l10, l11, l20, l21, l22


@kernel
def spd_solve3(
    a00: float,
    a01: float,
    a02: float,
    a11: float,
    a12: float,
    a22: float,
    b0: float,
    b1: float,
    b2: float,
) -> tuple:
    """(ok, x0, x1, x2): the solution of A x = b for a 3 x 3 SPD A given by its upper
    triangle (Cholesky); ok False when A is not numerically positive definite."""
    ok, l00, l10, l11, l20, l21, l22 = _cholesky3(a00, a01, a02, a11, a12, a22)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return ok, x0, x1, x2


@kernel
def spd_inverse3(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float):
    """(ok, i00, i01, i02, i11, i12, i22): the upper triangle of A^-1 for a 3 x 3 SPD A
    given by its upper triangle (three Cholesky solves)."""
    ok, c00, c10, c20 = spd_solve3(a00, a01, a02, a11, a12, a22, 1.0, 0.0, 0.0)
    ok1, _, c11, c21 = spd_solve3(a00, a01, a02, a11, a12, a22, 0.0, 1.0, 0.0)
    ok2, _, _, c22 = spd_solve3(a00, a01, a02, a11, a12, a22, 0.0, 0.0, 1.0)
    return ok and ok1 and ok2, c00, c10, c20, c11, c21, c22


@kernel
def _reflect_rows(V: np.ndarray, j: int, beta: float, X: np.ndarray, first: int, last: int):
    """Apply the Householder reflection I - beta v v^T (v: row j of ``V``, zero before
    entry j) to rows ``first``..``last - 1`` of ``X``: X[c] -= (beta (v . X[c])) v.

    Four rows share a pass over v (their dot products are independent chains, each
    summed in entry order, as one row at a time would)."""
    k = V.shape[1]
    c = first
    while c + 4 <= last:
        s0 = s1 = s2 = s3 = 0.0
        for i in range(j, k):
            v = V[j, i]
            s0 += v * X[c, i]
            s1 += v * X[c + 1, i]
            s2 += v * X[c + 2, i]
            s3 += v * X[c + 3, i]
        s0 *= beta
        s1 *= beta
        s2 *= beta
        s3 *= beta
        for i in range(j, k):
            v = V[j, i]
            X[c, i] -= s0 * v
            X[c + 1, i] -= s1 * v
            X[c + 2, i] -= s2 * v
            X[c + 3, i] -= s3 * v
        c += 4
    while c < last:
        s = 0.0
        for i in range(j, k):
            s += V[j, i] * X[c, i]
        s *= beta
        for i in range(j, k):
            X[c, i] -= s * V[j, i]
        c += 1


@kernel
def null_space(A: np.ndarray, b: np.ndarray, tol: float) -> tuple:
    """The least-norm solution x0 of A x = b and an orthonormal basis Z of A's null
    space, for A (r, k) of full row rank r <= k, by Householder QR of A^T.

    A^T, the Householder vectors and Z are kept transposed (each column of theirs a
    contiguous row), so that every loop over the k entries of a column runs along
    memory; each reflection is applied by :func:`_reflect_rows`.

    Returns:
        (ok, x0 (k,), Z (k, k - r)); ok is False (x0, Z unusable) when some |R_jj| is at
        most ``tol`` times the largest: A is numerically rank deficient.
    """
    r, k = A.shape
    Mt = np.ascontiguousarray(A).copy()  # (A^T)^T: row c is column c of A^T
    Vt = np.zeros((r, k))  # row j: the j-th Householder vector
    beta = np.zeros(r)
    x0 = np.zeros(k)
    if r > k:
        return False, x0, np.zeros((k, k - r))
    largest = 0.0
    for j in range(r):
        norm = 0.0
        for i in range(j, k):
            norm += Mt[j, i] * Mt[j, i]
        norm = math.sqrt(norm)
        alpha = -norm if Mt[j, j] >= 0.0 else norm
        v_norm = 0.0
        for i in range(j, k):
            Vt[j, i] = Mt[j, i]
        Vt[j, j] -= alpha
        for i in range(j, k):
            v_norm += Vt[j, i] * Vt[j, i]
        if v_norm > 0.0:
            beta[j] = 2.0 / v_norm
            _reflect_rows(Vt, j, beta[j], Mt, j + 1, r)
        Mt[j, j] = alpha
        largest = max(largest, abs(alpha))
    for j in range(r):
        if not abs(Mt[j, j]) > tol * largest:
            return False, x0, np.zeros((k, k - r))
    # x0 = Q [w; 0] with R^T w = b (R: the upper triangle of A^T's factor, R[j, i] =
    # Mt[i, j])
    for i in range(r):
        s = b[i]
        for j in range(i):
            s -= Mt[i, j] * x0[j]
        x0[i] = s / Mt[i, i]
    Zt = np.zeros((k - r, k))
    for a in range(k - r):
        Zt[a, r + a] = 1.0
    for j in range(r - 1, -1, -1):
        s = 0.0
        for i in range(j, k):
            s += Vt[j, i] * x0[i]
        s *= beta[j]
        for i in range(j, k):
            x0[i] -= s * Vt[j, i]
        _reflect_rows(Vt, j, beta[j], Zt, 0, k - r)
    return True, x0, np.ascontiguousarray(Zt.T)


def spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Solve A X = B for a symmetric positive definite A (Cholesky, LAPACK ``posv``).

    Falls back to a general LU solve when A is not numerically positive definite.
    """
    _, x, info = lapack.dposv(A, B)
    if info != 0:
        return np.linalg.solve(A, B)
    return x


def damped_least_squares(jacobian: np.ndarray, target: np.ndarray, damping: float) -> np.ndarray:
    """J^T (J J^T + damping I)^-1 target: the damped pseudo-inverse applied to ``target``
    (Cholesky; a general solve when J J^T + damping I is not positive definite)."""
    jjt = jacobian @ jacobian.T
    jjt.flat[:: jjt.shape[0] + 1] += damping
    return jacobian.T @ spd_solve(jjt, target)


@kernel
def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cross product a x b of two (3,) arrays, a new (3,) array."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product a x b of (3,) or (k, 3) arrays (broadcast), the values of
    ``np.cross`` without its axis handling (which costs more than the arithmetic); two
    (3,) arrays by :func:`cross3` (as float64)."""
    if a.shape == (3,) and b.shape == (3,):
        return cross3(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


@kernel
def norm(x: np.ndarray) -> float:
    """The Euclidean norm of a contiguous vector, as ``np.linalg.norm`` computes it
    (sqrt(x . x), the dot product by BLAS as numpy's) without its argument handling."""
    return np.sqrt(np.dot(x, x))
