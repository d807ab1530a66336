"""Sweeps: tasks × agents × seeds as data, run on an executor, resumable.

A sweep is a list of :class:`RunSpec` (validated before any run starts). :func:`execute` skips the
specs whose complete record is already in the results folder and runs the rest on an executor.
A run returns its record to the process that called :func:`execute`, which writes it atomically
the moment it arrives (whatever the executor, so workers need no shared filesystem and each record
is written exactly once); an interrupted sweep loses at most the runs in flight and the same
command resumes it.

The executor is a small seam (:class:`Executor`): ``map_unordered(fn, items)`` yields ``fn(item)``
for every item, in any order, or a :class:`TaskFailed` for an item whose task the executor could
not complete (a cluster that lost it). Built in: serial (in this process) and a local process
pool; ``study.dask_executor`` plugs dask.distributed in the same way.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import math
import multiprocessing as mp
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import envs
from study import dependencies, provenance, registry
from study.runner import build_spec, run, warm_up
from study.spec import Budgets, RunSpec
from study.spec import Protocol as RunProtocol
from study.store import Claims, Problem, ResultsDir

__all__ = [
    "parse_seeds",
    "plan",
    "execute",
    "Job",
    "TaskFailed",
    "SerialExecutor",
    "ProcessExecutor",
    "SweepReport",
    "Pending",
    "pending",
]


_now = time.time  # the clock ``stop_by`` is read against (a test moves it)

#: The most seeds one sweep may plan (a typo such as 0-10000000000 must not fill the memory).
MAX_SEEDS = 100_000


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,5"``, ``"0-4,10"`` -> sorted unique non-negative seeds."""
    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ValueError(
                f"malformed seed range {text!r}: expected e.g. 0-9, 0,3,5 or 0-4,10 "
                "(non-negative integers; ranges include both ends)"
            )
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ValueError(f"malformed seed range {part!r} in {text!r}: {hi} < {lo}")
        if hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise ValueError(
                f"seed range {text!r} asks for more than {MAX_SEEDS:,} seeds; give at most "
                f"{MAX_SEEDS:,} (e.g. 0-999)"
            )
        seeds.update(range(lo, hi + 1))
    return sorted(seeds)


def plan(
    tasks: Sequence[str],
    agents: Sequence[str],
    seeds: Sequence[int],
    overrides: dict[str, str] | None = None,
    budgets: Budgets | None = None,
    protocol: RunProtocol | None = None,
) -> list[RunSpec]:
    """Every (task, agent, seed) spec, validated; ValueError on the first bad name or value.

    An agent that has no parameters for a task is skipped on that task only if it was not asked
    for explicitly alone; asking for an impossible pair alone is an error.
    """
    tasks = [envs.task(t).code for t in tasks]  # unknown names fail here, before anything runs
    entries = [registry.get(a) for a in agents]
    specs: list[RunSpec] = []
    for t in tasks:
        for entry in entries:
            if t not in entry.per_task and (len(tasks) > 1 or len(agents) > 1):
                continue
            for seed in seeds:
                specs.append(build_spec(t, entry.name, seed, overrides, budgets, protocol))
    if not specs:
        raise ValueError("the sweep is empty: no agent among those given runs on those tasks")
    return specs


@dataclass(frozen=True)
class Job:
    """One run for an executor: its spec and the module that registered its agent.

    A worker that does not know the agent (a ``--plugin`` method on a fresh dask worker) imports
    ``agent_module`` first.
    """

    spec: RunSpec
    agent_module: str

    @property
    def label(self) -> str:
        return self.spec.label


@dataclass(frozen=True)
class TaskFailed:
    """What an executor yields for an item whose task did not complete (not a method's error:
    those are records with ``outcome: "error"``). Such a run is not recorded, so the same
    command runs it again."""

    item: Any
    reason: str


class Executor(Protocol):
    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]: ...


class SerialExecutor:
    """Runs in this process, in order (tests, debugging, ``--workers 1``)."""

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        for item in items:
            yield fn(item)


def _worker_init() -> None:
    from study.provenance import pin_threads

    pin_threads()
    _die_with_parent()


