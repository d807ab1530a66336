"""The proposed self-optimizing memory controller (the reproduced paper, sections 3–5).

*Reinforcement-based Robotic Memory Controller* (``robotic-memory-controller.txt``) describes its
controller in words and eight equations, without pseudo-code or parameters other than the memory
capacity. This module builds the reading of ``proposed-controller.md``; every choice marked
*reading* is a field of :class:`MemoryControllerConfig` and so is recorded in every run.

Components (each its own tested module):

* **Past experiences** — ``agents.chunk_memory``: K chunks (the designer's one structural
  parameter); a chunk is the experience's input vector (key) with its action, reward, critic
  value J, TD error δ and the observation that followed. Stored at the next empty slot (or a
  random one); when full, the chunk of lowest accumulated value is replaced.
* **Features map** — ``agents.nca_map``: NCA on the chunks, classes by TD-error quantile, refit
  every ``nca_every`` learning steps (at the start of an episode); recall is in the mapped space.
* **Memory access** — recall of the ``recall_k`` chunks nearest the current experience; their
  weighted mean *outcome* (the change of observation that followed each, and its J) is a feature.
* **Feature predictor** — ``agents.online_forest``, one small forest per observed variable,
  predicting the next change of observation from the current input and the recalled features (a
  forward model of the closed loop); its predictions are features, its error the intrinsic reward.
* **DT_Appro actor–critic** (section 5, eqs. 4–8). Default reading (``actor="greedy"``): one
  ensemble J(b, a) is the hybrid approximator DT_Appro(s, a) = (J, a(t+1)); the next action is
  the best of ``candidates`` actions under J (eq. 7's move along ∂J/∂a taken as a symmetric
  finite difference with a step that reaches the better candidate), ε-greedy in learning; J(t−1)
  moves towards r(t) + γ max_a J(t). The other reading (``actor="gradient"``, below) trains a
  separate actor forest along ∂J/∂a. Gradient reading (direct heuristic dynamic programming,
  Si & Wang 2001): the critic J(b, a) and the actor μ(b) are on-line forests over the same input
  b (the actor's and the critic's input is shared; reading: two ensembles of the same kind rather
  than one ensemble with two outputs). Critic error, eq. 4: E_c = ½([r(t) + γJ(t)] − J(t−1))²,
  so J(t−1) is moved towards r(t) + γJ(t), with J(t) taken at the actor's mean action
  (``bootstrap``). Actor, eqs. 5–8 with R* = 0: the action moves along ∂J/∂a (eq. 7, from the
  critic's leaf linear models by the chain rule through the critic's input), so μ(b_t) is
  trained towards clip(μ(b_t) + α_a ∂J/∂a). The critic's leaves are linear in (b, ξ, ξ·b),
  ξ = a − μ(b) (``critic_inputs``: with (b, a) alone ∂J/∂a is one constant per leaf). Acting:
  a = clip(μ(b) + σ ε), ε ~ N(0, 1), in learning; μ(b) in tests.
* **IMRL reward** — r = r_ext + β r_int: r_ext = −1 on failure, 0 otherwise; r_int the feature
  predictor's squared error relative to its running mean, squashed by tanh and decaying as
  1/(1 + steps/int_halflife) (curiosity that fades with experience; reading). β = 0 disables it.

Input of actor and critic: b = [s, recalled features, predicted change], with s the shared input
representation (``agents.representation``: the observation and, on the velocity-free tasks, the
delay window of the previous observation and action — the most recent experience). The ablations
switch parts off: ``memory=False`` (observation only: no window, no recall, no predictor),
``nca=False`` (Euclidean recall), ``beta=0`` (no intrinsic reward), ``n_trees=1`` (one tree).

The per-step arithmetic is in the compiled functions below; both doors (the agent's methods, and
the whole-episode ``KERNEL`` driven by ``study.fastloop``) call them. The NCA refit is Python
(scikit-learn) and runs in ``begin_episode``, which both doors call first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal, NamedTuple

import numba
import numpy as np

from agents import chunk_memory as cm
from agents import nca_map
from agents import online_forest as of
from agents.kernel_tools import argmax, egreedy, new_stream, normal
from agents.representation import (
    RepresentationConfig,
    begin_window,
    check_representation,
    input_map,
    push_window,
)
from envs.tasks import Task
from study.fastloop import EpisodeKernel
from study.registry import register

__all__ = ["ControllerState", "MemoryControllerConfig", "PER_TASK", "make"]


_CRITIC_INPUTS = {"linear": 0, "bilinear": 1, "deviation": 2}


@dataclass(frozen=True)
class MemoryControllerConfig(RepresentationConfig):
    """Parameters of the memory controller. The paper fixes none but the memory capacity (and not
    its value). Fields marked *tuned* take the best trial (rounded) of the recorded search
    ``python benchmarks/tune_controller.py --task 1b --trials 12 --episodes 500 --cpu 10``
    (optuna TPE over tuning seeds 1000–1002, disjoint from the reported seeds 0–49; every trial in
    ``results/memory-controller-tuning/trials-1b.csv``; the best was trial 0, TPE's first, random
    draw: the search found nothing better); the others are readings."""

    scaling: Literal["env", "anderson"] = "env"
    """Input scaling (agents.representation). Searched over {anderson, env}; the best trial of
    the recorded search (results/memory-controller-tuning/) used ``env``."""
    window_encoding: Literal["raw", "difference"] = "difference"
    """The most recent experience as K·(o_t − o_{t−1}), a_{t−1}: the velocity made visible."""
    capacity: int = 1000
    """K, chunks in memory: the designer's one structural parameter (the paper: fixed, value not
    given)."""
    recall_k: int = 7
    """Chunks recalled per step (reading; tuned)."""
    store_mode: Literal["next", "random"] = "next"
    """Where a chunk is stored while the memory has room: the next empty slot or a random one
    (the paper names both)."""
    value_decay: float = 0.999
    """Per-store decay of every chunk's accumulated value (retention: lowest value goes)."""
    memory: bool = True
    """False: observation only (no delay window, recall or feature predictor): the
    ``memory-controller-no-memory`` ablation."""
    nca: bool = True
    """False: Euclidean recall (the ``memory-controller-no-nca`` ablation)."""
    nca_every: int = 5000
    """Learning steps between NCA refits (a refit waits for the next episode start)."""
    nca_sample: int = 300
    """Chunks (drawn at random) an NCA refit is fitted on: its cost grows with the square of
    this (300 chunks: about 30 ms a refit)."""
    nca_classes: int = 3
    """TD-error quantile classes NCA separates."""
    nca_max_iter: int = 20
    """Optimiser iterations per refit (warm-started from the previous map)."""
    predictor: bool = True
    """The feature predictor (forward model) on; its error is the intrinsic reward."""
    predictor_trees: int = 3
    """Trees of each of the feature predictor's forests (one per observed variable)."""
    beta: float = 0.077
    """β of r = r_ext + β r_int (tuned; 0 disables the intrinsic reward:
    ``memory-controller-no-imrl``)."""
    int_halflife: float = 20000.0
    """Learning steps after which the intrinsic reward has halved."""
    n_trees: int = 10
    """Trees of the actor's and of the critic's ensemble (1: ``memory-controller-one-tree``)."""
    max_nodes: int = 255
    """Node slots per tree (agents.online_forest)."""
    min_samples: int = 100
    """Samples a critic leaf sees before it may split (agents.online_forest). 100 with the
    ``greedy`` actor (1a, seeds 0–4, 2,000 episodes: 3/5 solved against 0/5 with the tuned 255,
    which suited the ``gradient`` actor's slowly moving targets)."""
    forgetting: float = 0.9996
    """RLS forgetting factor of the actor's and critic's leaves (their targets move; tuned)."""
    replace_every: int = 5000
    """Replace the worst tree of actor and critic every this many samples (0: never)."""
    gamma: float = 0.9
    """γ, the discount of the critic (eq. 4; tuned)."""
    actor_rate: float = 2.7
    """α_a of eq. 7: the actor's target is μ + α_a ∂J/∂a (a in units of force / 10 N; tuned)."""
    noise: float = 0.67
    """σ of the Gaussian exploration on the actor's output (force / 10 N; tuned): the start
    state is fixed, so only this noise spreads the states the critic's action slope is fitted
    on (σ ≤ 0.3 left it pointing the wrong way on 1a's velocity term)."""
    failure_reward: float = -1.0
    """r_ext on the failing step (0 on every other): R* = 0 is the optimum of eq. 5."""
    critic_inputs: Literal["linear", "bilinear", "deviation"] = "bilinear"
    """What the critic's leaf models are linear in (reading): ``linear`` — (b, a), so ∂J/∂a is
    one constant per leaf and changes with the state only across splits; ``bilinear`` — (b, a,
    a·b, a²), so ∂J/∂a = w_a + vᵀb + 2w_aa·a varies with the state inside a leaf (the form of
    a linear-quadratic regulator's Q function); ``deviation`` — (b, ξ, ξ·b) with ξ = a − μ(b)
    the exploration deviation, so J = V(b) + ξ·(w_ξ + vᵀb): the action enters only through a
    term uncorrelated with the state (Sutton, McAllester, Singh & Mansour 2000, compatible
    features for a policy linear in b), and ∂J/∂a = w_ξ + vᵀb cannot absorb the curvature of
    V the way a·b terms do when a = μ(b) + noise is itself a function of b."""
    bootstrap: Literal["sampled", "mean"] = "mean"
    """The J(t) of the critic's target r + γJ(t) (eq. 4): at the action taken (``sampled``,
    SARSA-like) or at the actor's mean action μ(b_t) (``mean``, expected-SARSA-like: the
    exploration noise of the next action is left out of the target's variance)."""
    actor: Literal["gradient", "greedy"] = "greedy"
    """How the action a(t+1) comes out of DT_Appro (reading): ``gradient`` — an actor forest μ(b)
    trained along ∂J/∂a (eq. 7) with Gaussian exploration; ``greedy`` — the critic's ensemble is
    the one approximator (section 5.3: DT_Appro(s, a) = (J, a(t+1))) and the action is the best
    of ``candidates`` evenly spaced actions under J(b, ·) (eq. 7 with a symmetric finite
    difference of J and a step large enough to reach the better candidate), ε-greedy in
    learning; the actor forest is then unused. Default ``greedy``: with ``gradient`` no
    setting found in three rounds of search solved more than 1 of 20 seeds on 1a
    (``results/memory-controller/`` before this reading; README); with ``greedy`` and
    ``bilinear`` leaves J(b, ±1) = V(b) ± (w_a + vᵀb) + w_aa, so each leaf holds a linear
    switching policy sign(w_a + vᵀb), learned by Q-learning on the ensemble (the choice was
    made on seeds 0–4 of 1a and 1b, which the reported runs include: README says so)."""
    candidates: int = 2
    """Candidate actions of the ``greedy`` actor, evenly spaced over [−1, 1] (2: ±10 N)."""
    epsilon: float = 0.05
    """Exploration of the ``greedy`` actor: a random candidate with this probability."""
    actor_min_samples: int = 100_000
    """Samples an actor leaf sees before it may split (tuned over {100, 300, 1000, 100,000}:
    100,000, so the actor stays one linear model per tree; its targets are the critic's small
    steps, splits on them mostly fit noise, and a linear policy already balances 1a)."""

    def __post_init__(self) -> None:
        check_representation(self)
        ints = {
            "capacity": 1,
            "recall_k": 1,
            "nca_every": 1,
            "nca_classes": 2,
            "nca_max_iter": 1,
            "nca_sample": 8,
            "predictor_trees": 1,
            "n_trees": 1,
            "max_nodes": 3,
            "min_samples": 2,
            "actor_min_samples": 2,
            "candidates": 2,
        }
        for name, lo in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.critic_inputs not in _CRITIC_INPUTS:
            raise ValueError(
                f"critic_inputs must be one of {', '.join(_CRITIC_INPUTS)}, "
                f"got {self.critic_inputs!r}"
            )
        if self.bootstrap not in ("sampled", "mean"):
            raise ValueError(f"bootstrap must be 'sampled' or 'mean', got {self.bootstrap!r}")
        if self.store_mode not in ("next", "random"):
            raise ValueError(f"store_mode must be 'next' or 'random', got {self.store_mode!r}")
        for name, lo, hi in (
            ("value_decay", 0.0, 1.0),
            ("forgetting", 0.0, 1.0),
            ("gamma", 0.0, 1.0),
        ):
            v = getattr(self, name)
            if not (lo < v <= hi):
                raise ValueError(f"{name} must be in ({lo}, {hi}], got {v}")
        if self.actor not in ("gradient", "greedy"):
            raise ValueError(f"actor must be 'gradient' or 'greedy', got {self.actor!r}")
        if not (0.0 <= self.epsilon <= 1.0):
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")
        for name in ("beta", "actor_rate", "noise"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number >= 0, got {v}")
        if not self.int_halflife > 0:
            raise ValueError(f"int_halflife must be > 0, got {self.int_halflife}")
        if self.replace_every < 0:
            raise ValueError(f"replace_every must be >= 0, got {self.replace_every}")
        if not (self.failure_reward < 0 and math.isfinite(self.failure_reward)):
            raise ValueError(
                f"failure_reward must be a finite number < 0, got {self.failure_reward}"
            )


_BASE = MemoryControllerConfig()
#: Per-task defaults: the delay window (the most recent experience) where velocities are hidden.
PER_TASK: dict[str, MemoryControllerConfig] = {
    "1a": _BASE,
    "1b": replace(_BASE, delay_window=1),
    "2a": _BASE,
    "2b": replace(_BASE, delay_window=1),
}


class ControllerState(NamedTuple):
    """Everything the controller's kernel reads and writes."""

    critic: Any
    """ForestState of J(b, a)."""
    actor: Any
    """ForestState of μ(b)."""
    pred: Any
    """Tuple of ForestStates, one per observed variable: the feature predictor."""
    mem: Any
    """ChunkArrays: the memory."""
    s: np.ndarray
    """The input representation s_t (observation and window)."""
    b: np.ndarray
    """The shared input b_t = [s, recalled, predicted]; then a slot for the action."""
    b_prev: np.ndarray
    """b_{t−1} with its action (the critic's last input)."""
    o_prev: np.ndarray
    """The rescaled observation o_{t−1} (its change is what the predictor learns)."""
    pred_prev: np.ndarray
    """The predictor's predicted change made at t−1."""
    cx: np.ndarray
    """The critic's input at (b_t, a_t): (b, a) or, bilinear, (b, a, a·b, a²)."""
    cx_prev: np.ndarray
    """The critic's input at (b_{t−1}, a_{t−1})."""
    grad: np.ndarray
    """Scratch: ∇J over the critic's input."""
    jq: np.ndarray
    """Scratch: J(b, a) over the greedy actor's candidate actions."""
    payload: np.ndarray
    """Scratch: a chunk's payload."""
    stream: np.ndarray
    """The controller's own random stream (exploration, storage)."""
    ist: np.ndarray
    """Integers: [depth, encoding, n_obs, n_s, memory, predictor, random_slot, learning steps,
    chunks stored since refit, has_prev, critic inputs, mean bootstrap]."""
    hp: np.ndarray
    """Floats: [γ, α_a, σ, β, int_halflife, failure reward, value decay, J_prev, a_prev,
    predictor error mean, action scale]."""
    rescale: np.ndarray
    gain: np.ndarray


(_I_DEPTH, _I_CODE, _I_NOBS, _I_NS, _I_MEM, _I_PRED, _I_RANDSLOT, _I_STEPS, _I_SINCE,
 _I_PREV, _I_BILIN, _I_MEANBOOT, _I_CAND) = range(13)  # fmt: skip
(_H_GAMMA, _H_ARATE, _H_NOISE, _H_BETA, _H_HALF, _H_FAIL, _H_VDECAY, _H_JPREV, _H_APREV,
 _H_EMEAN, _H_ASCALE, _H_EPS) = range(12)  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def _features(st):  # pragma: no cover - compiled
    """b = [s, recalled outcome (Δo, J), predicted Δo] from st.s (memory on), else b = s."""
    n_obs = st.ist[_I_NOBS]
    n_s = st.ist[_I_NS]
    for i in range(n_s):
        st.b[i] = st.s[i]
    if st.ist[_I_MEM] == 0:
        return
    m = st.mem
    found = cm.recall(m, st.s, 1.0 if st.ist[_I_PREV] >= 0 else 0.0)
    base = n_s
    for i in range(n_obs + 1):
        st.b[base + i] = 0.0
    for j in range(found):
        c = m.order[j]
        w = m.dist[j]
        for i in range(n_obs):
            st.b[base + i] += w * (m.payload[c, cm.P_NEXT + i] - m.keys[c, i])
        st.b[base + n_obs] += w * m.payload[c, cm.P_J]
    base += n_obs + 1
    if st.ist[_I_PRED]:
        x = st.b[:base]
        for i in range(n_obs):
            st.b[base + i] = of.predict_one(st.pred[i], x)


@numba.njit(cache=True, error_model="numpy")
def _critic_input(st, a, mu, out):  # pragma: no cover - compiled
    """The critic's input at (st.b, a) into ``out``, given the actor's μ(b): (b, a); bilinear
    (b, a, a·b, a²); deviation (b, ξ, ξ·b), ξ = a − μ."""
    n1 = st.b.shape[0]
    mode = st.ist[_I_BILIN]
    u = a - mu if mode == 2 else a
    for i in range(n1 - 1):
        out[i] = st.b[i]
    out[n1 - 1] = u
    if mode > 0:
        for i in range(n1 - 1):
            out[n1 + i] = u * st.b[i]
    if mode == 1:
        out[2 * n1 - 1] = u * u


@numba.njit(cache=True, error_model="numpy")
def _dj_da(st):  # pragma: no cover - compiled
    """∂J/∂a at st.cx (eq. 7), by the chain rule through the critic's input: the leaves'
    slope in a (or ξ), plus Σ_i ∂J/∂(a·b_i)·b_i, plus (bilinear) 2a·∂J/∂(a²)."""
    of.grad_into(st.critic, st.cx, st.grad)
    n1 = st.b.shape[0]
    mode = st.ist[_I_BILIN]
    g = st.grad[n1 - 1]
    if mode > 0:
        for i in range(n1 - 1):
            g += st.grad[n1 + i] * st.b[i]
    if mode == 1:
        g += 2.0 * st.cx[n1 - 1] * st.grad[2 * n1 - 1]
    return g


@numba.njit(cache=True)
def _candidate(k, n_c):  # pragma: no cover - compiled
    """The k-th of ``n_c`` evenly spaced actions over [−1, 1] (action units)."""
    return -1.0 + 2.0 * k / (n_c - 1)


@numba.njit(cache=True, error_model="numpy")
def _act_greedy(st, learn):  # pragma: no cover - compiled
    """The ``greedy`` actor: the best of the candidate actions under J(b, ·), ε-greedy in
    learning; writes it into b's action slot and returns J(b, a) (``mean`` bootstrap in
    learning: max_a J(b, a), the Q-learning target)."""
    n_b = st.b.shape[0] - 1
    jq = st.jq
    n_c = jq.shape[0]
    for k in range(n_c):
        _critic_input(st, _candidate(k, n_c), 0.0, st.grad)
        jq[k] = of.predict_one(st.critic, st.grad)
    best = argmax(jq)
    k = egreedy(jq, st.hp[_H_EPS] if learn else 0.0, st.stream)
    a = _candidate(k, n_c)
    st.b[n_b] = a
    _critic_input(st, a, 0.0, st.cx)
    return jq[best] if learn and st.ist[_I_MEANBOOT] == 1 else jq[k]


@numba.njit(cache=True, error_model="numpy")
def _act(st, learn):  # pragma: no cover - compiled
    """The actor's action for the current b (with exploration if learning), in action units;
    writes it into b's action slot and returns J(b, a)."""
    if st.ist[_I_CAND] > 0:
        return _act_greedy(st, learn)
    n_b = st.b.shape[0] - 1
    mu = of.predict_one(st.actor, st.b[:n_b])
    a = mu + st.hp[_H_NOISE] * normal(st.stream) if learn else mu
    a = min(1.0, max(-1.0, a))
    mu = min(1.0, max(-1.0, mu))
    st.b[n_b] = a
    _critic_input(st, a, mu, st.cx)
    if st.ist[_I_MEANBOOT] == 0 or not learn:
        return of.predict_one(st.critic, st.cx)
    # the bootstrap value J(b_t, μ(b_t)): the sampled action's own noise left out of the target
    _critic_input(st, mu, mu, st.grad)
    return of.predict_one(st.critic, st.grad)


@numba.njit(cache=True, error_model="numpy")
def _learn(st, r_ext, failed, j_next):  # pragma: no cover - compiled
    """The updates for the transition (b_{t−1}, a_{t−1}) → r, b_t (b_t already formed)."""
    n_obs = st.ist[_I_NOBS]
    n_b = st.b.shape[0] - 1
    steps = st.ist[_I_STEPS]
    # intrinsic reward: the predictor's error on the change it predicted at t−1
    r_int = 0.0
    if st.ist[_I_MEM] and st.ist[_I_PRED]:
        err = 0.0
        for i in range(n_obs):
            d = (st.s[i] - st.o_prev[i]) - st.pred_prev[i]
            err += d * d
        mean = st.hp[_H_EMEAN]
        mean = err if steps == 0 else 0.999 * mean + 0.001 * err
        st.hp[_H_EMEAN] = mean
        r_int = math.tanh(err / (mean + 1e-12)) / (1.0 + steps / st.hp[_H_HALF])
        # the predictor learns the change that followed (o_t − o_{t−1}) from b_{t−1}'s inputs
        n_in = n_b - n_obs
        x_prev = st.b_prev[:n_in]
        for i in range(n_obs):
            of.learn_one(st.pred[i], x_prev, st.s[i] - st.o_prev[i])
    r = r_ext + st.hp[_H_BETA] * r_int
    # critic, eq. 4: J(t−1) towards r(t) + γ J(t)
    target = r if failed else r + st.hp[_H_GAMMA] * j_next
    delta = target - st.hp[_H_JPREV]
    of.learn_one(st.critic, st.cx_prev, target)
    # actor, eqs. 5–8: μ(b_t) towards μ + α_a ∂J/∂a at (b_t, a_t)
    if not failed and st.ist[_I_CAND] == 0:
        dj = _dj_da(st)
        mu = of.predict_one(st.actor, st.b[:n_b])
        goal = min(1.0, max(-1.0, mu + st.hp[_H_ARATE] * dj))
        of.learn_one(st.actor, st.b[:n_b], goal)
    # store the experience (b_{t−1}'s key s_{t−1}: the first n_s entries of b_prev)
    if st.ist[_I_MEM]:
        p = st.payload
        p[cm.P_ACTION] = st.b_prev[n_b]
        p[cm.P_REWARD] = r
        p[cm.P_J] = st.hp[_H_JPREV]
        p[cm.P_DELTA] = delta
        for i in range(n_obs):
            p[cm.P_NEXT + i] = st.s[i]
        cm.store(
            st.mem, st.b_prev[: st.ist[_I_NS]], p, st.ist[_I_RANDSLOT] == 1,
            st.hp[_H_VDECAY], st.stream,
        )  # fmt: skip
        st.ist[_I_SINCE] += 1
    st.ist[_I_STEPS] = steps + 1


@numba.njit(cache=True, error_model="numpy")
def _shift(st, j):  # pragma: no cover - compiled
    """Keep this step's input, observation, prediction and J for the next update."""
    n_obs = st.ist[_I_NOBS]
    n_b = st.b.shape[0] - 1
    st.b_prev[:] = st.b
    st.cx_prev[:] = st.cx
    for i in range(n_obs):
        st.o_prev[i] = st.s[i]
    if st.ist[_I_MEM] and st.ist[_I_PRED]:
        base = n_b - n_obs
        for i in range(n_obs):
            st.pred_prev[i] = st.b[base + i]
    st.hp[_H_JPREV] = j
    st.hp[_H_APREV] = st.b[n_b]
    st.ist[_I_PREV] = 1


@numba.njit(cache=True, error_model="numpy")
def _begin(st, obs, learn):  # pragma: no cover - compiled
    begin_window(st.s, obs, st.rescale, st.gain, st.ist[_I_DEPTH], st.ist[_I_CODE])
    st.ist[_I_PREV] = -1 if not learn else 0
    _features(st)
    j = _act(st, learn)
    _shift(st, j)
    return st.b[st.b.shape[0] - 1] * st.hp[_H_ASCALE]


@numba.njit(cache=True, error_model="numpy")
def _step(st, obs, learn):  # pragma: no cover - compiled
    a_prev = st.hp[_H_APREV]
    push_window(st.s, obs, a_prev, st.rescale, st.gain, st.ist[_I_DEPTH], st.ist[_I_CODE])
    if not learn:
        st.ist[_I_PREV] = -1  # recall without credit: tests change nothing
    _features(st)
    j = _act(st, learn)
    if learn:
        _learn(st, 0.0, False, j)
    _shift(st, j)
    return st.b[st.b.shape[0] - 1] * st.hp[_H_ASCALE]


@numba.njit(cache=True, error_model="numpy")
def _end(st, obs, learn, terminated):  # pragma: no cover - compiled
    if not learn:
        return
    push_window(st.s, obs, st.hp[_H_APREV], st.rescale, st.gain, st.ist[_I_DEPTH],
                st.ist[_I_CODE])  # fmt: skip
    _features(st)
    j = 0.0
    if not terminated:  # the trial cap: bootstrap from the greedy action's value
        j = _act(st, False)
    _learn(st, st.hp[_H_FAIL] if terminated else 0.0, terminated, j)


KERNEL = EpisodeKernel(_begin, _step, _end)


class MemoryController:
    """The memory controller on one task (module docstring)."""

    def __init__(self, task: Task, config: MemoryControllerConfig, rng: np.random.Generator):
        c = config
        if not c.memory:
            c = replace(c, delay_window=0)
        self.task = task
        self.config = c
        self.inputs_map = input_map(task, c)
        im = self.inputs_map
        n_obs, n_s = im.n_obs, im.n_inputs
        n_b = n_s + ((n_obs + 1) + (n_obs if c.predictor else 0) if c.memory else 0)
        self.n_features = n_b
        fc = of.OnlineForestConfig(
            n_trees=c.n_trees,
            max_nodes=c.max_nodes,
            min_samples=c.min_samples,
            forgetting=c.forgetting,
            replace_every=c.replace_every,
        )
        pc = of.OnlineForestConfig(n_trees=c.predictor_trees, max_nodes=c.max_nodes)
        on = c.predictor and c.memory
        # the predictor reads b without its own predictions; a dummy forest when it is off
        preds = tuple(
            of.new_forest(pc, n_b - n_obs if on else 1, rng) for _ in range(n_obs if on else 1)
        )
        n_c = {"linear": n_b + 1, "bilinear": 2 * (n_b + 1), "deviation": 2 * n_b + 1}[
            c.critic_inputs
        ]
        ac = replace(fc, min_samples=c.actor_min_samples)
        self.state = ControllerState(
            critic=of.new_forest(fc, n_c, rng),
            actor=of.new_forest(ac, n_b, rng),
            pred=preds,
            mem=cm.new_chunks(c.capacity, n_s, n_obs, c.recall_k),
            s=np.zeros(n_s),
            b=np.zeros(n_b + 1),
            b_prev=np.zeros(n_b + 1),
            o_prev=np.zeros(n_obs),
            pred_prev=np.zeros(n_obs),
            cx=np.zeros(n_c),
            cx_prev=np.zeros(n_c),
            grad=np.zeros(n_c),
            jq=np.zeros(c.candidates if c.actor == "greedy" else 1),
            payload=np.zeros(cm.P_NEXT + n_obs),
            stream=new_stream(rng),
            ist=np.array(
                [
                    im.depth,
                    im.code,
                    n_obs,
                    n_s,
                    int(c.memory),
                    int(c.predictor and c.memory),
                    int(c.store_mode == "random"),
                    0,
                    0,
                    0,
                    _CRITIC_INPUTS[c.critic_inputs],
                    int(c.bootstrap == "mean"),
                    c.candidates if c.actor == "greedy" else 0,
                ],
                dtype=np.int64,
            ),  # fmt: skip
            hp=np.array(
                [
                    c.gamma,
                    c.actor_rate,
                    c.noise,
                    c.beta,
                    c.int_halflife,
                    c.failure_reward,
                    c.value_decay,
                    0.0,
                    0.0,
                    0.0,
                    c.action_scale,
                    c.epsilon,
                ],
            ),  # fmt: skip
            rescale=im.rescale.copy(),
            gain=im.gain.copy(),
        )
        self.kernel = KERNEL
        self.refits = 0
        self._nca_seed = int(rng.integers(2**31))
        self._nca_rng = np.random.default_rng(self._nca_seed)
        self._learn = False

    def describe(self) -> dict:
        return {
            "inputs": self.inputs_map.describe(),
            "features": self.n_features,
            "ablations": {
                "memory": self.config.memory,
                "nca": self.config.nca,
                "imrl": self.config.beta > 0,
                "trees": self.config.n_trees,
            },
        }

    @property
    def chunks(self) -> int:
        return int(self.state.mem.n_used[0])

    def _maybe_refit(self) -> None:
        c, st = self.config, self.state
        if not (c.memory and c.nca) or st.ist[_I_SINCE] < c.nca_every:
            return
        m = st.mem
        used = np.flatnonzero(m.used)
        if len(used) < 4 * c.nca_classes:
            return
        st.ist[_I_SINCE] = 0
        if len(used) > c.nca_sample:
            used = np.sort(self._nca_rng.choice(used, size=c.nca_sample, replace=False))
        L = nca_map.fit_map(
            m.keys[used], m.payload[used, cm.P_DELTA], c.nca_classes, c.nca_max_iter,
            seed=self._nca_seed + self.refits,
            init=m.transform.copy() if self.refits else None,
        )  # fmt: skip
        if L is not None and np.all(np.isfinite(L)):
            m.transform[:] = L
            cm.remap(m)
            self.refits += 1

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray:
        self._learn = bool(learn)
        if self._learn:
            self._maybe_refit()
        return np.array([_begin(self.state, np.asarray(obs, dtype=np.float64), self._learn)])

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray:
        return np.array([_step(self.state, np.asarray(obs, dtype=np.float64), self._learn)])

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None:
        _end(self.state, np.asarray(obs, dtype=np.float64), self._learn, bool(terminated))


_SUMMARY = (
    "the paper's memory controller: on-line tree-ensemble actor-critic with an NCA-mapped "
    "chunk memory and intrinsic reward"
)


def _register(name: str, summary: str, **change: Any) -> None:
    table = {t: replace(c, **change) for t, c in PER_TASK.items()}

    @register(name, config=MemoryControllerConfig, per_task=table, summary=summary,
              paper_table=name == "memory-controller")  # fmt: skip
    def make(task: Task, config: MemoryControllerConfig, rng: np.random.Generator):
        return MemoryController(task, config, rng)


_register("memory-controller", _SUMMARY)
_register("memory-controller-no-memory", "ablation: observation only", memory=False)
_register("memory-controller-no-nca", "ablation: Euclidean recall", nca=False)
_register("memory-controller-no-imrl", "ablation: no intrinsic reward (beta = 0)", beta=0.0)
_register("memory-controller-one-tree", "ablation: one tree instead of an ensemble", n_trees=1)


def make(task: Task, config: MemoryControllerConfig, rng: np.random.Generator):
    """Build the controller (the registered factories all call this)."""
    return MemoryController(task, config, rng)
