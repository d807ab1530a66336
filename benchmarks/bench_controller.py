"""Speed of the memory controller per environment step, as ratios to CartPole-v1's step.

Goals (issue #7), on this machine: a learning step of the full controller costs at most 100 µs
and a greedy acting step at most 20 µs, both also stated as ratios to gymnasium's ``CartPole-v1``
``step()`` timed in the same process, in blocks interleaved with the controller's (the machine is
shared and noisy, so the ratio is the figure that travels).

What is timed, per task (1b, the headline task, and 2b), seed 0, default config:

* **learning step**: after ``WARM`` learning steps (memory full, trees grown, NCA refitted), the
  CPU time of ``STEPS`` further learning steps through the whole-episode door
  (``study.fastloop.run_steps``, as the runner drives it), divided by the steps. It includes the
  physics, episode starts and the NCA refits that fall in the window (Python, in
  ``begin_episode``).
* **greedy step**: the same for ``STEPS`` steps with learning off (the 100,000-step test's cost).

    python benchmarks/bench_controller.py            # writes benchmarks/results/bench_controller.md
    python benchmarks/bench_controller.py --quick    # fewer steps, prints only
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from functools import partial

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import RESULTS, between_cartpole, commit, emit, medians  # noqa: E402
from bench_agents import drive  # noqa: E402  (same folder: the whole-episode driver)

import envs  # noqa: E402
from envs.cartpole import NPoleCartEnv  # noqa: E402
from study import registry  # noqa: E402

OUT = RESULTS / "bench_controller.md"
GOAL_LEARN_US = 100.0
GOAL_GREEDY_US = 20.0
WARM = 20_000
STEPS = 20_000


def controller_step_s(task_code: str, warm: int, steps: int) -> tuple[float, float, dict]:
    """(learning s/step, greedy s/step, facts) of the default controller on ``task_code``."""
    entry = registry.get("memory-controller")
    task = envs.task(task_code)
    agent = entry.factory(task, entry.config_for(task.code), np.random.default_rng(0))
    env = NPoleCartEnv(task)
    env.reset(seed=0)
    drive(env, agent, warm, True)
    t0 = time.process_time()
    drive(env, agent, steps, True)
    learn_s = (time.process_time() - t0) / steps
    t0 = time.process_time()
    drive(env, agent, steps, False)
    greedy_s = (time.process_time() - t0) / steps
    facts = {
        "chunks": agent.chunks,
        "capacity": agent.config.capacity,
        "nca_refits": agent.refits,
        "critic_leaves": int(((agent.state.critic.n_nodes + 1) // 2).sum()),
    }
    return learn_s, greedy_s, facts


def measure(task_code: str, repeats: int, warm: int, steps: int) -> dict:
    controller_step_s(task_code, 200, 200)  # compile, warm caches
    runs, cart = between_cartpole(partial(controller_step_s, task_code, warm, steps), repeats)
    learn_s, c, learn_ratio = medians([ls for ls, _, _ in runs], cart)
    greedy_s, _, greedy_ratio = medians([gs for _, gs, _ in runs], cart)
    row = {
        "task": task_code,
        "learn_us": 1e6 * learn_s,
        "greedy_us": 1e6 * greedy_s,
        "cartpole_us": 1e6 * c,
        "learn_ratio": learn_ratio,
        "greedy_ratio": greedy_ratio,
        **runs[-1][2],  # the facts of the last repeat
    }
    print(row, flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps; print, do not write")
    args = ap.parse_args()
    registry.load_builtin()
    repeats = 1 if args.quick else 3
    warm, steps = (2_000, 2_000) if args.quick else (WARM, STEPS)
    rows = [measure(t, repeats, warm, steps) for t in ("1b", "2b")]
    lines = [
        "# Memory controller: cost per environment step",
        "",
        f"- command: `python benchmarks/bench_controller.py`; commit `{commit(short=False)}`",
        f"- machine: {platform.machine()}, {platform.python_version()}, "
        f"{os.cpu_count()} CPUs (shared with other jobs: ratios are the figures that travel)",
        f"- default config, seed 0; {warm:,} learning steps of warm-up, then {steps:,} learning "
        f"and {steps:,} greedy steps timed (physics, episode starts and NCA refits included); "
        f"median of {repeats} repeats, CartPole-v1 timed before and after each",
        f"- goals: learning step ≤ {GOAL_LEARN_US:g} µs, greedy step ≤ {GOAL_GREEDY_US:g} µs",
        "",
        "| task | learning µs/step | ×CartPole-v1 | meets | greedy µs/step | ×CartPole-v1 | meets "
        "| CartPole-v1 µs | chunks | NCA refits | critic leaves |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['learn_us']:.1f} | {r['learn_ratio']:.2f} | "
            f"{'yes' if r['learn_us'] <= GOAL_LEARN_US else 'no'} | {r['greedy_us']:.1f} | "
            f"{r['greedy_ratio']:.2f} | {'yes' if r['greedy_us'] <= GOAL_GREEDY_US else 'no'} | "
            f"{r['cartpole_us']:.1f} | {r['chunks']}/{r['capacity']} | {r['nca_refits']} | "
            f"{r['critic_leaves']} |"
        )
    emit("\n".join(lines) + "\n", OUT, write=not args.quick)


if __name__ == "__main__":
    main()
