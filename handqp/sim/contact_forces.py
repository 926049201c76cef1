r"""The compiled per-step contact forces of :class:`~handqp.sim.simulator.Simulator`.

Every observation reports the contact force on each fingertip and the contacts' joint
torque. At a few contacts per step, a Python loop over ``mujoco.mj_contactForce`` with
a 3 x 3 product per contact cost some 7 us, mostly call overhead; this module does the
same arithmetic in one function compiled by numba (``cache=True``: compiled once per
installation, then loaded), straight from MuJoCo's contact and constraint arrays.

The scene uses elliptic friction cones, for which MuJoCo's ``mj_contactForce`` copies
the contact's ``dim`` constraint forces ``efc_force[efc_address : efc_address + dim]``
(normal force first, then the friction forces, in the contact frame), zeroes the rest
and subtracts the contact's adhesion from the normal force; a contact without
constraint rows (``efc_address < 0``) has no force. The world force is
:math:`F^T f` with the contact frame F (its rows are the frame axes, normal first).
The product is three plain multiply-adds in index order (numpy's BLAS may round it
differently, by about 1e-16 N).

The joint torque of the contacts stays MuJoCo's own ``mj_mulJacTVec`` of the contact
rows' forces; this module only zeroes the other rows (joint limits) for it.

The tip sensor's input, each fingertip's summed normal force, is the same first
component of ``mj_contactForce`` (:func:`tip_normal_forces`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["contact_forces", "tip_normal_forces"]


@njit(cache=True, inline="always")
def _normal_force(efc_force: np.ndarray, adhesion: np.ndarray, a: int, c: int) -> float:
    """The normal force of contact ``c`` whose first constraint row is ``a`` >= 0 [N]:
    ``mj_contactForce``'s first component, the row's force less the contact's adhesion
    (``adhesion`` empty: none)."""
    f0 = efc_force[a]
    if adhesion.shape[0] > 0:
        f0 -= adhesion[c]
    return f0


@njit(cache=True)
def contact_forces(
    tip_of_geom: np.ndarray,
    geom: np.ndarray,
    efc_address: np.ndarray,
    dim: np.ndarray,
    frame: np.ndarray,
    adhesion: np.ndarray,
    efc_force: np.ndarray,
    efc_type: np.ndarray,
    first_contact_row: int,
    tip_forces: np.ndarray,
    contact_rows: np.ndarray,
    normal_forces: np.ndarray,
) -> None:
    """The fingertips' contact forces, the contact rows' constraint forces and each
    fingertip's summed normal force (:func:`tip_normal_forces`' values) in one pass.

    Args:
        tip_of_geom: finger index of each geom, -1 for geoms that are not fingertips
            (ngeom,).
        geom, efc_address, dim, frame, adhesion: MuJoCo's arrays of the ncon active
            contacts (``data.contact``): geom pair (ncon, 2), first constraint row
            (ncon,), constraint dimension (ncon,), contact frame (ncon, 9) and
            adhesion [N] (ncon,); adhesion may be empty (MuJoCo versions without it).
        efc_force: constraint forces of the step (nefc,) [N, N m]; efc_type: their
            row types (nefc,).
        first_contact_row: the first contact row type (the types from it on are
            contacts).
        tip_forces: (m, 3), zero on entry: gets the contact force on each fingertip,
            world frame [N]; a contact between geom1 and geom2 pushes geom2 with +f and
            geom1 with -f.
        contact_rows: at least nefc entries: the first nefc get ``efc_force`` on the
            contact rows and 0 on every other row (the rest are left alone).
        normal_forces: (m,), zero on entry: gets each fingertip's summed contact
            normal force [N], as :func:`tip_normal_forces` computes it.
    """
    for c in range(geom.shape[0]):
        first = tip_of_geom[geom[c, 0]]
        second = tip_of_geom[geom[c, 1]]
        if first < 0 and second < 0:
            continue
        # mj_contactForce: the force geom1 exerts on geom2, in the contact frame
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        a = efc_address[c]
        if a >= 0:
            f0 = _normal_force(efc_force, adhesion, a, c)
            if dim[c] >= 3:
                f1 = efc_force[a + 1]
                f2 = efc_force[a + 2]
            # the tip sensor's input: a contact between two tips counts for the higher
            normal_forces[max(first, second)] += f0
        for j in range(3):
            # (F^T f)_j = F_0j f0 + F_1j f1 + F_2j f2
            w = frame[c, j] * f0 + frame[c, 3 + j] * f1 + frame[c, 6 + j] * f2
            if second >= 0:
                tip_forces[second, j] += w
            if first >= 0:
                tip_forces[first, j] -= w
    for i in range(efc_force.shape[0]):
        contact_rows[i] = efc_force[i] if efc_type[i] >= first_contact_row else 0.0


@njit(cache=True)
def tip_normal_forces(
    tip_of_geom: np.ndarray,
    geom: np.ndarray,
    efc_address: np.ndarray,
    adhesion: np.ndarray,
    efc_force: np.ndarray,
    normal_forces: np.ndarray,
) -> None:
    """Each fingertip's summed contact normal force, any contact partner [N].

    A contact's normal force is ``mj_contactForce``'s first component: its first
    constraint force less its adhesion (0 for a contact without constraint rows). A
    contact between two fingertips counts for the one of higher index.

    Args:
        tip_of_geom, geom, efc_address, adhesion, efc_force: as for
            :func:`contact_forces`.
        normal_forces: (m,), zero on entry: gets the sums [N].
    """
    for c in range(geom.shape[0]):
        finger = max(tip_of_geom[geom[c, 0]], tip_of_geom[geom[c, 1]])
        a = efc_address[c]
        if finger >= 0 and a >= 0:
            normal_forces[finger] += _normal_force(efc_force, adhesion, a, c)
