"""A results folder: one JSON record per run, keyed by the spec's hash, written atomically.

Layout::

    DIR/records/<task>__<agent>__seed<seed>__<key>.json   one per run (not committed)
    DIR/records.jsonl.gz                                   every complete record (committed)
    DIR/superseded.jsonl.gz                                records a rerun replaced (committed)
    DIR/runs.csv, DIR/curves.csv                           the tidy tables (study.report)
    DIR/summary.csv, DIR/table.{md,csv,tex}, DIR/plots/    derived reports
    DIR/PROVENANCE.md                                       the command and commit that made them

A record is *complete* when it parses, passes the strict schema of :mod:`study.schema` (types,
ranges, outcomes, consistent counts, and the digest of its body), and its spec hashes to the key
in its name. Anything else in ``records/`` is reported by name; a damaged record of a planned run
is moved aside (``*.corrupt``, never deleted) and the run is done again.

The packed archive ``records.jsonl.gz`` (one record per line, sorted, byte-reproducible) is what a
results folder commits: a fresh clone rebuilds every table and plot from it, and a sweep into the
folder skips the runs it holds. Its records are checked exactly as loose ones; a loose record of
the same name takes precedence. :meth:`ResultsDir.pack` writes it (``study report`` does).
"""

from __future__ import annotations

import gzip
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from study import schema as record_schema
from study.spec import RECORD_SCHEMA as SCHEMA
from study.spec import RunSpec

__all__ = ["ResultsDir", "Problem", "TMP_PREFIX"]

#: Prefix of a record's temporary file while it is written (renamed to its record name after).
TMP_PREFIX = ".tmp-"

#: Records replaced by a rerun at newer code (``study rerun``), kept beside the folder's own.
SUPERSEDED = "superseded.jsonl.gz"

#: The packed archive of a folder's complete records (committed; see the module docstring).
ARCHIVE = "records.jsonl.gz"


