"""How much the angle inputs' divisor moves the weight-search anchors on 1b and 2b (#10).

The env divides an observed pole angle by 0.52 rad on the velocity-free tasks 1b and 2b, and by
the failure angle (12° on one pole, 36° on two) on the full-state tasks 1a and 2a: the divisors
of Gomez's own neuroevolution code, the project's recorded decision (``docs/benchmark.md``
section 2). For a network a divisor is a fixed gain on that input's weights, so under a fixed
initial range (±10) and mutation scale it changes which controllers the search samples: on 1b
the failure-angle divisor makes the angle inputs 2.48 times larger, on 2b 0.83 times as large.
This script runs the anchors that search Gomez's network (``agents.networks``) under both
divisors on 1b and 2b, seeded and counted as the harness's runner seeds and counts them
(``_population``):

* ``0.52 rad`` (the env's): the committed runs' reading; CoSyNE's (with and without burst
  mutation) and CMA-ES's counts are checked against ``results/cosyne``,
  ``results/cosyne-noburst`` and ``results/cma-es`` run for run (the column says how many
  agree: CMA-ES goes through BLAS, so a record made on another kind of machine can differ, and
  the no-burst records were made at an earlier commit);
* ``failure angle``: θ / 12° on 1b, θ / 36° on 2b, everything else unchanged.

RWG is shown as the networks a success takes in expectation, 1/p, p estimated from
``RWG_DRAWS`` networks drawn as ``agents.rwg`` draws them (uniform in ±10), with an exact
Poisson 95% interval; its mean over runs estimates the same number (``results/rwg``: 12,394 on
1b, 1,301,315 on 2b). Guessing has no search of its own, so its row measures what the divisor
does to the share of good networks alone.

It is a diagnostic: the env and every registered method are unchanged; each method is handed a
copy of the task whose observation uses the other divisor (:class:`Rescaled`)::

    python benchmarks/anchor_angle_divisor.py          # 1b, 2b, 50 seeds; writes the .md
    python benchmarks/anchor_angle_divisor.py --quick  # 10 seeds, fewer RWG draws, prints only
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, fields, replace

import numpy as np
from _common import RESULTS, emit, stamp
from _population import SUCCESS, agreement, counting_evaluate, method_rng, summary
from scipy import stats

from agents import cma_es, cosyne, rwg
from agents.networks import network_of
from envs.rollout import rollout_networks
from envs.tasks import TASKS, Task
from study.protocol import StopRun

OUT = RESULTS / "anchor_angle_divisor.md"
#: The committed runs' CPU budget (results/cosyne, results/cma-es).
CPU_S = 30.0
#: Networks RWG's 1/p is estimated from, per task (full run; --quick takes a tenth).
RWG_DRAWS = {"1b": 2_000_000, "2b": 20_000_000}
#: The seed of RWG's draws (one fixed stream for both divisors).
RWG_SEED = 2026
#: RWG's draws per compiled batch.
RWG_BATCH = 100_000
#: Gomez et al. 2008, Tables 2 and 4 (standard fitness): mean networks over successful runs.
PUBLISHED = {
    "rwg": {"1b": "8,557", "2b": "415,209"},
    "cosyne": {"1b": "127", "2b": "1,249"},
    "cma-es": {"1b": "—", "2b": "3,521"},
}
PUBLISHED["cosyne, no burst"] = PUBLISHED["cosyne"]
#: Each search: its class, its config on a task, the committed folder its env-divisor runs are
#: checked against. ``cosyne, no burst`` is CoSyNE as Gomez et al. 2008 describe it.
SEARCHES = {
    "cosyne": (cosyne.CoSyNE, lambda code: cosyne.PER_TASK[code], "cosyne"),
    "cosyne, no burst": (
        cosyne.CoSyNE,
        lambda code: replace(cosyne.PER_TASK[code], burst_after=0),
        "cosyne-noburst",
    ),
    "cma-es": (cma_es.CMAES, lambda code: cma_es.PER_TASK[code], "cma-es"),
}


@dataclass(frozen=True)
class Rescaled(Task):
    """A task whose observed inputs at positions ``inputs`` are divided by ``divisor`` instead."""

    inputs: tuple[int, ...] = ()
    divisor: float = 1.0

    @property
    def observation_scale(self) -> np.ndarray:
        scale = super().observation_scale.copy()
        scale[list(self.inputs)] = self.divisor
        return scale


def rescaled(code: str, inputs: list[int], divisor: float) -> Task:
    """``TASKS[code]`` with its inputs at ``inputs`` divided by ``divisor``."""
    task = TASKS[code]
    return Rescaled(
        **{f.name: getattr(task, f.name) for f in fields(task)},
        inputs=tuple(inputs),
        divisor=divisor,
    )


def angle_inputs(task: Task) -> list[int]:
    """Positions of the observed pole angles in ``task``'s observation."""
    names = task.observation_names
    return [k for k, n in enumerate(names) if n.startswith("theta_") and "dot" not in n]


