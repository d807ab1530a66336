"""Where numba caches the project's compiled code: a folder named by a hash of the source.

Every compiled function is declared ``cache=True`` so that a fresh process (a CLI command, a
sweep worker) loads machine code from disk instead of compiling for tens of seconds. Numba keys a
cached function on its own file only: a change to a function it calls in another module would
not be seen, and stale code would run. So the cache folder is named by a hash of every file that
holds compiled code — ``envs/``, ``agents/`` and ``study/fastloop.py`` (:data:`SOURCES`; a test
checks that no other module of ``study`` compiles anything) — and of numba's and Python's
versions: any change to any of them starts a fresh folder, while an edit of the harness's plain
Python (reports, CLI) keeps the cache. ``NUMBA_CACHE_DIR`` set by the user is left alone.

Every source change leaves the previous folder behind (tens to hundreds of MB each: 25 folders,
1.4 GB, on this project's machine after a few weeks of commits). So each process marks its
folder as used (its modification time; a worker that inherits the folder through
``NUMBA_CACHE_DIR`` marks it too) and removes the sibling folders unused for :data:`KEEP_DAYS`
days, judged by the newest modification time of the folder and of its subfolders (numba
rewrites an index there whenever it saves code). Only a tree that no process has started from
for that long loses its cache, and would only compile again; a single process running longer
than that without starting a worker could see its folder go and would then compile in memory.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

__all__ = ["KEEP_DAYS", "SOURCES", "configure", "prune", "source_digest"]

_ROOT = Path(__file__).resolve().parent.parent
#: Folders and files whose compiled code the cache holds (relative to the project root).
SOURCES = ("envs", "agents", "study/fastloop.py")
#: Sibling cache folders unused for this many days are removed (module docstring).
KEEP_DAYS = 30


def source_digest() -> str:
    """A hash of the project's Python sources and the compiler's versions (12 hex digits)."""
    import numba

    h = hashlib.sha256(f"{numba.__version__} {sys.version}".encode())
    for src in SOURCES:
        top = _ROOT / src
        for path in sorted(top.rglob("*.py")) if top.is_dir() else [top]:
            h.update(str(path.relative_to(_ROOT)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def configure() -> None:
    """Point numba's cache at the folder of this source tree (unless the user chose one)."""
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "polestudy"
    inherited = os.environ.get("NUMBA_CACHE_DIR")
    if inherited:
        here = Path(inherited)
        if here.parent == base and here.name.startswith("numba-"):
            # a worker of a sweep (or a process started from one): mark the folder used
            with contextlib.suppress(OSError):
                os.utime(here)
        return
    folder = base / f"numba-{source_digest()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)  # in use: keeps it from being pruned by other trees' processes
    except OSError:
        return  # not writable: numba compiles in memory as before
    prune(base, keep=folder)
    import numba

    os.environ["NUMBA_CACHE_DIR"] = str(folder)  # inherited by worker processes
    numba.config.CACHE_DIR = str(folder)


def prune(base: Path, keep: Path, days: float = KEEP_DAYS) -> list[Path]:
    """Remove the ``numba-*`` folders in ``base`` other than ``keep`` that no process has used
    for ``days`` days; returns those removed. Errors (a folder removed meanwhile, no permission)
    are ignored: pruning is housekeeping, never a reason to fail a command."""
    cutoff = time.time() - days * 86400.0
    removed = []
    try:
        folders = [p for p in base.glob("numba-*") if p.is_dir() and p != keep]
    except OSError:
        return removed
    for p in folders:
        try:
            used = max([p.stat().st_mtime] + [q.stat().st_mtime for q in p.iterdir() if q.is_dir()])
            if used < cutoff:
                shutil.rmtree(p, ignore_errors=True)
                if not p.exists():
                    removed.append(p)
        except OSError:
            continue
    return removed


configure()  # on import: before any compiled function of the project is defined