def _die_with_parent() -> None:
    """Ask Linux to end this worker when its parent dies (a killed sweep leaves no orphans)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        pass


class _Ahead:
    """A queue over an iterator that pulls the next item only when asked whether there is one
    (``bool``), and holds at most that one."""

    def __init__(self, items: Iterable[Any]) -> None:
        self._it = iter(items)
        self._next: collections.deque[Any] = collections.deque()

    def __bool__(self) -> bool:
        if not self._next:
            for item in self._it:
                self._next.append(item)
                break
        return bool(self._next)

    def popleft(self) -> Any:
        if not self:
            raise IndexError("pop from an exhausted queue")
        return self._next.popleft()


class ProcessExecutor:
    """A local process pool: one run per worker at a time, results as they finish.

    A worker that dies (killed, out of memory) breaks a ``concurrent.futures`` pool and every run
    in flight with it. The pool is then rebuilt and the runs that were in flight run again, each
    alone: one that kills its worker even alone is given up as a :class:`TaskFailed` (not
    recorded; the same command runs it again), and the rest of the sweep goes on. On Ctrl-C
    queued runs are cancelled and the workers terminated at once, not waited for.
    """

    def __init__(
        self, workers: int, wall_limit: Callable[[Any], float | None] | None = None
    ) -> None:
        self.workers = workers
        self.wall_limit = wall_limit
        """item -> its wall-clock limit in seconds (None: none); :func:`execute` sets
        :func:`wall_limit_s` for its jobs."""

    def _pool(self) -> cf.ProcessPoolExecutor:
        # fork shares the parent's compiled kernels and imported plugins; elsewhere spawn.
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        return cf.ProcessPoolExecutor(
            self.workers, mp_context=mp.get_context(method), initializer=_worker_init
        )

    @staticmethod
    def _terminate(pool: cf.ProcessPoolExecutor) -> None:
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            if proc.is_alive():
                proc.terminate()
        for proc in processes:
            proc.join(timeout=5)

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        # At most one run per worker is submitted at a time, so a broken pool's failed futures
        # are exactly the runs that were in flight, never queued ones that had not started.
        # Those become suspects and run again alone, one at a time: a suspect that breaks the
        # pool on its own is the culprit and is given up; the others are recorded once.
        queue = _Ahead(items)  # pulled only when a worker is free (a sweep claims as it pulls)
        suspects: collections.deque[Any] = collections.deque()
        inflight: dict[cf.Future, tuple[Any, bool]] = {}  # future -> (item, ran alone)
        deadline: dict[cf.Future, float] = {}
        overdue: set[cf.Future] = set()
        pool = self._pool()
        broken = False

        def submit(item: Any, solo: bool) -> None:
            fut = pool.submit(fn, item)
            inflight[fut] = (item, solo)
            limit = self.wall_limit(item) if self.wall_limit else None
            if limit is not None:
                deadline[fut] = time.monotonic() + limit

        try:
            while inflight or suspects or queue:
                if not broken and not inflight and suspects:
                    submit(suspects.popleft(), True)
                alone = any(solo for _, solo in inflight.values())
                # suspects go first, alone, once the pool is idle; `queue` is asked last, so an
                # item is pulled only for a free worker
                while not broken and not alone and len(inflight) < self.workers:
                    if suspects or not queue:
                        break
                    submit(queue.popleft(), False)
                waits = [deadline[f] - time.monotonic() for f in inflight if f in deadline]
                timeout = max(0.0, min(waits)) if waits and not broken else None
                done, _ = cf.wait(inflight, timeout=timeout, return_when=cf.FIRST_COMPLETED)
                if not done and not broken:  # a run is past its wall-clock limit: stop them all
                    now = time.monotonic()
                    overdue |= {f for f in inflight if deadline.get(f, math.inf) <= now}
                    self._terminate(pool)
                    broken = True
                    continue
                for fut in done:
                    item, solo = inflight.pop(fut)
                    deadline.pop(fut, None)
                    try:
                        out = fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = True
                        if fut in overdue:
                            overdue.discard(fut)
                            limit = self.wall_limit(item) if self.wall_limit else None
                            yield TaskFailed(
                                item,
                                f"it ran past its wall-clock limit ({limit:.0f} s) and was stopped",
                            )
                        elif solo:
                            yield TaskFailed(
                                item,
                                "its worker process died while it ran alone (killed, or out "
                                "of memory?)",
                            )
                        else:
                            suspects.append(item)
                        continue
                    yield out
                if broken and not inflight:  # every run of the broken pool is accounted for
                    pool.shutdown(wait=False)
                    pool, broken = self._pool(), False
                    overdue.clear()
        except BaseException:
            self._terminate(pool)
            raise
        pool.shutdown(wait=True)


def wall_limit_s(job: Job) -> float | None:
    """A run's wall-clock limit: a safety net for a run that hangs (blocked, not computing, so
    its CPU budget never binds). Three times its CPU budget plus ten minutes, generous enough
    for a loaded machine; none for a run without a CPU budget."""
    cpu = job.spec.budgets.max_cpu_s
    return None if cpu is None else 3.0 * cpu + 600.0


def default_workers() -> int:
    return max(
        1,
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
    )


@dataclass
class SweepReport:
    planned: int = 0
    skipped: int = 0
    ran: int = 0
    solved: int = 0
    problems: list[Problem] = field(default_factory=list)
    outcomes: dict[str, int] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    """label -> why the executor could not complete the run (not recorded; run again)."""
    claimed: dict[str, str] = field(default_factory=dict)
    """label -> the other sweep running it right now (not run here; the same command later
    finds its record)."""
    stale: dict[str, list[str]] = field(default_factory=dict)
    """label -> the project modules that changed since its record was made
    (``study.dependencies``); run again only with ``rerun_changed``."""
    unchecked: int = 0
    """Records kept that predate dependency tracking (no map to compare)."""
    deferred: list[str] = field(default_factory=list)
    """Labels of the runs not started because their CPU budget would not have ended before
    the sweep's ``stop_by`` (not claimed; the same command later starts them)."""


