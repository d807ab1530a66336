"""The ``study`` command: list, run, report, table, plot, field, rerun, reproduce, check.

Every argument is validated — names, seed ranges, budgets, ``--set`` overrides, the results folder
— before any run starts; a bad one exits with status 2 and one line naming the value and what is
accepted, and nothing in the results folder is touched. ``--set`` values the method itself refuses
only once it runs are caught by a short unrecorded trial before the sweep (``study.preflight``).
"""

from __future__ import annotations

import os

from study.provenance import THREAD_VARS

for _var in THREAD_VARS:  # before numpy or torch load: one thread each, so CPU time is one core's
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, NoReturn  # noqa: E402

__all__ = ["main"]


class UsageError(Exception):
    """A user mistake: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


def _positive_int(text: str) -> int:
    try:
        v = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


_DURATION = re.compile(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?")


def _stop_by(text: str) -> float:
    """``--stop-by``: a duration from now (``2h30m``, ``90m``, ``45s``), a clock time today
    (``21:05``) or a date and time (``2026-12-24T21:05``); the time as seconds since the epoch."""
    from datetime import datetime

    shown = f"--stop-by {text}"
    accepted = "a duration such as 2h30m or 90m, a clock time such as 21:05, or 2026-12-24T21:05"
    m = _DURATION.fullmatch(text.strip())
    if m and any(m.groups()):
        h, mi, sec = (int(g or 0) for g in m.groups())
        seconds = 3600 * h + 60 * mi + sec
        if seconds <= 0:
            raise argparse.ArgumentTypeError(f"{shown}: a duration must be positive ({accepted})")
        return time.time() + seconds
    now = datetime.now()
    try:
        when = datetime.strptime(text.strip(), "%H:%M")
        when = now.replace(hour=when.hour, minute=when.minute, second=0, microsecond=0)
    except ValueError:
        try:
            when = datetime.fromisoformat(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{shown}: expected {accepted}") from None
    if when.tzinfo is None:
        when = when.astimezone()  # local time, as the clock time is read
    if when.timestamp() <= time.time():
        raise argparse.ArgumentTypeError(
            f"{shown}: that is not in the future (now {now:%Y-%m-%d %H:%M}); expected {accepted}"
        )
    return when.timestamp()


def _csv_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    return items


# ---------------------------------------------------------------------------------------------


def _build_parser() -> _Parser:
    p = _Parser(prog="study", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def common_plugins(sp: argparse.ArgumentParser) -> None:
        sp.add_argument(
            "--plugin",
            action="append",
            default=[],
            metavar="MODULE",
            help="import MODULE first (it registers methods with @register)",
        )

    sp = sub.add_parser("list", help="tasks, methods and their parameters")
    common_plugins(sp)

    def set_args(sp: argparse.ArgumentParser, text: str) -> None:
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=text)

    def sweep_args(
        sp: argparse.ArgumentParser, rerun_changed: bool = True, every_run: bool = False
    ) -> None:
        sp.add_argument("--results", default=None, metavar="DIR", help="results folder")
        if not every_run:  # `study check` needs every run: no dry run, no deadline
            sp.add_argument(
                "--dry-run",
                action="store_true",
                help="say what would run (per method and task: runs, seeds, CPU budget at "
                "most) and what is recorded already; run and write nothing",
            )
            sp.add_argument(
                "--stop-by",
                type=_stop_by,
                default=None,
                metavar="WHEN",
                help="start no run whose CPU budget would not end before WHEN (a duration "
                "such as 2h30m, a clock time such as 21:05, or 2026-12-24T21:05): for a session "
                "or batch job that ends at a known time; the same command later starts the rest",
            )
        sp.add_argument(
            "--workers",
            type=_positive_int,
            default=None,
            help="worker processes (default: every core); with --executor dask, the size of a "
            "local dask cluster",
        )
        sp.add_argument(
            "--executor",
            choices=["local", "dask"],
            default="local",
            help="local: this machine (serial or a process pool); dask: a dask.distributed "
            "cluster, the one at --scheduler or a local one of --workers processes",
        )
        sp.add_argument(
            "--scheduler",
            default=None,
            metavar="ADDRESS",
            help="with --executor dask: the scheduler of an existing cluster, e.g. "
            "tcp://host:8786 (its workers should run with --nthreads 1)",
        )
        sp.add_argument("--no-progress", action="store_true", help="no progress bar")
        if rerun_changed:  # `study rerun` runs new specs only: the flag would mean nothing there
            sp.add_argument(
                "--rerun-changed",
                action="store_true",
                help="run again, and replace, the records made with project code that has "
                "changed since (study run names them; without this flag they are kept)",
            )
        common_plugins(sp)

    sp = sub.add_parser("run", help="sweep tasks x agents x seeds")
    sp.add_argument("--tasks", type=_csv_list, required=True, help="e.g. 1a,1b")
    sp.add_argument("--agents", type=_csv_list, required=True, help="e.g. q-mlp,rwg")
    sp.add_argument("--seeds", default="0-9", help="e.g. 0-9, 0,3,5 or 0-4,10")
    sp.add_argument(
        "--max-episodes",
        type=_positive_int,
        default=None,
        help="budget: learning episodes / networks evaluated (default 20000)",
    )
    sp.add_argument(
        "--max-steps", type=_positive_int, default=None, help="budget: environment time steps"
    )
    sp.add_argument(
        "--max-cpu-s", type=_positive_float, default=None, help="budget: CPU seconds per run"
    )
    set_args(sp, "override a parameter (AGENT.KEY=VALUE for one agent only)")
    sp.add_argument("--test-every", type=_positive_int, default=20)
    sp.add_argument("--success-steps", type=_positive_int, default=100_000)
    sp.add_argument(
        "--generalization",
        action="store_true",
        help="also run the 625-start generalization test after a success",
    )
    sweep_args(sp)

    sp = sub.add_parser(
        "report", help="rewrite a results folder's tables, plots and PROVENANCE from its records"
    )
    sp.add_argument("--results", required=True, metavar="DIR")
    sp.add_argument(
        "--profile",
        default=None,
        help="also write the paper's Table 1 and its companions (table1.md, table-1a.md, ...) "
        "for this profile's tasks",
    )
    sp.add_argument(
        "--seeds",
        default=None,
        help="with --profile: the cheaper version's seeds (as given to study reproduce)",
    )
    sp.add_argument(
        "--budget-scale",
        type=_positive_float,
        default=1.0,
        metavar="K",
        help="with --profile: the cheaper version's budget scale (as given to study reproduce)",
    )
    common_plugins(sp)  # so records of a plugin's method are checked against its current code

    sp = sub.add_parser("table", help="the Table-1-style table of a results folder")
    sp.add_argument("--results", default="results/quick", metavar="DIR")
    sp.add_argument("--format", choices=["md", "csv", "tex"], default="md")
    sp.add_argument(
        "--normalise-cpu",
        action="store_true",
        help="CPU seconds as the reference machine would have spent them (each record's own "
        "calibration figure against the reference's; README says which machine that is)",
    )

    sp = sub.add_parser("plot", help="plots of a results folder (PNG)")
    sp.add_argument("--results", default="results/quick", metavar="DIR")
    sp.add_argument("--out", default=None, metavar="DIR", help="default: DIR/plots")

    sp = sub.add_parser(
        "field",
        help="one table per task over every method's headline runs, each from the folder a "
        "sources file names (nothing is run)",
    )
    sp.add_argument(
        "--sources",
        required=True,
        metavar="FILE",
        help="CSV with columns folder,agents,tasks,why (agents and tasks separated by spaces), "
        "e.g. results/field/sources.csv",
    )
    sp.add_argument(
        "--results", default=None, metavar="DIR", help="where to write (default: FILE's folder)"
    )
    sp.add_argument(
        "--normalise-cpu",
        action="store_true",
        help="CPU seconds as the reference machine would have spent them (each record's own "
        "calibration figure against the reference's), for rows made on different machines",
    )

    sp = sub.add_parser(
        "rerun",
        help="run again, at the current code, the records of a folder whose method's own module "
        "has changed since (same task, seed, parameters, budgets); the old ones are kept in "
        "superseded.jsonl.gz",
    )
    sp.add_argument(
        "--agents", type=_csv_list, default=None, help="only these methods' records (e.g. q-mlp)"
    )
    set_args(
        sp,
        "a parameter the rerun sets (AGENT.KEY=VALUE for one agent only); needed for a "
        "parameter added to the method since the record was made",
    )
    sweep_args(sp, rerun_changed=False)

    sp = sub.add_parser("reproduce", help="sweep every method of the paper's table; write results/")
    sp.add_argument(
        "--profile", default="quick", help="quick, paper, full or sb3 (study/profiles.py)"
    )
    sp.add_argument(
        "--seeds",
        default=None,
        help="a cheaper version: these seeds on every task instead of the profile's (e.g. 0-4)",
    )
    sp.add_argument(
        "--budget-scale",
        type=_positive_float,
        default=1.0,
        metavar="K",
        help="a cheaper version: every budget of the profile times K (e.g. 0.1)",
    )
    sweep_args(sp)

    sp = sub.add_parser(
        "check", help="re-run a profile; fail if methods learn slower than a baseline"
    )
    sp.add_argument(
        "--baseline",
        default=None,
        metavar="FILE",
        help="a runs.csv (default: baselines/PROFILE.csv, the committed baseline)",
    )
    sp.add_argument("--profile", default="quick")
    sp.add_argument(
        "--mode",
        choices=["auto", "exact", "statistical"],
        default="auto",
        help="exact: run-by-run (deterministic profiles); statistical: tests per cell; "
        "auto: exact if the profile is deterministic",
    )
    sp.add_argument("--alpha", type=_positive_float, default=0.05)
    sp.add_argument(
        "--save-baseline",
        default=None,
        metavar="FILE",
        help="run the profile and write its runs as a baseline FILE (with FILE's "
        ".machine.json: this machine's CPU and float kernels), instead of checking; name a "
        "baseline for another kind of machine PROFILE.LABEL.csv beside PROFILE.csv",
    )
    sweep_args(sp, every_run=True)
    return p


# ---------------------------------------------------------------------------------------------


def _say(msg: str) -> None:
    print(msg, file=sys.stderr)


def _load_plugins(modules: list[str]) -> None:
    from study import registry

    try:
        registry.load_plugins(modules)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _scoped_overrides(sets: list[str], agents: Sequence[str]) -> dict[str, dict[str, str]]:
    """``--set`` items split per agent: ``alpha=0.2`` for all, ``q-mlp.alpha=0.2`` for one."""
    from study.config import parse_sets

    parsed = parse_sets(sets)
    per: dict[str, dict[str, str]] = {a: {} for a in agents}
    for key, value in parsed.items():
        head, dot, rest = key.partition(".")
        if dot and head in per:
            per[head][rest] = value  # scoped beats global, whatever the order
        elif dot:  # parameter names have no dots: this is a scope naming no agent of the run
            raise ValueError(
                f"--set {key}={value}: {head!r} is not one of the agents being run "
                f"({', '.join(agents)})"
            )
        else:
            for a in agents:
                per[a].setdefault(key, value)
    return per


def _plan_run(args: argparse.Namespace) -> list[Any]:
    from study import registry, sweep
    from study.spec import Budgets, Protocol

    seeds = sweep.parse_seeds(args.seeds)
    # a method or task named twice is planned once (dict.fromkeys keeps the order)
    names = list(dict.fromkeys(registry.get(a).name for a in args.agents))
    overrides = _scoped_overrides(args.set, names)
    given = (args.max_episodes, args.max_steps, args.max_cpu_s)
    # With no budget given, the default episode budget; with any given, exactly those.
    budgets = Budgets(*given) if any(v is not None for v in given) else Budgets()
    protocol = Protocol(
        test_every=args.test_every,
        success_steps=args.success_steps,
        trial_max_steps=args.success_steps,
        generalization=args.generalization,
    )
    import envs

    tasks = list(dict.fromkeys(envs.task(t).code for t in args.tasks))
    specs = []
    for a in names:
        specs += sweep.plan(tasks, [a], seeds, overrides[a], budgets, protocol)
    return specs


def _executor(args: argparse.Namespace, n_runs: int):
    """The executor the options ask for; UsageError (before any run) for a bad combination, a
    missing dask or a scheduler that cannot be reached."""
    from study import sweep

    if args.scheduler is not None and args.executor != "dask":
        raise UsageError(
            f"--scheduler {args.scheduler} needs --executor dask (got --executor {args.executor})"
        )
    if args.executor == "dask":
        return _dask_executor(args, n_runs)
    n = args.workers or sweep.default_workers()
    n = min(n, max(1, n_runs))
    return sweep.SerialExecutor() if n == 1 else sweep.ProcessExecutor(n)


def _dask_executor(args: argparse.Namespace, n_runs: int):
    from study import dask_executor, sweep

    try:
        dask_executor.require_distributed()
    except ValueError as err:
        raise UsageError(f"--executor dask: {err}") from None
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError(
                f"--workers {args.workers} sizes a local dask cluster; with --scheduler "
                f"{args.scheduler} the cluster's own workers run the sweep (drop --workers)"
            )
        try:
            return dask_executor.DaskExecutor.connect(args.scheduler)
        except ValueError as err:
            raise UsageError(str(err)) from None
    if n_runs == 0:  # nothing to run: no cluster to start
        return sweep.SerialExecutor()
    n = min(args.workers or sweep.default_workers(), n_runs)
    return dask_executor.DaskExecutor.local(n)


def _execute(specs, results, args) -> Any:
    from study import sweep

    t0 = time.time()
    rerunning = getattr(args, "rerun_changed", False)
    dry_run = getattr(args, "dry_run", False)
    prepared = sweep.pending(specs, results, rerunning, read_only=dry_run)
    todo = len(prepared.todo)
    stop_by = getattr(args, "stop_by", None)
    if stop_by is not None:
        _check_stop_by(prepared.todo, args)
    if dry_run:
        _say_dry_run(specs, prepared, results, args)
        return None
    from study import preflight

    remote = getattr(args, "scheduler", None) is not None  # its workers may have other packages
    try:  # each method built, and the user's parameters tried, before any run (study.preflight)
        preflight.check(prepared.todo, say=_say, build_all=not remote)
    except preflight.PreflightError as err:
        raise UsageError(str(err)) from None
    for problem in prepared.report.problems:
        _say(f"study: warning: {problem}")
    _say_stale(prepared.report.stale, prepared.report.unchecked, rerunning)
    try:
        executor = _executor(args, todo)
    except KeyboardInterrupt:  # while a local dask cluster starts
        _say("study: interrupted before any run started")
        raise SystemExit(130) from None
    try:
        describe = getattr(executor, "describe", None)
        where = describe() if describe else f"{getattr(executor, 'workers', 1)} worker(s)"
        fits = (
            f" (those whose CPU budget ends before "
            f"{time.strftime('%H:%M', time.localtime(stop_by))}: --stop-by)"
            if stop_by is not None
            else ""
        )
        _say(
            f"study: {len(specs)} runs planned, {len(specs) - todo} already recorded in "
            f"{results.path}; running {todo} on {where}{fits}"
        )
        for note in getattr(executor, "notes", ()):
            _say(f"study: warning: {note}")
        try:
            report = sweep.execute(
                specs,
                results,
                executor,
                progress=not args.no_progress,
                prepared=prepared,
                stop_by=stop_by,
            )
        except KeyboardInterrupt:
            done = sum(1 for s in specs if results.has(s))
            _say(
                f"study: interrupted; {done} of {len(specs)} runs are recorded in "
                f"{results.path}. Run the same command again to resume."
            )
            raise SystemExit(130) from None
    finally:
        close = getattr(executor, "close", None)
        if close:
            close()  # a dask client, and the local cluster it started
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(report.outcomes.items())) or "none"
    for label, reason in report.failed.items():
        _say(f"study: warning: run {label} failed on the executor and is not recorded: {reason}")
    if report.claimed:
        who = sorted(set(report.claimed.values()))
        _say(
            f"study: {len(report.claimed)} runs were left to another sweep running them right now "
            f"({', '.join(who)}); run the same command again after it ends to report them"
        )
    if report.deferred:
        _say(
            f"study: {len(report.deferred)} runs not started: each one's CPU budget would not "
            f"end before {time.strftime('%Y-%m-%d %H:%M', time.localtime(stop_by))} "
            "(--stop-by); the same command starts them"
        )
    failed = (
        f"; {len(report.failed)} failed and not recorded (the same command runs them again)"
        if report.failed
        else ""
    )
    _say(
        f"study: ran {report.ran} runs in {time.time() - t0:.0f} s ({outcomes}); "
        f"{report.skipped} skipped as already recorded{failed}"
    )
    return report


def _say_dry_run(specs, prepared, results, args: argparse.Namespace) -> None:
    """What ``--dry-run`` prints: the runs a sweep would make, per method and task, with their
    CPU budget at most, and what is recorded already; nothing is run or written."""
    from study import sweep
    from study.profiles import _ranges

    todo, report = prepared.todo, prepared.report
    _say(
        f"study: dry run (nothing run or written): {len(specs)} runs planned, {report.skipped} "
        f"already recorded in {results.path}, {len(todo)} to run"
    )
    for problem in report.problems:
        _say(f"study: warning: {problem}")
    _say_stale(report.stale, report.unchecked, getattr(args, "rerun_changed", False))
    groups: dict[tuple[str, str], list[Any]] = {}
    for spec in todo:
        groups.setdefault((spec.agent, spec.task), []).append(spec)
    total, unbounded = 0.0, 0
    for (agent, task), runs in groups.items():
        caps = [s.budgets.max_cpu_s for s in runs]
        bounded = [c for c in caps if c is not None]
        total += sum(bounded)
        unbounded += len(caps) - len(bounded)
        if len(bounded) == len(caps):
            cpu = f"at most {sum(bounded) / 3600:,.1f} CPU-hours ({max(bounded):,.0f} CPU s a run)"
        else:
            cpu = "no CPU budget: as long as its other budgets take"
        seeds = _ranges([s.seed for s in runs])
        _say(f"  {agent} on {task}: {len(runs)} runs (seeds {seeds}), {cpu}")
    if todo and unbounded == len(todo):
        _say("study: no run to make has a CPU budget, so how long they take is not bounded")
    elif todo:
        bound = f"at most {total / 3600:,.1f} CPU-hours"
        if unbounded:
            bound += f" for the {len(todo) - unbounded} runs with a CPU budget"
        if getattr(args, "scheduler", None) is None:  # a remote cluster's size is its own
            workers = min(args.workers or sweep.default_workers(), len(todo))
            bound += f", about {total / 3600 / workers:,.1f} hours on {workers} worker(s)"
        _say(f"study: {bound} if every run used its whole CPU budget (runs that solve stop sooner)")


def _check_stop_by(todo, args: argparse.Namespace) -> None:
    """``--stop-by`` needs runs that end by their own CPU budget, started one at a time."""
    if args.executor == "dask":
        raise UsageError(
            "--stop-by works with --executor local (a dask cluster is handed every run at once, "
            "so when each starts is not the sweep's to decide)"
        )
    for spec in todo:
        if spec.budgets.max_cpu_s is None:
            raise UsageError(
                f"--stop-by: {spec.agent} on {spec.task} has no CPU budget, so when its run would "
                "end is not known; give --max-cpu-s"
            )


def _say_stale(stale: dict[str, list[str]], unchecked: int, rerunning: bool) -> None:
    """Warn of records made with project code that has changed since (``study.dependencies``)."""
    from study import dependencies

    line = dependencies.summary(stale)
    if line:
        what = (
            "running them again (--rerun-changed)"
            if rerunning
            else "kept as they are; --rerun-changed runs them again"
        )
        if any(m.endswith(" (source)") for mods in stale.values() for m in mods):
            what += (
                "; a record whose method's own module changed ('(source)') no longer matches its "
                "spec's key: `study rerun --results DIR` runs it again at the current code"
            )
        _say(f"study: warning: {line}: {what}")
    if unchecked and not stale:
        _say(
            f"study: {unchecked} record(s) kept predate dependency tracking "
            "(their shared code cannot be checked; only their own module is)"
        )


def _stale_records(records: list[dict[str, Any]]) -> tuple[dict[str, list[str]], int]:
    """({label: changed modules}, unchecked) for the records of methods registered here."""
    from study import dependencies, registry

    registry.load_builtin()
    entries = registry.AGENTS.values()
    return dependencies.stale(
        records,
        {e.factory.__module__ for e in entries},
        {e.name: e.code_version for e in entries},
    )


def _load_records(
    results, specs=None, problems_out=None, all_out=None, scanned=None
) -> list[dict[str, Any]]:
    """The folder's complete records (only ``specs``' if given), one per (task, agent, seed);
    every other file in ``records/`` is named in a warning (and appended to ``problems_out``);
    every complete record, unfiltered, is appended to ``all_out``. ``scanned``: the folder's
    ``scan()`` already made (by ``_existing_results``), so it is not read twice."""
    records, problems = scanned if scanned is not None else results.scan()
    if all_out is not None:
        all_out.extend(records)
    for problem in problems:
        _say(f"study: warning: {problem}")
    if problems_out is not None:
        problems_out.extend(problems)
    if specs is not None:
        keys = {s.key for s in specs}
        records = [r for r in records if r["key"] in keys]
    return _dedupe(records)


def _write_reports(results, specs=None, plots: bool = True, profile=None, scanned=None) -> None:
    """Write a folder's tidy tables, Table-1-style tables, plots, packed records and provenance.

    With a ``profile`` (``study reproduce``), also the paper's Table 1 (``table1.md``, task 2b)
    and its companions (``table-1a.md`` ...), with a row for each of the paper's methods whether
    it ran or not.
    """
    from study import collect, dependencies, provenance, registry, report

    problems: list[Any] = []
    scanned_all: list[dict[str, Any]] = []
    records = _load_records(results, specs, problems, scanned_all, scanned)
    runs = collect.runs_frame(records)
    curves = collect.curves_frame(records)
    published = report.load_published()
    out = results.path
    damaged = [p for p in problems if "not a record file" not in p.reason]
    warning = (
        f"\n**Warning: {len(damaged)} damaged record(s) in this folder were not counted in any "
        "table (named in PROVENANCE.md); the same sweep command runs them again.**\n"
        if damaged
        else ""
    )
    _atomic_write(out / "runs.csv", runs.to_csv(index=False))
    _atomic_write(out / "curves.csv", curves.to_csv(index=False))
    _atomic_write(out / "summary.csv", report.summarize(runs, published).to_csv(index=False))
    for fmt in ("md", "csv", "tex"):
        text = report.table1(runs, published, fmt)
        _atomic_write(out / f"table.{fmt}", text + (warning if fmt == "md" else ""))
    paper_files = []
    if profile is not None and profile.paper_tables:
        registry.load_builtin()
        for task in profile.tasks:
            name = "table1.md" if task == "2b" else f"table-{task}.md"
            text = report.paper_table(
                runs, published, task, registered=registry.AGENTS, note=profile.note
            )
            _atomic_write(out / name, text + warning)
            paper_files.append(name)
    packed = results.pack(scanned_all)  # the scan above, not a second one
    written = []
    if plots and len(runs):
        from study import plots as plotting

        written = plotting.write_plots(runs, curves, published, out / "plots")
    stale, unchecked = _stale_records(records)
    if stale:
        _say_stale(stale, 0, rerunning=False)
    versions = provenance.package_versions()
    run_commits = Counter(r["provenance"].get("git_commit", "unknown") for r in records)
    run_commands = Counter(r["provenance"].get("command", "unknown") for r in records)
    lines = [
        f"# Provenance of `{out}`",
        "",
        f"- command: `{provenance.command_line()}`",
    ]
    if profile is not None:
        lines.append(
            f"- profile: `{profile.name}` ({profile.description})"
            + (f"; **a cheaper version**: {profile.note}" if profile.note else "")
        )
    lines += [
        f"- commit (reports): `{provenance.git_commit()}`",
        "- commit (runs, from the records): "
        + ", ".join(f"`{c}` ({n} runs)" for c, n in sorted(run_commits.items())),
        "- commands (runs, from the records): "
        + "; ".join(f"`{c}` ({n} runs)" for c, n in sorted(run_commands.items())),
        f"- written: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}",
        f"- machine: {provenance.machine()['cpu']}, {provenance.machine()['cores']} cores",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- runs: {len(runs)} ({int(runs.solved.sum()) if len(runs) else 0} solved)",
        f"- damaged records, not counted: {len(damaged)}"
        + "".join(f"\n  - `{p.path.name}`: {p.reason}" for p in damaged),
        "- records made with project code that differs from the reports' commit "
        f"(`study.dependencies`): {len(stale)}"
        + (f": {dependencies.summary(stale)}" if stale else "")
        + (f"; {unchecked} predate dependency tracking (unchecked)" if unchecked else ""),
        "",
        "Files: "
        + "".join(f"`{f}`, " for f in paper_files)
        + "`runs.csv` (one row per run), `curves.csv` (learning curves), `summary.csv`,",
        "`table.md|csv|tex` (Table-1 style, published numbers beside ours), "
        + (", ".join(f"`plots/{p.name}`" for p in written) or "no plots")
        + f". `{results.archive.name}`: every complete record of the folder ({packed}), one JSON",
        "per line with full provenance and a digest; `study report --results DIR` rebuilds every",
        "file here from it, and the command above resumes from it.",
        "",
    ]
    _atomic_write(out / "PROVENANCE.md", "\n".join(lines))
    _say(
        f"study: wrote {out}/"
        + "".join(f"{f}, " for f in paper_files)
        + "runs.csv, summary.csv, table.md|csv|tex"
        + (", plots/" if written else "")
        + f", {results.archive.name}, PROVENANCE.md"
    )


def _atomic_write(path: Path, text: str) -> None:
    """Write a report file whole or not at all (a reader never sees half of it)."""
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _dedupe(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per (task, agent, seed): the latest, with a warning naming the others."""
    best: dict[tuple, dict[str, Any]] = {}
    for r in records:
        s = r["spec"]
        k = (s["task"], s["agent"], s["seed"])
        if k in best:
            older, newer = sorted([best[k], r], key=lambda x: x.get("finished_at", ""))
            _say(
                f"study: warning: two records for {'/'.join(map(str, k))} (different specs); "
                f"using {newer['key']}, not {older['key']}"
            )
            best[k] = newer
        else:
            best[k] = r
    return list(best.values())


