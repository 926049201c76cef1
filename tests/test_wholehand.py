"""The whole-hand inner map: static balance, MuJoCo inverse dynamics, failure modes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from qp_cases import four_finger_hand

from handqp.constraints import LinearEquality
from handqp.control.command import CartesianCommand
from handqp.control.controller import make_controller
from handqp.control.cube_estimator import CubeEstimator
from handqp.control.inner_map import Status
from handqp.control.object_command import ObjectCommand
from handqp.control.object_outer_loop import rotation_vector
from handqp.control.qp_inner_map import QPInnerMap
from handqp.control.wholehand_inner_map import WholeHandInnerMap, tip_bias_accelerations
from handqp.hands import trifingerpro
from handqp.rrc.trajectory import Trajectory
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim import Simulator
from handqp.solvers.backend import QPBackend, RawSolution
from handqp.solvers.equality_qp import EqualityQP, eliminate_equalities
from handqp.solvers.qp_problem import QPProblem
from handqp.tasks.squeeze_task import internal_projection

GRAVITY = np.array([0.0, 0.0, -9.81])


def centred_grasp(hand, q, dq=None, squeeze=2.0, **fields):
    """The hand at q holding a cube centred between its tips, normals tip -> centre."""
    state = hand.state(q, np.zeros(hand.nv) if dq is None else dq)
    tips = state.tip_positions
    centre = tips.mean(axis=0)
    normals = centre - tips
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    values = {
        "cube_position": centre,
        "cube_rotation": np.eye(3),
        "cube_velocity": np.zeros(3),
        "cube_angular_velocity": np.zeros(3),
        "acceleration": np.zeros(3),
        "angular_acceleration": np.zeros(3),
        "squeeze": squeeze,
        "contact_normals": normals,
        "tip_targets": tips.copy(),
    }
    values.update(fields)
    forces = np.zeros((hand.n_fingers, 3))
    return state, ObjectCommand(forces=forces, grasp_held=True, **values)


def in_limits(hand, tau):
    return np.isfinite(tau).all() and np.all(np.abs(tau) <= hand.tau_max + 1e-12)


@pytest.fixture(params=["pro", "edu", "four_finger"])
def any_hand(request, pro, edu):
    if request.param == "pro":
        return pro
    if request.param == "edu":
        return edu
    return four_finger_hand()


def test_static_grasp_forces_balance_gravity(any_hand):
    """Holding still, sum f = -m g (f: the tips' forces on the cube) and the torque is
    the finger dynamics' M ddq + h + J^T f with ddq = 0."""
    hand = any_hand
    inner = WholeHandInnerMap(hand, cube_mass=0.094, friction=1.0)
    state, command = centred_grasp(hand, hand.q_default)
    result = inner.torque(state, command)
    assert result.status == Status.OK, result.detail
    plan = inner.last_plan
    assert plan is not None
    np.testing.assert_allclose(plan["forces"].sum(axis=0), -0.094 * GRAVITY, atol=1e-6)
    np.testing.assert_allclose(plan["acceleration"], 0.0, atol=1e-6)
    np.testing.assert_allclose(plan["ddq"], 0.0, atol=1e-6)
    # the internal forces are the squeeze's: f - 2 N n_i exerts a wrench, nothing else
    target = 2.0 * command.contact_normals
    projection = internal_projection(inner.step_data(state, command))
    np.testing.assert_allclose(projection @ (plan["forces"] - target).ravel(), 0.0, atol=1e-6)
    expected = state.h + state.jacobian.T @ plan["forces"].ravel()
    np.testing.assert_allclose(result.tau, expected, atol=1e-9)
    assert in_limits(hand, result.tau)


def test_tip_bias_matches_finite_differences(pro):
    """dJ dq = d/dt (J dq) at ddq = 0, by central differences along dq."""
    rng = np.random.default_rng(3)
    data = pro.model.createData()
    for _ in range(3):
        q = pro.q_default + rng.uniform(-0.3, 0.3, pro.nv)
        dq = rng.normal(0.0, 1.0, pro.nv)
        eps = 1e-6
        plus = pro.state(q + eps * dq).jacobian @ dq
        minus = pro.state(q - eps * dq).jacobian @ dq
        expected = ((plus - minus) / (2 * eps)).reshape(3, 3)
        np.testing.assert_allclose(
            tip_bias_accelerations(pro, data, q, dq), expected, atol=1e-6, rtol=1e-6
        )


def test_equality_elimination_matches_kkt():
    """The null-space reduction solves min 1/2 x'Px + q'x s.t. Ax = b like the KKT system."""
    rng = np.random.default_rng(0)
    n, r = 8, 3
    L = rng.normal(size=(n, n))
    P = L @ L.T + np.eye(n)
    q = rng.normal(size=n)
    A = rng.normal(size=(r, n))
    b = rng.normal(size=r)
    empty = QPProblem(P, q, np.zeros((0, n)), np.zeros(0), np.full(n, -np.inf),
                      np.full(n, np.inf), n_u=n)  # fmt: skip
    reduced = eliminate_equalities(EqualityQP(empty, LinearEquality(A, b)))
    y = np.linalg.solve(reduced.problem.P, -reduced.problem.q)
    kkt = np.block([[P, A.T], [A, np.zeros((r, r))]])
    expected = np.linalg.solve(kkt, np.concatenate([-q, b]))[:n]
    np.testing.assert_allclose(reduced.x(y), expected, atol=1e-10)
    assert reduced.rank == r and reduced.residual < 1e-12


def test_backends_agree(pro):
    """daqp and the compiled Goldfarb-Idnani give the same plan."""
    state, command = centred_grasp(pro, pro.q_default, acceleration=np.array([0.3, -0.2, 0.5]))
    plans = []
    for solver in ("daqp", "goldfarb-idnani"):
        inner = WholeHandInnerMap(pro, solver)
        result = inner.torque(state, command)
        assert result.status in (Status.OK, Status.SLACK), result.detail
        plans.append(result.tau)
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-7)


