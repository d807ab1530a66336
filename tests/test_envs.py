"""Contracts of the registered environments (parametrized over every task)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.physics import advance

TASKS = list(envs.TASKS)


@pytest.fixture(params=TASKS)
def task(request):
    return envs.task(request.param)


def test_check_env_passes_on_every_registered_id(task):
    env = gym.make(task.env_id)
    check_env(env.unwrapped)  # warnings are errors (pyproject); the Box-scale advice is allowed


def test_ids_and_codes_map_both_ways(task):
    assert envs.task_for_env_id(task.env_id) is task
    assert envs.task(task.env_id) is task
    assert gym.spec(task.env_id).max_episode_steps == envs.SUCCESS_STEPS


def test_unknown_task_suggests_the_nearest():
    with pytest.raises(ValueError, match=r"unknown task '1aa'; did you mean '1a'"):
        envs.task("1aa")
    with pytest.raises(ValueError, match="accepted: 1a, 1b, 2a, 2b"):
        envs.task("pole")


def test_spaces(task):
    env = gym.make(task.env_id)
    assert env.action_space == gym.spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float32)
    obs_dim = {"1a": 4, "1b": 2, "2a": 6, "2b": 3}[task.code]
    space = env.observation_space
    assert space.shape == (obs_dim,)
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))


def test_velocity_free_tasks_drop_the_velocity_dimensions():
    env = envs.NPoleCartEnv("2b")
    state = np.array([0.3, -0.7, 0.05, 1.1, -0.02, 2.0])
    obs, _ = env.reset(options={"state": state})
    np.testing.assert_array_equal(obs, np.array([0.3 / 2.4, 0.05 / 0.52, -0.02 / 0.52]))
    assert envs.task("2b").observation_names == ("x", "theta_1", "theta_2")
    full, _ = envs.NPoleCartEnv("2a").reset(options={"state": state})
    np.testing.assert_allclose(
        full, [0.3 / 2.4, -0.7 / 10, 0.05 / np.radians(36), 1.1 / 5, -0.02 / np.radians(36), 2 / 16]
    )


def test_standard_start_and_true_state(task):
    env = gym.make(task.env_id)
    obs, info = env.reset(seed=3)
    expected = np.zeros(task.state_dim)
    expected[2] = 0.07
    np.testing.assert_array_equal(env.unwrapped.state, expected)
    np.testing.assert_array_equal(obs, task.observe(expected))
    assert info == {}


def test_same_seed_same_trajectory(task):
    def run(seed):
        env = gym.make(task.env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(200):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            out.append(obs)
            if terminated or truncated:
                obs, _ = env.reset()
        return np.array(out)

    np.testing.assert_array_equal(run(7), run(7))


def test_step_applies_the_physics_once(task):
    env = envs.NPoleCartEnv(task.code)
    env.reset()
    before = env.state.copy()
    obs, reward, terminated, truncated, _ = env.step(np.array([3.5], dtype=np.float32))
    np.testing.assert_array_equal(env.state, advance(before, np.float32(3.5), task.params))
    np.testing.assert_array_equal(obs, task.observe(env.state))
    assert (reward, terminated, truncated) == (1.0, False, False)


def test_small_forces_are_pushed_out_to_the_minimum():
    t = envs.task("1a")
    fmin = 10.0 / 256.0
    for requested, applied in [(0.0, fmin), (0.01, fmin), (-0.01, -fmin), (-0.0, fmin), (0.5, 0.5)]:
        env = envs.NPoleCartEnv("1a")
        env.reset()
        start = env.state.copy()
        env.step(np.array([requested]))
        from envs.physics import _advance_into, work_arrays  # the unclamped kernel

        ref = start[None, :].copy()
        _advance_into(ref, np.array([applied]), 1, t.params.packed(), *work_arrays(1, 4))
        np.testing.assert_array_equal(env.state, ref[0])


@pytest.mark.parametrize(
    "bad, fragment",
    [
        (np.array([np.nan]), "nan"),
        (np.array([np.inf]), "inf"),
        (np.array([10.5]), "10.5"),
        (np.array([-10.01]), "-10.01"),
        ([1.0, 2.0], "exactly one force"),
        ("push", "'push'"),
    ],
)
def test_bad_actions_raise_naming_the_value_and_range(bad, fragment):
    env = envs.NPoleCartEnv("2a")
    env.reset()
    before = env.state.copy()
    with pytest.raises(ValueError) as err:
        env.step(bad)
    assert fragment in str(err.value)
    if "one force" not in fragment:
        assert "[-10, 10]" in str(err.value)
    np.testing.assert_array_equal(env.state, before)  # nothing was advanced


def test_boundary_forces_are_accepted():
    env = envs.NPoleCartEnv("1a")
    env.reset()
    env.step(np.array([10.0]))
    assert env.state[1] > 0  # the full push moved the cart to the right
    env.step(np.array([-10.0]))
    before = env.state.copy()
    env.step(5.0)  # a plain number is taken as the force too
    as_number = env.state.copy()
    env.state = before
    env.step(np.array([5.0]))
    np.testing.assert_array_equal(env.state, as_number)


@pytest.mark.parametrize(
    "state, fragment",
    [
        ([0.0, 0.0, 0.1], "needs 4"),
        ([0.0, np.nan, 0.1, 0.0], "non-finite"),
        ([2.5, 0.0, 0.0, 0.0], "already failed"),
        ([0.0, 0.0, 0.25, 0.0], "already failed"),
        ("abc", "not an array of numbers"),
    ],
)
def test_bad_start_states_raise(state, fragment):
    env = envs.NPoleCartEnv("1a")
    with pytest.raises(ValueError, match=fragment):
        env.reset(options={"state": state})


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        envs.NPoleCartEnv("1a").step(np.array([1.0]))


@pytest.mark.parametrize(
    "code, start, force",
    [
        ("1a", [2.35, 1.0, 0.0, 0.0], 10.0),  # runs off the right end of the track
        ("1a", [0.0, 0.0, 0.2, 0.0], 0.5),  # pole falls past 12 degrees
        ("2a", [0.0, 0.0, 0.0, 0.0, 0.6, 0.0], 0.5),  # short pole falls past 36 degrees
    ],
)
def test_terminates_exactly_when_a_limit_is_crossed(code, start, force):
    t = envs.task(code)
    env = envs.NPoleCartEnv(code)
    env.reset(options={"state": start})
    for _ in range(500):
        _, reward, terminated, _, _ = env.step(np.array([force]))
        s = env.state
        beyond = abs(s[0]) > 2.4 or np.any(np.abs(s[2::2]) > t.failure_angle)
        assert terminated == beyond
        assert reward == (0.0 if terminated else 1.0)
        if terminated:
            break
    assert terminated


def test_truncation_at_a_configurable_step_limit():
    env = gym.make("polestudy/DoublePole-v0", max_episode_steps=5)
    env.reset()
    flags = [env.step(np.array([0.0]))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_observation_stays_in_the_declared_space_even_when_failing(task):
    env = envs.NPoleCartEnv(task.code)
    env.reset()
    for _ in range(2000):
        obs, _, terminated, _, _ = env.step(np.array([10.0]))
        assert env.observation_space.contains(obs)
        if terminated:
            break


def test_params_override_changes_physics_but_not_the_registered_task():
    p = envs.CartPoleParams.single(cart_friction=0.0)
    env = envs.NPoleCartEnv("1a", params=p)
    assert env.task.params.cart_friction == 0.0
    assert envs.task("1a").params.cart_friction == 0.0005
    with pytest.raises(ValueError, match="pole"):
        envs.NPoleCartEnv("2a", params=p)
