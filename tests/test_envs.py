"""The Gymnasium environment handqp/MoveCubeOnTrajectory-v0 (handqp.envs)."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import handqp.envs  # noqa: E402  (registers the environment)
from handqp.bench.episode_job import EpisodeJob, run_job  # noqa: E402
from handqp.envs import ENV_ID, MoveCubeOnTrajectoryEnv  # noqa: E402
from handqp.errors import InvalidInput  # noqa: E402

STEPS = 3000
"""Control steps of the short episodes of the equality tests (the cube is grasped and
carried from about step 1 500 on)."""


def make(**kwargs: object) -> MoveCubeOnTrajectoryEnv:
    env = gymnasium.make(ENV_ID, **kwargs)
    return env.unwrapped  # type: ignore[no-any-return]


@pytest.mark.parametrize("action_type", handqp.envs.ACTION_TYPES)
def test_check_env_passes_for_every_action_space(action_type: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = make(action_type=action_type, step_size=20, max_steps=400, trajectory_observation=True)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert np.isfinite(reward) and reward < 0 and not terminated and not truncated
    assert info["control_step"] == 20


def test_make_by_module_path_registers_and_builds() -> None:
    env = gymnasium.make(f"handqp.envs:{ENV_ID}", action_type="residual", max_steps=10)
    assert isinstance(env.unwrapped, MoveCubeOnTrajectoryEnv)
    assert env.unwrapped.action_type == "residual"


@pytest.mark.parametrize("world", ["nominal", "mu-0.5+perturb"])
def test_zero_residual_is_the_wholehand_benchmark_episode(world: str) -> None:
    variant, perturb = world.removesuffix("+perturb"), world.endswith("+perturb")
    job = EpisodeJob(
        "wholehand-triangle", variant, seed=4, steps=STEPS, save_log=True, perturb=perturb
    )
    bench = run_job(job)
    env = make(action_type="residual", step_size=1, world=world, max_steps=STEPS)
    env.reset(seed=4)
    total, truncated, steps = 0.0, False, 0
    while not truncated:
        _, reward, _, truncated, _ = env.step(np.zeros(4))
        total += reward
        steps += 1
    assert steps == STEPS
    # the cube was held for hundreds of steps: the zero offsets were applied, not skipped
    assert env.actions.residual.held_steps > 300  # type: ignore[attr-defined]
    expected = bench["cumulative_reward"]
    assert total == pytest.approx(expected, rel=1e-9)
    assert env.stepper is not None
    # the same controller in the same world: the same torques, bit for bit
    np.testing.assert_array_equal(env.stepper.log.tau, bench["log"].tau)


def test_a_randomised_world_draws_each_episodes_cube_as_the_benchmark_does() -> None:
    from handqp.bench.configs import VARIANTS

    env = make(world="dr", max_steps=10)
    cubes = []
    for seed in (3, 4):
        env.reset(seed=seed)
        sim = env.stepper.sim  # type: ignore[union-attr]
        cubes.append((sim.cube_mass, sim.tip_cube_friction))
        job = run_job(EpisodeJob("pinv-triangle", "dr", seed=seed, steps=1))
        assert sim.cube_mass == job["cube_mass_kg"] == VARIANTS["dr"].cube(seed)[0]
        assert sim.cube_friction == job["cube_friction"] == VARIANTS["dr"].cube(seed)[1]
    assert cubes[0] != cubes[1]


def test_torque_replay_of_a_benchmark_log_gives_its_reward() -> None:
    job = EpisodeJob("wholehand-triangle", "nominal", seed=2, steps=STEPS, save_log=True)
    bench = run_job(job)
    log = bench["log"]
    env = make(action_type="torque", step_size=1, max_steps=STEPS)
    env.reset(seed=2)
    total = 0.0
    for k in range(STEPS):
        _, reward, _, truncated, _ = env.step(log.tau[k])
        total += reward
    assert truncated
    assert total == pytest.approx(bench["cumulative_reward"], rel=1e-9)
    assert env.stepper is not None
    np.testing.assert_array_equal(env.stepper.log.cube_position, log.cube_position)


def test_a_nonzero_residual_changes_the_episode() -> None:
    rewards = []
    for action in (np.zeros(4), np.array([0.0, 0.0, 1.0, 0.0])):
        env = make(action_type="residual", step_size=500, max_steps=STEPS)
        env.reset(seed=4)
        rewards.append(sum(env.step(action)[1] for _ in range(STEPS // 500)))
    assert rewards[0] != rewards[1]


@pytest.mark.parametrize("action_type", handqp.envs.ACTION_TYPES)
def test_same_seed_same_observations_and_rewards(action_type: str) -> None:
    def episode(env: MoveCubeOnTrajectoryEnv) -> list:
        obs, _ = env.reset(seed=11)
        env.action_space.seed(5)
        out = [obs]
        for _ in range(6):
            obs, reward, *_ = env.step(env.action_space.sample())
            out += [obs, reward]
        return out

    env = make(action_type=action_type, step_size=100, max_steps=600)
    first, second = episode(env), episode(env)  # one env, twice
    third = episode(make(action_type=action_type, step_size=100, max_steps=600))

    def flat(items: list) -> np.ndarray:
        values: list[float] = []
        for item in items:
            if isinstance(item, dict):
                values += flat(list(item.values())).tolist()
            else:
                values += np.ravel(item).tolist()
        return np.asarray(values)

    np.testing.assert_array_equal(flat(first), flat(second))
    np.testing.assert_array_equal(flat(first), flat(third))


def test_unseeded_resets_repeat_after_the_same_seed() -> None:
    env = make(max_steps=10)
    env.reset(seed=7)
    seeds = [env.reset()[1]["seed"] for _ in range(3)]
    env.reset(seed=7)
    assert [env.reset()[1]["seed"] for _ in range(3)] == seeds
    assert len(set(seeds)) == 3


@pytest.mark.parametrize(
    ("action_type", "bad"),
    [
        ("torque", np.full(9, np.nan)),
        ("torque", np.zeros(8)),
        ("torque", "zero"),
        ("tip-position", np.array([0.0] * 8 + [np.inf])),
        ("residual", np.zeros((2, 2))),
        ("residual", [np.nan, 0.0, 0.0, 0.0]),
    ],
)
def test_a_bad_action_is_a_clear_error_and_the_episode_goes_on(
    action_type: str, bad: object
) -> None:
    env = make(action_type=action_type, step_size=10, max_steps=100)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.raises(InvalidInput, match=action_type):
        env.step(bad)
    assert env.stepper is not None and env.stepper.k == 10
    obs, *_ = env.step(np.zeros(env.action_space.shape))
    assert env.stepper.k == 20 and env.observation_space.contains(obs)


def test_out_of_range_actions_are_clipped() -> None:
    env = make(action_type="torque", step_size=5, max_steps=50)
    env.reset(seed=0)
    env.step(np.full(9, 10.0))
    assert env.stepper is not None
    np.testing.assert_array_equal(env.stepper.log.tau[:5], np.full((5, 9), env.hand.tau_max))
    residual = make(action_type="residual", max_steps=10)
    residual.reset(seed=0)
    residual.step(np.array([5.0, -5.0, 0.5, 3.0]))
    offsets = residual.actions.residual  # type: ignore[attr-defined]
    np.testing.assert_array_equal(offsets.acceleration_offset, [2.0, -2.0, 1.0])
    assert offsets.squeeze_offset == 1.0
    tips = make(action_type="tip-position", max_steps=10)
    tips.reset(seed=0)
    tips.step(np.array([1.0, -1.0, 0.1, 0.0, 0.0, -0.5, 0.05, 0.05, 2.0]))
    np.testing.assert_array_equal(
        tips.actions.controller.targets,  # type: ignore[attr-defined]
        [[0.3, -0.3, 0.1], [0.0, 0.0, 0.0], [0.05, 0.05, 0.3]],
    )


def test_bad_arguments_and_misuse_are_clear_errors() -> None:
    with pytest.raises(InvalidInput, match="action_type"):
        make(action_type="position")
    with pytest.raises(InvalidInput, match="world"):
        make(world="moon")
    with pytest.raises(InvalidInput, match="step_size"):
        make(step_size=0)
    with pytest.raises(InvalidInput, match="max_steps"):
        make(max_steps=120_001)
    env = make(max_steps=3, step_size=2)
    with pytest.raises(InvalidInput, match="reset"):
        env.step(np.zeros(9))
    env.reset(seed=0)
    assert env.step(np.zeros(9))[3] is False
    _, _, _, truncated, info = env.step(np.zeros(9))  # the last action runs 1 step
    assert truncated and info["control_step"] == 3
    with pytest.raises(InvalidInput, match="ended"):
        env.step(np.zeros(9))


def test_vector_envs_step_in_sync_and_async() -> None:
    def factory() -> object:
        return gymnasium.make(ENV_ID, action_type="residual", step_size=100, max_steps=300)

    results = []
    for vector in (gymnasium.vector.SyncVectorEnv, gymnasium.vector.AsyncVectorEnv):
        envs = vector([factory, factory])
        try:
            obs, _ = envs.reset(seed=[1, 2])
            assert obs["achieved_goal"].shape == (2, 3)
            rewards = []
            for _ in range(3):
                obs, reward, terminated, truncated, _ = envs.step(np.zeros((2, 4)))
                rewards.append(reward)
            assert truncated.all() and not terminated.any()
            results.append(np.array(rewards))
        finally:
            envs.close()
    np.testing.assert_array_equal(results[0], results[1])
    assert not np.array_equal(results[0][:, 0], results[0][:, 1])


def test_rgb_array_rendering_gives_frames() -> None:
    from handqp.sim.render import RenderError, select_gl_backend

    try:
        select_gl_backend()
    except RenderError as err:
        pytest.skip(str(err))
    env = make(render_mode="rgb_array", render_size=(64, 48), step_size=50, max_steps=100)
    env.reset(seed=0)
    first = env.render()
    env.step(np.full(9, 0.3))
    second = env.render()
    assert first is not None and second is not None
    assert first.shape == (48, 64, 3) and first.dtype == np.uint8
    assert first.std() > 0 and not np.array_equal(first, second)
    assert make().render() is None


def test_the_observation_has_the_official_environments_keys_and_shapes() -> None:
    """Every key of the official CubeTrajectoryEnv's observation (trifinger_simulation
    2.0.0) is in handqp's, with the same shape; handqp adds the tip sensor and the
    cube orientation."""
    pytest.importorskip("trifinger_simulation")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from trifinger_simulation.gym_wrapper.envs import cube_trajectory_env as cte

        official = cte.CubeTrajectoryEnv(cte.RandomInitializer(), cte.ActionType.TORQUE)
    try:
        theirs = official.observation_space
    finally:
        official.close()
    ours = make().observation_space

    def shapes(space: object, prefix: str = "") -> dict[str, tuple[int, ...]]:
        if hasattr(space, "spaces") and isinstance(space.spaces, dict):
            out: dict[str, tuple[int, ...]] = {}
            for key, sub in space.spaces.items():
                out.update(shapes(sub, f"{prefix}{key}/"))
            return out
        return {prefix.rstrip("/"): tuple(space.shape)}  # type: ignore[attr-defined]

    official_shapes, handqp_shapes = shapes(theirs), shapes(ours)
    assert official_shapes, "the official environment has no observation keys"
    assert {k: handqp_shapes.get(k) for k in official_shapes} == official_shapes
    assert set(handqp_shapes) - set(official_shapes) == {
        "observation/tip_force",
        "object_orientation",
    }


def test_an_episode_is_truncated_at_120_000_control_steps() -> None:
    """The default episode is an RRC episode: truncated (never terminated) by the action
    that runs control step 120 000, and not before."""
    env = make(step_size=1000)
    assert env.max_steps == 120_000
    env.reset(seed=0)
    flags = [env.step(np.zeros(9))[2:4] for _ in range(120)]
    assert flags[-1] == (False, True)
    assert all(flag == (False, False) for flag in flags[:-1])
    assert env.stepper is not None and env.stepper.k == 120_000


def test_an_actions_reward_is_the_sum_of_its_control_steps_rewards() -> None:
    """The reward of an action lasting 25 control steps is the sum of those steps' RRC
    rewards (the episode log's), for each action."""
    env = make(action_type="residual", step_size=25, max_steps=2000)
    env.reset(seed=5)
    rewards = [env.step(np.zeros(4))[1] for _ in range(80)]
    assert env.stepper is not None
    per_step = env.stepper.log.reward.reshape(80, 25)
    np.testing.assert_allclose(rewards, per_step.sum(axis=1), rtol=1e-12)
    assert len(set(rewards)) > 1
