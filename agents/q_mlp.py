"""Q-MLP: Q-learning with a multilayer perceptron over state–action pairs (Gomez et al. 2008).

The Q-learning baseline of Gomez, Schmidhuber & Miikkulainen, *Accelerated Neural Evolution through
Cooperatively Coevolved Synapses*, JMLR 9 (2008), section 5 and Appendix B (benchmark.md section 4;
the reproduced paper's Appendix B.5): Q-learning (Watkins & Dayan 1992) whose Q function is a
multilayer perceptron trained by backpropagation, mapping one state–action pair to one output.

Network (one hidden layer of H units, linear output)::

    z         = [s, a / action_scale]                  s: the input state (below), a: force in N
    h_j       = f(Σ_i W1[j, i] z_i + b1[j])            f = tanh (default) or the logistic
    Q(s, a)   = Σ_j w2[j] h_j + b2

Input state ``s``: the env's scaled observation o_t; with a delay window of depth 1 (tasks 1b, 2b:
"the immediately previous cart position, pole angle, and action", after Lin & Mitchell 1992) also
o_{t−1} and a_{t−1} / action_scale, so on 1b ``z = (x, θ, x_{t−1}, θ_{t−1}, a_{t−1}, a)``. Depth k
appends (o_{t−j}, a_{t−j}) for j = 1..k. At an episode start every "previous" observation is the
current one and every previous action is 0.

Acting: the greedy action is a one-step search over the discrete action set (26 forces,
±{0.1, 0.25, 0.5, 1, 2, ..., 10} N); ε-greedy exploration picks uniformly among all actions.

Learning, Watkins's Q(λ) with weight-space accumulating traces (Sutton & Barto 1998, section 7.6
and Fig. 8.9), one update per time step::

    e  ← γλ e + ∇_w Q(s_t, a_t)                       (e = 0 at each episode start)
    δ  = r_{t+1} + γ max_a Q(s_{t+1}, a) − Q(s_t, a_t)   (δ = r_{t+1} − Q(s_t, a_t) on failure)
    w  ← w + α δ e
    e  ← 0 if a_{t+1} is exploratory (Q(s_{t+1}, a_{t+1}) < max_a Q(s_{t+1}, a))

With λ = 0 (every published column) this is one-step Q-learning by backpropagation of the TD error.
Q(s_{t+1}, ·) and the choice of a_{t+1} use the weights before the update. The reinforcement is
``failure_reward`` on the failing step and 0 on every other step; the env's own +1 reward is
ignored. On the trial cap (``end_episode(..., terminated=False)``) the update bootstraps from the
final observation.

The per-step work (26 forward passes, one backward pass, the trace and weight updates) is in the
compiled functions below, over arrays allocated once per agent. Randomness comes only from the
``rng`` handed to :func:`make`: weights are drawn from it, and exploration reads uniforms it
draws in blocks. A step that cannot explore (ε = 0, or a greedy test) reads none, so interleaving
greedy tests does not change the learning run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numba
import numpy as np

from envs.tasks import Task
from study.registry import register

__all__ = ["ACTIONS", "PER_TASK", "QMLPAgent", "QMLPConfig", "make"]

_MAGNITUDES = (0.1, 0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)
#: The 26 forces of Gomez et al. (2008) Appendix B, newtons: ±{0.1, 0.25, 0.5, 1, 2, ..., 10}.
ACTIONS: tuple[float, ...] = tuple(-m for m in reversed(_MAGNITUDES)) + _MAGNITUDES

_ACTIVATIONS = {"tanh": 0, "logistic": 1}
_FORCE_LIMIT = 10.0


@dataclass(frozen=True)
class QMLPConfig:
    """Parameters of Q-MLP. Defaults: task 1a's column of Gomez et al. (2008) Appendix B."""

    epsilon: float = 0.1
    """ε-greedy exploration: the probability of a uniformly random action (App. B: 0.1 on 1a/1b,
    0.05 on 2a)."""
    alpha: float = 0.4
    """α, the learning rate: w ← w + α δ e (App. B: 0.4 on 1a/1b, 0.2 on 2a). One rate for every
    weight, as App. B gives one α."""
    gamma: float = 0.9
    """γ, the discount (App. B: 0.9 on every task)."""
    lam: float = 0.0
    """λ of Watkins's Q(λ): weight-space eligibility traces decayed by γλ, cut to zero after an
    exploratory action (App. B: 0 on every task, which is one-step Q-learning)."""
    hidden: int = 10
    """Hidden units of the MLP (App. B: 10)."""
    actions: tuple[float, ...] = ACTIONS
    """The discrete forces (N) searched for the greedy action (App. B: the 26 forces
    ±{0.1, 0.25, 0.5, 1, 2, ..., 10})."""
    delay_window: int = 0
    """Depth of the delay window: previous observations and actions appended to the input (Gomez
    2008: depth 1 on 1b, 'x_{t−1}, θ_{t−1}, a_{t−1}', after Lin & Mitchell 1992; 0 on the Markov
    tasks 1a/2a)."""
    action_scale: float = 10.0
    """The action input unit is force / action_scale (the brief: 1/10, so that it spans [−1, 1]
    like the scaled observations)."""
    activation: Literal["tanh", "logistic"] = "tanh"
    """Hidden-unit squashing function; not stated by Gomez 2008. tanh by default: it is zero-centred
    like the inputs (Lin 1992's Q-nets used the symmetric sigmoid 1/(1+e^−x) − ½ = ½ tanh(x/2),
    the same shape), which conditions plain backprop better than the [0, 1] logistic."""
    init_scale: float = 0.1
    """Every weight and bias starts uniform in [−init_scale, init_scale] (not stated by Gomez
    2008). Small weights keep the hidden units in their near-linear range and start Q near 0,
    the top of the reachable range [failure_reward, 0]: optimistic, so untried actions get tried.
    Drawn from the agent's rng only."""
    failure_reward: float = -1.0
    """The reinforcement on the failing step; every other step gets 0 (not stated by Gomez 2008;
    the usual failure signal of pole-balancing value-function work, e.g. Barto, Sutton & Anderson
    1983, Anderson 1989). The env's +1 per step is ignored."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")
        if not (self.alpha > 0.0 and math.isfinite(self.alpha)):
            raise ValueError(f"alpha must be a finite number > 0, got {self.alpha}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
        if not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lam must be in [0, 1], got {self.lam}")
        if self.hidden < 1:
            raise ValueError(f"hidden must be >= 1, got {self.hidden}")
        if len(self.actions) == 0:
            raise ValueError(f"actions must be a non-empty set of forces, got {self.actions}")
        bad = [a for a in self.actions if not (math.isfinite(a) and abs(a) <= _FORCE_LIMIT)]
        if bad:
            raise ValueError(f"actions must be forces in [-10, 10] N, got {bad} in {self.actions}")
        if self.delay_window < 0:
            raise ValueError(f"delay_window must be >= 0, got {self.delay_window}")
        if not (self.action_scale > 0.0 and math.isfinite(self.action_scale)):
            raise ValueError(f"action_scale must be a finite number > 0, got {self.action_scale}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(
                f"activation must be one of {', '.join(_ACTIVATIONS)}, got {self.activation!r}"
            )
        if not (self.init_scale >= 0.0 and math.isfinite(self.init_scale)):
            raise ValueError(f"init_scale must be a finite number >= 0, got {self.init_scale}")
        if not (self.failure_reward < 0.0 and math.isfinite(self.failure_reward)):
            raise ValueError(
                f"failure_reward must be a finite number < 0, got {self.failure_reward}"
            )


_Q_1A = QMLPConfig()
_Q_2A = replace(_Q_1A, epsilon=0.05, alpha=0.2)

#: Per-task parameters: Gomez et al. (2008) Appendix B (benchmark.md section 4). 2b has no
#: published column: 2a's ε/α/γ/λ with 1b's delay window (marked as extrapolated).
PER_TASK: dict[str, QMLPConfig] = {
    "1a": _Q_1A,
    "1b": replace(_Q_1A, delay_window=1),
    "2a": _Q_2A,
    "2b": replace(_Q_2A, delay_window=1),
}


# ----------------------------------------------------------------------------------------------
# Compiled kernels. Flat weight vector w (and trace e, gradient g, same layout), with n_in = the
# input-state size + 1 (the action unit last):
#   W1: H×n_in row-major at [0, H·n_in) | b1: H | w2: H | b2: 1      (n_weights = H·(n_in+2) + 1)
# Integer state `ist`: [uniform pointer, index of the current action, n_obs, depth, H, activation].

_I_PTR, _I_ACT, _I_NOBS, _I_DEPTH, _I_HID, _I_KIND = range(6)
# Hyperparameter vector `hp`.
_H_EPS, _H_ALPHA, _H_GAMMA, _H_LAM = range(4)


def n_weights(n_state: int, hidden: int) -> int:
    """Weights of the MLP for an input state of ``n_state`` variables (plus the action unit)."""
    return hidden * (n_state + 1 + 2) + 1


@numba.njit(inline="always", error_model="numpy")
def _f(x, kind):  # pragma: no cover - compiled
    """The squashing function: tanh (kind 0) or the logistic (kind 1), both through one exp.

    tanh as (1 − t)/(1 + t), t = e^{−2|x|}, sign restored: libm's tanh costs about three exps and
    the one-step search evaluates 260 of them per time step; the absolute error is ~1e-16.
    """
    if kind == 0:
        t = math.exp(-2.0 * abs(x))
        y = (1.0 - t) / (1.0 + t)
        return y if x >= 0.0 else -y
    return 1.0 / (1.0 + math.exp(-x))


@numba.njit(inline="always", error_model="numpy")
def _df(h, kind):  # pragma: no cover - compiled
    """f'(x) written in terms of h = f(x)."""
    if kind == 0:
        return 1.0 - h * h
    return h * (1.0 - h)