def _results_dir(path: str | None, default: str, dry_run: bool = False):
    from study.store import ResultsDir

    rd = ResultsDir(path or default)
    if dry_run:  # nothing is written: the folder need not exist
        if rd.path.exists() and not rd.path.is_dir():
            raise UsageError(f"results folder {rd.path} is a file, not a folder")
        return rd
    try:
        rd.check_writable()
    except ValueError as err:
        raise UsageError(str(err)) from None
    return rd


# ---------------------------------------------------------------------------------------------


def cmd_list(args: argparse.Namespace) -> int:
    import dataclasses

    import envs
    from study import registry
    from study.config import field_docs

    _load_plugins(args.plugin)
    print("Tasks")
    for t in envs.TASKS.values():
        print(
            f"  {t.code}  {t.env_id:<30} {t.description}; observes {', '.join(t.observation_names)}"
        )
    print("\nMethods (name, kind, tasks)")
    for name in sorted(registry.AGENTS):
        e = registry.AGENTS[name]
        mark = "  [paper Table 1]" if e.paper_table else ""
        print(f"  {name:<12} {e.kind:<10} {','.join(e.tasks):<12} {e.summary}{mark}")
        docs = field_docs(e.config_cls)
        for f in dataclasses.fields(e.config_cls):
            values = {t: getattr(c, f.name) for t, c in e.per_task.items()}
            if len(set(map(repr, values.values()))) == 1:
                shown = repr(next(iter(values.values())))
            else:
                shown = ", ".join(f"{t}={v!r}" for t, v in values.items())
            print(f"      {f.name} = {shown}")
            if f.name in docs:
                print(f"          {docs[f.name]}")
        for code, note in e.extrapolated.items():
            print(f"      ({code}: parameters extrapolated: {note})")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    _load_plugins(args.plugin)
    try:
        specs = _plan_run(args)
    except ValueError as err:
        raise UsageError(str(err)) from None
    results = _results_dir(args.results, "runs", args.dry_run)
    if _execute(specs, results, args) is None:  # --dry-run
        return 0
    # the folder's tables cover every run recorded in it, as `study report` writes them: a
    # folder grown by several commands (other tasks, more seeds) is one table, not the last
    # command's slice of it
    _write_reports(results, None, plots=True)
    print((results.path / "table.md").read_text())
    return 0


