"""SARSA-CMAC (agents/sarsa_cmac.py): the published tilings, the Sarsa(λ) update against a numpy
oracle, greedy tests that touch nothing, determinism, both doors, config validation, the registry
entry and (expensive) that it learns task 1a."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import envs
from agents import sarsa_cmac
from agents.sarsa_cmac import PER_TASK, CMACConfig
from study import registry, runner
from study.config import field_docs
from study.protocol import Agent
from study.spec import Budgets


def agent_for(code="1a", seed=0, **changes):
    cfg = dataclasses.replace(PER_TASK[code], **changes)
    return sarsa_cmac.make(envs.task(code), cfg, np.random.default_rng(seed))


def names_of(agent):
    """The tilings as (variable names, n_tilings), in the agent's input names."""
    names = agent.inputs_map.names
    return [(tuple(names[v] for v in vs), n) for vs, n in agent.coder.layout]


# ------------------------------------------------------------------------------ the tilings


def test_1a_tilings_are_appendix_b():
    agent = agent_for("1a")
    assert agent.n_tilings == 45
    assert names_of(agent) == [
        (("x", "x_dot", "theta_1"), 10),
        (("x", "theta_1"), 5),
        (("x", "theta_dot_1"), 5),
        (("x_dot", "theta_dot_1"), 5),
        (("x",), 5),
        (("x_dot",), 5),
        (("theta_1",), 5),
        (("theta_dot_1",), 5),
    ]
    assert agent.coder.intervals == 10
    assert agent.weights.shape == (10 * 11**3 + 15 * 11**2 + 20 * 11, 26)


@pytest.mark.parametrize("encoding", ["raw", "difference"])
def test_1b_tilings_are_appendix_b_on_the_window_frame(encoding):
    agent = agent_for("1b", window_encoding=encoding)
    assert agent.n_tilings == 50
    x1, th1 = ("x[t-1]", "theta_1[t-1]") if encoding == "raw" else ("dx[t-1]", "dtheta_1[t-1]")
    assert names_of(agent) == [
        (("x", x1, "theta_1"), 10),
        (("x", "theta_1", th1), 10),
        (("x", "theta_1"), 5),
        ((x1, th1), 5),
        (("x",), 5),
        ((x1,), 5),
        (("theta_1",), 5),
        ((th1,), 5),
    ]
    assert all("a[t-1]" not in vs for vs, _ in names_of(agent))


@pytest.mark.parametrize(("code", "n"), [("2a", 80), ("2b", 90)])
def test_two_pole_tilings_repeat_each_pole_group_per_pole(code, n):
    agent = agent_for(code)
    assert agent.n_tilings == n
    groups = names_of(agent)
    one_pole = names_of(agent_for(code.replace("2", "1")))
    for vs, k in one_pole:
        if any("theta" in v for v in vs):
            for pole in ("1", "2"):
                assert (tuple(v.replace("_1", "_" + pole) for v in vs), k) in groups
        else:
            assert (vs, k) in groups


def test_1b_without_a_window_is_refused():
    with pytest.raises(ValueError, match="delay_window"):
        agent_for("1b", delay_window=0)


def test_tile_ranges_are_the_failure_limits_and_the_velocity_span():
    agent = agent_for("1a")
    # env units: x 2.4 m, θ 12° (the failure limits), ẋ 10 m/s, θ̇ 5 rad/s
    np.testing.assert_allclose(agent.coder.hi, [1.0, 1.0, 1.0, 1.0])
    agent = agent_for("1b", scaling="env", window_encoding="raw", velocity_span=2.0)
    lim = np.array([1.0, np.radians(12) / 0.52])  # x/2.4 and θ/0.52 at the failure limits
    np.testing.assert_allclose(agent.coder.hi[[0, 1, 2, 3]], np.concatenate([lim, lim]))
    agent = agent_for("1b", scaling="anderson", velocity_span=2.0, position_span=0.5)
    np.testing.assert_allclose(agent.coder.hi[:4], [0.5, 0.5, 2.0, 2.0])
    np.testing.assert_allclose(agent.coder.lo[:4], [-0.5, -0.5, -2.0, -2.0])