@numba.njit(error_model="numpy")
def q_all(w, s, a_in, hidden, kind, base, q):  # pragma: no cover - compiled
    """Q(s, a_k) for every action input ``a_in[k]`` (already scaled) into ``q``.

    The state part of each hidden unit's net input is shared by all actions (``base``); only the
    action unit's contribution differs: the one-step search costs H·n_a squashings.
    """
    n_s = s.shape[0]
    n_in = n_s + 1
    o_b1 = hidden * n_in
    o_w2 = o_b1 + hidden
    o_b2 = o_w2 + hidden
    for j in range(hidden):
        acc = w[o_b1 + j]
        row = j * n_in
        for i in range(n_s):
            acc += w[row + i] * s[i]
        base[j] = acc
    for k in range(a_in.shape[0]):
        out = w[o_b2]
        a = a_in[k]
        for j in range(hidden):
            out += w[o_w2 + j] * _f(base[j] + w[j * n_in + n_s] * a, kind)
        q[k] = out


@numba.njit(error_model="numpy")
def q_grad(w, s, a, hidden, kind, h, g):  # pragma: no cover - compiled
    """Q(s, a) (``a`` scaled); writes ∇_w Q(s, a) into ``g`` by backpropagation."""
    n_s = s.shape[0]
    n_in = n_s + 1
    o_b1 = hidden * n_in
    o_w2 = o_b1 + hidden
    o_b2 = o_w2 + hidden
    out = w[o_b2]
    for j in range(hidden):
        row = j * n_in
        acc = w[o_b1 + j] + w[row + n_s] * a
        for i in range(n_s):
            acc += w[row + i] * s[i]
        h[j] = _f(acc, kind)
        out += w[o_w2 + j] * h[j]
    g[o_b2] = 1.0
    for j in range(hidden):
        g[o_w2 + j] = h[j]
        d = w[o_w2 + j] * _df(h[j], kind)  # ∂Q/∂(net input of unit j)
        g[o_b1 + j] = d
        row = j * n_in
        for i in range(n_s):
            g[row + i] = d * s[i]
        g[row + n_s] = d * a
    return out


