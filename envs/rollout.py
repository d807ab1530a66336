"""Whole episodes in compiled code, for policies given as arrays (network weights).

Methods that evaluate many episodes — neuroevolution populations, 625-start generalization tests,
100,000-step success tests — should not pay a Python call per time step. Here a policy is a small
neural network given as a flat weight vector and a :class:`NetworkShape`; :func:`rollout_networks`
runs a batch of them from a batch of start states, each for a whole episode, in one compiled call.

The per-step work is ``envs._kernels.decide`` and ``observe_into``: the very functions the
gymnasium environment's ``step`` calls, so the two paths agree step for step (``tests/test_rollout``
checks it against ``gymnasium.make``).

Network (one hidden layer, optional recurrence and direct input→output connections)::

    h_t = tanh(W_ih · o_t + W_hh · h_{t−1} + b_h)       (W_hh only if recurrent; h_0 = 0)
    y_t = W_ho · h_t + W_io · o_t + b_o                 (W_io only if direct)
    F_t = force_max · tanh(y_t)                         newtons, so always a valid action

where o_t is the task's scaled observation. Weight vector order: W_ih (row-major, H×I), W_hh
(H×H), b_h (H), W_ho (H), W_io (I), b_o (1), each block present only if its switch is on.

A second kind, :class:`DenseShape`, holds networks of any topology (NEAT's, ``agents.neat_agent``)
as a dense matrix with zeros: N non-input nodes, node 0 the output, nodes 1..N−1 hidden, each
a sigmoid of slope 4.9 (Stanley & Miikkulainen 2002) gated by g_j ∈ {0, 1}::

    v_j = g_j · σ(b_j + Σ_i W_j,i o_t,i + Σ_k W_j,I+k v_k),   σ(z) = 1 / (1 + e^(−4.9 z))
    F_t = force_max · (2 v_0 − 1)

``recurrent=True``: every v_k on the right is the previous step's (v = 0 at the episode start),
all nodes updated together — neat-python's ``RecurrentNetwork``. ``recurrent=False``: the hidden
nodes are computed in their stored order, then the output, each from the values already computed
this step — neat-python's ``FeedForwardNetwork`` when the hidden nodes are stored in a topological
order. Weight vector order: W (row-major, N × (I + N)), b (N), g (N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from envs import _kernels
from envs.physics import P_FORCE_MAX, _advance_into, _clamp_force
from envs.tasks import Task

__all__ = [
    "DenseShape",
    "NetworkShape",
    "NetworkPolicy",
    "RolloutResult",
    "Shape",
    "Trajectory",
    "rollout_networks",
    "trajectory",
]

# Layout vector read by the kernels. _L_HID is also the size of the per-lane state the kernels
# keep (hidden units, or a dense network's nodes); _L_KIND picks the forward pass.
_L_IN, _L_HID, _L_REC, _L_DIRECT, _L_BIAS, _L_KIND = range(6)
_KIND_LAYERED, _KIND_DENSE = 0, 1

#: The slope of the dense networks' sigmoid, σ(z) = 1/(1 + exp(−4.9 z)) (Stanley & Miikkulainen
#: 2002, section 4: "a modified sigmoidal transfer function"), and the clamp of its argument
#: (neat-python's own sigmoid clamps 5z to ±60 the same way).
DENSE_SLOPE = 4.9
DENSE_CLAMP = 60.0


@dataclass(frozen=True)
class NetworkShape:
    """The architecture of an array policy (see the module docstring for the equations)."""

    n_inputs: int
    """I: the task's observation size (``len(env.observation_space.low)``)."""
    n_hidden: int = 0
    """H: hidden tanh units (0: a linear policy through the direct connections)."""
    recurrent: bool = False
    """Whether hidden units see their own previous activations (needed on 1b and 2b)."""
    direct: bool = True
    """Whether inputs also connect straight to the output."""
    bias: bool = True

    def __post_init__(self) -> None:
        if self.n_inputs < 1 or self.n_hidden < 0:
            raise ValueError(f"need n_inputs >= 1 and n_hidden >= 0, got {self}")
        if self.n_hidden == 0 and not self.direct:
            raise ValueError("a network with no hidden units needs direct=True to have any input")
        if self.n_hidden == 0 and self.recurrent:
            raise ValueError("recurrent=True needs at least one hidden unit")

    @classmethod
    def for_task(cls, task: Task, **kwargs: int | bool) -> NetworkShape:
        return cls(n_inputs=len(task.observed_indices), **kwargs)  # type: ignore[arg-type]

    @property
    def n_weights(self) -> int:
        i, h, b = self.n_inputs, self.n_hidden, int(self.bias)
        return h * i + (h * h if self.recurrent else 0) + h * b + h + (i if self.direct else 0) + b

    def layout(self) -> np.ndarray:
        return np.array(
            [
                self.n_inputs,
                self.n_hidden,
                int(self.recurrent),
                int(self.direct),
                int(self.bias),
                _KIND_LAYERED,
            ],
            dtype=np.int64,
        )


