"""Grasp state machine on synthetic observations: exits, timeouts, drops, regrasps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from handqp.control.grasps import (
    PerimeterGrasp,
    ThreeJawChuckGrasp,
    TriangleGrasp,
    rotation_from_quaternion,
)
from handqp.control.state_machine import (
    TRIFINGERPRO_INIT_TIP_POSITIONS,
    GraspStateMachine,
    Phase,
    StateMachineConfig,
)
from handqp.errors import HandQPWarning, InvalidInput

TIP = 0.01  # the TriFingerPro's fingertip radius, handqp.trifingerpro().tip_radius [m]

DT = 0.001
CUBE = np.array([0.0, 0.0, 0.0325])
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
INIT = TRIFINGERPRO_INIT_TIP_POSITIONS
PUSH = np.full((3, 3), 0.2)  # every tip force norm 0.35 N > 0.1 N
NO_FORCE = np.zeros((3, 3))


class Driver:
    """Feeds the machine synthetic observations at 1 kHz simulated time."""

    def __init__(self, machine: GraspStateMachine) -> None:
        self.machine = machine
        self.k = 0

    @property
    def t(self) -> float:
        """Time of the next step [s]."""
        return self.k * DT

    def step(self, tips, cube=CUBE, quat=IDENTITY, forces=NO_FORCE) -> Phase:
        phase = self.machine.update(self.t, tips, cube, quat, forces)
        self.k += 1
        return phase


def nudge(points: np.ndarray, offset) -> np.ndarray:
    """Move the second fingertip by ``offset`` (the stacked error is then ||offset||)."""
    moved = points.copy()
    moved[1] += offset
    return moved


def grasp_to_hold(driver: Driver, cube=CUBE) -> np.ndarray:
    """Walk GoToInit -> Align -> Lower -> Into -> MoveToGoal; return the grasp tips."""
    m = driver.machine
    assert driver.step(INIT, cube) is Phase.ALIGN
    assert driver.step(m.targets.above, cube) is Phase.LOWER
    assert driver.step(m.targets.lowered, cube) is Phase.INTO
    tips = m.targets.tip_targets
    for _ in range(50):
        assert driver.step(tips, cube, forces=PUSH) is Phase.INTO
    assert driver.step(tips, cube, forces=PUSH) is Phase.MOVE_TO_GOAL
    return tips


def test_init_tips_match_forward_kinematics():
    pytest.importorskip("pinocchio")
    from handqp.hand_state import HandState
    from handqp.hands import trifingerpro

    hand = trifingerpro()
    state = HandState.compute(hand, np.tile([0.5, 1.2, -2.4], 3), np.zeros(9))
    np.testing.assert_allclose(state.tip_positions, INIT, atol=1e-6)


def test_go_to_init_then_align_with_2cm_stacked_tolerance():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    assert m.phase is Phase.GO_TO_INIT and not m.grasp_held
    np.testing.assert_array_equal(m.tip_targets, INIT)
    off = INIT.copy()
    off[0, 0] += 0.012
    off[1, 1] += 0.017  # stacked norm 0.0208 >= 0.02: stay
    assert d.step(off) is Phase.GO_TO_INIT
    off[1, 1] = INIT[1, 1] + 0.015  # stacked norm 0.0192
    assert d.step(off) is Phase.ALIGN
    assert m.phase_changed
    assert isinstance(m.active_grasp, TriangleGrasp)
    np.testing.assert_allclose(
        m.tip_targets, TriangleGrasp(tip_radius=TIP).targets(CUBE, IDENTITY).above
    )


def test_align_and_lower_tolerances():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    d.step(INIT)
    above = m.targets.above
    assert d.step(nudge(above, [0.025, 0.0, 0.0])) is Phase.ALIGN
    assert not m.phase_changed
    assert d.step(nudge(above, [0.0, 0.019, 0.0])) is Phase.LOWER
    lowered = m.targets.lowered
    np.testing.assert_allclose(m.tip_targets, lowered)
    assert d.step(nudge(lowered, [0.0, 0.0, 0.011])) is Phase.LOWER
    assert d.step(nudge(lowered, [0.0, 0.0, 0.009])) is Phase.INTO
    # Into pushes every tip toward the cube centre (seed)
    np.testing.assert_allclose(m.tip_targets, np.tile(CUBE, (3, 1)))


def test_into_needs_every_tip_force_on_more_than_50_steps():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    d.step(INIT)
    d.step(m.targets.above)
    d.step(m.targets.lowered)
    tips = m.targets.tip_targets
    weak = PUSH.copy()
    weak[2] = [0.05, 0.05, 0.0]  # norm 0.07 N < 0.1 N
    for _ in range(200):
        assert d.step(tips, forces=weak) is Phase.INTO
    for _ in range(30):  # squeezing steps need not be consecutive
        d.step(tips, forces=PUSH)
        d.step(tips, forces=NO_FORCE)
    for _ in range(20):
        assert d.step(tips, forces=PUSH) is Phase.INTO
    assert d.step(tips, forces=PUSH) is Phase.MOVE_TO_GOAL  # the 51st
    assert m.grasp_held and m.grasps == 1 and m.regrasps == 0


@pytest.mark.parametrize(
    ("phase_steps", "timeout"),
    [(0, 5.0), (1, 5.0), (2, 10.0)],
    ids=["align", "lower", "into"],
)
def test_timeouts_in_simulated_time(phase_steps, timeout):
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    d.step(INIT)
    if phase_steps >= 1:
        d.step(m.targets.above)
    if phase_steps >= 2:
        d.step(m.targets.lowered)
    phase = m.phase
    start = d.t - DT
    far = INIT  # never reaches the targets, no force
    n = round(timeout / DT)
    for _ in range(n):  # t - start goes up to timeout exactly: still in the phase
        assert d.step(far) is phase
    assert d.t - DT - start == pytest.approx(timeout)
    assert m.timeouts == 0
    assert d.step(far) is Phase.GO_TO_INIT
    assert m.timeouts == 1 and m.drops == 0


def test_timeout_uses_observation_time_not_step_count():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    m.update(0.0, INIT, CUBE, IDENTITY, None)
    assert m.phase is Phase.ALIGN
    assert m.update(4.9, INIT, CUBE, IDENTITY, None) is Phase.ALIGN
    assert m.update(5.2, INIT, CUBE, IDENTITY, None) is Phase.GO_TO_INIT


def test_drop_after_five_failing_checks_in_a_row_then_regrasp():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    tips = grasp_to_hold(d)
    # the hand carries the cube: 5 cm up and a 30 deg yaw, tips moving with it
    half = math.radians(30.0) / 2
    quat = np.array([0.0, 0.0, math.sin(half), math.cos(half)])
    rotation = rotation_from_quaternion(quat)
    cube = CUBE + np.array([0.02, -0.01, 0.05])
    carried = cube + (tips - CUBE) @ rotation.T
    for _ in range(20):
        assert d.step(carried, cube, quat) is Phase.MOVE_TO_GOAL
    # contacts and normals carried with the cube
    normals = TriangleGrasp(tip_radius=TIP).targets(CUBE, IDENTITY).contact_normals @ rotation.T
    np.testing.assert_allclose(m.contact_normals, normals, atol=1e-12)
    expected = (
        cube
        + (
            tips
            + TIP * TriangleGrasp(tip_radius=TIP).targets(CUBE, IDENTITY).contact_normals
            - CUBE
        )
        @ rotation.T
    )
    np.testing.assert_allclose(m.contact_points, expected, atol=1e-12)
    # the cube falls away from the tips (8 cm): four failures, one pass, four failures
    fallen = cube + np.array([0.0, 0.0, -0.08])
    for _ in range(4):
        assert d.step(carried, fallen, quat) is Phase.MOVE_TO_GOAL
    d.step(carried, cube, quat)
    for _ in range(4):
        assert d.step(carried, fallen, quat) is Phase.MOVE_TO_GOAL
    assert m.drops == 0
    assert d.step(carried, fallen, quat) is Phase.GO_TO_INIT  # fifth in a row
    assert m.drops == 1 and not m.grasp_held and m.contact_points is None
    # regrasp from where the cube lies now
    grasp_to_hold(d, cube=fallen + np.array([0.0, 0.0, 0.0]))
    assert m.grasps == 2 and m.regrasps == 1 and m.drops == 1


def test_drop_check_thresholds():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    tips = grasp_to_hold(d)
    # one finger 20.7 cm off: centroid 6.9 cm < 7 cm passes, Frobenius 0.207 > 0.10 fails
    shifted = tips.copy()
    shifted[0] += np.array([0.0, 0.0, 0.069 * 3])
    for _ in range(5):
        d.step(shifted)
    assert m.drops == 1
    m.reset()
    d = Driver(m)
    tips = grasp_to_hold(d)
    # every tip 5.5 cm off along x: centroid 0.055 < 0.07, Frobenius 0.0953 < 0.10
    for _ in range(10):
        assert d.step(tips + np.array([0.055, 0.0, 0.0])) is Phase.MOVE_TO_GOAL
    # 5.9 cm: Frobenius 0.1022 > 0.10 (centroid still fine) -> drop after 5
    for _ in range(4):
        d.step(tips + np.array([0.059, 0.0, 0.0]))
    assert d.step(tips + np.array([0.059, 0.0, 0.0])) is Phase.GO_TO_INIT


def test_perimeter_grasp_is_chosen_once_per_attempt():
    m = GraspStateMachine(PerimeterGrasp(ThreeJawChuckGrasp(tip_radius=TIP)))
    d = Driver(m)
    near_edge = np.array([0.125, 0.0, 0.0325])
    d.step(INIT, near_edge)
    assert isinstance(m.active_grasp, TriangleGrasp)
    # the cube is pushed inside 0.12 m during Align: the grasp does not flip
    d.step(INIT, np.array([0.1, 0.0, 0.0325]))
    assert isinstance(m.active_grasp, TriangleGrasp)
    assert m.targets.name == "triangle"
    m.reset()
    d = Driver(m)
    d.step(INIT, CUBE)
    assert isinstance(m.active_grasp, ThreeJawChuckGrasp)


def test_reset_and_validation():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    grasp_to_hold(d)
    m.reset()
    assert m.phase is Phase.GO_TO_INIT and m.grasps == 0 and m.drops == 0
    with pytest.raises(InvalidInput):
        m.update(float("nan"), INIT, CUBE, IDENTITY, None)
    with pytest.raises(InvalidInput):
        m.update(0.0, INIT[:2], CUBE, IDENTITY, None)
    with pytest.raises(InvalidInput):
        m.update(0.0, INIT, CUBE, np.zeros(4), None)
    with pytest.raises(InvalidInput):
        StateMachineConfig(drop_steps=0)
    with pytest.raises(InvalidInput):
        StateMachineConfig(align_timeout=-1.0)
    with pytest.raises(InvalidInput):
        GraspStateMachine(TriangleGrasp(tip_radius=TIP), init_tip_positions=np.zeros((2, 3)))


# ------------------------------------------------- tip force kinds and fresh plans


def into(driver: Driver, cube=CUBE) -> np.ndarray:
    """Walk to Into; return the tip centres at contact."""
    m = driver.machine
    driver.step(INIT, cube)
    driver.step(m.targets.above, cube)
    assert driver.step(m.targets.lowered, cube) is Phase.INTO
    return m.targets.tip_targets


def test_into_closes_on_position_without_force_information():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    tips = into(d)
    normals = m.targets.contact_normals
    away = tips - 0.005 * normals  # 5 mm from touching: not a contact
    for _ in range(300):
        assert d.step(away, forces=None) is Phase.INTO
    for _ in range(50):
        assert d.step(tips, forces=None) is Phase.INTO
    with pytest.warns(HandQPWarning, match="closed on tip position"):
        assert d.step(tips, forces=None) is Phase.MOVE_TO_GOAL
    assert m.blind_closes == 1 and m.grasps == 1


def test_zero_forces_count_as_unknown_but_a_nonzero_force_does_not():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    tips = into(d)
    with pytest.warns(HandQPWarning):
        for _ in range(51):  # zero vectors: the position rule closes
            phase = d.step(tips, forces=NO_FORCE)
    assert phase is Phase.MOVE_TO_GOAL and m.blind_closes == 1
    m.reset()
    tips = into(d)
    weak = np.full((3, 3), 0.01)  # a sensor that reads: forces decide, too weak here
    for _ in range(int(10.0 / DT)):
        assert d.step(tips, forces=weak) is Phase.INTO
    assert d.step(tips, forces=weak) is Phase.GO_TO_INIT and m.blind_closes == 0


def test_into_closes_on_normal_forces_per_finger():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    tips = into(d)
    normal = np.array([0.3, 0.3, 0.05])  # the third finger below 0.1 N
    for _ in range(100):
        assert d.step(tips + 0.01, forces=normal) is Phase.INTO
    for _ in range(50):
        assert d.step(tips + 0.01, forces=np.full(3, 0.3)) is Phase.INTO
    assert d.step(tips + 0.01, forces=np.full(3, 0.3)) is Phase.MOVE_TO_GOAL
    with pytest.raises(InvalidInput, match=r"\(3, 3\) \(vectors\) or \(3,\)"):
        m.update(d.t, tips, CUBE, IDENTITY, np.zeros(2))


STUCK_CUBE = np.array([-0.035, 0.152, 0.0325])
"""Where qp-chuck's cube came to rest on seed 0 (MuJoCo, before fresh plans): the +y
face 1 cm from the boundary, out of the chuck's reach."""


