"""What a run's record depends on beyond its method's own module: a hash of every project module
the run executes, so a record made before a change to shared code is *seen* to be stale.

A record's key (``RunSpec.key``) hashes the spec, and the spec's ``code_version`` hashes only the
module that registered the method. That keeps keys stable (editing one method does not orphan
every other method's records), but it is blind to shared code: an edit to
``agents/kernel_tools.egreedy`` changes what Q-MLP, SARSA and the controller do, and their old
records would still resume as if current. So every record also carries, in
``provenance.agent.dependencies``, ``{module: sha256[:12] of its source}`` for:

* the method's module and every project module it imports, transitively (read from the source
  with :mod:`ast`, so lazy imports inside functions count too, and nothing depends on what
  happened to be imported first), and
* the harness that runs it and counts its episodes (``study.runner`` and its imports:
  ``study.protocol``, ``study.fastloop``, ``envs``, ...).

A module's hash is that of its syntax tree without docstrings (:data:`SCHEME`), so editing a
comment or a docstring is not a change; the first records with a map hashed the file's bytes,
and are compared the same way. (The tree's printed form can change with the Python version: a
record judged under another Python may be reported as changed, never as current when it is
not.) A record's map is taken when the sweep starts, not when the run ends (:func:`for_module`);
records are judged against the files as they are now (:func:`current`).
Not tracked: modules outside the project packages and the method's own top-level package (a
single-file plugin's sibling helpers, for one).

"Project modules" are those of the packages ``agents``, ``envs``, ``study`` and the method's own
top-level package (a plugin's). Two rules keep the map to what can change a run's course:

* importing ``agents.kernel_tools`` does not make a method depend on ``agents/__init__.py`` (which
  imports every built-in method): a package's ``__init__`` counts only when it is imported itself
  (``import envs``, or ``from envs import NPoleCartEnv``);
* ``study.registry``, ``study.provenance``, this module and ``envs._numba_cache`` are
  bookkeeping: what the registry resolves (the config) is in the spec and hence the key; the
  next two only describe the run, and the last only says where numba keeps compiled code. A
  bookkeeping module in an older record's map is ignored.

The hashes are *not* part of the key, on purpose: adding this map did not make any committed
record stale, and a change in shared code is reported (``study run`` and ``study report`` name
the changed modules and how many records they touch) rather than silently discarding weeks of
runs. ``study run --rerun-changed`` runs those records again. Records made before the map was
recorded have none and are reported as unchecked, never as current.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.machinery
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "HARNESS",
    "BOOKKEEPING",
    "SCHEME",
    "closure",
    "current",
    "for_module",
    "changed",
    "changed_since",
    "stale",
]

#: The modules that run every method and count its episodes.
HARNESS = ("study.runner",)
#: Modules whose changes cannot change a run's course (see the module docstring).
BOOKKEEPING = frozenset(
    {"study.registry", "study.provenance", "study.dependencies", "envs._numba_cache"}
)
PROJECT = frozenset({"agents", "envs", "study"})


def _origin(name: str) -> Path | None:
    """The source file of module ``name``, found without importing anything (None if it has no
    ``.py`` source): a loaded module's ``__file__``, else a search of the path, package by
    package (``importlib.util.find_spec`` would import every parent of a dotted name)."""
    mod = sys.modules.get(name)
    file = getattr(mod, "__file__", None) if mod is not None else None
    if file is None:
        parts = name.split(".")
        try:
            spec = importlib.machinery.PathFinder.find_spec(parts[0])
            for i, part in enumerate(parts[1:], 1):
                if spec is None:
                    break
                parent = sys.modules.get(".".join(parts[:i]))
                where = getattr(parent, "__path__", None) or spec.submodule_search_locations
                if not where:
                    return None
                spec = importlib.machinery.PathFinder.find_spec(part, list(where))
        except (ImportError, ValueError, AttributeError):
            return None
        file = spec.origin if spec is not None else None
    if not file or not str(file).endswith(".py"):
        return None
    path = Path(file)
    return path if path.is_file() else None


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _read(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except OSError:
        return None


def _imports(name: str, path: Path, tops: frozenset[str]) -> set[str]:
    """Every project module ``name`` imports (absolute, resolved; relative imports too)."""
    data = _read(path)
    return set() if data is None else set(_imports_cached(name, _is_package(path), data, tops))


@functools.lru_cache(maxsize=4096)
def _imports_cached(
    name: str, is_package: bool, data: bytes, tops: frozenset[str]
) -> frozenset[str]:
    """Cached on the source itself (not on a time stamp, which a quick same-size edit can keep)."""
    try:
        tree = ast.parse(data)
    except (SyntaxError, ValueError):
        return frozenset()
    package = name if is_package else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base_parts = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
                base = ".".join(p for p in [*base_parts, node.module or ""] if p)
            else:
                base = node.module or ""
            if not base:
                continue
            if base.partition(".")[0] not in tops:
                out.add(base)  # not ours: dropped by the closure, never looked up
                continue
            for alias in node.names:
                # ``from pkg import sub`` imports the submodule if there is one, else a name
                # defined in pkg/__init__.py (which then counts)
                sub = f"{base}.{alias.name}"
                out.add(sub if alias.name != "*" and _origin(sub) is not None else base)
    return frozenset(out)


def closure(roots: Iterable[str], packages: Iterable[str] = PROJECT) -> dict[str, Path]:
    """{module: source file} for ``roots`` and every project module they import, transitively."""
    tops = frozenset(packages)
    found: dict[str, Path] = {}
    stack = [r for r in roots]
    while stack:
        name = stack.pop()
        if name in found or name in BOOKKEEPING:
            continue
        if name != "__main__" and name.partition(".")[0] not in tops:
            continue
        path = _origin(name)
        if path is None:
            continue
        found[name] = path
        stack.extend(_imports(name, path, tops) - found.keys())
    return found


#: How a module's source is hashed. "ast" (every record since it existed): the module's syntax
#: tree without docstrings, so an edit to a comment, a docstring or the layout is not a change;
#: its hashes are written "ast:<hex>". "bytes" (the first records with a map): the file's bytes.
SCHEMES = ("ast", "bytes")
SCHEME = "ast"


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _digest(path: Path, scheme: str = SCHEME) -> str:
    data = _read(path)
    return "missing" if data is None else _digest_cached(data, scheme)


@functools.lru_cache(maxsize=4096)
def _digest_cached(data: bytes, scheme: str) -> str:
    if scheme == "bytes":
        return hashlib.sha256(data).hexdigest()[:12]
    try:
        tree = _strip_docstrings(ast.parse(data))
        text = ast.dump(tree, annotate_fields=False, include_attributes=False)
    except (SyntaxError, ValueError):  # not Python we can parse: its bytes, then
        text = data.decode("utf-8", "replace")
    return "ast:" + hashlib.sha256(text.encode()).hexdigest()[:12]


def current(module: str, scheme: str = SCHEME) -> dict[str, str]:
    """{module: source hash} of everything a method registered in ``module`` runs on, read from
    the files as they are now (to judge an old record against the code of today)."""
    if scheme not in SCHEMES:
        raise ValueError(f"unknown hash scheme {scheme!r} (known: {', '.join(SCHEMES)})")
    top = module.partition(".")[0]
    files = closure([module, *HARNESS], PROJECT | {top})
    return {name: _digest(path, scheme) for name, path in sorted(files.items())}


_SNAPSHOTS: dict[str, dict[str, str]] = {}


def for_module(module: str) -> dict[str, str]:
    """The map of the code *this process runs* for a method registered in ``module``: taken once
    per process, when a sweep starts (``study.sweep.pending``, before its workers fork, so they
    inherit it; a spawned worker, or one of a local dask cluster forked from a forkserver that
    imported the code when the command started, takes its own before its first run), so a
    file edited during a long sweep does not make the records of runs that still execute the
    code imported before the edit look current. What goes into a record's
    ``provenance.agent.dependencies``."""
    if module not in _SNAPSHOTS:
        _SNAPSHOTS[module] = current(module)
    return dict(_SNAPSHOTS[module])


def scheme_of(deps: Mapping[str, str]) -> str:
    """The scheme a recorded map was made with."""
    return "ast" if any(str(v).startswith("ast:") for v in deps.values()) else "bytes"


def changed_since(
    deps: Mapping[str, str], module: str, memo: dict[tuple[str, str], dict[str, str]] | None = None
) -> list[str]:
    """The modules changed since a record's map ``deps`` of a method registered in ``module``
    was made, compared in the map's own scheme. ``memo``: current maps, filled here."""
    key = (module, scheme_of(deps))
    memo = {} if memo is None else memo
    if key not in memo:
        memo[key] = current(*key)
    return changed(deps, memo[key])