@numba.njit(error_model="numpy")
def _argmax(q):  # pragma: no cover - compiled
    best = 0
    for k in range(1, q.shape[0]):
        if q[k] > q[best]:
            best = k
    return best


@numba.njit(error_model="numpy")
def _choose(q, eps, u, ist):  # pragma: no cover - compiled
    """ε-greedy over ``q``: reads u[ptr] (explore?) and, if exploring, u[ptr + 1] (which)."""
    k = _argmax(q)
    if eps > 0.0:
        p = ist[_I_PTR]
        if u[p] < eps:
            k = min(int(u[p + 1] * q.shape[0]), q.shape[0] - 1)
            ist[_I_PTR] = p + 2
        else:
            ist[_I_PTR] = p + 1
    ist[_I_ACT] = k
    return k


@numba.njit(error_model="numpy")
def _push(s, obs, a_prev, n_obs, depth):  # pragma: no cover - compiled
    """Shift the delay window one step back, then write the new observation (s = [o_t, o_{t−1},
    a_{t−1}, o_{t−2}, a_{t−2}, ...])."""
    frame = n_obs + 1
    for j in range(depth - 1, 0, -1):
        dst = n_obs + j * frame
        src = dst - frame
        for i in range(frame):
            s[dst + i] = s[src + i]
    if depth > 0:
        for i in range(n_obs):
            s[n_obs + i] = s[i]
        s[2 * n_obs] = a_prev
    for i in range(n_obs):
        s[i] = obs[i]


