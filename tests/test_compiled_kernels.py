"""The compiled per-step routines against the numpy and Pinocchio formulas they replace."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import handqp
from handqp.compiled import kernel
from handqp.control.command import CartesianCommand
from handqp.control.inner_map import TorqueResult
from handqp.control.pseudo_inverse import (
    CLIPPED,
    INVALID_WORKSPACE,
    NOT_POSITIVE_DEFINITE,
    UNCLIPPED,
    PseudoInverseController,
    damped_command,
)
from handqp.hand_state import HandState
from handqp.linalg import cholesky, cholesky_solve, smallest_eigenvalue_3x3
from handqp.solvers import block_kernel
from handqp.solvers.block_kernel import contact_mask
from handqp.solvers.goldfarb_idnani import solve_dense
from handqp.solvers.qp_result import QPResult

WORK = np.empty(2 * 9 * 9 + 9)  # damped_command's workspace for three fingers


def random_states(hand: handqp.HandModel, n: int, seed: int) -> list[HandState]:
    rng = np.random.default_rng(seed)
    return [
        hand.state(rng.uniform(hand.q_min, hand.q_max), rng.uniform(-3, 3, hand.nv))
        for _ in range(n)
    ]


def test_damped_command_is_the_numpy_formula(pro: handqp.HandModel) -> None:
    """Cholesky here, LU in numpy: equal to rounding, i.e. to eps times the condition
    number of J J^T + lambda I (random poses include nearly singular fingers)."""
    rng = np.random.default_rng(21)
    worst = 0.0
    for state in random_states(pro, 200, 21):
        J = state.jacobian
        forces = rng.normal(scale=0.05, size=(3, 3))
        for damping in (1e-6, 1e-3):
            A = J @ J.T + damping * np.eye(9)
            raw = state.h + J.T @ np.linalg.solve(A, forces.ravel())
            tau = np.empty(9)
            status = damped_command(J, forces, state.h, damping, pro.tau_max, tau, WORK)
            want = np.clip(raw, -pro.tau_max, pro.tau_max)
            # the pseudo-inverse term alone, unclipped
            u = np.empty(9)
            damped_command(J, forces, np.zeros(9), damping, np.full(9, np.inf), u, WORK)
            error = float(np.max(np.abs(u - (raw - state.h))) / np.max(np.abs(u)))
            cond = np.linalg.cond(A)
            assert error <= 50 * np.finfo(float).eps * cond
            if cond < 1e3:
                worst = max(worst, error)
                np.testing.assert_allclose(tau, want, rtol=0, atol=1e-12 * np.abs(want).max())
                assert status == (CLIPPED if np.any(want != raw) else UNCLIPPED)
    assert 0.0 < worst < 1e-12


def test_damped_command_reports_a_failed_factorisation() -> None:
    tau = np.full(9, 7.0)
    singular = np.full((9, 9), 0.1)
    forces = np.ones((3, 3))
    assert damped_command(singular, forces, np.zeros(9), 0.0, np.ones(9), tau, WORK) == (
        NOT_POSITIVE_DEFINITE
    )
    nan_jacobian = np.eye(9)
    nan_jacobian[4, 4] = np.nan
    assert damped_command(nan_jacobian, forces, np.zeros(9), 1e-6, np.ones(9), tau, WORK) == (
        NOT_POSITIVE_DEFINITE
    )
    assert np.all(tau == 7.0)  # not written
    # a NaN bias propagates and counts as clipped, as np.clip and the list comparison did
    status = damped_command(np.eye(9), forces, np.full(9, np.nan), 1e-6, np.ones(9), tau, WORK)
    assert status == CLIPPED and np.isnan(tau).all()
    status = damped_command(np.eye(9), forces, np.full(9, np.inf), 1e-6, np.ones(9), tau, WORK)
    assert status == CLIPPED and np.all(tau == 1.0)
    # a workspace one entry short (2 n^2 + n = 171 for n = 9) is refused, nothing written
    tau[:] = 7.0
    short = np.empty(170)
    assert damped_command(np.eye(9), forces, np.zeros(9), 1e-6, np.ones(9), tau, short) == (
        INVALID_WORKSPACE
    )
    assert np.all(tau == 7.0)


def test_pseudo_inverse_falls_back_to_numpy_where_the_factorisation_fails(
    pro: handqp.HandModel,
) -> None:
    state = pro.state(pro.q_default)
    singular = dataclasses.replace(state, tip_jacobians=np.full((3, 3, 9), 0.1))
    with pytest.raises(np.linalg.LinAlgError):
        PseudoInverseController(pro, damping=0.0).torque(
            singular, CartesianCommand(forces=np.ones((3, 3)))
        )
    # non-finite Jacobian: numpy's result (NaN), counted as clipped, as before
    broken = dataclasses.replace(state, tip_jacobians=np.full((3, 3, 9), np.nan))
    result = PseudoInverseController(pro).torque(broken, CartesianCommand(forces=np.ones((3, 3))))
    assert result.clipped and np.isnan(result.tau).all()
    # a list command is converted as before
    listed = PseudoInverseController(pro).torque(state, CartesianCommand(forces=[[0.0] * 3] * 3))
    np.testing.assert_array_equal(listed.tau, np.clip(state.h, -pro.tau_max, pro.tau_max))


def test_cholesky_solves_like_numpy() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 3, 9, 12):
        A = rng.normal(size=(n, n))
        A = A @ A.T + 0.1 * np.eye(n)
        B = rng.normal(size=(n, 2))
        L = np.empty((n, n))
        assert cholesky(A, L)
        np.testing.assert_allclose(L @ L.T, A, rtol=1e-12, atol=1e-12)
        assert np.all(np.triu(L, 1) == 0.0)
        X = B.copy()
        cholesky_solve(L, X)
        np.testing.assert_allclose(X, np.linalg.solve(A, B), rtol=1e-10, atol=1e-12)
    assert not cholesky(-np.eye(3), np.empty((3, 3)))
    assert not cholesky(np.full((3, 3), np.nan), np.empty((3, 3)))


def test_smallest_eigenvalue_3x3_is_lapacks(pro: handqp.HandModel) -> None:
    """The closed form against LAPACK (numpy's eigvalsh) to a few ulps of the largest
    eigenvalue: random symmetric matrices, rank-deficient and near-singular Gram
    matrices (a stretched finger), diagonal ones, repeated eigenvalues."""
    rng = np.random.default_rng(8)
    cases = [rng.normal(size=(3, 3)) for _ in range(300)]
    cases = [A + A.T for A in cases]
    cases += [np.outer(v, v) for v in rng.normal(size=(50, 3))]  # rank 1
    cases += [np.diag(d) for d in rng.uniform(-1, 1, (20, 3))]
    cases += [2.0 * np.eye(3), np.zeros((3, 3)), np.diag([1.0, 1.0, 1e-12])]
    q = pro.q_default.copy()
    for bend in np.linspace(0.0, 0.3, 16):  # finger 0 from stretched to bent
        q[0:3] = bend
        J = pro.state(q).tip_jacobians[0]
        cases.append(J @ J.T)
    for A in cases:
        want = np.linalg.eigvalsh(A)
        scale = max(np.abs(want).max(), 1e-300)
        assert abs(smallest_eigenvalue_3x3(A) - want[0]) <= 8 * np.finfo(float).eps * scale


def _compiled_callees(function: object) -> set:
    """The numba dispatchers a compiled function calls, directly or through others."""
    from numba.core.registry import CPUDispatcher

    found: set = set()
    todo = [function]
    while todo:
        py_func = todo.pop().py_func
        codes = [py_func.__code__]
        names = set()
        while codes:  # names of the function and of any nested code
            code = codes.pop()
            names.update(code.co_names)
            codes.extend(c for c in code.co_consts if hasattr(c, "co_names"))
        for name in names:
            value = py_func.__globals__.get(name)
            if isinstance(value, CPUDispatcher) and value not in found:
                found.add(value)
                todo.append(value)
    return found


def test_step_kernels_run_without_numba_runtime() -> None:
    """Every compiled function of the QP step and of the pseudo-inverse step, down to
    the last callee, is a kernel (numba's runtime off: no reference counting, no
    allocation); a plain njit callee would make it depend on the order of calls."""
    roots = [block_kernel.solve_step, block_kernel.assemble, solve_dense, damped_command]
    callees = set().union(*(_compiled_callees(root) for root in roots))
    names = {f.py_func.__name__ for f in callees}
    assert {"assemble", "solve_dense", "cholesky", "acceleration_bounds", "pyramid_rows"} <= names
    for function in [*roots, *callees]:
        assert function.targetoptions.get("_nrt") is False, function.py_func.__name__


def test_kernels_cannot_allocate() -> None:
    def allocating(n):
        return np.empty(n)[0]

    with pytest.raises(Exception, match="(?i)nrt|allocat|runtime"):
        kernel(allocating)(3)
    assert kernel(lambda a: a[0] + 1.0)(np.ones(2)) == 2.0


def test_assemble_refuses_a_short_workspace(pro: handqp.HandModel) -> None:
    """A scratch one entry short returns INVALID_SHAPE before anything is written."""
    state = pro.state(pro.q_default)
    nv, k, n_faces = 9, 3, 4
    size = block_kernel.scratch_size(nv, k, n_faces)
    P = np.full((nv, nv), 7.0)
    args = (
        state.jacobian, state.M, state.h, state.q, state.dq, np.ones((3, 3)), np.zeros(nv),
        np.zeros(nv), np.arange(3), np.tile([0.0, 0.0, 1.0], (3, 1)), np.repeat(np.arange(3), 3),
        np.ones(200), n_faces, P, np.zeros(nv), np.zeros((2 * nv + 18, nv)),
        np.zeros(2 * nv + 18), np.zeros(nv), np.zeros(nv),
    )  # fmt: skip
    joints = np.empty(nv, dtype=np.int64)
    status = block_kernel.assemble(*args, np.empty(size - 1), joints)
    assert status == block_kernel.INVALID_SHAPE and np.all(P == 7.0)
    assert block_kernel.assemble(*args, np.empty(size), joints) == block_kernel.OK


def test_state_matches_pinocchio_bit_for_bit(pro: handqp.HandModel) -> None:
    model, data = pro.model, pro.model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for state in random_states(pro, 50, 5):
        pin.computeAllTerms(model, data, state.q, state.dq)
        for i, fid in enumerate(pro.tip_frame_ids):
            placement = pin.updateFramePlacement(model, data, fid)
            assert np.array_equal(state.tip_positions[i], placement.translation)
            want = pin.getFrameJacobian(model, data, fid, lwa)[:3]
            assert np.array_equal(state.tip_jacobians[i], want)
        upper = np.triu(data.M)
        assert np.array_equal(state.M, upper + np.triu(upper, 1).T)
        assert np.array_equal(state.h, data.nle) and np.array_equal(state.g, data.g)
        assert np.array_equal(state.jacobian, state.tip_jacobians.reshape(9, 9))


def test_states_own_their_values(pro: handqp.HandModel) -> None:
    first = pro.state(pro.q_default, np.full(9, 0.3))
    saved = {k: np.copy(v) for k, v in first.__dict__.items()}
    pro.state(pro.q_default + 0.2, np.full(9, -0.5))
    for key, value in saved.items():
        assert np.array_equal(first.__dict__[key], value), key


def test_state_without_tracking_views(pro: handqp.HandModel) -> None:
    # if Pinocchio's arrays did not view its data, fresh ones are fetched every step
    hand = handqp.trifingerpro()
    hand._views_track = False
    hand._pinocchio_views = (None,)
    q, dq = pro.q_default + 0.1, np.full(9, 0.2)
    a, b = hand.state(q, dq), pro.state(q, dq)
    for key in ("q", "dq", "tip_positions", "tip_jacobians", "h", "g", "M"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert pro._views_track


def test_contact_mask_is_the_python_rule() -> None:
    rows = [
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [1e-10, 0.0, 0.0],
        [np.nan, 0.0, 1.0],
        [np.inf, 0.0, 0.0],
        [1e200, 1e200, 0.0],
        [-0.3, 0.4, 0.0],
        [2e-9, 0.0, 0.0],
    ]
    normals = np.array(rows)
    want = 0
    for i, (x, y, z) in enumerate(rows):
        length_sq = x * x + y * y + z * z
        if length_sq > 1e-18 and np.isfinite(length_sq):
            want |= 1 << i
    assert contact_mask(normals) == want == 0b11000001


def test_fast_constructors_equal_the_dataclasses() -> None:
    tau = np.ones(3)
    assert TorqueResult._make(tau, "clipped", True, False, 0.5, 1e-5) == TorqueResult(
        tau=tau, status="clipped", clipped=True, fallback=False, slack=0.5, solve_time=1e-5
    )
    assert TorqueResult._make(tau).__dict__ == TorqueResult(tau=tau).__dict__
    x = np.arange(4.0)
    fields = (True, x, 2, "exitflag 1", "daqp", 1.5, 0.25, 3, 1e-6, 2e-6)
    assert QPResult._make(*fields) == QPResult(*fields)
