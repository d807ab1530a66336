"""Deep-RL anchors through stable-baselines3: PPO (frame-stacked on 1b/2b), RecurrentPPO, DQN.

Self-driven methods (``study.protocol``): SB3 owns its training loop and drives the harness's
counting environments (``study.selfdriven``) through a ``DummyVecEnv``; the harness runs the greedy
tests (``deterministic=True``, no exploration, no learning) inside the env step that ends every
``test_every``-th learning episode, and stops the run by raising out of ``env.step``.

Hyperparameters start from rl-baselines3-zoo's published CartPole entries (DLR-RM/rl-baselines3-zoo,
``hyperparams/ppo.yml`` ``CartPole-v1`` "Tuned"; ``hyperparams/ppo_lstm.yml``
``CartPoleNoVel-v1`` "Tuned"; ``hyperparams/dqn.yml`` ``CartPole-v1`` "Almost Tuned"), cited
field by field below. Decisions where the benchmark differs from CartPole-v1:

* **Actions.** CartPole-v1 pushes ±10 N (two discrete actions); PPO and RecurrentPPO keep that
  action set (``actions``). DQN acts over the 26 forces of Gomez et al. (2008) Appendix B
  (``agents.q_mlp.ACTIONS``), as the benchmark's value-function methods do.
* **Schedules.** The zoo's ``lin_`` schedules decay over ``n_timesteps``; here they decay over
  the run's step budget (``--max-steps``), or over ``schedule_steps`` when the run has none (the
  run then ends with an error message when the schedule ends before success or a budget).
* **No VecNormalize.** The zoo normalises CartPoleNoVel's observations; the benchmark's
  observations are already scaled to about [-1, 1] (``envs.cartpole``), so none is applied.
* **Memory.** On the velocity-free tasks 1b and 2b PPO and DQN see the last ``frame_stack``
  observations (SB3 ``VecFrameStack``; the greedy test stacks with the same SB3 class);
  RecurrentPPO has its LSTM instead and never stacks.

One torch thread, device CPU; the run's generator draws one seed that goes to SB3's
``set_random_seed`` and the model, so the same spec gives the same record.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from agents.q_mlp import ACTIONS as FORCES_26
from envs.tasks import TASKS, Task
from study.registry import register

__all__ = ["DQNConfig", "PPOConfig", "RecurrentPPOConfig", "SB3Method", "INSTALL_HINT"]

INSTALL_HINT = "pip install -e '.[sb3]'  (stable-baselines3, sb3-contrib, torch)"


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


#: Imported by the harness's warm-up, before a run's CPU clock starts (study.runner._warm_up):
#: torch and SB3 take seconds of CPU to import, which no method's learning should be charged.
WARM_IMPORTS = ("torch", "stable_baselines3", "sb3_contrib")


def _need(module: str) -> None:
    if not _available(module):
        raise RuntimeError(f"this method needs {module}, which is not installed: {INSTALL_HINT}")


def _note(module: str) -> str:
    """What ``study list`` shows after the summary when the library is missing."""
    return "" if _available(module) else f" [not installed: {INSTALL_HINT}]"


@dataclass(frozen=True)
class _PPOFamily:
    """The fields PPO and RecurrentPPO share, with their rl-baselines3-zoo values (the zoo gives
    both the same ones: ``hyperparams/ppo.yml`` CartPole-v1, ``ppo_lstm.yml`` CartPoleNoVel-v1)."""

    n_envs: int = 8
    """Vectorised learning envs (zoo: 8)."""
    n_steps: int = 32
    """Steps per env per rollout (zoo: 32)."""
    batch_size: int = 256
    """Minibatch size (zoo: 256)."""
    n_epochs: int = 20
    """Epochs over each rollout (zoo: 20)."""
    gamma: float = 0.98
    """Discount (zoo: 0.98)."""
    gae_lambda: float = 0.8
    """GAE lambda (zoo: 0.8)."""
    ent_coef: float = 0.0
    """Entropy coefficient (zoo: 0.0)."""
    learning_rate: float = 1e-3
    """Initial learning rate, decayed linearly to 0 (zoo: lin_0.001)."""
    clip_range: float = 0.2
    """Initial clip range, decayed linearly to 0 (zoo: lin_0.2)."""
    actions: tuple[float, ...] = (-10.0, 10.0)
    """Discrete forces, newtons (CartPole-v1's ±10 N)."""
    schedule_steps: int = 100_000
    """Schedule length when the run has no step budget (zoo n_timesteps: 1e5)."""

    def __post_init__(self) -> None:
        _check_common(self)


@dataclass(frozen=True)
class PPOConfig(_PPOFamily):
    """PPO (Schulman et al. 2017) with SB3's MlpPolicy; defaults: rl-baselines3-zoo
    ``hyperparams/ppo.yml``, ``CartPole-v1`` (tuned)."""

    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the policy and value MLPs (SB3's default; the zoo sets none)."""
    frame_stack: int = 1
    """Observations stacked (VecFrameStack); 4 on the velocity-free tasks 1b, 2b (decision)."""


@dataclass(frozen=True)
class RecurrentPPOConfig(_PPOFamily):
    """RecurrentPPO (sb3-contrib) with MlpLstmPolicy; defaults: rl-baselines3-zoo
    ``hyperparams/ppo_lstm.yml``, ``CartPoleNoVel-v1`` (tuned; its VecNormalize left out)."""

    lstm_hidden_size: int = 64
    """LSTM units (zoo: 64)."""
    enable_critic_lstm: bool = True
    """The critic has its own LSTM (zoo: True)."""
    net_arch: tuple[int, ...] = (64,)
    """Hidden layers after the LSTM, policy and value alike (zoo: pi=[64], vf=[64]); ReLU,
    no orthogonal init (zoo: activation_fn=nn.ReLU, ortho_init=False)."""

    @property
    def frame_stack(self) -> int:
        return 1


@dataclass(frozen=True)
class DQNConfig:
    """DQN (Mnih et al. 2015) with SB3's MlpPolicy; defaults: rl-baselines3-zoo
    ``hyperparams/dqn.yml``, ``CartPole-v1`` ("almost tuned")."""

    learning_rate: float = 2.3e-3
    """Adam learning rate (zoo: 2.3e-3)."""
    batch_size: int = 64
    """Minibatch size (zoo: 64)."""
    buffer_size: int = 100_000
    """Replay buffer transitions (zoo: 100000)."""
    learning_starts: int = 1000
    """Steps before learning starts (zoo: 1000)."""
    gamma: float = 0.99
    """Discount (zoo: 0.99)."""
    target_update_interval: int = 10
    """Steps between target-network copies (zoo: 10)."""
    train_freq: int = 256
    """Steps between training phases (zoo: 256)."""
    gradient_steps: int = 128
    """Gradient steps per training phase (zoo: 128)."""
    exploration_fraction: float = 0.16
    """Fraction of the schedule over which epsilon decays from 1 (zoo: 0.16)."""
    exploration_final_eps: float = 0.04
    """Final epsilon (zoo: 0.04)."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the Q network (zoo: net_arch=[256, 256])."""
    frame_stack: int = 1
    """Observations stacked (VecFrameStack); 4 on the velocity-free tasks 1b, 2b (decision)."""
    actions: tuple[float, ...] = FORCES_26
    """Discrete forces, newtons (Gomez et al. 2008 App. B: ±{0.1, 0.25, 0.5, 1, 2, ..., 10})."""
    schedule_steps: int = 50_000
    """Schedule length when the run has no step budget (zoo n_timesteps: 5e4)."""

    def __post_init__(self) -> None:
        _check_common(self)

    @property
    def n_envs(self) -> int:
        return 1


def _check_common(c: Any) -> None:
    if not c.actions or any(not -10.0 <= a <= 10.0 for a in c.actions):
        raise ValueError(
            f"actions must be a non-empty set of forces in [-10, 10] N, got {c.actions}"
        )
    if c.frame_stack < 1 or c.schedule_steps < 1 or any(h < 1 for h in c.net_arch):
        raise ValueError(
            f"need frame_stack >= 1, schedule_steps >= 1 and positive layer sizes, got "
            f"{c.frame_stack}, {c.schedule_steps}, {c.net_arch}"
        )
    if getattr(c, "n_envs", 1) < 1:
        raise ValueError(f"n_envs must be at least 1, got {c.n_envs}")


def _per_task(cfg: Any, stack: int) -> dict[str, Any]:
    """``cfg`` on every task, with ``frame_stack=stack`` on the velocity-free ones."""
    import dataclasses

    return {
        code: cfg
        if t.observe_velocities or stack == 1
        else dataclasses.replace(cfg, frame_stack=stack)
        for code, t in TASKS.items()
    }


Algo = Literal["ppo", "recurrent-ppo", "dqn"]


class _Greedy:
    """The model's deterministic action as a harness greedy policy (``study.protocol.Greedy``).
    Stacks frames with SB3's own ``StackedObservations`` (VecFrameStack's code) and carries the
    LSTM state for RecurrentPPO, both reset at each test episode."""

    def __init__(self, model: Any, algo: Algo, forces: np.ndarray, stack: int, space) -> None:
        self.model, self.algo, self.forces, self.stack = model, algo, forces, stack
        self.space = space
        self._stacker = None
        if stack > 1:
            from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

            self._stacker = StackedObservations(1, stack, space)
        self._first = True
        self._state = None

    def reset(self) -> None:
        self._first = True
        self._state = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64)[None, :]
        if self._stacker is not None:
            if self._first:
                o = self._stacker.reset(o)
            else:
                o, _ = self._stacker.update(o, np.zeros(1, dtype=bool), [{}])
        if self.algo == "recurrent-ppo":
            a, self._state = self.model.predict(
                o, state=self._state, episode_start=np.array([self._first]), deterministic=True
            )
        else:
            a, _ = self.model.policy.predict(o, deterministic=True)
        self._first = False
        return np.array([self.forces[int(np.asarray(a).ravel()[0])]])


class SB3Method:
    """A stable-baselines3 learner as a self-driven method (``run(harness)``)."""

    def __init__(self, algo: Algo, task: Task, config: Any, rng: np.random.Generator) -> None:
        _need("stable_baselines3")
        if algo == "recurrent-ppo":
            _need("sb3_contrib")
        self.algo, self.task, self.config = algo, task, config
        self.seed = int(rng.integers(0, 2**31 - 1))

    def describe(self) -> dict[str, Any]:
        import stable_baselines3

        return {
            "library": f"stable-baselines3 {stable_baselines3.__version__}",
            "algo": self.algo,
            "seed": self.seed,
            "n_envs": self.config.n_envs,
            "frame_stack": self.config.frame_stack,
            "device": "cpu",
            "torch_threads": 1,
        }

    def run(self, harness) -> None:
        import gymnasium as gym
        import torch
        from stable_baselines3.common.utils import set_random_seed
        from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

        torch.set_num_threads(1)
        set_random_seed(self.seed)
        c = self.config
        forces = np.asarray(c.actions, dtype=np.float64)

        class Forces(gym.ActionWrapper):
            def __init__(self, env):
                super().__init__(env)
                self.action_space = gym.spaces.Discrete(len(forces))

            def action(self, a):
                return np.array([forces[int(a)]])

        vec = DummyVecEnv([lambda: Forces(harness.make_env()) for _ in range(c.n_envs)])
        if c.frame_stack > 1:
            vec = VecFrameStack(vec, c.frame_stack)
        total = harness.max_steps or c.schedule_steps
        model = self._model(vec, total)
        harness.set_greedy(
            _Greedy(model, self.algo, forces, c.frame_stack, harness.make_env().observation_space)
        )
        model.learn(total_timesteps=total)

    def _model(self, vec, total: int):
        import torch
        from stable_baselines3.common.utils import LinearSchedule

        c = self.config
        common = dict(env=vec, gamma=c.gamma, seed=self.seed, device="cpu", verbose=0)
        if self.algo == "dqn":
            from stable_baselines3 import DQN

            return DQN(
                "MlpPolicy",
                learning_rate=c.learning_rate,
                batch_size=c.batch_size,
                buffer_size=c.buffer_size,
                learning_starts=c.learning_starts,
                target_update_interval=c.target_update_interval,
                train_freq=c.train_freq,
                gradient_steps=c.gradient_steps,
                exploration_fraction=c.exploration_fraction,
                exploration_final_eps=c.exploration_final_eps,
                policy_kwargs={"net_arch": list(c.net_arch)},
                **common,
            )
        ppo_kw = dict(
            n_steps=c.n_steps,
            batch_size=c.batch_size,
            n_epochs=c.n_epochs,
            gae_lambda=c.gae_lambda,
            ent_coef=c.ent_coef,
            learning_rate=LinearSchedule(c.learning_rate, 0.0, 1.0),
            clip_range=LinearSchedule(c.clip_range, 0.0, 1.0),
            **common,
        )
        if self.algo == "ppo":
            from stable_baselines3 import PPO

            return PPO("MlpPolicy", policy_kwargs={"net_arch": list(c.net_arch)}, **ppo_kw)
        from sb3_contrib import RecurrentPPO

        arch = list(c.net_arch)
        return RecurrentPPO(
            "MlpLstmPolicy",
            policy_kwargs={
                "ortho_init": False,
                "activation_fn": torch.nn.ReLU,
                "lstm_hidden_size": c.lstm_hidden_size,
                "enable_critic_lstm": c.enable_critic_lstm,
                "net_arch": {"pi": arch, "vf": arch},
            },
            **ppo_kw,
        )


@register(
    "ppo",
    config=PPOConfig,
    per_task=_per_task(PPOConfig(), 4),
    kind="self-driven",
    summary="PPO, SB3 MlpPolicy, frame stack on 1b/2b (rl-zoo CartPole-v1)"
    + _note("stable_baselines3"),
)
def make_ppo(task: Task, config: PPOConfig, rng: np.random.Generator) -> SB3Method:
    return SB3Method("ppo", task, config, rng)


@register(
    "recurrent-ppo",
    config=RecurrentPPOConfig,
    per_task=_per_task(RecurrentPPOConfig(), 1),
    kind="self-driven",
    summary="RecurrentPPO, sb3-contrib MlpLstmPolicy (rl-zoo CartPoleNoVel-v1)"
    + _note("sb3_contrib")
    or _note("stable_baselines3"),
)
def make_recurrent_ppo(
    task: Task, config: RecurrentPPOConfig, rng: np.random.Generator
) -> SB3Method:
    return SB3Method("recurrent-ppo", task, config, rng)


@register(
    "dqn",
    config=DQNConfig,
    per_task=_per_task(DQNConfig(), 4),
    kind="self-driven",
    summary="DQN over the 26 forces, SB3 MlpPolicy (rl-zoo CartPole-v1)"
    + _note("stable_baselines3"),
)
def make_dqn(task: Task, config: DQNConfig, rng: np.random.Generator) -> SB3Method:
    return SB3Method("dqn", task, config, rng)
