r"""CubeEstimator: the held cube's present pose and velocity from a late, slow pose.

The official camera delivers the cube pose every 100 steps, 90 steps after it was
captured (:mod:`handqp.sim.camera`). While a grasp holds, the cube moves with the
fingertips, whose positions and velocities the joint encoders give at every step. The
estimator combines the two:

- **velocity**: the rigid motion (v_c, omega) that best explains the tip velocities
  :math:`v_i = J_i \dot q`, :math:`\min \sum_i \|v_c + \omega \times (p_i - \bar p) -
  v_i\|^2` (then moved to the cube centre), low-pass filtered with time constant
  ``velocity_time_constant``;
- **pose**: the last delivered pose, moved by the tips' rigid motion since its capture
  step (the observation's ``cube_pose_step`` where it says, else ``pose_delay_steps``
  before its arrival; a pose captured at the present step is taken as it is): with the tip frame
  :math:`(\bar p_k, R_k)` (centroid, and the rotation that best maps the grasp-time tip
  offsets onto the present ones, Kabsch), :math:`c = \bar p_k + R_k R_{k_c}^T (c_{obs} -
  \bar p_{k_c})`, :math:`R = R_k R_{k_c}^T R_{obs}`.

A delivery is recognised as a change of the observed pose. When the grasp closes, the
pose in hand is taken to hold at that step (the cube rests in the closing grasp); a
delivery whose capture step precedes the grasp is not used. Without a grasp the
estimate is the observed pose with zero velocity.

- **slip**: a delivered centre expressed in the tip frame of its capture step,
  :math:`o = R_{k_c}^T (c_{obs} - \bar p_{k_c})`, against the same at the grasp,
  :math:`\|o - o_0\|`: how far the cube has moved within the finger formation since
  the grasp closed (a rigid grasp keeps it at 0), known one camera delay late.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from handqp.compiled import kernel
from handqp.errors import InvalidInput
from handqp.linalg import cross3

__all__ = ["CubeEstimator", "rigid_rotation", "rigid_velocity"]


@kernel
def _det3(A: np.ndarray) -> float:
    """The determinant of a (3, 3) matrix, by cofactors along its first row."""
    return (
        A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
        - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )


@kernel
def rigid_rotation(reference: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The rotation R (3, 3) that best maps the centred ``reference`` points onto the
    centred ``points`` (both (m, 3)), least squares (Kabsch)."""
    m = reference.shape[0]
    ref_mean = np.zeros(3)
    mean = np.zeros(3)
    for i in range(m):
        for k in range(3):
            ref_mean[k] += reference[i, k] / m
            mean[k] += points[i, k] / m
    H = np.zeros((3, 3))
    for i in range(m):
        for r in range(3):
            for c in range(3):
                H[r, c] += (reference[i, r] - ref_mean[r]) * (points[i, c] - mean[c])
    U, _, Vt = np.linalg.svd(H)
    # the sign of det(V U^T) = det(V) det(U): both factors are orthogonal (each
    # determinant +-1 to rounding), so the sign of the product of their cofactor
    # determinants is the sign of the product matrix's determinant
    d = 1.0 if _det3(U) * _det3(Vt) >= 0.0 else -1.0
    for r in range(3):
        Vt[2, r] *= d
    return np.ascontiguousarray(Vt.T) @ np.ascontiguousarray(U.T)


@kernel
def rigid_velocity(points: np.ndarray, velocities: np.ndarray) -> tuple:
    r"""(v, omega): the rigid motion of the point set's centroid that best explains the
    point velocities (both (m, 3)), least squares with a 1e-12 damping on omega [m/s],
    [rad/s]."""
    m = points.shape[0]
    centre = np.zeros(3)
    for i in range(m):
        for k in range(3):
            centre[k] += points[i, k] / m
    A = np.zeros((3 * m, 6))
    for i in range(m):
        x = points[i, 0] - centre[0]
        y = points[i, 1] - centre[1]
        z = points[i, 2] - centre[2]
        for k in range(3):
            A[3 * i + k, k] = 1.0
        # omega x r = -[r]x omega
        A[3 * i, 4], A[3 * i, 5] = z, -y
        A[3 * i + 1, 3], A[3 * i + 1, 5] = -z, x
        A[3 * i + 2, 3], A[3 * i + 2, 4] = y, -x
    H = A.T @ A
    for k in range(3, 6):
        H[k, k] += 1e-12
    x = np.linalg.solve(H, A.T @ np.ascontiguousarray(velocities).ravel())
    return x[:3].copy(), x[3:].copy()