def test_fingertip_commands_go_to_the_qp_inner_map(pro):
    """Outside a held grasp the map is the present QP inner map."""
    inner = WholeHandInnerMap(pro)
    state = pro.state(pro.q_default, np.zeros(pro.nv))
    command = CartesianCommand(forces=np.full((3, 3), 0.1))
    expected = QPInnerMap(pro).torque(state, command).tau
    np.testing.assert_allclose(inner.torque(state, command).tau, expected, atol=1e-12)


def test_singular_finger_gives_a_finite_in_limit_torque(pro):
    """A fully stretched finger (elbow singularity) still yields a usable torque."""
    q = pro.q_default.copy()
    q[0:3] = [0.0, 0.0, 0.0]
    inner = WholeHandInnerMap(pro)
    state, command = centred_grasp(pro, q, acceleration=np.array([0.0, 0.0, 1.0]))
    result = inner.torque(state, command)
    assert in_limits(pro, result.tau)
    assert result.status in tuple(Status)
    assert result.status != Status.OK or inner.last_plan is not None


def test_impossible_squeeze_uses_slack_within_the_torque_limits(pro):
    """50 N per finger is beyond 0.396 N m: the plan keeps the torque limit and says
    how much squeeze it gave up (Status.SLACK)."""
    inner = WholeHandInnerMap(pro, f_min=50.0, f_max=60.0)
    state, command = centred_grasp(pro, pro.q_default, squeeze=50.0)
    result = inner.torque(state, command)
    assert result.status == Status.SLACK
    assert "contact-force rows" in result.detail
    assert result.slack > 10.0
    assert in_limits(pro, result.tau)
    assert np.max(np.abs(result.tau)) > 0.99 * pro.tau_max.max()  # it pushes what it can


