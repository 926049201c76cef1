"""The seed's grasp state machine: GoToInit -> Align -> Lower -> Into -> MoveToGoal.

Phases and exits (seed: ``python/cpc/states/base_states.py`` and
``python/cpc/state_machine.py`` of madan96/benchmark-rrc); tip errors are the norm of
the stacked (3 m,) tip error vector, times are simulated time [s]:

=============  =====================================  ===========================
phase          exit to the next phase                 failure (back to GoToInit)
=============  =====================================  ===========================
GoToInit       tip error to the init tips < 2 cm      (none)
Align          tip error to the above targets < 2 cm  timeout 5 s
Lower          tip error to the lowered targets < 1   timeout 5 s
               cm
Into           every tip force norm above a           timeout 10 s
               threshold on more than 50 steps
MoveToGoal     (stays)                                drop: 5 failing checks in a
                                                      row
=============  =====================================  ===========================

Drop check: when the grasp closes (Into -> MoveToGoal) the tip positions are stored
in the cube frame; each step they are carried with the current cube pose and compared
with the actual tips: the centroids must be within 7 cm and the (m, 3) difference
within 0.10 m (Frobenius norm). The concrete grasp is chosen (``Grasp.choose``) when
GoToInit ends, so a :class:`~handqp.control.grasps.PerimeterGrasp` decides once per
attempt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from handqp.control.drop_check import carry_grasp, grasp_matches
from handqp.control.grasps import Grasp, GraspTargets, rotation_from_quaternion
from handqp.control.vectors import norm as _norm
from handqp.errors import InvalidInput

__all__ = [
    "TRIFINGERPRO_INIT_TIP_POSITIONS",
    "GraspStateMachine",
    "Phase",
    "StateMachineConfig",
]

TRIFINGERPRO_INIT_TIP_POSITIONS = np.array(
    [
        [0.019881, 0.0505, 0.14701],
        [0.033794, -0.042467, 0.14701],
        [-0.053675, -0.008033, 0.14701],
    ]
)
"""TriFingerPro tip positions at the seed's init pose q = [0.5, 1.2, -2.4] per finger,
world frame, shape (3, 3) [m] (forward kinematics of the robot-properties-fingers URDF)."""


_TIME_EPS = 1e-9
"""Slack on timeouts [s], so that t = k * dt summed in floats times out at k exactly."""


class Phase(str, Enum):
    """The phases of the grasp state machine (their values name them in logs)."""

    GO_TO_INIT = "go_to_init"
    ALIGN = "align"
    LOWER = "lower"
    INTO = "into"
    MOVE_TO_GOAL = "move_to_goal"


@dataclass(frozen=True)
class StateMachineConfig:
    """Exit conditions and timeouts of :class:`GraspStateMachine`.

    Attributes:
        init_tolerance: GoToInit ends when the stacked tip error is below this [m].
        align_tolerance: Align ends below this stacked tip error [m].
        lower_tolerance: Lower ends below this stacked tip error [m].
        into_force_threshold: a step counts as "squeezing" when every tip contact force
            norm exceeds this [N]. The seed used 0.04 on the RRC's uncalibrated scalar
            tip sensor (after subtracting its value at the end of GoToInit); 0.1 N of
            contact force is this package's choice.
        into_confirm_steps: Into ends after more than this many squeezing steps (not
            necessarily consecutive, as in the seed).
        align_timeout: Align gives up after this long [s].
        lower_timeout: Lower gives up after this long [s].
        into_timeout: Into gives up after this long [s].
        drop_centroid_tolerance: drop check, centroid distance bound [m].
        drop_frobenius_tolerance: drop check, Frobenius norm bound of the (m, 3) tip
            difference [m].
        drop_steps: this many failing drop checks in a row mean a drop.
    """

    init_tolerance: float = 0.02
    align_tolerance: float = 0.02
    lower_tolerance: float = 0.01
    into_force_threshold: float = 0.1
    into_confirm_steps: int = 50
    align_timeout: float = 5.0
    lower_timeout: float = 5.0
    into_timeout: float = 10.0
    drop_centroid_tolerance: float = 0.07
    drop_frobenius_tolerance: float = 0.10
    drop_steps: int = 5

    def __post_init__(self) -> None:
        """Validate every field."""
        for name in (
            "init_tolerance",
            "align_tolerance",
            "lower_tolerance",
            "into_force_threshold",
            "align_timeout",
            "lower_timeout",
            "into_timeout",
            "drop_centroid_tolerance",
            "drop_frobenius_tolerance",
        ):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("into_confirm_steps", "drop_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInput(f"{name} must be an int >= 1 [steps], got {value!r}")


def _points(name: str, value: np.ndarray, m: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (m, 3) or not np.all(np.isfinite(array)):
        raise InvalidInput(f"{name} must be finite with shape ({m}, 3), got shape {array.shape}")
    return array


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
        self.init_tip_positions = _points("init_tip_positions", init_tip_positions, self.n_fingers)
        self.config = config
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
        self._drop_failures = 0
        # grasp-time tips, contact points and normals in the cube frame, stacked (3 m, 3)
        self._grasp_local: np.ndarray | None = None
        self._contact_points: np.ndarray | None = None
        self._contact_normals: np.ndarray | None = None
        self.drops = 0
        """Number of drops detected in MoveToGoal."""
        self.timeouts = 0
        """Number of Align/Lower/Into timeouts."""
        self.grasps = 0
        """Number of completed grasps (entries into MoveToGoal)."""

    # ------------------------------------------------------------------ properties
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

    # ------------------------------------------------------------------ stepping
    def _enter(self, phase: Phase, t: float) -> None:
        self._phase = phase
        self._phase_start = t
        self._changed = True
        self._squeeze_steps = 0
        self._drop_failures = 0

    def _timed_out(self, t: float) -> bool:
        phase, cfg = self._phase, self.config
        if phase is Phase.ALIGN:
            limit = cfg.align_timeout
        elif phase is Phase.LOWER:
            limit = cfg.lower_timeout
        elif phase is Phase.INTO:
            limit = cfg.into_timeout
        else:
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
            tip_forces: fingertip contact forces, shape (m, 3) [N] (None counts as
                zero force).
        """
        if not isinstance(t, (int, float)) or not math.isfinite(t):
            raise InvalidInput(f"t must be a finite time [s], got {t!r}")
        m = self.n_fingers
        tips = _points("tip_positions", tip_positions, m)
        cube = np.asarray(cube_position, dtype=float)
        if cube.shape != (3,) or not np.all(np.isfinite(cube)):
            raise InvalidInput(f"cube_position must be finite, shape (3,) [m], got {cube!r}")
        rotation = rotation_from_quaternion(cube_orientation)
        forces = np.zeros((m, 3)) if tip_forces is None else _points("tip_forces", tip_forces, m)
        return self.advance(float(t), tips, cube, cube_orientation, rotation, forces)

    def advance(
        self,
        t: float,
        tips: np.ndarray,
        cube: np.ndarray,
        cube_orientation: np.ndarray,
        rotation: np.ndarray,
        forces: np.ndarray,
    ) -> Phase:
        """:meth:`update` for inputs the caller has checked: ``t`` finite [s], ``tips``
        and ``forces`` finite (m, 3) float arrays, ``cube`` a finite (3,) float array,
        ``rotation`` the (3, 3) rotation (cube to world) of the unit quaternion
        ``cube_orientation``."""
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
            if _norm(self.init_tip_positions - tips) < cfg.init_tolerance:
                self._active_grasp = self.grasp.choose(cube, cube_orientation)
                self._enter(Phase.ALIGN, t)
        elif phase is Phase.ALIGN or phase is Phase.LOWER:
            targets = self._active_grasp_targets(cube, rotation)
            goal, tolerance, nxt = (
                (targets.above, cfg.align_tolerance, Phase.LOWER)
                if phase is Phase.ALIGN
                else (targets.lowered, cfg.lower_tolerance, Phase.INTO)
            )
            if _norm(goal - tips) < tolerance:
                self._enter(nxt, t)
            elif self._timed_out(t):
                self.timeouts += 1
                self._enter(Phase.GO_TO_INIT, t)
        elif phase is Phase.INTO:
            if np.all(np.linalg.norm(forces, axis=1) > cfg.into_force_threshold):
                self._squeeze_steps += 1
            if self._squeeze_steps > cfg.into_confirm_steps:
                targets = self._active_grasp_targets(cube, rotation)
                self._close_grasp(tips, cube, rotation, targets)
                self._enter(Phase.MOVE_TO_GOAL, t)
            elif self._timed_out(t):
                self.timeouts += 1
                self._enter(Phase.GO_TO_INIT, t)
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
        radius = self._active_grasp.tip_radius
        contacts = tips + radius * targets.contact_normals
        self._grasp_local = np.concatenate(
            [
                (tips - cube) @ rotation,
                (contacts - cube) @ rotation,
                targets.contact_normals @ rotation,
            ]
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
        :meth:`_update` computed this step (None: compute them here if needed)."""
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
