"""Storage and sweeps: atomic records, resume after an interrupt, damaged files, executors."""

from __future__ import annotations

import json

import pytest

from study import sweep
from study.spec import Budgets, Protocol
from study.store import ResultsDir

PROTO = Protocol(test_every=5, success_steps=300, trial_max_steps=300)


def small_plan(seeds=range(4), agents=("random",)):
    return sweep.plan(
        ["1a", "1b"], list(agents), list(seeds), budgets=Budgets(max_episodes=12), protocol=PROTO
    )


def test_parse_seeds():
    assert sweep.parse_seeds("0-3") == [0, 1, 2, 3]
    assert sweep.parse_seeds("5,1, 3") == [1, 3, 5]
    assert sweep.parse_seeds("0-2,10,1") == [0, 1, 2, 10]
    for bad in ("", "a", "3-1", "-2", "1-", "1.5"):
        with pytest.raises(ValueError, match="seed range"):
            sweep.parse_seeds(bad)


def test_plan_is_validated_before_anything_runs():
    with pytest.raises(ValueError, match="unknown task"):
        sweep.plan(["1a", "3z"], ["random"], [0])
    with pytest.raises(ValueError, match="unknown agent"):
        sweep.plan(["1a"], ["randon"], [0])
    with pytest.raises(ValueError, match="did you mean 'epsilon'"):
        sweep.plan(["1a"], ["q-mlp"], [0], {"epsilom": "0.1"})
    assert len(small_plan()) == 8


def test_records_are_written_atomically_and_read_back(tmp_path):
    rd = ResultsDir(tmp_path)
    specs = small_plan(seeds=[0])
    rep = sweep.execute(specs, rd, progress=False)
    assert rep.ran == 2 and rep.skipped == 0
    files = sorted(p.name for p in rd.records.iterdir())
    assert all(f.endswith(".json") and not f.startswith(".") for f in files)
    for spec in specs:
        record, problem = rd.load(spec)
        assert problem is None and record["key"] == spec.key
    records, problems = rd.scan()
    assert len(records) == 2 and problems == []


def test_interrupted_sweep_resumes_where_it_stopped(tmp_path):
    rd = ResultsDir(tmp_path)
    specs = small_plan()
    done = []

    def interrupt_after_three(res):
        done.append(res["label"])
        if len(done) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.execute(specs, rd, on_result=interrupt_after_three, progress=False)
    first = {p.name: p.read_text() for p in rd.records.iterdir()}
    assert len(first) == 3
    rep = sweep.execute(specs, rd, progress=False)
    assert (rep.skipped, rep.ran) == (3, len(specs) - 3)
    for name, text in first.items():  # what was complete was not run again, nor rewritten
        assert (rd.records / name).read_text() == text
    assert sweep.execute(specs, rd, progress=False).ran == 0


def test_damaged_and_foreign_files_are_reported_by_name_and_rerun(tmp_path):
    rd = ResultsDir(tmp_path)
    specs = small_plan(seeds=[0])
    sweep.execute(specs, rd, progress=False)
    victim = rd.record_path(specs[0])
    victim.write_text('{"schema": 1, "key": "trunc')  # a half-written file
    tampered = rd.record_path(specs[1])
    data = json.loads(tampered.read_text())
    data["spec"]["seed"] = 99  # edited by hand: no longer hashes to its name
    tampered.write_text(json.dumps(data))
    (rd.records / "notes.txt").write_text("hello")
    rep = sweep.execute(specs, rd, progress=False)
    reported = " | ".join(map(str, rep.problems))
    assert victim.name in reported and tampered.name in reported
    assert "moved to" in reported and rep.ran == 2
    assert (rd.records / (victim.name + ".corrupt")).exists()  # kept, never deleted
    records, problems = rd.scan()
    assert len(records) == 2
    assert {p.path.name for p in problems} >= {"notes.txt", victim.name + ".corrupt"}


def test_process_pool_gives_the_same_records_as_serial(tmp_path):
    specs = small_plan(seeds=[0, 1], agents=("random", "rwg"))
    a, b = ResultsDir(tmp_path / "serial"), ResultsDir(tmp_path / "pool")
    sweep.execute(specs, a, sweep.SerialExecutor(), progress=False)
    rep = sweep.execute(specs, b, sweep.ProcessExecutor(2), progress=False)
    assert rep.ran == len(specs)
    for spec in specs:
        ra, rb = a.load(spec)[0], b.load(spec)[0]
        for field in ("outcome", "evaluations", "env_steps", "curve", "tests"):
            assert ra[field] == rb[field], (spec.label, field)


