"""What the ``paper`` profile costs, in CPU-hours: measured on the runs done, extrapolated.

For every (method, task) of the profile, from every committed ``results/*/runs.csv`` row of that
method and task (whatever its budget):

* ``p``: the share of runs that solved; ``cpu_solved``: their median CPU seconds;
* ``cpu_per_eval``: the median CPU seconds per evaluation over all runs (per environment step,
  ``cpu_per_step``, for a method whose budget is in steps: the deep-RL methods).

A paper-profile run is then expected to cost ``p·cpu_solved + (1 − p)·min(cap, episodes ×
cpu_per_eval)`` (``steps × cpu_per_step`` for a step budget), with the method's own budgets where
the profile gives it some: a solved run what solved runs cost here, an unsolved run its budget.
Both are conservative: the runs here had smaller budgets, so ``p`` is a lower bound of the paper
profile's success rate (more runs would solve, and stop early). Methods without runs on a task
are listed and costed at their CPU cap (the worst case). The output is a markdown table::

    python benchmarks/paper_cost.py > benchmarks/results/paper_cost.md
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
from _common import ROOT, commit

sys.path.insert(0, str(ROOT))

from study import profiles, registry  # noqa: E402


def _committed() -> list[Path]:
    """The runs.csv files git tracks (a local, ignored folder such as results/quick is not
    evidence a reader can check)."""
    out = subprocess.run(
        ["git", "ls-files", "results/*/runs.csv"], cwd=ROOT, capture_output=True, text=True
    )
    return [ROOT / line for line in out.stdout.split()]


def _runs() -> pd.DataFrame:
    frames = []
    for path in _committed():
        df = pd.read_csv(path)
        if {"task", "agent", "solved", "evaluations", "cpu_s"} <= set(df.columns):
            frames.append(df.assign(folder=path.parent.name))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _budget(b) -> str:
    size = f"{b.max_steps:,} steps" if b.max_steps else f"{b.max_episodes:,} episodes"
    return f"{size}, {b.max_cpu_s:,.0f} CPU s"


def main() -> None:
    prof = profiles.profile("paper")
    runs = _runs()
    rows = []
    for spec_task in prof.tasks:
        b = prof.budgets[spec_task]
        for agent in prof.agents():
            n_seeds = len(prof.seeds[spec_task])
            g = runs[(runs["task"] == spec_task) & (runs["agent"] == agent)] if len(runs) else runs
            if spec_task not in registry.get(agent).per_task:
                continue
            ab = prof.agent_budgets.get(agent, {}).get(spec_task, b)  # its own, if any
            cap = ab.max_cpu_s or math.inf
            if len(g) == 0:
                per_run, basis = cap, "no runs here: costed at its CPU cap"
            else:
                solved = g["solved"].astype(bool)
                p = solved.mean()
                cpu_solved = g.loc[solved, "cpu_s"].median() if solved.any() else 0.0
                if ab.max_episodes is None and ab.max_steps is not None:
                    unit, size, spent = "steps", ab.max_steps, g["env_steps"]
                else:
                    unit, size, spent = "episodes", ab.max_episodes, g["evaluations"]
                per_unit = (g["cpu_s"] / spent.clip(lower=1)).median()
                unsolved = min(cap, (size or math.inf) * per_unit)
                per_run = p * cpu_solved + (1 - p) * unsolved
                folders = ", ".join(sorted(g["folder"].unique()))
                basis = (
                    f"{len(g)} runs ({folders}): {solved.sum()} solved, median "
                    f"{cpu_solved:.3g} s; unsolved cost min({cap:,.0f} s, {size or math.inf:,} "
                    f"{unit} x {per_unit:.2g} s)"
                )
            rows.append((spec_task, agent, n_seeds, per_run, n_seeds * per_run / 3600, basis))
    table = pd.DataFrame(
        rows, columns=["task", "method", "seeds", "cpu_s_per_run", "cpu_hours", "basis"]
    )
    total = table["cpu_hours"].sum()
    print("# What `study reproduce --profile paper` costs\n")
    print(
        "Command: `python benchmarks/paper_cost.py > benchmarks/results/paper_cost.md` at "
        f"commit {commit()}, from the `runs.csv` files committed there (method in its "
        "docstring: measured on the committed runs, extrapolated).\n"
    )
    print(
        "Budgets per run: "
        + "; ".join(
            f"{t}: {b.max_episodes:,} episodes/networks, {b.max_cpu_s:,.0f} CPU s"
            for t, b in prof.budgets.items()
        )
        + "; "
        + "; ".join(
            f"{a}: " + ", ".join(f"{t} {_budget(b)}" for t, b in tb.items())
            for a, tb in prof.agent_budgets.items()
        )
        + ".\n"
    )
    print("| task | method | seeds | expected CPU s per run | CPU-hours | basis |")
    print("|---|---|--:|--:|--:|---|")
    for r in table.itertuples(index=False):
        print(
            f"| {r.task} | {r.method} | {r.seeds} | {r.cpu_s_per_run:,.0f} | "
            f"{r.cpu_hours:,.1f} | {r.basis} |"
        )
    by_task = table.groupby("task")["cpu_hours"].sum()
    print(
        f"\n**Total: {total:,.0f} CPU-hours** ("
        + ", ".join(f"{t} {h:,.0f}" for t, h in by_task.items())
        + f"); on 2 cores about {total / 2 / 24:,.1f} days of wall time, on a 100-core "
        f"Dask cluster about {total / 100:,.1f} hours. "
        "A cheaper version: `study reproduce --profile paper --seeds 0-9 --budget-scale 0.1` "
        f"costs at most about {total * 0.1 * 10 / 50:,.0f} CPU-hours by the same estimate "
        "(every cost scales at most linearly with the budgets)."
    )


if __name__ == "__main__":
    main()
