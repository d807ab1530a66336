"""What a method must provide to run in the harness: three small protocols.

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

A **self-driven method** (a deep-RL library that owns its training loop, e.g. stable-baselines3
collecting rollouts from vectorised envs) is handed a ``study.selfdriven.Harness`` and drives the
environment itself::

    harness.set_greedy(policy)          # policy.reset(); policy(obs) -> force: the greedy tests
    env = harness.make_env()            # learning envs whose step() counts and enforces budgets
    method.run(harness)                 # learns until the harness stops it

The harness's envs count learning episodes and steps exactly as the episodic runner does, run
the greedy test inside the env step that ends every ``test_every``-th learning episode (numbered
in the order episodes end, across vectorised envs) and end the run by raising out of ``env.step``
(``study.selfdriven`` states the rule in full).

All are built by a factory ``make(task, config, rng) -> agent``, registered in ``study.registry``
with ``kind`` "episodic", "population" or "self-driven".
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from envs.rollout import Shape

__all__ = ["Agent", "Evaluate", "Greedy", "PopulationMethod", "SelfDrivenMethod", "StopRun"]


@runtime_checkable
class Agent(Protocol):
    """An episodic learner (see the module docstring)."""

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray: ...

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray: ...

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None: ...


class Evaluate(Protocol):
    """``evaluate(shape, weights)``: the steps each network balanced in the success test.

    ``evaluate(shape, weights, fitness="damping")``: each network's damping fitness over a
    1,000-step trial instead (Gruau et al. 1996; task 2b's alternative fitness), the batch's
    fittest network then given the success test (``study.runner.damping_fitness``).
    """

    def __call__(self, shape: Shape, weights: np.ndarray, fitness: str = "steps") -> np.ndarray: ...


@runtime_checkable
class PopulationMethod(Protocol):
    """A method that searches over networks evaluated as whole episodes."""

    def run(self, evaluate: Evaluate) -> None: ...


@runtime_checkable
class Greedy(Protocol):
    """A self-driven method's greedy policy, as ``envs.evaluation`` policies: ``reset()`` before
    each test episode, then one force array of shape (1,) per observation."""

    def reset(self) -> None: ...

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class SelfDrivenMethod(Protocol):
    """A method that drives the harness's environments itself (see the module docstring)."""

    def run(self, harness) -> None: ...


class StopRun(Exception):  # noqa: N818 - a control-flow signal, not an error
    """Raised by the runner's ``evaluate`` when the run is over (solved or out of budget)."""
