"""handqp.estimation: the contact forces from proprioception, the cube's mass and the
planning friction, each against an independent reference (MuJoCo's contact forces,
Newton's law written out, the estimator's stated law)."""

import math

import numpy as np
import pytest

import handqp
from handqp.control.inner_map import Status
from handqp.errors import InvalidInput
from handqp.estimation import (
    ContactForceEstimator,
    FrictionEstimator,
    FrictionSettings,
    MassEstimator,
    MassSettings,
    MomentumObserver,
    fuse_normal_force,
    tip_forces_from_torque,
)
from handqp.rrc.world import CUBE_MASS, JOINT_DAMPING, TIP_CUBE_FRICTION
from handqp.tasks.object_wrench_task import GRAVITY
from handqp.tip_sensor import NO_CONTACT_READING, SATURATION_FORCE_N

HAND = handqp.trifingerpro()


@pytest.fixture(scope="module")
def grasp_run():
    """2 000 steps of the whole-hand controller grasping the cube in MuJoCo's official
    world (seed 0), with an independent force estimator beside it: per step the
    estimate, MuJoCo's tip forces and contact joint torques, the observer's torque."""
    pytest.importorskip("mujoco")
    from handqp.bench.configs import CONFIGS, VARIANTS, variant_trajectory
    from handqp.sim.engine import benchmark_simulator

    variant = VARIANTS["nominal"]
    sim = benchmark_simulator("mujoco", variant, HAND, False, np.random.default_rng(0))
    controller = handqp.make_controller(HAND, **CONFIGS["wholehand-triangle"].controller_kwargs())
    estimator = ContactForceEstimator(HAND, gain=200.0, joint_damping=JOINT_DAMPING)
    observation = sim.reset()
    controller.reset(variant_trajectory(variant, 0))
    rows = []
    for _ in range(2000):
        observation = sim.step(controller.step(observation))
        forces = estimator.update(HAND.state(observation.q, observation.dq), observation.tau)
        if forces is not None:
            rows.append(
                (
                    forces.copy(),
                    observation.tip_forces.copy(),
                    estimator.observer.torque.copy(),
                    observation.contact_torque.copy(),
                )
            )
    return [np.array(column) for column in zip(*rows, strict=True)]


def test_the_observer_gives_mujocos_contact_forces_while_the_hand_grasps(grasp_run):
    estimated, true, torque, true_torque = grasp_run
    pressing = np.linalg.norm(true, axis=2).min(axis=1) > 0.3  # every tip on the cube
    assert pressing.sum() > 500, "the grasp did not close in 2 000 steps"
    error = np.linalg.norm(estimated - true, axis=2)[pressing][20:]  # after the impact
    assert np.median(error) < 0.1
    assert np.percentile(error, 95) < 0.3
    # the joint torques of the contacts, whatever touches the hand
    assert np.median(np.abs(torque - true_torque)) < 1e-3


def test_the_observer_returns_a_known_external_torque_exactly():
    """One step of M (dq1 - dq0) / dt + h - tau: the residual is the torque added."""
    state0 = HAND.state(HAND.q_default, np.zeros(HAND.nv))
    tau = np.full(HAND.nv, 0.05)
    external = np.linspace(-0.1, 0.1, HAND.nv)
    dt = 0.001
    ddq = np.linalg.solve(state0.M, tau + external - state0.h)
    state1 = HAND.state(HAND.q_default + dt * dt * ddq, dt * ddq)
    observer = MomentumObserver(HAND, gain=1e6, dt=dt)
    observer.update(state0, tau)
    np.testing.assert_allclose(observer.update(state1, tau), external, atol=1e-12)


def test_tip_forces_from_torque_inverts_the_finger_jacobians():
    state = HAND.state(HAND.q_default, np.zeros(HAND.nv))
    forces = np.array([[0.1, -0.2, 0.3], [0.0, 0.5, -0.1], [-0.4, 0.2, 0.2]])
    torque = sum(state.tip_jacobians[i].T @ forces[i] for i in range(3))
    np.testing.assert_allclose(tip_forces_from_torque(HAND, state, torque), forces, atol=1e-10)


