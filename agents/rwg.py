"""Random weight guessing (RWG): draw network weights at random until one balances.

The simplest population method, and a published row of every table in Gomez et al. (2008)
(after Schmidhuber, Hochreiter & Bengio 2001, "Evaluating benchmark problems by random
guessing"): 199 / 8,557 / 474,329 / 415,209 evaluations on 1a / 1b / 2a / 2b. Each guessed network
is one evaluation; a network that balances the success test (100,000 steps) solves the task.

Network (decision; Gomez 2008 does not restate RWG's): the architecture benchmark.md section 6
gives for CoSyNE — one hidden unit, recurrent on the velocity-free tasks, inputs straight to the
output too — with every weight uniform in [−10, 10], CoSyNE's initial range. So RWG samples the
same space CoSyNE starts from, and its row reads as "what the search adds over guessing".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.rollout import NetworkShape
from envs.tasks import TASKS, Task
from study.protocol import Evaluate
from study.registry import register


@dataclass(frozen=True)
class RWGConfig:
    """Parameters of random weight guessing."""

    hidden: int = 1
    """Hidden units (benchmark.md section 6: one, as CoSyNE's networks)."""
    recurrent: bool = False
    """Recurrent hidden layer; True on the velocity-free tasks 1b and 2b (table below)."""
    weight_range: float = 10.0
    """Weights uniform in [−weight_range, weight_range] (CoSyNE's initial range, §6)."""
    batch: int = 64
    """Networks guessed per call of the evaluator (a speed knob; results do not depend on it)."""

    def __post_init__(self) -> None:
        if self.hidden < 0 or self.weight_range <= 0 or self.batch < 1:
            raise ValueError(
                f"need hidden >= 0, weight_range > 0 and batch >= 1, got {self.hidden}, "
                f"{self.weight_range}, {self.batch}"
            )
        if self.recurrent and self.hidden == 0:
            raise ValueError("recurrent=True needs hidden >= 1")


PER_TASK: dict[str, RWGConfig] = {
    code: RWGConfig(recurrent=not task.observe_velocities) for code, task in TASKS.items()
}


class RandomWeightGuessing:
    def __init__(self, task: Task, config: RWGConfig, rng: np.random.Generator) -> None:
        self.shape = NetworkShape.for_task(task, n_hidden=config.hidden, recurrent=config.recurrent)
        self.config = config
        self.rng = rng

    def run(self, evaluate: Evaluate) -> None:
        c = self.config
        while True:  # the runner ends the search (success or budget)
            w = self.rng.uniform(-c.weight_range, c.weight_range, (c.batch, self.shape.n_weights))
            evaluate(self.shape, w)


@register(
    "rwg",
    config=RWGConfig,
    per_task=PER_TASK,
    kind="population",
    summary="random weight guessing (Gomez et al. 2008 tables; Schmidhuber et al. 2001)",
)
def make(task: Task, config: RWGConfig, rng: np.random.Generator) -> RandomWeightGuessing:
    return RandomWeightGuessing(task, config, rng)
