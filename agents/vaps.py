"""VAPS: Value And Policy Search over a policy graph (Baird & Moore 1999; Meuleau et al. 1999).

The fourth value-function row of the reproduced paper's Table 1 (its Appendix B.4; benchmark.md
section 4). Two sources:

* L. Baird & A. Moore, *Gradient descent for general reinforcement learning*, NIPS 11 (1999):
  one error per time step that mixes a value error and a policy-search error, minimised by
  stochastic gradient descent over the whole history's probability, which gives the VAPS rule::

      E        = Σ_t Σ_{h_t} P(h_t) e(h_t)
      ∂E/∂w    = Σ_t Σ_{h_t} P(h_t) [ ∂e(h_t)/∂w + e(h_t) Σ_{i ≤ t} ∂ ln P(u_i | x_i) / ∂w ]
      e(h_t)   = (1 − β) e_SARSA(h_t) + β e_policy(h_t)
      e_SARSA  = ½ (r_{t+1} + γ Q(x_{t+1}, u_{t+1}) − Q(x_t, u_t))²        (residual gradient)
      e_policy = b − γ^t r_{t+1}

  β = 0 is a value method (residual SARSA, plus the term e·T that makes it a true gradient when
  the policy depends on the weights); β = 1 is pure policy search (REINFORCE-like: each
  reinforcement weights the summed log-likelihood gradients of every choice before it).
* N. Meuleau, L. Peshkin, K.-E. Kim & L. P. Kaelbling, *Learning finite-state controllers for
  partially observable environments*, UAI 1999: VAPS extended to a stochastic finite-state
  controller, a *policy graph* whose nodes carry actions and whose arcs are labelled by
  observations; the node transition is learned, and the number of nodes is a parameter. Its one
  pole-balancing result (Gomez et al. 2008 Table 2) is on 1b with x and θ discretised into 8 and
  6 unequal intervals, finer near the centre; one run balanced about one simulated minute after
  some 500,000 trials.

The stored literature in this session holds only the abstracts of both papers (and Gomez 2008's
summary in benchmark.md): the interval edges, node count, action set, rates and β used on the
pole are not available. Every such value below is our choice, says why in its field's
docstring, and is a config switch.

**The policy graph** (``PolicyGraph`` below, parameters all logits, Boltzmann with temperature τ)::

    observation  o_t = cell of (x, θ, ...) in the discretisation (ObservationBins)
    first node   n_0 ~ softmax(η₀[o_0, ·] / τ)
    next node    n_t ~ softmax(η[n_{t−1}, o_t, ·] / τ)                 the arc labelled o_t
    action       a_t ~ softmax(ψ[n_t, ·] / τ)        (``action_from = "node"``: Meuleau's graph)
                 a_t ~ softmax(ψ[n_t, o_t, ·] / τ)   (``action_from = "node_observation"``)

The agent's choice at t is u_t = (n_t, a_t) from its state x_t = (n_{t−1}, o_t), with
P(u_t | x_t) = P(n_t | n_{t−1}, o_t) · P(a_t | n_t[, o_t]). Its value is the sum of the two logits
on its path, Q(x_t, u_t) = η[n_{t−1}, o_t, n_t] + ψ[n_t, a_t] (the log of its unnormalised
probability times τ, as Baird & Moore's Boltzmann policies read their Q values): one set of
weights is both the value function and the policy, as in Baird & Moore. A graph of one node is a
memoryless policy: P(a | o) (``node_observation``) or one fixed P(a) (``node``).

**Learning**: the reinforcement is ``failure_reward`` on the failing step and 0 on every other
(as for the other value methods; the env's +1 is ignored). Within an episode the weights are
held, the per-step work accumulates the stochastic gradient of that episode's summed error
(compiled, O(nodes + actions) per step), and the episode's update w ← w − α·g is applied at its
end (the "trial" of Meuleau et al.; a per-episode stochastic gradient of E, whose expectation is
exactly −α ∂E/∂w: tests/test_vaps.py checks it against a finite difference over every history of
a tiny graph). With T the running sum of ∂ ln P(u_i | x_i)/∂w, the error of transition t is
weighted by the choices it depends on: e_SARSA(t) by T up to u_{t+1} (it reads Q of u_{t+1}),
e_policy(t) by T up to u_t (both unbiased; the second has less variance than T up to u_{t+1}).
The sum Σ_t e_t T_t is kept without touching every weight each step: with A the running sum of
errors, Σ_t e_t T_t = A_end·T_end − Σ_i A_{before i}·∇ ln P(u_i), so each step adds to T and to
U = Σ_i A·∇ ln P(u_i) only on the rows it reads. At the trial cap the last value error
bootstraps from the choice the policy would make there (drawn, and its log-likelihood traced).

**Greedy tests** (learning off) follow the most probable node and action (first of ties); the
switch ``test_policy = "stochastic"`` samples instead, from a second stream, so tests never change
the learning run's random numbers either way.

The per-step door (``begin_episode``/``step``/``end_episode``) and the whole-episode door
(:data:`KERNEL`, driven by ``study.fastloop``, through this module's own loop ``_run``) call the
same compiled functions.

**Speed** (``benchmarks/results/bench_vaps.md``): the kernel's entry points ``_begin``, ``_step``
and ``_end`` are compiled without numba's reference counting (``_nrt=False``), and every helper
they call is inlined into them (``inline="always"``), so it is compiled that way too. They
allocate nothing and keep no array beyond the call (their caller holds every reference), so the
counting does nothing useful here, yet it was most of a step's compiled cost: each inlined
helper taking the state counted each of its 18 arrays in and out (about 300 counting calls in
the compiled ``_step``). Code that allocates (``np.empty``, say) no longer compiles there, so
it cannot slip in unnoticed. The arithmetic, and so every result, is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numba
import numpy as np

from agents.kernel_tools import argmax, new_stream, uniform
from envs.tasks import Task
from study.fastloop import EpisodeKernel, steps
from study.registry import register

__all__ = [
    "KERNEL",
    "PER_TASK",
    "ObservationBins",
    "VAPSAgent",
    "VAPSConfig",
    "VAPSState",
    "make",
    "observation_bins",
]

_FORCE_LIMIT = 10.0
_ACTION_FROM = {"node": 0, "node_observation": 1}
_VALUE_GRADIENT = {"residual": 0, "direct": 1}
_TEST_POLICY = {"greedy": 0, "stochastic": 1}
BINS = ("centre", "uniform")

#: Barto, Sutton & Anderson (1983)'s "boxes" thresholds: θ 0, ±1°, ±6° (six unequal intervals
#: within ±12°, finer near the centre), ẋ ±0.5 m/s, θ̇ ±50°/s.
_BARTO_THETA_DEG = (-6.0, -1.0, 0.0, 1.0, 6.0)
_BARTO_X_DOT = (-0.5, 0.5)
_BARTO_THETA_DOT_DEG = (-50.0, 50.0)
#: Eight intervals of x within ±2.4 m, finer near the centre (our choice; see VAPSConfig.x_edges).
_X_EDGES = (-1.6, -0.8, -0.4, 0.0, 0.4, 0.8, 1.6)


@dataclass(frozen=True)
class VAPSConfig:
    """Parameters of VAPS over a policy graph. Defaults: task 1b (module docstring).

    No source available here gives the rates, β, node count or edges Meuleau et al. (1999) used
    on the pole (module docstring); each field says what was chosen and why. Tasks without a
    published VAPS result (1a, 2a, 2b) extrapolate 1b's column (``PER_TASK``).
    """

    nodes: int = 8
    """Nodes of the policy graph (Meuleau et al.: a parameter; their pole value is not available
    here). 8 = 4 memory states × 2 actions under ``action_from = "node"``, where each node
    carries its action, so a graph needs ≥ |actions| nodes to act on what it observes at all,
    and 2·|actions| to remember one bit about the previous observation (enough in principle to
    tell the pole's direction of motion on 1b)."""
    action_from: Literal["node", "node_observation"] = "node"
    """``node``: the action depends on the current node only (Meuleau et al.'s policy graph: nodes
    carry actions, arcs carry observations; the paper's App. B.4: "nodes indicating actions and
    arcs representing observation"). ``node_observation``: on the node and the current
    observation (a reactive policy per node; a 1-node graph is then a memoryless P(a | o))."""
    actions: tuple[float, ...] = (-10.0, 10.0)
    """The discrete forces (N). ±10 N, the bang-bang action set of the discretised-state
    cart-pole learners of the era (Barto, Sutton & Anderson 1983), since the sources available
    here give VAPS's set on the pole nowhere; each node's action distribution is over these."""
    alpha: float = 2.0
    """α, the step size of the per-episode update w ← w − α g (our choice, from a pilot on 1b,
    seeds 0-1, 3,000 trials, with ``baseline_rate`` 0.05: α = 0.05 did not learn (last trials
    ~20 steps), 0.5 reached ~50-120 steps, 2 reached 200-650, 5 levelled off near 170-190)."""
    beta: float = 1.0
    """β, the weight of the policy-search error (Baird & Moore 1999): 0 a value method, 1 pure
    policy search. 1: Meuleau et al. learn controllers by stochastic gradient descent of the
    expected discounted reward and compare it with exact gradient descent of the same objective,
    which is VAPS's β = 1 end; with β < 1 the logits are also pulled toward values in
    [failure_reward, 0], which flattens the Boltzmann policy."""
    gamma: float = 0.99
    """γ, the discount. With the failure-only reinforcement the policy error of a trial that
    fails at step T is γ^T: γ = 0.9 (the other value methods' column) leaves a gradient of
    0.9^50 ≈ 0.005 after 50 steps; 0.99 keeps signal out to a few hundred steps (our choice)."""
    temperature: float = 1.0
    """τ of every Boltzmann distribution (over nodes and actions). With logits as parameters τ
    only rescales them (and α); it matters when β < 1, where the logits are also values."""
    baseline: float = 0.0
    """b of e_policy = b − γ^t r_{t+1} (Baird & Moore). In an episodic task the per-step b does
    not cancel over episodes of different length (Σ_t b grows with the length), so any b ≠ 0
    biases toward shorter (b > 0) or longer (b < 0) trials; 0 keeps the gradient unbiased."""
    baseline_rate: float = 0.05
    """ρ of an adaptive per-trial baseline b̄ (0: none, Baird & Moore's rule as written): the
    episode's policy update becomes −αβ(Σ_t e_policy,t T_t − b̄·T_end), with b̄ a running mean
    (rate ρ) of past trials' Σ_t e_policy,t. Unbiased for any b̄ fixed within the trial, because
    the summed score T_end of a complete (or capped) trial has mean 0 (Williams 1992's
    reinforcement baseline); it only reduces variance. Our addition, default on: in the pilot
    (1b, seeds 0-1, α = 2) without it every trial's choices are pushed down alike and the
    graph collapsed to 6-11-step trials; with ρ = 0.05 it reached 200-650 steps."""
    value_gradient: Literal["residual", "direct"] = "residual"
    """∂e_SARSA/∂w: ``residual`` δ·(γ∇Q_{t+1} − ∇Q_t), the true gradient (Baird & Moore's
    residual form, the one with a convergence guarantee); ``direct`` −δ∇Q_t (ordinary SARSA's
    semi-gradient). Only used when β < 1."""
    value_trace: bool = True
    """Include e_SARSA·T, the term by which the value error's gradient accounts for the policy's
    dependence on the weights (Baird & Moore). False drops it: with β = 0 and ``direct`` the rule
    is then plain Sarsa(0) over the graph's (state, choice) pairs, applied once per trial."""
    failure_reward: float = -1.0
    """The reinforcement on the failing step; 0 on every other step (as for the other value
    methods here; Barto et al. 1983's failure signal). The env's +1 per step is ignored."""
    test_policy: Literal["greedy", "stochastic"] = "greedy"
    """Greedy tests (learning off): ``greedy`` follows the most probable node and action (the
    harness's ε = 0 test); ``stochastic`` samples the graph (from a second stream)."""
    bins: Literal["centre", "uniform"] = "centre"
    """The discretisation: ``centre`` uses the edges below (unequal, finer near the centre, as
    Gomez 2008 reports for VAPS on 1b); ``uniform`` keeps each variable's number of intervals
    but spaces them equally over ±its failure limit (x, θ) or ±2× its outermost edge
    (velocities)."""
    x_edges: tuple[float, ...] = _X_EDGES
    """Interior edges of the cart position x, metres: 8 intervals, finer near the centre (Gomez
    2008: "8 unequal intervals"; the edges themselves are our choice: ±0.4, ±0.8 (Barto et
    al.'s one x threshold), ±1.6 and 0)."""
    theta_edges: tuple[float, ...] = _BARTO_THETA_DEG
    """Interior edges of the (long) pole angle θ₁, degrees: Barto, Sutton & Anderson (1983)'s
    0, ±1°, ±6°, six unequal intervals finer near the centre, exactly the count Gomez 2008
    reports for VAPS (its edges are not given). Two-pole tasks scale them to the 36° limit."""
    theta2_edges: tuple[float, ...] = tuple(3.0 * e for e in _BARTO_THETA_DEG)
    """Interior edges of the short pole's angle θ₂, degrees (two-pole tasks only; extrapolated:
    1b's θ edges scaled by the failure-angle ratio 36°/12°)."""
    x_dot_edges: tuple[float, ...] = _BARTO_X_DOT
    """Interior edges of ẋ, m/s (complete-state tasks only; extrapolated: Barto et al. 1983)."""
    theta_dot_edges: tuple[float, ...] = _BARTO_THETA_DOT_DEG
    """Interior edges of θ̇₁, degrees/s (complete-state tasks only; Barto et al. 1983)."""
    theta_dot2_edges: tuple[float, ...] = tuple(16.0 / 5.0 * e for e in _BARTO_THETA_DOT_DEG)
    """Interior edges of θ̇₂, degrees/s (task 2a only; extrapolated: θ̇₁'s scaled by 16/5, the
    env's ratio of the two poles' velocity scalings)."""

    def __post_init__(self) -> None:
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 1:
            raise ValueError(f"nodes must be an integer >= 1, got {self.nodes!r}")
        if self.action_from not in _ACTION_FROM:
            raise ValueError(
                f"action_from must be one of {', '.join(_ACTION_FROM)}, got {self.action_from!r}"
            )
        if len(self.actions) < 1:
            raise ValueError(f"actions must be a non-empty set of forces, got {self.actions}")
        bad = [a for a in self.actions if not (math.isfinite(a) and abs(a) <= _FORCE_LIMIT)]
        if bad:
            raise ValueError(f"actions must be forces in [-10, 10] N, got {bad} in {self.actions}")
        if not (self.alpha > 0.0 and math.isfinite(self.alpha)):
            raise ValueError(f"alpha must be a finite number > 0, got {self.alpha}")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {self.beta}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
        if not (self.temperature > 0.0 and math.isfinite(self.temperature)):
            raise ValueError(f"temperature must be a finite number > 0, got {self.temperature}")
        if not math.isfinite(self.baseline):
            raise ValueError(f"baseline must be finite, got {self.baseline}")
        if not 0.0 <= self.baseline_rate <= 1.0:
            raise ValueError(f"baseline_rate must be in [0, 1], got {self.baseline_rate}")
        if self.value_gradient not in _VALUE_GRADIENT:
            raise ValueError(
                f"value_gradient must be one of {', '.join(_VALUE_GRADIENT)}, "
                f"got {self.value_gradient!r}"
            )
        if not (self.failure_reward < 0.0 and math.isfinite(self.failure_reward)):
            raise ValueError(
                f"failure_reward must be a finite number < 0, got {self.failure_reward}"
            )
        if self.test_policy not in _TEST_POLICY:
            raise ValueError(
                f"test_policy must be one of {', '.join(_TEST_POLICY)}, got {self.test_policy!r}"
            )
        if self.bins not in BINS:
            raise ValueError(f"bins must be one of {', '.join(BINS)}, got {self.bins!r}")
        for name in (
            "x_edges",
            "theta_edges",
            "theta2_edges",
            "x_dot_edges",
            "theta_dot_edges",
            "theta_dot2_edges",
        ):
            e = getattr(self, name)
            if not all(math.isfinite(v) for v in e) or any(b <= a for a, b in zip(e, e[1:])):
                raise ValueError(f"{name} must be finite and strictly increasing, got {e}")


_C_1B = VAPSConfig()
_C_1A = _C_1B
_C_2A = _C_1B
_C_2B = _C_1B

#: Per-task parameters. Only 1b has a published VAPS run (Gomez 2008 Table 2, after Meuleau et
#: al. 1999), and not its parameters; 1a, 2a, 2b take 1b's column (marked as extrapolated), the
#: velocities and the second pole getting the edges documented on their fields.
PER_TASK: dict[str, VAPSConfig] = {"1a": _C_1A, "1b": _C_1B, "2a": _C_2A, "2b": _C_2B}


# ----------------------------------------------------------------------------------------------
# The discretisation: a recorded representation choice (the observation cell o_t).


@dataclass(frozen=True)
class ObservationBins:
    """A discretisation of a task's observation into cells, resolved to arrays.

    Variable i (physical units: m, rad, m/s, rad/s) falls in interval j when
    edges_i[j−1] <= v < edges_i[j]; the cell is the mixed-radix number of the intervals, the
    first variable most significant.
    """

    names: tuple[str, ...]
    edges: tuple[tuple[float, ...], ...]
    """Interior edges per variable, physical units (radians for angles)."""
    to_physical: np.ndarray
    """Factor from the env's observation to the physical value, per variable."""
    spacing: str

    @property
    def counts(self) -> tuple[int, ...]:
        return tuple(len(e) + 1 for e in self.edges)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.counts))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(flat edges, offset of each variable's edges, radix of each variable)."""
        flat = np.array([v for e in self.edges for v in e], dtype=np.float64)
        off = np.zeros(len(self.edges) + 1, dtype=np.int64)
        for i, e in enumerate(self.edges):
            off[i + 1] = off[i] + len(e)
        radix = np.ones(len(self.edges), dtype=np.int64)
        for i in range(len(self.edges) - 2, -1, -1):
            radix[i] = radix[i + 1] * self.counts[i + 1]
        return flat, off, radix

    def cell(self, obs: np.ndarray) -> int:
        """The cell of an env observation (plain numpy; the tests hold the kernel to it)."""
        phys = np.asarray(obs, dtype=float) * self.to_physical
        k = 0
        for v, e, c in zip(phys, self.edges, self.counts):
            k = k * c + int(np.searchsorted(np.array(e), v, side="right"))
        return k

    def describe(self) -> dict[str, Any]:
        return {
            "spacing": self.spacing,
            "cells": self.n_cells,
            "intervals": dict(zip(self.names, self.counts)),
            "interior_edges": {n: [round(v, 6) for v in e] for n, e in zip(self.names, self.edges)},
            "units": "m, rad, m/s, rad/s",
        }


def observation_bins(task: Task, cfg: VAPSConfig) -> ObservationBins:
    """Resolve ``cfg``'s discretisation for ``task`` (module docstring, ``VAPSConfig.bins``)."""
    rad = math.pi / 180.0
    spec = {
        "x": (cfg.x_edges, 1.0, task.track_limit),
        "x_dot": (cfg.x_dot_edges, 1.0, None),
        "theta_1": (cfg.theta_edges, rad, task.failure_angle),
        "theta_dot_1": (cfg.theta_dot_edges, rad, None),
        "theta_2": (cfg.theta2_edges, rad, task.failure_angle),
        "theta_dot_2": (cfg.theta_dot2_edges, rad, None),
    }
    names = task.observation_names
    edges = []
    for n in names:
        e, unit, limit = spec[n]
        e = tuple(v * unit for v in e)
        if cfg.bins == "uniform" and e:
            span = limit if limit is not None else 2.0 * max(abs(e[0]), abs(e[-1]))
            k = len(e) + 1
            e = tuple(-span + 2.0 * span * (j + 1) / k for j in range(k - 1))
        edges.append(e)
    return ObservationBins(
        names=names,
        edges=tuple(edges),
        to_physical=task.observation_scale.astype(np.float64).copy(),
        spacing=cfg.bins,
    )


# ----------------------------------------------------------------------------------------------
# Compiled kernel. w = [η₀ (K × N) | η (N × K × N) | ψ (N × A) or (N × K × A)], flat.


class VAPSState(NamedTuple):
    """The arrays one VAPS agent's kernels read and write (allocated once per agent)."""

    w: np.ndarray
    """All logits, flat: η₀, then η, then ψ (offsets in ``ist``)."""
    trace: np.ndarray
    """T: the running sum of ∂ ln P(u_i | x_i)/∂w over the episode (layout of ``w``)."""
    u_acc: np.ndarray
    """U: Σ_i A_{before i} · ∂ ln P(u_i | x_i)/∂w (module docstring)."""
    g_acc: np.ndarray
    """Σ_t ∂e_t/∂w at fixed history (the value error's own gradient)."""
    seen: np.ndarray
    """1 where an entry of trace/u_acc/g_acc is in ``touched``."""
    touched: np.ndarray
    """Indices of the entries the episode has written (the first ``ist[_I_TOUCHED]``)."""
    p_node: np.ndarray
    """Scratch: the last node distribution."""
    p_act: np.ndarray
    """Scratch: the last action distribution."""
    q_idx: np.ndarray
    """[η index, ψ index] of Q of the previous choice, then of the new choice."""
    forces: np.ndarray
    edges: np.ndarray
    e_off: np.ndarray
    radix: np.ndarray
    to_phys: np.ndarray
    """The discretisation's arrays (ObservationBins.arrays)."""
    stream: np.ndarray
    """The learning stream (agents.kernel_tools), seeded from the agent's rng."""
    tstream: np.ndarray
    """The stream of stochastic tests, seeded from the rng after ``stream``."""
    ist: np.ndarray
    """Integers: [node, action, cell, touched, cells K, nodes N, actions A, action_from,
    value_gradient, value_trace, test_policy, off η, off ψ, step t]."""
    hp: np.ndarray
    """Floats: [α, β, γ, τ, b, failure reward, Q_prev, A (running error sum), γ^t, ρ, b̄,
    the episode's Σ_t e_policy,t]."""


(_I_NODE, _I_ACT, _I_CELL, _I_TOUCHED, _I_K, _I_N, _I_A, _I_FROM, _I_VGRAD, _I_VTRACE,
 _I_TEST, _I_OFF_ETA, _I_OFF_PSI, _I_T) = range(14)  # fmt: skip
(_H_ALPHA, _H_BETA, _H_GAMMA, _H_TAU, _H_B, _H_FAIL, _H_QPREV, _H_ACC, _H_GT, _H_RHO, _H_BBAR,
 _H_PEP) = range(12)  # fmt: skip


@numba.njit(cache=True, inline="always")
def obs_cell(obs, to_phys, edges, e_off, radix):  # pragma: no cover - compiled
    """The cell of an observation (ObservationBins.cell)."""
    k = 0
    for i in range(obs.shape[0]):
        v = obs[i] * to_phys[i]
        j = 0
        for m in range(e_off[i], e_off[i + 1]):
            if v >= edges[m]:
                j += 1
        k += j * radix[i]
    return k


@numba.njit(cache=True, error_model="numpy", inline="always")
def _softmax(w, base, n, tau, out):  # pragma: no cover - compiled
    """out[k] = softmax(w[base:base+n] / τ)_k, shifted by the max (no overflow)."""
    m = w[base]
    for k in range(1, n):
        if w[base + k] > m:
            m = w[base + k]
    z = 0.0
    for k in range(n):
        out[k] = math.exp((w[base + k] - m) / tau)
        z += out[k]
    for k in range(n):
        out[k] /= z


@numba.njit(cache=True, inline="always")
def _draw(p, n, st):  # pragma: no cover - compiled
    """An index drawn from distribution p[:n] (inverse CDF of one uniform)."""
    u = uniform(st)
    c = 0.0
    for k in range(n - 1):
        c += p[k]
        if u < c:
            return k
    return n - 1


@numba.njit(cache=True, inline="always")
def _touch(st, idx):  # pragma: no cover - compiled
    if st.seen[idx] == 0:
        st.seen[idx] = 1
        st.touched[st.ist[_I_TOUCHED]] = idx
        st.ist[_I_TOUCHED] += 1


@numba.njit(cache=True, error_model="numpy", inline="always")
def _trace_row(st, base, n, p, k, acc, tau):  # pragma: no cover - compiled
    """Add ∂ ln softmax(w[base:base+n]/τ)_k / ∂w = (1{j=k} − p_j)/τ to T, and acc times it
    to U."""
    for j in range(n):
        g = ((1.0 if j == k else 0.0) - p[j]) / tau
        idx = base + j
        _touch(st, idx)
        st.trace[idx] += g
        st.u_acc[idx] += acc * g


@numba.njit(cache=True, error_model="numpy", inline="always")
def _choose(st, obs, learn, first):  # pragma: no cover - compiled
    """Choose u_t = (n_t, a_t) from (n_{t−1}, o_t); trace its log-likelihood when learning.
    Writes the new choice's Q indices to q_idx[2:4] and returns Q(x_t, u_t)."""
    ist, hp = st.ist, st.hp
    n_nodes, n_act, n_cells = ist[_I_N], ist[_I_A], ist[_I_K]
    tau = hp[_H_TAU]
    o = obs_cell(obs, st.to_phys, st.edges, st.e_off, st.radix)
    # the first node reads η₀[o_0]; later ones the arc from n_{t−1} labelled o_t
    arc = ist[_I_OFF_ETA] + (ist[_I_NODE] * n_cells + o) * n_nodes
    base_n = o * n_nodes if first else arc
    _softmax(st.w, base_n, n_nodes, tau, st.p_node)
    stochastic_test = ist[_I_TEST] == 1
    if learn:
        n = _draw(st.p_node, n_nodes, st.stream)
    elif stochastic_test:
        n = _draw(st.p_node, n_nodes, st.tstream)
    else:
        n = argmax(st.p_node[:n_nodes])
    if ist[_I_FROM] == 0:
        base_a = ist[_I_OFF_PSI] + n * n_act
    else:
        base_a = ist[_I_OFF_PSI] + (n * n_cells + o) * n_act
    _softmax(st.w, base_a, n_act, tau, st.p_act)
    if learn:
        a = _draw(st.p_act, n_act, st.stream)
        acc = hp[_H_ACC]
        _trace_row(st, base_n, n_nodes, st.p_node, n, acc, tau)
        _trace_row(st, base_a, n_act, st.p_act, a, acc, tau)
    elif stochastic_test:
        a = _draw(st.p_act, n_act, st.tstream)
    else:
        a = argmax(st.p_act[:n_act])
    ist[_I_NODE] = n
    ist[_I_ACT] = a
    ist[_I_CELL] = o
    st.q_idx[2] = base_n + n
    st.q_idx[3] = base_a + a
    return st.w[base_n + n] + st.w[base_a + a]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _add_grad(st, idx, v):  # pragma: no cover - compiled
    _touch(st, idx)
    st.g_acc[idx] += v


@numba.njit(cache=True, error_model="numpy", inline="always")
def _value_error(st, r, q_new, has_next):  # pragma: no cover - compiled
    """Accumulate the value error of the last transition: its gradient into g_acc and
    (1 − β)·e_SARSA into A (if value_trace)."""
    hp, ist, qi = st.hp, st.ist, st.q_idx
    wv = 1.0 - hp[_H_BETA]
    if wv == 0.0:
        return
    delta = r - hp[_H_QPREV]
    if has_next:
        delta += hp[_H_GAMMA] * q_new
    # ∂(½δ²)/∂Q_prev = −δ; residual: ∂/∂Q_new = γδ
    _add_grad(st, qi[0], -wv * delta)
    _add_grad(st, qi[1], -wv * delta)
    if has_next and ist[_I_VGRAD] == 0:
        _add_grad(st, qi[2], wv * hp[_H_GAMMA] * delta)
        _add_grad(st, qi[3], wv * hp[_H_GAMMA] * delta)
    if ist[_I_VTRACE] == 1:
        hp[_H_ACC] += wv * 0.5 * delta * delta


@numba.njit(cache=True, error_model="numpy", inline="always")
def _policy_error(st, r):  # pragma: no cover - compiled
    """Accumulate β·e_policy = β(b − γ^t r_{t+1}) of the last transition into A."""
    hp = st.hp
    e = hp[_H_B] - hp[_H_GT] * r
    hp[_H_ACC] += hp[_H_BETA] * e
    hp[_H_PEP] += e


@numba.njit(cache=True, error_model="numpy", inline="always")
def _apply(st):  # pragma: no cover - compiled
    """The episode's update w ← w − α (g + (A − β b̄)·T − U) on the entries it touched; clear,
    and move the trial baseline b̄ toward this trial's policy error."""
    hp, ist = st.hp, st.ist
    alpha, acc = hp[_H_ALPHA], hp[_H_ACC] - hp[_H_BETA] * hp[_H_BBAR]
    for i in range(ist[_I_TOUCHED]):
        idx = st.touched[i]
        st.w[idx] -= alpha * (st.g_acc[idx] + acc * st.trace[idx] - st.u_acc[idx])
        st.trace[idx] = 0.0
        st.u_acc[idx] = 0.0
        st.g_acc[idx] = 0.0
        st.seen[idx] = 0
    ist[_I_TOUCHED] = 0
    hp[_H_ACC] = 0.0
    hp[_H_BBAR] += hp[_H_RHO] * (hp[_H_PEP] - hp[_H_BBAR])
    hp[_H_PEP] = 0.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _shift(st, q_new):  # pragma: no cover - compiled
    st.q_idx[0] = st.q_idx[2]
    st.q_idx[1] = st.q_idx[3]
    st.hp[_H_QPREV] = q_new
    st.ist[_I_T] += 1
    st.hp[_H_GT] *= st.hp[_H_GAMMA]


@numba.njit(cache=True, error_model="numpy", _nrt=False)
def _begin(st, obs, learn):  # pragma: no cover - compiled
    """Start an episode: t = 0, choose (n_0, a_0) from η₀[o_0] and ψ."""
    st.ist[_I_T] = 0
    st.hp[_H_GT] = 1.0
    q = _choose(st, obs, learn, True)
    st.q_idx[0] = st.q_idx[2]
    st.q_idx[1] = st.q_idx[3]
    st.hp[_H_QPREV] = q
    return st.forces[st.ist[_I_ACT]]


@numba.njit(cache=True, error_model="numpy", _nrt=False)
def _step(st, obs, learn):  # pragma: no cover - compiled
    """A surviving transition (reinforcement 0), then the next choice; returns its force."""
    if learn:
        _policy_error(st, 0.0)
    q = _choose(st, obs, learn, False)
    if learn:
        _value_error(st, 0.0, q, True)
    _shift(st, q)
    return st.forces[st.ist[_I_ACT]]


@numba.njit(cache=True, error_model="numpy", _nrt=False)
def _end(st, obs, learn, terminated):  # pragma: no cover - compiled
    """The episode's last transition (failure, or the trial cap), then its update."""
    if not learn:
        return
    r = st.hp[_H_FAIL] if terminated else 0.0
    _policy_error(st, r)
    if terminated:
        _value_error(st, r, 0.0, False)
    else:  # the trial cap: bootstrap from the choice the policy would make (traced)
        q = _choose(st, obs, True, False)
        _value_error(st, r, q, True)
    _apply(st)


@numba.njit(cache=True, error_model="numpy")
def _run(
    st, learn, act, n, states, p, limits, obs_index, obs_scale, obs_bound, obs, force, k, stage
):  # pragma: no cover - compiled
    """The whole-episode door's loop (``study.fastloop.steps``) with this kernel as constants."""
    return steps(
        _step, _end, st, learn, act, n, states, p, limits, obs_index, obs_scale, obs_bound, obs,
        force, k, stage,
    )  # fmt: skip


#: The kernel every door calls: (begin, step, end) over a VAPSState, and its own loop.
KERNEL = EpisodeKernel(_begin, _step, _end, _run)


# ----------------------------------------------------------------------------------------------


class VAPSAgent:
    """VAPS over a policy graph on one task (see the module docstring)."""

    def __init__(self, task: Task, config: VAPSConfig, rng: np.random.Generator) -> None:
        lim = task.params.force_max
        if any(abs(a) > lim for a in config.actions):
            raise ValueError(f"actions {config.actions} exceed task {task.code}'s ±{lim:g} N")
        self.task = task
        self.config = config
        self.rng = rng
        self.bins = observation_bins(task, config)
        k, n, a = self.bins.n_cells, config.nodes, len(config.actions)
        psi_rows = n if config.action_from == "node" else n * k
        off_eta = k * n
        off_psi = off_eta + n * k * n
        size = off_psi + psi_rows * a
        edges, e_off, radix = self.bins.arrays()
        self.state = VAPSState(
            w=np.zeros(size),  # uniform graph: every node and action equally likely
            trace=np.zeros(size),
            u_acc=np.zeros(size),
            g_acc=np.zeros(size),
            seen=np.zeros(size, dtype=np.uint8),
            touched=np.zeros(size, dtype=np.int64),
            p_node=np.zeros(n),
            p_act=np.zeros(a),
            q_idx=np.zeros(4, dtype=np.int64),
            forces=np.array(config.actions, dtype=np.float64),
            edges=edges,
            e_off=e_off,
            radix=radix,
            to_phys=self.bins.to_physical.copy(),
            stream=new_stream(rng),
            tstream=new_stream(rng),
            ist=np.array(
                [
                    0,
                    0,
                    0,
                    0,
                    k,
                    n,
                    a,
                    _ACTION_FROM[config.action_from],
                    _VALUE_GRADIENT[config.value_gradient],
                    1 if config.value_trace else 0,
                    _TEST_POLICY[config.test_policy],
                    off_eta,
                    off_psi,
                    0,
                ],
                dtype=np.int64,
            ),
            hp=np.array(
                [
                    config.alpha,
                    config.beta,
                    config.gamma,
                    config.temperature,
                    config.baseline,
                    config.failure_reward,
                    0.0,
                    0.0,
                    1.0,
                    config.baseline_rate,
                    0.0,
                    0.0,
                ]
            ),
        )
        self.kernel = KERNEL
        self._learn = False
        self._active = False

    # Named views of the graph, for tests and inspection.
    @property
    def n_cells(self) -> int:
        return int(self.state.ist[_I_K])

    @property
    def eta0(self) -> np.ndarray:
        """η₀[o, n]: logits of the first node given the first observation (a view)."""
        k, n = self.n_cells, self.config.nodes
        return self.state.w[: k * n].reshape(k, n)

    @property
    def eta(self) -> np.ndarray:
        """η[n, o, n']: logits of the arc from node n labelled o to node n' (a view)."""
        k, n = self.n_cells, self.config.nodes
        off = int(self.state.ist[_I_OFF_ETA])
        return self.state.w[off : off + n * k * n].reshape(n, k, n)

    @property
    def psi(self) -> np.ndarray:
        """ψ[n, a] (or ψ[n, o, a]): logits of the action at a node (a view)."""
        n, a = self.config.nodes, len(self.config.actions)
        off = int(self.state.ist[_I_OFF_PSI])
        shape = (n, a) if self.config.action_from == "node" else (n, self.n_cells, a)
        return self.state.w[off:].reshape(shape)

    def _softmax(self, z: np.ndarray) -> np.ndarray:
        z = z / self.config.temperature
        e = np.exp(z - z.max(axis=-1, keepdims=True))
        return e / e.sum(axis=-1, keepdims=True)

    def node_probabilities(self) -> np.ndarray:
        """P(n' | n, o) for every node and observation cell, shape (N, K, N)."""
        return self._softmax(self.eta)

    def first_node_probabilities(self) -> np.ndarray:
        """P(n_0 | o_0), shape (K, N)."""
        return self._softmax(self.eta0)

    def action_probabilities(self) -> np.ndarray:
        """P(a | n) (shape (N, A)) or P(a | n, o) (shape (N, K, A))."""
        return self._softmax(self.psi)

    @property
    def node(self) -> int:
        """The current node n_t."""
        return int(self.state.ist[_I_NODE])

    @property
    def action_index(self) -> int:
        """Index into ``config.actions`` of the action last chosen."""
        return int(self.state.ist[_I_ACT])

    @property
    def cell(self) -> int:
        """The observation cell o_t last read."""
        return int(self.state.ist[_I_CELL])

    def describe(self) -> dict[str, Any]:
        """What the run's provenance records about the agent's discretisation and graph."""
        return {
            "observation_bins": self.bins.describe(),
            "nodes": self.config.nodes,
            "action_from": self.config.action_from,
            "parameters": int(self.state.w.shape[0]),
            "update": "once per episode: w -= alpha * (sum_t de_t/dw + sum_t e_t T_t)",
        }

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray:
        self._learn = bool(learn)
        self._active = True
        return np.array([_begin(self.state, np.asarray(obs, dtype=np.float64), self._learn)])

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray:
        if not self._active:
            raise RuntimeError("step() before begin_episode()")
        return np.array([_step(self.state, np.asarray(obs, dtype=np.float64), self._learn)])

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None:
        if not self._active:
            raise RuntimeError("end_episode() before begin_episode()")
        self._active = False
        _end(self.state, np.asarray(obs, dtype=np.float64), self._learn, bool(terminated))


_EXTRAPOLATED = (
    "no published VAPS parameters (Gomez 2008 reports one 1b run, after Meuleau et al. 1999): "
    "1b's column; x and theta binned as on 1b"
)


@register(
    "vaps",
    config=VAPSConfig,
    per_task=PER_TASK,
    summary="VAPS (Baird & Moore 1999) over a finite policy graph (Meuleau et al. 1999), "
    "8 nodes, +-10 N, x/theta in 8/6 unequal intervals",
    extrapolated={
        "1a": _EXTRAPOLATED + "; xdot and thetadot in Barto et al. (1983)'s 3 intervals",
        "2a": _EXTRAPOLATED + "; theta_2 edges scaled to 36 deg, velocities in 3 intervals",
        "2b": _EXTRAPOLATED + "; theta_2 edges scaled to 36 deg",
    },
    paper_table=True,
)
def make(task: Task, config: VAPSConfig, rng: np.random.Generator) -> VAPSAgent:
    return VAPSAgent(task, config, rng)
