"""The seed inner map and the composed controller, open and closed loop."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import handqp
from handqp.control.command import CartesianCommand
from handqp.control.controller import HandController, make_controller
from handqp.control.pseudo_inverse import PseudoInverseInnerMap, damped_pseudo_inverse_torque
from handqp.errors import InvalidInput
from handqp.observation import Observation
from handqp.rrc.trajectory import Trajectory
from handqp.sim import Simulator, run_episode


def test_pseudo_inverse_matches_explicit_formula(pro: handqp.HandModel) -> None:
    rng = np.random.default_rng(11)
    inner = PseudoInverseInnerMap(pro, damping=1e-6)
    for _ in range(50):
        state = pro.state(rng.uniform(pro.q_min, pro.q_max), rng.uniform(-1, 1, 9))
        forces = rng.normal(scale=0.02, size=(3, 3))
        J = state.jacobian
        expected = state.h + J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(9)) @ forces.ravel()
        result = inner.torque(state, CartesianCommand(forces=forces))
        np.testing.assert_allclose(
            result.tau, np.clip(expected, -0.396, 0.396), rtol=1e-9, atol=1e-12
        )
        assert result.clipped == bool(np.any(np.abs(expected) > 0.396))


def test_pseudo_inverse_is_the_seed_formula_bit_for_bit(pro: handqp.HandModel) -> None:
    # the damped solve calls numpy's gesv gufunc directly: same bits as np.linalg.solve
    rng = np.random.default_rng(12)
    for _ in range(50):
        state = pro.state(rng.uniform(pro.q_min, pro.q_max), rng.uniform(-1, 1, 9))
        forces = rng.normal(scale=0.02, size=(3, 3))
        J = state.jacobian
        want = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(9), forces.reshape(-1))
        assert np.array_equal(damped_pseudo_inverse_torque(J, forces, 1e-6), want)
    singular = np.full((9, 9), 0.1)  # rank 1; a damping of 1e-300 is lost in rounding
    for damping in (0.0, 1e-300):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the singular system raises, and only that
            with pytest.raises(np.linalg.LinAlgError):
                damped_pseudo_inverse_torque(singular, forces, damping)
    with pytest.raises(ValueError):
        damped_pseudo_inverse_torque(J, forces[:2], 1e-6)  # np.linalg.solve's own error


def test_pseudo_inverse_records_clipping(pro: handqp.HandModel) -> None:
    inner = PseudoInverseInnerMap(pro)
    state = pro.state(pro.q_default)
    small = inner.torque(state, CartesianCommand(forces=np.zeros((3, 3))))
    assert not small.clipped and small.status == "ok"
    big = inner.torque(state, CartesianCommand(forces=np.full((3, 3), 5.0)))
    assert big.clipped and np.all(np.abs(big.tau) <= 0.397)
    bad = inner.torque(state, CartesianCommand(forces=np.full((3, 3), np.nan)))
    assert bad.fallback and np.all(np.isfinite(bad.tau))


def test_make_controller_rejects_unknown_names(pro: handqp.HandModel) -> None:
    with pytest.raises(InvalidInput, match="valid: triangle, chuck"):
        make_controller(pro, grasp="parallel")
    with pytest.raises(InvalidInput, match="valid: none, linear, moving"):
        make_controller(pro, interpolation="spline")
    with pytest.raises(InvalidInput, match="valid: pinv, qp"):
        make_controller(pro, inner="mpc")


def test_invalid_observation_gives_zero_torque(pro: handqp.HandModel) -> None:
    controller = make_controller(pro)
    controller.reset(Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.05]])))
    obs = Observation(
        t=0.0,
        step=0,
        q=np.full(9, np.nan),
        dq=np.zeros(9),
        tau=np.zeros(9),
        cube_position=np.array([0, 0, 0.0325]),
        cube_orientation=np.array([0, 0, 0, 1.0]),
        tip_forces=np.zeros((3, 3)),
    )
    tau = controller.step(obs)
    np.testing.assert_array_equal(tau, np.zeros(9))
    assert controller.stats.invalid_observations == 1


@pytest.mark.parametrize("inner", ["pinv", "qp"])
def test_closed_loop_lifts_the_cube(pro: handqp.HandModel, inner: str) -> None:
    """Within 6 simulated seconds the cube is grasped and leaves the table."""
    trajectory = Trajectory(np.array([0]), np.array([[0.0, 0.0, 0.08]]))
    controller = make_controller(pro, inner=inner, grasp="triangle")
    result = run_episode(Simulator(pro), controller, trajectory, steps=6000)
    z = result.log.cube_position[:, 2]
    assert z.max() > 0.05, f"cube never lifted (max z {z.max():.4f} m)"
    assert z[-1] > 0.05
    assert np.all(np.abs(result.log.tau) <= 0.397)


@pytest.mark.parametrize("grasp", ["triangle", "chuck", "chuck-perimeter"])
def test_grasps_plan_with_the_hands_tip_radius(edu: handqp.HandModel, grasp: str) -> None:
    """make_controller's grasps read hand.tip_radius (the TriFingerEdu's 9.5 mm): each
    tip target sits that far from its contact point, against the face normal."""
    controller = make_controller(edu, inner="pinv", grasp=grasp)
    chosen = controller.outer.state_machine.grasp
    assert chosen.tip_radius == edu.tip_radius == 0.0095
    targets = chosen.targets(np.array([0.02, -0.01, 0.0325]), np.array([0.0, 0.0, 0.0, 1.0]))
    offsets = targets.contact_points - targets.tip_targets
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), edu.tip_radius, rtol=1e-12)
    np.testing.assert_allclose(offsets, edu.tip_radius * targets.contact_normals, atol=1e-15)


def test_a_grasp_for_another_fingertip_is_refused(edu: handqp.HandModel) -> None:
    """A HandController whose grasp was built for another fingertip radius raises,
    naming both radii."""
    from handqp.control.grasps import TriangleGrasp
    from handqp.control.outer_loop import OuterLoop

    outer = OuterLoop(grasp=TriangleGrasp(tip_radius=0.01))
    with pytest.raises(InvalidInput, match=r"0\.01 m fingertip.*0\.0095 m"):
        HandController(edu, outer, PseudoInverseInnerMap(edu))


def test_make_controller_forwards_the_outer_settings(pro: handqp.HandModel) -> None:
    """init_tip_positions reaches the state machine (its first targets), approach_gains
    the approach phases' tip PD laws and force_closure the controller; the whole-hand
    controller's slip settings reach its outer loop's slip guard."""
    from handqp.control.force_closure import ForceClosure
    from handqp.control.slip import SlipSettings

    start = np.array([[0.0, 0.1, 0.15], [0.09, -0.05, 0.15], [-0.09, -0.05, 0.15]])
    meter = ForceClosure(friction=0.8, f_min=0.2)
    controller = make_controller(pro, init_tip_positions=start, force_closure=meter)
    np.testing.assert_array_equal(controller.outer.state_machine.init_tip_positions, start)
    assert controller.force_closure is meter
    from handqp.control.phases import Phase
    from handqp.control.tip_pd import TipGains

    align = TipGains(k_p=0.3)
    tuned = make_controller(pro, approach_gains={"align": align})
    assert tuned.outer.tip_controllers[Phase.ALIGN].gains is align
    assert tuned.outer.tip_controllers[Phase.LOWER].gains == (
        controller.outer.tip_controllers[Phase.LOWER].gains
    )
    with pytest.raises(InvalidInput, match="approach_gains.*'carry'"):
        make_controller(pro, approach_gains={"carry": align})
    slip = SlipSettings()
    whole = make_controller(pro, inner="wholehand", slip=slip, init_tip_positions=start)
    assert whole.outer.slip_guard is not None and whole.outer.slip_guard.settings is slip
    np.testing.assert_array_equal(whole.outer.state_machine.init_tip_positions, start)
