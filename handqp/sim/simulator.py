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

from collections import deque
from collections.abc import Sequence

import mujoco
import numpy as np
from numba import njit

from handqp.errors import InvalidInput, TimestepMismatch
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.sim import contact_forces
from handqp.sim.camera import CameraProtocol, CubeTracker
from handqp.sim.perturbation import (
    Perturbation,
    quaternion_from_rotation_vector,
    quaternion_multiply,
)
from handqp.sim.scene import SceneConfig, build_scene
from handqp.tip_sensor import sensor_reading

__all__ = ["RRC_JOINT_DAMPING", "TIP_SENSORS", "Simulator"]

TIP_SENSORS = ("vector", "scalar", "none")
"""Valid ``tip_sensor`` settings of :class:`Simulator`."""

# constraint row types from here on are contacts (frictionless, pyramidal, elliptic)
_FIRST_CONTACT_ROW = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)
# MuJoCo's mj_contactForce subtracts a contact's adhesion from its normal force in
# the versions that have one (an empty array stands for none in the others)
_HAS_ADHESION = hasattr(mujoco.MjContact, "adhesion")
_NO_ADHESION = np.zeros(0)
# MuJoCo's quaternion (w, x, y, z) read as (x, y, z, w) in one gather
_XYZW = np.array([1, 2, 3, 0])

RRC_JOINT_DAMPING = np.tile([0.08, 0.08, 0.04], 3)  # [N m s/rad], TriFingerPro


# The per-step torque kernels below replace some ten numpy calls on 9-element arrays
# (each costs about what its arithmetic does); compiled by numba once per installation
# (cache=True). Each clip is np.minimum(np.maximum(x, low), high), bit for bit: the
# bound replaces x only when x lies beyond it.


@njit(cache=True)
def _damped_command(
    applied: np.ndarray,
    damping: np.ndarray,
    dq: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    out: np.ndarray,
) -> None:
    """out = (applied - damping * dq) clipped to [low, high]: the RRC's damped command."""
    for i in range(applied.shape[0]):
        x = applied[i] - damping[i] * dq[i]
        if x < low[i]:
            x = low[i]
        if x > high[i]:
            x = high[i]
        out[i] = x