@dataclass(frozen=True)
class DenseShape:
    """A network of any topology as a dense matrix (see the module docstring for the equations).

    Node 0 is the output, nodes 1..``n_nodes``−1 hidden; absent connections are zero weights.
    A batch of networks shares one shape, so smaller networks are padded with nodes whose
    weights are all zero (they never reach the output).
    """

    n_inputs: int
    """I: the task's observation size."""
    n_nodes: int = 1
    """N: non-input nodes, the output first (at least 1)."""
    recurrent: bool = True
    """True: all nodes from the previous step's values (neat-python's RecurrentNetwork); False:
    hidden nodes in stored (topological) order, then the output (its FeedForwardNetwork)."""

    def __post_init__(self) -> None:
        if self.n_inputs < 1 or self.n_nodes < 1:
            raise ValueError(f"need n_inputs >= 1 and n_nodes >= 1, got {self}")

    @classmethod
    def for_task(cls, task: Task, **kwargs: int | bool) -> DenseShape:
        return cls(n_inputs=len(task.observed_indices), **kwargs)  # type: ignore[arg-type]

    @property
    def n_weights(self) -> int:
        n = self.n_nodes
        return n * (self.n_inputs + n) + 2 * n

    def layout(self) -> np.ndarray:
        return np.array(
            [self.n_inputs, self.n_nodes, int(self.recurrent), 0, 1, _KIND_DENSE], dtype=np.int64
        )

    def pack(self, matrix: np.ndarray, bias: np.ndarray, gate: np.ndarray) -> np.ndarray:
        """The weight vector of W (N, I + N), b (N) and g (N)."""
        n, i = self.n_nodes, self.n_inputs
        w = np.asarray(matrix, dtype=np.float64)
        if w.shape != (n, i + n) or np.shape(bias) != (n,) or np.shape(gate) != (n,):
            raise ValueError(
                f"{self} needs W of shape {(n, i + n)}, b and g of shape {(n,)}; got "
                f"{w.shape}, {np.shape(bias)}, {np.shape(gate)}"
            )
        return np.concatenate([w.ravel(), np.asarray(bias, float), np.asarray(gate, float)])


#: Either kind of array policy.
Shape = NetworkShape | DenseShape


@numba.njit(cache=True, error_model="numpy")
def _dense_sigmoid(z):  # pragma: no cover - compiled
    z = max(-DENSE_CLAMP, min(DENSE_CLAMP, DENSE_SLOPE * z))
    return 1.0 / (1.0 + math.exp(-z))


@numba.njit(cache=True, error_model="numpy")
def _dense_force(w, b, layout, obs, lane, h, h_new, force_max):  # pragma: no cover - compiled
    """Forward pass of dense network ``w[b]`` on ``obs[lane]``; ``h[lane]`` holds node values."""
    n_in = layout[_L_IN]
    n = layout[_L_HID]
    if layout[_L_REC] != 0:  # synchronous: every node from the previous step's values
        for j in range(n):
            h_new[j] = _dense_node(w, b, j, n_in, n, obs, lane, h)
        for j in range(n):
            h[lane, j] = h_new[j]
    else:  # in order: hidden nodes 1..n-1, then the output 0, each from values already computed
        for jj in range(n):
            j = jj + 1 if jj < n - 1 else 0
            h[lane, j] = _dense_node(w, b, j, n_in, n, obs, lane, h)
    return force_max * (2.0 * h[lane, 0] - 1.0)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _dense_node(w, b, j, n_in, n, obs, lane, h):  # pragma: no cover - compiled
    """Node j's new value: gate · σ(bias + inputs · row + current node values · row)."""
    stride = n_in + n
    row = j * stride
    acc = 0.0
    for i in range(n_in):
        acc += w[b, row + i] * obs[lane, i]
    for k in range(n):
        acc += w[b, row + n_in + k] * h[lane, k]
    return w[b, n * stride + n + j] * _dense_sigmoid(w[b, n * stride + j] + acc)