def _rerun_plan(records: list[dict[str, Any]], args: argparse.Namespace):
    """([(old record, new spec)], [refusal]) for the records whose own module changed.

    The new spec is the record's task, seed, parameters, budgets and protocol at the current
    code, plus ``--set``. A record is refused, with the reason, when its method is not
    registered here, when a parameter it has no longer exists, or when the method gained a
    parameter since (the rerun would otherwise take its default silently: ``--set`` it)."""
    from study import registry
    from study.runner import build_spec
    from study.spec import RunSpec

    wanted = None if args.agents is None else {registry.get(a).name for a in args.agents}
    agents = sorted({r["spec"]["agent"] for r in records if r["spec"]["agent"] in registry.AGENTS})
    overrides = _scoped_overrides(args.set, agents)
    plan, refused = [], []
    for r in records:
        old = RunSpec.from_dict(r["spec"])
        if wanted is not None and old.agent not in wanted:
            continue
        entry = registry.AGENTS.get(old.agent)
        if entry is None:
            refused.append(f"{r['label']}: method {old.agent!r} is not registered (--plugin?)")
            continue
        if old.code_version == entry.code_version:
            continue  # made with the method's current source
        given = overrides.get(old.agent, {})
        try:
            new = build_spec(
                old.task, old.agent, old.seed, {**old.config, **given}, old.budgets, old.protocol
            )
        except ValueError as err:
            refused.append(f"{r['label']}: {err}")
            continue
        added = sorted(k for k in new.config if k not in old.config and k not in given)
        if added:
            shown = ", ".join(f"{k}={new.config[k]!r}" for k in added)
            refused.append(
                f"{r['label']}: {old.agent} has parameters its record lacks ({shown}): give "
                f"--set {added[0]}=VALUE (the value the record's run effectively used)"
            )
            continue
        plan.append((r, new))
    return plan, refused