def divided(code: str, divisor: float) -> Task:
    """``TASKS[code]`` with its angles divided by ``divisor``."""
    return rescaled(code, angle_inputs(TASKS[code]), divisor)


def velocity_free(text: str) -> list[str]:
    """The task codes of a ``--tasks`` argument, each one of the velocity-free tasks 1b, 2b."""
    codes = text.split(",")
    bad = [c for c in codes if c not in ("1b", "2b")]
    if bad:
        raise SystemExit(f"--tasks: {bad} not velocity-free; give some of 1b, 2b")
    return codes


def readings(code: str) -> list[tuple[str, float, bool]]:
    """(label, divisor, is the env's): the env's divisor, then the failure angle."""
    task = TASKS[code]
    env = float(task.observation_scale[angle_inputs(task)[0]])
    return [
        (f"{env:g} rad (env)", env, True),
        (f"failure angle, {task.failure_angle_deg:g}°", task.failure_angle, False),
    ]


def search(method: str, task: Task, seed: int) -> dict:
    """One harness-seeded run of ``method`` on ``task``: seed, solved, evaluations."""
    cls, config, _ = SEARCHES[method]
    run: dict = {"seed": seed}
    with contextlib.suppress(StopRun):
        cls(task, config(task.code), method_rng(seed)).run(counting_evaluate(task, run, CPU_S))
    return run


def search_rows(code: str, label: str, task: Task, env: bool, seeds: range) -> list[str]:
    """One table row per search in :data:`SEARCHES` on ``task`` (``code`` under the reading
    ``label``), each printed as it is made; the env's reading (``env``) is checked against the
    committed runs."""
    rows = []
    for method in SEARCHES:
        runs = [search(method, task, s) for s in seeds]
        same = "—"
        if env:
            same = f"{agreement(runs, code, SEARCHES[method][2])} of {len(runs)}"
        rows.append(
            f"| {code} | {label} | {method} | {' | '.join(summary(runs))} "
            f"| {PUBLISHED[method][code]} | {same} |"
        )
        print(rows[-1], flush=True)
    return rows


def rwg_inverse_p(task: Task, draws: int) -> tuple[int, str, str]:
    """RWG's successes in ``draws`` guesses, 1/p and its exact Poisson 95% interval."""
    config = rwg.PER_TASK[task.code]
    net = network_of(task, config)
    rng = np.random.default_rng(RWG_SEED)
    hits = 0
    for start in range(0, draws, RWG_BATCH):
        x = rng.uniform(
            -config.weight_range,
            config.weight_range,
            (min(RWG_BATCH, draws - start), net.n_weights),
        )
        steps = rollout_networks(task, net.shape, net.rollout_weights(x), max_steps=SUCCESS).steps[
            :, 0
        ]
        hits += int((steps >= SUCCESS).sum())
    lo = stats.chi2.ppf(0.025, 2 * hits) / 2 if hits else 0.0
    hi = stats.chi2.ppf(0.975, 2 * hits + 2) / 2
    inv = f"{draws / hits:,.0f}" if hits else f"> {draws:,}"
    interval = f"{draws / hi:,.0f}–{draws / lo:,.0f}" if hits else f"> {draws / hi:,.0f}"
    return hits, inv, interval


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="10 seeds, a tenth of the draws, prints only"
    )
    ap.add_argument("--tasks", default="1b,2b", help="comma-separated velocity-free tasks (1b,2b)")
    args = ap.parse_args()
    codes = velocity_free(args.tasks)
    seeds = range(10 if args.quick else 50)
    share = 10 if args.quick else 1
    lines = [
        "# The angle inputs' divisor on 1b and 2b: RWG, CoSyNE and CMA-ES over Gomez's network",
        "",
        stamp(__file__, processor=False),
        f"CoSyNE and CMA-ES: seeds {seeds[0]}–{seeds[-1]}, seeded as the harness seeds them, at "
        f"most 100,000 networks or {CPU_S:g} CPU s a run; *median*: over all runs, an unsolved "
        "run counted as never solving. RWG: networks per success 1/p, p from "
        + ", ".join(f"{RWG_DRAWS[c] // share:,} draws on {c}" for c in codes)
        + " (exact Poisson 95% interval). Published: Gomez et al. 2008's means over successful "
        "runs (standard fitness).",
        "",
        "| task | θ divisor | method | solved | median | median over solved | mean over solved "
        "| published mean | identical to the committed runs |",
        "|---|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for code in codes:
        for label, divisor, env in readings(code):
            task = divided(code, divisor)
            hits, inv, interval = rwg_inverse_p(task, RWG_DRAWS[code] // share)
            lines.append(
                f"| {code} | {label} | RWG (1/p) | {hits} hits | {inv} [{interval}] | — | — "
                f"| {PUBLISHED['rwg'][code]} | — |"
            )
            print(lines[-1], flush=True)
            lines += search_rows(code, label, task, env, seeds)
    lines.append("")
    emit("\n".join(lines), OUT, write=not args.quick)


if __name__ == "__main__":
    main()