def test_failed_attempts_time_out_into_turned_plans():
    """Tips that never reach their targets: every phase times out, and each new attempt
    turns the grasp pattern (0, 90, -90, 180 deg), also when GoToInit is unreachable."""
    m = GraspStateMachine(ThreeJawChuckGrasp(tip_radius=TIP))
    d = Driver(m)
    stuck = INIT + 0.05  # far from every target, GoToInit's included
    changes, plans = [], []
    phase = m.phase
    for _ in range(int(52.0 / DT)):
        new = d.step(stuck, STUCK_CUBE)
        if new is not phase:
            changes.append((d.t, new))
            if new is Phase.ALIGN:
                plans.append(m.targets.contact_normals[0].round(6).tolist())
            phase = new
    times = [0.0] + [t for t, _ in changes]
    assert max(np.diff(times)) <= 5.0 + 2 * DT  # no phase outlives its 5 s timeout
    assert [p for _, p in changes[:4]] == [
        Phase.ALIGN,
        Phase.GO_TO_INIT,
        Phase.ALIGN,
        Phase.GO_TO_INIT,
    ]
    # finger 0's face normal of attempts 1..4: -y (the +y face), then turned by 90,
    # -90 and 180 deg; the fifth attempt starts the cycle again
    assert plans[:5] == [[0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
    assert m.timeouts == len(changes)


def test_a_completed_grasp_resets_the_plan_cycle():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    d.step(INIT)
    for _ in range(int(5.0 / DT) + 1):  # Align times out
        d.step(INIT)
    assert m.phase is Phase.GO_TO_INIT
    assert d.step(INIT) is Phase.ALIGN
    assert m.active_grasp.angle == pytest.approx(math.pi / 2)  # a turned plan
    tips = m.targets.tip_targets
    d.step(m.targets.above)
    d.step(m.targets.lowered)
    for _ in range(51):
        d.step(tips, forces=PUSH)
    assert m.grasp_held
    for _ in range(5):  # drop
        d.step(INIT)
    assert m.drops == 1
    d.step(INIT)
    assert isinstance(m.active_grasp, TriangleGrasp)  # untouched pattern again


EDGE_CUBE = np.array([0.063, -0.13, 0.0325])
"""Where qp-chuck dropped the cube on seed 0 (MuJoCo, official world): 14 cm from the
centre, where the chuck's Align targets lie beyond a base joint's limit."""


@pytest.mark.parametrize(
    ("cube", "stall"),
    [(STUCK_CUBE, True), (STUCK_CUBE, False), (EDGE_CUBE, True)],
    ids=["wall-stall-exit", "wall-no-stall-exit", "edge-stall-exit"],
)
def test_replay_of_the_stuck_cube_in_mujoco_never_stalls(cube, stall):
    """Seed-0 cases in the simulator: pinv-chuck with the cube resting near the
    boundary. Every approach phase ends within its timeout. With the stall exit, Align
    and Lower end short of their unreachable targets (and at EDGE_CUBE the grasp
    closes); without it the attempts time out into different plans."""
    from handqp.bench.configs import VARIANTS
    from handqp.control.controller import make_controller
    from handqp.rrc.trajectory import Trajectory
    from handqp.sim import Simulator
    from handqp.sim.camera import OFFICIAL_CAMERA

    hand = VARIANTS["nominal"].hand()
    sim = Simulator(hand, camera=OFFICIAL_CAMERA)
    config = StateMachineConfig() if stall else StateMachineConfig(stall_tolerance=0.0)
    controller = make_controller(hand, inner="pinv", grasp="chuck", state_machine=config)
    controller.reset(Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.07]])))
    machine = controller.outer.state_machine
    obs = sim.reset(cube_position=cube)
    phase, start, longest, plans = machine.phase, 0.0, 0.0, set()
    for _ in range(7000):
        obs = sim.step(controller.step(obs))
        if machine.phase is not phase:
            longest = max(longest, obs.t - start)
            phase, start = machine.phase, obs.t
            if machine.active_grasp is not None:
                plans.add(round(getattr(machine.active_grasp, "angle", 0.0), 6))
        if machine.phase is not Phase.MOVE_TO_GOAL:
            assert obs.t - start <= 10.0 + 0.002  # Into's timeout is the longest
    assert longest > 0
    if stall:
        assert machine.stalled_exits >= 1
        if cube is EDGE_CUBE:
            assert machine.grasps >= 1 and machine.timeouts == 0
    else:
        assert machine.stalled_exits == 0 and len(plans) >= 2


