"""The seed's grasp state machine: GoToInit -> Align -> Lower -> Into -> MoveToGoal.

The phases and their exits are tabled in :mod:`handqp.control.phases`; tip errors are
the norm of the stacked (3 m,) tip error vector, times are simulated time [s]. Align
and Lower end at their tolerance, or short of it once the error has stalled
(:mod:`handqp.control.stall`). Into closes the grasp on tip force, or on tip position
without force information (:mod:`handqp.control.into_contact`).

Fresh plans: each failed attempt (a timeout) turns the next attempt's grasp pattern
about the vertical (:class:`~handqp.control.grasps.TurnedGrasp`) by 0, 90, -90, 180
deg in turn (``StateMachineConfig.plan_turns``); a completed grasp starts the cycle
again at 0. The grasp is chosen (``Grasp.choose``) when GoToInit ends, so a
:class:`~handqp.control.grasps.PerimeterGrasp` decides once per attempt.

Drop check (:mod:`handqp.control.drop_check`): when the grasp closes (Into ->
MoveToGoal) the tip positions are stored in the cube frame; each step they are
carried with the current cube pose and compared with the actual tips (centroids
within 7 cm, the (m, 3) difference within 0.10 m in Frobenius norm).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from handqp.checks import finite_array
from handqp.control.drop_check import carry_grasp, grasp_in_cube_frame, grasp_matches
from handqp.control.grasps import Grasp, GraspTargets, TurnedGrasp
from handqp.control.into_contact import checked_tip_forces, face_gaps, tip_force_magnitudes
from handqp.control.phases import TRIFINGERPRO_INIT_TIP_POSITIONS, Phase, StateMachineConfig
from handqp.control.stall import Stall
from handqp.errors import HandQPWarning, InvalidInput
from handqp.linalg import norm as _norm
from handqp.rotations import rotation_from_quaternion

__all__ = [
    "TRIFINGERPRO_INIT_TIP_POSITIONS",
    "GraspStateMachine",
    "Phase",
    "StateMachineConfig",
]

_TIME_EPS = 1e-9
"""Slack on timeouts [s], so that t = k * dt summed in floats times out at k exactly."""


class GraspStateMachine:
    """Decides the phase of each control step from simulated time, tips and cube.

    Args:
        grasp: the grasp rule (its :meth:`~handqp.control.grasps.Grasp.choose` is
            called when each attempt starts).
        init_tip_positions: GoToInit tip targets, shape (m, 3) [m].
        config: exit conditions and timeouts.

    Call :meth:`reset` at the start of an episode and :meth:`update` once per step.
    """

    def __init__(
        self,
        grasp: Grasp,
        init_tip_positions: np.ndarray = TRIFINGERPRO_INIT_TIP_POSITIONS,
        config: StateMachineConfig | None = None,
    ) -> None:
        if not isinstance(grasp, Grasp):
            raise InvalidInput(f"grasp must be a Grasp, got {type(grasp).__name__}")
        config = StateMachineConfig() if config is None else config
        if not isinstance(config, StateMachineConfig):
            raise InvalidInput(f"config must be a StateMachineConfig, got {type(config).__name__}")
        self.grasp = grasp
        self.n_fingers = grasp.n_fingers
        self.init_tip_positions = finite_array(
            init_tip_positions, (self.n_fingers, 3), "init_tip_positions", "[m]"
        )
        self.config = config
        self._warned_blind = False
        self.reset()

    def reset(self) -> None:
        """Start an episode: GoToInit, all counters at zero."""
        self._phase = Phase.GO_TO_INIT
        self._phase_start: float | None = None
        self._changed = True
        self._active_grasp: Grasp | None = None
        self._targets: GraspTargets | None = None
        self._tip_targets: np.ndarray | None = self.init_tip_positions.copy()
        self._squeeze_steps = 0
        self._touch_steps = 0
        self._force_seen = False
        self._failed_attempts = 0
        self._drop_failures = 0
        # grasp-time tips, contact points and normals in the cube frame, stacked (3 m, 3)
        self._grasp_local: np.ndarray | None = None
        self._contact_points: np.ndarray | None = None
        self._contact_normals: np.ndarray | None = None
        self.drops = 0
        """Number of drops detected in MoveToGoal."""
        self.timeouts = 0
        """Number of GoToInit/Align/Lower/Into timeouts."""
        self.stalled_exits = 0
        """Number of Align/Lower exits on a stalled tip error."""
        self._stall = Stall(self.config.stall_window, self.config.stall_improvement)
        self.blind_closes = 0
        """Number of grasps Into closed on tip position (no force information)."""
        self.grasps = 0
        """Number of completed grasps (entries into MoveToGoal)."""

    @property
    def phase(self) -> Phase:
        """The phase to act in at this step."""
        return self._phase

    @property
    def phase_changed(self) -> bool:
        """True if the last :meth:`update` entered a new phase (or it was the first)."""
        return self._changed

    @property
    def grasp_held(self) -> bool:
        """True while the cube is held (MoveToGoal)."""
        return self._phase is Phase.MOVE_TO_GOAL

    @property
    def regrasps(self) -> int:
        """Completed grasps after the first one [count]."""
        return max(self.grasps - 1, 0)

    @property
    def active_grasp(self) -> Grasp | None:
        """The grasp chosen for the current attempt (None in GoToInit before the first)."""
        return self._active_grasp

    @property
    def targets(self) -> GraspTargets | None:
        """Grasp targets for the current cube pose (None in GoToInit and MoveToGoal)."""
        return self._targets

    @property
    def tip_targets(self) -> np.ndarray | None:
        """Tip targets of the current approach phase, shape (m, 3) [m]: init tips,
        above targets, lowered targets or the cube centre (Into, as in the seed);
        None in MoveToGoal."""
        return None if self._tip_targets is None else self._tip_targets.copy()

    @property
    def contact_points(self) -> np.ndarray | None:
        """Contact points, world frame, shape (m, 3) [m]: planned ones during
        Align/Lower/Into, the grasp-time ones carried with the cube in MoveToGoal."""
        return None if self._contact_points is None else self._contact_points.copy()

    @property
    def contact_normals(self) -> np.ndarray | None:
        """Inward unit normals at :attr:`contact_points`, shape (m, 3)."""
        return None if self._contact_normals is None else self._contact_normals.copy()

    def release(self, t: float) -> None:
        """End a held grasp at time t [s] (a slip the drop check does not see): it
        counts as a drop, and the next step starts over in GoToInit."""
        if self.grasp_held:
            self.drops += 1
            self._enter(Phase.GO_TO_INIT, t)

    def _enter(self, phase: Phase, t: float) -> None:
        self._phase = phase
        self._phase_start = t
        self._changed = True
        self._squeeze_steps = 0
        self._touch_steps = 0
        self._force_seen = False
        self._drop_failures = 0
        self._stall.reset()

    def _fail(self, t: float) -> None:
        """A timeout: back to GoToInit, the next attempt with a fresh plan."""
        self.timeouts += 1
        self._failed_attempts += 1
        self._enter(Phase.GO_TO_INIT, t)

    def _plan(self, cube: np.ndarray, cube_orientation: np.ndarray) -> Grasp:
        """The grasp of the next attempt: the rule's choice, turned after failures."""
        chosen = self.grasp.choose(cube, cube_orientation)
        turns = self.config.plan_turns
        turn = turns[self._failed_attempts % len(turns)]
        return chosen if turn == 0.0 else TurnedGrasp(chosen, turn)

    def _timed_out(self, t: float) -> bool:
        limit = self.config.timeout(self._phase)
        if limit is None:
            return False
        start = t if self._phase_start is None else self._phase_start
        # 1 ns of slack: times summed from float steps land a few ulp off
        return t - start > limit + _TIME_EPS

    def update(
        self,
        t: float,
        tip_positions: np.ndarray,
        cube_position: np.ndarray,
        cube_orientation: np.ndarray,
        tip_forces: np.ndarray | None,
    ) -> Phase:
        """Advance the machine with one observation and return the phase to act in.

        At most one transition per step; the new phase acts at once.

        Args:
            t: simulated time [s].
            tip_positions: fingertip positions, shape (m, 3) [m].
            cube_position: cube centre, shape (3,) [m].
            cube_orientation: cube quaternion (x, y, z, w), shape (4,).
            tip_forces: fingertip contact forces, shape (m, 3) [N], normal forces
                per finger, shape (m,) [N], or None (no force information).
        """
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise InvalidInput(f"t must be a finite time [s], got {t!r}")
        m = self.n_fingers
        tips = finite_array(tip_positions, (m, 3), "tip_positions", "[m]")
        cube = np.asarray(cube_position, dtype=float)
        if cube.shape != (3,) or not np.all(np.isfinite(cube)):
            raise InvalidInput(f"cube_position must be finite, shape (3,) [m], got {cube!r}")
        rotation = rotation_from_quaternion(cube_orientation)
        forces = None if tip_forces is None else checked_tip_forces(tip_forces, m)
        return self.advance(float(t), tips, cube, cube_orientation, rotation, forces)

    def advance(
        self,
        t: float,
        tips: np.ndarray,
        cube: np.ndarray,
        cube_orientation: np.ndarray,
        rotation: np.ndarray,
        forces: np.ndarray | None,
    ) -> Phase:
        """:meth:`update` for inputs the caller has checked: ``t`` finite [s], ``tips``
        a finite (m, 3) float array, ``forces`` a finite (m, 3) array of tip force
        vectors [N], an (m,) array of normal forces [N] or None (no force information),
        ``cube`` a finite (3,) float array, ``rotation`` the (3, 3) rotation (cube to
        world) of the unit quaternion ``cube_orientation``."""
        cfg = self.config
        if self._phase_start is None:
            self._phase_start = t
        self._changed = False
        phase = self._phase
        # the grasp targets at this cube pose and the grasp carried with the cube,
        # each computed at most once per step
        targets: GraspTargets | None = None
        carried: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

        if phase is Phase.GO_TO_INIT:
            reached = _norm((self.init_tip_positions - tips).ravel()) < cfg.init_tolerance
            if reached or self._timed_out(t):
                if not reached:
                    self.timeouts += 1
                self._active_grasp = self._plan(cube, cube_orientation)
                self._enter(Phase.ALIGN, t)
        elif phase is Phase.ALIGN or phase is Phase.LOWER:
            targets = self._active_grasp_targets(cube, rotation)
            goal, tolerance, nxt = (
                (targets.above, cfg.align_tolerance, Phase.LOWER)
                if phase is Phase.ALIGN
                else (targets.lowered, cfg.lower_tolerance, Phase.INTO)
            )
            error = _norm((goal - tips).ravel())
            stalled = self._stall.update(error, t) and error < cfg.stall_tolerance
            if error < tolerance or stalled:
                self.stalled_exits += stalled
                self._enter(nxt, t)
            elif self._timed_out(t):
                self._fail(t)
        elif phase is Phase.INTO:
            targets = self._active_grasp_targets(cube, rotation)
            blind = self._into_counts(tips, targets, forces)
            if max(self._squeeze_steps, self._touch_steps) > cfg.into_confirm_steps:
                if blind:
                    self._blind_close()
                self._close_grasp(tips, cube, rotation, targets)
                self._failed_attempts = 0
                self._enter(Phase.MOVE_TO_GOAL, t)
            elif self._timed_out(t):
                self._fail(t)
        else:  # MOVE_TO_GOAL
            carried = self._carry_grasp(cube, rotation)
            if self._grasp_check(tips, carried[0]):
                self._drop_failures = 0
            else:
                self._drop_failures += 1
                if self._drop_failures >= cfg.drop_steps:
                    self.drops += 1
                    self._enter(Phase.GO_TO_INIT, t)

        self._refresh_targets(cube, rotation, targets, carried)
        return self._phase

    def _into_counts(
        self, tips: np.ndarray, targets: GraspTargets, forces: np.ndarray | None
    ) -> bool:
        """Count this Into step as squeezing and/or touching; True if the phase has no
        force information (forces None, or zero on every step so far)."""
        cfg = self.config
        if forces is not None:
            magnitudes = tip_force_magnitudes(forces)
            if np.any(magnitudes > 0.0):
                self._force_seen = True
            if np.all(magnitudes > cfg.into_force_threshold):
                self._squeeze_steps += 1
        if self._force_seen:
            self._touch_steps = 0
            return False
        assert self._active_grasp is not None
        gaps = face_gaps(
            tips, targets.contact_points, targets.contact_normals, self._active_grasp.tip_radius
        )
        if np.all(gaps < cfg.into_contact_tolerance):
            self._touch_steps += 1
        return True

    def _blind_close(self) -> None:
        self.blind_closes += 1
        if not self._warned_blind:
            self._warned_blind = True
            warnings.warn(
                "no tip force information (tip forces None or zero during Into): the grasp "
                "closed on tip position (every tip within "
                f"{self.config.into_contact_tolerance} m of its face). Pass "
                "Observation.tip_forces (m, 3) [N] or tip_force_sensor (m,) to close on "
                "contact force.",
                HandQPWarning,
                stacklevel=4,
            )

    def _active_grasp_targets(self, cube: np.ndarray, rotation: np.ndarray) -> GraspTargets:
        assert self._active_grasp is not None
        return self._active_grasp._targets(cube, rotation)

    def _close_grasp(
        self,
        tips: np.ndarray,
        cube: np.ndarray,
        rotation: np.ndarray,
        targets: GraspTargets,
    ) -> None:
        """Store the grasp-time tips, contacts and normals in the cube frame."""
        assert self._active_grasp is not None
        self._grasp_local = grasp_in_cube_frame(
            tips, targets.contact_normals, self._active_grasp.tip_radius, cube, rotation
        )
        self.grasps += 1

    def _carry_grasp(
        self, cube: np.ndarray, rotation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grasp-time tips, contact points and normals carried with the cube pose,
        world frame, each (m, 3) (views of one new (3 m, 3) array)."""
        assert self._grasp_local is not None
        m = self.n_fingers
        world = np.empty(self._grasp_local.shape)
        carry_grasp(self._grasp_local, cube, rotation, world)
        return world[:m], world[m : 2 * m], world[2 * m :]

    def _grasp_check(self, tips: np.ndarray, expected: np.ndarray) -> bool:
        """True if the grasp-time tips carried with the cube (``expected``) match the
        actual tips."""
        cfg = self.config
        return bool(
            grasp_matches(tips, expected, cfg.drop_centroid_tolerance, cfg.drop_frobenius_tolerance)
        )

    def _refresh_targets(
        self,
        cube: np.ndarray,
        rotation: np.ndarray,
        targets: GraspTargets | None,
        carried: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> None:
        """Targets of the phase to act in; ``targets`` and ``carried`` are what
        :meth:`advance` computed this step (None: compute them here if needed)."""
        phase = self._phase
        if phase is Phase.GO_TO_INIT:
            self._targets = None
            self._tip_targets = self.init_tip_positions.copy()
            self._contact_points = self._contact_normals = None
        elif phase is Phase.MOVE_TO_GOAL:
            if carried is None:
                carried = self._carry_grasp(cube, rotation)
            self._targets = None
            self._tip_targets = None
            _, self._contact_points, self._contact_normals = carried
        else:
            if targets is None:
                targets = self._active_grasp_targets(cube, rotation)
            self._targets = targets
            self._contact_points = targets.contact_points
            self._contact_normals = targets.contact_normals
            if phase is Phase.ALIGN:
                self._tip_targets = targets.above
            elif phase is Phase.LOWER:
                self._tip_targets = targets.lowered
            else:
                self._tip_targets = np.tile(cube, (self.n_fingers, 1))
