"""Where a SARSA-CABA step spends its time: the grid query against scoring the 26 actions.

The measurement behind README's *Speed* paragraph on SARSA-CABA: learn task 1b (seed 0) until
the memory holds 10,000 cases (``bench_agents.caba_filled``, as ``caba_with_cases`` there),
record 200 input states along further learning, then time, over those states, the memory's
radius query alone (``agents.case_memory.query``) and the whole action search
(``agents.sarsa_caba._search``: the query, then Q of every action). The difference is the
scoring. CPU seconds, median of three passes; the memory is not changed by either (both only
read it).

    python benchmarks/profile_caba.py            # writes benchmarks/results/profile_caba.md
    python benchmarks/profile_caba.py --quick    # prints only
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402
from _common import RESULTS, emit, stamp  # noqa: E402
from bench_agents import caba_filled, drive  # noqa: E402

from agents import case_memory as cm  # noqa: E402
from agents import sarsa_caba as sc  # noqa: E402
from study import registry  # noqa: E402

OUT = RESULTS / "profile_caba.md"


@numba.njit(cache=True)
def _queries(st, states, reps):  # pragma: no cover - compiled
    found = 0
    r = st.hp[sc._H_CUT] * st.hp[sc._H_TX]
    for _ in range(reps):
        for i in range(states.shape[0]):
            st.s[:] = states[i]
            found += cm.query(st.mem, st.s, r)
    return found


@numba.njit(cache=True)
def _searches(st, states, reps):  # pragma: no cover - compiled
    for _ in range(reps):
        for i in range(states.shape[0]):
            st.s[:] = states[i]
            sc._search(st)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="print, do not write")
    args = ap.parse_args()
    registry.load_builtin()
    agent, env, filled = caba_filled(10_000, seed=0)
    states = []
    for _ in range(200):
        drive(env, agent, 10)
        states.append(agent.inputs.copy())
    states = np.array(states)
    st, reps, n = agent.state, 20, 200 * 20
    saved = st.s.copy()
    _queries(st, states, 1)
    _searches(st, states, 1)
    q_us, s_us, found = [], [], 0
    for _ in range(3):
        t0 = time.process_time()
        found = _queries(st, states, reps)
        t1 = time.process_time()
        _searches(st, states, reps)
        t2 = time.process_time()
        q_us.append(1e6 * (t1 - t0) / n)
        s_us.append(1e6 * (t2 - t1) / n)
    st.s[:] = saved
    q, s = statistics.median(q_us), statistics.median(s_us)
    text = "\n".join(
        [
            "# SARSA-CABA: grid query against action scoring",
            "",
            stamp(__file__) + f" 1b, seed 0: {agent.n_cases:,} cases after {filled:,} learning "
            f"steps; 200 states, {reps} passes each, median of 3.",
            "",
            "| part | µs per step | share |",
            "|---|---|---|",
            f"| grid query (`case_memory.query`) | {q:.2f} | {q / s:.0%} |",
            f"| scoring 26 actions (`_search` minus the query) | {s - q:.2f} | {(s - q) / s:.0%} |",
            f"| action search (`_search`) | {s:.2f} | 100% |",
            "",
            f"Candidates per query (cases within the radius): {found / n:.1f} on average.",
            "",
        ]
    )
    emit(text, OUT, write=not args.quick)


if __name__ == "__main__":
    main()
