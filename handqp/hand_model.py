"""HandModel: the kinematics, dynamics and limits of a fixed-base multi-finger hand.

A hand is a Pinocchio model plus the names of its fingertip frames and four limit
vectors: joint positions ``q_min`` .. ``q_max`` [rad], joint speed ``v_max`` [rad/s]
and joint torque ``tau_max`` [N m]. Every limit taken from the URDF can be overridden
(many URDFs carry placeholders such as effort="1000").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from handqp.errors import InvalidFrame, InvalidInput, InvalidLimits
from handqp.hand_state import HandState

__all__ = ["ABSURD_SPEED_FACTOR", "HandModel"]

ABSURD_SPEED_FACTOR = 10.0
"""A joint speed above this multiple of the joint's ``v_max`` is refused by
:meth:`HandModel.state` (the controller counts it as an invalid observation)."""


def _limit_vector(value: float | Sequence[float] | np.ndarray, n: int, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InvalidLimits(f"{name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidLimits(f"{name} must be finite, got {arr}")
    return arr.copy()


class HandModel:
    """A fixed-base hand with one fingertip frame per finger.

    Args:
        model: Pinocchio model of the hand (fixed base, one-DoF joints, nq == nv).
        tip_frames: names of the fingertip frames, one per finger, in finger order.
        q_min, q_max: joint position limits [rad]; default: the model's.
        v_max: joint speed limit [rad/s]; default: the model's.
        tau_max: joint torque limit [N m]; default: the model's effort limit.
        tip_radius: radius of the spherical fingertip around each tip frame [m].
        name: a label for messages and logs.
        urdf_path: the URDF the model came from, if any (the simulator reuses it).
    """

    def __init__(
        self,
        model: pin.Model,
        tip_frames: Sequence[str],
        *,
        q_min: float | Sequence[float] | np.ndarray | None = None,
        q_max: float | Sequence[float] | np.ndarray | None = None,
        v_max: float | Sequence[float] | np.ndarray | None = None,
        tau_max: float | Sequence[float] | np.ndarray | None = None,
        tip_radius: float = 0.0,
        name: str = "hand",
        urdf_path: str | Path | None = None,
    ) -> None:
        if model.nq != model.nv:
            raise InvalidInput(
                f"HandModel needs a fixed-base hand with one-DoF joints (nq == nv), "
                f"got nq={model.nq}, nv={model.nv}"
            )
        if model.nv < 1:
            raise InvalidInput(
                f"HandModel needs at least one joint, the model {model.name!r} has none"
            )
        if (
            isinstance(tip_frames, str)
            or not isinstance(tip_frames, Sequence)
            or len(tip_frames) == 0
            or not all(isinstance(f, str) for f in tip_frames)
        ):
            raise InvalidInput(
                f"tip_frames must be a non-empty sequence of frame names, got {tip_frames!r}"
            )
        repeated = sorted({f for f in tip_frames if list(tip_frames).count(f) > 1})
        if repeated:
            raise InvalidInput(
                f"tip_frames must name each fingertip once, {', '.join(repeated)} repeats"
            )
        if isinstance(tip_radius, bool) or not isinstance(
            tip_radius, int | float | np.integer | np.floating
        ):
            raise InvalidInput(f"tip_radius must be a number [m], got {tip_radius!r}")
        if not (math.isfinite(float(tip_radius)) and 0 <= tip_radius <= 1):
            raise InvalidInput(f"tip_radius must be in [0, 1] m, got {tip_radius}")
        self.model = model
        self.data = model.createData()
        self._nv = int(model.nv)
        self.name = name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self.tip_radius = float(tip_radius)
        frame_names = [f.name for f in model.frames]
        self.tip_frames = list(tip_frames)
        self.tip_frame_ids: list[int] = []
        for frame in self.tip_frames:
            if frame not in frame_names:
                raise InvalidFrame(frame, frame_names)
            self.tip_frame_ids.append(model.getFrameId(frame))
        nv = model.nv
        self.q_min = _limit_vector(
            model.lowerPositionLimit if q_min is None else q_min, nv, "q_min"
        )
        self.q_max = _limit_vector(
            model.upperPositionLimit if q_max is None else q_max, nv, "q_max"
        )
        self.v_max = _limit_vector(model.velocityLimit if v_max is None else v_max, nv, "v_max")
        self.tau_max = _limit_vector(
            model.effortLimit if tau_max is None else tau_max, nv, "tau_max"
        )
        if np.any(self.q_min >= self.q_max):
            raise InvalidLimits(f"q_min must be below q_max, got {self.q_min} and {self.q_max}")
        if np.any(self.v_max <= 0) or np.any(self.tau_max <= 0):
            raise InvalidLimits(
                f"v_max and tau_max must be positive, got {self.v_max} and {self.tau_max}"
            )
        # a joint speed beyond this is no measurement (see state())
        self._speed_bound = ABSURD_SPEED_FACTOR * self.v_max
        self._speed_bound_min = float(self._speed_bound.min())
        self.lower_triangle = np.tril_indices(nv, -1)
        self.joint_names = [model.names[j] for j in range(1, model.njoints)]
        # Velocity indices of the joints that move each fingertip (its kinematic support).
        self.finger_joints: list[np.ndarray] = []
        for fid in self.tip_frame_ids:
            parent = model.frames[fid].parentJoint
            support = [j for j in model.supports[parent] if j > 0]
            self.finger_joints.append(np.array(sorted(model.idx_vs[j] for j in support), dtype=int))
        # the columns of each tip's Jacobian that its joints fill (the rest are zero)
        m = len(self.tip_frame_ids)
        self.tip_support = np.zeros((m, nv), dtype=np.bool_)
        """Which columns of each tip's Jacobian its joints fill, (m, nv) bool (the rest
        are zero)."""
        for i, joints in enumerate(self.finger_joints):
            self.tip_support[i, joints] = True
        self._tip_joints = [model.frames[fid].parentJoint for fid in self.tip_frame_ids]
        self.tip_placements = np.array(
            [model.frames[fid].placement.translation for fid in self.tip_frame_ids], dtype=float
        ).reshape(m, 3)
        """Each tip frame's translation in its parent joint's frame, (m, 3) [m]."""
        self._pinocchio_views: tuple = (None,)
        self._views_track = False
        self._views_track = self._check_views()
        # load (or compile, the first time after installation) HandState's compiled
        # part now, not inside the first control step
        self.state(self.q_default)

    def pinocchio_views(self) -> tuple:
        """(data, nle, g, M, J, tip translations, :meth:`tip_bias_views`) of
        :attr:`data`: the arrays :meth:`HandState.compute
        <handqp.hand_state.HandState.compute>` reads after its Pinocchio pass, fetched
        once while they track ``data`` (see :meth:`_views_of`)."""
        views = self._pinocchio_views
        if views[0] is not self.data:
            views = self._views_of(self.data)
        return views

    def tip_bias_views(self, data: pin.Data) -> tuple:
        """(rotations, velocities, accelerations) of the tips' parent joints in
        ``data``, one tuple of m arrays each: their rotations to the world (3, 3) and
        their spatial velocities and accelerations in the joint frame ([linear;
        angular], (6,)), what :func:`~handqp.hand_state.frame_tip_bias` reads (cached
        for :attr:`data`, see :meth:`pinocchio_views`)."""
        if data is self.data:
            return self.pinocchio_views()[6]
        return self._bias_views_of(data)

    def _bias_views_of(self, data: pin.Data) -> tuple:
        """:meth:`tip_bias_views` of ``data``, fetched now."""
        joints = self._tip_joints
        return (
            tuple([data.oMi[j].rotation for j in joints]),
            tuple([data.v[j].vector for j in joints]),
            tuple([data.a[j].vector for j in joints]),
        )

    def _views_of(self, data: pin.Data) -> tuple:
        """(data, nle, g, M, J, tip translations, tip-bias views): the arrays
        HandState.compute reads.

        Pinocchio's accessors return arrays that view ``data``'s own memory, and the
        sizes never change, so the arrays of one ``data`` are fetched once and cached
        (each accessor costs about as much as copying its values); if they do not
        track ``data`` (:meth:`_check_views`), fresh ones are fetched every step.
        """
        views = (
            data,
            data.nle,
            data.g,
            data.M,
            data.J,
            tuple([data.oMf[fid].translation for fid in self.tip_frame_ids]),
            self._bias_views_of(data),
        )
        if self._views_track:
            self._pinocchio_views = views
        return views

    def _check_views(self) -> bool:
        """Whether arrays fetched from ``self.data`` follow later Pinocchio calls."""
        self._views_track = False
        views = self._views_of(self.data)
        q = self.q_default + 0.1
        pin.computeAllTerms(self.model, self.data, q, np.full(self._nv, 0.1))
        pin.updateFramePlacements(self.model, self.data)
        fresh = self._views_of(self.data)
        tracked = views[1:5] + views[5] + sum(views[6], ())
        now = fresh[1:5] + fresh[5] + sum(fresh[6], ())
        return all(np.array_equal(a, b) for a, b in zip(tracked, now, strict=True))

    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        tip_frames: Sequence[str],
        **kwargs: object,
    ) -> HandModel:
        """Build a hand from a URDF file; keyword arguments as for :class:`HandModel`."""
        path = Path(urdf_path)
        if path.is_dir():
            raise InvalidInput(f"URDF path {str(path)!r} is a folder; give the .urdf file")
        if not path.is_file():
            raise InvalidInput(f"URDF file {str(path)!r} does not exist")
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as err:
            reason = " ".join(str(err).split())[:200]
            raise InvalidInput(
                f"URDF file {str(path)!r} cannot be parsed as a robot model: {reason}"
            ) from err
        return cls(model, tip_frames, urdf_path=path, **kwargs)  # type: ignore[arg-type]

    @property
    def nv(self) -> int:
        """Number of joints."""
        return self._nv

    @property
    def n_fingers(self) -> int:
        """Number of fingers (fingertip frames)."""
        return len(self.tip_frame_ids)

    @property
    def q_default(self) -> np.ndarray:
        """Mid-range configuration, or the hand's declared default pose [rad]."""
        return getattr(self, "_q_default", 0.5 * (self.q_min + self.q_max))

    @q_default.setter
    def q_default(self, q: Sequence[float] | np.ndarray) -> None:
        self._q_default = self.check_vector(q, "q_default")

    def check_vector(
        self, x: Sequence[float] | np.ndarray, name: str, bound: float | None = None
    ) -> np.ndarray:
        """Return ``x`` as a finite float array of shape (nv,), or raise :class:`InvalidInput`.

        With ``bound``, an entry beyond +-``bound`` is passed to :meth:`_beyond_bound`
        (the joint-speed check of :meth:`state`).
        """
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as err:
            raise InvalidInput(f"{name} must be numeric with shape ({self._nv},)") from err
        if arr.shape != (self._nv,):
            raise InvalidInput(f"{name} must have shape ({self._nv},), got shape {arr.shape}")
        # A sum is non-finite iff some entry is NaN/inf (or the values are so huge
        # that they overflow, which is equally invalid input): one cheap reduction,
        # and a Python sum of the few values is cheaper than numpy's.
        values = arr.tolist()
        if not math.isfinite(sum(values)):
            raise InvalidInput(f"{name} must be finite, got {arr}")
        if bound is not None and (max(values) > bound or min(values) < -bound):
            self._beyond_bound(arr)
        return arr

    def state(
        self,
        q: Sequence[float] | np.ndarray,
        dq: Sequence[float] | np.ndarray | None = None,
        *,
        tip_bias: bool = False,
    ) -> HandState:
        """Compute everything a controller needs at (q, dq), once: see :class:`HandState`
        (with ``tip_bias``, also the tips' dJ dq, :attr:`HandState.tip_bias`).

        Raises:
            InvalidInput: ``q`` or ``dq`` is not a finite vector of shape (nv,), or a
                joint speed exceeds :data:`ABSURD_SPEED_FACTOR` times its ``v_max``.
        """
        q = self.check_vector(q, "q")
        # the speeds against the smallest bound first; per joint only beyond it
        dq = (
            np.zeros(self._nv)
            if dq is None
            else self.check_vector(dq, "dq", bound=self._speed_bound_min)
        )
        return HandState.compute(self, q, dq, tip_bias)

    def _beyond_bound(self, dq: np.ndarray) -> None:
        """Raise if a joint speed exceeds :data:`ABSURD_SPEED_FACTOR` times its limit."""
        over = np.flatnonzero(np.abs(dq) > self._speed_bound)
        if over.size:
            j = int(over[0])
            raise InvalidInput(
                f"dq[{j}] = {dq[j]:.3g} rad/s is more than {ABSURD_SPEED_FACTOR:g} x the "
                f"joint's speed limit ({self.v_max[j]:g} rad/s): not a usable measurement"
            )

    def tip_positions(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Fingertip positions in the world frame, shape (n_fingers, 3) [m]."""
        q = self.check_vector(q, "q")
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation for f in self.tip_frame_ids])

    def clip_torque(self, tau: np.ndarray) -> np.ndarray:
        """Clip a torque to the torque limits [N m]."""
        # np.minimum(np.maximum(...)) is np.clip, bit for bit, with less call overhead
        return np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)

    def __repr__(self) -> str:
        return f"HandModel(name={self.name!r}, nv={self.nv}, tips={self.tip_frames})"