# ------------------------------------------------------------------------------ the update


def np_q(w, tiles):
    return w[tiles].sum(axis=0)


@pytest.mark.parametrize("traces", ["replacing", "accumulating"])
def test_sarsa_lambda_steps_equal_the_hand_computed_update(traces):
    """Known weights, ε = 0: every step against Sutton & Barto (1998) Fig. 8.8 in numpy."""
    gamma, lam, alpha = 0.9, 0.5, 0.4
    agent = agent_for("1a", epsilon=0.0, trace_cutoff=0.0, traces=traces)
    n = agent.n_tilings
    rng = np.random.default_rng(1)
    agent.weights[:] = rng.uniform(-0.1, 0.1, agent.weights.shape)
    agent.weights[:, 3] += 1.0  # one clearly best action: the same tiles and action recur
    w = agent.weights.copy()
    e = np.zeros_like(w)
    # states close together, so that tiles recur and the traces of the two kinds differ
    obs = [np.array([0.1, 0.02, 0.05, 0.0]) + 0.003 * i for i in range(6)]
    agent.begin_episode(obs[0], learn=True)
    f = agent.coder.tiles(agent.inputs)
    k = int(np.argmax(np_q(w, f)))
    assert agent.action_index == k
    for o in obs[1:]:
        e *= gamma * lam
        if traces == "replacing":
            e[f, k] = 1.0
        else:
            e[f, k] += 1.0
        f2 = agent.coder.tiles(o * agent.inputs_map.rescale)
        q2 = np_q(w, f2)
        k2 = int(np.argmax(q2))
        delta = 0.0 + gamma * q2[k2] - w[f, k].sum()
        w += alpha / n * delta * e
        agent.step(1.0, o)
        assert agent.action_index == k2
        np.testing.assert_allclose(agent.weights, w, rtol=0, atol=1e-15)
        np.testing.assert_allclose(agent.traces, e, rtol=0, atol=1e-15)
        f, k = f2, k2
    assert e.max() > 1.0 if traces == "accumulating" else e.max() == 1.0


@pytest.mark.parametrize("code", ["1a", "1b"])
def test_tiled_action_sarsa_steps_equal_the_hand_computed_update(code):
    """``action_coding="tiled"``: the action is one more tiled variable, so Q(s, a) =
    Σ_t w[F_t(s), c_t(a)] with c_t(a) the force's cell in tiling t; every step of Sarsa(λ)
    against that formula in numpy, from known weights."""
    gamma, lam, alpha = PER_TASK[code].gamma, PER_TASK[code].lam, PER_TASK[code].alpha
    agent = agent_for(code, epsilon=0.0, trace_cutoff=0.0, action_coding="tiled")
    n, cols = agent.n_tilings, agent.coder.intervals + 1
    assert agent.weights.shape == (agent.coder.n_tiles, cols)
    amap = agent.state.amap
    u = agent.forces / 10.0  # the action's tiling over [-1, 1]
    np.testing.assert_array_equal(amap[0], np.minimum(((u + 1.0) * 5.0).astype(int), 10))
    rng = np.random.default_rng(2)
    agent.weights[:] = rng.uniform(-0.1, 0.1, agent.weights.shape)
    w = agent.weights.copy()
    e = np.zeros_like(w)
    rows = np.arange(n)

    def q_of(w, f):
        return w[f[:, None], amap].sum(axis=0)

    obs = [np.array([0.1, 0.02, 0.05, 0.0]) + 0.003 * i for i in range(6)]
    obs = [o[[0, 2]] for o in obs] if code == "1b" else obs
    agent.begin_episode(obs[0], learn=True)
    f = agent.coder.tiles(agent.inputs)
    k = int(np.argmax(q_of(w, f)))
    assert agent.action_index == k
    for o in obs[1:]:
        e *= gamma * lam
        e[f, amap[rows, k]] = 1.0
        agent.step(1.0, o)
        f2 = agent.coder.tiles(agent.inputs)
        q2 = q_of(w, f2)
        k2 = int(np.argmax(q2))
        delta = gamma * q2[k2] - w[f, amap[rows, k]].sum()
        w += alpha / n * delta * e
        assert agent.action_index == k2
        np.testing.assert_allclose(agent.weights, w, rtol=0, atol=1e-15)
        np.testing.assert_allclose(agent.traces, e, rtol=0, atol=1e-15)
        f, k = f2, k2


