"""Bad input: public entry points raise a specific HandQPError; the control loop
(HandController.step) returns a finite torque inside the limits and records why.

See docs/robustness.md for the table of inputs and behaviours.
"""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from qp_cases import random_case

from handqp.control.controller import HandController, make_controller
from handqp.control.qp_inner_map import QPInnerMap
from handqp.errors import (
    HandQPError,
    InvalidFrame,
    InvalidInput,
    InvalidTrajectory,
    SolverNotFound,
)
from handqp.hand_model import HandModel
from handqp.hands import TRIFINGER_TIPS, urdf_path
from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory, sample_trajectory
from handqp.solvers import get_backend
from handqp.solvers.backend import QPBackend, RawSolution

BOUNDED = settings(max_examples=30, deadline=None)
NV = 9

# floats including NaN, inf and huge values
wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e30, 0.0]),
)


def vectors(n: int) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float64, n, elements=wild)


@pytest.fixture(scope="module")
def controllers(pro):
    made = {inner: make_controller(pro, inner=inner) for inner in ("pinv", "qp")}
    for c in made.values():
        c.reset(sample_trajectory(np.random.default_rng(0)))
    return made


def _observation(pro, **fields) -> Observation:
    base = Observation(
        t=0.1,
        step=100,
        q=pro.q_default.copy(),
        dq=np.zeros(NV),
        tau=np.zeros(NV),
        cube_position=np.array([0.0, 0.0, 0.0325]),
        cube_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        tip_forces=np.zeros((3, 3)),
    )
    return dataclasses.replace(base, **fields)


def _safe(pro, controller: HandController, obs: Observation) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # overflow in huge inputs
        tau = controller.step(obs)
    assert tau.shape == (NV,) and np.all(np.isfinite(tau)), controller.last_result
    assert np.all(np.abs(tau) <= pro.tau_max)
    assert isinstance(controller.last_result.status, str) and controller.last_result.status
    return tau


@BOUNDED
@given(q=vectors(NV), dq=vectors(NV), inner=st.sampled_from(["pinv", "qp"]))
def test_wild_joint_state_gives_a_safe_torque(pro, controllers, q, dq, inner):
    _safe(pro, controllers[inner], _observation(pro, q=q, dq=dq))


@BOUNDED
@given(
    position=vectors(3),
    quaternion=vectors(4),
    forces=hnp.arrays(np.float64, (3, 3), elements=wild),
    inner=st.sampled_from(["pinv", "qp"]),
)
def test_wild_cube_pose_and_tip_forces_give_a_safe_torque(
    pro, controllers, position, quaternion, forces, inner
):
    controller = controllers[inner]
    before = controller.stats.invalid_observations
    obs = _observation(pro, cube_position=position, cube_orientation=quaternion, tip_forces=forces)
    _safe(pro, controller, obs)
    bad = not (np.isfinite(position).all() and np.isfinite(forces).all())
    bad |= not np.isfinite(quaternion).all() or np.linalg.norm(quaternion) < 1e-12
    if bad:
        assert controller.stats.invalid_observations == before + 1
        assert controller.last_result.status.startswith("invalid observation")


@pytest.mark.parametrize("inner", ["pinv", "qp"])
@pytest.mark.parametrize(
    "quaternion", [np.zeros(4), np.full(4, 1e-200), np.array([0.0, 0.0, 0.0, 7.0])]
)
def test_zero_and_non_unit_quaternions(pro, controllers, inner, quaternion):
    tau = _safe(pro, controllers[inner], _observation(pro, cube_orientation=quaternion))
    if np.linalg.norm(quaternion) < 1e-12:
        assert "zero norm" in controllers[inner].last_result.detail
        np.testing.assert_array_equal(tau, pro.clip_torque(pro.state(pro.q_default).h))


@pytest.mark.parametrize("inner", ["pinv", "qp"])
@pytest.mark.parametrize(
    "fields",
    [
        {"q": np.zeros(3)},
        {"q": np.zeros((3, 3))},
        {"q": np.array(["a"] * NV)},
        {"q": np.array([object()] * NV)},
        {"q": None},
        {"dq": np.zeros(NV + 1)},
        {"cube_position": np.zeros(2)},
        {"cube_orientation": np.zeros(3)},
        {"tip_forces": np.zeros((2, 3))},
        {"t": float("nan")},
    ],
    ids=lambda f: next(iter(f)),
)
def test_wrong_shapes_and_dtypes_give_a_safe_torque(pro, controllers, inner, fields):
    controller = controllers[inner]
    before = controller.stats.invalid_observations
    _safe(pro, controller, _observation(pro, **fields))
    assert controller.stats.invalid_observations == before + 1


@BOUNDED
@given(
    offset=hnp.arrays(np.float64, NV, elements=st.floats(-3.0, 3.0)),
    inner=st.sampled_from(["pinv", "qp"]),
)
def test_outside_the_joint_limits_gives_a_safe_torque(pro, controllers, offset, inner):
    q = np.where(offset >= 0, pro.q_max + offset, pro.q_min + offset)
    _safe(pro, controllers[inner], _observation(pro, q=q, dq=np.full(NV, 5.0)))


@pytest.mark.parametrize("inner", ["pinv", "qp"])
def test_singular_stretched_fingers(pro, controllers, inner):
    for q in (np.zeros(NV), np.r_[np.zeros(3), pro.q_default[3:]]):
        _safe(pro, controllers[inner], _observation(pro, q=q))


