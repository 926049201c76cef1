"""The MuJoCo scene against Pinocchio, and the physics of the arena and the cube."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import handqp
from handqp.errors import InvalidInput, TimestepMismatch
from handqp.sim.scene import SceneConfig
from handqp.sim.simulator import RRC_JOINT_DAMPING, Simulator


@pytest.fixture(scope="module")
def sim(pro: handqp.HandModel) -> Simulator:
    return Simulator(pro)


def test_same_joint_order(sim: Simulator, pro: handqp.HandModel) -> None:
    names = [sim.model.joint(j).name for j in range(pro.nv)]
    assert names == pro.joint_names
    assert [sim.model.actuator(a).trnid[0] for a in range(pro.nv)] == list(range(pro.nv))
    np.testing.assert_allclose(sim.model.actuator_ctrlrange[:, 1], pro.tau_max)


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
    assert 0.39 < worst <= 0.397


def test_damping_is_applied_after_clipping(sim: Simulator) -> None:
    sim.reset()
    sim.data.qvel[:9] = 1.0
    sim.step(np.full(9, 0.1))
    # ctrl held the last physics step's command: clip(0.1 - kd * dq), dq before the step
    assert np.all(sim.data.ctrl[:9] < 0.1)
    np.testing.assert_allclose(RRC_JOINT_DAMPING[:3], [0.08, 0.08, 0.04])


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
