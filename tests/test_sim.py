"""The MuJoCo scene against Pinocchio, and the physics of the arena and the cube."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import handqp
from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
from handqp.control.controller import make_controller
from handqp.errors import InvalidInput, TimestepMismatch
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim.actuation import apply_torque, damped_command
from handqp.sim.scene import SceneConfig
from handqp.sim.simulator import Simulator
from handqp.sim.tip_contacts import FIRST_CONTACT_ROW, HAS_ADHESION
from handqp.tip_sensor import sensor_reading


@pytest.fixture(scope="module")
def sim(pro: handqp.HandModel) -> Simulator:
    return Simulator(pro)


def test_same_joint_order(sim: Simulator, pro: handqp.HandModel) -> None:
    names = [sim.model.joint(j).name for j in range(pro.nv)]
    assert names == pro.joint_names
    assert [sim.model.actuator(a).trnid[0] for a in range(pro.nv)] == list(range(pro.nv))
    # the official simulator's clip (SimFinger.max_motor_torque) equals the hand limit
    np.testing.assert_allclose(sim.model.actuator_ctrlrange[:, 1], np.minimum(pro.tau_max, 0.396))


def test_tips_and_gravity_agree_with_pinocchio(sim: Simulator, pro: handqp.HandModel) -> None:
    rng = np.random.default_rng(0)
    m, d = sim.model, sim.data
    worst_tip, worst_gravity = 0.0, 0.0
    for _ in range(100):
        q = rng.uniform(pro.q_min, pro.q_max)
        sim.reset(q=q)
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        worst_tip = max(worst_tip, np.abs(sim.tip_positions() - pro.tip_positions(q)).max())
        gravity = pro.state(q).g
        worst_gravity = max(worst_gravity, np.abs(d.qfrc_bias[: pro.nv] - gravity).max())
    assert worst_tip < 1e-6
    assert worst_gravity < 1e-6


def test_tip_frame_is_the_centre_of_the_tip_sphere(sim: Simulator, pro: handqp.HandModel) -> None:
    for k in range(3):
        geom = sim.model.geom(f"tip_geom_{k}")
        site = sim.model.site(f"tip_{k}")
        assert geom.size[0] == pytest.approx(0.01)
        np.testing.assert_allclose(geom.pos, site.pos, atol=1e-12)


def test_cube_rests_on_the_table(sim: Simulator) -> None:
    sim.reset(cube_position=[0.05, -0.03, 0.06])  # dropped from 2.75 cm above rest
    lift = np.zeros(9)
    obs = None
    for _ in range(1500):
        obs = sim.step(lift)
    assert obs is not None
    assert obs.cube_position[2] == pytest.approx(0.0325, abs=1e-3)
    assert np.linalg.norm(obs.cube_orientation) == pytest.approx(1.0)


def test_zero_torque_keeps_joints_inside_limits(sim: Simulator, pro: handqp.HandModel) -> None:
    sim.reset()
    q_log = []
    for _ in range(3000):
        q_log.append(sim.step(np.zeros(9)).q)
    q_log = np.array(q_log)
    assert np.all(q_log >= pro.q_min - 1e-3)
    assert np.all(q_log <= pro.q_max + 1e-3)
    assert np.ptp(q_log[:, 0]) > 0.1  # the fingers did fall: the test is not vacuous


def test_actuator_torque_never_exceeds_limit(sim: Simulator) -> None:
    sim.reset()
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(500):
        sim.step(rng.uniform(-5, 5, 9))
        worst = max(worst, np.abs(sim.data.actuator_force).max())
    assert 0.39 < worst <= 0.396


def test_damping_is_applied_after_clipping(sim: Simulator) -> None:
    sim.reset()
    sim.data.qvel[:9] = 1.0
    sim.step(np.full(9, 0.1))
    # ctrl held the last physics step's command: clip(0.1 - kd * dq), dq before the step
    assert np.all(sim.data.ctrl[:9] < 0.1)
    np.testing.assert_allclose(JOINT_DAMPING[:3], [0.08, 0.08, 0.04])


def test_tip_force_points_away_from_the_surface(sim: Simulator, pro: handqp.HandModel) -> None:
    """A tip pressed down on the table feels an upward force of about the push."""
    sim.reset(cube_position=[0.0, 0.0, 0.0325])
    obs = sim.observe()
    push = np.array([0.0, 0.0, -1.0])  # [N] on tip 0
    for _ in range(1500):
        state = pro.state(obs.q, obs.dq)
        tau = state.h + state.tip_jacobians[0].T @ push - 0.05 * obs.dq
        obs = sim.step(pro.clip_torque(tau))
    force = obs.tip_forces[0]
    assert force[2] == pytest.approx(1.0, abs=0.1)
    assert np.linalg.norm(obs.tip_forces[1:]) == 0.0


def test_contact_torque_is_the_contacts_share_of_the_constraint_force(
    sim: Simulator, pro: handqp.HandModel
) -> None:
    """Tips pressed on the table, inside the joint limits: the contacts are the only
    constraint on the hand, so the contact torque is MuJoCo's whole constraint force
    on its joints, and about J^T f of the tip forces (the contact point lies on the tip
    sphere, 1 cm from the tip frame)."""
    sim.reset(cube_position=[0.0, 0.0, 0.0325])
    obs = sim.observe()
    assert np.all(obs.contact_torque == 0.0)  # no contact yet
    push = np.array([0.0, 0.0, -1.0])  # [N] on every tip
    for _ in range(1500):
        state = pro.state(obs.q, obs.dq)
        tau = state.h + state.jacobian.T @ np.tile(push, 3) - 0.05 * obs.dq
        obs = sim.step(pro.clip_torque(tau))
    state = pro.state(obs.q, obs.dq)
    assert np.all((obs.q > pro.q_min + 1e-3) & (obs.q < pro.q_max - 1e-3))
    assert np.linalg.norm(obs.tip_forces, axis=1) == pytest.approx([1.0] * 3, abs=0.1)
    np.testing.assert_allclose(
        obs.contact_torque, sim.data.qfrc_constraint[: pro.nv], rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(
        obs.contact_torque, state.jacobian.T @ obs.tip_forces.ravel(), atol=0.01
    )


def test_contact_torque_leaves_out_the_joint_stops(pro: handqp.HandModel) -> None:
    """A joint driven into its stop in free space: constraint force, no contact torque."""
    sim = Simulator(pro)
    obs = sim.reset(cube_position=[0.0, 0.0, 0.0325])
    for _ in range(500):
        tau = pro.state(obs.q, obs.dq).h  # hold every finger up against gravity
        tau[0] = -pro.tau_max[0]  # but drive finger 0's base joint into q_min
        obs = sim.step(pro.clip_torque(tau))
    assert obs.q[0] < pro.q_min[0] and abs(sim.data.qfrc_constraint[0]) > 0.05
    assert np.all(obs.contact_torque == 0.0)


def test_bad_torque_and_timestep_are_rejected(sim: Simulator, pro: handqp.HandModel) -> None:
    with pytest.raises(InvalidInput, match="shape"):
        sim.step(np.zeros(3))
    with pytest.raises(InvalidInput, match="finite"):
        sim.step(np.full(9, np.nan))
    with pytest.raises(TimestepMismatch, match="whole multiple"):
        Simulator(pro, control_dt=0.0015)
    with pytest.raises(InvalidInput, match="tip_collision"):
        SceneConfig(tip_collision="capsule")


def test_observation_contents(sim: Simulator) -> None:
    obs = sim.reset(cube_yaw=np.pi / 2)
    assert obs.t == 0.0 and obs.step == 0
    np.testing.assert_allclose(obs.cube_orientation, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    obs = sim.step(np.zeros(9))
    assert obs.step == 1 and obs.t == pytest.approx(0.001)
    assert obs.tip_forces.shape == (3, 3)


def test_joint_limit_timeconst_sets_the_joint_stops(pro):
    stiff = Simulator(pro, SceneConfig(joint_limit_timeconst=0.004))
    np.testing.assert_array_equal(stiff.model.jnt_solref[: pro.nv, 0], 0.004)
    default = Simulator(pro)
    np.testing.assert_array_equal(default.model.jnt_solref[: pro.nv, 0], 0.02)  # MuJoCo's
    with pytest.raises(InvalidInput, match="joint_limit_timeconst"):
        SceneConfig(joint_limit_timeconst=0.0)


def reference_tip_forces(sim: Simulator) -> np.ndarray:
    """The tip forces as mujoco.mj_contactForce and numpy give them, contact by contact."""
    forces = np.zeros((len(sim._contacts.tip_geoms), 3))
    tip_of = sim._contacts.tip_of_geom.tolist()
    force6 = np.zeros(6)
    for c in range(sim.data.ncon):
        geom1, geom2 = sim.data.contact.geom[c]
        if tip_of[geom1] < 0 and tip_of[geom2] < 0:
            continue
        mujoco.mj_contactForce(sim.model, sim.data, c, force6)
        world = sim.data.contact.frame[c].reshape(3, 3).T @ force6[:3]
        if tip_of[geom2] >= 0:
            forces[tip_of[geom2]] += world
        if tip_of[geom1] >= 0:
            forces[tip_of[geom1]] -= world
    return forces


def reference_normal_forces(sim: Simulator) -> np.ndarray:
    """Each tip's summed normal force, mujoco.mj_contactForce's first component per
    contact with constraint rows (a tip-tip contact counts for the higher index)."""
    out = np.zeros(len(sim._contacts.tip_geoms))
    tip_of = sim._contacts.tip_of_geom.tolist()
    force6 = np.zeros(6)
    for c in range(sim.data.ncon):
        finger = max(tip_of[g] for g in sim.data.contact.geom[c])
        if finger >= 0 and sim.data.contact.efc_address[c] >= 0:
            mujoco.mj_contactForce(sim.model, sim.data, c, force6)
            out[finger] += force6[0]
    return out


def reference_contact_torque(sim: Simulator) -> np.ndarray:
    """J^T f of the contact rows by numpy masking and mujoco.mj_mulJacTVec."""
    data = sim.data
    if data.ncon == 0 or data.nefc == 0:
        return np.zeros(sim.hand.nv)
    forces = data.efc_force.copy()
    forces[data.efc_type < FIRST_CONTACT_ROW] = 0.0
    out = np.zeros(sim.model.nv)
    mujoco.mj_mulJacTVec(sim.model, data, out, forces)
    return out[: sim.hand.nv]


def test_the_scene_uses_elliptic_cones(sim: Simulator) -> None:
    """contact_forces reads efc_force as elliptic cones lay it out (pyramids differ)."""
    assert sim.model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_compiled_contact_forces_equal_mujocos_on_a_grasp(pro: handqp.HandModel) -> None:
    """Along a closed-loop grasp and lift (tips on the cube, the cube on the table, joint
    stops), the compiled tip forces and contact torque are those of mj_contactForce and
    mj_mulJacTVec."""
    variant = VARIANTS["nominal"]
    sim = Simulator(pro)
    controller = make_controller(pro, **CONFIGS["pinv-triangle"].controller_kwargs())
    controller.reset(variant_trajectory(variant, 0))
    obs = sim.reset()
    worst_force, worst_torque, grasped, tip_contacts = 0.0, 0.0, 0, 0
    worst_normal = 0.0
    for k in range(1500):
        obs = sim.step(controller.step(obs))
        if k % 5:
            continue
        worst_force = max(worst_force, np.abs(obs.tip_forces - reference_tip_forces(sim)).max())
        normal = sim.tip_normal_forces() - reference_normal_forces(sim)
        worst_normal = max(worst_normal, np.abs(normal).max())
        # the observation's pass over the contacts gives the same sums, bit for bit
        np.testing.assert_array_equal(sim.last_tip_normal_forces, sim.tip_normal_forces())
        torque = reference_contact_torque(sim)
        worst_torque = max(worst_torque, np.abs(obs.contact_torque - torque).max())
        grasped += bool(np.all(np.linalg.norm(obs.tip_forces, axis=1) > 0.1))
        tip_contacts += sum(
            int(sim._contacts.tip_of_geom[g1] >= 0 or sim._contacts.tip_of_geom[g2] >= 0)
            for g1, g2 in sim.data.contact.geom
        )
    assert grasped > 50 and tip_contacts > 300  # not vacuous: every tip on the cube
    assert worst_force <= 1e-12
    assert worst_torque == 0.0  # the same MuJoCo call on the same forces
    assert worst_normal == 0.0  # the same sums in the same order
    # the methods agree with the observation
    np.testing.assert_array_equal(sim.tip_forces(), obs.tip_forces)
    np.testing.assert_array_equal(sim.contact_torque(), obs.contact_torque)
    if HAS_ADHESION:  # mj_contactForce subtracts a contact's adhesion: so must we
        sim.data.contact.adhesion[: sim.data.ncon] = 0.25
        with_adhesion = sim.tip_forces()
        assert np.abs(with_adhesion - obs.tip_forces).max() > 0.1
        np.testing.assert_allclose(with_adhesion, reference_tip_forces(sim), rtol=0, atol=1e-12)
        normal = sim.tip_normal_forces()
        assert np.abs(normal - reference_normal_forces(sim)).max() == 0.0
    # a contact-row buffer too small for the step's rows grows
    sim._contacts.contact_rows = np.zeros(1)
    np.testing.assert_array_equal(sim.contact_torque(), obs.contact_torque)
    assert len(sim._contacts.contact_rows) >= sim.data.nefc


def test_last_tip_normal_forces_follow_the_observation(pro: handqp.HandModel) -> None:
    """Each observation records the tips' normal forces of its state (vector and scalar
    sensors); without a sensor there is none."""
    for sensor in ("vector", "scalar"):
        sim = Simulator(pro, tip_sensor=sensor)
        sim.reset()
        for _ in range(300):  # the fingertips pressed down onto the table
            obs = sim.step(np.array([0.0, 0.3, 0.3] * 3))
        normals = sim.last_tip_normal_forces
        assert normals is not None and normals.max() > 0.1, sensor
        np.testing.assert_array_equal(normals, sim.tip_normal_forces())
        if sensor == "scalar":
            np.testing.assert_array_equal(obs.tip_force_sensor, sensor_reading(normals))
        sim.reset()
        np.testing.assert_array_equal(sim.last_tip_normal_forces, sim.tip_normal_forces())
    sim = Simulator(pro, tip_sensor="none")
    sim.reset()
    assert sim.last_tip_normal_forces is None


def test_torque_kernels_clip_like_numpy() -> None:
    rng = np.random.default_rng(5)
    high = rng.uniform(0.1, 1.0, 9)
    low = -high
    applied, command, again = np.zeros(9), np.zeros(9), np.zeros(9)
    for _ in range(200):
        tau = rng.normal(0.0, 1.0, 9)
        dq = rng.normal(0.0, 10.0, 9)
        damping = rng.uniform(0.0, 0.1, 9)
        assert apply_torque(tau, low, high, damping, dq, applied, command)
        np.testing.assert_array_equal(applied, np.minimum(np.maximum(tau, low), high))
        np.testing.assert_array_equal(command, np.clip(applied - damping * dq, low, high))
        damped_command(applied, damping, dq, low, high, again)
        np.testing.assert_array_equal(again, command)
    before = applied.copy(), command.copy()
    for bad in (np.nan, np.inf, -np.inf):
        tau = np.zeros(9)
        tau[4] = bad
        assert not apply_torque(tau, low, high, damping, dq, applied, command)
        np.testing.assert_array_equal(applied, before[0])  # untouched
        np.testing.assert_array_equal(command, before[1])


def test_a_rejected_torque_changes_nothing(sim: Simulator) -> None:
    sim.reset()
    obs = sim.step(np.full(9, 0.1))
    bad = np.full(9, 0.2)
    bad[3] = np.nan
    with pytest.raises(InvalidInput, match="finite"):
        sim.step(bad)
    assert sim.step_count == 1 and sim.time == obs.t
    np.testing.assert_array_equal(sim.observe().tau, obs.tau)
    np.testing.assert_array_equal(sim.step([0.1] * 9).tau, np.full(9, 0.1))  # a list works