@dataclass(frozen=True)
class Problem:
    path: Path
    reason: str

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class ResultsDir:
    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.records = self.path / "records"
        self.archive = self.path / ARCHIVE
        self._packed: dict[str, Any] | None = None

    def record_path(self, spec: RunSpec) -> Path:
        return self.records / f"{spec.task}__{spec.agent}__seed{spec.seed}__{spec.key}.json"

    def _name(self, record: dict[str, Any]) -> str:
        """The file name of ``record`` in ``records/`` (and its line's name in an archive)."""
        return self.record_path(RunSpec.from_dict(record["spec"])).name

    def has(self, spec: RunSpec) -> bool:
        """Whether a record of ``spec`` exists (loose or packed; complete or not)."""
        path = self.record_path(spec)
        return path.exists() or path.name in self._archived()

    def _archived(self) -> dict[str, Any]:
        """{record file name: parsed record, or the reason it could not be parsed}."""
        if self._packed is None:
            self._packed = {}
            if self.archive.exists():
                try:
                    with gzip.open(self.archive, "rt", encoding="utf-8") as f:
                        for n, line in enumerate(f, 1):
                            try:
                                data = json.loads(line)
                                spec = RunSpec.from_dict(data["spec"])
                                name = self.record_path(spec).name
                            except (KeyError, TypeError, ValueError) as err:
                                self._packed[f"line {n}"] = f"unreadable ({err})"
                                continue
                            self._packed[name] = data
                except (OSError, EOFError, UnicodeDecodeError) as err:
                    self._packed[ARCHIVE] = f"unreadable archive ({type(err).__name__}: {err})"
        return self._packed

    def pack(self, records: list[dict[str, Any]] | None = None, archive: Path | None = None) -> int:
        """Write every complete record (loose and packed) to the archive, atomically and
        reproducibly (sorted by name, gzip without a time stamp). Returns how many.

        ``records``: the folder's :meth:`scan` if the caller has just made it (a scan parses and
        validates every record, the costly part of a report). ``archive``: another file to
        write them to (:meth:`supersede`'s)."""
        if records is None:
            records, _ = self.scan()
        rows = sorted((self._name(r), r) for r in records)
        target = self.archive if archive is None else archive
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=".part", dir=self.path)
        try:
            with (
                os.fdopen(fd, "wb") as raw,
                gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as g,
            ):
                for _, r in rows:
                    line = json.dumps(r, sort_keys=True, separators=(",", ":"), allow_nan=False)
                    g.write(line.encode() + b"\n")
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        self._packed = None
        return len(rows)

    def superseded(self) -> list[dict[str, Any]]:
        """The records :meth:`supersede` moved out of the folder's tables (by record name)."""
        path = self.path / SUPERSEDED
        if not path.exists():
            return []
        with gzip.open(path, "rt", encoding="utf-8") as f:
            return [json.loads(line) for line in f if line.strip()]

    def supersede(self, old: list[dict[str, Any]]) -> int:
        """Move ``old`` records out of the folder's tables, keeping them: they join
        ``superseded.jsonl.gz`` (never read by a sweep or a report), their loose files are
        removed, and the archive is rewritten without them. Returns how many moved."""
        if not old:
            return 0
        kept = {self._name(r): r for r in [*self.superseded(), *old]}
        self.pack(list(kept.values()), archive=self.path / SUPERSEDED)  # first: nothing is lost
        names = {self._name(r) for r in old}
        records, _ = self.scan()
        self.pack([r for r in records if self._name(r) not in names])
        for name in names:
            loose = self.records / name
            if loose.exists():
                loose.unlink()
        self._packed = None
        return len(names)

    def check_writable(self) -> None:
        """Raise ValueError if records cannot be written here (before any work starts).

        Creates the folder if it does not exist; touches nothing already in it.
        """
        try:
            self.records.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=self.records)
            os.close(fd)
            os.unlink(probe)
        except OSError as err:
            raise ValueError(
                f"results folder {str(self.path)!r} is not writable ({err.strerror or err}); "
                "pass --results with a folder you can write to"
            ) from None

    @staticmethod
    def _validate(
        path: Path, data: Any, schema: int = SCHEMA, check_digest: bool = True
    ) -> str | None:
        try:
            record_schema.validate(data, schema, check_digest=check_digest)
        except record_schema.RecordError as err:
            return str(err)
        try:
            spec = RunSpec.from_dict(data["spec"])
        except (KeyError, TypeError, ValueError) as err:
            return f"record has no valid spec ({err})"
        if spec.key != data.get("key") or not path.name.endswith(f"__{spec.key}.json"):
            return "its spec does not hash to the key in its name (edited or foreign)"
        return None

    def read(self, path: Path) -> tuple[dict[str, Any] | None, str | None]:
        """(record, None) for a complete record, (None, reason) otherwise."""
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            return None, f"unreadable ({type(err).__name__}: {err})"
        reason = self._validate(path, data)
        return (None, reason) if reason else (data, None)

    def load(
        self, spec: RunSpec, move_damaged: bool = True
    ) -> tuple[dict[str, Any] | None, Problem | None]:
        """The complete record of ``spec`` if there is one; a damaged one is moved aside (only
        reported with ``move_damaged=False``: a dry run writes nothing)."""
        path = self.record_path(spec)
        if not path.exists():
            packed = self._archived().get(path.name)
            if packed is None:
                return None, None
            reason = packed if isinstance(packed, str) else self._validate(path, packed)
            if reason is None:
                return packed, None
            return None, Problem(self.archive, f"{path.name}: {reason}; run again")
        record, reason = self.read(path)
        if record is not None:
            return record, None
        if not move_damaged:
            return None, Problem(path, f"{reason}; would be moved aside and run again")
        aside = path.with_name(path.name + ".corrupt")
        n = 1
        while aside.exists():
            aside = path.with_name(f"{path.name}.corrupt{n}")
            n += 1
        os.replace(path, aside)
        return None, Problem(path, f"{reason}; moved to {aside.name} and run again")

    def write(self, record: dict[str, Any]) -> Path:
        """Write a record atomically (temp file in the same folder, then rename), with its digest.

        Raises ValueError (nothing written) for a record that would not read back as complete.
        """
        try:
            record = {**record, "digest": record_schema.digest(record)}
        except ValueError as err:  # json refuses NaN and infinity
            raise ValueError(
                f"refusing to write record {record.get('label')!r}: it holds a non-finite "
                f"number ({err})"
            ) from None
        reason = self._validate(self.record_path(RunSpec.from_dict(record["spec"])), record)
        if reason:
            raise ValueError(f"refusing to write record {record.get('label')!r}: {reason}")
        spec = RunSpec.from_dict(record["spec"])
        path = self.record_path(spec)
        self.records.mkdir(parents=True, exist_ok=True)
        # The in-flight name must not look like a record: a reader counting ``*.json`` while a
        # worker writes would otherwise see it (this made a resume test flaky).
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=".part", dir=self.records)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(record, f, indent=1, sort_keys=True, allow_nan=False)
                f.flush()
                os.fsync(f.fileno())
            # mkstemp makes the file 0600; a record is data for the whole group (a lab's shared
            # results folder): the usual 0666 less the process's umask
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    def scan(self) -> tuple[list[dict[str, Any]], list[Problem]]:
        """Every complete record in the folder, and every other file there, by name."""
        records: list[dict[str, Any]] = []
        problems: list[Problem] = []
        loose = {p.name for p in self._files()}
        for name, packed in self._archived().items():
            if name in loose:
                continue  # the loose record of the same run takes precedence
            reason = (
                packed if isinstance(packed, str) else self._validate(self.records / name, packed)
            )
            if reason is None:
                records.append(packed)
            else:
                problems.append(Problem(self.archive, f"{name}: {reason}"))
        for path in self._files():
            if path.name.startswith(TMP_PREFIX):
                continue  # a record being written right now (or left by a killed writer)
            if path.name.endswith(".json") and not path.name.startswith("."):
                record, reason = self.read(path)
                if record is not None:
                    records.append(record)
                    continue
            else:
                reason = "not a record file (ignored)"
            problems.append(Problem(path, str(reason)))
        return records, problems

    def _files(self) -> Iterator[Path]:
        if self.records.is_dir():
            yield from sorted(p for p in self.records.iterdir() if p.is_file())