@numba.njit(error_model="numpy")
def _begin(w, e, s, obs, a_in, u, ist, hp, base, q, learn):  # pragma: no cover - compiled
    """Start an episode: clear the traces, fill the window with o_0 and action 0, choose a_0."""
    n_obs = ist[_I_NOBS]
    depth = ist[_I_DEPTH]
    if learn:
        e[:] = 0.0
    frame = n_obs + 1
    for i in range(n_obs):
        s[i] = obs[i]
    for j in range(depth):
        for i in range(n_obs):
            s[n_obs + j * frame + i] = obs[i]
        s[n_obs + j * frame + n_obs] = 0.0
    q_all(w, s, a_in, ist[_I_HID], ist[_I_KIND], base, q)
    return _choose(q, hp[_H_EPS] if learn else 0.0, u, ist)


@numba.njit(error_model="numpy")
def _advance(w, e, g, s, obs, a_in, u, ist, hp, base, h, q, r, learn, failed, act):
    """One transition (s_t, a_t) → r, o_{t+1}: the Q(λ) update if ``learn``, then (if ``act``)
    the next ε-greedy action. Returns its index (−1 if none was chosen)."""
    hidden = ist[_I_HID]
    kind = ist[_I_KIND]
    a_prev = a_in[ist[_I_ACT]]
    gamma = hp[_H_GAMMA]
    q_sa = 0.0
    if learn:
        q_sa = q_grad(w, s, a_prev, hidden, kind, h, g)
        decay = gamma * hp[_H_LAM]
        for i in range(w.shape[0]):
            e[i] = decay * e[i] + g[i]
    k = -1
    cut = False
    if failed:
        delta = r - q_sa  # a failure ends the episode: nothing to bootstrap from
    else:
        _push(s, obs, a_prev, ist[_I_NOBS], ist[_I_DEPTH])
        q_all(w, s, a_in, hidden, kind, base, q)
        best = _argmax(q)
        delta = r + gamma * q[best] - q_sa
        if act:
            k = _choose(q, hp[_H_EPS] if learn else 0.0, u, ist)
            cut = q[k] < q[best]
    if learn:
        step = hp[_H_ALPHA] * delta
        for i in range(w.shape[0]):
            w[i] += step * e[i]
        if cut:  # Watkins: the return after an exploratory action is not the greedy policy's
            e[:] = 0.0
    return k


# ----------------------------------------------------------------------------------------------