def cmd_rerun(args: argparse.Namespace) -> int:
    """Bring a folder's records up to its methods' current source; nothing is lost."""
    _load_plugins(args.plugin)
    from study import registry
    from study.store import SUPERSEDED

    registry.load_builtin()
    if args.results is None:
        raise UsageError("study rerun needs --results DIR (the folder whose records to rerun)")
    results, (records, _) = _existing_results(args.results)
    try:
        plan, refused = _rerun_plan(records, args)
    except ValueError as err:
        raise UsageError(str(err)) from None
    if refused:
        shown = "; ".join(refused[:3]) + (
            f"; and {len(refused) - 3} more" if len(refused) > 3 else ""
        )
        raise UsageError(
            f"study rerun: {len(refused)} record(s) cannot be rerun as they are: {shown}"
        )
    if not plan:
        _say(f"study: every record in {results.path} was made with its method's current source")
        return 0
    if _execute([new for _, new in plan], results, args) is None:  # --dry-run
        return 0
    done = [old for old, new in plan if results.load(new)[0] is not None]
    moved = results.supersede(done)
    _say(
        f"study: {moved} record(s) replaced by their rerun at the current code and kept in "
        f"{results.path / SUPERSEDED}"
        + (
            f"; {len(plan) - moved} not rerun yet (the same command resumes)"
            if moved < len(plan)
            else ""
        )
    )
    _write_reports(results, None, plots=True)
    return 0


