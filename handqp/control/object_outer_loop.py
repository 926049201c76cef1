r"""ObjectOuterLoop: the seed's outer loop, with an object-level carry while a grasp holds.

The approach phases (GoToInit .. Into) and the drop check are the
:class:`~handqp.control.outer_loop.OuterLoop`'s, unchanged. In MoveToGoal the command
becomes an :class:`~handqp.control.object_command.ObjectCommand` for the whole-hand
inner map, from the :class:`~handqp.control.carry.CarryLaw` (a PID in
cube-acceleration units toward the interpolated reference, the orientation held at the
grasp-time one) and a squeeze: every finger is asked for the normal force
``squeeze``.

A step uses three cube poses, each for its purpose: the *observed* pose (the
observation's, with the camera protocol late and at 10 Hz) drives the state machine
and the drop check (:class:`~handqp.control.outer_loop.ObservedStep`); the *estimated*
pose (:class:`~handqp.control.cube_estimator.CubeEstimator`: the observed pose moved
with the held tips' motion since its capture) drives the carry and the slip guard; the
command carries the estimated pose to the inner map, which plans with it.

A :class:`~handqp.control.slip.SlipGuard` watches the held grasp: during a slip it
raises the squeeze and lowers the carry's speed and acceleration caps, and a large
drift ends the grasp at the next step for a fresh one.

The plan adapts to the cube it holds: a
:class:`~handqp.estimation.MassEstimator` gives the mass the command asks the inner
map to plan with (from the tip forces once the cube is off the table), a
:class:`~handqp.estimation.FrictionEstimator` the friction coefficient of the plan's
pyramids (lowered at each slip episode the guard starts while the cube is off the
table or asked up, recovering while the grasp sticks; the guard reads the forces' usage
against it too). With a lower coefficient the pyramids ask more normal force for the
same load. Optionally (``ObjectGains.stall_time`` > 0), a grasp that holds but cannot
carry is ended for a fresh one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from handqp.control.carry import CarryLaw, ObjectGains
from handqp.control.command import CartesianCommand
from handqp.control.cube_estimator import CubeEstimator
from handqp.control.force_closure import friction_usage
from handqp.control.object_command import ObjectCommand
from handqp.control.outer_loop import ObservedStep, OuterLoop
from handqp.control.slip import DEFAULT_SLIP, SlipGuard, SlipSettings
from handqp.errors import InvalidInput
from handqp.estimation.friction_estimator import FrictionEstimator, FrictionSettings
from handqp.estimation.mass_estimator import MassEstimator, MassSettings
from handqp.rrc.world import CUBE_MASS, TIP_CUBE_FRICTION

if TYPE_CHECKING:
    from handqp.hand_state import HandState
    from handqp.observation import Observation

__all__ = ["ObjectOuterLoop"]


class ObjectOuterLoop(OuterLoop):
    r""":class:`OuterLoop` with the object-level carry in MoveToGoal (see the module).

    Args:
        object_gains: the carry's gains and caps.
        estimator: the cube state estimator (default: the official camera's 90-step
            delay).
        slip: the settings of the slip detection and answer
            (:class:`~handqp.control.slip.SlipGuard`), or None for none.
        mass_estimation: the settings of the online mass estimate, or None (the
            default) to plan with ``model_mass``.
        friction_estimation: the settings of the online friction estimate, or None
            (the default) to plan with ``model_friction``.
        model_mass: the model's cube mass [kg].
        model_friction: the model's tip-cube friction coefficient.
        **outer_options: arguments of :class:`~handqp.control.outer_loop.OuterLoop`.
    """

    def __init__(
        self,
        *args: object,
        object_gains: ObjectGains | None = None,
        estimator: CubeEstimator | None = None,
        slip: SlipSettings | None = DEFAULT_SLIP,
        mass_estimation: MassSettings | None = None,
        friction_estimation: FrictionSettings | None = None,
        model_mass: float = CUBE_MASS,
        model_friction: float = TIP_CUBE_FRICTION,
        **outer_options: object,
    ) -> None:
        super().__init__(*args, **outer_options)  # type: ignore[arg-type]
        self.object_gains = ObjectGains() if object_gains is None else object_gains
        if not isinstance(self.object_gains, ObjectGains):
            raise InvalidInput(f"object_gains must be ObjectGains, got {object_gains!r}")
        self.estimator = CubeEstimator() if estimator is None else estimator
        self.slip_guard = None if slip is None else SlipGuard(slip)
        """The :class:`~handqp.control.slip.SlipGuard` of the held grasp, or None."""
        self.mass_estimator = (
            None if mass_estimation is None else MassEstimator(model_mass, mass_estimation)
        )
        """The cube's :class:`~handqp.estimation.MassEstimator`, or None."""
        self.friction_estimator = (
            None
            if friction_estimation is None
            else FrictionEstimator(model_friction, friction_estimation)
        )
        """The grasp's :class:`~handqp.estimation.FrictionEstimator`, or None."""
        self.carry = CarryLaw(self.object_gains)
        """The :class:`~handqp.control.carry.CarryLaw` of the held grasp."""
        self._model_mass = float(model_mass)
        self._model_friction = float(model_friction)
        self.stall_releases = 0
        self._stall_release = False

    def reset(self, trajectory: object) -> None:
        """Start an episode (see :meth:`OuterLoop.reset`)."""
        super().reset(trajectory)  # type: ignore[arg-type]
        self.estimator.reset()
        if self.slip_guard is not None:
            self.slip_guard.reset()
        if self.mass_estimator is not None:
            self.mass_estimator.reset()
        if self.friction_estimator is not None:
            self.friction_estimator.reset()
        self.stall_releases = 0
        self._stall_release = False
        self.carry.reset()

    def episode_info(self) -> dict[str, object]:
        """The slip guard's counters (``slips``, ``slip_releases``; None without one),
        the grasps ended for a stall (``stall_releases``) and the last mass [kg] and
        friction estimates (``mass_estimate``, ``friction_estimate``; None without
        them)."""
        guard = self.slip_guard
        return {
            "slips": None if guard is None else guard.slips,
            "slip_releases": None if guard is None else guard.releases,
            "stall_releases": self.stall_releases,
            "mass_estimate": self.planning_mass,
            "friction_estimate": self.planning_friction,
        }

    @property
    def planning_mass(self) -> float | None:
        """The cube mass the carry asks the plan to take [kg] (None: the model's)."""
        return None if self.mass_estimator is None else self.mass_estimator.mass

    @property
    def planning_friction(self) -> float | None:
        """The friction coefficient the carry asks the plan to take (None: the model's)."""
        return None if self.friction_estimator is None else self.friction_estimator.friction

    def command(self, observation: Observation, state: HandState) -> CartesianCommand:
        """The fingertip command, or in MoveToGoal the object command (see the module)."""
        guard = self.slip_guard
        if guard is not None and guard.release:  # the last step's drift ends the grasp
            guard.release = False
            self.state_machine.release(float(observation.t))
        elif self._stall_release:  # the last step found the carry stalled
            self._stall_release = False
            self.stall_releases += 1
            self.state_machine.release(float(observation.t))
        step = self._read(observation, state)
        cartesian = self._cartesian(step, state)
        held = self.grasp_held
        self.estimator.update(
            int(observation.step),
            step.observed_position,
            step.observed_rotation,
            step.tips,
            state.tip_velocities,
            held,
            captured_step=observation.cube_pose_step,
        )
        if not held:
            self.carry.reset()
            if guard is not None:
                guard.grasp_ended()
            if self.mass_estimator is not None:
                self.mass_estimator.grasp_ended()
            return cartesian
        return self._carry_command(step, cartesian, observation.tip_forces)

    def _carry_command(
        self, step: ObservedStep, cartesian: CartesianCommand, forces: np.ndarray | None
    ) -> ObjectCommand:
        """The held step's object command: the carry on the estimated pose, the slip
        guard's answer and the estimators' mass and friction; ``forces``: the
        observation's tip force vectors [N] (None where it has none)."""
        est, carry, guard = self.estimator, self.carry, self.slip_guard
        c, R = est.position, est.rotation
        assert cartesian.contact_normals is not None
        carry.hold(step.tips, cartesian.contact_normals, c, R)
        target, error = carry.advance(
            step.t, c, self.goal if self.goal is not None else c, self.subgoal
        )
        self._stall_release = carry.stalled
        gains = self.object_gains
        normals = carry.contact_normals(R)
        off_table = c[2] > gains.rest_height + gains.lift_margin
        lifting = target[2] > c[2] + gains.lift_margin
        friction = self._model_friction
        if self.friction_estimator is not None:
            friction = self.friction_estimator.friction
        squeeze, scale = gains.squeeze, 1.0
        if guard is not None:
            episodes, drifts = guard.slips, guard.drift_signs
            guard.update(step.t, est.slip, forces, normals, friction)
            # a slip of a cube the grasp carries or lifts (not one the table holds
            # still) shows the friction is lower than planned: a new slip episode, or
            # a drift sign within one
            learn = off_table or lifting
            signed = guard.slips > episodes or guard.drift_signs > drifts
            if signed and learn and self.friction_estimator is not None:
                usage = np.inf if forces is None else friction_usage(forces, normals, 0.15)
                self.friction_estimator.slipped(usage)
            squeeze, scale = guard.squeeze(squeeze), guard.cap_scale()
        sticking = guard is None or not guard.active
        starved = False
        if self.mass_estimator is not None:
            # the tip forces carry the whole cube only off the table and sticking (a
            # sliding cube may lean on a finger's link)
            self.mass_estimator.update(
                step.t, forces, est.velocity, off_table and sticking, lifting
            )
            # a hand that cannot lift while its grasp does not drift asks for a
            # steeper cone (a usage sign alone may be a contact holding above mu)
            starved = self.mass_estimator.starved and not (guard is not None and guard.drifting)
        if self.friction_estimator is not None:
            self.friction_estimator.update(step.t, sticking, starved)
        acceleration, angular = carry.accelerations(
            error, est.velocity, R, est.angular_velocity, scale
        )
        return ObjectCommand._from_held_fields(
            forces=cartesian.forces,
            phase=cartesian.phase,
            contact_points=cartesian.contact_points,
            contact_normals=normals,
            cube_position=c,
            tip_forces=cartesian.tip_forces,
            contact_torque=cartesian.contact_torque,
            cube_rotation=R,
            cube_velocity=est.velocity,
            cube_angular_velocity=est.angular_velocity,
            acceleration=acceleration,
            angular_acceleration=angular,
            squeeze=squeeze,
            tip_targets=carry.tip_targets(c, R),
            cube_mass=self.planning_mass,
            friction=self.planning_friction,
        )