def test_align_ends_on_a_stalled_error_below_the_stall_tolerance():
    cfg = StateMachineConfig()
    for offset, stalls in ((0.03, True), (0.06, False)):
        m = GraspStateMachine(TriangleGrasp(tip_radius=TIP), config=cfg)
        d = Driver(m)
        d.step(INIT)
        stuck = nudge(m.targets.above, [offset, 0.0, 0.0])  # stacked error = offset
        window = round(cfg.stall_window / DT)
        for _ in range(window):  # settled, but not yet for the whole window
            assert d.step(stuck) is Phase.ALIGN
        if stalls:
            assert d.step(stuck) is Phase.LOWER
            assert m.stalled_exits == 1 and m.timeouts == 0
        else:  # beyond the stall tolerance: Align waits for its timeout
            for _ in range(round(cfg.align_timeout / DT) - window):
                assert d.step(stuck) is Phase.ALIGN
            assert d.step(stuck) is Phase.GO_TO_INIT
            assert m.stalled_exits == 0 and m.timeouts == 1


def test_a_slowly_closing_error_is_not_a_stall():
    m = GraspStateMachine(TriangleGrasp(tip_radius=TIP))
    d = Driver(m)
    d.step(INIT)
    above = m.targets.above
    # 4 cm closing at 4 mm/s (4 mm per window of 0.5 s... well above 1 mm)
    for k in range(2500):
        error = 0.04 - 4e-3 * k * DT
        if error < 0.02:
            break
        assert d.step(nudge(above, [error, 0.0, 0.0])) is Phase.ALIGN
    assert m.stalled_exits == 0
    assert d.step(above) is Phase.LOWER