def _existing_results(path: str):
    """The results folder at ``path`` and its ``scan()`` (records, problems), or a UsageError
    naming what is missing; callers pass the scan on instead of reading the folder again."""
    from study.store import ResultsDir

    rd = ResultsDir(path)
    if not rd.path.is_dir():
        raise UsageError(
            f"no records in {path!r}: no such folder (make one with study run --results {path})"
        )
    if not rd.records.is_dir() and not rd.archive.exists():
        raise UsageError(
            f"no records in {path!r} (expected {path}/records/*.json from study run, or the "
            f"packed {path}/{rd.archive.name})"
        )
    try:
        records, _ = rd.scan()
    except OSError as err:
        raise UsageError(f"cannot read the records in {path!r}: {err.strerror or err}") from None
    if not records:
        for problem in _:
            _say(f"study: warning: {problem}")
        raise UsageError(
            f"no complete records in {path!r}: its records folder is empty or every file in it is "
            "damaged (study report names them)"
        )
    return rd, (records, _)


def cmd_report(args: argparse.Namespace) -> int:
    """Reports from the records already in a folder (nothing is run)."""
    _load_plugins(args.plugin)
    prof = None
    if args.profile is not None:
        try:
            prof = _reproduce_profile(args)  # the cheaper version, if --seeds/--budget-scale
        except ValueError as err:
            raise UsageError(str(err)) from None
    elif args.seeds is not None or args.budget_scale != 1.0:
        raise UsageError("--seeds and --budget-scale describe a profile: give --profile too")
    results, scanned = _existing_results(args.results)
    _write_reports(results, None, plots=True, profile=prof, scanned=scanned)
    print((results.path / (prof.first_table if prof else "table.md")).read_text())
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    from study import collect, report

    rd, scanned = _existing_results(args.results)
    runs = collect.runs_frame(_load_records(rd, scanned=scanned))
    if args.normalise_cpu:
        from study import provenance

        runs, note = report.normalise_cpu(runs, provenance.REFERENCE_MACHINE["calibration_s"])
        _say(f"study: {note}")
        ref = provenance.REFERENCE_MACHINE["cpu"]
        if args.format == "md":
            print(f"**{note}** (reference: {ref}; `envs/calibrate.py`)\n")
        elif args.format == "tex":
            print(f"% {note} (reference: {ref})")
    if args.format == "csv":
        sys.stdout.write(report.table1(runs, report.load_published(), "csv"))
    else:
        print(report.table1(runs, report.load_published(), args.format))
    return 0


