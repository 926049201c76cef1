"""The MuJoCo scene in the official RRC 2021 conditions: friction pairs, cube inertia,
torque clip, camera protocol and tip sensor."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import handqp
from handqp.errors import InvalidInput
from handqp.sim import SceneConfig, Simulator
from handqp.sim.camera import OFFICIAL_CAMERA, CameraProtocol, CubeTracker
from handqp.tip_sensor import normal_force, sensor_reading

# effective pair coefficients of the official simulator (Bullet multiplies the two
# surfaces' lateral friction: tip/link 0.5, cube 1.0, table 1.0, boundary 0.5)
OFFICIAL_PAIRS = {
    "tip-cube": 0.5,
    "link-cube": 0.5,
    "cube-table": 1.0,
    "cube-boundary": 0.5,
    "tip-table": 0.5,
    "tip-boundary": 0.25,
}
HALF = 0.0325


@pytest.fixture(scope="module")
def sim(pro: handqp.HandModel) -> Simulator:
    return Simulator(pro)


def _kind(model: mujoco.MjModel, geom: int) -> str:
    name = model.geom(geom).name
    for prefix, kind in (("tip_geom", "tip"), ("cube", "cube"), ("table", "table")):
        if name.startswith(prefix):
            return kind
    return "boundary" if name.startswith("boundary") else "link"


def _pair_frictions(sim: Simulator) -> dict[str, set[float]]:
    """The sliding friction of every active contact, by pair kind ("tip-cube", ...)."""
    m, d = sim.model, sim.data
    order = ("tip", "link", "cube", "table", "boundary")
    out: dict[str, set[float]] = {}
    for i in range(d.ncon):
        c = d.contact[i]
        kinds = sorted((_kind(m, c.geom1), _kind(m, c.geom2)), key=order.index)
        out.setdefault("-".join(kinds), set()).add(round(float(c.friction[0]), 12))
    return out


def _tip_ik(hand: handqp.HandModel, target: np.ndarray) -> np.ndarray:
    """Joint positions that put finger 0's tip at ``target`` (others at default)."""
    q = hand.q_default.copy()
    for _ in range(100):
        state = hand.state(q)
        jac = state.tip_jacobians[0][:, :3]
        error = target - state.tip_positions[0]
        q[:3] += jac.T @ np.linalg.solve(jac @ jac.T + 1e-9 * np.eye(3), error)
    assert np.linalg.norm(hand.state(q).tip_positions[0] - target) < 1e-9
    return q


def test_scene_pairs_are_the_official_products() -> None:
    assert SceneConfig().pair_friction() == pytest.approx(OFFICIAL_PAIRS)


def test_each_pair_has_the_official_friction_in_the_compiled_model(
    sim: Simulator, pro: handqp.HandModel
) -> None:
    """Put each pair in contact and read the friction MuJoCo gives the contact."""
    m, d = sim.model, sim.data
    seen: dict[str, set[float]] = {}
    # the cube on the table, pushed into the boundary at +x
    sim.reset(cube_position=[0.195 - HALF + 0.001, 0.0, HALF])
    seen.update(_pair_frictions(sim))
    # finger 0's tip 1 mm into the table, and the cube touching it from +y
    tip = np.array([0.0, 0.09, 0.0085])
    sim.reset(q=_tip_ik(pro, tip), cube_position=tip + [0.0, HALF + 0.0085, HALF - tip[2]])
    seen.update(_pair_frictions(sim))
    # the cube around finger 0's lower link, its centre 1 cm below the link's
    sim.reset()
    link = next(
        g
        for g in range(m.ngeom)
        if m.geom_contype[g] == 2 and m.body(m.geom_bodyid[g]).name == "finger_lower_link_0"
    )
    sim.reset(cube_position=d.geom_xpos[link] + [0.0, 0.0, -0.01])
    seen.update(_pair_frictions(sim))
    # a boundary segment (of the fingertips' copy) moved onto finger 0's tip: static
    # geoms follow geom_pos
    sim.reset(q=_tip_ik(pro, np.array([0.0, 0.09, 0.05])))
    wall = m.geom("boundary_tip_8").id
    saved = m.geom_pos[wall].copy()
    try:
        m.geom_pos[wall] = sim.tip_positions()[0] + [0.0, 0.0095 + 0.005 - 0.001, 0.0]
        mujoco.mj_forward(m, d)
        seen.update(_pair_frictions(sim))
    finally:
        m.geom_pos[wall] = saved
    for pair, expected in OFFICIAL_PAIRS.items():
        assert len(seen[pair]) == 1 and seen[pair].pop() == pytest.approx(expected), pair
    # every contact is condim 3: no torsional or rolling friction, as in the official one
    assert set(m.geom_condim) == {3}


