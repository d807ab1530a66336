"""A third-party plugin living outside ``agents/``: registers "lqr-oracle" and "nan-agent".

``lqr-oracle`` acts with the LQR reference controller (``envs.reference``) and learns nothing: on
the full-state tasks it balances from the first episode, so its runs solve at the first test.
``nan-agent`` outputs NaN after a few steps (to test the "diverged" outcome); ``crash-agent``
raises (to test the "error" outcome).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.reference import lqr_policy
from study.registry import register


@dataclass(frozen=True)
class OracleConfig:
    """Parameters of the oracle."""

    gain_scale: float = 1.0
    """Multiplies the controller's output."""


class Oracle:
    def __init__(self, task, config, rng):
        self.policy = lqr_policy(task)
        self.scale = config.gain_scale

    def _act(self, obs):
        return np.clip(self.policy(obs) * self.scale, -10, 10)

    def begin_episode(self, obs, learn):
        self.policy.reset()
        return self._act(obs)

    def step(self, reward, obs):
        return self._act(obs)

    def end_episode(self, reward, obs, terminated):
        pass


@register(
    "lqr-oracle",
    config=OracleConfig,
    per_task={"1a": OracleConfig(), "2a": OracleConfig()},
    summary="LQR reference controller (test plugin)",
)
def make_oracle(task, config, rng):
    return Oracle(task, config, rng)


class NaNAgent(Oracle):
    def __init__(self, task, config, rng):
        self.n = 0

    def _act(self, obs):
        self.n += 1
        return np.array([np.nan if self.n > 5 else 1.0])

    def begin_episode(self, obs, learn):
        return self._act(obs)


@register("nan-agent", config=OracleConfig, summary="diverges (test plugin)")
def make_nan(task, config, rng):
    return NaNAgent(task, config, rng)


class CrashAgent(NaNAgent):
    def _act(self, obs):
        raise RuntimeError("boom from the crash agent")


@register("crash-agent", config=OracleConfig, summary="raises (test plugin)")
def make_crash(task, config, rng):
    return CrashAgent(task, config, rng)