class FailingBackend(QPBackend):
    name = "failing"

    def __init__(self, mode: str) -> None:
        self.mode = mode

    def _solve(self, problem: QPProblem) -> RawSolution:
        if self.mode == "raise":
            raise RuntimeError("solver crashed")
        if self.mode == "nan":
            return RawSolution(np.full(problem.n, np.nan), True, "optimal")
        return RawSolution(None, False, "infeasible")


@pytest.mark.parametrize("mode", ["raise", "nan", "infeasible"])
def test_failing_backend_falls_back(pro, mode):
    inner = WholeHandInnerMap(pro, FailingBackend(mode))
    state, command = centred_grasp(pro, pro.q_default)
    forces = np.full((3, 3), 5.0)  # a seed command that needs the clip
    command = ObjectCommand(**{**command.__dict__, "forces": forces})
    result = inner.torque(state, command)
    assert result.status == Status.FALLBACK and result.fallback
    assert "whole-hand QP" in result.detail
    assert in_limits(pro, result.tau)
    assert inner.stats["fallbacks"] == 1


def test_bad_command_falls_back(pro):
    inner = WholeHandInnerMap(pro)
    state, command = centred_grasp(pro, pro.q_default, cube_velocity=np.array([np.nan, 0, 0]))
    result = inner.torque(state, command)
    assert result.status == Status.FALLBACK
    assert "cube_velocity" in result.detail
    assert in_limits(pro, result.tau)


@pytest.mark.parametrize(
    "field", [{"cube_mass": "heavy"}, {"friction": -0.5}, {"squeeze": np.ones(7)}]
)
def test_any_failure_of_the_held_step_falls_back(pro, field):
    """Whatever goes wrong in the held step (here a command field of the wrong type,
    sign or shape), the torque is the fallback's, finite and in the limits."""
    inner = WholeHandInnerMap(pro)
    state, command = centred_grasp(pro, pro.q_default)
    result = inner.torque(state, ObjectCommand(**{**command.__dict__, **field}))
    assert result.status == Status.FALLBACK and result.fallback
    assert in_limits(pro, result.tau) and np.isfinite(result.tau).all()


def test_table_carries_a_cube_pushed_onto_it(pro):
    """At the floor a downward reference meets a_z >= 0 and the table's support."""
    state, command = centred_grasp(pro, pro.q_default, acceleration=np.array([0.0, 0.0, -2.0]))
    command = ObjectCommand(**{**command.__dict__, "cube_position": np.array([0.0, 0.0, 0.033])})
    inner = WholeHandInnerMap(pro, friction=1.0)
    result = inner.torque(state, command)
    plan = inner.last_plan
    assert plan is not None and plan["table_force"].size == 1, result.detail
    assert plan["acceleration"][2] >= -1e-9
    total = plan["forces"].sum(axis=0) + np.array([0.0, 0.0, plan["table_force"][0]])
    np.testing.assert_allclose(total, 0.094 * (plan["acceleration"] - GRAVITY), atol=1e-9)


# --------------------------------------------------------------------------- MuJoCo


@pytest.fixture(scope="module")
def held_states():
    """Full MuJoCo states of a real episode (qp-triangle, exact pose) with the cube held."""
    hand = trifingerpro(tau_max=0.396)
    sim = Simulator(hand)
    controller = make_controller(hand, inner="qp", grasp="triangle")
    trajectory = Trajectory(np.array([0]), np.array([[0.05, 0.02, 0.07]]))
    obs = sim.reset()
    controller.reset(trajectory)
    states, held = [], 0
    for _ in range(2500):
        obs = sim.step(controller.step(obs))
        held = held + 1 if controller.outer.grasp_held else 0
        if held in (100, 400, 700):
            states.append((sim.data.qpos.copy(), sim.data.qvel.copy()))
        if len(states) == 3:
            break
    assert len(states) == 3, "the grasp did not close and hold"
    return hand, sim, states


def face_normals(rotation, centre, tips):
    """The inward normal of the cube face each tip is on."""
    normals = []
    for p in tips:
        local = rotation.T @ (centre - p)
        axis = int(np.argmax(np.abs(local)))
        n = np.zeros(3)
        n[axis] = np.sign(local[axis])
        normals.append(rotation @ n)
    return np.array(normals)


