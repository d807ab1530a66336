"""How much the cart position's divisor moves the weight-search anchors on 1b and 2b (#10).

The env divides the observed cart position by 2.4 m (the track's half-length) on every task
(``docs/benchmark.md`` section 2). Stanley's NEAT double-pole code, from which the 2b
comparisons of Gomez et al. 2008 descend, divides it by 4.8 (its other divisors, velocities by
2, do not apply to the velocity-free tasks, and its angles are divided by 0.52 rad, as here).
For a network the divisor is a fixed gain of 1/2 on the position's input weights, so under a
fixed initial range (±10) and mutation scale it changes which controllers the search samples;
``benchmarks/rwg_architectures.py`` measures what it does to guessing (RWG's 1/p with NEAT's
scaling: 7,772 on 1b and 666,829 on 2b, against 12,394 and 1,301,315 in ``results/rwg``).

This script runs CoSyNE (with and without burst mutation) and CMA-ES over Gomez's network under
both divisors on 1b and 2b, seeded and counted as the harness's runner seeds and counts them
(``_population``, the searches of ``anchor_angle_divisor``):

* ``2.4 m`` (the env's): the committed runs' reading, checked against ``results/cosyne``,
  ``results/cosyne-noburst`` and ``results/cma-es`` run for run;
* ``4.8 m`` (NEAT's code): x / 4.8, everything else unchanged.

It is a diagnostic: the env and every registered method are unchanged; each method is handed a
copy of the task whose observation uses the other divisor (``anchor_angle_divisor.Rescaled``)::

    python benchmarks/anchor_position_divisor.py          # 1b, 2b, 50 seeds; writes the .md
    python benchmarks/anchor_position_divisor.py --quick  # 10 seeds, prints only
"""

from __future__ import annotations

import argparse

from _common import RESULTS, emit, stamp
from anchor_angle_divisor import CPU_S, rescaled, search_rows, velocity_free

from envs.tasks import TASKS, Task

OUT = RESULTS / "anchor_position_divisor.md"
#: The position divisor of Stanley's NEAT double-pole code (``rwg_architectures.NEAT_SCALE``).
NEAT_X = 4.8


def divided(code: str, divisor: float) -> Task:
    """``TASKS[code]`` with its cart position divided by ``divisor``."""
    return rescaled(code, [TASKS[code].observation_names.index("x")], divisor)


def readings(code: str) -> list[tuple[str, float, bool]]:
    """(label, divisor, is the env's): the env's divisor, then NEAT's."""
    task = TASKS[code]
    env = float(task.observation_scale[task.observation_names.index("x")])
    return [(f"{env:g} m (env)", env, True), (f"{NEAT_X:g} m (NEAT's code)", NEAT_X, False)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 seeds, prints only")
    ap.add_argument("--tasks", default="1b,2b", help="comma-separated velocity-free tasks (1b,2b)")
    args = ap.parse_args()
    codes = velocity_free(args.tasks)
    seeds = range(10 if args.quick else 50)
    lines = [
        "# The cart position's divisor on 1b and 2b: CoSyNE and CMA-ES over Gomez's network",
        "",
        stamp(__file__, processor=False),
        f"Seeds {seeds[0]}–{seeds[-1]}, seeded as the harness seeds them, at most 100,000 "
        f"networks or {CPU_S:g} CPU s a run; *median*: over all runs, an unsolved run counted as "
        "never solving. Published: Gomez et al. 2008's means over successful runs (standard "
        "fitness).",
        "",
        "| task | x divisor | method | solved | median | median over solved | mean over solved "
        "| published mean | identical to the committed runs |",
        "|---|---|---|--:|--:|--:|--:|--:|--:|",
    ]
    for code in codes:
        for label, divisor, env in readings(code):
            lines += search_rows(code, label, divided(code, divisor), env, seeds)
    lines.append("")
    emit("\n".join(lines), OUT, write=not args.quick)


if __name__ == "__main__":
    main()