def test_unwritable_results_folder_is_refused(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="not writable"):
        ResultsDir(blocker / "results").check_writable()


def test_records_are_readable_by_the_group_and_a_huge_seed_range_is_refused(tmp_path):
    import os
    import stat

    from study import runner, sweep
    from study.spec import Budgets
    from study.store import ResultsDir

    spec = runner.build_spec("1a", "random", 0, budgets=Budgets(max_episodes=1))
    path = ResultsDir(tmp_path).write(runner.run(spec))
    mode = stat.S_IMODE(os.stat(path).st_mode)
    assert mode & stat.S_IRGRP, oct(mode)
    with pytest.raises(ValueError, match="more than 100,000 seeds"):
        sweep.parse_seeds("0-10000000000")
    assert len(sweep.parse_seeds("0-99999")) == 100_000


def test_a_profile_runs_seed_by_seed_so_a_partial_sweep_fills_every_row():
    from study import profiles

    specs = profiles.profile("paper").cheaper([0, 1], 0.01).specs()
    cells = {(s.task, s.agent) for s in specs}
    first = specs[: len(cells)]
    assert {(s.task, s.agent) for s in first} == cells and {s.seed for s in first} == {0}
    assert {s.seed for s in specs[len(cells) :]} == {1}


def test_stop_by_starts_only_the_runs_whose_cpu_budget_ends_in_time(tmp_path, monkeypatch):
    """A run is started only if its CPU budget would end before ``stop_by``, judged when a worker
    is free for it: here the clock jumps an hour after the first run, so of five one-hour runs
    only the first starts. Planted fault: judging every run when the sweep starts would start
    all five; ignoring ``stop_by`` would start the ten-hour one too."""
    rd = ResultsDir(tmp_path)
    hour = sweep.plan(["1a"], ["random"], range(5), budgets=Budgets(12, max_cpu_s=3600),
                      protocol=PROTO)  # fmt: skip
    long = sweep.plan(["1b"], ["random"], [0], budgets=Budgets(12, max_cpu_s=36_000),
                      protocol=PROTO)  # fmt: skip
    clock = [1_000_000.0]
    monkeypatch.setattr(sweep, "_now", lambda: clock[0])

    def an_hour_passes(res):
        clock[0] += 3600

    stop_by = clock[0] + 2 * 3600 + 1  # room for a second hour's run after the first, not a third
    rep = sweep.execute(long + hour, rd, progress=False, on_result=an_hour_passes, stop_by=stop_by)
    assert rep.ran == 2  # the first at 0 h, the second at 1 h; at 2 h none fits
    assert rep.deferred == [long[0].label] + [s.label for s in hour[2:]]
    assert [rd.has(s) for s in hour] == [True, True, False, False, False]
    assert not rd.has(long[0])
    claims = tmp_path / ".claims"  # nothing deferred is left claimed
    assert not claims.exists() or json.loads(claims.read_text() or "{}") == {}

    clock[0] = 2_000_000.0  # later, the same sweep with room for everything: the rest
    rep = sweep.execute(long + hour, rd, progress=False, stop_by=clock[0] + 10 * 3600 + 1)
    assert (rep.ran, rep.skipped, rep.deferred) == (4, 2, [])


def test_stop_by_with_a_process_pool_and_its_limits(tmp_path):
    rd = ResultsDir(tmp_path)
    fits = sweep.plan(["1a"], ["random"], range(3), budgets=Budgets(12, max_cpu_s=60),
                      protocol=PROTO)  # fmt: skip
    late = sweep.plan(["1b"], ["random"], range(2), budgets=Budgets(12, max_cpu_s=10**7),
                      protocol=PROTO)  # fmt: skip
    import time

    rep = sweep.execute(fits + late, rd, sweep.ProcessExecutor(2), progress=False,
                        stop_by=time.time() + 86_400)  # fmt: skip
    assert rep.ran == 3 and sorted(rep.deferred) == sorted(s.label for s in late)
    with pytest.raises(ValueError, match="no CPU budget"):
        sweep.execute(small_plan(seeds=[9]), rd, progress=False, stop_by=time.time() + 60)