def upgrade(folder: str | os.PathLike[str]) -> tuple[int, list[Problem]]:
    """Carry the schema-1 records of a results folder to the current schema, in place.

    Each record is checked strictly under the current schema first (types, ranges, outcomes,
    key); only then does it get its digest and the new schema number. A record that fails is
    left untouched and reported. Returns (records upgraded, problems).
    """
    results = ResultsDir(folder)
    done, problems = 0, []
    for path in results._files():
        if not path.name.endswith(".json") or path.name.startswith("."):
            continue
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            problems.append(Problem(path, f"unreadable ({type(err).__name__}: {err})"))
            continue
        if not isinstance(data, dict) or data.get("schema") != 1:
            continue
        new = {**data, "schema": SCHEMA}
        new.pop("digest", None)
        try:
            new["digest"] = record_schema.digest(new)
        except ValueError as err:
            problems.append(Problem(path, f"holds a non-finite number ({err})"))
            continue
        reason = ResultsDir._validate(path, new)
        if reason:
            problems.append(Problem(path, reason))
            continue
        results.write(new)
        done += 1
    return done, problems


def _main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m study.store", description="maintain results folders"
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("upgrade", help="carry schema-1 records to the current schema")
    sp.add_argument("folders", nargs="+")
    args = ap.parse_args(argv)
    status = 0
    for folder in args.folders:
        done, problems = upgrade(folder)
        print(f"{folder}: {done} records upgraded to schema {SCHEMA}")
        for p in problems:
            print(f"  not upgraded: {p}")
            status = 1
    return status


if __name__ == "__main__":
    raise SystemExit(_main())


# --------------------------------------------------------------------------- claims

CLAIMS = ".claims"  # JSON; no .json suffix, so a glob of records never matches it


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


class Claims:
    """Which specs of a folder a running sweep has taken, so two sweeps into one folder never run
    the same spec twice.

    One small JSON file ``DIR/.claims`` beside ``records/`` ({key: {host, pid, label}}),
    read and written under a ``filelock`` lock. A sweep claims its specs before it runs them
    and releases them when it ends (however it ends, but SIGKILL); a claim of a process that no
    longer exists on this host is stale and taken over. A claim from another host is honoured:
    the message names the host and pid (delete ``DIR/.claims`` if that sweep is known dead).
    """

    def __init__(self, results: ResultsDir) -> None:
        from filelock import FileLock

        self.path = results.path / CLAIMS
        self.lock = FileLock(str(results.path / ".claims.lock"), timeout=60)
        self.me = {"host": os.uname().nodename, "pid": os.getpid()}
        self.mine: set[str] = set()

    def _read(self) -> dict[str, Any]:
        try:
            data = json.loads(self.path.read_text())
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return {}

    def _write(self, data: dict[str, Any]) -> None:
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=".part", dir=self.path.parent)
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, self.path)

    def _live(self, owner: Any) -> bool:
        if not isinstance(owner, dict):
            return False
        if owner.get("host") != self.me["host"]:
            return True
        pid = owner.get("pid")
        return isinstance(pid, int) and pid != self.me["pid"] and _pid_alive(pid)

    def take(
        self, specs: list[RunSpec], done: Callable[[RunSpec], bool] | None = None
    ) -> tuple[list[RunSpec], dict[str, str]]:
        """Claim every spec nobody else holds; return (claimed, {label: who holds it}).

        ``done(spec)``, asked under the lock, leaves out a spec another sweep has finished
        (a sweep writes its records before it releases its claims, under the same lock)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        taken, others = [], {}
        with self.lock:
            # keep live sweeps' claims and this sweep's own (it may claim one spec at a time)
            data = {k: v for k, v in self._read().items() if k in self.mine or self._live(v)}
            for spec in specs:
                if done is not None and done(spec):
                    continue
                owner = data.get(spec.key)
                if owner is not None:
                    others[spec.label] = f"pid {owner.get('pid')} on {owner.get('host')}"
                    continue
                data[spec.key] = {**self.me, "label": spec.label}
                self.mine.add(spec.key)
                taken.append(spec)
            self._write(data)
        return taken, others

    def release(self) -> None:
        """Give back every claim of this sweep."""
        if not self.mine:
            return
        with self.lock:
            data = {k: v for k, v in self._read().items() if k not in self.mine and self._live(v)}
            self._write(data)
        self.mine.clear()