@kernel
def centroid_of(points: np.ndarray) -> np.ndarray:
    """The mean of the (m, 3) ``points``, (3,): numpy's ``points.sum(axis=0) /
    m``, summed from 0 in row order as numpy's reduction along the rows is."""
    m = points.shape[0]
    out = np.zeros(3)
    for i in range(m):
        for k in range(3):
            out[k] += points[i, k]
    for k in range(3):
        out[k] /= m
    return out


@kernel
def _record_pose(position: np.ndarray, rotation: np.ndarray, last: np.ndarray) -> bool:
    """Whether the pose (position (3,), rotation (3, 3)) differs from ``last`` (12,)
    anywhere (a NaN counts as different); ``last`` then holds the pose."""
    changed = False
    for k in range(3):
        changed = changed or position[k] != last[k]
        last[k] = position[k]
    for r in range(3):
        for c in range(3):
            changed = changed or rotation[r, c] != last[3 + 3 * r + c]
            last[3 + 3 * r + c] = rotation[r, c]
    return changed


@kernel
def _filtered_velocities(
    velocity: np.ndarray,
    angular_velocity: np.ndarray,
    v: np.ndarray,
    omega: np.ndarray,
    position: np.ndarray,
    centre: np.ndarray,
    blend: float,
) -> tuple:
    """(velocity, angular velocity) low-pass filtered by ``blend`` towards the rigid
    motion (v, omega) of the tips' centroid ``centre``, v moved to the cube centre
    ``position`` (v + omega x (position - centre)), [m/s] and [rad/s]."""
    moved = v + cross3(omega, position - centre)
    return (
        velocity + blend * (moved - velocity),
        angular_velocity + blend * (omega - angular_velocity),
    )


@kernel
def _tip_frame(reference: np.ndarray, tips: np.ndarray) -> tuple:
    """(centroid (3,) [m], rotation (3, 3)): the tip frame of the tips (m, 3) against
    the grasp-time ``reference`` tips (:func:`centroid_of`, :func:`rigid_rotation`)."""
    return centroid_of(tips), rigid_rotation(reference, tips)


@kernel
def _moved_pose_and_velocities(
    centroid: np.ndarray,
    frame: np.ndarray,
    captured_position: np.ndarray,
    captured_rotation: np.ndarray,
    captured_centroid: np.ndarray,
    captured_frame: np.ndarray,
    moved: bool,
    tips: np.ndarray,
    tip_velocities: np.ndarray,
    velocity: np.ndarray,
    angular_velocity: np.ndarray,
    blend: float,
) -> tuple:
    """(position [m], rotation, velocity [m/s], angular velocity [rad/s]) of the step
    (see the module): with ``moved`` the captured pose moved by the tip frame's motion
    since its capture (tip frame ``centroid``, ``frame`` now, ``captured_centroid``,
    ``captured_frame`` at the capture), else the captured pose as it is; the velocities
    low-pass filtered by ``blend`` towards the tips' rigid motion."""
    if moved:
        motion = frame @ captured_frame.T
        position = centroid + motion @ (captured_position - captured_centroid)
        rotation = motion @ captured_rotation
    else:
        position = captured_position.copy()
        rotation = captured_rotation.copy()
    v, omega = rigid_velocity(tips, tip_velocities)
    velocity, angular_velocity = _filtered_velocities(
        velocity, angular_velocity, v, omega, position, centroid, blend
    )
    return position, rotation, velocity, angular_velocity