def test_the_sensor_replaces_the_normal_force_only_where_it_reads_one():
    normals = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    forces = np.array([[-1.0, 0.2, 0.0], [0.3, -2.0, 0.0], [0.0, 0.1, -1.0]])
    reading = np.array([NO_CONTACT_READING + 3.0 / SATURATION_FORCE_N, 1.0, NO_CONTACT_READING])
    fused = fuse_normal_force(forces, normals, reading)
    assert fused[0] == pytest.approx([-3.0, 0.2, 0.0])  # 3 N read, tangential kept
    np.testing.assert_array_equal(fused[1:], forces[1:])  # saturated, no contact: kept


@pytest.mark.parametrize("gain", [0.0, -1.0, math.nan])
def test_a_bad_observer_gain_is_refused(gain):
    with pytest.raises(InvalidInput, match="gain"):
        MomentumObserver(HAND, gain=gain)


def _held_cube(estimator, mass, steps, t0=0.0, noise=None):
    """Feed ``steps`` held steps of a cube of ``mass`` [kg] swinging vertically
    (a = 0.5 sin(2 pi t) m/s^2): the tips' forces are Newton's -m (a - g) / 3 each."""
    rng = np.random.default_rng(1)
    for k in range(steps):
        t = t0 + 0.001 * k
        velocity = np.array([0.0, 0.0, -0.5 / (2 * np.pi) * np.cos(2 * np.pi * t)])
        acceleration = np.array([0.0, 0.0, 0.5 * np.sin(2 * np.pi * t)])
        on_tips = np.tile(-mass * (acceleration - GRAVITY) / 3, (3, 1))
        if noise is not None:
            on_tips = on_tips + noise * rng.standard_normal((3, 3))
        estimator.update(t, on_tips, velocity, off_table=True, lifting=False)
    return estimator.mass


@pytest.mark.parametrize("factor", [0.7, 1.0, 2.0])
def test_the_mass_estimate_converges_to_the_held_cubes_mass(factor):
    estimator = MassEstimator(CUBE_MASS)
    mass = _held_cube(estimator, factor * CUBE_MASS, 1000, noise=0.05)
    assert mass == pytest.approx(factor * CUBE_MASS, rel=0.05)


def test_the_mass_estimate_grows_while_a_lift_is_asked_and_the_cube_stays_down():
    settings = MassSettings(growth_rate=1.0, lift_delay=0.3)
    estimator = MassEstimator(CUBE_MASS, settings)
    for k in range(801):  # 0.8 s asked up, the cube on the table
        estimator.update(0.001 * k, None, np.zeros(3), off_table=False, lifting=True)
    # after the 0.3 s delay it grows as exp(1.0 * 0.5 s), up to the bound 2x
    assert estimator.mass == pytest.approx(CUBE_MASS * math.exp(0.5), rel=0.01)
    for k in range(801, 5000):
        estimator.update(0.001 * k, None, np.zeros(3), off_table=False, lifting=True)
    assert estimator.mass == pytest.approx(2 * CUBE_MASS)
    estimator.reset()
    assert estimator.mass == CUBE_MASS