def cmd_field(args: argparse.Namespace) -> int:
    """The field table (``study.field``): every rule checked before anything is written."""
    from study import field, provenance

    out = Path(args.results) if args.results else Path(args.sources).parent
    try:
        paths = field.write_field(
            args.sources, out, provenance.command_line(), normalise_cpu=args.normalise_cpu
        )
    except field.FieldError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"cannot write the field to {str(out)!r}: {err.strerror or err}") from None
    _say("study: wrote " + ", ".join(str(p) for p in paths))
    print((out / "table.md").read_text())
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from study import collect, report
    from study import plots as plotting

    rd, scanned = _existing_results(args.results)
    records = _load_records(rd, scanned=scanned)
    out = Path(args.out) if args.out else rd.path / "plots"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"cannot write plots to {str(out)!r}: {err.strerror}") from None
    try:
        paths = plotting.write_plots(
            collect.runs_frame(records), collect.curves_frame(records), report.load_published(), out
        )
    except OSError as err:
        raise UsageError(f"cannot write plots to {str(out)!r}: {err.strerror or err}") from None
    for p in paths:
        print(p)
    return 0


def _profile_specs(name: str) -> list[Any]:
    from study import profiles

    return profiles.profile(name).specs()


def _reproduce_profile(args: argparse.Namespace):
    """The profile asked for, made cheaper by --seeds/--budget-scale if given."""
    from study import profiles, sweep

    prof = profiles.profile(args.profile)
    seeds = sweep.parse_seeds(args.seeds) if args.seeds is not None else None
    return prof.cheaper(seeds, args.budget_scale)