def _run_one(job: Job) -> dict[str, Any]:
    """Run one job where the executor put it and return the record (the caller writes it)."""
    registry.load_builtin()
    if job.spec.agent not in registry.AGENTS and job.agent_module != "__main__":
        registry.load_plugins([job.agent_module])
    dependencies.for_module(job.agent_module)  # a spawned worker's own map, before it runs
    return run(job.spec)


def _job(spec: RunSpec) -> Job:
    return Job(spec, registry.get(spec.agent).factory.__module__)


def changed_modules(
    spec: RunSpec, record: dict[str, Any], memo: dict[tuple[str, str], dict[str, str]] | None = None
) -> list[str] | None:
    """The project modules changed since ``record`` of ``spec`` was made ([] if none; None if the
    record predates dependency tracking). ``memo``: current maps, filled here."""
    deps = dependencies.recorded_map(record)
    if deps is None:
        return None
    return dependencies.changed_since(deps, registry.get(spec.agent).factory.__module__, memo)


@dataclass
class Pending:
    """What :func:`execute` will do with a plan: the specs to run and the report so far."""

    todo: list[RunSpec]
    rerun: set[str]
    """Keys among ``todo`` of stale records that will be replaced."""
    report: SweepReport


def pending(
    specs: Sequence[RunSpec],
    results: ResultsDir,
    rerun_changed: bool = False,
    read_only: bool = False,
) -> Pending:
    """Sort a plan into the runs to make and the records to keep (each record read once).

    A record made with project code that has changed since (``study.dependencies``) is kept and
    listed in ``report.stale``, or, with ``rerun_changed``, run again and replaced.
    ``read_only``: a damaged record is reported, not moved aside (a dry run)."""
    report = SweepReport(planned=len(specs))
    todo: list[RunSpec] = []
    rerun: set[str] = set()
    memo: dict[tuple[str, str], dict[str, str]] = {}
    for module in {registry.get(s.agent).factory.__module__ for s in specs}:
        dependencies.for_module(module)  # the map of the code this sweep (and its forks) runs
    for spec in specs:
        record, problem = results.load(spec, move_damaged=not read_only)
        if problem:
            report.problems.append(problem)
        if record is None:
            todo.append(spec)
            continue
        diff = changed_modules(spec, record, memo)
        if diff:
            report.stale[spec.label] = diff
            if rerun_changed:
                todo.append(spec)
                rerun.add(spec.key)
                continue
        elif diff is None:
            report.unchecked += 1
        report.skipped += 1
        report.solved += bool(record["solved"])
    return Pending(todo, rerun, report)


