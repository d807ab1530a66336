"""Contracts over the method registry, parametrized over every registered method."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
import pytest

import envs
from study import registry, runner
from study.config import ConfigError, apply_overrides, coerce, field_docs, parse_sets
from study.protocol import Agent, PopulationMethod
from study.spec import Budgets, Protocol

registry.load_builtin()
BUILTIN = sorted(registry.AGENTS)
PAIRS = [(a, t) for a in BUILTIN for t in registry.AGENTS[a].tasks]


def test_builtin_methods_are_registered():
    assert {"q-mlp", "random", "rwg"} <= set(BUILTIN)
    assert registry.get("q-mlp").paper_table


@pytest.mark.parametrize("name", BUILTIN)
def test_every_config_is_a_documented_frozen_dataclass(name):
    e = registry.get(name)
    assert dataclasses.is_dataclass(e.config_cls)
    assert e.config_cls.__dataclass_params__.frozen
    docs = field_docs(e.config_cls)
    undocumented = [f.name for f in dataclasses.fields(e.config_cls) if f.name not in docs]
    assert not undocumented, f"{name}: fields without a docstring: {undocumented}"
    for task, cfg in e.per_task.items():
        assert isinstance(cfg, e.config_cls), task
    for task in e.extrapolated:
        assert task in e.per_task


@pytest.mark.parametrize("name, task", PAIRS)
def test_every_method_builds_and_satisfies_its_protocol(name, task):
    e = registry.get(name)
    made = e.factory(envs.task(task), e.per_task[task], np.random.default_rng(0))
    assert isinstance(made, Agent if e.kind == "episodic" else PopulationMethod)


@pytest.mark.parametrize("name, task", PAIRS)
def test_every_method_runs_a_short_budget(name, task):
    spec = runner.build_spec(
        task,
        name,
        0,
        budgets=Budgets(max_episodes=3),
        protocol=Protocol(test_every=2, success_steps=300, trial_max_steps=300),
    )
    rec = runner.run(spec)
    assert rec["outcome"] in ("solved", "budget_episodes"), rec.get("message")
    assert rec["learning_episodes"] <= 3


def test_unknown_agent_gets_a_suggestion():
    with pytest.raises(ValueError, match=r"unknown agent 'q-mpl'; did you mean 'q-mlp'"):
        registry.get("q-mpl")


def test_duplicate_names_are_an_error():
    @dataclasses.dataclass(frozen=True)
    class C:
        x: int = 1
        """doc"""

    with pytest.raises(ValueError, match="already registered"):
        registry.register("random", config=C)(lambda t, c, r: None)


def test_register_rejects_bad_declarations():
    with pytest.raises(TypeError, match="dataclass"):
        registry.register("zz-bad", config=dict)

    @dataclasses.dataclass(frozen=True)
    class C:
        x: int = 1

    with pytest.raises(ValueError, match="unknown task codes"):
        registry.register("zz-bad", config=C, per_task={"3a": C()})
    with pytest.raises(ValueError, match="kind"):
        registry.register("zz-bad", config=C, kind="swarm")  # type: ignore[arg-type]
    assert "zz-bad" not in registry.AGENTS


@dataclasses.dataclass(frozen=True)
class Demo:
    alpha: float = 0.4
    """a rate"""
    hidden: int = 10
    """units"""
    flag: bool = False
    """a switch"""
    forces: tuple[float, ...] = (1.0, 2.0)
    """a tuple"""
    act: typing.Literal["tanh", "logistic"] = "tanh"
    """a choice"""
    cap: int | None = None
    """optional"""

    def __post_init__(self):
        if self.alpha <= 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")


def test_overrides_are_coerced_by_type():
    c = apply_overrides(
        Demo(),
        parse_sets(
            ["alpha=0.2", "hidden=12", "flag=true", "forces=0.5, 3", "act=logistic", "cap=7"]
        ),
    )
    assert c == Demo(alpha=0.2, hidden=12, flag=True, forces=(0.5, 3.0), act="logistic", cap=7)
    assert apply_overrides(Demo(cap=3), {"cap": "none"}).cap is None


@pytest.mark.parametrize(
    "item, fragment",
    [
        ("alpah=0.2", "did you mean 'alpha'"),
        ("alpha=fast", "alpha='fast': expected float"),
        ("hidden=1.5", "expected int"),
        ("flag=maybe", "expected bool"),
        ("act=relu", "expected one of 'tanh', 'logistic'"),
        ("forces=1,x", "expected tuple"),
        ("alpha=-1", "alpha must be positive, got -1.0"),
    ],
)
def test_bad_overrides_name_the_value(item, fragment):
    with pytest.raises(ConfigError, match=fragment):
        apply_overrides(Demo(), parse_sets([item]))


def test_malformed_set_items():
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_sets(["alpha"])


def test_coerce_accepts_python_values_from_records():
    assert coerce("forces", [1, 2], tuple[float, ...]) == (1.0, 2.0)
    assert coerce("flag", True, bool) is True


def test_config_for_unknown_task():
    e = registry.get("q-mlp")
    with pytest.raises(ConfigError, match="has no parameters for task"):
        e.config_for("3c")


def test_code_version_tracks_the_module_source():
    e = registry.get("random")
    assert len(e.code_version) == 12 and e.code_version == registry.get("random").code_version
    bumped = dataclasses.replace(e, version="2")
    assert bumped.code_version != e.code_version