def cmd_reproduce(args: argparse.Namespace) -> int:
    _load_plugins(args.plugin)
    try:
        prof = _reproduce_profile(args)
        specs = prof.specs()
    except ValueError as err:
        raise UsageError(str(err)) from None
    default = f"results/{prof.name}"
    if prof.note:  # a cheaper version never mixes its records into the profile's own folder
        default += f"-seeds{args.seeds or 'all'}-x{args.budget_scale:g}"
    results = _results_dir(args.results, default, args.dry_run)
    if _execute(specs, results, args) is None:  # --dry-run
        return 0
    _write_reports(results, specs, plots=True, profile=prof)
    print((results.path / prof.first_table).read_text())
    return 0


def _run_check_profile(specs: list[Any], args: argparse.Namespace):
    """Run the check's profile into ``--results`` (or a fresh temporary folder) and write its
    tables; the folder."""
    folder = args.results or tempfile.mkdtemp(prefix="study-check-")
    results = _results_dir(folder, folder)
    _execute(specs, results, args)
    _write_reports(results, specs, plots=False)
    return results


def cmd_check(args: argparse.Namespace) -> int:
    import pandas as pd

    from study import check, profiles, provenance

    _load_plugins(args.plugin)
    try:
        prof = profiles.profile(args.profile)
        specs = prof.specs()
    except ValueError as err:
        raise UsageError(str(err)) from None
    if args.save_baseline is not None:
        results = _run_check_profile(specs, args)
        dest = check.save_baseline(
            results.path / "runs.csv", args.save_baseline, profile=prof.name,
            command=provenance.command_line(),
        )  # fmt: skip
        _say(f"study: wrote the baseline {dest} ({len(specs)} runs) and its machine description")
        return 0
    base_path = Path(args.baseline or f"baselines/{prof.name}.csv")
    if not args.alpha < 1:
        raise UsageError(f"--alpha must be in (0, 1), got {args.alpha}")
    mode = args.mode
    if mode == "auto":
        mode = "exact" if prof.deterministic else "statistical"
    if mode == "exact" and not prof.deterministic:
        raise UsageError(
            f"--mode exact needs a deterministic profile; {prof.name!r} has CPU-time budgets "
            "that can bind, so its runs differ between machines (use --mode statistical)"
        )
    which = ""
    agreed = None  # on a machine like none of the baselines' (auto mode): check.agreed_baseline
    try:
        if mode == "exact":  # before any run: a baseline this machine can reproduce exactly
            try:
                base_path, which = check.pick_baseline(base_path)
            except ValueError:
                agreed = check.agreed_baseline(base_path) if args.mode == "auto" else None
                if agreed is None:
                    raise
        baseline = (
            check.read_runs(base_path, f"baseline {str(base_path)!r}")
            if agreed is None
            else agreed.exact
        )
    except (ValueError, pd.errors.ParserError) as err:
        raise UsageError(str(err)) from None
    if mode == "statistical":
        _refuse_a_check_that_cannot_fail(baseline, specs, args.alpha)
    dependent = None
    if agreed is not None:
        _say(f"study: {agreed.describe(check.this_machine())}")
        dependent, untestable = _testable(agreed.dependent, specs, args.alpha)
        if agreed.exact.empty and dependent.empty:
            raise UsageError(
                "no baseline was made on a machine like this one, and the baselines made on "
                "other kinds of machine agree on no cell while no machine-dependent cell has "
                "runs enough for a statistical test: this check could not fail. Make a baseline "
                f"here: study check --profile {prof.name} --save-baseline "
                f"{base_path.parent / (base_path.stem + '.LABEL.csv')}"
            )
        for cell in untestable:
            _say(f"study: warning: {cell} is not checked: {untestable[cell]}")
    if which:
        _say(f"study: {which}")
    results = _run_check_profile(specs, args)
    folder = results.path
    current = check.read_runs(results.path / "runs.csv", "current runs.csv")
    if mode == "exact":
        exact_current = current
        if agreed is not None:
            cells = set(zip(agreed.dependent.task, agreed.dependent.agent))
            exact_current = current[[c not in cells for c in zip(current.task, current.agent)]]
        report = check.compare_exact(baseline, exact_current)
        print(check.format_exact(report))
        if agreed is not None:
            return _check_on_a_new_machine(dependent, baseline, current, report, specs,
                                           args.alpha, folder)  # fmt: skip
        if report.failed:
            _say(
                f"study: check FAILED: {len(report.differences)} difference(s) from the baseline "
                f"(results in {folder})"
            )
            return 1
        _say(f"study: check passed: {report.compared} runs identical to the baseline")
        return 0
    checks = check.compare(baseline, current, alpha=args.alpha)
    print(check.format_checks(checks))
    failed = [c for c in checks if c.failed]
    if failed:
        _say(f"study: check FAILED for {len(failed)} of {len(checks)} cells (results in {folder})")
        return 1
    _say(f"study: check passed: {len(checks)} cells, none learns slower than the baseline")
    return 0


def _check_on_a_new_machine(dependent, baseline, current, report, specs, alpha, folder) -> int:
    """The verdict of an ``auto`` check on a machine like none of the baselines' (after the
    exact comparison of the agreed cells, ``report``). Those baselines agreeing does not make a
    cell machine-independent on this machine too (measured: SARSA-CABA's 1a runs agree on an
    Intel Xeon and an AVX-512 AMD EPYC and differ on an AVX2 one), so a cell with a differing
    run is judged as a machine-dependent one is, by the statistical tests against the first
    baseline; a cell that is missing, or a run missing from one, fails as in the exact check."""
    import pandas as pd

    from study import check

    differing = report.differing_cells
    if differing:
        _say(
            "study: warning: cells the other machines agree on differ here, so this machine "
            f"differs in them too or the change did: {', '.join(f'{t}/{a}' for t, a in differing)}"
            "; tested statistically"
        )
    rows = [(t, a) in set(differing) for t, a in zip(baseline.task, baseline.agent)]
    tested = pd.concat([dependent, baseline[rows]], ignore_index=True)
    to_test, weak = _testable(tested, specs, alpha)
    for cell, why in weak.items():
        if cell in {f"{t}/{a}" for t, a in differing}:
            _say(f"study: warning: {cell} is not checked: {why}")
    slower = []
    if not to_test.empty:
        checks = check.compare(to_test, current, alpha=alpha)
        print(check.format_checks(checks))
        slower = [f"{c.task}/{c.agent}" for c in checks if c.failed]
    if report.missing or slower:
        what = [f"{report.missing} missing run(s) or cell(s)"] if report.missing else []
        if slower:
            what.append(f"cell(s) slower (statistically): {', '.join(slower)}")
        _say(f"study: check FAILED: {'; '.join(what)} (results in {folder})")
        return 1
    n_tested = to_test.groupby(["task", "agent"]).ngroups if not to_test.empty else 0
    _say(
        f"study: check passed: {report.compared - len(report.differences)} of {report.compared} "
        f"agreed runs identical to the baseline, and {n_tested} cell(s) tested statistically "
        "no slower (this machine's own baseline would make the check exact)"
    )
    return 0


