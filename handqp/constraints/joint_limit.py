r"""JointLimit: joint position and velocity limits at torque level, soft."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from handqp.checks import finite_array
from handqp.compiled import kernel
from handqp.constraints.constraint import Constraint, LinearConstraint
from handqp.errors import InvalidInput
from handqp.linalg import spd_inverse

if TYPE_CHECKING:
    from handqp.hand_model import HandModel
    from handqp.hand_state import HandState
    from handqp.tasks.contact_map import ContactMap

__all__ = [
    "BRAKE_TORQUE",
    "LOWER_POS",
    "UPPER_POS",
    "V_OVER_T",
    "JointLimit",
    "acceleration_bounds",
    "add_joint_limit_rows",
    "joint_bounds",
]

# rows of JointLimit's per-joint constants table (JointLimit.constants)
UPPER_POS = 0
"""2 (q_max - margin) / T^2 [rad/s^2]."""
LOWER_POS = 1
"""2 (q_min + margin) / T^2 [rad/s^2]."""
V_OVER_T = 2
"""v_max / T [rad/s^2]."""
BRAKE_TORQUE = 3
"""beta tau_max, the torque counted on for braking [N m]."""


@kernel
def joint_bounds(
    j: int,
    q: np.ndarray,
    dq: np.ndarray,
    mobility: float,
    c_pos: float,
    c_vel: float,
    table: np.ndarray,
) -> tuple:
    """(lower, upper) acceleration bound of joint j [rad/s^2], lower <= upper always.

    ``mobility`` = (M(q)^-1)_jj; c_pos = 2 / T^2, c_vel = 2 / T; ``table``: the
    per-joint constants (rows :data:`UPPER_POS`, :data:`LOWER_POS`, :data:`V_OVER_T`,
    :data:`BRAKE_TORQUE`), see :class:`JointLimit`.
    """
    # 2 (q_lim - q - dq T) / T^2 = 2 q_lim / T^2 - (2 q / T^2 + 2 dq / T)
    drift = q[j] * c_pos + dq[j] * c_vel
    dq_over_T = dq[j] * (0.5 * c_vel)
    span_up = table[UPPER_POS, j] - drift
    span_low = table[LOWER_POS, j] - drift
    up = min(span_up, table[V_OVER_T, j] - dq_over_T)
    low = max(span_low, -table[V_OVER_T, j] - dq_over_T)
    # braking: the speed at T stays within what the braking deceleration stops in
    # the distance left, (dq + a T)^2 <= 2 a_b (q_lim - q - dq T)
    a_brake = table[BRAKE_TORQUE, j] * mobility
    if a_brake < np.inf:
        reach_up = np.sqrt(2.0 * a_brake * max(span_up, 0.0) / c_pos)
        reach_low = np.sqrt(2.0 * a_brake * max(-span_low, 0.0) / c_pos)
        up = min(up, (reach_up - dq[j]) * (0.5 * c_vel))
        low = max(low, (-reach_low - dq[j]) * (0.5 * c_vel))
    return min(low, up), up  # never an empty set


@kernel
def acceleration_bounds(
    q: np.ndarray,
    dq: np.ndarray,
    mobility: np.ndarray,
    c_pos: float,
    c_vel: float,
    table: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> None:
    """:func:`joint_bounds` of every joint, into ``lower`` and ``upper`` (nv,)."""
    for j in range(q.shape[0]):
        lower[j], upper[j] = joint_bounds(j, q, dq, mobility[j], c_pos, c_vel, table)


@kernel
def add_joint_limit_rows(
    M: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    external_torque: np.ndarray,
    c_pos: float,
    c_vel: float,
    table: np.ndarray,
    group: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    row: int,
) -> bool:
    """JointLimit's rows [S M^-1; -S M^-1] u <= [S (a_up - a_ext); -S (a_low - a_ext)]
    (S = diag(M_jj), a_ext = M^-1 tau_ext) into G[row:row + 2 nv, :nv] and h; False
    when M is not numerically positive definite (then partly written).

    Args:
        M: joint-space inertia (nv, nv); q, dq: the state (nv,);
        external_torque: tau_ext (nv,) [N m] (zeros: contacts ignored);
        c_pos, c_vel, table: :attr:`JointLimit.constants`.
        group: (nv,) ints, a joint's finger: M^-1 is computed by blocks when M is block
            diagonal by it (:func:`~handqp.linalg.spd_inverse`).
    """
    nv = q.shape[0]
    m_inv = np.empty((nv, nv))
    if not spd_inverse(M, m_inv, group):
        return False
    for a in range(nv):
        lower, upper = joint_bounds(a, q, dq, m_inv[a, a], c_pos, c_vel, table)
        scale = M[a, a]
        shift = 0.0
        for b in range(nv):
            value = scale * m_inv[a, b]
            G[row + a, b] = value
            G[row + nv + a, b] = -value
            shift += m_inv[a, b] * external_torque[b]
        h[row + a] = scale * (upper - shift)
        h[row + nv + a] = -scale * (lower - shift)
    return True


class JointLimit(Constraint):
    r"""Bound the joint acceleration so position and speed stay in their limits over T.

    The joint acceleration is predicted as :math:`\ddot q = M^{-1} (u + \tau_{ext})`
    with :math:`\tau_{ext}` the joint torque of the contacts measured at the previous
    step: ``command.contact_torque`` (every contact on the hand, fingertips and links),
    else :math:`\sum_i J_i^T f_i` of the fingertip forces ``command.tip_forces``; with
    ``measured_forces=False`` or no measurement, :math:`\tau_{ext} = 0` (contacts
    ignored). Without it, a finger pressing on the cube looks free to the rows: the
    cube's push-back can hold a joint past its limit while the QP, predicting the
    push-back's absence, spends no torque against it. Holding :math:`\ddot q` for a
    horizon T keeps :math:`q(T) \le q_{max}` and :math:`\dot q(T) \le v_{max}` when

    .. math::

        \ddot q \le \bar a = \min\Big(\frac{2 (q_{max} - q - \dot q T)}{T^2},
                                      \frac{v_{max} - \dot q}{T}\Big),
        \qquad
        \ddot q \ge \underline a = \max\Big(\frac{2 (q_{min} - q - \dot q T)}{T^2},
                                            \frac{-v_{max} - \dot q}{T}\Big),

    and, so that a joint running at its limit can still stop, the speed at T within
    what a braking deceleration :math:`a_b = \beta \tau_{max} (M^{-1})_{jj}` stops in the
    distance left, :math:`\dot q + \ddot q T \le \sqrt{2 a_b (q_{max} - q - \dot q T)}`
    (and the mirror bound at q_min): without it a 5 ms horizon starts braking a joint at
    3 rad/s about 15 mrad before its limit, where it needs some 20 mrad at full torque.

    The set is never empty: where :math:`\underline a > \bar a` (a state already outside
    its limits, or moving too fast) the lower bound is replaced by
    :math:`\min(\underline a, \bar a)`. Row j is scaled by :math:`M_{jj}` so it reads in
    [N m]: :math:`M_{jj} (M^{-1} u)_j \le M_{jj} (\bar a_j - (M^{-1} \tau_{ext})_j)`.
    The rows are soft (they can conflict with the torque limits) with one slack per
    finger, in [N m].

    Args:
        hand: the hand (``q_min``, ``q_max`` [rad], ``v_max`` [rad/s], finger joints);
            its limits are copied at construction (the bounds' constants use them).
        horizon: T [s]. The default 5 ms (five 1 kHz control steps) makes the rows a
            safety net: on a seed-like TriFingerPro trajectory (benchmarks/step_timing.py)
            they are active at the optimum on 0% of steps at T = 5 ms, 55% at 10 ms, 87%
            at 20 ms and 100% at 50 ms, where they change the torque by 0.4 N m (median)
            against the seed, because the light distal links reach ~750 rad/s^2 under
            0.3 N m in the contact-free model ddq = M^-1 u.
        soft: whether the rows get slack (default True).
        slack_weight: penalty on the slack [1/(N m)^2].
        measured_forces: predict with the measured joint torque of the contacts (see
            above).
        braking: beta, the fraction of the torque limit the braking bound counts on
            (> 0, default 0.5: the rest is left to gravity, the other joints of the
            finger and the measured contacts; ``inf`` turns the bound off).
        margin: keep the positions this far inside their limits [rad], a scalar or one
            value per joint, >= 0 and below half of every joint's range: the rows
            then bound q(T) by q_min + margin and q_max - margin. The prediction
            uses the previous step's contact torque, so a load that changes within
            a step, or one larger than the torque limits can hold (the cube pressed
            onto a link), still moves a joint; the margin is the travel it has
            before the limit itself.
    """

    def __init__(
        self,
        hand: HandModel,
        horizon: float = 0.005,
        soft: bool = True,
        slack_weight: float = 1e5,
        measured_forces: bool = True,
        margin: float | np.ndarray = 0.0,
        braking: float = 0.5,
    ) -> None:
        super().__init__(soft=soft, slack_weight=slack_weight)
        braking = float(braking)
        if not braking > 0:  # NaN too
            raise InvalidInput(f"braking must be > 0 (inf: off), got {braking}")
        self.measured_forces = bool(measured_forces)
        self._n_fingers = hand.n_fingers
        horizon = float(horizon)
        if not np.isfinite(horizon) or horizon <= 0:
            raise InvalidInput(f"horizon must be finite and > 0 [s], got {horizon}")
        self._horizon = horizon
        self.q_min = hand.q_min.copy()
        self.q_max = hand.q_max.copy()
        self.v_max = hand.v_max.copy()
        nv = hand.nv
        try:
            margins = np.broadcast_to(np.asarray(margin, dtype=float), (nv,)).copy()
        except (TypeError, ValueError) as err:
            raise InvalidInput(
                f"margin must be a scalar or {nv} values [rad], got {margin!r}"
            ) from err
        half_range = 0.5 * (self.q_max - self.q_min)
        if not (np.all(np.isfinite(margins)) and np.all(margins >= 0)) or np.any(
            margins >= half_range
        ):
            raise InvalidInput(
                f"margin must be >= 0 and below half of each joint's range "
                f"({np.round(half_range, 4).tolist()} rad), got {margins.tolist()}"
            )
        self._margin = margins
        c_pos = 2.0 / (horizon * horizon)
        table = np.empty((4, nv))
        table[UPPER_POS] = c_pos * (self.q_max - margins)
        table[LOWER_POS] = c_pos * (self.q_min + margins)
        table[V_OVER_T] = self.v_max / horizon
        table[BRAKE_TORQUE] = braking * hand.tau_max
        self._constants = (c_pos, 2.0 / horizon, table)
        self._braking = braking
        # One slack per finger (a joint belongs to the first finger that moves it).
        group = np.full(nv, -1, dtype=np.int64)
        for i, joints in enumerate(hand.finger_joints):
            free = joints[group[joints] < 0]
            group[free] = i
        extra = np.flatnonzero(group < 0)
        n_groups = hand.n_fingers
        if extra.size:
            group[extra] = n_groups
            n_groups += 1
        self._group = group
        self._n_groups = n_groups
        self._slack_index = np.concatenate([group, group])

    @property
    def horizon(self) -> float:
        """The horizon T [s] (fixed at construction: the bounds' constants depend on it)."""
        return self._horizon

    @property
    def margin(self) -> np.ndarray:
        """The position margin per joint [rad] (fixed at construction, as the horizon)."""
        return self._margin.copy()

    @property
    def group(self) -> np.ndarray:
        """Each joint's finger (int64, nv; joints no finger moves form one more group)."""
        return self._group

    def acceleration_bounds(self, state: HandState) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint acceleration bounds [rad/s^2], lower <= upper always.

        Raises:
            InvalidInput: M is not numerically positive definite.
        """
        m_inv = np.empty_like(state.M)
        if not spd_inverse(state.M, m_inv, self._group):
            raise InvalidInput("M is not numerically positive definite")
        mobility = np.diag(m_inv).copy()
        lower = np.empty(state.q.shape[0])
        upper = np.empty(state.q.shape[0])
        acceleration_bounds(state.q, state.dq, mobility, *self._constants, lower, upper)
        return lower, upper

    @property
    def braking(self) -> float:
        """beta, the fraction of the torque limit counted on for braking (fixed at
        construction, as the horizon)."""
        return self._braking

    @property
    def constants(self) -> tuple[float, float, np.ndarray]:
        """The bounds' precomputed constants (c_pos = 2 / T^2, c_vel = 2 / T, the
        per-joint table), as :func:`joint_bounds` takes them."""
        return self._constants

    def external_torque(
        self, state: HandState, command: object, check_finite: bool = True
    ) -> np.ndarray | None:
        """tau_ext [N m] of the step, or None (``measured_forces`` off, or no measurement).

        ``command.contact_torque`` (the joint torques of every contact on the hand) when
        given, else J^T ``command.tip_forces`` (fingertip contacts only). With
        ``check_finite=False`` a float64 ``contact_torque`` of the right shape is returned
        without the finiteness check (for a caller that checks it itself).

        Raises:
            InvalidInput: a measurement is given but not finite with the right shape.
        """
        if not self.measured_forces:
            return None
        torque = getattr(command, "contact_torque", None)
        if torque is not None:
            # the closed loop's case first, without finite_array's call: a float64 array
            # of the right shape with a finite sum (then every entry is finite)
            if (
                type(torque) is np.ndarray
                and torque.dtype == np.float64
                and torque.shape == state.q.shape
                and (not check_finite or math.isfinite(sum(torque.tolist())))
            ):
                return torque
            return finite_array(torque, (state.q.shape[0],), "command.contact_torque", "[N m]")
        forces = getattr(command, "tip_forces", None)
        if forces is None:
            return None
        forces = finite_array(forces, (self._n_fingers, 3), "command.tip_forces", "[N]")
        return state.jacobian.T @ forces.reshape(-1)

    def external_acceleration(self, state: HandState, command: object) -> np.ndarray:
        """M^-1 tau_ext [rad/s^2] (zero without a measurement, see :meth:`external_torque`)."""
        torque = self.external_torque(state, command)
        if torque is None:
            return np.zeros(state.q.shape[0])
        return np.linalg.solve(state.M, torque)

    def compute(
        self, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> LinearConstraint:
        """Rows [S M^-1; -S M^-1] u <= [S (a_up - a_ext); -S (a_low - a_ext)] with
        S = diag(M_jj) and a_ext = M^-1 tau_ext (:func:`add_joint_limit_rows`).

        Raises:
            InvalidInput: M is not numerically positive definite, or a measurement is
                given but not finite with the right shape.
        """
        nv = state.q.shape[0]
        torque = self.external_torque(state, command)
        G = np.empty((2 * nv, nv))
        h = np.empty(2 * nv)
        if not add_joint_limit_rows(
            state.M,
            state.q,
            state.dq,
            np.zeros(nv) if torque is None else torque,
            *self._constants,
            self._group,
            G,
            h,
            0,
        ):
            raise InvalidInput("M is not numerically positive definite")
        if not self.soft:
            return LinearConstraint(G, h)
        return LinearConstraint(G, h, slack_index=self._slack_index, n_slack=self._n_groups)

    def violation(
        self, u: np.ndarray, state: HandState, command: object, contacts: ContactMap | None = None
    ) -> float:
        """Largest scaled row violation at u [N m]."""
        lower, upper = self.acceleration_bounds(state)
        ddq = np.linalg.solve(state.M, u) + self.external_acceleration(state, command)
        scale = np.diag(state.M)
        return float(np.max(scale * np.maximum(ddq - upper, lower - ddq)))