@numba.njit(cache=True, error_model="numpy")
def _net_force(w, b, layout, obs, lane, h, h_new, force_max):  # pragma: no cover - compiled
    """Forward pass of network ``w[b]`` on ``obs[lane]``; updates ``h[lane]`` in place."""
    if layout[_L_KIND] == _KIND_DENSE:
        return _dense_force(w, b, layout, obs, lane, h, h_new, force_max)
    n_in = layout[_L_IN]
    n_hid = layout[_L_HID]
    bias = layout[_L_BIAS] != 0
    k = 0
    for j in range(n_hid):
        acc = 0.0
        for i in range(n_in):
            acc += w[b, k + j * n_in + i] * obs[lane, i]
        h_new[j] = acc
    k += n_hid * n_in
    if layout[_L_REC] != 0:
        for j in range(n_hid):
            acc = 0.0
            for i in range(n_hid):
                acc += w[b, k + j * n_hid + i] * h[lane, i]
            h_new[j] += acc
        k += n_hid * n_hid
    if bias:
        for j in range(n_hid):
            h_new[j] += w[b, k + j]
        k += n_hid
    y = 0.0
    for j in range(n_hid):
        h[lane, j] = math.tanh(h_new[j])
        y += w[b, k + j] * h[lane, j]
    k += n_hid
    if layout[_L_DIRECT] != 0:
        for i in range(n_in):
            y += w[b, k + i] * obs[lane, i]
        k += n_in
    if bias:
        y += w[b, k]
    return force_max * math.tanh(y)


