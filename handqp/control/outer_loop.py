"""OuterLoop: state machine + grasp + interpolator + PID -> one CartesianCommand per step.

The outer loop is shared by every controller; only the inner map (pseudo-inverse or
QP) differs. Per step:

1. the active goal is read from the trajectory at ``observation.step``;
2. :class:`~handqp.control.state_machine.GraspStateMachine` picks the phase;
3. approach phases (GoToInit, Align, Lower, Into) use a :class:`~handqp.control.tip_pd.TipPD`
   toward the phase's tip targets, with the seed's per-phase gains;
4. MoveToGoal uses the interpolator's sub-goal and the seed's
   :class:`~handqp.control.pid.CubePID`.

Entering a phase resets that phase's controller; entering MoveToGoal also resets the
interpolator, so each (re)grasp starts its sub-goals from the cube where it is.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, TypeGuard

import numpy as np

from handqp.checks import all_finite, finite_array
from handqp.control.command import CartesianCommand
from handqp.control.grasps import Grasp
from handqp.control.interpolation import Interpolator, MovingSubgoal
from handqp.control.phases import TRIFINGERPRO_INIT_TIP_POSITIONS, Phase, StateMachineConfig
from handqp.control.pid import SEED_SIM_GAINS, CubePID, PIDGains
from handqp.control.state_machine import GraspStateMachine
from handqp.control.tip_pd import (
    SEED_SIM_ALIGN_GAINS,
    SEED_SIM_GOTO_INIT_GAINS,
    SEED_SIM_INTO_GAINS,
    SEED_SIM_LOWER_GAINS,
    TipGains,
    TipPD,
)
from handqp.errors import InvalidInput
from handqp.rotations import rotation_from_quaternion, rotation_matrix
from handqp.rrc.trajectory import Trajectory
from handqp.tip_sensor import normal_force

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.observation import Observation

__all__ = ["ObservedStep", "OuterLoop"]


_FLOAT64 = np.dtype(np.float64)


def _sensed_forces(observation: Observation, m: int) -> np.ndarray | None:
    """The normal force of each finger from ``observation.tip_force_sensor`` [N], or
    None without a sensor reading."""
    reading = getattr(observation, "tip_force_sensor", None)
    return None if reading is None else normal_force(reading, m)


def _is_float_array(x: object, shape: tuple[int, ...]) -> TypeGuard[np.ndarray]:
    """True if ``x`` is a native float64 ndarray of this shape (what
    ``np.asarray(x, dtype=float)`` returns unchanged)."""
    return type(x) is np.ndarray and x.dtype == _FLOAT64 and x.shape == shape


class ObservedStep(NamedTuple):
    """What the outer loop reads of one observation, checked.

    Attributes:
        t: the time [s].
        tips: the tip centres, (m, 3) [m].
        observed_position: the cube centre as observed [m] (with the camera protocol:
            the last delivered pose, captured ``observation.cube_pose_step``), (3,).
        observed_rotation: its orientation, cube to world, (3, 3).
        tip_forces: the measured tip force vectors [N], (m, 3) (zeros when the
            observation has none).
        contact_torque: the observation's contact torque [N m], (nv,), or None.
        goal: the trajectory's goal at the step [m], (3,).
        phase: the state machine's phase after the step.
    """

    t: float
    tips: np.ndarray
    observed_position: np.ndarray
    observed_rotation: np.ndarray
    tip_forces: np.ndarray
    contact_torque: np.ndarray | None
    goal: np.ndarray
    phase: Phase


class OuterLoop:
    """The seed's outer loop, with every part swappable.

    Args:
        n_fingers: number of fingers m of the hand (3 for the TriFinger).
        grasp: grasp rule, built with the hand's tip radius, e.g.
            ``TriangleGrasp(tip_radius=hand.tip_radius)`` (the seed's real-robot grasp);
            required (None raises).
        interpolator: sub-goal generator; :class:`~handqp.control.interpolation.MovingSubgoal`
            (7 cm, the seed code's) by default.
        gains: MoveToGoal PID gains (:data:`~handqp.control.pid.SEED_SIM_GAINS`).
        init_tip_positions: GoToInit tip targets, shape (m, 3) [m].
        config: state-machine exits and timeouts.
        go_to_init_gains, align_gains, lower_gains, into_gains: TipPD gains of the
            approach phases (seed simulation values by default).
    """

    def __init__(
        self,
        n_fingers: int = 3,
        grasp: Grasp | None = None,
        interpolator: Interpolator | None = None,
        gains: PIDGains = SEED_SIM_GAINS,
        init_tip_positions: np.ndarray = TRIFINGERPRO_INIT_TIP_POSITIONS,
        config: StateMachineConfig | None = None,
        go_to_init_gains: TipGains = SEED_SIM_GOTO_INIT_GAINS,
        align_gains: TipGains = SEED_SIM_ALIGN_GAINS,
        lower_gains: TipGains = SEED_SIM_LOWER_GAINS,
        into_gains: TipGains = SEED_SIM_INTO_GAINS,
    ) -> None:
        if grasp is None:
            raise InvalidInput(
                "OuterLoop needs a grasp built with the hand's tip radius, e.g. "
                "TriangleGrasp(tip_radius=hand.tip_radius)"
            )
        interpolator = MovingSubgoal() if interpolator is None else interpolator
        if not isinstance(interpolator, Interpolator):
            raise InvalidInput(f"interpolator must be an Interpolator, got {interpolator!r}")
        if isinstance(n_fingers, bool) or not isinstance(n_fingers, int) or n_fingers < 1:
            raise InvalidInput(f"n_fingers must be an int >= 1, got {n_fingers!r}")
        if not isinstance(grasp, Grasp):
            raise InvalidInput(f"grasp must be a Grasp, got {grasp!r}")
        if grasp.n_fingers != n_fingers:
            raise InvalidInput(
                f"{grasp!r} is a {grasp.n_fingers}-finger grasp; the hand has {n_fingers} fingers"
            )
        self.n_fingers = n_fingers
        self.interpolator = interpolator
        self.state_machine = GraspStateMachine(grasp, init_tip_positions, config)
        self.pid = CubePID(gains)
        self.tip_controllers: dict[Phase, TipPD] = {
            Phase.GO_TO_INIT: TipPD(go_to_init_gains),
            Phase.ALIGN: TipPD(align_gains),
            Phase.LOWER: TipPD(lower_gains),
            Phase.INTO: TipPD(into_gains),
        }
        self._trajectory: Trajectory | None = None
        self._goal_window: tuple[float, float, np.ndarray] | None = None
        self.subgoal: np.ndarray | None = None
        """The sub-goal of the last MoveToGoal step, shape (3,) [m] (None otherwise)."""
        self.goal: np.ndarray | None = None
        """The active trajectory goal at the last step, shape (3,) [m]."""

    @property
    def phase(self) -> Phase:
        """The current phase of the state machine."""
        return self.state_machine.phase

    @property
    def grasp_held(self) -> bool:
        """True while the cube is held."""
        return self.state_machine.grasp_held

    @property
    def drops(self) -> int:
        """Drops detected since :meth:`reset`."""
        return self.state_machine.drops

    @property
    def regrasps(self) -> int:
        """Completed grasps after the first since :meth:`reset`."""
        return self.state_machine.regrasps

    def reset(self, trajectory: Trajectory) -> None:
        """Start an episode that follows ``trajectory`` (anything with ``goal_at(step)``)."""
        if not callable(getattr(trajectory, "goal_at", None)):
            raise InvalidInput("trajectory must provide goal_at(step) -> (3,) goal [m]")
        self._trajectory = trajectory
        self._goal_window = None
        self.state_machine.reset()
        self.pid.reset()
        self.interpolator.reset()
        for controller in self.tip_controllers.values():
            controller.reset()
        self.subgoal = None
        self.goal = None

    def command(self, observation: Observation, state: HandState) -> CartesianCommand:
        """The Cartesian command for this step.

        Args:
            observation: the step's observation (time [s], step, cube pose, tip forces).
            state: the hand state at the observation's (q, dq); its tip positions and
                Jacobians (for tip velocities) are used.
        """
        return self._cartesian(self._read(observation, state), state)

    def _read(self, observation: Observation, state: HandState) -> ObservedStep:
        """The step's checked inputs, with the goal and the phase advanced."""
        if self._trajectory is None:
            raise InvalidInput("call OuterLoop.reset(trajectory) before command()")
        # Check the inputs once here; the parts below take the fast paths that skip
        # their own checks.
        m = self.n_fingers
        tips = np.asarray(state.tip_positions, dtype=float)
        if tips.shape != (m, 3):
            raise InvalidInput(f"state.tip_positions must have shape ({m}, 3), got {tips.shape}")
        goal = self._goal_at(int(observation.step))
        t = float(observation.t)
        cube = observation.cube_position
        quaternion = observation.cube_orientation
        tip_forces = observation.tip_forces
        # the state machine's force input: the vectors, else the scalar sensor's normal
        # forces, else None; the command carries zero vectors when none are measured
        vectors = tip_forces is not None
        if not vectors:
            sensed = _sensed_forces(observation, m)
            tip_forces = np.zeros((m, 3))
        contact_torque = getattr(observation, "contact_torque", None)
        # The usual observation (float arrays of the right shapes, all finite) passes
        # with one sum over every entry: a sum of floats is finite exactly when its
        # terms are, unless huge finite terms overflow it. Anything else goes through
        # the checks one by one, which name the bad input (or convert and pass it).
        if not (
            _is_float_array(cube, (3,))
            and _is_float_array(quaternion, (4,))
            and _is_float_array(tip_forces, (m, 3))
            and math.isfinite(
                t
                + sum(tips.ravel().tolist())
                + sum(cube.tolist())
                + sum(quaternion.tolist())
                + sum(tip_forces.ravel().tolist())
            )
        ):
            cube, quaternion, tip_forces = self._checked_inputs(observation, t, tips)
        if vectors:
            sensed = tip_forces
        if contact_torque is not None:
            contact_torque = finite_array(
                contact_torque, (state.q.shape[0],), "contact_torque", "[N m]"
            )
        rotation = rotation_matrix(quaternion)
        self.goal = goal
        phase = self.state_machine.advance(t, tips, cube, quaternion, rotation, sensed)
        return ObservedStep(t, tips, cube, rotation, tip_forces, contact_torque, goal, phase)

    def _cartesian(self, step: ObservedStep, state: HandState) -> CartesianCommand:
        """The Cartesian command of the step's phase: the approach phases' tip PD, or in
        MoveToGoal the seed's cube PID toward the interpolator's sub-goal."""
        sm = self.state_machine
        tips, cube, phase = step.tips, step.observed_position, step.phase
        if phase is Phase.MOVE_TO_GOAL:
            if sm.phase_changed:
                self.pid.reset()
                self.interpolator.reset()
            self.subgoal = self.interpolator.advance(cube, step.goal)
            forces = self.pid.law(tips, cube, self.subgoal, step.goal, step.t)
        else:
            self.subgoal = None
            controller = self.tip_controllers[phase]
            if sm.phase_changed:
                controller.reset()
            targets = sm.tip_targets
            assert targets is not None
            if controller.gains.k_d > 0:
                velocities = state.tip_velocities
                forces = controller.command(tips, targets, velocities)  # checks velocities
            else:
                forces = controller.law(tips, targets, None)
        return CartesianCommand._from_fields(
            forces=forces,
            phase=phase.value,
            grasp_held=sm.grasp_held,
            contact_points=sm.contact_points,
            contact_normals=sm.contact_normals,
            cube_position=cube.copy(),
            tip_forces=step.tip_forces,
            contact_torque=step.contact_torque,
        )

    def _checked_inputs(
        self, observation: Observation, t: float, tips: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cube position, quaternion and (m, 3) tip forces as float arrays, with
        ``t`` and ``tips`` checked first: the first bad input raises its InvalidInput."""
        m = self.n_fingers
        if not math.isfinite(t):
            raise InvalidInput(f"t must be a finite time [s], got {observation.t!r}")
        if not all_finite(tips):
            raise InvalidInput("state.tip_positions must be finite")
        cube = np.asarray(observation.cube_position, dtype=float)
        if cube.shape != (3,) or not all_finite(cube):
            raise InvalidInput(f"cube_position must be finite, shape (3,) [m], got {cube!r}")
        quaternion = np.asarray(observation.cube_orientation, dtype=float)
        rotation_from_quaternion(quaternion)  # raises for a bad quaternion
        if observation.tip_forces is None:
            tip_forces = np.zeros((m, 3))
        else:
            tip_forces = np.asarray(observation.tip_forces, dtype=float)
            if tip_forces.shape != (m, 3) or not all_finite(tip_forces):
                raise InvalidInput(
                    f"tip_forces must be finite with shape ({m}, 3), got shape {tip_forces.shape}"
                )
        return cube, quaternion, tip_forces

    def _goal_at(self, step: int) -> np.ndarray:
        """The trajectory's goal at ``step``, shape (3,) [m] (a new array).

        A :class:`~handqp.rrc.trajectory.Trajectory` is immutable and holds each goal
        until the next start step, so its goal is looked up only when that window is
        left; any other trajectory is asked every step.
        """
        window = self._goal_window
        if window is not None and window[0] <= step < window[1]:
            return window[2].copy()
        trajectory = self._trajectory
        assert trajectory is not None
        goal = np.asarray(trajectory.goal_at(step), dtype=float)
        if type(trajectory) is Trajectory:
            index = trajectory.active_index(step)
            starts = trajectory.start_steps
            end = float(starts[index + 1]) if index + 1 < len(starts) else math.inf
            self._goal_window = (float(starts[index]), end, goal.copy())
        return goal