def _weak_cells(baseline, specs, alpha: float):
    """The statistical tests' threshold over ``baseline``'s cells (alpha over two tests a cell)
    and the cells whose planned runs cannot reach it, as (task, agent, baseline runs, planned
    runs): a test of such a cell cannot fail (``check.min_p``)."""
    from study import check

    planned = Counter((s.task, s.agent) for s in specs)
    cells = baseline.groupby(["task", "agent"]).size()
    threshold = alpha / max(1, 2 * len(cells))
    weak = [
        (t, a, n, planned[(t, a)])
        for (t, a), n in cells.items()
        if check.min_p(n, planned[(t, a)]) >= threshold
    ]
    return threshold, weak


def _testable(baseline, specs, alpha: float):
    """``baseline``'s runs of the cells a statistical test can fail with the planned runs, and
    for each other cell why not."""
    from study import check

    threshold, weak = _weak_cells(baseline, specs, alpha)
    why = {
        f"{t}/{a}": f"its {n} baseline and {m} planned runs cannot reach p < {threshold:.3g} "
        f"(smallest possible p {check.min_p(n, m):.3g})"
        for t, a, n, m in weak
    }
    keep = [f"{t}/{a}" not in why for t, a in zip(baseline.task, baseline.agent)]
    return baseline[keep].reset_index(drop=True), why


def _refuse_a_check_that_cannot_fail(baseline, specs, alpha: float) -> None:
    """Before any run: every cell must be able to reach its threshold with the runs planned."""
    from study import check

    threshold, weak = _weak_cells(baseline, specs, alpha)
    if weak:
        t, a, n, m = weak[0]
        cells = baseline.groupby(["task", "agent"]).ngroups
        raise UsageError(
            f"a statistical check with these runs cannot fail: cell {t}/{a} has {n} baseline and "
            f"{m} planned runs, so its smallest possible p-value is {check.min_p(n, m):.3g}, not "
            f"below the threshold "
            f"{threshold:.3g} (alpha {alpha:g} over {2 * cells} tests); {len(weak)} cell(s) "
            "are like it. Use more seeds, a larger --alpha, or --mode exact on a deterministic "
            "profile"
        )


COMMANDS = {
    "list": cmd_list,
    "run": cmd_run,
    "report": cmd_report,
    "table": cmd_table,
    "plot": cmd_plot,
    "field": cmd_field,
    "reproduce": cmd_reproduce,
    "rerun": cmd_rerun,
    "check": cmd_check,
}


def planned_specs(argv: Sequence[str]) -> list[Any]:
    """The runs the command ``argv`` plans (``run``, ``reproduce`` and ``check``; none for the
    others: ``rerun`` plans from the records it reads), as the command plans them, plugins
    loaded; errors raise as in the command. For the local cluster's forkserver, which warms
    their kernels (``study.forkserver_warm``)."""
    from study import profiles

    args = _build_parser().parse_args(list(argv))
    if args.command == "run":
        _load_plugins(args.plugin)
        return _plan_run(args)
    if args.command == "reproduce":
        _load_plugins(args.plugin)
        return _reproduce_profile(args).specs()
    if args.command == "check":
        _load_plugins(args.plugin)
        return profiles.profile(args.profile).specs()
    return []


def _start_forkserver(argv: Sequence[str]) -> int | None:
    """A local dask cluster is wanted: start the process its workers will fork from now, so
    its imports overlap this process's planning (``study.dask_executor``); its pid if this
    started it. Nothing if dask is missing (the command then says how to install it). A
    command that starts no cluster (nothing left to run) or fails (bad input found later)
    ends it after a second. The server is handed ``argv``, plans the same runs and warms their
    kernels for the workers, unless the environment sets ``POLESTUDY_FORKSERVER_WARM=0``."""
    import importlib.util

    try:
        if importlib.util.find_spec("distributed") is None:
            return None
    except ValueError:  # a stand-in module without a spec: let require_distributed judge
        return None
    from study import dask_executor  # cheap: it imports dask only when a cluster starts

    # POLESTUDY_FORKSERVER_WARM=0: no warm-up (benchmarks/bench_sweep.py measures both)
    warm = os.environ.get("POLESTUDY_FORKSERVER_WARM", "1") != "0"
    return dask_executor.start_forkserver(argv if warm else None)


def main(argv: Sequence[str] | None = None) -> int:
    forkserver = None
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        args = _build_parser().parse_args(argv)
        if getattr(args, "executor", None) == "dask" and getattr(args, "scheduler", None) is None:
            forkserver = _start_forkserver(argv)
        if forkserver is not None:
            from study import dask_executor

            clusters = dask_executor.local_clusters_started()
        try:
            return COMMANDS[args.command](args)
        finally:
            if forkserver is not None:  # reaped here, with the workers it reaped: their CPU
                # is then this process's children's. With no cluster started by this command
                # (nothing to run, or bad input found first) it may still be warming kernels
                # that no worker will use: ended after a second. A command that started one
                # waits for its workers whatever its status (a failed check ran them too).
                used = dask_executor.local_clusters_started() > clusters
                wait = dask_executor.FORKSERVER_STOP_S if used else 1.0
                dask_executor.stop_forkserver(forkserver, timeout=wait)
    except UsageError as err:
        msg = str(err)
        print(msg if msg.startswith("study") else f"study: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `study list | head`: the reader left; not an error of ours
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - silence the interpreter's flush
        return 0


if __name__ == "__main__":
    sys.exit(main())
