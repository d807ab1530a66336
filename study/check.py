"""``study check``: did a change make a method learn slower? A statistical diff of two sweeps.

For every (task, agent) of the baseline, with the current sweep's runs of the same cell:

* **success**: one-sided Fisher exact test that the current success rate is lower;
* **evaluations**: one-sided Mann–Whitney U test that the current evaluation counts are larger,
  with unsolved (censored) runs ranked above every solved one (they needed more than their budget).

A cell fails when either p-value is below α / (number of tests) (Bonferroni over all cells and both
tests; α = 0.05 by default). The quick profile is deterministic, so an unchanged method reproduces
its baseline exactly (p = 1 on both); a changed method fails only on evidence, not on noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

__all__ = ["CellCheck", "compare", "format_checks"]


@dataclass(frozen=True)
class CellCheck:
    task: str
    agent: str
    base_solved: int
    base_runs: int
    cur_solved: int
    cur_runs: int
    base_median: float
    cur_median: float
    p_success: float
    p_evaluations: float
    threshold: float

    @property
    def failed(self) -> bool:
        return (
            self.cur_runs == 0
            or self.p_success < self.threshold
            or self.p_evaluations < self.threshold
        )


def _censored(df: pd.DataFrame) -> np.ndarray:
    return np.where(df["solved"].astype(bool), df["evaluations"].astype(float), np.inf)


def _median(values: np.ndarray) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def compare(baseline: pd.DataFrame, current: pd.DataFrame, alpha: float = 0.05) -> list[CellCheck]:
    """One check per (task, agent) cell of the baseline."""
    cells = sorted(set(zip(baseline["task"], baseline["agent"])))
    threshold = alpha / max(1, 2 * len(cells))
    out = []
    for task, agent in cells:
        b = baseline[(baseline.task == task) & (baseline.agent == agent)]
        c = current[(current.task == task) & (current.agent == agent)]
        kb, nb = int(b.solved.sum()), len(b)
        kc, nc = int(c.solved.sum()), len(c)
        if nc:
            p_s = float(stats.fisher_exact([[kc, nc - kc], [kb, nb - kb]], alternative="less")[1])
            vb, vc = _censored(b), _censored(c)
            # Ranks treat +inf as the largest value; all-equal samples give p = 1 (no evidence).
            if np.array_equal(np.sort(vb), np.sort(vc)):
                p_e = 1.0
            else:
                big = np.nanmax(np.concatenate([vb[np.isfinite(vb)], vc[np.isfinite(vc)], [0]]))
                p_e = float(
                    stats.mannwhitneyu(
                        np.where(np.isfinite(vc), vc, big * 10 + 1),
                        np.where(np.isfinite(vb), vb, big * 10 + 1),
                        alternative="greater",
                    ).pvalue
                )
        else:
            p_s = p_e = 0.0
        out.append(
            CellCheck(
                task,
                agent,
                kb,
                nb,
                kc,
                nc,
                _median(_censored(b)),
                _median(_censored(c)),
                p_s,
                p_e,
                threshold,
            )
        )
    return out


def _fmt(v: float) -> str:
    if np.isnan(v):
        return "-"
    return "unsolved" if np.isinf(v) else f"{v:,.0f}"


def format_checks(checks: list[CellCheck]) -> str:
    head = (
        f"{'task':<5} {'agent':<14} {'solved base->now':>17} {'median evals base->now':>26} "
        f"{'p(succ)':>8} {'p(evals)':>8}  verdict"
    )
    lines = [head, "-" * len(head)]
    for c in checks:
        solved = f"{c.base_solved}/{c.base_runs} -> {c.cur_solved}/{c.cur_runs}"
        med = f"{_fmt(c.base_median)} -> {_fmt(c.cur_median)}"
        if c.cur_runs == 0:
            verdict = "FAIL: no current runs"
        elif c.failed:
            why = []
            if c.p_success < c.threshold:
                why.append("success rate dropped")
            if c.p_evaluations < c.threshold:
                why.append("needs more evaluations")
            verdict = "FAIL: " + ", ".join(why)
        else:
            verdict = "ok"
        lines.append(
            f"{c.task:<5} {c.agent:<14} {solved:>17} {med:>26} {c.p_success:>8.3g} "
            f"{c.p_evaluations:>8.3g}  {verdict}"
        )
    thr = checks[0].threshold if checks else 0.0
    lines.append(f"(one-sided tests; a cell fails when p < {thr:.3g} = alpha / number of tests)")
    return "\n".join(lines)