def test_cube_inertia_and_torque_clip_are_official(sim: Simulator) -> None:
    m = sim.model
    cube = m.body("cube").id
    np.testing.assert_allclose(m.body_inertia[cube], 7.8976e-5, rtol=1e-4)
    assert m.body_mass[cube] == pytest.approx(0.094)
    np.testing.assert_array_equal(m.body_ipos[cube], 0.0)  # centre of mass at the centre
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], 0.396)
    obs = sim.reset()
    obs = sim.step(np.full(9, 1.0))
    assert np.all(obs.tau <= 0.396)


def _push(sim: Simulator, hand: handqp.HandModel, q: np.ndarray, cube: list, ratio: float):
    """Finger 0 presses 1 N on the cube's +y face and pushes ``ratio`` N along +x;
    returns the tip's displacement over the last 300 ms [m] and its mean contact
    force there [N]."""
    obs = sim.reset(q=q, cube_position=cube)
    forces, start = [], None
    for k in range(400):
        state = hand.state(obs.q, obs.dq)
        tau = state.h + state.tip_jacobians[0].T @ np.array([ratio, -1.0, 0.0])
        obs = sim.step(tau)
        if k == 99:
            start = sim.tip_positions()[0].copy()
        if k >= 100 and k < 150:
            forces.append(obs.tip_forces[0])
    return sim.tip_positions()[0] - start, np.mean(forces, axis=0)


def test_tip_slides_on_the_cube_face_at_the_tip_cube_friction(pro: handqp.HandModel) -> None:
    # a 20 kg cube: the table (mu 1) holds it while the tip slides on it
    heavy = Simulator(pro, SceneConfig(cube_mass=20.0))
    tip = np.array([0.0, 0.09, HALF])
    q = _tip_ik(pro, tip)
    cube = [0.0, tip[1] - HALF - 0.0095 - 0.0005, HALF]
    stuck, _ = _push(heavy, pro, q, cube, 0.45)
    assert np.linalg.norm(stuck) < 5e-4  # inside the cone: the tip holds
    slid, force = _push(heavy, pro, q, cube, 0.55)
    assert slid[0] > 5e-3  # outside it: the tip slips along +x
    # while slipping, the contact force lies on the cone: tangential / normal = 0.5
    assert abs(force[0]) / abs(force[1]) == pytest.approx(0.5, abs=0.02)


def test_cube_slides_on_the_table_at_the_cube_table_friction(pro: handqp.HandModel) -> None:
    sim = Simulator(pro)
    weight = 0.094 * 9.81
    moved = {}
    for ratio in (0.9, 1.1):
        sim.reset(cube_position=[-0.05, -0.05, HALF])
        cube = sim.model.body("cube").id
        for _ in range(300):
            sim.data.xfrc_applied[cube, 0] = ratio * weight
            sim.step(pro.clip_torque(pro.state(sim.observe().q).h))
        moved[ratio] = sim.cube_pose()[0][0] + 0.05
    assert moved[0.9] < 5e-4 and moved[1.1] > 0.02


# ---------------------------------------------------------------- camera protocol


