r"""The arithmetic of the MoveToGoal phase, compiled: one call per carried step.

While the cube is held (the MoveToGoal phase, about 97 % of an RRC episode's steps)
the outer loop does per step: the cube's rotation from its quaternion, the grasp
carried with the cube and the drop check (:class:`~handqp.control.state_machine.GraspStateMachine`),
the sub-goal (:mod:`~handqp.control.interpolation`) and the seed's PID
(:class:`~handqp.control.pid.CubePID`). Each is a few operations on 3-vectors, where
a numpy or Python call costs more than its arithmetic; this module holds that
arithmetic once, as numba-compiled functions (``cache=True``: compiled once per
installation, then loaded) that the classes call one by one, and
:func:`move_step`, which runs them all in one call for the outer loop.

The classes keep their state in small float64 arrays that these functions update in
place; the layouts are the ``PID_*``, ``SUB_*`` and ``GAIN_*`` indices below. Norms
and products are plain sums in index order (not BLAS), the same in every path.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "MOVE_DROP",
    "MOVE_HELD",
    "MOVE_MISMATCH",
    "MOVE_SLOW_PATH",
    "carry_grasp",
    "grasp_matches",
    "move_step",
    "pid_command",
    "quaternion_rotation",
    "schedule_step",
    "subgoal_step",
    "warm_up",
]

# --- CubePID: gains (read only) and state (updated in place) -----------------------
GAIN_K_P = 0
GAIN_K_INTO = 1
GAIN_K_I = 2
GAIN_K_D = 3
GAIN_INTEGRAL_WINDOW = 4
GAIN_RESET_DISTANCE = 5
GAIN_FACTOR = 6
GAIN_INTERVAL = 7
GAIN_MAX_INCREASES = 8
GAIN_K_P_MAX = 9
GAIN_SETTLE_TOLERANCE = 10
GAIN_SETTLE_STEPS = 11
GAIN_SIZE = 12

PID_K_P = 0  # the scheduled gain (before the cap); these three are schedule_step's
PID_CALLS = 1  # schedule calls since the last reset
PID_INCREASES = 2  # gain increases since the last reset
PID_SETTLED = 3  # steps within settle_tolerance
PID_ERROR_SUM = 4  # 3 entries: the windowed sum of e
PID_LAST_ERROR = 7  # 3 entries: e of the last step
PID_HAS_LAST_ERROR = 10
PID_LAST_T = 11  # time of the last step with k_d > 0 (NaN: none yet)
PID_GOAL = 12  # 3 entries: the task goal the gains were reset for
PID_HAS_GOAL = 15
PID_SIZE = 16

# --- interpolators: kind, parameters and state --------------------------------------
KIND_NONE = 0
KIND_LINEAR = 1
KIND_MOVING = 2

SUB_GOAL = 0  # 3 entries: the goal the sub-goals were made for
SUB_HAS_GOAL = 3
SUB_INDEX = 4  # linear: index of the current sub-goal
SUB_STEPS = 5  # linear: calls on the current sub-goal
SUB_SIZE = 6

# --- move_step's answers ---------------------------------------------------------------
MOVE_HELD = 0
"""The grasp check passed; the command is written."""
MOVE_MISMATCH = 1
"""The grasp check failed once more but no drop yet; the command is written."""
MOVE_DROP = 2
"""This failed check would be a drop: nothing was written or updated."""
MOVE_SLOW_PATH = 3
"""Non-finite inputs or a zero quaternion: nothing was written or updated."""


@njit(cache=True)
def _norm(x: np.ndarray) -> float:
    s = 0.0
    for v in x.ravel():
        s += v * v
    return np.sqrt(s)


@njit(cache=True)
def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """||a - b|| of two 3-vectors."""
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def _moved(goal: np.ndarray, state: np.ndarray, offset: int, distance: float) -> bool:
    """The goal differs from the one stored at ``state[offset:offset + 3]`` by more
    than ``distance``."""
    s = state[offset : offset + 3]
    if goal[0] == s[0] and goal[1] == s[1] and goal[2] == s[2]:
        return False
    return _distance(goal, s) > distance


@njit(cache=True)
def quaternion_rotation(q: np.ndarray, out: np.ndarray) -> bool:
    """Write the rotation matrix (cube to world) of the quaternion q = (x, y, z, w),
    normalised, into ``out`` (3, 3); False (nothing written) if ||q|| < 1e-12."""
    norm = _norm(q)
    if not norm >= 1e-12:
        return False
    x, y, z, w = q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm
    out[0, 0] = 1 - 2 * (y * y + z * z)
    out[0, 1] = 2 * (x * y - z * w)
    out[0, 2] = 2 * (x * z + y * w)
    out[1, 0] = 2 * (x * y + z * w)
    out[1, 1] = 1 - 2 * (x * x + z * z)
    out[1, 2] = 2 * (y * z - x * w)
    out[2, 0] = 2 * (x * z - y * w)
    out[2, 1] = 2 * (y * z + x * w)
    out[2, 2] = 1 - 2 * (x * x + y * y)
    return True


@njit(cache=True)
def carry_grasp(local: np.ndarray, cube: np.ndarray, rotation: np.ndarray, out: np.ndarray) -> None:
    """The grasp stored in the cube frame carried to the world, into ``out`` (3 m, 3).

    ``local`` stacks the grasp-time tips, contact points (both relative to the cube
    centre) and normals, each (m, 3), in the cube frame: rows ``R p + c`` for the
    points, ``R n`` for the normals.
    """
    rows = local.shape[0]
    m = rows // 3
    for i in range(rows):
        a, b, c = local[i, 0], local[i, 1], local[i, 2]
        for j in range(3):
            v = rotation[j, 0] * a + rotation[j, 1] * b + rotation[j, 2] * c
            out[i, j] = v + cube[j] if i < 2 * m else v


@njit(cache=True)
def grasp_matches(
    tips: np.ndarray, expected: np.ndarray, centroid_tolerance: float, frobenius_tolerance: float
) -> bool:
    """The drop check: the tip centroids within ``centroid_tolerance`` and the (m, 3)
    difference within ``frobenius_tolerance`` (Frobenius norm) [m]."""
    m = tips.shape[0]
    c = np.zeros(3)
    total = 0.0
    for i in range(m):
        for j in range(3):
            d = expected[i, j] - tips[i, j]
            c[j] += d
            total += d * d
    c /= m
    if not _norm(c) < centroid_tolerance:
        return False
    return np.sqrt(total) < frobenius_tolerance


@njit(cache=True)
def subgoal_step(
    kind: int,
    params: np.ndarray,
    state: np.ndarray,
    points: np.ndarray,
    cube: np.ndarray,
    goal: np.ndarray,
    out: np.ndarray,
) -> None:
    """One step of a built-in interpolator: the sub-goal into ``out`` (3,).

    ``params``: change_distance, tolerance, max_steps_per_point (< 0: none),
    max_distance. ``state``: the ``SUB_*`` layout. ``points``: the (N, 3) sub-goals of a
    linear interpolator (rewritten on a new goal).
    """
    if state[SUB_HAS_GOAL] == 0.0 or _moved(goal, state, SUB_GOAL, params[0]):
        state[SUB_GOAL : SUB_GOAL + 3] = goal
        state[SUB_HAS_GOAL] = 1.0
        if kind == KIND_LINEAR:
            n = points.shape[0]
            for k in range(n):
                f = (k + 1.0) / n
                for j in range(3):
                    points[k, j] = cube[j] + f * (goal[j] - cube[j])
            points[n - 1] = goal
            state[SUB_INDEX] = 0.0
            state[SUB_STEPS] = 0.0
    if kind == KIND_NONE:
        out[:] = goal
    elif kind == KIND_LINEAR:
        last = points.shape[0] - 1
        index = int(state[SUB_INDEX])
        steps = state[SUB_STEPS]
        while index < last and _distance(cube, points[index]) < params[1]:
            index += 1
            steps = 0.0
        if params[2] >= 0 and index < last and steps >= params[2]:
            index += 1
            steps = 0.0
        state[SUB_INDEX] = index
        state[SUB_STEPS] = steps + 1.0
        out[:] = points[index]
    else:
        distance = _distance(goal, cube)
        if distance <= params[3]:
            out[:] = goal
        else:
            scale = params[3] / distance
            for j in range(3):
                out[j] = cube[j] + (goal[j] - cube[j]) * scale


@njit(cache=True)
def schedule_step(
    state: np.ndarray, factor: float, interval: float, max_increases: float, frozen: bool
) -> None:
    """The gain schedule of the PID laws (CubePID and TipPD): one call counted in
    ``state[1]``; unless ``frozen`` or ``state[2]`` (the increases) reached
    ``max_increases``, the gain ``state[0]`` is multiplied by ``factor`` every
    ``interval`` calls."""
    state[1] += 1.0
    if not frozen and state[2] < max_increases:
        if int(state[1]) % int(interval) == 0:
            state[0] *= factor
            state[2] += 1.0


@njit(cache=True)
def _reset_pid(gains: np.ndarray, state: np.ndarray) -> None:
    """Gains, integral, derivative memory and settle count back to their start (the
    stored goal stays)."""
    state[PID_K_P] = gains[GAIN_K_P]
    state[PID_CALLS] = 0.0
    state[PID_INCREASES] = 0.0
    state[PID_SETTLED] = 0.0
    state[PID_ERROR_SUM : PID_ERROR_SUM + 3] = 0.0
    state[PID_LAST_ERROR : PID_LAST_ERROR + 3] = 0.0
    state[PID_HAS_LAST_ERROR] = 0.0
    state[PID_LAST_T] = np.nan


@njit(cache=True)
def pid_command(
    gains: np.ndarray,
    state: np.ndarray,
    tips: np.ndarray,
    cube: np.ndarray,
    subgoal: np.ndarray,
    goal: np.ndarray,
    t: float,
    out: np.ndarray,
) -> None:
    """The seed's cube PID (see :class:`~handqp.control.pid.CubePID`) into ``out`` (m, 3).

    In the seed's order: the gain schedule steps (frozen once settled), the gain is
    capped, a goal that moved by more than reset_distance resets gains and integral;
    then F_i = k_into n_i + k_p e + k_i sum(e) + k_d de/dt with n the jointly
    normalised tip-to-centre vectors and e = subgoal - cube. ``t`` [s] is used only
    when k_d > 0 (the caller checks it is finite then).
    """
    schedule_step(
        state,
        gains[GAIN_FACTOR],
        gains[GAIN_INTERVAL],
        gains[GAIN_MAX_INCREASES],
        state[PID_SETTLED] > gains[GAIN_SETTLE_STEPS],
    )
    state[PID_K_P] = min(state[PID_K_P], gains[GAIN_K_P_MAX])
    if state[PID_HAS_GOAL] == 0.0:
        state[PID_GOAL : PID_GOAL + 3] = goal
        state[PID_HAS_GOAL] = 1.0
    elif _moved(goal, state, PID_GOAL, gains[GAIN_RESET_DISTANCE]):
        state[PID_GOAL : PID_GOAL + 3] = goal
        _reset_pid(gains, state)

    m = tips.shape[0]
    total = 0.0
    for i in range(m):
        for j in range(3):
            d = cube[j] - tips[i, j]
            out[i, j] = d
            total += d * d
    norm = np.sqrt(total)
    k_into = gains[GAIN_K_INTO]

    e0, e1, e2 = subgoal[0] - cube[0], subgoal[1] - cube[1], subgoal[2] - cube[2]
    error_norm = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    s = PID_ERROR_SUM
    if error_norm < gains[GAIN_INTEGRAL_WINDOW]:
        state[s] += e0
        state[s + 1] += e1
        state[s + 2] += e2
    if error_norm < gains[GAIN_SETTLE_TOLERANCE]:
        state[PID_SETTLED] += 1.0
    elif state[PID_SETTLED] > gains[GAIN_SETTLE_STEPS]:
        state[PID_SETTLED] = 0.0

    k_p, k_i, k_d = state[PID_K_P], gains[GAIN_K_I], gains[GAIN_K_D]
    l0 = k_p * e0 + k_i * state[s]
    l1 = k_p * e1 + k_i * state[s + 1]
    l2 = k_p * e2 + k_i * state[s + 2]
    if k_d > 0:
        last, last_t = PID_LAST_ERROR, state[PID_LAST_T]
        if state[PID_HAS_LAST_ERROR] != 0.0 and last_t == last_t and t > last_t:
            dt = t - last_t
            l0 += k_d * ((e0 - state[last]) / dt)
            l1 += k_d * ((e1 - state[last + 1]) / dt)
            l2 += k_d * ((e2 - state[last + 2]) / dt)
        state[PID_LAST_T] = t
    state[PID_LAST_ERROR] = e0
    state[PID_LAST_ERROR + 1] = e1
    state[PID_LAST_ERROR + 2] = e2
    state[PID_HAS_LAST_ERROR] = 1.0
    for i in range(m):
        if norm > 0:
            out[i, 0] = k_into * (out[i, 0] / norm) + l0
            out[i, 1] = k_into * (out[i, 1] / norm) + l1
            out[i, 2] = k_into * (out[i, 2] / norm) + l2
        else:
            out[i, 0], out[i, 1], out[i, 2] = l0, l1, l2


@njit(cache=True)
def _all_finite(x: np.ndarray) -> bool:
    for v in x.ravel():
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True)
def move_step(
    t: float,
    tips: np.ndarray,
    cube: np.ndarray,
    quaternion: np.ndarray,
    tip_forces: np.ndarray,
    contact_torque: np.ndarray,
    goal: np.ndarray,
    grasp_local: np.ndarray,
    centroid_tolerance: float,
    frobenius_tolerance: float,
    failures_before_drop: int,
    kind: int,
    sub_params: np.ndarray,
    sub_state: np.ndarray,
    points: np.ndarray,
    gains: np.ndarray,
    pid_state: np.ndarray,
    rotation: np.ndarray,
    carried: np.ndarray,
    subgoal: np.ndarray,
    forces: np.ndarray,
) -> int:
    """One held MoveToGoal step: rotation, carried grasp, drop check, sub-goal, PID.

    Writes ``rotation`` (3, 3), ``carried`` (3 m, 3: tips, contact points, normals),
    ``subgoal`` (3,) and ``forces`` (m, 3) and updates the interpolator's and the PID's
    state, unless the answer is :data:`MOVE_DROP` (this failed check is the
    ``failures_before_drop``-th in a row; 1 means the next failure drops) or
    :data:`MOVE_SLOW_PATH` (an input is not finite, or the quaternion is zero), which
    leave everything untouched for the outer loop's checked path to handle.
    """
    if not (
        np.isfinite(t)
        and _all_finite(tips)
        and _all_finite(cube)
        and _all_finite(quaternion)
        and _all_finite(tip_forces)
        and _all_finite(contact_torque)
    ):
        return MOVE_SLOW_PATH
    if not quaternion_rotation(quaternion, rotation):
        return MOVE_SLOW_PATH
    carry_grasp(grasp_local, cube, rotation, carried)
    m = tips.shape[0]
    held = grasp_matches(tips, carried[:m], centroid_tolerance, frobenius_tolerance)
    if not held and failures_before_drop <= 1:
        return MOVE_DROP
    subgoal_step(kind, sub_params, sub_state, points, cube, goal, subgoal)
    pid_command(gains, pid_state, tips, cube, subgoal, goal, t, forces)
    return MOVE_HELD if held else MOVE_MISMATCH


def warm_up(n_fingers: int = 3) -> None:
    """Load (or compile, the first time after installation: several seconds) every
    function of this module that the classes call, with the argument types they pass.

    Numba compiles a function at its first call; without this, the first held
    MoveToGoal step of a fresh installation would stall the control loop for that
    long. :class:`~handqp.control.outer_loop.OuterLoop` calls it at construction.
    """
    m = n_fingers
    tips = np.zeros((m, 3))
    cube = np.zeros(3)
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    rotation = np.empty((3, 3))
    local = np.zeros((3 * m, 3))
    carried = np.empty((3 * m, 3))
    out = np.empty(3)
    forces = np.empty((m, 3))
    gains = np.zeros(GAIN_SIZE)
    gains[GAIN_INTERVAL] = 1.0
    params = np.zeros(4)
    for kind in (KIND_NONE, KIND_LINEAR, KIND_MOVING):
        move_step(
            0.0,
            tips,
            cube,
            quaternion,
            tips,
            np.zeros(1),
            cube,
            local,
            1.0,
            1.0,
            2,
            kind,
            params,
            np.zeros(SUB_SIZE),
            np.zeros((2, 3)),
            gains,
            np.zeros(PID_SIZE),
            rotation,
            carried,
            out,
            forces,
        )
        subgoal_step(kind, params, np.zeros(SUB_SIZE), np.zeros((2, 3)), cube, cube, out)
    quaternion_rotation(quaternion, rotation)
    carry_grasp(local, cube, rotation, carried)
    grasp_matches(tips, tips, 1.0, 1.0)
    pid_command(gains, np.zeros(PID_SIZE), tips, cube, cube, cube, 0.0, forces)
    schedule_step(np.zeros(3), 1.0, 1, 1, False)  # TipPD's argument types
