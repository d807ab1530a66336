"""Sweep profiles for ``study reproduce`` and ``study check``: sweeps written as data.

``quick`` is the README's main job and CI's regression baseline: it must finish within ten
minutes on a 2-core machine. ``full`` is the paper's protocol (50 runs per method and task, as in
Gomez et al. 2008) with the budgets stated below; README says what it costs.

``quick`` and ``full`` sweep every registered method of the paper's Table 1 (``paper_table=True``)
on the tasks it has parameters for. ``paper`` sweeps **every** registered method (the paper's
rows and the anchors beside them) and writes the paper's Table 1 (``results/paper/table1.md``);
:meth:`Profile.cheaper` gives the reduced version ``study reproduce --seeds/--budget-scale`` runs.
``sb3`` is issue #11's deep-RL sweep (PPO, RecurrentPPO, DQN, 10 seeds per task) with exactly the
budgets of the records in ``results/sb3/``, so ``study reproduce --profile sb3`` resumes that
folder, and ``--dry-run`` says what is left of it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from envs.tasks import unknown_name
from study import registry
from study.spec import Budgets, RunSpec

__all__ = ["Profile", "PROFILES", "profile"]


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    seeds: Mapping[str, tuple[int, ...]]
    """Seeds per task."""
    budgets: Mapping[str, Budgets]
    """Budgets per task."""
    agent_names: tuple[str, ...] = ()
    """The methods to sweep; empty: every registered method of the paper's Table 1 (or every
    registered method, with ``all_methods``)."""
    all_methods: bool = False
    """Sweep every registered method, not only the paper's Table 1 rows."""
    exclude: tuple[str, ...] = ()
    """Registered methods never swept (with ``all_methods``)."""
    note: str = ""
    """What differs from the profile as defined (a cheaper version says so here)."""
    agent_budgets: Mapping[str, Mapping[str, Budgets]] = field(default_factory=dict)
    """{agent: {task: budgets}}: a method's own budgets where the task's would cost too much
    (a slow method in a quick profile); the task's budgets otherwise."""
    deterministic: bool = False
    """Whether only episode budgets can end its runs (CPU caps are safety nets that do not bind
    on the reference machine): then the same code gives the same counts, run by run, and
    ``study check`` compares exactly."""
    paper_tables: bool = True
    """Whether ``study reproduce`` (and ``study report --profile``) also write the paper's Table 1
    and its companions (``table1.md``, ``table-1a.md``, ...: a row for each of the paper's methods,
    run or not). Off for a profile of methods outside the paper's table (``sb3``), whose folder
    gets only its own tables."""

    @property
    def first_table(self) -> str:
        """The table ``study reproduce`` prints: the paper's Table 1 if written, else the
        folder's own."""
        return "table1.md" if self.paper_tables and "2b" in self.seeds else "table.md"

    def agents(self) -> list[str]:
        if self.agent_names:
            return [registry.get(a).name for a in self.agent_names]
        registry.load_builtin()
        return sorted(
            n
            for n, e in registry.AGENTS.items()
            if (e.paper_table or self.all_methods) and n not in self.exclude
        )

    def cheaper(self, seeds: Sequence[int] | None = None, budget_scale: float = 1.0) -> Profile:
        """This profile with other seeds (every task) and/or every budget multiplied by
        ``budget_scale`` (episodes and steps rounded up; at least 1). Its ``note`` says so."""
        if not (math.isfinite(budget_scale) and budget_scale > 0):
            raise ValueError(f"--budget-scale must be a positive number, got {budget_scale!r}")
        if seeds is None and budget_scale == 1.0:
            return self
        notes = []
        new_seeds = self.seeds
        if seeds is not None:
            if not seeds:
                raise ValueError("--seeds selects no seed")
            new_seeds = {t: tuple(seeds) for t in self.seeds}
            notes.append(
                f"seeds {_ranges(seeds)} on every task (the profile's own: "
                + "; ".join(f"{t} {_ranges(s)}" for t, s in self.seeds.items())
                + ")"
            )
        budgets, agent_budgets = self.budgets, self.agent_budgets
        if budget_scale != 1.0:
            budgets = {t: _scale(b, budget_scale) for t, b in self.budgets.items()}
            agent_budgets = {
                a: {t: _scale(b, budget_scale) for t, b in per.items()}
                for a, per in self.agent_budgets.items()
            }
            notes.append(f"every budget x {budget_scale:g}")
        return dataclasses.replace(
            self,
            seeds=new_seeds,
            budgets=budgets,
            agent_budgets=agent_budgets,
            deterministic=self.deterministic and budget_scale == 1.0,
            note="; ".join(filter(None, [self.note, *notes])),
        )

    @property
    def tasks(self) -> list[str]:
        return list(self.seeds)

    def specs(self) -> list[RunSpec]:
        """Every run of the profile: each method on each of its tasks, with the task's seeds.

        Ordered seed by seed (the first seed of every task and method, then the second, ...), so
        a sweep stopped part-way, to be resumed in another session, leaves every row of every
        table with runs rather than some tables complete and others empty."""
        from study import sweep  # late: sweep imports the runner, which needs the registry

        cells: list[list[RunSpec]] = []
        for task in self.tasks:
            for a in self.agents():
                if task not in registry.get(a).per_task:
                    continue
                budgets = self.agent_budgets.get(a, {}).get(task, self.budgets[task])
                cells.append(sweep.plan([task], [a], self.seeds[task], budgets=budgets))
        if not cells:
            raise ValueError(f"profile {self.name!r} has no runs: no method runs on its tasks")
        longest = max(len(c) for c in cells)
        return [c[i] for i in range(longest) for c in cells if i < len(c)]


