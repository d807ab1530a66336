"""The batched rollout path against the gymnasium env path, and the benchmark's evaluation tests."""

from __future__ import annotations

import zlib

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs import evaluation
from envs.reference import lqr_policy
from envs.rollout import DenseShape, NetworkPolicy, NetworkShape, rollout_networks, trajectory

SHAPES = {
    "linear": {"n_hidden": 0},
    "feedforward": {"n_hidden": 3},
    "recurrent": {"n_hidden": 2, "recurrent": True},
    "recurrent-nodirect-nobias": {"n_hidden": 2, "recurrent": True, "direct": False, "bias": False},
}


def env_path(task, policy, start, max_steps):
    """States visited and steps survived, stepping ``gymnasium.make(id)``."""
    env = gym.make(task.env_id, max_episode_steps=max_steps)
    obs, _ = env.reset(options={"state": start})
    policy.reset()
    states = [env.unwrapped.state.copy()]
    survived = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        states.append(env.unwrapped.state.copy())
        if terminated:
            return np.array(states), survived, True
        survived += 1
        if truncated:
            return np.array(states), survived, False


@pytest.mark.parametrize("code", list(envs.TASKS))
@pytest.mark.parametrize("kind", list(SHAPES))
def test_batched_path_equals_env_path_step_for_step(code, kind):
    task = envs.task(code)
    shape = NetworkShape.for_task(task, **SHAPES[kind])
    rng = np.random.default_rng(zlib.crc32(f"{code}/{kind}".encode()))  # stable across runs
    for trial in range(4):
        w = rng.normal(scale=0.6, size=shape.n_weights)
        start = task.initial_state()
        if trial:
            start[:4] += rng.uniform(-0.05, 0.05, size=4)
        states, survived, failed = env_path(task, NetworkPolicy(shape, w), start, 300)
        tr = trajectory(task, shape, w, start, max_steps=300)
        assert (tr.steps, tr.failed) == (survived, failed)
        np.testing.assert_array_equal(tr.states, states)  # bit for bit: the same compiled code
        r = rollout_networks(task, shape, w, start, max_steps=300)
        assert r.steps[0, 0] == survived


def test_results_do_not_depend_on_the_number_of_lanes():
    task = envs.task("2b")
    shape = NetworkShape.for_task(task, n_hidden=3, recurrent=True)
    rng = np.random.default_rng(0)
    w = rng.normal(scale=0.8, size=(13, shape.n_weights))
    starts = evaluation.generalization_starts(task)[::60]
    ref = rollout_networks(task, shape, w, starts, max_steps=500, lanes=1)
    for lanes in (2, 3, 8, 64):
        r = rollout_networks(task, shape, w, starts, max_steps=500, lanes=lanes)
        np.testing.assert_array_equal(r.steps, ref.steps)
        np.testing.assert_array_equal(r.tail_sum, ref.tail_sum)


def numpy_forward(shape, w, obs_seq, force_max=10.0):
    """The network written out independently with numpy, for a sequence of observations."""
    i_n, h_n = shape.n_inputs, shape.n_hidden
    k = 0

    def take(n):
        nonlocal k
        out = w[k : k + n]
        k += n
        return out

    w_ih = take(h_n * i_n).reshape(h_n, i_n)
    w_hh = take(h_n * h_n).reshape(h_n, h_n) if shape.recurrent else np.zeros((h_n, h_n))
    b_h = take(h_n) if shape.bias else np.zeros(h_n)
    w_ho = take(h_n)
    w_io = take(i_n) if shape.direct else np.zeros(i_n)
    b_o = take(1)[0] if shape.bias else 0.0
    assert k == shape.n_weights
    h = np.zeros(h_n)
    forces = []
    for o in obs_seq:
        h = np.tanh(w_ih @ o + w_hh @ h + b_h)
        forces.append(force_max * np.tanh(w_ho @ h + w_io @ o + b_o))
    return np.array(forces)


@pytest.mark.parametrize("kind", list(SHAPES))
def test_network_forward_matches_an_independent_formula(kind):
    shape = NetworkShape(n_inputs=3, **SHAPES[kind])
    rng = np.random.default_rng(1)
    w = rng.normal(size=shape.n_weights)
    obs_seq = rng.uniform(-1, 1, size=(20, 3))
    pol = NetworkPolicy(shape, w)
    pol.reset()
    ours = np.array([pol(o)[0] for o in obs_seq])
    np.testing.assert_allclose(ours, numpy_forward(shape, w, obs_seq), rtol=1e-12, atol=1e-12)


