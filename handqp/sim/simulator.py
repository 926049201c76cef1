"""Simulator: steps the MuJoCo scene the way the RRC simulator steps the robot.

Per physics step the commanded torque is clipped to the torque limits (the hand's,
capped at ``SceneConfig.motor_torque_limit``), the RRC's joint damping ``-kd * dq`` is
added, and the sum is clipped again (as in the RRC simulator), then MuJoCo advances
one time step.

What the controller observes is chosen per simulator:

- the cube pose: exact at every step (``camera=None``) or through a
  :class:`~handqp.sim.camera.CameraProtocol` (the official one: refreshed every 100
  steps, 90 steps late);
- the fingertip forces (``tip_sensor``): ``"vector"`` (MuJoCo's contact force
  vectors and the contacts' joint torque), ``"scalar"`` (the TriFingerPro's push
  sensor, one reading per finger, :mod:`handqp.tip_sensor`) or ``"none"``.

An optional :class:`~handqp.sim.perturbation.Perturbation` adds sim-to-real effects
(cube pose rate, delay and noise; per-episode cube mass and friction; actuator delay
and torque noise), drawn from the ``numpy.random.Generator`` passed in. Without one
the simulator is exactly the clean one.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from handqp.errors import InvalidInput, TimestepMismatch
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.rrc.world import JOINT_DAMPING
from handqp.sim.actuation import apply_torque, damped_command
from handqp.sim.camera import CameraProtocol, CubeTracker
from handqp.sim.episode_start import Vector, cube_start_position
from handqp.sim.perturbation import Perturbation
from handqp.sim.perturbation_effects import PerturbationEffects
from handqp.sim.scene import SceneConfig, build_scene
from handqp.sim.tip_contacts import TipContacts
from handqp.tip_sensor import sensor_reading

__all__ = ["TIP_SENSORS", "Simulator"]

TIP_SENSORS = ("vector", "scalar", "none")
"""Valid ``tip_sensor`` settings of :class:`Simulator`."""

# MuJoCo's quaternion (w, x, y, z) read as (x, y, z, w) in one gather
_XYZW = np.array([1, 2, 3, 0])


class Simulator:
    """A hand, the arena and the cube in MuJoCo.

    Args:
        hand: the hand (its URDF, tip frames and limits are used).
        config: scene parameters.
        joint_damping: kd per joint [N m s/rad]; default: the RRC's TriFingerPro
            values when the hand has 9 joints, else zero.
        control_dt: controller period [s]; must be a whole multiple of the physics
            time step. The torque is held over ``control_dt / timestep`` physics steps.
        perturbation: sim-to-real perturbations (None: the clean simulator).
        rng: the generator every perturbation and camera-noise draw comes from;
            required with a perturbation or a noisy camera (seed it for reproducible
            episodes).
        camera: how the cube pose is observed; None: the exact pose at every step.
            A perturbation brings its own cube pose model, so the two exclude each
            other.
        tip_sensor: what the observation carries of the fingertip forces (see the
            module docstring): ``"vector"``, ``"scalar"`` or ``"none"``.

    Attributes:
        last_tip_normal_forces: each fingertip's summed contact normal force at the last
            observation (:meth:`observe`, which :meth:`step` and :meth:`reset` end
            with), shape (m,) [N]: :meth:`tip_normal_forces` of that state, computed
            in the same pass over the contacts as the observation's forces; None
            with ``tip_sensor="none"`` or before the first observation.
    """

    def __init__(
        self,
        hand: HandModel,
        config: SceneConfig | None = None,
        perturbation: Perturbation | None = None,
        rng: np.random.Generator | None = None,
        *,
        joint_damping: Sequence[float] | np.ndarray | None = None,
        control_dt: float = 0.001,
        camera: CameraProtocol | None = None,
        tip_sensor: str = "vector",
    ) -> None:
        self.hand = hand
        self.config = config or SceneConfig()
        self.model = build_scene(hand, self.config)
        self.data = mujoco.MjData(self.model)
        nv = hand.nv
        if joint_damping is None:
            joint_damping = JOINT_DAMPING if nv == 9 else np.zeros(nv)
        self.joint_damping = hand.check_vector(joint_damping, "joint_damping")
        ratio = control_dt / self.config.timestep
        if not np.isfinite(ratio) or ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise TimestepMismatch(
                f"control_dt ({control_dt} s) must be a whole multiple >= 1 of the physics "
                f"time step ({self.config.timestep} s)"
            )
        self.control_dt = float(control_dt)
        self.substeps = int(round(ratio))
        self._tip_sites = [self.model.site(f"tip_{k}").id for k in range(hand.n_fingers)]
        self._contacts = TipContacts(self.model, self.data, hand.n_fingers, nv)
        self._has_cube = self.config.cube
        if self._has_cube:
            self._cube_qpos = self.model.jnt_qposadr[self.model.joint("cube").id]
            self._goal_mocap = self.model.body_mocapid[self.model.body("goal").id]
        self._tau = np.zeros(nv)
        # The per-step hot path works on these, not on fresh lookups each step: the
        # torque limits as the hand has them now, and views of MjData's joint arrays
        # (MuJoCo allocates them once with the MjData; they never move).
        self._tau_max = self.config.torque_limit(hand)
        self._tau_min = -self._tau_max
        self._q_view = self.data.qpos[:nv]
        self._dq_view = self.data.qvel[:nv]
        self._ctrl_view = self.data.ctrl[:nv]
        if self._has_cube:
            a = self._cube_qpos
            self._cube_position_view = self.data.qpos[a : a + 3]
            self._cube_quaternion_view = self.data.qpos[a + 3 : a + 7]  # (w, x, y, z)
        self.step_count = 0
        if perturbation is not None and not isinstance(perturbation, Perturbation):
            raise InvalidInput(f"perturbation must be a Perturbation or None, got {perturbation!r}")
        if perturbation is not None and not isinstance(rng, np.random.Generator):
            raise InvalidInput(
                "a perturbation needs rng=numpy.random.default_rng(seed) "
                f"(a numpy.random.Generator), got {rng!r}"
            )
        self.perturbation = perturbation
        self.rng = rng
        self._effects = (
            None
            if perturbation is None or rng is None
            else PerturbationEffects(perturbation, rng, self.model, self.control_dt, self._has_cube)
        )
        if camera is not None and perturbation is not None:
            raise InvalidInput(
                "give either a camera protocol or a perturbation (which has its own cube "
                "pose model), not both"
            )
        if tip_sensor not in TIP_SENSORS:
            raise InvalidInput(
                f"tip_sensor must be one of {', '.join(TIP_SENSORS)}, got {tip_sensor!r}"
            )
        self.tip_sensor = tip_sensor
        self.camera = camera
        self._tracker = CubeTracker(camera, rng) if camera is not None and self._has_cube else None
        self._seen_cube: tuple[np.ndarray, np.ndarray] | None = None
        self.last_tip_normal_forces: np.ndarray | None = None

    @property
    def cube_mass(self) -> float:
        """The cube's mass in the model now [kg] (per-episode draw when perturbed)."""
        return float(self.model.body_mass[self.model.body("cube").id])

    @property
    def cube_friction(self) -> float:
        """The friction coefficient of the cube's surface in the model now (per-episode
        draw when perturbed); a contact's friction is its product with the partner's."""
        return float(self.model.geom_friction[self.model.geom("cube").id, 0])

    @property
    def tip_cube_friction(self) -> float:
        """The friction coefficient of a fingertip's contact with the cube now: the
        product of the two surfaces' (``SceneConfig.pair_friction``)."""
        return self.cube_friction * self.config.tip_friction

    @property
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    def reset(
        self, q: Vector | None = None, cube_position: Vector | None = None, cube_yaw: float = 0.0
    ) -> Observation:
        """Put the hand at ``q`` (default pose if None) at rest and the cube on the table.

        With a perturbation, this draws the episode's cube mass and friction first.
        """
        effects = self._effects
        if effects is not None and self._has_cube:
            effects.randomise_cube()
        mujoco.mj_resetData(self.model, self.data)
        q = self.hand.q_default if q is None else self.hand.check_vector(q, "q")
        self.data.qpos[: self.hand.nv] = q
        if self._has_cube:
            pos = cube_start_position(cube_position, [0.0, 0.0, self.config.cube_size / 2])
            a = self._cube_qpos
            self.data.qpos[a : a + 3] = pos
            self.data.qpos[a + 3 : a + 7] = [np.cos(cube_yaw / 2), 0, 0, np.sin(cube_yaw / 2)]
        self._tau[:] = 0
        self.step_count = 0
        mujoco.mj_forward(self.model, self.data)
        if effects is not None:
            effects.reset(self.hand.nv)
            effects.update_cube_observation(self.step_count, self.cube_pose())
        if self._tracker is not None:
            position, quaternion = self.cube_pose()
            self._tracker.reset(position, quaternion)
            self._seen_cube = self._tracker.observe(0, position, quaternion)
        return self.observe()

    def cube_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The true cube pose: centre [m] and quaternion (x, y, z, w), whatever is observed."""
        if not self._has_cube:
            return np.full(3, np.nan), np.array([0.0, 0.0, 0.0, 1.0])
        return self._cube_position_view.copy(), self._cube_quaternion_view[_XYZW]

    def set_goal_marker(self, position: np.ndarray) -> None:
        """Move the translucent goal cube (drawn in renders, no collision) [m]."""
        if self._has_cube:
            self.data.mocap_pos[self._goal_mocap] = position

    def step(self, tau: np.ndarray) -> Observation:
        """Apply ``tau`` [N m] for one control period and return the new observation.

        ``tau`` must be finite with shape (nv,); it is clipped to the torque limits.
        With a perturbation, the clipped command is delayed, noise is added and the
        result is clipped again; ``observation.tau`` is that applied torque.
        """
        tau = np.asarray(tau, dtype=float)
        applied, tau_max, tau_min = self._tau, self._tau_max, self._tau_min
        qvel, ctrl, damping = self._dq_view, self._ctrl_view, self.joint_damping
        # one call: the clipped torque and the first physics step's damped command
        if tau.shape != applied.shape or not apply_torque(
            tau, tau_min, tau_max, damping, qvel, applied, ctrl
        ):
            nv = self.hand.nv
            raise InvalidInput(f"torque must be finite with shape ({nv},), got {tau!r}")
        effects = self._effects
        if effects is not None:
            # changes the applied torque: command it anew
            effects.perturb_torque(applied, tau_min, tau_max)
            damped_command(applied, damping, qvel, tau_min, tau_max, ctrl)
        model, data = self.model, self.data
        mujoco.mj_step(model, data)
        for _ in range(self.substeps - 1):
            damped_command(applied, damping, qvel, tau_min, tau_max, ctrl)
            mujoco.mj_step(model, data)
        self.step_count += 1
        if effects is not None:
            effects.update_cube_observation(self.step_count, self.cube_pose())
        if self._tracker is not None:
            self._seen_cube = self._tracker.advance(self.step_count, self.cube_pose)
        return self.observe()

    def scored_cube_position(self) -> np.ndarray:
        """The cube position the RRC task scores at this step [m]: under a camera
        protocol the delivered pose without its noise (as the official replay scores
        the platform's delayed pose), else the true position."""
        if self._tracker is not None:
            return self._tracker.delivered_true_position
        return self.cube_pose()[0]

    def tip_forces(self) -> np.ndarray:
        """Contact force acting on each fingertip, world frame, shape (m, 3) [N].

        MuJoCo's ``mj_contactForce`` of every fingertip contact, rotated to the world
        frame and summed per finger.
        """
        return self._contacts.forces_and_torque()[0]

    def contact_torque(self) -> np.ndarray:
        """Joint torques of every contact force on the hand, shape (nv,) [N m].

        J^T f over the contact rows of MuJoCo's constraint (joint-limit and other rows
        left out): the generalised force the contacts of the last step applied on the
        hand's joints, fingertips and links alike.
        """
        return self._contacts.forces_and_torque()[1]

    def observe(self) -> Observation:
        """The current observation (see :class:`handqp.observation.Observation`).

        With a perturbation the cube pose is the held, delayed, noisy one (no random
        draw happens here, so extra calls do not change an episode).
        """
        data = self.data
        captured: int | None = self.step_count
        if self._seen_cube is not None:
            pos, quat = self._seen_cube
            pos, quat = pos.copy(), quat.copy()
            captured = self._tracker.delivered_step  # type: ignore[union-attr]
        elif self._effects is not None and self._has_cube:
            pos, quat = self._effects.held_cube
            pos, quat = pos.copy(), quat.copy()
            captured = self._effects.held_cube_step
        elif self._has_cube:
            pos = self._cube_position_view.copy()
            quat = self._cube_quaternion_view[_XYZW]
        else:
            pos = np.full(3, np.nan)
            quat = np.array([0.0, 0.0, 0.0, 1.0])
            captured = None
        sensor: np.ndarray | None = None
        tip_forces: np.ndarray | None
        contact_torque: np.ndarray | None
        if self.tip_sensor == "vector":
            tip_forces, contact_torque, normals = self._contacts.read()
            self.last_tip_normal_forces = normals
        else:
            tip_forces = contact_torque = None
            if self.tip_sensor == "scalar":
                normals = self.tip_normal_forces()
                self.last_tip_normal_forces = normals
                sensor = sensor_reading(normals)
        return Observation._from_fields(
            t=float(data.time),
            step=self.step_count,
            q=self._q_view.copy(),
            dq=self._dq_view.copy(),
            tau=self._tau.copy(),
            cube_position=pos,
            cube_orientation=quat,
            tip_forces=tip_forces,
            contact_torque=contact_torque,
            tip_force_sensor=sensor,
            cube_pose_step=captured,
        )

    def tip_normal_forces(self) -> np.ndarray:
        """Sum of the normal forces of each fingertip's contacts, shape (m,) [N]
        (what the official simulator's tip sensor measures, any contact partner)."""
        return self._contacts.normal_forces()

    def tip_positions(self) -> np.ndarray:
        """Fingertip site positions from MuJoCo, shape (m, 3) [m]."""
        return np.array([self.data.site_xpos[s] for s in self._tip_sites])
