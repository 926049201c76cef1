"""The fingertips' contacts in the MuJoCo scene: what each tip feels, and the joints.

:class:`TipContacts` reads MuJoCo's contacts of the last step: the contact force on
each fingertip (world frame), the joint torque of every contact on the hand, and the
sum of each fingertip's normal forces (what the TriFingerPro's tip sensor measures).
The per-contact arithmetic is compiled (:func:`handqp.sim.contact_forces.contact_forces`);
MuJoCo's ``mj_mulJacTVec`` maps the contact rows' forces to the joints.
"""

from __future__ import annotations

import mujoco
import numpy as np

from handqp.sim import contact_forces

__all__ = ["FIRST_CONTACT_ROW", "HAS_ADHESION", "TipContacts"]

FIRST_CONTACT_ROW = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS)
"""Constraint row types from this one on are contacts (frictionless, pyramidal, elliptic)."""

HAS_ADHESION = hasattr(mujoco.MjContact, "adhesion")
"""True if this MuJoCo's ``mj_contactForce`` subtracts a contact's adhesion from its
normal force (the versions that have one)."""

_NO_ADHESION = np.zeros(0)  # stands for "no adhesion" in the compiled function


class TipContacts:
    """The contacts of the fingertip geoms ``tip_geom_0 .. tip_geom_{m-1}`` of a scene.

    Args:
        model: the compiled scene (its friction cones are elliptic, which
            :func:`~handqp.sim.contact_forces.contact_forces` reads).
        data: the scene's data, read at each call.
        n_fingers: number of fingertips m.
        nv: number of hand joints (the first ``nv`` generalised coordinates).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, n_fingers: int, nv: int):
        self.model = model
        self.data = data
        self.tip_geoms = np.array([model.geom(f"tip_geom_{k}").id for k in range(n_fingers)])
        self.tip_of_geom = np.full(model.ngeom, -1, dtype=np.int32)
        """Finger index of each geom, -1 for geoms that are not fingertips."""
        self.tip_of_geom[self.tip_geoms] = np.arange(n_fingers)
        self._n_fingers = n_fingers
        self._nv = nv
        self._generalised = np.zeros(model.nv)  # mj_mulJacTVec's output
        self._hand_generalised = self._generalised[:nv]  # the hand's joints
        self._forces_shape = (n_fingers, 3)
        self.contact_rows = np.zeros(64)
        """The contact rows' constraint forces (the rest zero), grown when nefc outgrows it."""

    def forces_and_torque(self) -> tuple[np.ndarray, np.ndarray]:
        """The contact force on each fingertip, world frame, shape (m, 3) [N], and the
        joint torques of every contact force on the hand, shape (nv,) [N m], in one pass
        over the contacts."""
        forces, torque, _ = self.read()
        return forces, torque

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`forces_and_torque` and :meth:`normal_forces` in one pass over the
        contacts: the forces on the fingertips (m, 3) [N], the contacts' joint torques
        (nv,) [N m] and each fingertip's summed normal force (m,) [N] (new arrays)."""
        forces = np.zeros(self._forces_shape)
        normals = np.zeros(self._n_fingers)
        data = self.data
        if data.ncon == 0:
            return forces, np.zeros(self._nv), normals
        efc_force = data.efc_force
        nefc = len(efc_force)
        if nefc == 0:  # every contact outside the margin: no constraint rows
            return forces, np.zeros(self._nv), normals
        rows = self.contact_rows
        if len(rows) < nefc:
            rows = self.contact_rows = np.zeros(2 * nefc)
        contact = data.contact  # its arrays hold the ncon active contacts
        contact_forces.contact_forces(
            self.tip_of_geom,
            contact.geom,
            contact.efc_address,
            contact.dim,
            contact.frame,
            contact.adhesion if HAS_ADHESION else _NO_ADHESION,
            efc_force,
            data.efc_type,
            FIRST_CONTACT_ROW,
            forces,
            rows,
            normals,
        )
        # mj_mulJacTVec overwrites all of _generalised; its first nv entries are the hand's
        mujoco.mj_mulJacTVec(self.model, data, self._generalised, rows[:nefc])
        return forces, self._hand_generalised.copy(), normals

    def normal_forces(self) -> np.ndarray:
        """Sum of the normal forces of each fingertip's contacts, shape (m,) [N]
        (what the official simulator's tip sensor measures, any contact partner; a
        contact between two fingertips counts for the one of higher index)."""
        out = np.zeros(self._n_fingers)
        data = self.data
        if data.ncon == 0:
            return out
        contact = data.contact  # its arrays hold the ncon active contacts
        contact_forces.tip_normal_forces(
            self.tip_of_geom,
            contact.geom,
            contact.efc_address,
            contact.adhesion if HAS_ADHESION else _NO_ADHESION,
            data.efc_force,
            out,
        )
        return out