def changed(recorded: Mapping[str, str], current: Mapping[str, str]) -> list[str]:
    """The modules whose source differs between a record's map and the current code (added and
    removed modules included), sorted."""
    names = (set(recorded) | set(current)) - BOOKKEEPING
    return sorted(n for n in names if recorded.get(n) != current.get(n))


def recorded_map(record: Mapping[str, Any]) -> dict[str, str] | None:
    """A record's dependency map, or None if it was made before maps were recorded."""
    agent = (record.get("provenance") or {}).get("agent") or {}
    deps = agent.get("dependencies")
    return dict(deps) if isinstance(deps, dict) else None


def stale(
    records: Iterable[Mapping[str, Any]],
    modules: Iterable[str],
    versions: Mapping[str, str] | None = None,
) -> tuple[dict[str, list[str]], int]:
    """({label: changed modules} of the records made with other code, number unchecked).

    Only records of methods registered in one of ``modules`` (those known here) can be judged;
    the others (a plugin not loaded, a method since moved) count as unchecked. A record without
    a map can still be judged on its own module through its key: ``versions`` maps a method's
    name to its current ``code_version`` (the hash of its module's source that every key
    carries), and a record whose ``spec.code_version`` differs was made with another source of
    its own module (listed as ``"<module> (source)"``: the key hashes the whole text, docstrings
    included); such a record is no longer matched by its spec's key, so only ``study rerun``
    brings it up to date. A record without a map whose own module matches counts as unchecked
    (its shared code cannot be compared)."""
    known = set(modules)
    versions = versions or {}
    memo: dict[tuple[str, str], dict[str, str]] = {}
    out: dict[str, list[str]] = {}
    unchecked = 0
    for r in records:
        module = ((r.get("provenance") or {}).get("agent") or {}).get("module")
        if module not in known:
            unchecked += 1
            continue
        spec = r.get("spec") or {}
        now = versions.get(str(spec.get("agent")))
        own = [f"{module} (source)"] if now is not None and spec.get("code_version") != now else []
        deps = recorded_map(r)
        if deps is None:
            if own:
                out[str(r.get("label"))] = own
            else:
                unchecked += 1
            continue
        diff = own + [m for m in changed_since(deps, module, memo) if not (own and m == module)]
        if diff:
            out[str(r.get("label"))] = diff
    return out, unchecked


def summary(changed_by_label: Mapping[str, list[str]], unchecked: int = 0) -> str | None:
    """One line for a user: how many records are stale and in which modules (None if none)."""
    if not changed_by_label and not unchecked:
        return None
    parts = []
    if changed_by_label:
        counts: dict[str, int] = {}
        for mods in changed_by_label.values():
            for m in mods:
                counts[m] = counts.get(m, 0) + 1
        named = ", ".join(f"{m} ({n})" for m, n in sorted(counts.items(), key=lambda kv: -kv[1]))
        parts.append(
            f"{len(changed_by_label)} record(s) were made with code that has changed since "
            f"(module (records): {named})"
        )
    if unchecked:
        parts.append(f"{unchecked} record(s) predate dependency tracking and cannot be checked")
    return "; ".join(parts)
