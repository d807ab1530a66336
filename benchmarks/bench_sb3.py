"""Wall and CPU seconds per million environment steps of the stable-baselines3 methods (issue #11).

Each figure is a **short measurement, extrapolated**: one learning run of ``STEPS`` environment
steps (learning and greedy tests together; the benchmark's protocol, so tests end when the greedy
policy fails) per method and task, seed 0, default config, one torch thread, after a warm-up run
in the same process (so torch's import and first-call costs are not in it), divided by its steps
and multiplied by 10^6. A learner's cost per step changes as it learns (longer episodes mean fewer
resets; a greedy test that balances long costs only inference), so the figure is the early-phase
cost, not a promise for a 2 M-step run. The ratio to gymnasium's CartPole-v1 ``step()`` timed in
the same process is given as well (house rule: speed is a ratio, the machine is shared).

    python benchmarks/bench_sb3.py            # writes benchmarks/results/bench_sb3.md
    python benchmarks/bench_sb3.py --quick    # 5,000 steps, prints only
"""

from __future__ import annotations

import argparse
import os
from functools import partial

os.environ.setdefault("OMP_NUM_THREADS", "1")

from _common import RESULTS, between_cartpole, emit, stamp  # noqa: E402

from study import registry, runner  # noqa: E402
from study.spec import Budgets  # noqa: E402

OUT = RESULTS / "bench_sb3.md"
STEPS = 10_000
CASES = [(m, t) for m in ("ppo", "recurrent-ppo", "dqn") for t in ("1a", "1b")]


def measure(steps: int) -> list[dict]:
    rows = []
    for agent, task in CASES:
        warm = runner.build_spec(task, agent, 1, budgets=Budgets(max_steps=500))
        runner.run(warm)
        spec = runner.build_spec(task, agent, 0, budgets=Budgets(max_steps=steps))
        [rec], [cart] = between_cartpole(partial(runner.run, spec), 1)
        n = rec["env_steps"]
        rows.append(
            {
                "agent": agent,
                "task": task,
                "steps": n,
                "episodes": rec["learning_episodes"],
                "outcome": rec["outcome"],
                "cpu_per_M": rec["cpu_s"] / n * 1e6,
                "wall_per_M": rec["wall_s"] / n * 1e6,
                "ratio": rec["cpu_s"] / n / cart,
            }
        )
        print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5,000 steps; print, do not write")
    args = ap.parse_args()
    registry.load_builtin()
    steps = 5_000 if args.quick else STEPS
    rows = measure(steps)
    import stable_baselines3
    import torch

    lines = [
        "# stable-baselines3 methods: CPU and wall seconds per million environment steps",
        "",
        stamp(
            __file__,
            f"stable-baselines3 {stable_baselines3.__version__}, torch {torch.__version__}",
        ),
        f"One run of {steps:,} environment steps per row (seed 0, default config, learning and "
        "tests), after a warm-up run; **extrapolated** ×10⁶/steps from that short run (early "
        "learning phase). Wall seconds are on a machine shared by several processes (2 cores), "
        "so wall ≥ CPU is contention, not the method.",
        "",
        "| method | task | steps | learning episodes | CPU s / M steps | wall s / M steps "
        "| CPU ratio to CartPole-v1 step |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['agent']} | {r['task']} | {r['steps']:,} | {r['episodes']:,} | "
            f"{r['cpu_per_M']:,.0f} | {r['wall_per_M']:,.0f} | {r['ratio']:,.0f} |"
        )
    emit("\n".join(lines) + "\n", OUT, write=not args.quick)


if __name__ == "__main__":
    main()