class QMLPAgent:
    """Q-MLP on one task (see the module docstring)."""

    _BLOCK = 4096  # uniforms drawn from the rng at a time

    def __init__(self, task: Task, config: QMLPConfig, rng: np.random.Generator) -> None:
        lim = task.params.force_max
        if any(abs(a) > lim for a in config.actions):
            raise ValueError(f"actions {config.actions} exceed task {task.code}'s ±{lim:g} N")
        self.task = task
        self.config = config
        self.rng = rng
        self.n_obs = len(task.observed_indices)
        self.n_state = self.n_obs + config.delay_window * (self.n_obs + 1)
        self.n_inputs = self.n_state + 1
        self.forces = np.array(config.actions, dtype=np.float64)
        self._action_rows = self.forces.reshape(-1, 1)
        self._a_in = self.forces / config.action_scale
        n_w = n_weights(self.n_state, config.hidden)
        c = config.init_scale
        self.weights = rng.uniform(-c, c, size=n_w)
        """The flat weight vector: W1 (H×n_in, row-major), b1 (H), w2 (H), b2."""
        self.traces = np.zeros(n_w)
        self.inputs = np.zeros(self.n_state)
        """The current input state s_t (the network's inputs but the action)."""
        self.q = np.zeros(len(self.forces))
        """Q(s, a_k) for every action at the latest state seen (before that step's update)."""
        self._g = np.zeros(n_w)
        self._base = np.zeros(config.hidden)
        self._h = np.zeros(config.hidden)
        self._u = np.empty(self._BLOCK)
        self._ist = np.zeros(6, dtype=np.int64)
        self._ist[_I_PTR] = self._BLOCK  # empty: the first exploring step draws a block
        self._ist[_I_NOBS] = self.n_obs
        self._ist[_I_DEPTH] = config.delay_window
        self._ist[_I_HID] = config.hidden
        self._ist[_I_KIND] = _ACTIVATIONS[config.activation]
        self._hp = np.array([config.epsilon, config.alpha, config.gamma, config.lam])
        self._fail_r = float(config.failure_reward)
        self._learn = False
        self._explores = False  # whether this episode's decisions read uniforms
        self._active = False

    def _refill(self) -> None:
        # Each decision reads at most two uniforms; refill before a decision could run out.
        # Only exploring episodes draw, so greedy tests leave the rng untouched.
        if self._explores and self._ist[_I_PTR] > self._BLOCK - 2:
            self.rng.random(out=self._u)
            self._ist[_I_PTR] = 0

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray:
        self._learn = bool(learn)
        self._explores = self._learn and self.config.epsilon > 0.0
        self._active = True
        self._refill()
        k = _begin(self.weights, self.traces, self.inputs, np.asarray(obs, dtype=np.float64),
                   self._a_in, self._u, self._ist, self._hp, self._base, self.q,
                   self._learn)  # fmt: skip
        return self._action_rows[k].copy()

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray:
        if not self._active:
            raise RuntimeError("step() before begin_episode()")
        self._refill()
        k = _advance(self.weights, self.traces, self._g, self.inputs,
                     np.asarray(obs, dtype=np.float64), self._a_in, self._u, self._ist, self._hp,
                     self._base, self._h, self.q, 0.0, self._learn, False, True)  # fmt: skip
        return self._action_rows[k].copy()

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None:
        if not self._active:
            raise RuntimeError("end_episode() before begin_episode()")
        self._active = False
        if not self._learn:
            return
        r = self._fail_r if terminated else 0.0
        _advance(self.weights, self.traces, self._g, self.inputs,
                 np.asarray(obs, dtype=np.float64), self._a_in, self._u, self._ist, self._hp,
                 self._base, self._h, self.q, r, True, bool(terminated), False)  # fmt: skip

    @property
    def action_index(self) -> int:
        """Index into ``forces`` of the action last chosen."""
        return int(self._ist[_I_ACT])


@register(
    "q-mlp",
    config=QMLPConfig,
    per_task=PER_TASK,
    summary="Q-learning with a 10-hidden-unit MLP over state-action pairs, 26 forces "
    "(Gomez et al. 2008 App. B)",
    extrapolated={
        "2b": "no published column: 2a's epsilon/alpha/gamma/lambda with 1b's delay window"
    },
    paper_table=True,
)
def make(task: Task, config: QMLPConfig, rng: np.random.Generator) -> QMLPAgent:
    return QMLPAgent(task, config, rng)