def dense_numpy_forward(shape, w, obs_seq, force_max=10.0):
    """The dense network (module docstring) written out with numpy: W, b, gate g."""
    i_n, n = shape.n_inputs, shape.n_nodes
    big = w[: n * (i_n + n)].reshape(n, i_n + n)
    b, g = w[n * (i_n + n) : n * (i_n + n) + n], w[n * (i_n + n) + n :]

    def sig(z):
        return 1.0 / (1.0 + np.exp(-np.clip(4.9 * z, -60, 60)))

    v = np.zeros(n)
    forces = []
    for o in obs_seq:
        if shape.recurrent:  # every node from the previous values
            v = g * sig(b + big @ np.concatenate([o, v]))
        else:  # hidden 1..n-1 in order, then the output
            for j in [*range(1, n), 0]:
                v[j] = g[j] * sig(b[j] + big[j] @ np.concatenate([o, v]))
        forces.append(force_max * (2 * v[0] - 1))
    return np.array(forces)


def _dense_weights(shape, rng, batch=None):
    """Random dense networks; feed-forward ones get a lower-triangular hidden block (a
    topological order), as a NEAT translation gives them."""
    size = (batch, shape.n_weights) if batch else shape.n_weights
    w = rng.normal(scale=0.7, size=size)
    if not shape.recurrent:
        n, i_n = shape.n_nodes, shape.n_inputs
        mat = w[..., : n * (i_n + n)].reshape(*w.shape[:-1], n, i_n + n)
        for j in range(n):  # hidden j reads hidden 1..j-1; the output reads every hidden node
            for k in range(n):
                if j != 0 and (k == 0 or k >= j):
                    mat[..., j, i_n + k] = 0.0
                if j == 0 and k == 0:
                    mat[..., j, i_n + k] = 0.0
        w[..., : n * (i_n + n)] = mat.reshape(*w.shape[:-1], -1)
    w[..., -shape.n_nodes :] = 1.0
    return w


@pytest.mark.parametrize("recurrent", [False, True], ids=["dense-ff", "dense-recurrent"])
def test_dense_forward_matches_an_independent_formula(recurrent):
    shape = DenseShape(n_inputs=3, n_nodes=5, recurrent=recurrent)
    rng = np.random.default_rng(2)
    w = _dense_weights(shape, rng)
    w[-2] = 0.0  # one node switched off
    obs_seq = rng.uniform(-1, 1, size=(30, 3))
    pol = NetworkPolicy(shape, w)
    pol.reset()
    ours = np.array([pol(o)[0] for o in obs_seq])
    np.testing.assert_allclose(ours, dense_numpy_forward(shape, w, obs_seq), atol=1e-12)


@pytest.mark.parametrize("code", list(envs.TASKS))
@pytest.mark.parametrize("recurrent", [False, True], ids=["dense-ff", "dense-recurrent"])
def test_dense_batched_path_equals_env_path_step_for_step(code, recurrent):
    task = envs.task(code)
    shape = DenseShape.for_task(task, n_nodes=4, recurrent=recurrent)
    rng = np.random.default_rng(zlib.crc32(f"{code}/dense/{recurrent}".encode()))
    for _ in range(3):
        w = _dense_weights(shape, rng)
        start = task.initial_state()
        states, survived, failed = env_path(task, NetworkPolicy(shape, w), start, 300)
        tr = trajectory(task, shape, w, start, max_steps=300)
        assert (tr.steps, tr.failed) == (survived, failed)
        np.testing.assert_array_equal(tr.states, states)
        assert rollout_networks(task, shape, w, start, max_steps=300).steps[0, 0] == survived


def test_dense_results_do_not_depend_on_the_number_of_lanes():
    task = envs.task("2b")
    shape = DenseShape.for_task(task, n_nodes=4, recurrent=True)
    w = _dense_weights(shape, np.random.default_rng(0), batch=11)
    starts = evaluation.generalization_starts(task)[::60]
    ref = rollout_networks(task, shape, w, starts, max_steps=500, lanes=1)
    for lanes in (2, 3, 8):
        r = rollout_networks(task, shape, w, starts, max_steps=500, lanes=lanes)
        np.testing.assert_array_equal(r.steps, ref.steps)
        np.testing.assert_array_equal(r.tail_sum, ref.tail_sum)