def test_tracker_delivers_the_pose_of_the_latest_trigger_90_steps_late() -> None:
    tracker = CubeTracker(OFFICIAL_CAMERA)
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    tracker.reset(np.array([-1.0, 0.0, 0.0]), quaternion)
    seen = [tracker.observe(k, np.array([k, 0.0, 0.0]), quaternion)[0][0] for k in range(500)]
    # 0..89: the start pose; from 90 + 100 n on, the pose of step 100 n
    expected = [-1.0] * 90 + [100.0 * ((k - 90) // 100) for k in range(90, 500)]
    np.testing.assert_array_equal(seen, expected)
    assert tracker.delivered_true_pose[0][0] == 400.0


def test_simulator_observes_the_camera_pose_and_scores_it(pro: handqp.HandModel) -> None:
    sim = Simulator(pro, camera=OFFICIAL_CAMERA)
    obs = sim.reset(cube_position=[0.05, 0.0, HALF + 0.02])  # the cube falls 2 cm
    true = [sim.cube_pose()[0]]
    seen = [obs.cube_position]
    hold = pro.clip_torque(pro.state(pro.q_default).h)
    for _ in range(300):
        seen.append(sim.step(hold).cube_position)
        true.append(sim.cube_pose()[0])
        np.testing.assert_array_equal(sim.scored_cube_position(), seen[-1])
    # steps 0..189 see the start pose, 190..289 the pose of step 100, then of 200
    np.testing.assert_array_equal(seen[189], true[0])
    np.testing.assert_array_equal(seen[190], true[100])
    np.testing.assert_array_equal(seen[289], true[100])
    np.testing.assert_array_equal(seen[290], true[200])
    assert true[100][2] < true[0][2] - 0.01  # the poses differ: the test can fail


def test_camera_noise_needs_an_rng_and_is_reproducible(pro: handqp.HandModel) -> None:
    noisy = CameraProtocol.with_robot_noise()
    with pytest.raises(InvalidInput, match="rng"):
        Simulator(pro, camera=noisy)
    with pytest.raises(InvalidInput, match="not both"):
        Simulator(pro, None, handqp.sim.Perturbation(), np.random.default_rng(0), camera=noisy)
    runs = []
    for _ in range(2):
        sim = Simulator(pro, rng=np.random.default_rng(4), camera=noisy)
        sim.reset()
        runs.append([sim.step(np.zeros(9)).cube_position for _ in range(200)])
    np.testing.assert_array_equal(runs[0], runs[1])
    error = np.array(runs[0][100]) - sim.scored_cube_position()
    assert 0 < np.linalg.norm(error) < 0.01  # noisy, about 1 mm per axis


@pytest.mark.parametrize(
    "fields",
    [{"update_interval_steps": 0}, {"delay_steps": -1}, {"position_std_m": -1.0}],
)
def test_camera_protocol_rejects_bad_values(fields: dict) -> None:
    with pytest.raises(InvalidInput):
        CameraProtocol(**fields)


# ---------------------------------------------------------------- tip sensor


def test_sensor_reading_is_the_official_formula_and_inverts() -> None:
    force = np.array([-1.0, 0.0, 1.0, 4.75, 9.0])
    np.testing.assert_allclose(sensor_reading(force), [0.0, 0.05, 0.25, 1.0, 1.0])
    np.testing.assert_allclose(normal_force(sensor_reading(force)), [0.0, 0.0, 1.0, 4.75, 4.75])
    with pytest.raises(InvalidInput, match=r"\[0, 1\]"):
        normal_force(np.array([0.5, 1.5, 0.0]))
    with pytest.raises(InvalidInput, match="one reading per finger"):
        normal_force(np.zeros((3, 3)), 3)


def test_simulator_tip_sensor_settings(pro: handqp.HandModel) -> None:
    tip = np.array([0.0, 0.09, HALF])
    q = _tip_ik(pro, tip)
    cube = [0.0, tip[1] - HALF - 0.0095 - 0.0005, HALF]
    readings = {}
    for setting in ("vector", "scalar", "none"):
        sim = Simulator(pro, SceneConfig(cube_mass=20.0), tip_sensor=setting)
        obs = sim.reset(q=q, cube_position=cube)
        for _ in range(100):
            state = pro.state(obs.q, obs.dq)
            obs = sim.step(state.h + state.tip_jacobians[0].T @ np.array([0.0, -2.0, 0.0]))
        readings[setting] = obs
        normal = sim.tip_normal_forces()
    assert readings["vector"].tip_forces is not None
    assert readings["vector"].tip_force_sensor is None
    assert readings["scalar"].tip_forces is None and readings["scalar"].contact_torque is None
    np.testing.assert_allclose(readings["scalar"].tip_force_sensor[0], 2.0 / 5.0 + 0.05, atol=0.01)
    np.testing.assert_allclose(readings["scalar"].tip_force_sensor[1:], 0.05)
    assert normal[0] == pytest.approx(2.0, abs=0.05)
    assert readings["none"].tip_forces is None and readings["none"].tip_force_sensor is None
    with pytest.raises(InvalidInput, match="tip_sensor"):
        Simulator(pro, tip_sensor="force")