PROFILES: dict[str, Profile] = {
    p.name: p
    for p in (
        Profile(
            name="quick",
            description="10 seeds on 1a/1b, 3 on 2a/2b, short budgets (< 10 min on 2 cores)",
            deterministic=True,
            seeds={
                "1a": tuple(range(10)),
                "1b": tuple(range(10)),
                "2a": (0, 1, 2),
                "2b": (0, 1, 2),
            },
            budgets={
                # Episode budgets keep the profile deterministic (study check relies on it); the
                # CPU caps are a safety net that does not bind on the reference machine.
                # (the slowest run here takes 63 CPU s of its 300; a machine 4x slower is safe)
                "1a": Budgets(max_episodes=20_000, max_cpu_s=300.0),
                "1b": Budgets(max_episodes=40_000, max_cpu_s=200.0),
                "2a": Budgets(max_episodes=20_000, max_cpu_s=60.0),
                "2b": Budgets(max_episodes=20_000, max_cpu_s=60.0),
            },
            # The slow methods get short episode budgets here: the quick profile is a regression
            # check that must finish in minutes, not a measurement of what they reach.
            agent_budgets={
                # (1a: with the widths in unit-interval units, the default since 2026-12-20,
                # its trials are long: the slowest of these 100-episode runs takes 39 CPU s)
                "sarsa-caba": {
                    "1a": Budgets(max_episodes=100, max_cpu_s=300.0),
                    "1b": Budgets(max_episodes=300, max_cpu_s=120.0),
                    "2a": Budgets(max_episodes=100, max_cpu_s=60.0),
                    "2b": Budgets(max_episodes=100, max_cpu_s=60.0),
                },
                "sarsa-cmac": {
                    "1a": Budgets(max_episodes=3_000, max_cpu_s=120.0),
                    "1b": Budgets(max_episodes=3_000, max_cpu_s=120.0),
                    "2a": Budgets(max_episodes=1_000, max_cpu_s=60.0),
                    "2b": Budgets(max_episodes=1_000, max_cpu_s=60.0),
                },
                "vaps": {
                    "1a": Budgets(max_episodes=2_000, max_cpu_s=60.0),
                    "1b": Budgets(max_episodes=2_000, max_cpu_s=60.0),
                    "2a": Budgets(max_episodes=500, max_cpu_s=60.0),
                    "2b": Budgets(max_episodes=500, max_cpu_s=60.0),
                },
                # the controller's greedy reading solves most 1b seeds within a few thousand
                # episodes (results/memory-controller/): 3,500 lets the check see it learn
                "memory-controller": {
                    "1a": Budgets(max_episodes=3_500, max_cpu_s=300.0),
                    "1b": Budgets(max_episodes=3_500, max_cpu_s=300.0),
                    "2a": Budgets(max_episodes=100, max_cpu_s=60.0),
                    "2b": Budgets(max_episodes=100, max_cpu_s=60.0),
                },
            },
        ),
        Profile(
            name="smoke",
            description="2 seeds, tiny budgets: exercises the whole pipeline in seconds (tox, CI)",
            deterministic=True,
            seeds={"1a": (0, 1), "1b": (0, 1), "2b": (0,)},
            budgets={
                "1a": Budgets(max_episodes=100),
                "1b": Budgets(max_episodes=100),
                "2b": Budgets(max_episodes=60),
            },
        ),
        Profile(
            name="paper",
            description=(
                "the paper's Table 1 and its companions: every registered method, 50 seeds per "
                "task (Gomez 2008's protocol), budgets stated in README"
            ),
            all_methods=True,
            # the uniformly random policy is the harness's test fixture, not a method: it never
            # learns, so every run would spend its whole budget
            exclude=("random",),
            seeds={t: tuple(range(50)) for t in ("1a", "1b", "2a", "2b")},
            budgets={
                # Episodes: ten times the slowest published mean of a method that solves the task
                # (1b SARSA-CABA 15,617; 2a RWG 474,329 networks). CPU: ten times the slowest
                # published CPU figure on one pole (1a SARSA-CABA 1,713 s is 1.5 GHz Xeon time;
                # a run here is about 10x faster per step), an hour on two poles, where Gomez
                # 2008 gave the value methods about 12 hours without progress.
                "1a": Budgets(max_episodes=200_000, max_cpu_s=1800.0),
                "1b": Budgets(max_episodes=200_000, max_cpu_s=1800.0),
                "2a": Budgets(max_episodes=5_000_000, max_cpu_s=3600.0),
                "2b": Budgets(max_episodes=5_000_000, max_cpu_s=3600.0),
            },
            # Deep RL (issue #11): its learning-rate schedules need the run's length in time
            # steps, so these methods get step budgets: 2 M steps on one pole, 10 M on two.
            agent_budgets={
                name: {
                    "1a": Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=3600.0),
                    "1b": Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=3600.0),
                    "2a": Budgets(max_episodes=None, max_steps=10_000_000, max_cpu_s=7200.0),
                    "2b": Budgets(max_episodes=None, max_steps=10_000_000, max_cpu_s=7200.0),
                }
                for name in ("ppo", "recurrent-ppo", "dqn")
            },
        ),
        Profile(
            name="sb3",
            description=(
                "issue #11's deep-RL anchors (PPO, RecurrentPPO, DQN through stable-baselines3): "
                "10 seeds per task, the budgets of results/sb3/"
            ),
            agent_names=("ppo", "recurrent-ppo", "dqn"),
            paper_tables=False,
            seeds={t: tuple(range(10)) for t in ("1a", "1b", "2a", "2b")},
            # Step budgets (their learning-rate schedules need the run's length): 2 M steps on
            # one pole, 10 M on two, as the issue asks. CPU caps: 1,200 s on one pole (PPO's 1b
            # runs in results/sb3 that used their 2 M steps took 590-668 CPU s; DQN's 1b runs are
            # stopped by the cap after 0.49-0.65 M steps: README *Deep RL*), 4,000 s on two.
            budgets={
                "1a": Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=1200.0),
                "1b": Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=1200.0),
                "2a": Budgets(max_episodes=None, max_steps=10_000_000, max_cpu_s=4000.0),
                "2b": Budgets(max_episodes=None, max_steps=10_000_000, max_cpu_s=4000.0),
            },
            # RecurrentPPO costs several times PPO's CPU a step (benchmarks/results/bench_sb3.md):
            # 1,200 s would end its one-pole runs long before 2 M steps, so it gets 3,600 s there
            # (the paper profile's deep-RL one-pole cap).
            agent_budgets={
                "recurrent-ppo": {
                    t: Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=3600.0)
                    for t in ("1a", "1b")
                },
            },
        ),
        Profile(
            name="full",
            description="50 seeds per task (Gomez 2008's protocol); one CPU-hour cap per run",
            seeds={t: tuple(range(50)) for t in ("1a", "1b", "2a", "2b")},
            budgets={
                "1a": Budgets(max_episodes=200_000, max_cpu_s=3600.0),
                "1b": Budgets(max_episodes=200_000, max_cpu_s=3600.0),
                "2a": Budgets(max_episodes=1_000_000, max_cpu_s=3600.0),
                "2b": Budgets(max_episodes=1_000_000, max_cpu_s=3600.0),
            },
        ),
    )
}


def _scale(b: Budgets, k: float) -> Budgets:
    up = lambda v: None if v is None else max(1, math.ceil(v * k))  # noqa: E731
    return Budgets(
        max_episodes=up(b.max_episodes),
        max_steps=up(b.max_steps),
        max_cpu_s=None if b.max_cpu_s is None else b.max_cpu_s * k,
    )


def _ranges(seeds: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2,5"``."""
    s = sorted(set(seeds))
    out, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        out.append(str(s[i]) if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ",".join(out)


def profile(name: str) -> Profile:
    if name not in PROFILES:
        raise unknown_name("profile", name, list(PROFILES))
    return PROFILES[name]