@njit(cache=True)
def _apply_torque(
    tau: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    damping: np.ndarray,
    dq: np.ndarray,
    applied: np.ndarray,
    command: np.ndarray,
) -> bool:
    """applied = tau clipped to [low, high] and command = its damped command (see
    :func:`_damped_command`) if every entry of tau is finite; else False, and neither
    is touched."""
    n = tau.shape[0]
    for i in range(n):
        if not np.isfinite(tau[i]):
            return False
    for i in range(n):
        x = tau[i]
        if x < low[i]:
            x = low[i]
        if x > high[i]:
            x = high[i]
        applied[i] = x
    _damped_command(applied, damping, dq, low, high, command)
    return True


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
            joint_damping = RRC_JOINT_DAMPING if nv == 9 else np.zeros(nv)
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
        self._tip_geoms = np.array(
            [self.model.geom(f"tip_geom_{k}").id for k in range(hand.n_fingers)]
        )
        # finger index of each geom, -1 for geoms that are not fingertips
        self._tip_of_geom = np.full(self.model.ngeom, -1, dtype=np.int32)
        self._tip_of_geom[self._tip_geoms] = np.arange(hand.n_fingers)
        # (build_scene's friction cones are elliptic, which contact_forces.contact_forces
        # reads; tests/test_sim.py holds it to that)
        self._has_cube = self.config.cube
        if self._has_cube:
            self._cube_qpos = self.model.jnt_qposadr[self.model.joint("cube").id]
            self._goal_mocap = self.model.body_mocapid[self.model.body("goal").id]
        self._tau = np.zeros(nv)
        self._generalised = np.zeros(self.model.nv)  # mj_mulJacTVec's output
        self._hand_generalised = self._generalised[:nv]  # the hand's joints
        self._nv = nv
        self._tip_forces_shape = (hand.n_fingers, 3)
        # the contact rows' constraint forces (the rest zero), grown when nefc outgrows it
        self._contact_rows = np.zeros(64)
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
        if perturbation is not None:
            self._init_perturbation(perturbation)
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

    def _init_perturbation(self, p: Perturbation) -> None:
        model = self.model
        assert self.rng is not None  # checked in __init__; narrows the type
        self._perturbation = p
        self._rng: np.random.Generator = self.rng
        self._cube_update_interval = p.update_interval_steps(self.control_dt)
        self._cube_history: deque[tuple[np.ndarray, np.ndarray]] = deque(
            maxlen=p.cube_delay_steps(self.control_dt) + 1
        )
        self._tau_queue: deque[np.ndarray] = deque()
        self._held_cube: tuple[np.ndarray, np.ndarray] = (
            np.full(3, np.nan),
            np.array([0.0, 0.0, 0.0, 1.0]),
        )
        if self._has_cube:
            self._cube_body = model.body("cube").id
            self._cube_geom = model.geom("cube").id
            self._nominal_mass = float(model.body_mass[self._cube_body])
            self._nominal_inertia = model.body_inertia[self._cube_body].copy()
            self._nominal_friction = float(model.geom_friction[self._cube_geom, 0])
            # the geoms whose friction acts in the cube's contacts (scene.py: they have
            # the higher priority), with their friction at the nominal cube friction
            cube = self._cube_geom
            touches = (model.geom_contype & model.geom_conaffinity[cube]) | (
                model.geom_conaffinity & model.geom_contype[cube]
            )
            partners = np.flatnonzero(touches)
            self._cube_partners = partners[partners != cube]
            self._nominal_partner_friction = model.geom_friction[self._cube_partners, 0].copy()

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
    def time(self) -> float:
        """Simulated time since reset [s]."""
        return float(self.data.time)

    def reset(
        self,
        q: Sequence[float] | np.ndarray | None = None,
        cube_position: Sequence[float] | np.ndarray | None = None,
        cube_yaw: float = 0.0,
    ) -> Observation:
        """Put the hand at ``q`` (default pose if None) at rest and the cube on the table.

        With a perturbation, this draws the episode's cube mass and friction first.
        """
        if self.perturbation is not None and self._has_cube:
            self._randomise_cube()
        mujoco.mj_resetData(self.model, self.data)
        q = self.hand.q_default if q is None else self.hand.check_vector(q, "q")
        self.data.qpos[: self.hand.nv] = q
        if self._has_cube:
            pos = (
                np.array([0.0, 0.0, self.config.cube_size / 2])
                if cube_position is None
                else np.asarray(cube_position, dtype=float)
            )
            if pos.shape != (3,) or not np.all(np.isfinite(pos)):
                raise InvalidInput(f"cube_position must be 3 finite numbers, got {cube_position}")
            a = self._cube_qpos
            self.data.qpos[a : a + 3] = pos
            self.data.qpos[a + 3 : a + 7] = [np.cos(cube_yaw / 2), 0, 0, np.sin(cube_yaw / 2)]
        self._tau[:] = 0
        self.step_count = 0
        mujoco.mj_forward(self.model, self.data)
        if self.perturbation is not None:
            self._tau_queue.clear()
            self._tau_queue.extend(
                np.zeros(self.hand.nv) for _ in range(self.perturbation.actuator_delay_steps)
            )
            self._cube_history.clear()
            self._update_cube_observation()
        if self._tracker is not None:
            position, quaternion = self.cube_pose()
            self._tracker.reset(position, quaternion)
            self._seen_cube = self._tracker.observe(0, position, quaternion)
        return self.observe()

    def _randomise_cube(self) -> None:
        """Draw this episode's cube mass (inertia scaled alike) and the friction of the
        cube's surface (every contact with the cube scaled alike)."""
        p, rng, model = self._perturbation, self._rng, self.model
        mass = self._nominal_mass
        if p.cube_mass_range_kg is not None:
            mass = float(rng.uniform(*p.cube_mass_range_kg))
        model.body_mass[self._cube_body] = mass
        model.body_inertia[self._cube_body] = self._nominal_inertia * (mass / self._nominal_mass)
        friction = self._nominal_friction
        if p.cube_friction_range is not None:
            friction = float(rng.uniform(*p.cube_friction_range))
        model.geom_friction[self._cube_geom, 0] = friction
        # every contact with the cube has the product of its surfaces' coefficients
        scale = friction / self._nominal_friction if self._nominal_friction > 0 else 0.0
        model.geom_friction[self._cube_partners, 0] = self._nominal_partner_friction * scale

    def cube_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The true cube pose: centre [m] and quaternion (x, y, z, w), whatever is observed."""
        if not self._has_cube:
            return np.full(3, np.nan), np.array([0.0, 0.0, 0.0, 1.0])
        return self._cube_position_view.copy(), self._cube_quaternion_view[_XYZW]

    def _update_cube_observation(self) -> None:
        """Record the true pose; at update steps, hold the delayed pose plus noise."""
        p, rng = self._perturbation, self._rng
        self._cube_history.append(self.cube_pose())
        if not self._has_cube or self.step_count % self._cube_update_interval:
            return
        position, quaternion = self._cube_history[0]  # the oldest: delay steps ago
        position = position + rng.normal(0.0, p.cube_position_std_m, 3)
        rotation = rng.normal(0.0, p.cube_orientation_std_rad, 3)
        quaternion = quaternion_multiply(quaternion, quaternion_from_rotation_vector(rotation))
        quaternion /= np.linalg.norm(quaternion)
        self._held_cube = (position, quaternion)

    def _perturb_torque(self) -> None:
        """Delay the clipped command, add noise and clip again, in ``self._tau``."""
        p, rng = self._perturbation, self._rng
        tau = self._tau.copy()
        if p.actuator_delay_steps:
            self._tau_queue.append(tau)
            tau = self._tau_queue.popleft()
        if p.torque_noise_std_Nm > 0:
            tau = tau + rng.normal(0.0, p.torque_noise_std_Nm, self.hand.nv)
        np.minimum(np.maximum(tau, self._tau_min), self._tau_max, out=self._tau)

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
        if tau.shape != applied.shape or not _apply_torque(
            tau, tau_min, tau_max, damping, qvel, applied, ctrl
        ):
            nv = self.hand.nv
            raise InvalidInput(f"torque must be finite with shape ({nv},), got {tau!r}")
        perturbed = self.perturbation is not None
        if perturbed:
            self._perturb_torque()  # changes the applied torque: command it anew
            _damped_command(applied, damping, qvel, tau_min, tau_max, ctrl)
        model, data = self.model, self.data
        mujoco.mj_step(model, data)
        for _ in range(self.substeps - 1):
            _damped_command(applied, damping, qvel, tau_min, tau_max, ctrl)
            mujoco.mj_step(model, data)
        self.step_count += 1
        if perturbed:
            self._update_cube_observation()
        if self._tracker is not None:
            self._seen_cube = self._tracker.observe(self.step_count, *self.cube_pose())
        return self.observe()

    def scored_cube_position(self) -> np.ndarray:
        """The cube position the RRC task scores at this step [m]: under a camera
        protocol the delivered pose without its noise (as the official replay scores
        the platform's delayed pose), else the true position."""
        if self._tracker is not None:
            return self._tracker.delivered_true_pose[0]
        return self.cube_pose()[0]

    def tip_forces(self) -> np.ndarray:
        """Contact force acting on each fingertip, world frame, shape (m, 3) [N].

        MuJoCo's ``mj_contactForce`` of every fingertip contact, rotated to the world
        frame and summed per finger.
        """
        return self._contact_forces()[0]

    def contact_torque(self) -> np.ndarray:
        """Joint torques of every contact force on the hand, shape (nv,) [N m].

        J^T f over the contact rows of MuJoCo's constraint (joint-limit and other rows
        left out): the generalised force the contacts of the last step applied on the
        hand's joints, fingertips and links alike.
        """
        return self._contact_forces()[1]

    def _contact_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tip_forces` and :meth:`contact_torque` in one pass over the contacts.

        The arithmetic is compiled (:func:`handqp.sim.contact_forces.contact_forces`);
        MuJoCo's ``mj_mulJacTVec`` maps the contact rows' forces to the joints.
        """
        forces = np.zeros(self._tip_forces_shape)
        data = self.data
        if data.ncon == 0:
            return forces, np.zeros(self._nv)
        efc_force = data.efc_force
        nefc = len(efc_force)
        if nefc == 0:  # every contact outside the margin: no constraint rows
            return forces, np.zeros(self._nv)
        rows = self._contact_rows
        if len(rows) < nefc:
            rows = self._contact_rows = np.zeros(2 * nefc)
        contact = data.contact  # its arrays hold the ncon active contacts
        contact_forces.contact_forces(
            self._tip_of_geom,
            contact.geom,
            contact.efc_address,
            contact.dim,
            contact.frame,
            contact.adhesion if _HAS_ADHESION else _NO_ADHESION,
            efc_force,
            data.efc_type,
            _FIRST_CONTACT_ROW,
            forces,
            rows,
        )
        # mj_mulJacTVec overwrites all of _generalised; its first nv entries are the hand's
        mujoco.mj_mulJacTVec(self.model, data, self._generalised, rows[:nefc])
        return forces, self._hand_generalised.copy()

    def observe(self) -> Observation:
        """The current observation (see :class:`handqp.observation.Observation`).

        With a perturbation the cube pose is the held, delayed, noisy one (no random
        draw happens here, so extra calls do not change an episode).
        """
        data = self.data
        if self._seen_cube is not None:
            pos, quat = (x.copy() for x in self._seen_cube)
        elif self.perturbation is not None and self._has_cube:
            pos, quat = (x.copy() for x in self._held_cube)
        elif self._has_cube:
            pos = self._cube_position_view.copy()
            quat = self._cube_quaternion_view[_XYZW]
        else:
            pos = np.full(3, np.nan)
            quat = np.array([0.0, 0.0, 0.0, 1.0])
        sensor: np.ndarray | None = None
        tip_forces: np.ndarray | None
        contact_torque: np.ndarray | None
        if self.tip_sensor == "vector":
            tip_forces, contact_torque = self._contact_forces()
        else:
            tip_forces = contact_torque = None
            if self.tip_sensor == "scalar":
                sensor = sensor_reading(self.tip_normal_forces())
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
        )

    def tip_normal_forces(self) -> np.ndarray:
        """Sum of the normal forces of each fingertip's contacts, shape (m,) [N]
        (what the official simulator's tip sensor measures, any contact partner)."""
        model, data = self.model, self.data
        out = np.zeros(self.hand.n_fingers)
        wrench = np.zeros(6)
        tip_of_geom = self._tip_of_geom
        for i in range(data.ncon):
            contact = data.contact[i]
            if contact.efc_address < 0:
                continue
            finger = max(tip_of_geom[contact.geom1], tip_of_geom[contact.geom2])
            if finger >= 0:
                mujoco.mj_contactForce(model, data, i, wrench)
                out[finger] += wrench[0]
        return out

    def tip_positions(self) -> np.ndarray:
        """Fingertip site positions from MuJoCo, shape (m, 3) [m]."""
        return np.array([self.data.site_xpos[s] for s in self._tip_sites])