class CubeEstimator:
    """Present cube pose and velocity of a held grasp (see the module).

    Args:
        pose_delay_steps: control steps between a pose's capture and its delivery
            (official camera: 90; exact pose: 0).
        velocity_time_constant: low-pass time constant of the velocity [s].
        dt: control period [s].
    """

    def __init__(
        self, pose_delay_steps: int = 90, velocity_time_constant: float = 0.01, dt: float = 0.001
    ) -> None:
        if isinstance(pose_delay_steps, bool) or not isinstance(pose_delay_steps, int):
            raise InvalidInput(f"pose_delay_steps must be an int >= 0, got {pose_delay_steps!r}")
        if pose_delay_steps < 0:
            raise InvalidInput(f"pose_delay_steps must be an int >= 0, got {pose_delay_steps}")
        if not (np.isfinite(velocity_time_constant) and velocity_time_constant >= 0):
            raise InvalidInput(
                f"velocity_time_constant must be >= 0 [s], got {velocity_time_constant}"
            )
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInput(f"dt must be > 0 [s], got {dt}")
        self.pose_delay_steps = pose_delay_steps
        self.velocity_time_constant = float(velocity_time_constant)
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new episode or a new grasp)."""
        self._reference: np.ndarray | None = None  # grasp-time tips (m, 3)
        self._history: deque[tuple[int, np.ndarray, np.ndarray]] = deque(
            maxlen=self.pose_delay_steps + 300
        )
        self._observed = False  # whether a pose was observed since the reset
        self._last_observed = np.zeros(12)  # its position and rotation
        self._capture: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.position = np.zeros(3)
        """Estimated cube centre, shape (3,) [m]."""
        self.rotation = np.eye(3)
        """Estimated cube orientation (cube to world), shape (3, 3)."""
        self.velocity = np.zeros(3)
        """Estimated cube centre velocity, shape (3,) [m/s]."""
        self.angular_velocity = np.zeros(3)
        """Estimated cube angular velocity, shape (3,) [rad/s]."""
        self.slip = 0.0
        """The last delivered pose's displacement within the grasp since it closed [m]
        (see the module; 0 without a grasp)."""
        self._offset: np.ndarray | None = None  # o_0, the grasp-time centre in the tip frame

    def release(self) -> None:
        """The grasp ended: the tips no longer tell where the cube is."""
        self._reference = None
        self._history.clear()
        self._capture = None
        self._offset = None
        self.slip = 0.0

    def update(
        self,
        step: int,
        observed_position: np.ndarray,
        observed_rotation: np.ndarray,
        tips: np.ndarray,
        tip_velocities: np.ndarray,
        held: bool,
        captured_step: int | None = None,
    ) -> None:
        """One control step: the observed (maybe late) pose, the tips, their velocities.

        Args:
            step: control step index.
            observed_position: the cube position the observation carries, (3,) [m].
            observed_rotation: its orientation (cube to world), (3, 3).
            tips: fingertip positions (m, 3) [m].
            tip_velocities: fingertip velocities (m, 3) [m/s].
            held: whether the grasp holds this step.
            captured_step: the control step the observed pose was captured at (None:
                ``pose_delay_steps`` before its arrival).
        """
        changed = _record_pose(observed_position, observed_rotation, self._last_observed)
        arrived = changed or not self._observed
        self._observed = True
        if not held:
            self.release()
            self.position = observed_position.copy()
            self.rotation = observed_rotation.copy()
            self.velocity = np.zeros(3)
            self.angular_velocity = np.zeros(3)
            return
        first = self._reference is None
        if first:
            self._reference = tips.copy()
        centroid, frame = _tip_frame(self._reference, tips)
        self._history.append((step, centroid, frame))
        if first:
            # the grasp closes on a cube at rest: the pose in hand holds now
            self._capture = (observed_position.copy(), observed_rotation.copy(), centroid, frame)
            self._offset = frame.T @ (observed_position - centroid)
        elif arrived:
            capture_step = step - self.pose_delay_steps if captured_step is None else captured_step
            captured = self._frame_at(capture_step)
            if captured is not None:
                self._capture = (observed_position.copy(), observed_rotation.copy(), *captured)
                offset = captured[1].T @ (observed_position - captured[0])
                assert self._offset is not None
                self.slip = float(np.linalg.norm(offset - self._offset))
        capture = self._capture
        moved = capture is not None and captured_step != step
        if not moved:
            capture = (observed_position, observed_rotation, centroid, frame)
        tau = self.velocity_time_constant
        blend = 1.0 if tau == 0.0 else min(1.0, self.dt / tau)
        self.position, self.rotation, self.velocity, self.angular_velocity = (
            _moved_pose_and_velocities(
                centroid,
                frame,
                *capture,  # type: ignore[misc]
                moved,
                tips,
                tip_velocities,
                self.velocity,
                self.angular_velocity,
                blend,
            )
        )

    def _frame_at(self, step: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The tip frame (centroid, rotation) recorded at ``step``, or None."""
        for k, centroid, frame in reversed(self._history):
            if k == step:
                return centroid, frame
            if k < step:
                return None
        return None
