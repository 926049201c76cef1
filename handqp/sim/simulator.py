"""Simulator: steps the MuJoCo scene the way the RRC simulator steps the robot.

Per physics step the commanded torque is clipped to the torque limits, the RRC's
joint damping ``-kd * dq`` is added, and the sum is clipped again (as in the RRC
simulator), then MuJoCo advances one time step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from handqp.errors import InvalidInput, TimestepMismatch
from handqp.hand_model import HandModel
from handqp.observation import Observation
from handqp.sim.scene import SceneConfig, build_scene

__all__ = ["RRC_JOINT_DAMPING", "Simulator"]

RRC_JOINT_DAMPING = np.tile([0.08, 0.08, 0.04], 3)  # [N m s/rad], TriFingerPro


def _all_finite(x: np.ndarray) -> bool:
    """``np.all(np.isfinite(x))`` for small arrays: a finite sum means finite entries,
    and a Python sum of the few values is the cheapest reduction."""
    return math.isfinite(sum(x.ravel().tolist())) or bool(np.isfinite(x).all())


class Simulator:
    """A hand, the arena and the cube in MuJoCo.

    Args:
        hand: the hand (its URDF, tip frames and limits are used).
        config: scene parameters.
        joint_damping: kd per joint [N m s/rad]; default: the RRC's TriFingerPro
            values when the hand has 9 joints, else zero.
        control_dt: controller period [s]; must be a whole multiple of the physics
            time step. The torque is held over ``control_dt / timestep`` physics steps.
    """

    def __init__(
        self,
        hand: HandModel,
        config: SceneConfig | None = None,
        *,
        joint_damping: Sequence[float] | np.ndarray | None = None,
        control_dt: float = 0.001,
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
        self._tip_of_geom = [-1] * self.model.ngeom
        for k, geom in enumerate(self._tip_geoms.tolist()):
            self._tip_of_geom[geom] = k
        self._has_cube = self.config.cube
        if self._has_cube:
            self._cube_qpos = self.model.jnt_qposadr[self.model.joint("cube").id]
            self._goal_mocap = self.model.body_mocapid[self.model.body("goal").id]
        self._tau = np.zeros(nv)
        self._force6 = np.zeros(6)
        self.step_count = 0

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
        """Put the hand at ``q`` (default pose if None) at rest and the cube on the table."""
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
        return self.observe()

    def set_goal_marker(self, position: np.ndarray) -> None:
        """Move the translucent goal cube (drawn in renders, no collision) [m]."""
        if self._has_cube:
            self.data.mocap_pos[self._goal_mocap] = position

    def step(self, tau: np.ndarray) -> Observation:
        """Apply ``tau`` [N m] for one control period and return the new observation.

        ``tau`` must be finite with shape (nv,); it is clipped to the torque limits.
        """
        tau = np.asarray(tau, dtype=float)
        nv = self.hand.nv
        if tau.shape != (nv,) or not _all_finite(tau):
            raise InvalidInput(f"torque must be finite with shape ({nv},), got {tau!r}")
        tau_max = self.hand.tau_max
        tau_min = -tau_max
        # np.minimum(np.maximum(...)) is np.clip, bit for bit, with less call overhead
        np.minimum(np.maximum(tau, tau_min), tau_max, out=self._tau)
        data = self.data
        qvel = data.qvel[:nv]
        ctrl = data.ctrl[:nv]
        for _ in range(self.substeps):
            applied = self._tau - self.joint_damping * qvel
            np.minimum(np.maximum(applied, tau_min, out=applied), tau_max, out=ctrl)
            mujoco.mj_step(self.model, data)
        self.step_count += 1
        return self.observe()

    def tip_forces(self) -> np.ndarray:
        """Contact force acting on each fingertip, world frame, shape (m, 3) [N]."""
        forces = np.zeros((self.hand.n_fingers, 3))
        data = self.data
        ncon = data.ncon
        if ncon == 0:
            return forces
        contact = data.contact
        tip_of = self._tip_of_geom
        force = self._force6[:3]  # mj_contactForce writes into self._force6
        frames = None
        # a few contacts per step (cube on the floor, tips on the cube): plain Python
        for c, (geom1, geom2) in enumerate(contact.geom[:ncon].tolist()):
            first, second = tip_of[geom1], tip_of[geom2]
            if first < 0 and second < 0:
                continue
            if frames is None:
                frames = contact.frame.reshape(-1, 3, 3)
            mujoco.mj_contactForce(self.model, data, c, self._force6)
            # mj_contactForce gives the force geom1 exerts on geom2 in the contact
            # frame, whose rows are the frame axes (normal first).
            world = frames[c].T @ force
            if second >= 0:
                forces[second] += world
            if first >= 0:
                forces[first] -= world
        return forces

    def observe(self) -> Observation:
        """The current observation (see :class:`handqp.observation.Observation`)."""
        data = self.data
        nv = self.hand.nv
        qpos = data.qpos
        if self._has_cube:
            a = self._cube_qpos
            pos = qpos[a : a + 3].copy()
            w, x, y, z = qpos[a + 3 : a + 7].tolist()
            quat = np.array([x, y, z, w])
        else:
            pos = np.full(3, np.nan)
            quat = np.array([0.0, 0.0, 0.0, 1.0])
        return Observation._from_fields(
            t=float(data.time),
            step=self.step_count,
            q=qpos[:nv].copy(),
            dq=data.qvel[:nv].copy(),
            tau=self._tau.copy(),
            cube_position=pos,
            cube_orientation=quat,
            tip_forces=self.tip_forces(),
        )

    def tip_positions(self) -> np.ndarray:
        """Fingertip site positions from MuJoCo, shape (m, 3) [m]."""
        return np.array([self.data.site_xpos[s] for s in self._tip_sites])
