"""Where CMA-ES's 2a mean goes: its median is Gomez's mean, its mean 6.7x it (#10).

``results/cma-es`` solves 2a in 50 of 50 runs with a median of 1,024 networks but a mean of
6,009 (Gomez et al. 2008: 895): a few runs take tens of thousands. ``agents.cma_es`` restarts
``cma`` from the same start (mean 0, σ₀, the same λ) whenever ``cma`` stops on its own
termination criteria. This script runs the same searches again, seeded and counted as the
harness's runner seeds and counts them (``_population``), checks the default's counts against
the committed records, and says for each run how many restarts it took and how many networks
went to strategies that were later abandoned. Beside it, two restart rules from the CMA-ES
literature, made here by wrapping ``agents.cma_es.CMAES`` (diagnostics, not registered
readings; the committed records stay current):

* ``ipop``: each restart doubles λ (IPOP-CMA-ES, Auger & Hansen 2005), the standard remedy for
  a search that converges prematurely;
* ``2x popsize``: twice ``cma``'s default λ from the start, no other change.

    python benchmarks/cma_es_tail.py           # 2a, 50 seeds; writes results/cma_es_tail.md
    python benchmarks/cma_es_tail.py --quick   # 10 seeds, prints only
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import replace

from _common import RESULTS, emit, stamp
from _population import BUDGET, agreement, counting_evaluate, method_rng, summary

from agents.cma_es import CMAES, PER_TASK, default_popsize
from agents.networks import network_of
from envs.tasks import TASKS
from study.protocol import StopRun

OUT = RESULTS / "cma_es_tail.md"
#: The committed runs' CPU budget (results/cma-es).
CPU_S = 30.0
#: Gomez et al. 2008, Table 3 (2a, standard fitness): CMA-ES's mean networks.
PUBLISHED = 895
READINGS = ("default", "ipop", "2x popsize")


class _Watched(CMAES):
    """CMAES that notes the evaluations spent when each restart happens (and, for ``ipop``,
    doubles λ at each)."""

    def __init__(self, *args, run: dict, ipop: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._run, self._ipop = run, ipop
        run["restart_at"] = []

    def strategy(self):
        if self.restarts:  # called for a restart (the first call builds the first strategy)
            self._run["restart_at"].append(self._run["evaluations"])
            if self._ipop:
                self.popsize *= 2
        return super().strategy()


def search(code: str, seed: int, reading: str) -> dict:
    task = TASKS[code]
    config = PER_TASK[code]
    run: dict = {"seed": seed}
    if reading == "2x popsize":
        config = replace(config, popsize=2 * default_popsize(network_of(task, config).n_weights))
    method = _Watched(task, config, method_rng(seed), run=run, ipop=reading == "ipop")
    with contextlib.suppress(StopRun):
        method.run(counting_evaluate(task, run, cpu_s=CPU_S))
    run["restarts"] = method.restarts
    return run


def row(code: str, reading: str, runs: list[dict], same: str) -> str:
    solved, median, _, mean = summary(runs)
    restarted = [r for r in runs if r["restarts"]]
    wasted = sum(r["restart_at"][-1] for r in restarted if r["restart_at"])
    total = sum(r["evaluations"] for r in runs)
    return (
        f"| {code} | {reading} | {solved} | {median} | {mean} | {len(restarted)} | "
        f"{max((r['restarts'] for r in runs), default=0)} | {wasted / total:.0%} | "
        f"{PUBLISHED:,} | {same} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 seeds, prints only")
    args = ap.parse_args()
    seeds = range(10 if args.quick else 50)
    code = "2a"
    lines = [
        "# CMA-ES on 2a: where the mean goes, and two restart rules",
        "",
        stamp(__file__, processor=False),
        f"Seeds {seeds[0]}–{seeds[-1]}, seeded as the harness seeds them; at most {BUDGET:,} "
        f"networks or {CPU_S:g} CPU s a run. *Median*: over all runs, an unsolved run counted "
        "as never solving; *mean*: over solved runs (as Gomez et al. 2008 report it). "
        "*Before the last restart*: the share of all networks spent by strategies that a "
        "restart later abandoned (the networks before each run's last restart).",
        "",
        "| task | restarts | solved | median | mean over solved | runs that restarted "
        "| most restarts in a run | networks before the last restart | published mean "
        "| identical to `results/cma-es` |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    per_seed: dict[str, list[dict]] = {}
    for reading in READINGS:
        runs = [search(code, s, reading) for s in seeds]
        per_seed[reading] = runs
        same = "—"
        if reading == "default":
            same = f"{agreement(runs, code, 'cma-es')} of {len(runs)}"
        lines.append(row(code, reading, runs, same))
        print(lines[-1], flush=True)
    slow = sorted(per_seed["default"], key=lambda r: -r["evaluations"])[:10]
    lines += [
        "",
        "The ten slowest default runs (networks; restarts; networks when each restart began) "
        "and the same seeds under the other rules:",
        "",
        "| seed | default | restarts at | " + " | ".join(READINGS[1:]) + " |",
        "|--:|--:|---|" + "--:|" * (len(READINGS) - 1),
    ]
    for r in slow:
        at = ", ".join(f"{a:,}" for a in r["restart_at"]) or "—"
        others = " | ".join(f"{per_seed[k][r['seed']]['evaluations']:,}" for k in READINGS[1:])
        lines.append(f"| {r['seed']} | {r['evaluations']:,} | {at} | {others} |")
    lines.append("")
    emit("\n".join(lines), OUT, write=not args.quick)


if __name__ == "__main__":
    main()
