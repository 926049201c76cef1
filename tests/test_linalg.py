"""The small dense kernels of handqp.linalg and the least-squares objective of a Task,
against numpy's formulas."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.constraints.friction_cone import FrictionCone
from handqp.linalg import block_diagonal, clip_finite, cross, norm, spd_inverse
from handqp.tasks.task import least_squares_objective

RNG_SEED = 5


def _spd(rng: np.random.Generator, n: int, condition: float = 1e4) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (q * np.geomspace(1.0, 1.0 / condition, n)) @ q.T


def _block_spd(rng: np.random.Generator, sizes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    n = sum(sizes)
    A = np.zeros((n, n))
    group = np.repeat(np.arange(len(sizes)), sizes)
    perm = rng.permutation(n)  # blocks need not be contiguous
    start = 0
    for size in sizes:
        A[start : start + size, start : start + size] = _spd(rng, size)
        start += size
    return A[np.ix_(perm, perm)], group[perm]


@pytest.mark.parametrize("sizes", [[3, 3, 3], [4, 4, 4, 4], [2, 5, 1], [9]])
def test_spd_inverse_by_blocks_is_the_inverse(sizes):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        A, group = _block_spd(rng, sizes)
        assert block_diagonal(A, group)
        out = np.full(A.shape, 7.0)
        assert spd_inverse(A, out, group)
        np.testing.assert_allclose(out, np.linalg.inv(A), rtol=1e-9, atol=1e-9)


def test_spd_inverse_of_a_coupled_matrix_ignores_the_groups():
    rng = np.random.default_rng(RNG_SEED)
    A = _spd(rng, 9)  # dense: block_diagonal by any grouping is False
    group = np.repeat(np.arange(3), 3)
    assert not block_diagonal(A, group)
    out = np.empty((9, 9))
    assert spd_inverse(A, out, group)
    np.testing.assert_allclose(out @ A, np.eye(9), atol=1e-9)


@pytest.mark.parametrize("dense", [False, True])
def test_spd_inverse_refuses_an_indefinite_matrix(dense):
    rng = np.random.default_rng(RNG_SEED)
    A, group = _block_spd(rng, [3, 3, 3])
    if dense:
        A = A + 1e-3  # couples every block
    A[4, 4] = -1.0
    assert not spd_inverse(A, np.empty((9, 9)), group)
    A[4, 4] = np.nan
    assert not spd_inverse(A, np.empty((9, 9)), group)


def test_least_squares_objective_is_the_formula():
    rng = np.random.default_rng(RNG_SEED)
    for k, nv in ((1, 9), (3, 9), (12, 16), (0, 4)):
        A, e, w = rng.normal(size=(k, nv)), rng.normal(size=k), rng.uniform(0.1, 10)
        H, c = np.empty((nv, nv)), np.empty(nv)
        least_squares_objective(A, e, w, H, c)
        np.testing.assert_allclose(H, 2 * w * A.T @ A, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(c, -2 * w * A.T @ e, rtol=1e-13, atol=1e-13)


def test_friction_cone_rows_follow_settings_changed_after_construction():
    cone = FrictionCone(friction=0.5, n_faces=4)
    normals = np.array([[0.0, 0.0, 1.0]])
    C4, _ = cone.force_rows(normals)
    cone.n_faces = 8
    cone.friction = 1.0
    C8, b8 = cone.force_rows(normals)
    cos, sin = cone.face_angles
    assert C4.shape == (1, 6, 3) and C8.shape == (1, 10, 3) and cos.shape == (8,)
    fresh_C, fresh_b = FrictionCone(friction=1.0, n_faces=8).force_rows(normals)
    np.testing.assert_array_equal(C8, fresh_C)
    np.testing.assert_array_equal(b8, fresh_b)


def test_cross_and_norm_of_vectors_match_numpy():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(cross(a[None], b), np.cross(a, b)[None], rtol=1e-15, atol=1e-15)
        assert norm(a) == float(np.linalg.norm(a))  # bit for bit


def test_the_clip_is_numpys_bit_for_bit_and_refuses_a_non_finite_vector():
    rng = np.random.default_rng(3)
    x = rng.normal(scale=2.0, size=200)
    low, high = np.full(200, -1.0), rng.uniform(0.5, 1.5, size=200)
    out = np.empty(200)
    assert clip_finite(x, low, high, out)
    np.testing.assert_array_equal(out, np.minimum(np.maximum(x, low), high))
    assert np.any(out == low) and np.any(out == high)  # both bounds were hit
    before = out.copy()
    x[7] = np.nan
    assert not clip_finite(x, low, high, out)
    np.testing.assert_array_equal(out, before)  # untouched


def test_cross3_is_the_float_formula_bit_for_bit() -> None:
    from handqp.linalg import cross, cross3

    rng = np.random.default_rng(4)
    for _ in range(500):
        a, b = rng.normal(size=3), rng.normal(size=3)
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        expected = np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
        np.testing.assert_array_equal(cross3(a, b), expected)
        np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross(np.array([1, 0, 0]), np.array([0, 1, 0])), [0, 0, 1])
