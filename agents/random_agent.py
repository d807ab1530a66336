"""A uniformly random force every step. Learns nothing: a floor for tables, a test fixture."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.tasks import Task
from study.registry import register


@dataclass(frozen=True)
class RandomConfig:
    """Parameters of the random agent."""

    force_max: float = 10.0
    """Forces are drawn uniformly from [-force_max, force_max] newtons."""

    def __post_init__(self) -> None:
        if not 0.0 < self.force_max <= 10.0:
            raise ValueError(f"force_max must be in (0, 10], got {self.force_max}")


class RandomAgent:
    def __init__(self, task: Task, config: RandomConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng

    def _act(self) -> np.ndarray:
        f = self.config.force_max
        return np.array([self.rng.uniform(-f, f)])

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray:
        return self._act()

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray:
        return self._act()

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None:
        pass


@register("random", config=RandomConfig, summary="uniformly random force (a floor; for tests)")
def make(task: Task, config: RandomConfig, rng: np.random.Generator) -> RandomAgent:
    return RandomAgent(task, config, rng)