@numba.njit(cache=True, error_model="numpy")
def _rollout_batch(
    weights,
    layout,
    starts,
    max_steps,
    p,
    limits,
    obs_index,
    obs_scale,
    obs_bound,
    tail,
    max_lanes,
    steps_out,
    tail_out,
    status_out,
    rec_states,
    rec_forces,
):  # pragma: no cover - compiled
    """Every (network, start) pair for one episode, ``max_lanes`` episodes advanced together.

    Writes per pair: time steps survived, Σ(|x|+|ẋ|+|θ1|+|θ̇1|) over the last ``tail`` surviving
    steps, and the status (OK: survived ``max_steps``; FAILED; BAD_*: the network produced NaN).
    With a single pair and non-empty ``rec_*`` arrays, every state and force is recorded too.
    """
    n_starts = starts.shape[0]
    dim = starts.shape[1]
    n_jobs = weights.shape[0] * n_starts
    n_lanes = min(max_lanes, n_jobs)
    record = rec_forces.shape[0] > 0
    force_max = p[P_FORCE_MAX]
    n_tail = max(tail, 1)
    states = np.empty((n_lanes, dim))
    force = np.empty(n_lanes)
    k = np.empty((4, n_lanes, dim))
    stage = np.empty((n_lanes, dim))
    obs = np.empty((n_lanes, obs_index.shape[0]))
    n_hid = max(layout[_L_HID], 1)
    h = np.zeros((n_lanes, n_hid))
    h_new = np.empty(n_hid)
    ring = np.zeros((n_lanes, n_tail))
    t = np.zeros(n_lanes, dtype=np.int64)
    job = np.zeros(n_lanes, dtype=np.int64)
    code = np.zeros(n_lanes, dtype=np.int64)
    next_job = 0
    for lane in range(n_lanes):
        _start_lane(
            lane, next_job, starts, states, h, ring, t, job, obs, obs_index, obs_scale, obs_bound
        )
        next_job += 1
    if record:
        rec_states[0, :] = states[0]
    active = n_lanes
    while active > 0:
        for lane in range(active):
            f = _net_force(weights, job[lane] // n_starts, layout, obs, lane, h, h_new, force_max)
            c = _kernels.check_force(f, p)
            code[lane] = c
            force[lane] = _clamp_force(f, p) if c == _kernels.OK else 0.0
            if record:
                rec_forces[t[lane]] = f
        _advance_into(states, force, active, p, k, stage)
        lane = 0
        while lane < active:
            c = code[lane]
            if record:
                rec_states[t[lane] + 1, :] = states[lane]
            done = c < 0
            if not done:
                if _kernels.failed(states, lane, p, limits):
                    c = _kernels.FAILED
                    done = True
                else:
                    ring[lane, t[lane] % n_tail] = (
                        abs(states[lane, 0])
                        + abs(states[lane, 1])
                        + abs(states[lane, 2])
                        + abs(states[lane, 3])
                    )
                    t[lane] += 1
                    if t[lane] >= max_steps:
                        done = True
                    else:
                        _kernels.observe_into(states, lane, obs_index, obs_scale, obs_bound, obs)
            if not done:
                lane += 1
                continue
            b = job[lane] // n_starts
            s = job[lane] % n_starts
            steps_out[b, s] = t[lane]
            acc = 0.0
            if tail > 0:
                for i in range(min(t[lane], n_tail)):
                    acc += ring[lane, i]
            tail_out[b, s] = acc
            status_out[b, s] = c
            if next_job < n_jobs:
                _start_lane(
                    lane,
                    next_job,
                    starts,
                    states,
                    h,
                    ring,
                    t,
                    job,
                    obs,
                    obs_index,
                    obs_scale,
                    obs_bound,
                )
                next_job += 1
                lane += 1
            else:  # no work left: move the last active lane into this slot and look at it again
                active -= 1
                if lane < active:
                    states[lane, :] = states[active]
                    obs[lane, :] = obs[active]
                    h[lane, :] = h[active]
                    ring[lane, :] = ring[active]
                    t[lane] = t[active]
                    job[lane] = job[active]
                    code[lane] = code[active]


@numba.njit(cache=True, error_model="numpy")
def _start_lane(
    lane, j, starts, states, h, ring, t, job, obs, obs_index, obs_scale, obs_bound
):  # pragma: no cover - compiled
    states[lane, :] = starts[j % starts.shape[0]]
    h[lane, :] = 0.0
    ring[lane, :] = 0.0
    t[lane] = 0
    job[lane] = j
    _kernels.observe_into(states, lane, obs_index, obs_scale, obs_bound, obs)


@dataclass(frozen=True)
class RolloutResult:
    """Outcome of a batch of episodes: arrays indexed [network, start]."""

    steps: np.ndarray
    """Time steps survived (the failing step not counted); == max_steps means no failure."""
    tail_sum: np.ndarray
    """Σ (|x|+|ẋ|+|θ₁|+|θ̇₁|) over the last ``tail`` surviving steps (for the damping fitness)."""
    max_steps: int

    @property
    def balanced(self) -> np.ndarray:
        """Whether each episode survived all ``max_steps`` steps."""
        return self.steps >= self.max_steps


@dataclass(frozen=True)
class Trajectory:
    states: np.ndarray
    """(steps + 1 [+ 1 on failure], d): the start state then the state after every step."""
    forces: np.ndarray
    """The force each step applied (before the minimum-magnitude rule)."""
    steps: int
    """Time steps survived."""
    failed: bool


def _weights_2d(shape: Shape, weights: np.ndarray) -> np.ndarray:
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.ndim == 1:
        w = w[None, :]
    if w.ndim != 2 or w.shape[1] != shape.n_weights:
        raise ValueError(
            f"weights of shape {np.shape(weights)} do not fit {shape}: expected "
            f"({shape.n_weights},) or (batch, {shape.n_weights})"
        )
    return w


def _starts_2d(task: Task, starts: np.ndarray | None) -> np.ndarray:
    if starts is None:
        return task.initial_state()[None, :]
    s = np.ascontiguousarray(starts, dtype=np.float64)
    if s.ndim == 1:
        s = s[None, :]
    if s.ndim != 2 or s.shape[1] != task.state_dim:
        raise ValueError(
            f"start states of shape {np.shape(starts)} do not fit task {task.code}: expected "
            f"({task.state_dim},) or (n, {task.state_dim})"
        )
    if not np.all(np.isfinite(s)):
        raise ValueError("start states contain non-finite values")
    for i, row in enumerate(s):
        if task.failed(row):
            raise ValueError(f"start state {i} {row.tolist()} is already beyond the failure limits")
    return s


def _check_max_steps(max_steps: int) -> int:
    if int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    return int(max_steps)


#: Episodes advanced together by the compiled rollout (their dependency chains overlap; see
#: ``benchmarks/bench_envs.py`` for the measured effect).
LANES = 8


def _run(
    task: Task,
    shape: Shape,
    w: np.ndarray,
    s: np.ndarray,
    max_steps: int,
    tail: int,
    lanes: int,
    rec_states: np.ndarray,
    rec_forces: np.ndarray,
):
    a = _kernels.TaskArrays(task)
    steps = np.empty((w.shape[0], s.shape[0]), dtype=np.int64)
    tails = np.empty((w.shape[0], s.shape[0]))
    status = np.empty((w.shape[0], s.shape[0]), dtype=np.int64)
    _rollout_batch(
        w,
        shape.layout(),
        s,
        max_steps,
        a.p,
        a.limits,
        a.obs_index,
        a.obs_scale,
        a.obs_bound,
        int(tail),
        int(lanes),
        steps,
        tails,
        status,
        rec_states,
        rec_forces,
    )
    bad = np.argwhere(status < 0)
    if bad.size:
        b, st = bad[0]
        raise ValueError(
            f"network {b} produced a non-finite force from start {st}: check its weights"
        )
    return steps, tails, status


def _check_inputs(task: Task, shape: Shape) -> None:
    if shape.n_inputs != len(task.observed_indices):
        raise ValueError(
            f"{shape} takes {shape.n_inputs} inputs but task {task.code} observes "
            f"{len(task.observed_indices)}"
        )


def rollout_networks(
    task: Task,
    shape: Shape,
    weights: np.ndarray,
    starts: np.ndarray | None = None,
    max_steps: int = 100_000,
    tail: int = 100,
    lanes: int = LANES,
) -> RolloutResult:
    """Run every network in ``weights`` (B, W) from every start in ``starts`` (S, d) once.

    ``starts`` defaults to the task's standard start state. Each episode ends at failure or after
    ``max_steps`` steps. Cost: one compiled call for all B × S episodes; ``lanes`` of them are
    advanced together (the results do not depend on it).
    """
    _check_inputs(task, shape)
    w = _weights_2d(shape, weights)
    s = _starts_2d(task, starts)
    max_steps = _check_max_steps(max_steps)
    if lanes < 1:
        raise ValueError(f"lanes must be at least 1, got {lanes}")
    empty = np.empty((0, task.state_dim))
    steps, tails, _ = _run(task, shape, w, s, max_steps, tail, lanes, empty, np.empty(0))
    return RolloutResult(steps=steps, tail_sum=tails, max_steps=max_steps)


def trajectory(
    task: Task,
    shape: Shape,
    weights: np.ndarray,
    start: np.ndarray | None = None,
    max_steps: int = 1_000,
) -> Trajectory:
    """One episode of one network, recording every state and force (for tests and plots)."""
    _check_inputs(task, shape)
    w = _weights_2d(shape, weights)
    if w.shape[0] != 1:
        raise ValueError("trajectory() takes the weights of one network")
    s = _starts_2d(task, start)[:1]
    max_steps = _check_max_steps(max_steps)
    rec_states = np.full((max_steps + 1, task.state_dim), np.nan)
    rec_forces = np.full(max_steps, np.nan)
    steps, _, status = _run(task, shape, w, s, max_steps, 0, 1, rec_states, rec_forces)
    n = int(steps[0, 0])
    failed = bool(status[0, 0] == _kernels.FAILED)
    taken = n + int(failed)
    return Trajectory(rec_states[: taken + 1], rec_forces[:taken], n, failed)


class NetworkPolicy:
    """A network as a step-by-step policy for a gymnasium env (same compiled forward pass).

    ``policy.reset()`` at each episode start clears the recurrent state; ``policy(obs)`` returns the
    action array. Pass it to ``envs.evaluation`` functions to get their compiled fast path.
    """

    def __init__(self, shape: Shape, weights: np.ndarray, force_max: float = 10.0) -> None:
        self.shape = shape
        self.weights = _weights_2d(shape, weights)[0]
        self.force_max = float(force_max)
        self._w = self.weights[None, :]
        self._layout = shape.layout()
        n = max(int(self._layout[_L_HID]), 1)
        self._h = np.zeros((1, n))
        self._h_new = np.empty(n)

    def reset(self) -> None:
        self._h[:] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        f = _net_force(self._w, 0, self._layout, o, 0, self._h, self._h_new, self.force_max)
        return np.array([f])
