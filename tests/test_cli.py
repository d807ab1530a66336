"""The ``study`` command end to end: bad input, a run/table/plot flow, plugins, check."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from study import profiles
from study.cli import main
from study.spec import Budgets

from .conftest import PLUGINS

TINY = ["--max-episodes", "10", "--test-every", "5", "--success-steps", "300", "--no-progress"]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture
def populated(tmp_path):
    """A results folder with one finished run in it, to check bad input touches nothing."""
    folder = tmp_path / "res"
    assert (
        main(
            [
                "run",
                "--tasks",
                "1a",
                "--agents",
                "random",
                "--seeds",
                "0",
                "--results",
                str(folder),
                "--workers",
                "1",
                *TINY,
            ]
        )
        == 0
    )
    return folder


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--tasks", "1c", "--agents", "random"], "unknown task '1c'"),
        (["--tasks", "1a", "--agents", "ranodm"], "did you mean 'random'"),
        (["--tasks", "1a", "--agents", "random", "--seeds", "3-1"], "malformed seed range"),
        (["--tasks", "1a", "--agents", "random", "--seeds", "x"], "malformed seed range 'x'"),
        (["--tasks", "1a", "--agents", "random", "--max-episodes", "-5"], "'-5'"),
        (["--tasks", "1a", "--agents", "random", "--max-cpu-s", "0"], "'0'"),
        (["--tasks", "1a", "--agents", "q-mlp", "--set", "alhpa=0.2"], "did you mean 'alpha'"),
        (["--tasks", "1a", "--agents", "q-mlp", "--set", "alpha=fast"], "alpha='fast'"),
        (["--tasks", "1a", "--agents", "q-mlp", "--set", "hidden"], "expected key=value"),
        (["--tasks", "1a", "--agents", "q-mlp", "--set", "rwg.batch=3"], "'rwg' is not one of"),
        (["--tasks", "1a", "--agents", "random", "--plugin", "no_such_mod"], "no_such_mod"),
        (["--tasks", "1a", "--agents", "random", "--workers", "0"], "'0'"),
        (["--tasks", "1a", "--agents", "random", "--stop-by", "soon"], "--stop-by soon: expected"),
        (["--tasks", "1a", "--agents", "random", "--stop-by", "0m"], "must be positive"),
        (["--tasks", "1a", "--agents", "random", "--stop-by", "2000-01-01T00:00"], "not in the"),
        (
            ["--tasks", "1a", "--agents", "random", "--seeds", "0-1", "--stop-by", "1h"],
            "random on 1a has no CPU budget",
        ),
        (
            [
                "--tasks",
                "1a",
                "--agents",
                "random",
                "--seeds",
                "0-1",
                "--stop-by",
                "1h",
                "--max-cpu-s",
                "9",
                "--executor",
                "dask",
            ],
            "--stop-by works with --executor local",
        ),
    ],
)
def test_bad_input_is_one_line_and_touches_nothing(populated, capsys, args, fragment):
    before = snapshot(populated)
    code = main(["run", *args, "--results", str(populated), *TINY])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert fragment in lines[0] and "Traceback" not in err
    assert snapshot(populated) == before


def test_scoped_overrides_apply_to_one_agent_only():
    from study.cli import _scoped_overrides

    per = _scoped_overrides(["q-mlp.alpha=0.3", "alpha=0.1", "batch=8"], ["q-mlp", "random"])
    assert per["q-mlp"] == {"alpha": "0.3", "batch": "8"}
    assert per["random"] == {"alpha": "0.1", "batch": "8"}


def test_unwritable_results_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(
        ["run", "--tasks", "1a", "--agents", "random", "--results", str(blocker / "r"), *TINY]
    )
    err = capsys.readouterr().err
    assert code == 2 and "not writable" in err and len(err.strip().splitlines()) == 1


def test_other_commands_refuse_bad_input(tmp_path, capsys):
    assert main(["reproduce", "--profile", "quik"]) == 2
    assert "did you mean 'quick'" in capsys.readouterr().err
    assert main(["table", "--results", str(tmp_path / "nothing")]) == 2
    assert "no records" in capsys.readouterr().err
    assert main(["table", "--results", str(tmp_path), "--format", "xls"]) == 2
    assert "invalid choice: 'xls'" in capsys.readouterr().err
    bad = tmp_path / "baseline.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["check", "--baseline", str(bad)]) == 2
    assert "lacks" in capsys.readouterr().err
    assert main(["check", "--baseline", str(tmp_path / "missing.csv")]) == 2
    assert "cannot be read" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2


def test_run_table_plot_flow(populated, capsys, tmp_path):
    capsys.readouterr()
    assert (
        main(
            [
                "run",
                "--tasks",
                "1a,1b",
                "--agents",
                "random,rwg",
                "--seeds",
                "0-1",
                "--results",
                str(populated),
                "--workers",
                "2",
                *TINY,
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    assert "| random |" in out.out and "| RWG |" in out.out
    runs = pd.read_csv(populated / "runs.csv")
    assert len(runs) == 8 and set(runs.agent) == {"random", "rwg"}
    for name in ("summary.csv", "table.md", "table.csv", "table.tex", "curves.csv"):
        assert (populated / name).stat().st_size > 0
    assert main(["table", "--results", str(populated), "--format", "tex"]) == 0
    assert "\\begin{tabular}" in capsys.readouterr().out
    assert main(["plot", "--results", str(populated), "--out", str(tmp_path / "p")]) == 0
    pngs = sorted((tmp_path / "p").glob("*.png"))
    assert pngs and all(p.stat().st_size > 1000 for p in pngs)


def test_a_second_run_into_a_folder_tables_every_run_in_it(populated, capsys):
    """`study run` writes the whole folder's tables (as `study report` does), not only the runs
    of its own command: a folder grown by several commands is one table."""
    args = ["--agents", "random", "--results", str(populated), "--workers", "1", *TINY]
    assert main(["run", "--tasks", "1b", "--seeds", "3", *args]) == 0
    runs = pd.read_csv(populated / "runs.csv")
    assert sorted(zip(runs.task, runs.seed)) == [("1a", 0), ("1b", 3)]
    table = (populated / "table.md").read_text()
    assert "Task 1a" in table and "Task 1b" in table


def test_list_shows_tasks_agents_and_parameters(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "polestudy/DoublePoleNoVel-v0" in out and "q-mlp" in out
    assert "epsilon = 1a=0.1, 1b=0.1, 2a=0.05" in out


def test_out_of_tree_plugin_runs_through_a_sweep(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    res = tmp_path / "plug"
    assert (
        main(
            [
                "run",
                "--plugin",
                "tiny_plugin",
                "--tasks",
                "1a",
                "--agents",
                "lqr-oracle",
                "--seeds",
                "0-1",
                "--results",
                str(res),
                "--test-every",
                "1",
                "--workers",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    runs = pd.read_csv(res / "runs.csv")
    assert list(runs.solved) == [True, True] and list(runs.evaluations) == [1, 1]
    assert "lqr-oracle" in capsys.readouterr().out


def test_entry_point_plugin_is_found(tmp_path):
    """A plugin installed with an entry point in group polestudy.agents, nothing else."""
    site = tmp_path / "site"
    dist = site / "tinyplug-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: tinyplug\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[polestudy.agents]\nlqr = tiny_plugin\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(PLUGINS)])}
    out = subprocess.run(
        [sys.executable, "-m", "study.cli", "list"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "lqr-oracle" in out.stdout


SMOKE = profiles.Profile(
    name="test-smoke",
    description="for tests",
    seeds={"1a": (0, 1, 2)},
    budgets={"1a": Budgets(max_episodes=40)},
    agent_names=("q-mlp",),
    deterministic=True,
)


def test_check_passes_on_itself_and_fails_on_a_better_baseline(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(profiles.PROFILES, SMOKE.name, SMOKE)
    first = tmp_path / "first"
    assert (
        main(
            [
                "reproduce",
                "--profile",
                SMOKE.name,
                "--results",
                str(first),
                "--workers",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    baseline = first / "runs.csv"
    assert (
        main(
            [
                "check",
                "--baseline",
                str(baseline),
                "--profile",
                SMOKE.name,
                "--results",
                str(tmp_path / "again"),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "identical to the baseline" in capsys.readouterr().err
    # A baseline in which every run solved quickly: the current sweep must be flagged.
    better = pd.read_csv(baseline).assign(solved=True, evaluations=1)
    better.to_csv(tmp_path / "better.csv", index=False)
    code = main(
        [
            "check",
            "--baseline",
            str(tmp_path / "better.csv"),
            "--profile",
            SMOKE.name,
            "--results",
            str(tmp_path / "again"),
            "--no-progress",
        ]
    )
    cap = capsys.readouterr()
    assert code == 1
    assert "DIFF 1a/q-mlp/seed0" in cap.out and "check FAILED" in cap.err


def test_interrupted_cli_sweep_resumes(tmp_path):
    """SIGINT a real ``study run``; the same command then runs only what is missing."""
    import signal
    import time

    res = tmp_path / "int"
    cmd = [
        sys.executable,
        "-m",
        "study.cli",
        "run",
        "--tasks",
        "1a",
        "--agents",
        "random",
        "--seeds",
        "0-39",
        "--results",
        str(res),
        "--workers",
        "1",
        "--max-episodes",
        "200",
        "--no-progress",
    ]

    def recorded() -> int:  # finished records only: never a file being written
        return len([p for p in (res / "records").glob("*.json") if not p.name.startswith(".")])

    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline:
        if (res / "records").is_dir() and recorded() >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    done = recorded()
    if proc.returncode == 0:  # it finished before the signal arrived: nothing to resume
        assert done == 40
        return
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert 2 <= done < 40
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0
    assert f"{done} already recorded" in out.stderr
    assert recorded() == 40


def _children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (Linux /proc)."""
    from pathlib import Path

    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.append(int(stat.parent.name))
    return kids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG, /proc")