def lqr_weights(task):
    return lqr_policy(task).weights


def test_a_known_controller_passes_the_success_test_on_both_paths():
    task = envs.task("2a")
    shape = NetworkShape.for_task(task, n_hidden=0)
    net = NetworkPolicy(shape, lqr_weights(task))
    assert evaluation.success_test(task, net)

    class Slow:  # the same network through the gymnasium env, one Python call per step
        def reset(self):
            net.reset()

        def __call__(self, obs):
            return net(obs)

    assert evaluation.balance_steps(task, Slow(), max_steps=20_000) == 20_000
    zero = NetworkPolicy(shape, np.zeros(shape.n_weights))
    assert not evaluation.success_test(task, zero)
    assert evaluation.balance_steps(task, zero) < 200


def test_generalization_starts():
    starts = evaluation.generalization_starts(envs.task("2b"))
    assert starts.shape == (625, 6)
    assert len(np.unique(starts, axis=0)) == 625
    np.testing.assert_allclose(starts[:, 0].min(), 0.05 * 4.32 - 2.16)
    np.testing.assert_allclose(starts[:, 3].max(), 0.95 * 0.30019504 - 0.15009752)
    assert np.all(starts[:, 4:] == 0)


def test_generalization_and_damping_agree_between_paths():
    task = envs.task("2b")
    shape = NetworkShape.for_task(task, n_hidden=2, recurrent=True)
    rng = np.random.default_rng(3)
    net = NetworkPolicy(shape, rng.normal(scale=0.5, size=shape.n_weights))

    class Slow:
        reset = net.reset

        def __call__(self, obs):
            return net(obs)

    fast = evaluation.generalization_test(task, net, steps=200)
    slow = evaluation.generalization_test(task, Slow(), steps=200)
    assert fast == slow and fast.total == 625 and fast.required == 200
    assert evaluation.damping_fitness(task, net) == pytest.approx(
        evaluation.damping_fitness(task, Slow()), rel=1e-12
    )


def test_damping_fitness_formula():
    task = envs.task("2b")
    shape = NetworkShape.for_task(task, n_hidden=0)
    zero = NetworkPolicy(shape, np.zeros(shape.n_weights))  # falls well before 100 steps
    t = evaluation.balance_steps(task, zero, max_steps=1000)
    assert t < 100
    assert evaluation.damping_fitness(task, zero) == pytest.approx(0.1 * t / 1000)
    # A controller that survives the whole trial: f = 0.1 + 0.9 * 0.75 / tail sum
    full = envs.task("2a")
    lqr = NetworkPolicy(NetworkShape.for_task(full, n_hidden=0), lqr_weights(full))
    tr = trajectory(full, lqr.shape, lqr.weights, max_steps=1000)
    tail = np.abs(tr.states[-100:, :4]).sum()
    assert evaluation.damping_fitness(full, lqr) == pytest.approx(0.1 + 0.9 * 0.75 / tail)


def test_bad_weights_raise():
    task = envs.task("1b")
    shape = NetworkShape.for_task(task, n_hidden=1)
    with pytest.raises(ValueError, match="do not fit"):
        rollout_networks(task, shape, np.zeros(shape.n_weights - 1))
    with pytest.raises(ValueError, match="non-finite force"):
        rollout_networks(task, shape, np.full(shape.n_weights, np.nan))


def test_bad_start_states_and_shapes_raise():
    task = envs.task("1a")
    shape = NetworkShape.for_task(task)
    w = np.zeros(shape.n_weights)
    with pytest.raises(ValueError, match="already beyond"):
        rollout_networks(task, shape, w, starts=[3.0, 0, 0, 0])
    with pytest.raises(ValueError, match="do not fit task 1a"):
        rollout_networks(task, shape, w, starts=np.zeros((2, 6)))
    with pytest.raises(ValueError, match="observes 2"):
        rollout_networks(envs.task("1b"), shape, w)
    with pytest.raises(ValueError, match="positive integer"):
        rollout_networks(task, shape, w, max_steps=0)
    with pytest.raises(ValueError, match="needs direct=True"):
        NetworkShape(n_inputs=2, n_hidden=0, direct=False)