def test_plan_matches_mujoco_inverse_dynamics(held_states):
    """On held MuJoCo states, mj_inverse of the planned accelerations (contacts off)
    gives, on the hand joints, tau - J^T f, and on the cube its planned contact wrench;
    the MuJoCo tip accelerations equal the cube-point accelerations. Tolerance 1e-9."""
    hand, sim, states = held_states
    model, data = sim.model, sim.data
    inner = WholeHandInnerMap(hand, cube_inertia=float(model.body("cube").inertia[0]))
    rng = np.random.default_rng(0)
    sites = [model.site(f"tip_{k}").id for k in range(3)]
    flags = model.opt.disableflags
    try:
        for qpos, qvel in states:
            q, dq, centre = qpos[:9], qvel[:9], qpos[9:12]
            rotation = np.zeros(9)
            mujoco.mju_quat2Mat(rotation, qpos[12:16])
            rotation = rotation.reshape(3, 3)
            omega = rotation @ qvel[12:15]  # MuJoCo's free joint: body-frame angular speed
            state = hand.state(q, dq)
            tips = state.tip_positions
            normals = face_normals(rotation, centre, tips)
            command = ObjectCommand(
                forces=np.zeros((3, 3)),
                grasp_held=True,
                cube_position=centre,
                contact_normals=normals,
                cube_rotation=rotation,
                cube_velocity=qvel[9:12],
                cube_angular_velocity=omega,
                acceleration=rng.normal(0.0, 0.5, 3),
                angular_acceleration=rng.normal(0.0, 2.0, 3),
                squeeze=1.0,
                tip_targets=tips.copy(),
            )
            result = inner.torque(state, command)
            plan = inner.last_plan
            assert plan is not None, result.detail
            f = plan["forces"]
            data.qpos[:] = qpos
            data.qvel[:] = qvel
            data.qacc[:] = 0.0
            data.qacc[:9] = plan["ddq"]
            data.qacc[9:12] = plan["acceleration"]
            data.qacc[12:15] = rotation.T @ plan["angular_acceleration"]
            model.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
            mujoco.mj_inverse(model, data)
            hand_force = result.tau - state.jacobian.T @ f.ravel()
            np.testing.assert_allclose(data.qfrc_inverse[:9], hand_force, atol=1e-9)
            table = plan["table_force"][0] if plan["table_force"].size else 0.0
            wrench = f.sum(axis=0) + np.array([0.0, 0.0, table])
            moment = np.cross(tips + hand.tip_radius * normals - centre, f).sum(axis=0)
            np.testing.assert_allclose(data.qfrc_inverse[9:12], wrench, atol=1e-9)
            np.testing.assert_allclose(data.qfrc_inverse[12:15], rotation.T @ moment, atol=1e-9)
            mujoco.mj_rnePostConstraint(model, data)
            acc = np.zeros(6)
            r = tips - centre
            for k, site in enumerate(sites):
                mujoco.mj_objectAcceleration(model, data, mujoco.mjtObj.mjOBJ_SITE, site, acc, 0)
                tip_acc = acc[3:] + GRAVITY  # MuJoCo's accelerations carry -g
                point = (
                    plan["acceleration"]
                    + np.cross(plan["angular_acceleration"], r[k])
                    + np.cross(omega, np.cross(omega, r[k]))
                )
                np.testing.assert_allclose(tip_acc, point, atol=1e-9)
    finally:
        model.opt.disableflags = flags


# --------------------------------------------------------------------------- the carry


def rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_estimator_tracks_a_rigid_carry_through_a_late_slow_pose():
    """Tips moving rigidly with the cube; the pose refreshed every 100 steps and 90
    steps late: the estimate is the present pose and velocity."""
    estimator = CubeEstimator(pose_delay_steps=90, velocity_time_constant=0.0)
    local = np.array([[0.04, 0.0, 0.0], [-0.02, 0.035, 0.0], [-0.02, -0.035, 0.01]])
    velocity, spin = np.array([0.1, -0.05, 0.02]), 0.5  # [m/s], [rad/s] about z

    def pose(k):
        t = 1e-3 * k
        return np.array([0.0, 0.0, 0.05]) + velocity * t, rotation_z(spin * t)

    observed = pose(0)
    for k in range(600):
        c, R = pose(k)
        if k >= 90 and (k - 90) % 100 == 0:
            observed = pose(k - 90)
        tips = c + local @ R.T
        omega = np.array([0.0, 0.0, spin])
        tip_velocities = velocity + np.cross(omega, tips - c)
        estimator.update(k, observed[0], observed[1], tips, tip_velocities, held=True)
    np.testing.assert_allclose(estimator.position, c, atol=1e-9)
    np.testing.assert_allclose(estimator.rotation, R, atol=1e-9)
    np.testing.assert_allclose(estimator.velocity, velocity, atol=1e-9)
    np.testing.assert_allclose(estimator.angular_velocity, [0.0, 0.0, spin], atol=1e-9)
    # the delivered pose alone is 90 to 189 steps old: up to 2 cm behind
    assert np.linalg.norm(observed[0] - c) > 0.01


def test_rotation_vector_inverts_the_exponential():
    rng = np.random.default_rng(1)
    for angle in (1e-8, 0.3, 2.0, np.pi - 1e-9):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        v = rotation_vector(R)
        assert np.isclose(np.linalg.norm(v), angle, atol=1e-6)
        np.testing.assert_allclose(np.abs(v @ axis), angle, atol=1e-6)


def test_wholehand_controller_carries_the_cube(pro):
    """A short real episode (exact pose): the grasp closes, the whole-hand QP plans every
    held step without a fallback, and the cube moves toward the goal."""
    hand = trifingerpro(tau_max=0.396)
    sim = Simulator(hand)
    controller = make_controller(
        hand,
        inner="wholehand",
        grasp="triangle",
        joint_damping=JOINT_DAMPING,
        estimator=CubeEstimator(pose_delay_steps=0),
    )
    goal = np.array([0.0, 0.06, 0.07])
    trajectory = Trajectory(np.array([0]), goal[None])
    obs = sim.reset()
    controller.reset(trajectory)
    start = None
    for _ in range(1600):
        obs = sim.step(controller.step(obs))
        assert np.all(np.abs(obs.tau) <= hand.tau_max + 1e-12)
        if start is None and controller.outer.grasp_held:
            start = np.linalg.norm(sim.cube_pose()[0] - goal)
    assert start is not None, "the grasp did not close"
    stats = controller.inner.stats
    assert stats["plans"] > 400 and stats["fallbacks"] == 0
    assert np.linalg.norm(sim.cube_pose()[0] - goal) < 0.7 * start
    info = controller.episode_info()
    assert info["force_closure_steps"] == stats["plans"]
    assert info["force_closure_fraction"] > 0.9


def test_contact_force_cone_rows_hold_inside_the_pyramid_only(pro):
    """The rows on the force variables: a force inside the pyramid (and the normal
    bounds) meets them with zero slack; one outside needs slack."""
    inner = WholeHandInnerMap(pro, friction=0.5, friction_margin=1.0, n_faces=8)
    state, command = centred_grasp(pro, pro.q_default)
    step = inner.step_data(state, command)
    rows = inner.force_cone.compute(state, step)
    var = step.variables
    slope = 0.5 * np.cos(np.pi / 8)
    for tangential, inside in ((0.9 * slope, True), (1.2 * 0.5, False)):
        x = np.zeros(var.n)
        for i, n in enumerate(step.contact_normals):
            t = np.cross(n, [0.0, 0.0, 1.0])
            t /= np.linalg.norm(t)
            x[var.force(i)] = 1.0 * n + tangential * t  # 1 N normal force
        worst = float(np.max(rows.G @ x - rows.h))
        assert (worst <= 1e-12) is inside
