"""What a method must provide to run in the harness: two small protocols.

An **episodic learner** (value-function methods, actor–critics, deep RL) is driven one time step at
a time by the runner, which owns the loop, the environment, the clock and the budgets::

    action = agent.begin_episode(obs, learn)      # first action of an episode
    action = agent.step(reward, obs)              # after each surviving step: learn, act again
    agent.end_episode(reward, obs, terminated)    # failure (terminated) or the trial cap

``learn=False`` marks the greedy tests (learning off, no exploration). Actions are force arrays of
shape (1,) in newtons within [-10, 10]. ``reward`` is the environment's (+1 per surviving step,
0 on the failing step); a method that learns from a failure signal derives it from ``terminated``.

A **population method** (neuroevolution, random search) is handed an ``Evaluate`` callable and
calls it with batches of networks until the runner stops it::

    method.run(evaluate)    # evaluate(shape, weights) -> steps survived per network

Each network evaluated is one evaluation (Gomez et al. 2008: "networks evaluated"); the runner
counts them and their time steps, detects success (a network balancing the success test) and ends
the run by raising :class:`StopRun` out of ``evaluate`` — the method need not catch it.

Both are built by a factory ``make(task, config, rng) -> agent``, registered in ``study.registry``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from envs.rollout import NetworkShape

__all__ = ["Agent", "Evaluate", "PopulationMethod", "StopRun"]


@runtime_checkable
class Agent(Protocol):
    """An episodic learner (see the module docstring)."""

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray: ...

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray: ...

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None: ...


class Evaluate(Protocol):
    def __call__(self, shape: NetworkShape, weights: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class PopulationMethod(Protocol):
    """A method that searches over networks evaluated as whole episodes."""

    def run(self, evaluate: Evaluate) -> None: ...


class StopRun(Exception):  # noqa: N818 - a control-flow signal, not an error
    """Raised by the runner's ``evaluate`` when the run is over (solved or out of budget)."""
