"""OuterLoop on a toy kinematic hand: phases in order, command fields, cube reaches goal."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control import (
    CartesianCommand,
    LinearInterpolation,
    MovingSubgoal,
    NoInterpolation,
    OuterLoop,
    ThreeJawChuckGrasp,
    TriangleGrasp,
)
from handqp.control.state_machine import TRIFINGERPRO_INIT_TIP_POSITIONS
from handqp.errors import InvalidInput
from handqp.hand_state import HandState
from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory

TIP = 0.01  # the TriFingerPro's fingertip radius, handqp.trifingerpro().tip_radius [m]

START_TIPS = np.array([[0.086, 0.061, 0.079], [0.010, -0.105, 0.079], [-0.096, 0.044, 0.079]])
CUBE = np.array([0.0, 0.0, 0.0325])
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def hand_state(tips: np.ndarray) -> HandState:
    """A HandState with the given tips; other fields are placeholders (unused)."""
    return HandState(
        q=np.zeros(9),
        dq=np.zeros(9),
        tip_positions=tips.copy(),
        jacobian=np.zeros((9, 9)),
        h=np.zeros(9),
        g=np.zeros(9),
        M=np.eye(9),
    )


def run(loop: OuterLoop, goal: np.ndarray, steps: int, gain: float = 0.05):
    """Toy plant: tips move by gain * F; tips stop at the faces in Into (and push);
    a held cube moves with the mean tip motion."""
    trajectory = Trajectory(start_steps=np.array([0]), goals=goal[None, :])
    loop.reset(trajectory)
    tips, cube, forces = START_TIPS.copy(), CUBE.copy(), np.zeros((3, 3))
    phases, commands = [], []
    for k in range(steps):
        obs = Observation(
            t=k * 0.001,
            step=k,
            q=np.zeros(9),
            dq=np.zeros(9),
            tau=np.zeros(9),
            cube_position=cube.copy(),
            cube_orientation=IDENTITY,
            tip_forces=forces,
        )
        cmd = loop.command(obs, hand_state(tips))
        commands.append(cmd)
        if not phases or phases[-1] != cmd.phase:
            phases.append(cmd.phase)
        motion = gain * cmd.forces
        if cmd.phase == "into":
            contact = loop.state_machine.targets.tip_targets
            tips = tips + motion
            # a tip that reaches its face stays there and pushes
            reach = np.linalg.norm(contact - cube, axis=1) + 1e-4
            at_face = np.linalg.norm(tips - cube, axis=1) <= reach
            tips[at_face] = contact[at_face]
            forces = np.where(at_face[:, None], 0.3, 0.0) * np.ones((3, 3))
        elif cmd.phase == "move_to_goal":
            shift = motion.mean(axis=0)
            tips = tips + shift
            cube = cube + shift
        else:
            tips = tips + motion
            forces = np.zeros((3, 3))
    return phases, commands, cube


@pytest.mark.parametrize(
    "interpolator", [NoInterpolation(), LinearInterpolation(5), MovingSubgoal()]
)
def test_full_sequence_reaches_the_goal(interpolator):
    goal = np.array([0.05, 0.03, 0.07])
    loop = OuterLoop(grasp=TriangleGrasp(tip_radius=TIP), interpolator=interpolator)
    phases, commands, cube = run(loop, goal, 4000)
    assert phases == ["go_to_init", "align", "lower", "into", "move_to_goal"]
    assert np.linalg.norm(cube - goal) < 0.005
    last = commands[-1]
    assert isinstance(last, CartesianCommand)
    assert last.grasp_held and last.forces.shape == (3, 3)
    assert last.contact_points.shape == (3, 3) and last.contact_normals.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(last.contact_normals, axis=1), 1.0)
    np.testing.assert_allclose(last.cube_position, cube, atol=0.01)
    assert commands[0].phase == "go_to_init" and not commands[0].grasp_held
    assert commands[0].contact_points is None
    assert loop.drops == 0 and loop.regrasps == 0


def test_go_to_init_command_is_the_seed_tip_pd():
    loop = OuterLoop(grasp=ThreeJawChuckGrasp(tip_radius=TIP))
    loop.reset(Trajectory(start_steps=np.array([0]), goals=CUBE[None, :]))
    obs = Observation(
        t=0.0,
        step=0,
        q=np.zeros(9),
        dq=np.zeros(9),
        tau=np.zeros(9),
        cube_position=CUBE,
        cube_orientation=IDENTITY,
        tip_forces=np.zeros((3, 3)),
    )
    cmd = loop.command(obs, hand_state(START_TIPS))
    np.testing.assert_allclose(cmd.forces, 0.5 * (TRIFINGERPRO_INIT_TIP_POSITIONS - START_TIPS))
    assert cmd.phase == "go_to_init" and loop.phase.value == "go_to_init"


def test_measured_contacts_pass_into_the_command():
    loop = OuterLoop(grasp=ThreeJawChuckGrasp(tip_radius=TIP))
    loop.reset(Trajectory(start_steps=np.array([0]), goals=CUBE[None, :]))
    forces, torque = np.full((3, 3), 0.5), np.linspace(-0.1, 0.1, 9)
    obs = Observation(0.0, 0, np.zeros(9), np.zeros(9), np.zeros(9), CUBE, IDENTITY, forces, torque)
    cmd = loop.command(obs, hand_state(START_TIPS))
    np.testing.assert_array_equal(cmd.tip_forces, forces)
    np.testing.assert_array_equal(cmd.contact_torque, torque)
    obs = Observation(
        0.0, 0, np.zeros(9), np.zeros(9), np.zeros(9), CUBE, IDENTITY, forces, [0.1] * 9
    )
    np.testing.assert_array_equal(loop.command(obs, hand_state(START_TIPS)).contact_torque, 0.1)
    for bad in (np.full(9, np.nan), np.zeros(4), "torque"):
        obs = Observation(
            0.0, 0, np.zeros(9), np.zeros(9), np.zeros(9), CUBE, IDENTITY, forces, bad
        )
        with pytest.raises(InvalidInput, match="contact_torque"):
            loop.command(obs, hand_state(START_TIPS))


def test_outer_loop_validation():
    loop = OuterLoop(grasp=TriangleGrasp(tip_radius=TIP))
    obs = Observation(0.0, 0, np.zeros(9), np.zeros(9), np.zeros(9), CUBE, IDENTITY, None)
    with pytest.raises(InvalidInput):
        loop.command(obs, hand_state(START_TIPS))  # no reset(trajectory) yet
    with pytest.raises(InvalidInput):
        loop.reset(object())  # type: ignore[arg-type]
    with pytest.raises(InvalidInput):
        OuterLoop(n_fingers=4, grasp=TriangleGrasp(tip_radius=TIP))
    with pytest.raises(InvalidInput):
        OuterLoop(grasp=TriangleGrasp(tip_radius=TIP), interpolator="linear")  # type: ignore[arg-type]


def test_command_from_fields_is_the_dataclass():
    import dataclasses

    fields = {
        "forces": np.ones((3, 3)),
        "phase": "move_to_goal",
        "grasp_held": True,
        "contact_points": np.zeros((3, 3)),
        "contact_normals": np.eye(3),
        "cube_position": CUBE.copy(),
    }
    fast = CartesianCommand._from_fields(**fields)
    slow = CartesianCommand(**fields)
    assert [f.name for f in dataclasses.fields(CartesianCommand)] == list(vars(fast))
    for name in vars(slow):
        assert np.array_equal(getattr(fast, name), getattr(slow, name))
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.phase = "none"  # type: ignore[misc]


def test_bad_inputs_are_named_in_order():
    # the inputs are checked at once when they are fine; when not, the first bad one
    # (t, tips, cube, quaternion, tip forces, in this order) is the one reported
    nan3, forces = np.full(3, np.nan), np.zeros((3, 3))
    trajectory = Trajectory(start_steps=np.array([0]), goals=CUBE[None, :])

    def command(t=0.0, tips=START_TIPS, cube=CUBE, quaternion=IDENTITY, tip_forces=forces):
        loop = OuterLoop(grasp=TriangleGrasp(tip_radius=TIP))
        loop.reset(trajectory)
        obs = Observation(t, 0, np.zeros(9), np.zeros(9), np.zeros(9), cube, quaternion, tip_forces)
        return loop.command(obs, hand_state(tips))

    cases = [
        ({"t": np.nan, "tips": np.full((3, 3), np.nan)}, "t must be"),
        ({"tips": np.full((3, 3), np.nan), "cube": np.zeros(2)}, "tip_positions must be finite"),
        ({"cube": nan3, "quaternion": np.zeros(4)}, "cube_position"),
        ({"quaternion": np.zeros(4), "tip_forces": np.full((3, 3), np.inf)}, "zero norm"),
        ({"quaternion": np.array([0.0, np.nan, 0.0, 1.0])}, "quaternion must be finite"),
        ({"tip_forces": np.zeros((2, 3))}, "tip_forces"),
    ]
    for bad, message in cases:
        with pytest.raises(InvalidInput, match=message):
            command(**bad)
    # fine inputs the one-sum test cannot pass: overflowing sums, lists, no tip forces
    huge = np.full((3, 3), 1e308)
    assert np.isfinite(command(tip_forces=huge).forces).all()
    assert command(cube=CUBE.tolist(), quaternion=IDENTITY.tolist(), tip_forces=None).phase
