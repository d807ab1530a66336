"""Start-up: a one-episode `study run` from a warm compiled-code cache (issue #9 goal: <= 4 s).

Runs ``python -m study run --tasks 1a --agents q-mlp --seeds 0 --max-episodes 1`` into a fresh
temporary folder five times (the first also warms the cache if it is cold) and reports each wall
time, its CPU time (user + sys of the command) and the machine's load average, so a figure taken
on a shared machine can be read for what it is. Everything a user waits for is in it:
interpreter start, imports, loading compiled kernels, the run, tables, plots, packed records.

    python benchmarks/bench_startup.py > benchmarks/results/bench_startup.md
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ROOT, commit, utc_now


def once(folder: Path) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "study", "run", "--tasks", "1a", "--agents", "q-mlp",
         "--seeds", "0", "--max-episodes", "1", "--no-progress", "--results", str(folder)],
        cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    head = commit()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(5):
            load = os.getloadavg()[0]
            wall, cpu = once(Path(tmp) / f"run{i}")
            rows.append((i, wall, cpu, load))
    warm = [w for i, w, _, _ in rows if i > 0]
    print("# Start-up of a one-episode run (`benchmarks/bench_startup.py`)\n")
    print(f"- command: `python benchmarks/bench_startup.py`; commit {head}; {utc_now()}")
    print(f"- machine: {os.cpu_count()} cores; Python {sys.version.split()[0]}\n")
    print("| run | wall s | CPU s | load average before |")
    print("|--:|--:|--:|--:|")
    for i, wall, cpu, load in rows:
        print(
            f"| {i}{' (cache warm-up)' if i == 0 else ''} | {wall:.2f} | {cpu:.2f} | {load:.2f} |"
        )
    med = statistics.median(warm)
    print(
        f"\nMedian of the warm runs: **{med:.2f} s** wall (goal <= 4 s: "
        f"{'met' if med <= 4 else 'not met'})."
    )


if __name__ == "__main__":
    main()
