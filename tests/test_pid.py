"""The seed's cube PID and the approach-phase tip PD, on hand-made inputs."""

from __future__ import annotations

import numpy as np
import pytest

from handqp.control.pid import SEED_SIM_GAINS, CubePID, PIDGains
from handqp.control.tip_pd import SEED_SIM_INTO_GAINS, SEED_SIM_LOWER_GAINS, TipGains, TipPD
from handqp.errors import InvalidInput

CUBE = np.array([0.0, 0.0, 0.0325])
# tips 5 cm from the cube centre along +x, +y, +z
TIPS = CUBE + 0.05 * np.eye(3)


def test_seed_preset_values():
    g = SEED_SIM_GAINS
    assert (g.k_p, g.k_into, g.k_i, g.k_d) == (0.5, 0.18, 0.002, 0.0)
    assert (g.gain_factor, g.gain_interval, g.max_gain_increases, g.k_p_max) == (
        1.002,
        1,
        2000,
        2.0,
    )
    assert (g.integral_window, g.reset_distance) == (0.1, 0.01)


def test_into_direction_is_normalised_jointly():
    pid = CubePID(PIDGains(k_i=0.0))
    force = pid.command(TIPS, CUBE, subgoal=CUBE)  # e = 0: only the squeeze term
    expected = 0.18 * (-np.eye(3)) / np.sqrt(3.0)  # one norm over the stacked 9-vector
    np.testing.assert_allclose(force, expected, atol=1e-15)
    assert np.linalg.norm(force) == pytest.approx(0.18)


def test_pid_law_first_step_numbers():
    pid = CubePID()
    e = np.array([0.02, 0.0, 0.0])
    force = pid.command(TIPS, CUBE, subgoal=CUBE + e)
    squeeze = 0.18 * (-np.eye(3)) / np.sqrt(3.0)
    # seed order: the gain grows before it is used (0.5 * 1.002), then e enters the sum
    linear = (0.5 * 1.002) * e + 0.002 * e
    np.testing.assert_allclose(force - squeeze, np.tile(linear, (3, 1)), atol=1e-15)
    assert force[0, 0] - squeeze[0, 0] == pytest.approx(0.01006)


def test_integral_accumulates_only_inside_window():
    pid = CubePID(PIDGains(k_into=0.0, gain_factor=1.0))
    far = np.array([0.2, 0.0, 0.0])  # ||e|| = 0.2 >= 0.1: not summed
    for _ in range(3):
        force = pid.command(TIPS, CUBE, subgoal=CUBE + far)
    np.testing.assert_array_equal(pid.error_sum, np.zeros(3))
    np.testing.assert_allclose(force[1], 0.5 * far, atol=1e-15)
    near = np.array([0.0, 0.05, 0.0])  # subgoal varies, the task goal stays: no reset
    goal = CUBE + far
    pid2 = CubePID(PIDGains(k_into=0.0, gain_factor=1.0))
    for _ in range(4):
        force = pid2.command(TIPS, CUBE, subgoal=CUBE + near, goal=goal)
    np.testing.assert_allclose(pid2.error_sum, 4 * near, atol=1e-15)
    np.testing.assert_allclose(force[2], 0.5 * near + 0.002 * 4 * near, atol=1e-15)
    # just outside the window (0.1 exactly) is not summed
    pid3 = CubePID(PIDGains(k_into=0.0))
    pid3.command(TIPS, CUBE, subgoal=CUBE + np.array([0.0, 0.0, 0.1]))
    np.testing.assert_array_equal(pid3.error_sum, np.zeros(3))


def test_goal_move_over_1cm_resets_gains_and_integral():
    pid = CubePID(PIDGains(k_into=0.0))
    e = np.array([0.01, 0.0, 0.0])
    goal = CUBE + e
    for _ in range(10):
        pid.command(TIPS, CUBE, subgoal=goal, goal=goal)
    assert pid.k_p == pytest.approx(0.5 * 1.002**10)
    np.testing.assert_allclose(pid.error_sum, 10 * e)
    # a move of 5 mm: no reset
    small = goal + np.array([0.0, 0.005, 0.0])
    pid.command(TIPS, CUBE, subgoal=goal, goal=small)
    assert pid.k_p == pytest.approx(0.5 * 1.002**11)
    # a move of 2 cm: gains back to the initial value, integral restarts from this e
    big = small + np.array([0.0, 0.02, 0.0])
    force = pid.command(TIPS, CUBE, subgoal=goal, goal=big)
    assert pid.k_p == 0.5
    np.testing.assert_allclose(pid.error_sum, e)
    np.testing.assert_allclose(force[0], 0.5 * e + 0.002 * e, atol=1e-15)


