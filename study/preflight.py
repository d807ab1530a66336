"""Each method built, and a user's parameters tried once, briefly, before a sweep starts.

First every distinct (method, task, parameters) about to run is built once, as its runs will
build it (``build``: the factory only, nothing run), so that what would fail every run at once,
such as a library the method needs and this machine lacks, stops the sweep before it starts
(skipped for a remote Dask cluster, whose workers may have packages this machine lacks).

``--set`` is checked by name and type (``study.config``) and by each config's own validation, but
some values are only refused by the library a method wraps when the method is built or first
steps: stable-baselines3 asserts ``n_steps * n_envs > 1`` inside ``PPO(...)``, a plugin may check
nothing at all. Without a trial such a value would become one ``error`` record per seed, written
after the sweep had started. So before the first run of a sweep (``study run``, ``study rerun``),
every distinct (method, task, parameters) among the runs about to be made whose parameters are not
the registry's defaults is run once in this process with a small budget (``TRIAL``); if that run
ends on an error, the sweep is refused with the error's message, which names the value, and
nothing is written. Defaults are not tried: the test suite builds and runs every registered method
at its defaults.

Some values neither a method's config nor the library it wraps refuses at all: stable-baselines3's
DQN takes ``batch_size=0`` and learns nothing, a negative learning rate climbs the loss, a
discount above 1 diverges slowly. A trial cannot see those, so a method may declare the range of
each parameter (``declare_limits``; the stable-baselines3 methods' are in ``agents.sb3_limits``),
and every value about to be run is checked against it first (``check_limits``), with a message
that names the value and what is accepted. Limits live outside the method's module on purpose:
a record's key hashes that module's source, and declaring a range must not orphan its records.

The trial is a run like any other (``study.runner.run``), discarded: its outcome other than an
error (a budget reached, rarely a success) means nothing. A value that fails only later in a run
(a learning rate that diverges after thousands of steps) is not caught; its records say so.
This module is imported by the CLI only, never by a run, so it is not part of any record's key
or dependency map.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

from study.spec import Budgets, RunSpec

__all__ = [
    "LIMITS",
    "TRIAL",
    "Limit",
    "PreflightError",
    "build",
    "check",
    "check_limits",
    "declare_limits",
    "integer",
    "non_default",
    "number",
    "trial_specs",
]

#: The trial's budget: enough steps to build the method, take its first learning steps and, for
#: stable-baselines3's DQN, pass its 1,000 ``learning_starts`` and reach its first update.
TRIAL = Budgets(max_episodes=None, max_steps=2_000, max_cpu_s=60.0)


class PreflightError(ValueError):
    """A method with the user's parameters fails its trial; the message says which and why."""


class Limit(NamedTuple):
    """The values one parameter accepts: ``test(value)`` is true for them, ``accepted`` says which
    in words (the error message quotes it)."""

    test: Callable[[Any], bool]
    accepted: str


#: method name -> {parameter: Limit}. Filled by ``declare_limits``; read by ``check_limits``.
LIMITS: dict[str, dict[str, Limit]] = {}


def declare_limits(agents: str | Iterable[str], **limits: Limit) -> None:
    """Declare the accepted range of some of the parameters of the methods named ``agents``
    (registered names); a plugin may call this beside its ``@register``. Checked by
    ``check_limits`` before any run of a sweep; a parameter without a limit is not checked."""
    for name in [agents] if isinstance(agents, str) else agents:
        LIMITS.setdefault(name, {}).update(limits)


def integer(low: int, high: int | None = None, also: tuple[int, ...] = ()) -> Limit:
    """An integer in ``[low, high]`` (no upper end when ``high`` is None), or one of ``also``."""

    def test(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, int):
            return False
        return v in also or (v >= low and (high is None or v <= high))

    words = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"
    if also:
        words += " or " + " or ".join(str(a) for a in also)
    return Limit(test, words)