def test_tiled_action_generalises_to_neighbouring_forces_only():
    """One failure update under each coding: per action only the taken force's Q moves; tiled,
    every force sharing its cells moves in proportion to the tilings shared, distant ones not."""
    moved = {}
    for coding in ("per_action", "tiled"):
        agent = agent_for("1a", epsilon=0.0, action_coding=coding)
        s0 = np.array([0.0, 0.1, 0.2, 0.0])
        agent.begin_episode(s0, learn=True)
        k = agent.action_index
        agent.end_episode(0.0, np.zeros(4), terminated=True)
        agent.begin_episode(s0, learn=False)
        moved[coding] = (k, agent.q.copy())
    k, q = moved["per_action"]
    assert q[k] == pytest.approx(-0.4) and np.count_nonzero(q) == 1
    k, q = moved["tiled"]
    f = agent.forces
    assert q[k] == pytest.approx(-0.4)
    near = np.abs(f - f[k]) < 0.5
    far = np.abs(f - f[k]) >= 4.0
    assert (q[near] < -0.3).all() and (q[far] == 0.0).all()


def test_one_step_from_zero_weights_by_hand():
    """Weights 0, a single transition then failure: δ = −1 moves each of the 45 active weights of
    the taken action by α/45 · δ, and Q(s, a) by α δ."""
    agent = agent_for("1a", epsilon=0.0)
    s0 = np.array([0.0, 0.1, 0.2, 0.0])
    agent.begin_episode(s0, learn=True)
    f, k = agent.active.copy(), agent.action_index
    agent.end_episode(0.0, np.zeros(4), terminated=True)
    expected = np.zeros_like(agent.weights)
    expected[f, k] = 0.4 / 45 * (-1.0 - 0.0)
    np.testing.assert_array_equal(agent.weights, expected)
    assert np_q(agent.weights, f)[k] == pytest.approx(-0.4)
    np.testing.assert_array_equal(agent.traces[f, k], 1.0)


def test_failure_target_ignores_the_next_state_and_the_env_reward():
    a, b = agent_for("1a"), agent_for("1a")
    s0 = np.array([0.0, 0.1, 0.2, 0.0])
    for agent, end, reward in ((a, np.zeros(4), 0.0), (b, np.full(4, 1.5), 7.0)):
        agent.weights[:] = 0.01
        agent.begin_episode(s0, learn=True)
        agent.end_episode(reward, end, terminated=True)
    np.testing.assert_array_equal(a.weights, b.weights)
    # δ = failure_reward − Q(s, a) = −1 − 45·0.01
    f, k = a.active, a.action_index
    assert np_q(a.weights, f)[k] == pytest.approx(0.45 + 0.4 * (-1.0 - 0.45))


def test_trial_cap_bootstraps_from_the_next_state():
    agent = agent_for("1a", epsilon=0.0)
    agent.weights[:] = -0.01
    s0, s1 = np.array([0.0, 0.1, 0.2, 0.0]), np.array([0.0, 0.1, 0.21, 0.0])
    agent.begin_episode(s0, learn=True)
    f, k = agent.active.copy(), agent.action_index
    agent.end_episode(1.0, s1, terminated=False)
    # every Q is −0.45: δ = 0 + 0.9·(−0.45) − (−0.45) = 0.045
    assert np_q(agent.weights, f)[k] == pytest.approx(-0.45 + 0.4 * 0.045)