def test_gain_schedule_and_cap():
    far = CUBE + np.array([0.5, 0.0, 0.0])
    pid = CubePID()
    for _ in range(100):
        pid.command(TIPS, CUBE, subgoal=far)
    assert pid.k_p == pytest.approx(0.5 * 1.002**100)  # 0.61058
    assert pid.k_p == pytest.approx(0.61058, abs=1e-5)
    for _ in range(600):
        pid.command(TIPS, CUBE, subgoal=far)
    assert pid.k_p == 2.0  # 0.5 * 1.002**700 = 2.02 > cap
    # without the cap, growth stops after 2000 increases
    uncapped = CubePID(PIDGains(k_p_max=1e3))
    for _ in range(2500):
        uncapped.command(TIPS, CUBE, subgoal=far)
    assert uncapped.k_p == pytest.approx(0.5 * 1.002**2000)
    assert uncapped.k_p == pytest.approx(27.2, rel=1e-2)


def test_gain_schedule_freezes_at_goal():
    pid = CubePID()
    near = CUBE + np.array([0.005, 0.0, 0.0])  # within the 1 cm settle tolerance
    for _ in range(30):
        pid.command(TIPS, CUBE, subgoal=near)
    # 21 growth steps, then frozen (more than 20 steps at the goal)
    assert pid.k_p == pytest.approx(0.5 * 1.002**21)
    far = CUBE + np.array([0.05, 0.0, 0.0])
    pid.command(TIPS, CUBE, subgoal=far, goal=near)  # leaves the tolerance: unfreezes
    pid.command(TIPS, CUBE, subgoal=far, goal=near)
    assert pid.k_p == pytest.approx(0.5 * 1.002**22)


def test_derivative_term():
    pid = CubePID(PIDGains(k_into=0.0, k_i=0.0, k_d=0.1, gain_factor=1.0))
    goal = CUBE + np.array([0.02, 0.0, 0.0])
    pid.command(TIPS, CUBE, subgoal=goal, t=1.0)
    cube = CUBE + np.array([0.01, 0.0, 0.0])  # e went 0.02 -> 0.01 in 1 ms
    force = pid.command(TIPS, cube, subgoal=goal, t=1.001)
    assert force[0, 0] == pytest.approx(0.5 * 0.01 + 0.1 * (-10.0))
    with pytest.raises(InvalidInput):
        pid.command(TIPS, cube, subgoal=goal)  # t missing


def test_pid_validation():
    with pytest.raises(InvalidInput):
        PIDGains(k_p=-0.1)
    with pytest.raises(InvalidInput):
        PIDGains(gain_interval=0)
    with pytest.raises(InvalidInput):
        PIDGains(k_i=float("nan"))
    pid = CubePID()
    with pytest.raises(InvalidInput):
        pid.command(TIPS[:, :2], CUBE, CUBE)
    with pytest.raises(InvalidInput):
        pid.command(TIPS, np.array([0.0, np.inf, 0.0]), CUBE)
    with pytest.raises(InvalidInput):
        CubePID(gains="fast")  # type: ignore[arg-type]


def test_tip_pd_law_and_into_schedule():
    target = TIPS + np.array([0.01, -0.02, 0.0])
    pd = TipPD(TipGains(k_p=0.5))
    np.testing.assert_allclose(pd.command(TIPS, target), 0.5 * (target - TIPS))
    into = TipPD(SEED_SIM_INTO_GAINS)
    for _ in range(99):
        into.command(TIPS, target)
    assert into.k_p == 0.7
    into.command(TIPS, target)
    assert into.k_p == pytest.approx(0.7 * 1.2)
    for _ in range(3000):
        into.command(TIPS, target)
    assert into.k_p == pytest.approx(0.7 * 1.2**20)