def test_a_cli_sweep_killed_outright_leaves_no_workers_and_resumes(tmp_path):
    """SIGKILL a real two-worker ``study run`` (no handler can run): its workers end with it,
    every record it wrote reads back complete, its claims are taken over as stale, and the same
    command runs only what is missing."""
    import signal
    import time

    res = tmp_path / "killed"
    cmd = [
        sys.executable, "-m", "study.cli", "run", "--tasks", "1a,1b", "--agents", "random",
        "--seeds", "0-29", "--results", str(res), "--workers", "2", "--max-episodes", "300",
        "--no-progress",
    ]  # fmt: skip

    def recorded() -> int:
        return len([p for p in (res / "records").glob("*.json") if not p.name.startswith(".")])

    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and not ((res / "records").is_dir() and recorded() >= 3):
        time.sleep(0.05)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, err
    if recorded() == 60:
        pytest.skip("the sweep finished before the signal: nothing to resume")
    assert workers, "the sweep had no worker processes to check"
    deadline = time.time() + 10
    while time.time() < deadline and any(_children(proc.pid) + [w for w in workers if _alive(w)]):
        time.sleep(0.1)
    assert [w for w in workers if _alive(w)] == []
    done = recorded()
    from study.store import ResultsDir

    records, problems = ResultsDir(res).scan()
    assert len(records) == done and [p for p in problems if "not a record" not in p.reason] == []
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert f"{done} already recorded" in out.stderr and "claimed" not in out.stderr
    assert recorded() == 60


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_report_rewrites_tables_from_the_records_without_running(populated, capsys):
    for name in ("table.md", "runs.csv", "PROVENANCE.md"):
        (populated / name).unlink()
    before = sorted(p.name for p in (populated / "records").iterdir())
    assert main(["report", "--results", str(populated)]) == 0
    assert "Random" in capsys.readouterr().out or (populated / "table.md").exists()
    assert (populated / "runs.csv").exists() and (populated / "PROVENANCE.md").exists()
    assert sorted(p.name for p in (populated / "records").iterdir()) == before
    assert main(["report", "--results", str(populated / "nothing")]) == 2