def test_traces_are_sparse_and_cut_below_the_cutoff_and_cleared_at_episode_start():
    agent = agent_for("1a", epsilon=0.5)  # γλ = 0.45, cutoff 0.01: 0.45^6 < 0.01 < 0.45^5
    rng = np.random.default_rng(2)
    obs = rng.uniform(-0.5, 0.5, 4)
    agent.begin_episode(obs, learn=True)
    for _ in range(30):
        obs = obs + rng.normal(0, 0.05, 4)
        agent.step(0.0, obs)
        live = agent.state.ist[3]
        nonzero = np.flatnonzero(agent.state.e)
        assert live == nonzero.size <= 45 * 6
        np.testing.assert_array_equal(np.sort(agent.state.live[:live]), nonzero)
        assert agent.state.e[nonzero].min() > 0.01
    agent.end_episode(0.0, obs, terminated=False)
    agent.begin_episode(obs, learn=True)
    assert not agent.state.e.any() and agent.state.ist[3] == 0


# ------------------------------------------------------------------------------ acting


def _greedy_episode(agent, env, steps):
    obs, _ = env.reset()
    action = agent.begin_episode(obs, learn=False)
    for _ in range(steps):
        assert action[0] == agent.forces[np.argmax(np_q(agent.weights, agent.active))]
        obs, r, term, _, _ = env.step(action)
        if term:
            agent.end_episode(r, obs, True)
            return
        action = agent.step(r, obs)
    agent.end_episode(r, obs, False)


@pytest.mark.parametrize("code", ["1a", "1b"])
def test_test_episodes_never_explore_learn_or_touch_the_stream(code):
    agent = agent_for(code, epsilon=1.0)
    env = envs.NPoleCartEnv(code)
    stream = agent.state.stream.copy()
    _greedy_episode(agent, env, 50)
    np.testing.assert_array_equal(agent.state.stream, stream)
    obs, _ = env.reset()
    action = agent.begin_episode(obs, learn=True)
    for _ in range(5):
        obs, r, term, _, _ = env.step(action)
        if term:
            break
        action = agent.step(r, obs)
    w, e, stream = agent.weights.copy(), agent.traces.copy(), agent.state.stream.copy()
    live = agent.state.ist[3]
    assert live > 0
    _greedy_episode(agent, env, 300)
    np.testing.assert_array_equal(agent.weights, w)
    np.testing.assert_array_equal(agent.traces, e)
    np.testing.assert_array_equal(agent.state.stream, stream)
    assert agent.state.ist[3] == live


def test_action_set_is_the_published_26_forces():
    agent = agent_for("1a")
    mags = [0.1, 0.25, 0.5, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    assert sorted(agent.forces) == sorted(mags + [-m for m in mags])


# ------------------------------------------------------------------------------ determinism


def _learning_run(code, seed, episodes=15):
    agent = agent_for(code, seed=seed)
    env = envs.NPoleCartEnv(code)
    actions = []
    for ep in range(episodes):
        obs, _ = env.reset()
        action = agent.begin_episode(obs, learn=ep % 5 != 4)
        for t in range(500):
            actions.append(float(action[0]))
            obs, r, term, _, _ = env.step(action)
            if term or t == 499:
                agent.end_episode(r, obs, term)
                break
            action = agent.step(r, obs)
    return np.array(actions), agent.weights.copy()


@pytest.mark.parametrize("code", ["1a", "2b"])
def test_same_seed_same_run_different_seed_different_run(code):
    a1, w1 = _learning_run(code, 0)
    a2, w2 = _learning_run(code, 0)
    a3, w3 = _learning_run(code, 1)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(w1, w2)
    assert a1.shape != a3.shape or not np.array_equal(a1, a3)


def test_does_not_touch_the_global_rng():
    np.random.seed(0)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    _learning_run("1a", 0, episodes=3)
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002


@pytest.mark.parametrize("code", ["1a", "1b"])
def test_both_doors_give_the_same_record(code):
    spec = runner.build_spec(code, "sarsa-cmac", 0, budgets=Budgets(max_episodes=300))
    by_step = runner.run(spec, door="step")
    by_episode = runner.run(spec, door="episode")
    skip = {*runner.TIMING_FIELDS, "provenance"}
    a = {k: v for k, v in by_step.items() if k not in skip}
    b = {k: v for k, v in by_episode.items() if k not in skip}
    assert a["outcome"] == "budget_episodes" and a["env_steps"] > 300
    assert a == b


# ------------------------------------------------------------------------------ config, registry


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("epsilon", -0.1),
        ("epsilon", 1.5),
        ("alpha", 0.0),
        ("alpha", float("nan")),
        ("gamma", 1.1),
        ("lam", -0.3),
        ("intervals", 0),
        ("tile_offsets", "hashed"),
        ("position_span", 0.0),
        ("velocity_span", -1.0),
        ("velocity_span", float("inf")),
        ("traces", "dutch"),
        ("trace_cutoff", 1.0),
        ("trace_cutoff", -0.5),
        ("actions", ()),
        ("actions", (1.0, 12.5)),
        ("delay_window", -1),
        ("window_encoding", "delta"),
        ("failure_reward", 0.5),
        ("action_coding", "joint"),
    ],
)
def test_bad_config_values_raise_naming_the_value(field, value):
    with pytest.raises(ValueError, match=field) as err:
        CMACConfig(**{field: value})
    shown = str(value[-1]) if field == "actions" and value else str(value)
    assert shown in str(err.value)