def test_tip_pd_integral_window_and_damping():
    lower = TipPD(SEED_SIM_LOWER_GAINS)  # k_p 0.8, k_i 0.001, window 0.1 on finger 0
    target = TIPS + np.array([0.0, 0.0, -0.05])
    lower.command(TIPS, target)
    force = lower.command(TIPS, target)
    np.testing.assert_allclose(force, 0.8 * (target - TIPS) + 0.001 * 2 * (target - TIPS))
    outside = TipPD(SEED_SIM_LOWER_GAINS)
    far = TIPS + np.array([0.0, 0.0, -0.2])
    np.testing.assert_allclose(outside.command(TIPS, far), 0.8 * (far - TIPS))
    damped = TipPD(TipGains(k_p=1.0, k_d=0.2))
    velocity = np.full((3, 3), 0.5)
    np.testing.assert_allclose(damped.command(TIPS, TIPS, velocity), -0.1 * np.ones((3, 3)))
    with pytest.raises(InvalidInput):
        damped.command(TIPS, TIPS)
    with pytest.raises(InvalidInput):
        pd = TipPD(TipGains())
        pd.command(TIPS, TIPS[:2])


def _seed_pid_numpy(gains: PIDGains, steps):
    """The CubePID law written with numpy arrays throughout (the seed's arithmetic)."""
    k_p, increases, error_sum, last_error, last_t, settled, goal_seen = (
        gains.k_p,
        0,
        np.zeros(3),
        None,
        None,
        0,
        None,
    )
    calls, out = 0, []
    for tips, cube, sub, goal, t in steps:
        calls += 1
        if not (settled > gains.settle_steps or increases >= gains.max_gain_increases):
            if calls % gains.gain_interval == 0:
                k_p *= gains.gain_factor
                increases += 1
        k_p = min(k_p, gains.k_p_max)
        if goal_seen is None:
            goal_seen = goal.copy()
        elif np.linalg.norm(goal - goal_seen) > gains.reset_distance:
            goal_seen = goal.copy()
            k_p, calls, increases = gains.k_p, 0, 0
            error_sum, last_error, last_t, settled = np.zeros(3), None, None, 0
        into = cube - tips
        into = into / np.linalg.norm(into)
        error = sub - cube
        if np.linalg.norm(error) < gains.integral_window:
            error_sum += error
        if np.linalg.norm(error) < gains.settle_tolerance:
            settled += 1
        elif settled > gains.settle_steps:
            settled = 0
        linear = k_p * error + gains.k_i * error_sum
        if gains.k_d > 0:
            derivative = np.zeros(3)
            if last_error is not None and last_t is not None and t > last_t:
                derivative = (error - last_error) / (t - last_t)
            last_t = t
            linear = linear + gains.k_d * derivative
        last_error = error
        out.append(gains.k_into * into + linear)
    return out


@pytest.mark.parametrize("k_d", [0.0, 0.03])
def test_pid_is_the_numpy_law(k_d):
    # the compiled PID (plain sums, not BLAS) is the numpy law up to rounding
    rng = np.random.default_rng(5)
    goal = CUBE + np.array([0.05, 0.0, 0.02])
    steps = []
    for k in range(300):
        if k == 150:
            goal = goal + np.array([0.0, 0.03, 0.0])  # a goal change resets the PID
        cube = CUBE + rng.normal(scale=0.01, size=3)
        tips = cube + rng.normal(scale=0.04, size=(3, 3))
        sub = goal if k % 3 else cube + rng.normal(scale=0.005, size=3)
        steps.append((tips, cube, sub, goal, 0.001 * k))
    # every gain distinct, so that a gain read from another's slot shows
    gains = PIDGains(k_d=k_d, settle_steps=3, settle_tolerance=0.012, gain_interval=2)
    pid = CubePID(gains)
    forces = [pid.command(tips, cube, sub, goal, t) for tips, cube, sub, goal, t in steps]
    for got, want in zip(forces, _seed_pid_numpy(gains, steps), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
