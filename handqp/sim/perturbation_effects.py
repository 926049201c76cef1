"""What a :class:`~handqp.sim.perturbation.Perturbation` does to a running scene.

:class:`PerturbationEffects` holds an episode's perturbed state: the cube mass and
friction drawn at reset, the cube poses of the last ``cube_delay_s`` and the held
(delayed, noisy) observed pose, and the queue of delayed torques. Every draw comes
from the one ``numpy.random.Generator`` it is given, in the order the simulator calls
it (reset: mass, friction, then the first cube pose; each step: torque noise, then the
cube pose at update steps).
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np

from handqp.sim.perturbation import (
    Perturbation,
    quaternion_from_rotation_vector,
    quaternion_multiply,
)

__all__ = ["PerturbationEffects"]


class PerturbationEffects:
    """The per-episode draws, delays and noise of a perturbation in one scene.

    Args:
        perturbation: the perturbation to apply.
        rng: the generator of every draw.
        model: the compiled scene; :meth:`randomise_cube` writes its cube mass,
            inertia and friction.
        control_dt: control period [s] (delays and update intervals are whole steps).
        has_cube: whether the scene has a cube.
    """

    def __init__(
        self,
        perturbation: Perturbation,
        rng: np.random.Generator,
        model: mujoco.MjModel,
        control_dt: float,
        has_cube: bool,
    ) -> None:
        p = perturbation
        self.perturbation = p
        self.rng = rng
        self.model = model
        self.has_cube = has_cube
        self.cube_update_interval = p.update_interval_steps(control_dt)
        self.cube_history: deque[tuple[np.ndarray, np.ndarray]] = deque(
            maxlen=p.cube_delay_steps(control_dt) + 1
        )
        self.tau_queue: deque[np.ndarray] = deque()
        self.held_cube: tuple[np.ndarray, np.ndarray] = (
            np.full(3, np.nan),
            np.array([0.0, 0.0, 0.0, 1.0]),
        )
        """The observed cube pose: centre [m] and quaternion (x, y, z, w)."""
        self.held_cube_step = 0
        """The control step at which :attr:`held_cube` was captured."""
        if has_cube:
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

    def randomise_cube(self) -> None:
        """Draw this episode's cube mass (inertia scaled alike) and the friction of the
        cube's surface (every contact with the cube scaled alike)."""
        p, rng, model = self.perturbation, self.rng, self.model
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

    def reset(self, nv: int) -> None:
        """Start an episode: the actuator delay queue full of zero torques (nv,), no
        cube pose history."""
        self.tau_queue.clear()
        self.tau_queue.extend(np.zeros(nv) for _ in range(self.perturbation.actuator_delay_steps))
        self.cube_history.clear()

    def update_cube_observation(self, step: int, true_pose: tuple[np.ndarray, np.ndarray]) -> None:
        """Record the true pose of control step ``step``; at update steps, hold the
        delayed pose plus noise."""
        p, rng = self.perturbation, self.rng
        self.cube_history.append(true_pose)
        if not self.has_cube or step % self.cube_update_interval:
            return
        position, quaternion = self.cube_history[0]  # the oldest: delay steps ago
        self.held_cube_step = step - (len(self.cube_history) - 1)
        position = position + rng.normal(0.0, p.cube_position_std_m, 3)
        rotation = rng.normal(0.0, p.cube_orientation_std_rad, 3)
        quaternion = quaternion_multiply(quaternion, quaternion_from_rotation_vector(rotation))
        quaternion /= np.linalg.norm(quaternion)
        self.held_cube = (position, quaternion)

    def perturb_torque(self, tau: np.ndarray, tau_min: np.ndarray, tau_max: np.ndarray) -> None:
        """Delay the clipped command ``tau`` [N m], add noise and clip it again to
        [tau_min, tau_max], in place."""
        p, rng = self.perturbation, self.rng
        delayed = tau.copy()
        if p.actuator_delay_steps:
            self.tau_queue.append(delayed)
            delayed = self.tau_queue.popleft()
        if p.torque_noise_std_Nm > 0:
            delayed = delayed + rng.normal(0.0, p.torque_noise_std_Nm, tau.shape[0])
        np.minimum(np.maximum(delayed, tau_min), tau_max, out=tau)