def test_per_task_table_is_appendix_b():
    published = {  # ε, α, γ, λ, delay window
        "1a": (0.05, 0.4, 0.9, 0.5, 0),
        "1b": (0.05, 0.1, 0.9, 0.3, 1),
        "2a": (0.05, 0.4, 0.9, 0.5, 0),
        "2b": (0.05, 0.1, 0.9, 0.3, 1),
    }
    assert set(PER_TASK) == set(envs.TASKS)
    for code, expected in published.items():
        c = PER_TASK[code]
        assert (c.epsilon, c.alpha, c.gamma, c.lam, c.delay_window) == expected
        assert c.intervals == 10 and len(c.actions) == 26


def test_registered_with_its_table_and_documented_fields():
    entry = registry.get("sarsa-cmac")
    assert entry.config_cls is CMACConfig and entry.paper_table
    assert entry.tasks == list(envs.TASKS)
    assert set(entry.extrapolated) == {"2a", "2b"}
    assert "Gomez" in entry.summary and "Sutton 1996" in entry.summary
    docs = field_docs(CMACConfig)
    assert set(docs) == {f.name for f in dataclasses.fields(CMACConfig)}
    assert all(docs.values())
    cfg = entry.config_for("1b", {"traces": "accumulating", "velocity_span": "2"})
    assert (cfg.traces, cfg.velocity_span, cfg.delay_window) == ("accumulating", 2.0, 1)


@pytest.mark.parametrize("code", list(envs.TASKS))
def test_satisfies_the_agent_protocol_on_every_task(code):
    entry = registry.get("sarsa-cmac")
    agent = entry.factory(envs.task(code), entry.config_for(code), np.random.default_rng(0))
    assert isinstance(agent, Agent)
    env = envs.NPoleCartEnv(code)
    obs, _ = env.reset()
    action = agent.begin_episode(obs, learn=True)
    for _ in range(100):
        assert action.shape == (1,) and action.dtype == np.float64 and abs(action[0]) <= 10
        obs, r, term, _, _ = env.step(action)
        if term:
            break
        action = agent.step(r, obs)
    agent.end_episode(r, obs, term)
    assert np.all(np.isfinite(agent.weights)) and agent.weights.any()
    d = agent.describe()
    assert d["n_tilings"] == agent.n_tilings and len(d["tilings"]) == len(agent.coder.layout)


# ------------------------------------------------------------------------------ it learns


@pytest.mark.expensive
def test_learns_task_1a():
    """App. B's 1a parameters: most of 5 seeds balance 100,000 steps within 50,000 learning
    episodes. Gomez 2008 report a mean of 540 over 50 runs; this project's SARSA-CMAC needs far
    more on most seeds (README, *SARSA-CMAC*): ``results/sarsa-cmac-long`` has seeds 0-4 solving
    after 2,340, 46,240, 26,100, 26,900 and 33,420 episodes (about 60 CPU s in all), and within
    20,000 episodes only seed 0 solves, so the test can fail."""
    solved = []
    for seed in range(5):
        spec = runner.build_spec("1a", "sarsa-cmac", seed, budgets=Budgets(max_episodes=50_000))
        solved.append(runner.run(spec)["solved"])
    assert sum(solved) >= 3, solved