def execute(
    specs: Sequence[RunSpec],
    results: ResultsDir,
    executor: Executor | None = None,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    rerun_changed: bool = False,
    prepared: Pending | None = None,
    stop_by: float | None = None,
) -> SweepReport:
    """Run every spec without a complete (and, with ``rerun_changed``, current) record in
    ``results``; return what happened. ``prepared``: :func:`pending`'s answer, if already made
    (it was made with its own ``rerun_changed``, which then decides).

    ``stop_by`` (seconds since the epoch): a run is started only if its CPU budget would end
    before then, counted from the moment a worker is free for it (``SweepReport.deferred``
    lists the others). Every run must then have a CPU budget, and the executor must be a local
    one, which starts runs one at a time. A run's wall time can exceed its CPU time on a loaded
    machine: leave a margin."""
    prepared = prepared or pending(specs, results, rerun_changed)
    todo, rerun, report = prepared.todo, prepared.rerun, prepared.report
    executor = executor or SerialExecutor()
    if stop_by is not None:  # before any run, not when the first run without one is reached
        unbounded = [s.label for s in todo if s.budgets.max_cpu_s is None]
        if unbounded:
            raise ValueError(f"stop_by: {unbounded[0]} has no CPU budget")
    claims = Claims(results)
    try:
        if isinstance(executor, (SerialExecutor, ProcessExecutor)):
            # local executors pull runs one at a time: claim each as it is dispatched, so a
            # second sweep into this folder shares the remaining runs instead of finding every
            # one of them claimed by the first
            jobs = _claim_as_dispatched(todo, results, claims, report, rerun, stop_by)
        elif stop_by is not None:
            raise ValueError("stop_by needs a local executor, which starts runs one at a time")
        else:  # a cluster is handed every run at once: claim them all now
            jobs, report.claimed = claims.take(todo)
        _execute_claimed(todo, jobs, results, executor, progress, on_result, report)
    finally:
        claims.release()
    return report


def _claim_as_dispatched(
    todo: list[RunSpec],
    results: ResultsDir,
    claims: Claims,
    report: SweepReport,
    rerun: set[str] | frozenset[str] = frozenset(),
    stop_by: float | None = None,
) -> Iterator[RunSpec]:
    def recorded(spec: RunSpec) -> bool:  # by another sweep, since this one started
        if not results.record_path(spec).exists():
            return False
        if spec.key not in rerun:
            return True
        record, _ = results.load(spec)  # a stale record being replaced: current yet?
        return record is not None and changed_modules(spec, record) == []

    for spec in todo:
        # every run has a CPU budget (checked by execute); asked when a worker is free for it
        if stop_by is not None and _now() + spec.budgets.max_cpu_s > stop_by:
            report.deferred.append(spec.label)
            continue
        taken, others = claims.take([spec], done=recorded)
        report.claimed.update(others)
        if not taken and not others:  # recorded meanwhile: counted as the up-front skip is
            record, _ = results.load(spec)
            report.skipped += 1
            report.solved += bool(record is not None and record["solved"])
        yield from taken


def _execute_claimed(todo, jobs, results, executor, progress, on_result, report) -> None:
    """Run ``jobs`` (the claimed specs of ``todo``, a list or a lazy iterator of them)."""
    if isinstance(executor, ProcessExecutor) and executor.wall_limit is None:
        executor.wall_limit = wall_limit_s
    if isinstance(executor, ProcessExecutor):
        # Compile once here; forked workers inherit the machine code instead of each compiling.
        for spec in {(s.agent, s.task): s for s in todo}.values():
            warm_up(spec)
    bar = None
    if progress and todo:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread in a process that forks

        bar = tqdm(total=len(todo), unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True)
        bar.set_postfix(solved=report.solved, skipped=report.skipped)
    command = provenance.command_line()
    stream = executor.map_unordered(_run_one, (_job(s) for s in jobs))
    try:
        for out in stream:
            if isinstance(out, TaskFailed):
                res = {
                    "label": out.item.label,
                    "outcome": "failed",
                    "solved": False,
                    "message": out.reason,
                }
                report.failed[out.item.label] = out.reason
            else:
                if isinstance(out.get("provenance"), dict):  # a remote worker saw its own argv
                    out["provenance"]["command"] = command
                try:  # here, not on the worker: atomic, once, no shared disk needed
                    results.write(out)
                except (OSError, ValueError) as err:  # a full disk, a record that breaks schema
                    reason = f"its record could not be written: {err}"
                    report.failed[out.get("label", "?")] = reason
                    if on_result:
                        on_result(
                            {
                                "label": out.get("label"),
                                "outcome": "failed",
                                "solved": False,
                                "message": reason,
                            }
                        )
                    if bar:
                        bar.update(1)
                    continue
                res = {
                    "label": out["label"],
                    "outcome": out["outcome"],
                    "solved": out["solved"],
                    "message": out.get("message"),
                }
                report.ran += 1
                report.solved += bool(res["solved"])
                report.outcomes[res["outcome"]] = report.outcomes.get(res["outcome"], 0) + 1
            if on_result:
                on_result(res)
            if bar:
                bar.update(1)
                failed = {"failed": len(report.failed)} if report.failed else {}
                bar.set_postfix(solved=report.solved, skipped=report.skipped, **failed)
    finally:
        # Close the stream now (not at garbage collection): an executor cancels what is still
        # outstanding when its stream is closed early (Ctrl-C, an on_result that raises).
        close = getattr(stream, "close", None)
        if close:
            close()
        if bar:
            bar.close()
