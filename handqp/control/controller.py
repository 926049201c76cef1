"""The controller interface, and HandController: an outer loop and an inner map behind it.

A controller is any object with ``reset(trajectory)`` and ``step(observation) ->
torque`` (:class:`Controller`); it never imports the simulator, so the same object
drives MuJoCo, another simulator or the real robot. :class:`HandController` is the
object the episode runner (or a robot driver) calls. Per step it
computes the :class:`~handqp.hand_state.HandState` once, asks the
:class:`~handqp.control.outer_loop.OuterLoop` for a Cartesian command and the inner
map (pseudo-inverse or QP) for the torque, and keeps per-episode statistics.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from handqp.checks import all_finite
from handqp.control.command import CartesianCommand
from handqp.control.force_closure import ForceClosure
from handqp.control.grasps import Grasp, PerimeterGrasp, ThreeJawChuckGrasp, TriangleGrasp
from handqp.control.inner_map import InnerMap, Status, TorqueResult
from handqp.control.interpolation import (
    Interpolator,
    LinearInterpolation,
    MovingSubgoal,
    NoInterpolation,
)
from handqp.control.outer_loop import OuterLoop
from handqp.control.pid import SEED_SIM_GAINS, PIDGains
from handqp.control.pseudo_inverse import PseudoInverseInnerMap
from handqp.control.state_machine import StateMachineConfig
from handqp.control.tip_pd import TipGains
from handqp.errors import HandQPError, InvalidInput
from handqp.estimation.contact_forces import ContactForceEstimator
from handqp.hand_model import HandModel
from handqp.observation import Observation, check_step
from handqp.rrc.trajectory import Trajectory
from handqp.tip_sensor import normal_force

__all__ = ["Controller", "ControllerStats", "HandController", "make_controller"]


@runtime_checkable
class Controller(Protocol):
    """Anything that maps observations to joint torques."""

    def reset(self, trajectory: Trajectory) -> None:
        """Start a new episode that follows ``trajectory``."""

    def step(self, observation: Observation) -> np.ndarray:
        """Return the joint torque command for this step, shape (nv,) [N m]."""


GRASPS = ("triangle", "chuck", "chuck-perimeter")
WHOLEHAND_OUTER_OPTIONS = (
    "object_gains",
    "estimator",
    "slip",
    "mass_estimation",
    "friction_estimation",
    "force_observer_gain",
)
"""make_controller's options of the whole-hand controller's outer loop and force
estimator (the rest go to the inner map)."""
INTERPOLATIONS = ("none", "linear", "moving")
APPROACH_PHASES = ("go_to_init", "align", "lower", "into")
"""The phases whose tip PD gains ``make_controller(approach_gains=...)`` sets."""
INNER_MAPS = ("pinv", "qp", "wholehand")


@dataclass
class ControllerStats:
    """Counters of one episode.

    Attributes:
        steps: control steps taken.
        clipped: steps where clipping to the torque limits changed the torque.
        fallbacks: steps where the inner map fell back to the clipped closed form.
        invalid_observations: steps whose observation could not be used (safe torque).
        max_slack: largest constraint slack a QP needed.
        step_times: wall time of each step [s].
    """

    steps: int = 0
    clipped: int = 0
    fallbacks: int = 0
    invalid_observations: int = 0
    max_slack: float = 0.0
    step_times: list[float] = field(default_factory=list)


class HandController:
    """Outer loop + inner map, with the ``reset(trajectory)`` / ``step(obs)`` interface.

    Args:
        hand: the hand model (kinematics, limits).
        outer: the outer loop (state machine, grasp, interpolation, PID).
        inner: the inner map, e.g. :class:`PseudoInverseInnerMap` or a QP inner map;
            where its ``state_tip_bias`` is True, each step's state carries the tips'
            dJ dq (``hand.state(q, dq, tip_bias=True)``).
        force_closure: the measured force closure of held grasps (default: the
            official tip-cube friction 0.5 and the QP's f_min 0.3 N).
        force_estimator: estimates the tip forces from proprioception every step
            (:class:`~handqp.estimation.ContactForceEstimator`); where an observation
            carries no force vectors (the official simulator, the robot), the outer
            loop and the meter read its estimate instead. None: no estimate.

    Attributes:
        last_command: the outer loop's command of the last step.
        last_result: the inner map's :class:`TorqueResult` of the last step.
        stats: :class:`ControllerStats` since the last :meth:`reset`.
        force_closure: its :class:`~handqp.control.force_closure.ForceClosure`, updated
            every step from the observed tip forces, the command's contact normals and
            the inner map's planned forces (``last_plan["forces"]``, where it has one).
    """

    def __init__(
        self,
        hand: HandModel,
        outer: OuterLoop,
        inner: InnerMap,
        force_closure: ForceClosure | None = None,
        force_estimator: ContactForceEstimator | None = None,
    ) -> None:
        if outer.n_fingers != hand.n_fingers:
            raise InvalidInput(
                f"outer loop has {outer.n_fingers} fingers, the hand {hand.n_fingers}"
            )
        grasp_radius = outer.state_machine.grasp.tip_radius
        if grasp_radius != hand.tip_radius:
            raise InvalidInput(
                f"the outer loop's grasp plans for a {grasp_radius} m fingertip, the hand's "
                f"is {hand.tip_radius} m; build the grasp with tip_radius=hand.tip_radius"
            )
        self.hand = hand
        self.outer = outer
        self.inner = inner
        self.force_closure = ForceClosure() if force_closure is None else force_closure
        if not isinstance(self.force_closure, ForceClosure):
            raise InvalidInput(f"force_closure must be a ForceClosure, got {force_closure!r}")
        if force_estimator is not None and not isinstance(force_estimator, ContactForceEstimator):
            raise InvalidInput(
                f"force_estimator must be a ContactForceEstimator or None, got {force_estimator!r}"
            )
        self.force_estimator = force_estimator
        self.last_command: CartesianCommand | None = None
        self.last_result: TorqueResult | None = None
        self.stats = ControllerStats()
        self._ready = False

    def reset(self, trajectory: Trajectory) -> None:
        """Start a new episode following ``trajectory``."""
        self.outer.reset(trajectory)
        self.force_closure.reset()
        if self.force_estimator is not None:
            self.force_estimator.reset()
        self.last_command = None
        self.last_result = None
        self.stats = ControllerStats()
        reset_inner = getattr(self.inner, "reset", None)
        if callable(reset_inner):
            reset_inner()
        self._ready = True

    def step(self, observation: Observation) -> np.ndarray:
        """Torque command for this observation [N m]: finite and inside the limits.

        An observation the controller cannot use never raises here, it yields a safe
        torque and counts in ``stats.invalid_observations`` (the reason is in
        ``last_result.status``):

        - joint state unusable (wrong shape or dtype, NaN/inf, a joint speed over
          10 x its limit): zero torque;
        - time, step index, cube pose, quaternion (zero norm included), tip forces or
          tip sensor readings (not finite, outside [0, 1], wrong shape) unusable:
          the clipped gravity compensation ``h(q, dq)`` (zero if that is not finite).

        An inner map whose torque is not finite (e.g. joint speeds so large that
        ``h`` overflows) also gives zero torque, counted in ``stats.fallbacks``.

        Raises:
            InvalidInput: :meth:`reset` was not called first.
        """
        if not self._ready:
            raise InvalidInput("call HandController.reset(trajectory) before step()")
        start = time.perf_counter()
        stats = self.stats
        stats.steps += 1
        try:
            # the tips' dJ dq from the same Pinocchio pass, for an inner map that reads them
            tip_bias = getattr(self.inner, "state_tip_bias", False) is True
            state = self.hand.state(observation.q, observation.dq, tip_bias=tip_bias)
        except HandQPError as err:
            return self._safe(start, np.zeros(self.hand.nv), f"zero torque ({err})")
        sensor_error: InvalidInput | None = None
        if observation.tip_force_sensor is not None:
            try:
                normal_force(observation.tip_force_sensor, self.hand.n_fingers)
            except InvalidInput as err:
                sensor_error = err
        if self.force_estimator is not None:
            observation = self._with_estimated_forces(observation, state, sensor_error is None)
        try:
            check_step(observation.step)
            if sensor_error is not None:
                raise sensor_error
            command = self.outer.command(observation, state)
        except HandQPError as err:
            h = state.h
            tau = self.hand.clip_torque(h) if all_finite(h) else np.zeros(self.hand.nv)
            return self._safe(start, tau, f"holding gravity ({err})")
        result = self.inner.torque(state, command)
        if not all_finite(result.tau):
            result = TorqueResult(
                np.zeros(self.hand.nv),
                Status.FALLBACK,
                fallback=True,
                detail=f"non-finite torque from the inner map ({result.status}): zero torque",
            )
        plan = getattr(self.inner, "last_plan", None)
        self.force_closure.update(
            observation.tip_forces,
            command.contact_normals,
            command.grasp_held,
            None if plan is None else plan["forces"],
        )
        stats.clipped += bool(result.clipped)
        stats.fallbacks += bool(result.fallback)
        stats.max_slack = max(stats.max_slack, float(result.slack))
        self.last_command = command
        self.last_result = result
        stats.step_times.append(time.perf_counter() - start)
        return result.tau

    def _with_estimated_forces(
        self, observation: Observation, state: object, sensor_valid: bool
    ) -> Observation:
        """Update the force estimate; the observation with it where it has no force
        vectors (a valid sensor reading fused along the last held command's contact
        normals)."""
        assert self.force_estimator is not None
        last = self.last_command
        normals = last.contact_normals if last is not None and last.grasp_held else None
        sensor = observation.tip_force_sensor if sensor_valid else None
        try:
            forces = self.force_estimator.update(state, observation.tau, sensor, normals)  # type: ignore[arg-type]
        except (ValueError, TypeError, np.linalg.LinAlgError):
            self.force_estimator.reset()  # an unusable torque or sensor: start again
            return observation
        if observation.tip_forces is not None or forces is None:
            return observation
        return dataclasses.replace(observation, tip_forces=forces)

    def _safe(self, start: float, tau: np.ndarray, what: str) -> np.ndarray:
        """Record an unusable observation and return its safe torque."""
        self.stats.invalid_observations += 1
        self.last_command = None
        self.last_result = TorqueResult(tau, Status.INVALID_OBSERVATION, detail=what)
        self.stats.step_times.append(time.perf_counter() - start)
        return tau

    def episode_info(self) -> dict[str, object]:
        """Counters of the episode so far (used by the episode runner's result)."""
        times = np.asarray(self.stats.step_times) if self.stats.step_times else np.zeros(1)
        steps = max(self.stats.steps, 1)
        return {
            "drops": self.outer.drops,
            "regrasps": self.outer.regrasps,
            "phase": self.outer.phase.value,
            "clipped_fraction": self.stats.clipped / steps,
            "fallbacks": self.stats.fallbacks,
            "invalid_observations": self.stats.invalid_observations,
            "max_slack": self.stats.max_slack,
            "step_time_median_us": float(np.median(times) * 1e6),
            "step_time_p99_us": float(np.percentile(times, 99) * 1e6),
            **self.force_closure.summary(),
            # an outer loop's own counters (the whole-hand carry's slip guard)
            **getattr(self.outer, "episode_info", dict)(),
        }


def _grasp(name: str, yaw_aware: bool, tip_radius: float) -> Grasp:
    if name == "triangle":
        return TriangleGrasp(yaw_aware=yaw_aware, tip_radius=tip_radius)
    if name == "chuck":
        return ThreeJawChuckGrasp(yaw_aware=yaw_aware, tip_radius=tip_radius)
    if name == "chuck-perimeter":
        return PerimeterGrasp(
            ThreeJawChuckGrasp(yaw_aware=yaw_aware, tip_radius=tip_radius),
            TriangleGrasp(yaw_aware, tip_radius=tip_radius),
        )
    raise InvalidInput(f"unknown grasp {name!r}; valid: {', '.join(GRASPS)}")


def _interpolator(name: str) -> Interpolator:
    if name == "none":
        return NoInterpolation()
    if name == "linear":
        return LinearInterpolation()
    if name == "moving":
        return MovingSubgoal()
    raise InvalidInput(f"unknown interpolation {name!r}; valid: {', '.join(INTERPOLATIONS)}")


def _check_controller_arguments(hand: object, inner: object, options: dict) -> None:
    """make_controller's argument checks: the hand's type and the inner map's options."""
    import inspect

    if not isinstance(hand, HandModel):
        raise InvalidInput(
            "make_controller needs a HandModel as its first argument (e.g. "
            f"handqp.hands.trifingerpro()), got {type(hand).__name__} {hand!r:.60}"
        )
    if inner == "pinv":
        cls: type = PseudoInverseInnerMap
    elif inner == "qp":
        from handqp.control.qp_inner_map import QPInnerMap

        cls = QPInnerMap
    elif inner == "wholehand":
        from handqp.control.wholehand_inner_map import WholeHandInnerMap

        cls = WholeHandInnerMap
        outer_only = WHOLEHAND_OUTER_OPTIONS
        options = {k: v for k, v in options.items() if k not in outer_only}
    else:
        raise InvalidInput(f"unknown inner map {inner!r}; valid: {', '.join(INNER_MAPS)}")
    valid = [
        name
        for name, p in inspect.signature(cls).parameters.items()
        if name not in ("hand", "solver") and p.kind is not p.VAR_KEYWORD
    ]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise InvalidInput(
            f"make_controller: unknown option(s) {', '.join(unknown)} for inner={inner!r}; "
            "valid: grasp, interpolation, yaw_aware, gains, state_machine, "
            "init_tip_positions, approach_gains, force_closure"
            + (", solver" if inner != "pinv" else "")
            + (f", {', '.join(WHOLEHAND_OUTER_OPTIONS)}" if inner == "wholehand" else "")
            + (f", {', '.join(valid)}" if valid else "")
        )


def make_controller(
    hand: HandModel,
    *,
    inner: str = "pinv",
    grasp: str = "triangle",
    interpolation: str = "linear",
    yaw_aware: bool = False,
    gains: PIDGains = SEED_SIM_GAINS,
    solver: str = "goldfarb-idnani",
    state_machine: StateMachineConfig | None = None,
    init_tip_positions: np.ndarray | None = None,
    approach_gains: dict[str, TipGains] | None = None,
    force_closure: ForceClosure | None = None,
    **inner_options: object,
) -> HandController:
    """Build a controller by names: the seed's (``inner="pinv"``) or the QP's.

    Args:
        hand: the hand.
        inner: "pinv" (the seed's damped pseudo-inverse), "qp", or "wholehand" (the
            whole-hand QP with the object-level carry; its extra options
            ``object_gains``, ``estimator``, ``slip``, ``mass_estimation`` and
            ``friction_estimation`` (:class:`~handqp.estimation.MassSettings`,
            :class:`~handqp.estimation.FrictionSettings`; None, the default: plan
            with the model's) go to the
            :class:`~handqp.control.object_outer_loop.ObjectOuterLoop`, its model's
            ``cube_mass`` and ``friction`` to both, and ``force_observer_gain`` [1/s]
            builds the tip-force estimate from proprioception,
            :class:`~handqp.estimation.ContactForceEstimator`, which the controller
            reads where the observation carries no force vectors; None, the default:
            no estimate).
        grasp: "triangle", "chuck" or "chuck-perimeter" (chuck, triangle beyond 0.12 m).
        interpolation: "none", "linear" (N equidistant sub-goals) or "moving" (7 cm).
        yaw_aware: choose the grasped faces from the cube's yaw.
        gains: MoveToGoal PID gains.
        solver: QP backend name (for ``inner="qp"`` and ``"wholehand"``).
        state_machine: exits, timeouts and plans of the grasp state machine.
        init_tip_positions: GoToInit tip targets, shape (m, 3) [m] (None: the
            TriFingerPro's, :data:`~handqp.control.phases.TRIFINGERPRO_INIT_TIP_POSITIONS`).
        approach_gains: the tip PD gains of approach phases, by phase ("go_to_init",
            "align", "lower", "into"; a phase left out keeps the seed's).
        force_closure: the :class:`~handqp.control.force_closure.ForceClosure` meter
            (friction and normal-force bound it counts against; None: the default).
        inner_options: keyword arguments of the inner map (among them ``tasks`` and
            ``constraints``: a user's terms, on the torque offset u with ``inner="qp"``,
            on the whole-hand variables x with ``inner="wholehand"``).

    The grasps are built with the hand's fingertip radius, ``hand.tip_radius``.

    Raises:
        InvalidInput: ``hand`` is not a :class:`HandModel`, a name is unknown, or an
            inner option is not one the inner map takes (the message lists them).
        SolverNotFound: an unknown or uninstalled QP backend.
    """
    _check_controller_arguments(hand, inner, inner_options)
    outer_kwargs = {
        "n_fingers": hand.n_fingers,
        "grasp": _grasp(grasp, yaw_aware, hand.tip_radius),
        "interpolator": _interpolator(interpolation),
        "gains": gains,
        "config": state_machine,
    }
    if init_tip_positions is not None:
        outer_kwargs["init_tip_positions"] = np.asarray(init_tip_positions, dtype=float)
    for phase, tip_gains in (approach_gains or {}).items():
        if phase not in APPROACH_PHASES:
            raise InvalidInput(
                f"approach_gains: unknown phase {phase!r}; valid: {', '.join(APPROACH_PHASES)}"
            )
        outer_kwargs[f"{phase}_gains"] = tip_gains
    if inner == "wholehand":
        from handqp.control.object_outer_loop import ObjectOuterLoop
        from handqp.control.slip import DEFAULT_SLIP
        from handqp.rrc.world import CUBE_MASS, TIP_CUBE_FRICTION

        adaptive = {
            name: inner_options.pop(name, None)
            for name in ("mass_estimation", "friction_estimation")
        }
        outer: OuterLoop = ObjectOuterLoop(
            object_gains=inner_options.pop("object_gains", None),  # type: ignore[arg-type]
            estimator=inner_options.pop("estimator", None),  # type: ignore[arg-type]
            slip=inner_options.pop("slip", DEFAULT_SLIP),  # type: ignore[arg-type]
            model_mass=float(inner_options.get("cube_mass", CUBE_MASS)),  # type: ignore[arg-type]
            model_friction=float(inner_options.get("friction", TIP_CUBE_FRICTION)),  # type: ignore[arg-type]
            **adaptive,  # type: ignore[arg-type]
            **outer_kwargs,  # type: ignore[arg-type]
        )
        gain = inner_options.pop("force_observer_gain", None)
        force_estimator = (
            None
            if gain is None
            else ContactForceEstimator(
                hand,
                gain=float(gain),  # type: ignore[arg-type]
                joint_damping=inner_options.get("joint_damping", 0.0),  # type: ignore[arg-type]
            )
        )
    else:
        outer = OuterLoop(**outer_kwargs)  # type: ignore[arg-type]
        force_estimator = None
    if inner == "pinv":
        inner_map: InnerMap = PseudoInverseInnerMap(hand, **inner_options)  # type: ignore[arg-type]
    elif inner == "qp":
        from handqp.control.qp_inner_map import QPInnerMap

        inner_map = QPInnerMap(hand, solver, **inner_options)  # type: ignore[arg-type]
    elif inner == "wholehand":
        from handqp.control.wholehand_inner_map import WholeHandInnerMap

        inner_map = WholeHandInnerMap(hand, solver, **inner_options)  # type: ignore[arg-type]
    else:
        raise InvalidInput(f"unknown inner map {inner!r}; valid: {', '.join(INNER_MAPS)}")
    return HandController(
        hand, outer, inner_map, force_closure=force_closure, force_estimator=force_estimator
    )