def test_the_pre_lift_growth_follows_the_support_the_tips_deliver():
    """Before lift-off the estimate grows only while the tips push the cube up with at
    least rho m g; a hand that delivers less (at its torque limits) makes it shrink,
    down to where the growth started."""
    settings = MassSettings(growth_rate=1.0, lift_delay=0.3, delivery=0.9)
    estimator = MassEstimator(CUBE_MASS, settings)
    weight_of = 9.81

    def push(support, t0, steps):  # the tips push the cube up with ``support`` [N]
        on_tips = np.tile([0.0, 0.0, -support / 3], (3, 1))
        for k in range(steps):
            estimator.update(t0 + 0.001 * k, on_tips, np.zeros(3), off_table=False, lifting=True)
        return estimator.mass

    # 1.2 N up holds 0.9 m g while m <= 1.2 / (0.9 g) = 0.1359 kg: it grows to there
    limit = 1.2 / (0.9 * weight_of)
    mass = push(1.2, 0.0, 3000)
    assert mass == pytest.approx(limit, rel=0.01) and mass < 2 * CUBE_MASS
    # the support collapses to 0.3 N: the estimate falls back to where growth began
    assert push(0.3, 3.0, 3000) == pytest.approx(CUBE_MASS)
    # without force readings it grows as before, to the bound
    for k in range(3000):
        estimator.update(6.0 + 0.001 * k, None, np.zeros(3), off_table=False, lifting=True)
    assert estimator.mass == pytest.approx(2 * CUBE_MASS)


def test_a_hand_that_cannot_lift_the_estimates_weight_is_starved():
    """Starved: asked up for lift_delay with the cube down and the tips' upward force
    below the estimate's weight, before a first lift-off and after one."""
    estimator = MassEstimator(CUBE_MASS, MassSettings(growth_rate=0.0, lift_delay=0.3))
    weight = CUBE_MASS * 9.81

    def push(support, t0, steps, off_table=False, lifting=True):
        on_tips = np.tile([0.0, 0.0, -support / 3], (3, 1))
        for k in range(steps):
            estimator.update(t0 + 0.001 * k, on_tips, np.zeros(3), off_table, lifting)
        return estimator.starved

    assert not push(0.8 * weight, 0.0, 299)  # within lift_delay
    assert push(0.8 * weight, 0.299, 10)
    assert not push(1.01 * weight, 0.4, 10)  # delivers the weight
    assert not push(0.8 * weight, 0.5, 10, lifting=False)  # not asked up
    assert not push(weight, 0.6, 10, off_table=True)  # lifted off
    assert estimator.lifted
    assert push(0.8 * weight, 0.7, 400)  # down again, asked up: starved after a lift too
    assert estimator.mass == pytest.approx(CUBE_MASS)  # growth_rate 0: the mass is kept
    assert not push(0.8 * weight, 1.2, 1, off_table=True)


def test_the_planning_friction_rises_while_starved_up_to_its_probe_ceiling():
    settings = FrictionSettings(decrease=0.8, ceiling=2.0, probe_time=2.0)
    estimator = FrictionEstimator(TIP_CUBE_FRICTION, settings)
    estimator.update(0.0, True, starved=True)
    estimator.update(2.0, False, starved=True)  # 2 s starved: the gap to 1.0 shrinks by e
    assert estimator.friction == pytest.approx(1.0 - 0.5 / math.e)
    estimator.update(4.0, True, starved=False)  # sticking above the model: kept
    assert estimator.friction == pytest.approx(1.0 - 0.5 / math.e)
    at_slip = estimator.friction
    assert estimator.slipped(usage=0.45) == pytest.approx(0.8 * at_slip)
    assert estimator.probe_ceiling == pytest.approx(0.8 * at_slip)
    estimator.update(100.0, True, starved=True)  # later probes stop below the slip
    assert estimator.friction == pytest.approx(0.8 * at_slip)
    estimator.slipped()  # above the model's value: the ceiling falls with it ...
    assert estimator.probe_ceiling == pytest.approx(0.64 * at_slip)  # 0.522
    estimator.slipped()  # ... but not below the model's value
    assert estimator.probe_ceiling == pytest.approx(TIP_CUBE_FRICTION)
    estimator.slipped()  # below the model's value it stays
    assert estimator.probe_ceiling == pytest.approx(TIP_CUBE_FRICTION)
    assert estimator.friction == pytest.approx(0.8**4 * at_slip)
    estimator.update(300.0, True, starved=True)  # a probe from below reaches the model's
    assert estimator.friction == pytest.approx(TIP_CUBE_FRICTION)
    estimator.reset()
    assert estimator.probe_ceiling == pytest.approx(2.0 * TIP_CUBE_FRICTION)
    capped = FrictionEstimator(TIP_CUBE_FRICTION, FrictionSettings(ceiling=1.0))
    capped.update(0.0, True, starved=True)
    capped.update(50.0, True, starved=True)
    assert capped.friction == TIP_CUBE_FRICTION  # ceiling 1: never above the model