def test_plugin_by_file_path_and_a_plan_named_twice_runs_once(tmp_path):
    """``--plugin path.py`` works; ``--tasks 1A,1a`` and ``--agents x,x`` and ``--seeds 0,0``
    are one run; a plugin that raises on import is one line."""
    res = tmp_path / "res"
    base = [sys.executable, "-m", "study", "run", "--results", str(res), "--workers", "1",
            "--no-progress", "--max-episodes", "3"]  # fmt: skip
    out = subprocess.run(
        [*base, "--plugin", "tests/plugins/file_plugin.py", "--tasks", "1A,1a",
         "--agents", "file-agent,file-agent", "--seeds", "0,0"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "1 runs planned" in out.stderr
    assert len(list((res / "records").glob("1a__file-agent__seed0__*.json"))) == 1
    bad = subprocess.run(
        [*base, "--plugin", "tests/plugins/broken_plugin.py", "--tasks", "1a",
         "--agents", "random"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "raised RuntimeError on import" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_report_rebuilds_a_cheaper_profiles_tables_from_its_records(tmp_path, capsys):
    res = tmp_path / "cheap"
    run = ["run", "--tasks", "2b", "--agents", "random", "--seeds", "0", "--max-episodes", "3",
           "--workers", "1", "--no-progress", "--results", str(res)]  # fmt: skip
    assert main(run) == 0
    report = ["report", "--results", str(res), "--profile", "paper"]
    assert main([*report, "--seeds", "0-4", "--budget-scale", "0.05"]) == 0
    text = (res / "table1.md").read_text()
    assert "cheaper version of the profile" in text and "every budget x 0.05" in text
    assert "seeds 0-4 on every task" in (res / "PROVENANCE.md").read_text()
    capsys.readouterr()
    assert main(["report", "--results", str(res), "--seeds", "0-4"]) == 2
    assert "give --profile too" in capsys.readouterr().err


def test_stop_by_leaves_the_runs_that_cannot_end_in_time_to_the_same_command(tmp_path, capsys):
    folder = tmp_path / "res"
    base = ["run", "--tasks", "1a", "--agents", "random", "--seeds", "0-2", "--workers", "1",
            "--results", str(folder), *TINY]  # fmt: skip
    assert main([*base, "--max-cpu-s", "7200", "--stop-by", "1h"]) == 0
    err = capsys.readouterr().err
    assert "3 runs not started: each one's CPU budget would not end before" in err
    assert "(--stop-by); the same command starts them" in err
    assert not list((folder / "records").glob("*.json"))
    assert main([*base, "--max-cpu-s", "60", "--stop-by", "1h"]) == 0
    err = capsys.readouterr().err
    assert "ran 3 runs" in err and "not started" not in err
    assert len(list((folder / "records").glob("*.json"))) == 3


def test_the_recorded_command_leaves_stop_by_out():
    """It decides only which runs start; a clock time pasted another day would be refused."""
    from study.provenance import command_line

    argv = ["/x/study/__main__.py", "run", "--stop-by", "21:05", "--seeds", "0-9",
            "--stop-by=2h", "--results", "r"]  # fmt: skip
    assert command_line(argv) == "python -m study run --seeds 0-9 --results r"


def test_dry_run_says_what_would_run_and_touches_nothing(populated, capsys, tmp_path):
    """Planted fault: a dry run that ran would add two records to the snapshot."""
    before = snapshot(populated)
    victim = tmp_path / "res2"
    args = ["run", "--tasks", "1a", "--agents", "random", "--seeds", "0-2", *TINY]
    assert main([*args, "--results", str(populated), "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert "dry run (nothing run or written): 3 runs planned, 1 already recorded" in err
    assert "random on 1a: 2 runs (seeds 1-2), no CPU budget" in err
    assert "not bounded" in err
    assert snapshot(populated) == before

    capped = [*args, "--max-cpu-s", "1800", "--results", str(victim), "--dry-run"]
    assert main([*capped, "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "random on 1a: 3 runs (seeds 0-2), at most 1.5 CPU-hours (1,800 CPU s a run)" in err
    assert "at most 1.5 CPU-hours, about 1.5 hours on 1 worker(s) if every run" in err
    assert main([*capped, "--workers", "3"]) == 0
    assert "about 0.5 hours on 3 worker(s)" in capsys.readouterr().err
    assert not victim.exists()


def test_dry_run_reports_a_damaged_record_without_moving_it(populated, capsys):
    (record,) = (populated / "records").glob("*.json")
    record.write_text('{"schema": 1, "key": "trunc')
    before = snapshot(populated)
    args = ["run", "--tasks", "1a", "--agents", "random", "--seeds", "0", *TINY]
    assert main([*args, "--results", str(populated), "--dry-run"]) == 0
    err = capsys.readouterr().err
    assert record.name in err and "would be moved aside and run again" in err
    assert "1 to run" in err and snapshot(populated) == before
    assert main(["reproduce", "--profile", "quick", "--results", str(populated / "q"),
                 "--dry-run"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert "to run" in err and "CPU-hours" in err and not (populated / "q").exists()
