"""WholeHandSettings: the settings of the whole-hand QP's kernels, by name.

The compiled whole-hand step (:func:`~handqp.solvers.wholehand_step.solve_wholehand`)
reads the settings of its tasks (object acceleration, squeeze, regularization), its
constraints (contact-force cone, joint-acceleration limit, torque limit, cube dynamics,
grasp holding) and its solver by name from one structure,
:class:`CompiledWholeHandSettings` (a numba structref: one argument, its fields typed
once). :class:`~handqp.control.wholehand_inner_map.WholeHandInnerMap` reads them from
those objects into a :class:`WholeHandSettings` and builds the compiled structure only
when a setting changed. What may change from one step to the next (the cube's mass and
inertia, the friction slope) is not a setting: it comes with the step's
:class:`~handqp.solvers.wholehand_step.CubeInputs`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from numba.core import types
from numba.experimental import structref

from handqp.compiled import kernel

__all__ = ["CompiledWholeHandSettings", "WholeHandSettings"]


@dataclass(frozen=True)
class WholeHandSettings:
    """The settings of the whole-hand QP's kernels, by the names the compiled code reads.

    Attributes:
        tip_radius: the fingertip spheres' radius [m] (contact point = tip centre +
            radius times the unit normal).
        gravity: g, shape (3,) [m/s^2], of the cube's Newton-Euler rows.
        grasp_stiffness, grasp_damping: k_g [1/s^2] and d_g [1/s] of the grasp-holding
            term.
        acceleration_weight, angular_weight: w_a [(m/s^2)^-2] and w_r [(rad/s^2)^-2] of
            the object acceleration task (both 0 when the task is off).
        squeeze_weight: w_f [1/N^2].
        regularization: w_q [(rad/s^2)^-2]; table_weight: w_t [1/N^2] (0 when w_q is 0).
        face_cos, face_sin: cos and sin of the pyramid's face angles, (n_faces,).
        f_min, f_max: the normal-force bounds [N].
        contact_slack_index: each cone row's slack, (m (n_faces + 2),) int64;
            contact_slack_weight: rho_c [1/N^2].
        c_pos, c_vel, limit_table, joint_group: the joint-acceleration limit's
            constants (c_pos = 2 / T^2 [1/s^2], c_vel = 2 / T [1/s], the per-joint
            table) and each joint's group, (nv,) int64.
        joint_slack_index: each joint-limit row's slack, (2 nv,) int64;
            joint_slack_weight: rho_q [1/(N m)^2].
        tau_max: the torque limits, (nv,) [N m].
        tol, max_iter: the solver's relative tolerance and iteration cap (0: automatic),
            :class:`~handqp.solvers.goldfarb_idnani.GoldfarbIdnaniBackend`'s.
    """

    tip_radius: float
    gravity: np.ndarray
    grasp_stiffness: float
    grasp_damping: float
    acceleration_weight: float
    angular_weight: float
    squeeze_weight: float
    regularization: float
    table_weight: float
    face_cos: np.ndarray
    face_sin: np.ndarray
    f_min: float
    f_max: float
    contact_slack_index: np.ndarray
    contact_slack_weight: float
    c_pos: float
    c_vel: float
    limit_table: np.ndarray
    joint_group: np.ndarray
    joint_slack_index: np.ndarray
    joint_slack_weight: float
    tau_max: np.ndarray
    tol: float
    max_iter: int

    def compiled(self) -> CompiledWholeHandSettings:
        """These settings as the compiled step takes them: each number as a float (an
        int for ``max_iter``), each array C-contiguous float64 (int64 for the index
        arrays), so that the compiled step sees one type whatever a setting was given
        as (another type would compile it again)."""
        values = []
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float":
                value = float(value)
            elif f.type == "int":
                value = int(value)
            else:
                dtype = np.int64 if f.name in _INDEX_FIELDS else np.float64
                value = np.ascontiguousarray(value, dtype=dtype)
            values.append(value)
        return _new_compiled_settings(*values)


_INDEX_FIELDS = ("contact_slack_index", "joint_group", "joint_slack_index")
"""The fields of :class:`WholeHandSettings` that hold int64 indices."""


@structref.register
class CompiledWholeHandSettingsType(types.StructRef):
    """The numba type of :class:`CompiledWholeHandSettings`."""

    def preprocess_fields(self, fields: tuple) -> tuple:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class CompiledWholeHandSettings(structref.StructRefProxy):
    """A :class:`WholeHandSettings` as compiled code reads it: a numba structref whose
    fields are the settings' (``settings.f_min`` in a kernel). Build it with
    :meth:`WholeHandSettings.compiled`."""


structref.define_proxy(
    CompiledWholeHandSettings,
    CompiledWholeHandSettingsType,
    [f.name for f in fields(WholeHandSettings)],
)


@kernel
def _new_compiled_settings(*values: object) -> CompiledWholeHandSettings:
    """The :class:`CompiledWholeHandSettings` of the fields' values, in order (compiled
    once per installation, as every kernel)."""
    return CompiledWholeHandSettings(*values)
