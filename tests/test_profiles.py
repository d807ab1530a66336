"""The profiles that name committed results folders plan exactly those folders' runs, and a
profile without the paper's tables writes only the folder's own."""

from __future__ import annotations

import dataclasses
import gzip
import json
from pathlib import Path

from study import profiles
from study.cli import main
from study.spec import Budgets

ROOT = Path(__file__).resolve().parents[1]


def _unplanned(prof: profiles.Profile, folder: Path) -> list[str]:
    """The committed records of ``folder`` that ``prof`` does not plan (by key: spec, config,
    budgets and the method's source), named as ``agent task seed``."""
    keys = {s.key for s in prof.specs()}
    with gzip.open(folder / "records.jsonl.gz", "rt") as fh:
        records = [json.loads(line) for line in fh]
    assert records, f"{folder} has no committed records"
    return [
        f"{r['spec']['agent']} {r['spec']['task']} {r['spec']['seed']}"
        for r in records
        if r["key"] not in keys
    ]


def test_sb3_profile_plans_every_committed_run_of_results_sb3():
    """``study reproduce --profile sb3`` resumes results/sb3 (README names it as that folder's
    command): every committed record there is one of its planned runs, so none is run again."""
    prof = profiles.profile("sb3")
    assert _unplanned(prof, ROOT / "results" / "sb3") == []
    specs = prof.specs()
    assert {(s.agent, s.task) for s in specs} == {
        (a, t) for a in ("ppo", "recurrent-ppo", "dqn") for t in ("1a", "1b", "2a", "2b")
    }
    assert len(specs) == 12 * 10
    # Planted fault: one cell's CPU cap a second off, and that cell's records are not planned
    # (the same sweep would run them all again).
    off = dataclasses.replace(
        prof,
        agent_budgets={
            **prof.agent_budgets,
            "dqn": {"1a": Budgets(max_episodes=None, max_steps=2_000_000, max_cpu_s=1201.0)},
        },
    )
    missed = _unplanned(off, ROOT / "results" / "sb3")
    assert len(missed) == 10 and all(m.startswith("dqn 1a ") for m in missed)


TINY = profiles.Profile(
    name="test-own-tables",
    description="for tests",
    seeds={"1a": (0,), "2b": (0,)},
    budgets={"1a": Budgets(max_episodes=3), "2b": Budgets(max_episodes=3)},
    agent_names=("random",),
    deterministic=True,
    paper_tables=False,
)


def test_a_profile_without_the_paper_tables_writes_only_its_own(tmp_path, capsys, monkeypatch):
    for prof, folder in ((TINY, "own"), (dataclasses.replace(TINY, paper_tables=True), "paper")):
        monkeypatch.setitem(profiles.PROFILES, prof.name, prof)
        res = tmp_path / folder
        argv = ["reproduce", "--profile", prof.name, "--results", str(res), "--workers", "1"]
        assert main([*argv, "--no-progress"]) == 0
        printed = capsys.readouterr().out
        written = {p.name for p in res.glob("table*.md")}
        if prof.paper_tables:
            assert written == {"table.md", "table1.md", "table-1a.md"}
            assert printed.strip() == (res / "table1.md").read_text().strip()
        else:
            assert written == {"table.md"}
            assert printed.strip() == (res / "table.md").read_text().strip()
        assert main(["report", "--results", str(res), "--profile", prof.name]) == 0
        assert {p.name for p in res.glob("table*.md")} == written
        capsys.readouterr()
