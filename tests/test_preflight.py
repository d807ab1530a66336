"""A user's parameters are tried once before a sweep starts (study.preflight).

A value that only the method (or the library it wraps) refuses, when it is built or first steps,
must stop ``study run`` before any run is made, with one line naming the value and the method's
own message, and leave no record; valid values, and the defaults, run as before."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from study import preflight, sweep
from study.spec import Budgets, Protocol
from tests.test_dependencies import _study  # `python -m study` with plugins on the path

PLUGIN = """\
    from dataclasses import dataclass

    import numpy as np

    from study.registry import register

    @dataclass(frozen=True)
    class PushConfig:
        gain: float = 1.0

    class Push:
        # checks its parameter only when it first acts, as a hurried plugin would
        def __init__(self, task, config, rng):
            self.gain = config.gain

        def begin_episode(self, obs, learn):
            if self.gain > 1:
                raise ValueError(f"gain {self.gain} pushes beyond 10 N (accepted: at most 1)")
            return np.array([10.0 * self.gain])

        def step(self, reward, obs):
            return np.array([10.0 * self.gain])

        def end_episode(self, reward, obs, terminated):
            pass

    @register("latecheck", config=PushConfig, summary="a push that checks its gain late (test)")
    def make(task, config, rng):
        return Push(task, config, rng)
    """


@pytest.fixture
def plugins(tmp_path: Path) -> Path:
    root = tmp_path / "plugins"
    (root / "lateplug").mkdir(parents=True)
    (root / "lateplug/__init__.py").write_text("")
    (root / "lateplug/method.py").write_text(textwrap.dedent(PLUGIN))
    return root


def _run(results: Path, *extra: str) -> list[str]:
    return ["run", "--plugin", "lateplug.method", "--tasks", "1a", "--agents", "latecheck",
            "--seeds", "0-2", "--max-episodes", "3", "--workers", "1", "--no-progress",
            "--results", str(results), *extra]  # fmt: skip


def _records(results: Path) -> list[Path]:
    return sorted((results / "records").glob("*.json")) if (results / "records").exists() else []


def test_a_value_the_method_refuses_late_stops_the_sweep_before_any_run(plugins, tmp_path):
    """Planted fault: without the trial this sweep makes three error records and exits 0."""
    res = tmp_path / "res"
    refused = _study(_run(res, "--set", "gain=5"), plugins)
    assert refused.returncode == 2, refused.stderr
    assert "Traceback" not in refused.stderr
    (line,) = [ln for ln in refused.stderr.splitlines() if "error" in ln]
    assert "latecheck on 1a with gain=5.0" in line
    assert "gain 5.0 pushes beyond 10 N (accepted: at most 1)" in line
    assert _records(res) == [] and not (res / "records.jsonl.gz").exists()

    ok = _study(_run(res, "--set", "gain=0.5"), plugins)
    assert ok.returncode == 0, ok.stderr
    assert "trying the given parameters first (1 trial run(s)" in ok.stderr
    assert "3 runs planned, 0 already recorded" in ok.stderr


def test_defaults_and_recorded_runs_are_not_tried(plugins, tmp_path):
    res = tmp_path / "res"
    first = _study(_run(res), plugins)
    assert first.returncode == 0, first.stderr
    assert "trying" not in first.stderr  # the defaults: the test suite runs them
    made = _study(_run(res, "--set", "gain=0.5"), plugins)
    again = _study(_run(res, "--set", "gain=0.5"), plugins)
    assert made.returncode == again.returncode == 0, again.stderr
    assert "trying" in made.stderr and "trying" not in again.stderr  # nothing left to run


def test_one_trial_per_method_task_and_parameters():
    budgets, protocol = Budgets(max_episodes=50), Protocol(generalization=True)
    specs = sweep.plan(["1a", "1b"], ["q-mlp"], range(5), {"epsilon": "0.2"}, budgets, protocol)
    specs += sweep.plan(["1a"], ["q-mlp"], range(5), {}, budgets, protocol)  # defaults
    trials = preflight.trial_specs(specs)
    assert [(t.task, changed) for t, changed in trials] == [
        ("1a", {"epsilon": 0.2}),
        ("1b", {"epsilon": 0.2}),
    ]
    for trial, _ in trials:
        assert trial.budgets == preflight.TRIAL
        assert trial.protocol.generalization is False


def test_sb3_library_refusal_is_a_usage_error(tmp_path):
    pytest.importorskip("stable_baselines3")
    res = tmp_path / "res"
    args = ["run", "--tasks", "1a", "--agents", "ppo", "--set", "n_steps=1", "--set", "n_envs=1",
            "--seeds", "0-1", "--max-steps", "5000", "--no-progress",
            "--results", str(res)]  # fmt: skip
    refused = _study(args, tmp_path)  # each value in its range, the two together refused by SB3
    assert refused.returncode == 2, refused.stderr
    assert "ppo on 1a with n_envs=1, n_steps=1" in refused.stderr
    assert "n_steps * n_envs` must be greater than 1" in refused.stderr
    assert _records(res) == []


def test_a_method_whose_library_is_missing_stops_the_sweep_before_any_run(
    tmp_path, monkeypatch, capsys
):
    """Planted fault (``build_all=False``): ten error records, which the same command would then
    skip as recorded even after the library is installed."""
    from agents import sb3_agents
    from study import cli

    monkeypatch.setattr(sb3_agents, "_available", lambda module: False)
    res = tmp_path / "res"
    args = ["run", "--tasks", "1a,1b", "--agents", "ppo", "--seeds", "0-4", "--max-steps",
            "5000", "--workers", "1", "--no-progress", "--results", str(res)]  # fmt: skip
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert "ppo on 1a cannot be built: RuntimeError: this method needs stable_baselines3" in err
    assert " ".join(sb3_agents.INSTALL_HINT.split()) in err and "Traceback" not in err
    assert _records(res) == []


def test_every_distinct_method_is_built_once():
    budgets = Budgets(max_episodes=5)
    specs = sweep.plan(["1a", "1b"], ["q-mlp", "rwg"], range(3), {}, budgets, Protocol())
    assert preflight.build(specs) == 4


def test_a_value_sb3_takes_silently_is_refused_by_its_declared_limit(tmp_path, monkeypatch):
    """DQN takes ``batch_size=0`` without a word and trains on empty batches: its trial passes
    (the planted fault below, the limits removed), so only the declared range can refuse it."""
    pytest.importorskip("stable_baselines3")
    res = tmp_path / "res"
    args = ["run", "--tasks", "1a", "--agents", "dqn", "--set", "batch_size=0", "--seeds", "0-1",
            "--max-steps", "5000", "--no-progress", "--results", str(res)]  # fmt: skip
    refused = _study(args, tmp_path)
    assert refused.returncode == 2, refused.stderr
    assert "Traceback" not in refused.stderr
    assert "dqn: batch_size=0 is not accepted (accepted: an integer >= 1)" in refused.stderr
    assert "trying" not in refused.stderr  # refused before any trial
    assert _records(res) == []

    import agents  # noqa: F401 - declares the limits

    monkeypatch.setattr(preflight, "LIMITS", {})
    silent = sweep.plan(
        ["1a"], ["dqn"], [0], {"batch_size": "0"}, Budgets(max_steps=5000), Protocol()
    )
    assert preflight.check(silent) == 1  # the trial ran, and passed it


def test_declared_limits_name_real_parameters_and_accept_every_default():
    """A limit on a misspelt parameter would never apply; one that refused a default would stop
    the registry's own configuration. Planted faults: both are caught below."""
    import agents  # noqa: F401
    from study import registry
    from study.config import as_dict

    assert {"ppo", "recurrent-ppo", "dqn"} <= set(preflight.LIMITS)

    def problems(limits) -> list[str]:
        out = []
        for name, fields in limits.items():
            entry = registry.get(name)
            for task in ("1a", "1b", "2a", "2b"):
                config = as_dict(entry.config_for(task))
                for field, limit in fields.items():
                    if field not in config:
                        out.append(f"{name}: no parameter {field}")
                    elif not limit.test(config[field]):
                        out.append(f"{name} on {task}: default {field}={config[field]} refused")
        return out

    assert problems(preflight.LIMITS) == []
    planted = {"dqn": {"batchsize": preflight.integer(1), "gamma": preflight.number(0, 0.5)}}
    assert (
        sorted(problems(planted))
        == [f"dqn on {t}: default gamma=0.99 refused" for t in ("1a", "1b", "2a", "2b")]
        + ["dqn: no parameter batchsize"] * 4
    )


def test_limit_helpers_say_what_they_accept():
    steps = preflight.integer(1, also=(-1,))
    assert [steps.test(v) for v in (1, 7, -1, 0, -2, True, 1.0)] == [1, 1, 1, 0, 0, 0, 0]
    assert steps.accepted == "an integer >= 1 or -1"
    assert preflight.integer(2, 5).accepted == "an integer from 2 to 5"
    rate = preflight.number(0.0, open_low=True)
    assert [rate.test(v) for v in (1e-9, 3, 0.0, -1.0, float("nan"), float("inf"), False)] == [
        1, 1, 0, 0, 0, 0, 0,
    ]  # fmt: skip
    gamma = preflight.number(0.0, 1.0)
    assert [gamma.test(v) for v in (0.0, 1.0, 1.5)] == [1, 1, 0]
    assert gamma.accepted == "a finite number >= 0 and <= 1"