def test_step_before_reset_raises(pro):
    with pytest.raises(InvalidInput, match="reset"):
        make_controller(pro).step(_observation(pro))


# --- public entry points raise specific errors --------------------------------------


@BOUNDED
@given(q=vectors(NV))
def test_hand_state_rejects_non_finite_q(pro, q):
    if np.isfinite(q).all() and np.isfinite(q.sum()):
        return
    with pytest.raises(InvalidInput, match="finite"):
        pro.state(q)


@pytest.mark.parametrize("q", [np.zeros(3), np.array(["x"] * NV), [[0.0] * NV]])
def test_hand_state_rejects_wrong_shapes(pro, q):
    with pytest.raises(InvalidInput, match=r"shape \(9,\)"):
        pro.state(q)


@pytest.mark.parametrize(
    "content",
    [
        "",
        "not json",
        "{}",
        "[]",
        "[[0]]",
        "[[1, [0, 0, 0.05]]]",
        "[[0, [0, 0, 0.05]], [0, [0, 0, 0.05]]]",
        "[[0, [0, 0, 0.5]]]",
        "[[0, [1, 1, 0.05]]]",
        '[[0, ["a", 0, 0.05]]]',
        "[[0, [NaN, 0, 0.05]]]",
        "[[-1, [0, 0, 0.05]]]",
        "[[0.5, [0, 0, 0.05]]]",
    ],
)
def test_invalid_trajectory_json(tmp_path, content):
    path = tmp_path / "goal.json"
    path.write_text(content)
    with pytest.raises(InvalidTrajectory) as info:
        Trajectory.load_json(path)
    assert str(path) in str(info.value) or "goal.json" in str(info.value)


def test_missing_trajectory_file(tmp_path):
    with pytest.raises(InvalidTrajectory, match="cannot read"):
        Trajectory.load_json(tmp_path / "missing.json")


@BOUNDED
@given(
    data=st.recursive(
        st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=3)),
        lambda children: st.lists(children, max_size=3),
        max_leaves=8,
    )
)
def test_any_json_value_is_a_trajectory_or_an_invalid_trajectory(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("t") / "goal.json"
    path.write_text(json.dumps(data))
    try:
        Trajectory.load_json(path)
    except InvalidTrajectory:
        pass


@pytest.mark.parametrize("name", ["nope", "", "DAQP ", 3, None])
def test_unknown_solver_names(pro, name):
    with pytest.raises(SolverNotFound) as info:
        get_backend(name)  # type: ignore[arg-type]
    with pytest.raises(SolverNotFound):
        QPInnerMap(pro, name)  # type: ignore[arg-type]
    with pytest.raises(HandQPError):
        make_controller(pro, inner="qp", solver=name)  # type: ignore[arg-type]
    if isinstance(name, str):
        assert "daqp" in str(info.value)  # the valid names are listed


def test_urdf_without_the_fingertip_frames():
    with pytest.raises(InvalidFrame) as info:
        HandModel.from_urdf(urdf_path("pro"), ["finger_tip_link_0", "no_such_tip", "x"])
    assert "no_such_tip" in str(info.value) and TRIFINGER_TIPS[0] in str(info.value)


def test_missing_urdf(tmp_path):
    with pytest.raises(InvalidInput, match="does not exist"):
        HandModel.from_urdf(tmp_path / "missing.urdf", TRIFINGER_TIPS)


@pytest.mark.parametrize("name", ["unknown", ""])
def test_unknown_controller_names(pro, name):
    for key in ("inner", "grasp", "interpolation"):
        with pytest.raises(InvalidInput, match="valid"):
            make_controller(pro, **{key: name})


# --- solver faults ------------------------------------------------------------------


class StubBackend(QPBackend):
    """A backend that fails in a chosen way."""

    name = "stub"

    def __init__(self, failure: str) -> None:
        self.failure = failure

    def _solve(self, problem):
        if self.failure == "none":
            return None
        if self.failure == "time_limit":
            return RawSolution(None, False, "time limit reached")
        if self.failure == "time_limit_with_x":  # an iterate at the limit is not a solution
            return RawSolution(np.zeros(problem.n), False, "max iterations")
        if self.failure == "nan_solved":
            return RawSolution(np.full(problem.n, np.nan), True, "solved")
        if self.failure == "wrong_shape":
            return RawSolution(np.zeros(problem.n + 1), True, "solved")
        raise RuntimeError("backend exploded")


@pytest.mark.parametrize(
    "failure",
    ["none", "time_limit", "time_limit_with_x", "nan_solved", "wrong_shape", "raise"],
)
def test_solver_faults_give_the_fallback_and_are_counted(pro, failure):
    qp = QPInnerMap(pro, StubBackend(failure), closed_form_first=False)
    rng = np.random.default_rng(3)
    for k in range(4):
        state, command = random_case(pro, rng, grasp=k % 2 == 0, scale=1.0)
        result = qp.torque(state, command)
        assert result.fallback and result.status.startswith("fallback")
        assert np.all(np.isfinite(result.tau)) and np.all(np.abs(result.tau) <= pro.tau_max)
    assert qp.stats["fallbacks"] == 4


def test_fallbacks_reach_the_episode_info(pro):
    controller = make_controller(
        pro, inner="qp", solver=StubBackend("time_limit"), closed_form_first=False
    )
    controller.reset(sample_trajectory(np.random.default_rng(0)))
    for _ in range(3):
        controller.step(_observation(pro))
    assert controller.episode_info()["fallbacks"] == 3
