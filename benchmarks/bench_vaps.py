"""Speed of VAPS per environment step, as a ratio to CartPole-v1's step (issue #8: goal ≤ 0.35×).

Measured like ``benchmarks/bench_agents.py`` (the same spec shape and the same interleaving): a
learning run of VAPS on task 1b, seed 0, a fixed number of environment steps (learning and
greedy tests together), through each door (``episode``: compiled whole episodes; ``step``: one
Python call per step), timed between two blocks of gymnasium's ``CartPole-v1`` ``step()`` in the
same process, the ratio of the two being the figure (the machine is shared and noisy).

A second row times the policy graph alone: a learning run on 2a, whose 7,776 observation cells
give the largest graph of the four tasks (about 560,000 logits), to show the per-step cost does
not grow with the graph (each step reads and traces two rows; the per-trial update touches only
the entries the trial wrote).

    python benchmarks/bench_vaps.py            # writes benchmarks/results/bench_vaps.md
    python benchmarks/bench_vaps.py --quick    # fewer repeats, prints only
"""

from __future__ import annotations

import argparse
import os
from functools import partial

os.environ.setdefault("OMP_NUM_THREADS", "1")

from _common import RESULTS, between_cartpole, emit, medians, stamp  # noqa: E402

from study import registry, runner  # noqa: E402
from study.spec import Budgets  # noqa: E402

OUT = RESULTS / "bench_vaps.md"
GOAL = 0.35
STEPS = 200_000


def method_step_s(task: str, door: str, steps: int) -> tuple[float, int]:
    spec = runner.build_spec(task, "vaps", 0, budgets=Budgets(max_steps=steps))
    record = runner.run(spec, door=door)
    return record["cpu_s"] / record["env_steps"], int(record["learning_episodes"])


def measure(repeats: int, steps: int) -> list[dict]:
    rows = []
    for task, door in (("1b", "episode"), ("1b", "step"), ("2a", "episode")):
        method_step_s(task, door, 2_000)  # compile, warm caches
        runs, cart = between_cartpole(partial(method_step_s, task, door, steps), repeats)
        m, c, ratio = medians([s for s, _ in runs], cart)
        rows.append(
            {
                "task": task,
                "door": door,
                "episodes": runs[-1][1],  # the learning trials of the last repeat
                "us_per_step": 1e6 * m,
                "cartpole_us": 1e6 * c,
                "ratio": ratio,
                "goal": GOAL if door == "episode" else None,
            }
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats; print, do not write")
    args = ap.parse_args()
    registry.load_builtin()
    repeats = 1 if args.quick else 3
    steps = 20_000 if args.quick else STEPS
    rows = measure(repeats, steps)
    lines = [
        "# VAPS: CPU per environment step, as a ratio to CartPole-v1",
        "",
        stamp(__file__),
        f"Seed 0, {steps:,} environment steps per timed run (learning and tests), default "
        f"config, median of {repeats} runs, each between two 20,000-step blocks of "
        "gymnasium's CartPole-v1 `step()`.",
        "",
        "| task | door | learning trials in the run | µs per step | CartPole-v1 µs | ratio "
        "| goal | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        goal = "" if r["goal"] is None else f"≤ {r['goal']}"
        met = "" if r["goal"] is None else ("yes" if r["ratio"] <= r["goal"] else "**no**")
        lines.append(
            f"| {r['task']} | {r['door']} | {r['episodes']:,} | {r['us_per_step']:.2f} | "
            f"{r['cartpole_us']:.2f} | {r['ratio']:.2f} | {goal} | {met} |"
        )
    emit("\n".join(lines) + "\n", OUT, write=not args.quick)


if __name__ == "__main__":
    main()
