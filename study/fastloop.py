"""The whole-episode door: the runner's episode loop compiled, for agents whose kernel is compiled.

An episodic agent written in plain Python is driven one call per time step (``study.runner``);
that costs a few microseconds of interpreter work per step, several times the physics. A compiled
agent may also expose ``agent.kernel``: an :class:`EpisodeKernel` of numba functions over its
``agent.state`` (a tuple of arrays)::

    begin(state, obs, learn) -> force       # what begin_episode does
    step(state, obs, learn) -> force        # what step does (the reward argument is unused)
    end(state, obs, learn, terminated)      # what end_episode does
    run                                     # optional: the agent's own compiled run_steps

The agent's own ``begin_episode``/``step``/``end_episode`` must call exactly these (STYLE habit
13: one kernel, two doors); :class:`KernelDoor` is that per-step door, written once: an agent
class that inherits it and sets ``self.kernel`` and ``self.state`` has both doors. An episode's
first action always comes from the agent's ``begin_episode`` (Python), which may do per-episode
work before calling its compiled ``begin`` (a refit of a feature map, say; override
``begin_episode`` and call ``super().begin_episode``). :func:`run_steps` then advances the
environment and the agent for up to n steps inside compiled code, and the runner's
:func:`study.runner._episode_compiled` splits an episode into such chunks at the same points
where the per-step loop reads the CPU clock, so counting and budgets are identical by
construction (a test runs both doors on the same seeds and compares every count and every
weight).

Speed of the call itself: numba types a compiled function passed as an argument in Python, at
about 4 µs each, and :func:`run_steps` takes two (``step``, ``end``), once per episode. An agent
module may therefore compile its own loop, with its ``step`` and ``end`` as constants::

    @numba.njit(cache=True)
    def _run(st, learn, act, n, *env):  # fastloop.steps inlined: the same loop
        return steps(_step, _end, st, learn, act, n, *env)

    KERNEL = EpisodeKernel(_begin, _step, _end, _run)

:func:`run_steps` calls ``run`` when the kernel it is given has one (looked up by its ``step``
and ``end``), else the generic compiled loop; both run :func:`steps`, the one loop.

Why each module writes these three lines itself instead of calling a factory here
(``make_run(step, end)`` returning the same closure): numba's on-disk cache cannot hold a
closure over compiled functions — it is recompiled in every new process (numba issues #2065 and
#6264, open), and replaying one could once even return the wrong specialisation (#6093). A
module-level ``_run`` is cached like every other kernel (``tests/test_numba_cache.py``), which
is what lets a new process load the loop from the cache instead of compiling it again.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic

from envs._kernels import FAILED, OK, env_step

__all__ = ["EpisodeKernel", "KernelDoor", "has_kernel", "run_steps", "steps"]


class _KernelFields(NamedTuple):
    begin: Any
    step: Any
    end: Any
    run: Any = None


class EpisodeKernel(_KernelFields):
    """The compiled ``begin``/``step``/``end`` of an agent, and optionally its own loop ``run``
    (module docstring). Constructing one with ``run`` registers it with :func:`run_steps`."""

    __slots__ = ()

    def __new__(cls, begin: Any, step: Any, end: Any, run: Any = None) -> EpisodeKernel:
        self = super().__new__(cls, begin, step, end, run)
        if run is not None:
            _RUNS[(step, end)] = run
        return self


#: (step, end) -> the agent module's own compiled loop (EpisodeKernel.run).
_RUNS: dict[tuple[Any, Any], Any] = {}


def has_kernel(agent: Any) -> bool:
    """Whether ``agent`` offers the whole-episode door."""
    return isinstance(getattr(agent, "kernel", None), EpisodeKernel) and hasattr(agent, "state")


class KernelDoor:
    """The per-step door of a compiled agent: ``begin_episode``/``step``/``end_episode`` call
    ``self.kernel``'s ``begin``/``step``/``end`` on ``self.state`` (the subclass sets both), so
    both doors run the same compiled functions. ``step``/``end_episode`` outside an episode are
    errors."""

    kernel: EpisodeKernel
    state: Any
    _learn: bool = False
    _active: bool = False

    def begin_episode(self, obs: np.ndarray, learn: bool) -> np.ndarray:
        self._learn = bool(learn)
        self._active = True
        return np.array([self.kernel.begin(self.state, np.asarray(obs, np.float64), self._learn)])

    def step(self, reward: float, obs: np.ndarray) -> np.ndarray:
        if not self._active:
            raise RuntimeError("step() before begin_episode()")
        return np.array([self.kernel.step(self.state, np.asarray(obs, np.float64), self._learn)])

    def end_episode(self, reward: float, obs: np.ndarray, terminated: bool) -> None:
        if not self._active:
            raise RuntimeError("end_episode() before begin_episode()")
        self._active = False
        self.kernel.end(self.state, np.asarray(obs, np.float64), self._learn, bool(terminated))


@intrinsic
def _borrowed(typingctx, val):  # pragma: no cover - compiled
    """``val`` (an array, or a tuple such as an agent's state) with every array in it turned into
    a *borrowed* view: the same data, shape and strides, no NRT meminfo, so that the reference
    counting numba does on it (an atomic increment and decrement each time an array is bound
    to a variable or handed to a function, which the refcount pruner cannot remove from a loop
    body with branches and calls) costs a test of a null pointer. Non-array members of a tuple
    are passed through (and counted) as usual.

    Only for the duration of a call whose caller holds the real references (as the arguments of
    :func:`steps` do): a borrowed array must not be stored anywhere that outlives the call.
    """

    def strip(context, builder, ty, v):
        if isinstance(ty, types.Array):  # field 0 of numba's array struct is the meminfo
            return builder.insert_value(v, cgutils.get_null_value(v.type.elements[0]), 0)
        context.nrt.incref(builder, ty, v)  # the result is a new reference
        return v

    def codegen(context, builder, signature, args):
        ty, v = signature.args[0], args[0]
        if isinstance(ty, types.BaseTuple):
            out = v
            for i, t in enumerate(ty.types):
                member = strip(context, builder, t, builder.extract_value(v, i))
                out = builder.insert_value(out, member, i)
            return out
        return strip(context, builder, ty, v)

    return val(val), codegen


@numba.njit(cache=True, inline="always")
def steps(
    kstep, kend, st, learn, act, n, states, p, limits, obs_index, obs_scale, obs_bound, obs,
    force, k, stage,
):  # pragma: no cover - compiled  # fmt: skip
    """Up to ``n`` environment steps from the held action ``act[0]``.

    After each surviving step but the last, the agent's ``step`` chooses the next action into
    ``act[0]``; a failing step ends with the agent's ``end(terminated=True)``. Returns
    (steps taken, code): FAILED (the last step failed), OK (n steps survived; the caller decides
    whether the episode goes on), or a negative code (the held action is not a valid force; that
    step was not taken and the state is untouched).

    The agent's state and the env's arrays are used as borrowed views (:func:`_borrowed`) inside
    the loop: the numbers are the same, the per-step reference counting is gone.
    """
    st = _borrowed(st)
    act = _borrowed(act)
    states, p, limits = _borrowed(states), _borrowed(p), _borrowed(limits)
    obs_index, obs_scale, obs_bound = (
        _borrowed(obs_index),
        _borrowed(obs_scale),
        _borrowed(obs_bound),
    )
    obs, force, k, stage = _borrowed(obs), _borrowed(force), _borrowed(k), _borrowed(stage)
    for i in range(n):
        code = env_step(
            states, act, p, limits, obs_index, obs_scale, obs_bound, obs, force, k, stage
        )
        if code < 0:
            return i, code
        if code == FAILED:
            kend(st, obs[0], learn, True)
            return i + 1, FAILED
        if i + 1 < n:
            act[0] = kstep(st, obs[0], learn)
    return n, OK


@numba.njit(cache=True)
def _run_steps(
    kstep, kend, st, learn, act, n, states, p, limits, obs_index, obs_scale, obs_bound, obs,
    force, k, stage,
):  # pragma: no cover - compiled  # fmt: skip
    """:func:`steps` for any kernel (``step`` and ``end`` typed as arguments, per call)."""
    return steps(
        kstep, kend, st, learn, act, n, states, p, limits, obs_index, obs_scale, obs_bound, obs,
        force, k, stage,
    )  # fmt: skip


def run_steps(kstep: Any, kend: Any, st: Any, learn: bool, act: np.ndarray, n: int, *env: Any):
    """:func:`steps` through the kernel's own compiled loop if it has one, else the generic one
    (same loop, same results; ``env``: the env's ``kernel_arrays()``)."""
    run = _RUNS.get((kstep, kend))
    if run is None:
        return _run_steps(kstep, kend, st, learn, act, n, *env)
    return run(st, learn, act, n, *env)