def number(low: float, high: float | None = None, open_low: bool = False) -> Limit:
    """A finite number ``> low`` (``open_low``) or ``>= low``, and ``<= high`` when given."""

    def test(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return False
        return (v > low if open_low else v >= low) and (high is None or v <= high)

    side = ">" if open_low else ">="
    words = f"a finite number {side} {low:g}"
    if high is not None:
        words += f" and <= {high:g}"
    return Limit(test, words)


def check_limits(specs: Iterable[RunSpec]) -> int:
    """Raise ``PreflightError`` for the first parameter value of ``specs`` outside its method's
    declared limits (``declare_limits``), naming it and what is accepted. Returns the number of
    values checked."""
    import agents  # noqa: F401 - the built-in methods' limits are declared on import

    n = 0
    for spec in specs:
        for name, limit in LIMITS.get(spec.agent, {}).items():
            if name not in spec.config:
                continue
            value = spec.config[name]
            n += 1
            if not limit.test(value):
                raise PreflightError(
                    f"{spec.agent}: {name}={_show(value)} is not accepted "
                    f"(accepted: {limit.accepted}); no run was made or recorded"
                )
    return n


def non_default(spec: RunSpec) -> dict[str, Any]:
    """The parameters of ``spec`` that differ from its method's registered config for its task."""
    from study import registry
    from study.config import as_dict

    default = as_dict(registry.get(spec.agent).config_for(spec.task))
    return {k: v for k, v in spec.config.items() if default.get(k) != v}


def trial_specs(specs: Iterable[RunSpec]) -> list[tuple[RunSpec, dict[str, Any]]]:
    """One trial spec per distinct (method, task, parameters) whose parameters are not the
    defaults, with those parameters; seeds and budgets are the trial's own."""
    seen: set[str] = set()
    out = []
    for spec in specs:
        changed = non_default(spec)
        if not changed:
            continue
        group = json.dumps([spec.agent, spec.task, dict(spec.config)], sort_keys=True)
        if group in seen:
            continue
        seen.add(group)
        trial = dataclasses.replace(
            spec,
            budgets=TRIAL,
            protocol=dataclasses.replace(
                spec.protocol, generalization=False, require_generalization=False
            ),
        )
        out.append((trial, changed))
    return out


def build(specs: Iterable[RunSpec]) -> int:
    """Build each distinct (method, task, parameters) of ``specs`` once, as its runs will (the
    factory only: nothing is run); raise ``PreflightError`` if one cannot be built. Catches what
    every run of it would fail on at once, e.g. a library the method needs that is not
    installed (a sweep would otherwise record one error per seed, and the same command, which
    skips recorded runs, would keep them after the library is installed). Returns the number
    built."""
    import numpy as np

    import envs
    from study import registry

    seen: set[str] = set()
    for spec in specs:
        group = json.dumps([spec.agent, spec.task, dict(spec.config)], sort_keys=True)
        if group in seen:
            continue
        seen.add(group)
        entry = registry.get(spec.agent)
        task = envs.task(spec.task)
        try:
            entry.factory(task, entry.config_for(task.code, spec.config), np.random.default_rng(0))
        except Exception as err:  # noqa: BLE001 - any failure to build is the user's to fix
            message = " ".join(f"{type(err).__name__}: {err}".split())
            raise PreflightError(
                f"{spec.agent} on {spec.task} cannot be built: {message} "
                "(no run was made or recorded)"
            ) from None
    return len(seen)


def check(specs: Iterable[RunSpec], say=None, build_all: bool = True) -> int:
    """Check every value against its declared limits (``check_limits``), build every distinct
    method of ``specs`` (``build``, unless ``build_all`` is false), then run the trials of the
    non-default ones; raise ``PreflightError`` on the first failure.
    Returns the number of trials run."""
    from study import runner

    specs = list(specs)
    check_limits(specs)
    if build_all:
        build(specs)
    trials = trial_specs(specs)
    if trials and say is not None:
        say(
            f"study: trying the given parameters first ({len(trials)} trial run(s) of at most "
            f"{TRIAL.max_steps:,} steps, not recorded)"
        )
    for trial, changed in trials:
        record = runner.run(trial)
        if record["outcome"] == "error":
            given = ", ".join(f"{k}={_show(v)}" for k, v in changed.items())
            message = " ".join(str(record["message"]).split())
            raise PreflightError(
                f"{trial.agent} on {trial.task} with {given} fails as soon as it runs: "
                f"{message} (no run was made or recorded; change the value)"
            )
    return len(trials)


def _show(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return str(value)
