"""Sweep throughput end to end: one worker, two local workers, a two-worker dask LocalCluster.

Target (issue #9): with 2 workers on 2 cores, >= 1.8 x the runs per minute of one worker.

Each configuration is a fresh ``python -m study run`` (interpreter start, imports, numba
compilation or its on-disk cache, cluster start-up, the runs, the reports), timed from outside;
the command's own "ran N runs in X s" (executor start-up, compilation and runs, no imports or
reports) is shown beside it. Two sweeps:

- *long*: 8 q-mlp runs on 1a, each cut by a step budget (``--max-steps``) with a test length no
  run reaches, so every run costs about the same CPU and the runs, not start-up, dominate;
- *short*: the same 8 runs cut at 300 episodes (~0.02 s each): almost pure start-up, which shows
  what each executor costs before the first run.

The machine is shared with other jobs, so the figures are noisy: a ratio below the target can be
the neighbours' load (the load average before and after each run is recorded).

    python benchmarks/bench_sweep.py            # writes benchmarks/results/bench_sweep.md
    python benchmarks/bench_sweep.py --quick    # smaller long sweep, prints only
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time

from _common import RESULTS, ROOT, commit, emit, utc_now

OUT = RESULTS / "bench_sweep.md"
RUNS = 8
TARGET = 1.8
CONFIGS = {
    "local, 1 worker": ["--workers", "1"],
    "local, 2 workers": ["--workers", "2"],
    "dask LocalCluster, 2 workers": ["--executor", "dask", "--workers", "2"],
}


def sweep_args(budget: list[str]) -> list[str]:
    return [
        "run",
        "--tasks",
        "1a",
        "--agents",
        "q-mlp",
        "--seeds",
        f"0-{RUNS - 1}",
        "--success-steps",
        "1000000000",  # no test reaches it: every run spends its whole budget
        "--no-progress",
        *budget,
    ]


def time_sweep(args: list[str]) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        cmd = [sys.executable, "-m", "study", *args, "--results", tmp]
        load0 = os.getloadavg()[0]
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its workers
        cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
        if out.returncode != 0:
            raise SystemExit(f"failed: {' '.join(cmd)}\n{out.stderr}")
        m = re.search(r"ran (\d+) runs in (\d+) s", out.stderr)
        if not m or int(m.group(1)) != RUNS:
            raise SystemExit(f"unexpected output of {' '.join(cmd)}:\n{out.stderr}")
        return {
            "wall": wall,
            "cpu": cpu,
            "sweep": float(m.group(2)),
            "load0": load0,
            "load1": os.getloadavg()[0],
        }


def bench(budget: list[str]) -> dict[str, dict[str, float]]:
    rows = {}
    for name, extra in CONFIGS.items():
        rows[name] = time_sweep([*sweep_args(budget), *extra])
        r = rows[name]
        print(
            f"  {name:<30} {r['wall']:7.1f} s  {60 * RUNS / r['wall']:6.1f} runs/min  "
            f"{r['cpu'] / r['wall']:.2f} cores used  (load {r['load0']:.1f} -> {r['load1']:.1f})",
            flush=True,
        )
    return rows


def table(rows: dict[str, dict[str, float]]) -> list[str]:
    base = rows["local, 1 worker"]["wall"]
    lines = [
        "| executor | wall s (end to end) | runs/min | ratio to 1 worker "
        "| sweep s (CLI's own count) | CPU s | cores used | load avg before -> after |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['wall']:.1f} | {60 * RUNS / r['wall']:.1f} | {base / r['wall']:.2f} "
            f"| {r['sweep']:.0f} | {r['cpu']:.0f} | {r['cpu'] / r['wall']:.2f} "
            f"| {r['load0']:.1f} -> {r['load1']:.1f} |"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a smaller long sweep; print only")
    opts = ap.parse_args()
    steps = 1_000_000 if opts.quick else 4_000_000
    long_budget = ["--max-steps", str(steps)]
    short_budget = ["--max-episodes", "300"]
    print(f"long sweep: {RUNS} q-mlp runs on 1a, {steps:,} steps each")
    long_rows = bench(long_budget)
    print(f"short sweep: {RUNS} q-mlp runs on 1a, 300 episodes each")
    short_rows = bench(short_budget)

    import distributed
    import numba

    ratios = {
        name: long_rows["local, 1 worker"]["wall"] / r["wall"]
        for name, r in long_rows.items()
        if name != "local, 1 worker"
    }
    verdict = "; ".join(
        f"{name}: {ratio:.2f}x ({'met' if ratio >= TARGET else 'not met'}, "
        f"on {long_rows[name]['cpu'] / long_rows[name]['wall']:.2f} cores used)"
        for name, ratio in ratios.items()
    )
    lines = [
        "# Sweep throughput (`benchmarks/bench_sweep.py`)",
        "",
        "- command: `python benchmarks/bench_sweep.py`",
        f"- commit: {commit()} (+ uncommitted work); date: {utc_now()}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, **shared with other jobs** "
        f"(load average in the table); Python {platform.python_version()}, "
        f"numba {numba.__version__}, distributed {distributed.__version__}",
        "",
        "Each row is one fresh `python -m study run` timed from outside: interpreter start, "
        "imports, numba compilation or loading its on-disk cache (once in the parent for the "
        "local pool, which forks; once per worker for dask, whose workers are spawned), cluster "
        "start-up, the runs, and the reports. The CLI's own count leaves out imports and "
        "reports. *CPU s* is the CPU time of the command and all its workers; *cores used* = "
        "CPU s / wall s is how much of the machine the sweep actually got: two workers can only "
        "be twice as fast as one if they get two cores, which a machine shared with other jobs "
        "does not give (see the load average). One measurement per row: the ratios move by "
        "tenths between repeats.",
        "",
        f"## Long sweep: {RUNS} q-mlp runs on 1a, {steps:,} time steps each "
        "(target: 2 workers >= 1.8x one worker)",
        "",
        *table(long_rows),
        "",
        f"## Short sweep: {RUNS} q-mlp runs on 1a, 300 episodes each (start-up cost)",
        "",
        "Each run takes ~0.02 s, so this is the start-up of each executor, not throughput.",
        "",
        *table(short_rows),
        "",
        f"Verdict (long sweep): {verdict}. A ratio can reach the target only where the sweep "
        "gets about two cores; with fewer, judge the executors by the ratio of runs/min to "
        "cores used, or rerun on an idle machine.",
        "",
    ]
    emit("\n".join(lines), OUT, write=not opts.quick)


if __name__ == "__main__":
    main()