@pytest.mark.parametrize("settings", [{"ceiling": 0.9}, {"probe_time": 0.0}])
def test_bad_friction_probe_settings_are_refused(settings):
    with pytest.raises(InvalidInput, match="ceiling >= 1 and probe_time > 0"):
        FrictionSettings(**settings)


def test_the_planning_friction_falls_at_a_slip_and_recovers_while_sticking():
    estimator = FrictionEstimator(TIP_CUBE_FRICTION, FrictionSettings(0.8, 0.15, 20.0))
    estimator.update(0.0, True)
    assert estimator.slipped() == pytest.approx(0.4)  # 0.8 x 0.5
    assert estimator.slipped(usage=0.35) == pytest.approx(0.35)  # what the forces used
    assert estimator.slipped(usage=0.6) == pytest.approx(0.35)  # never up at a slip
    assert estimator.slipped(usage=0.01) == pytest.approx(0.28)  # at most x 0.8 at once
    for _ in range(10):
        estimator.slipped()
    assert estimator.friction == pytest.approx(0.15)  # the floor
    estimator.update(5.0, False)  # sliding: no recovery
    assert estimator.friction == pytest.approx(0.15)
    estimator.update(25.0, True)  # 20 s sticking: the gap shrinks by e
    assert estimator.friction == pytest.approx(0.5 - 0.35 / math.e)
    estimator.update(1000.0, True)
    assert estimator.friction == pytest.approx(TIP_CUBE_FRICTION)


@pytest.mark.parametrize(
    "reading",
    [
        np.full(3, np.nan),
        np.array([-0.2, 0.5, 0.5]),
        np.ones(3),  # saturated: a valid reading
        np.array([0.5, 0.5]),
    ],
    ids=["nan", "negative", "saturated", "wrong-shape"],
)
def test_a_bad_sensor_reading_gives_a_status_and_a_finite_torque_in_the_limits(reading):
    from handqp.rrc.trajectory import sample_trajectory

    controller = handqp.make_controller(
        HAND, inner="wholehand", grasp="triangle", force_observer_gain=200.0
    )
    assert controller.force_estimator is not None
    controller.reset(sample_trajectory(np.random.default_rng(0)))
    good = _observation(np.full(3, NO_CONTACT_READING), step=0)
    controller.step(good)
    tau = controller.step(_observation(reading, step=1))
    assert np.isfinite(tau).all() and np.all(np.abs(tau) <= HAND.tau_max)
    valid = bool(np.all(np.isfinite(reading))) and reading.shape == (3,)
    valid = valid and bool(np.all((reading >= 0) & (reading <= 1)))
    status = controller.last_result.status
    if valid:
        assert status is not Status.INVALID_OBSERVATION
    else:
        assert status is Status.INVALID_OBSERVATION
        assert "tip_force_sensor" in controller.last_result.detail
    tau = controller.step(_observation(np.full(3, NO_CONTACT_READING), step=2))
    assert np.isfinite(tau).all()  # the next good observation is used again


def _observation(reading, step):
    from handqp.observation import Observation

    return Observation(
        t=0.001 * step,
        step=step,
        q=HAND.q_default.copy(),
        dq=np.zeros(HAND.nv),
        tau=np.zeros(HAND.nv),
        cube_position=np.array([0.0, 0.0, 0.0325]),
        cube_orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        tip_forces=None,
        tip_force_sensor=reading,
    )
