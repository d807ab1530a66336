"""Speed of the on-line forest (agents.online_forest) against river's ARFRegressor, same process.

Target: one prequential update (``predict_one`` then ``learn_one``) of our compiled forest costs
at most a tenth of river's ``forest.ARFRegressor`` (ratio <= 0.1), both with 10 trees on the same
Friedman #1 stream (d = 10, noise 1). Ours is timed through both doors: a compiled loop
(``prequential``, the way the actor–critic's per-step kernel calls it) and the Python class
(``OnlineForest.predict_one`` / ``learn_one``, one call each per sample). River is called from
Python with a dict per sample, its only interface.

Each model walks the same stream in blocks; the blocks of the three are interleaved so that all
see the same machine load (the machine is shared), and the cost per update is reported per block
(trees grow along the stream, so later blocks cost more for every model). The held-out MSE on
noise-free test targets after the stream is reported alongside.

    python benchmarks/bench_forest.py            # writes benchmarks/results/bench_forest.md
    python benchmarks/bench_forest.py --quick    # a shorter stream, prints only
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402
from _common import RESULTS, commit, emit, utc_now  # noqa: E402
from sklearn.datasets import make_friedman1  # noqa: E402

from agents.online_forest import (  # noqa: E402
    OnlineForest,
    OnlineForestConfig,
    new_forest,
    predict_many,
    prequential,
)

OUT = RESULTS / "bench_forest.md"


def bench(n: int, block: int, seed: int = 0) -> dict:
    from river import forest  # a benchmark-only dependency

    X, y = make_friedman1(n_samples=n, n_features=10, noise=1.0, random_state=seed)
    Xte, yte = make_friedman1(n_samples=2000, n_features=10, noise=0.0, random_state=seed + 1)
    keys = [f"x{i}" for i in range(10)]
    rows = [dict(zip(keys, r.tolist())) for r in X]  # river's input, built outside the clock
    cfg = OnlineForestConfig()

    warm = new_forest(cfg, 10, np.random.default_rng(99))  # compile outside the clock
    prequential(warm, X[:200], y[:200], np.empty(200))
    wf = OnlineForest(cfg, 10, np.random.default_rng(99))
    wf.predict_one(X[0])
    wf.learn_one(X[0], y[0])

    st = new_forest(cfg, 10, np.random.default_rng(seed))
    py = OnlineForest(cfg, 10, np.random.default_rng(seed))
    arf = forest.ARFRegressor(n_models=10, seed=seed)
    out = np.empty(n)
    preq = {"compiled": np.empty(n), "python": np.empty(n), "river": np.empty(n)}
    times: dict[str, list[float]] = {k: [] for k in preq}
    for b0 in range(0, n, block):
        b1 = min(n, b0 + block)
        t0 = time.perf_counter()
        prequential(st, X[b0:b1], y[b0:b1], out[b0:b1])
        times["compiled"].append((time.perf_counter() - t0) / (b1 - b0) * 1e6)
        preq["compiled"][b0:b1] = out[b0:b1]

        p = preq["python"]
        t0 = time.perf_counter()
        for i in range(b0, b1):
            p[i] = py.predict_one(X[i])
            py.learn_one(X[i], y[i])
        times["python"].append((time.perf_counter() - t0) / (b1 - b0) * 1e6)

        p = preq["river"]
        t0 = time.perf_counter()
        for i in range(b0, b1):
            p[i] = arf.predict_one(rows[i])
            arf.learn_one(rows[i], float(y[i]))
        times["river"].append((time.perf_counter() - t0) / (b1 - b0) * 1e6)

    pte = np.empty(len(yte))
    predict_many(st, Xte, pte)
    p_river = np.array([arf.predict_one(dict(zip(keys, r.tolist()))) for r in Xte])
    held = {
        "compiled": float(np.mean((pte - yte) ** 2)),
        "python": float(np.mean((py.predict(Xte) - yte) ** 2)),
        "river": float(np.mean((p_river - yte) ** 2)),
    }
    tail = slice(n // 5, n)
    preq_mse = {k: float(np.mean((v[tail] - y[tail]) ** 2)) for k, v in preq.items()}
    same = bool(np.array_equal(preq["compiled"], preq["python"]))
    return {
        "n": n,
        "block": block,
        "times": times,
        "held": held,
        "preq": preq_mse,
        "same": same,
        "leaves": ((st.n_nodes + 1) // 2).tolist(),
    }


def report(r: dict, command: str) -> str:
    import river

    t = r["times"]
    med = {k: float(np.median(v)) for k, v in t.items()}
    total = {k: float(np.mean(v)) for k, v in t.items()}  # equal blocks: the stream's mean
    rc, rp = total["compiled"] / total["river"], total["python"] / total["river"]
    lines = [
        "# On-line forest speed (`benchmarks/bench_forest.py`)",
        "",
        f"- command: `{command}`",
        f"- commit: {commit()} (plus uncommitted `agents/online_forest.py`); date: {utc_now()}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores (shared); Python "
        f"{platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"river {river.__version__}",
        f"- stream: Friedman #1 (`sklearn.datasets.make_friedman1`, d = 10, noise 1), "
        f"{r['n']:,} samples, prequential (predict, then learn); blocks of {r['block']:,} "
        "samples, the three models' blocks interleaved",
        "- models: ours `OnlineForestConfig()` (defaults: 10 trees); river "
        "`forest.ARFRegressor(n_models=10)` (its defaults otherwise)",
        "",
        "## µs per update (`predict_one` + `learn_one`), per block of the stream",
        "",
        "| block | ours, compiled loop | ours, from Python | river ARF, from Python |",
        "|---|---|---|---|",
    ]
    for i in range(len(t["river"])):
        b0 = i * r["block"]
        lines.append(
            f"| {b0:,}–{min(r['n'], b0 + r['block']):,} | {t['compiled'][i]:.1f} | "
            f"{t['python'][i]:.1f} | {t['river'][i]:.0f} |"
        )
    lines += [
        f"| **mean over the stream** | **{total['compiled']:.1f}** | **{total['python']:.1f}** "
        f"| **{total['river']:.0f}** |",
        "",
        "| ratio to river (mean over the stream) | compiled loop | from Python |",
        "|---|---|---|",
        f"| ours / river | {rc:.4f} ({1 / rc:.0f}× faster) | {rp:.4f} ({1 / rp:.0f}× faster) |",
        f"| median block | {med['compiled'] / med['river']:.4f} "
        f"| {med['python'] / med['river']:.4f} |",
        "",
        "## Accuracy on the same stream (context, not the target)",
        "",
        "| model | prequential MSE (last 80 % of the stream) | held-out MSE (2,000 noise-free) |",
        "|---|---|---|",
        f"| ours | {r['preq']['compiled']:.3f} | {r['held']['compiled']:.3f} |",
        f"| river ARF | {r['preq']['river']:.3f} | {r['held']['river']:.3f} |",
        "",
        f"Ours, compiled loop and Python door: identical predictions on every sample: {r['same']}. "
        f"Leaves per tree at the end: {r['leaves']}.",
        "",
    ]
    ok = total["compiled"] <= 0.1 * total["river"] and total["python"] <= 0.1 * total["river"]
    lines.append(
        "Verdict: target (≥ 10× faster per update than river's ARFRegressor) "
        + ("met through both doors." if ok else "NOT met through both doors.")
    )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a shorter stream; print only")
    args = ap.parse_args(argv)
    r = bench(n=1000, block=500) if args.quick else bench(n=5000, block=1000)
    text = report(r, "python benchmarks/bench_forest.py" + (" --quick" if args.quick else ""))
    emit(text, OUT, write=not args.quick)


if __name__ == "__main__":
    main()
