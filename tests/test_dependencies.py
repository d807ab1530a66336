"""Records that hold across changes to shared code (``study.dependencies``).

The planted fault: a method's helper module (not the module that registers the method, so not
part of any record's key) is edited to change what the method does. Before dependency maps,
the old record resumed as if current; now ``study run`` and ``study report`` name the changed
module, and ``--rerun-changed`` replaces the record with one made by the new code.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from study import dependencies, registry
from study.store import ResultsDir

ROOT = Path(__file__).resolve().parents[1]


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))


def test_closure_follows_imports_not_package_inits_nor_bookkeeping(tmp_path, monkeypatch):
    _write(tmp_path / "pkg/__init__.py", "from pkg import heavy\nVALUE = 1\n")
    _write(tmp_path / "pkg/heavy.py", "X = 1\n")
    _write(
        tmp_path / "pkg/method.py",
        """\
        from pkg import helper
        from . import rel
        from .sub import deep
        import study.registry

        def make():
            from pkg import lazy  # a lazy import is a dependency too
            return lazy
        """,
    )
    _write(tmp_path / "pkg/helper.py", "from pkg import VALUE\n")  # a name from __init__
    _write(tmp_path / "pkg/rel.py", "")
    _write(tmp_path / "pkg/lazy.py", "")
    _write(tmp_path / "pkg/sub/__init__.py", "")
    _write(tmp_path / "pkg/sub/deep.py", "from ..rel import *\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    found = dependencies.closure(["pkg.method"], {"pkg", "study"})
    assert set(found) == {
        "pkg.method",
        "pkg.helper",
        "pkg.rel",
        "pkg.lazy",
        "pkg.sub.deep",
        "pkg",  # helper takes VALUE from pkg/__init__.py, so it counts, and so does heavy
        "pkg.heavy",
    }, sorted(found)
    assert "study.registry" not in found  # bookkeeping: its effect is in the spec


def test_a_builtin_method_depends_on_its_shared_code_and_nothing_else():
    registry.load_builtin()
    deps = dependencies.current(registry.get("q-mlp").factory.__module__)
    assert {"agents.q_mlp", "agents.kernel_tools", "agents.representation"} <= set(deps)
    assert {"study.runner", "study.fastloop", "envs._kernels", "envs.cartpole"} <= set(deps)
    # not the package __init__ (which imports every method), not another method
    assert "agents" not in deps and "agents.memory_controller" not in deps
    assert all(h.startswith("ast:") and len(h) == 16 for h in deps.values())


def test_changed_names_edited_added_and_removed_modules():
    assert dependencies.changed({"a": "1", "b": "2"}, {"a": "1", "b": "2"}) == []
    assert dependencies.changed({"a": "1", "b": "2"}, {"a": "1", "b": "3", "c": "4"}) == ["b", "c"]
    assert dependencies.changed({"a": "1", "gone": "2"}, {"a": "1"}) == ["gone"]


PLUGIN = """\
    from agents.random_agent import RandomConfig
    from driftplug import helper
    from study.registry import register

    class Push:
        def __init__(self, task, config, rng):
            pass

        def begin_episode(self, obs, learn):
            return helper.force()

        def step(self, reward, obs):
            return helper.force()

        def end_episode(self, reward, obs, terminated):
            pass

    @register("drift", config=RandomConfig, summary="a constant push from its helper (test)")
    def make(task, config, rng):
        return Push(task, config, rng)
    """


def _study(args: list[str], plugins: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugins), str(ROOT)])}
    return subprocess.run(
        [sys.executable, "-m", "study", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_a_record_made_before_a_change_to_a_helper_is_named_and_rerun_on_request(tmp_path):
    plugins = tmp_path / "plugins"
    _write(plugins / "driftplug/__init__.py", "")
    _write(plugins / "driftplug/method.py", PLUGIN)
    helper = plugins / "driftplug/helper.py"
    _write(helper, "import numpy as np\n\ndef force():\n    return np.array([10.0])\n")
    res = tmp_path / "res"
    run = ["run", "--plugin", "driftplug.method", "--tasks", "1a", "--agents", "drift",
           "--seeds", "0", "--max-episodes", "3", "--workers", "1", "--no-progress",
           "--results", str(res)]  # fmt: skip

    def record() -> dict:
        (path,) = (res / "records").glob("1a__drift__seed0__*.json")
        return json.loads(path.read_text())

    first = _study(run, plugins)
    assert first.returncode == 0, first.stderr
    before = record()
    deps = before["provenance"]["agent"]["dependencies"]
    assert "driftplug.helper" in deps and "driftplug.method" in deps

    # the planted fault: the helper now pushes ten times softer (the key does not change)
    _write(helper, "import numpy as np\n\ndef force():\n    return np.array([1.0])\n")
    kept = _study(run, plugins)
    assert kept.returncode == 0, kept.stderr
    assert "1 record(s) were made with code that has changed since" in kept.stderr
    assert "driftplug.helper (1)" in kept.stderr
    assert "--rerun-changed runs them again" in kept.stderr
    assert "1 already recorded" in kept.stderr
    assert record() == before  # kept, not silently replaced

    reported = _study(["report", "--results", str(res), "--plugin", "driftplug.method"], plugins)
    assert reported.returncode == 0, reported.stderr
    assert "driftplug.helper (1)" in reported.stderr
    assert (
        "differs from the reports' commit (`study.dependencies`): 1"
        in (res / "PROVENANCE.md").read_text()
    )

    rerun = _study([*run, "--rerun-changed"], plugins)
    assert rerun.returncode == 0, rerun.stderr
    assert "running 1 on" in rerun.stderr and "ran 1 runs" in rerun.stderr
    after = record()
    assert after["key"] == before["key"]
    assert after["env_steps"] != before["env_steps"]  # the new code's behaviour
    assert (
        after["provenance"]["agent"]["dependencies"]["driftplug.helper"] != deps["driftplug.helper"]
    )

    quiet = _study(run, plugins)
    assert quiet.returncode == 0, quiet.stderr
    assert "changed since" not in quiet.stderr and "1 already recorded" in quiet.stderr


def test_a_docstring_or_comment_edit_is_not_a_change_but_code_is(tmp_path, monkeypatch):
    _write(tmp_path / "docpkg/__init__.py", "")
    method = tmp_path / "docpkg/method.py"
    _write(method, '"""Doc."""\nfrom docpkg import helper\n')
    helper = tmp_path / "docpkg/helper.py"
    _write(helper, '"""Helper."""\n\ndef f():\n    """Say 1."""\n    return 1  # one\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    before = dependencies.current("docpkg.method")
    old_bytes = dependencies.current("docpkg.method", "bytes")
    assert before["docpkg.helper"].startswith("ast:")

    def edit(text: str) -> None:
        _write(helper, text)  # at once: hashes are cached on the content, not a time stamp

    edit('"""Helper, reworded."""\n\n\ndef f():\n    """Say one."""\n    return 1  # uno\n')
    assert dependencies.current("docpkg.method") == before
    assert dependencies.changed_since(old_bytes, "docpkg.method") == ["docpkg.helper"]  # bytes
    edit('"""Helper."""\n\ndef f():\n    return 2\n')
    assert dependencies.changed_since(before, "docpkg.method") == ["docpkg.helper"]


def test_bookkeeping_modules_in_an_older_map_are_ignored():
    assert dependencies.changed({"a": "1", "study.dependencies": "x"}, {"a": "1"}) == []
    assert "study.dependencies" not in dependencies.current("agents.q_mlp")
    # where numba keeps compiled code (and its pruning) cannot change a run: an edit of it must
    # not report every committed record as made with changed code
    assert "envs._numba_cache" not in dependencies.current("agents.q_mlp")
    old = {"a": "1", "envs._numba_cache": "ast:000000000000"}
    assert dependencies.changed(old, {"a": "1", "envs._numba_cache": "ast:111111111111"}) == []


def test_a_records_map_is_the_code_the_sweep_started_with(tmp_path, monkeypatch):
    """A file edited during a long sweep: runs still execute the code imported at its start, so
    their records must carry that code's map (and so be judged changed afterwards)."""
    _write(tmp_path / "midpkg/__init__.py", "")
    _write(tmp_path / "midpkg/method.py", "from midpkg import helper\n")
    helper = tmp_path / "midpkg/helper.py"
    _write(helper, "K = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    taken = dependencies.for_module("midpkg.method")  # the sweep starts
    _write(helper, "K = 2\n")  # edited while it runs
    assert dependencies.for_module("midpkg.method") == taken  # what its records carry
    assert dependencies.changed_since(taken, "midpkg.method") == ["midpkg.helper"]


def test_looking_for_imports_never_imports_a_package(tmp_path, monkeypatch):
    _write(tmp_path / "bomb/__init__.py", "raise RuntimeError('imported!')\n")
    _write(tmp_path / "bomb/sub.py", "")
    _write(tmp_path / "safe/__init__.py", "")
    _write(
        tmp_path / "safe/method.py",
        "def f():\n    from bomb.sub import x\n    from bomb import y\n",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert set(dependencies.closure(["safe.method"], {"safe"})) == {"safe.method"}
    assert set(dependencies.closure(["safe.method"], {"safe", "bomb"})) == {
        "safe.method",
        "bomb.sub",
        "bomb",
    }
    assert "bomb" not in sys.modules


def test_records_of_methods_not_registered_here_count_as_unchecked():
    rec = {
        "label": "1a/x/seed0",
        "provenance": {"agent": {"module": "not.loaded", "dependencies": {"a": "ast:1"}}},
    }
    assert dependencies.stale([rec], {"agents.q_mlp"}) == ({}, 1)


def test_a_record_without_a_map_is_judged_on_its_own_module_by_its_key():
    """Records made before maps existed still carry their method's code_version in the key."""

    def rec(label, version):
        return {
            "label": label,
            "spec": {"agent": "q-mlp", "code_version": version},
            "provenance": {"agent": {"module": "agents.q_mlp"}},
        }

    records = [rec("1a/q-mlp/seed0", "old"), rec("1a/q-mlp/seed1", "now")]
    assert dependencies.stale(records, {"agents.q_mlp"}, {"q-mlp": "now"}) == (
        {"1a/q-mlp/seed0": ["agents.q_mlp (source)"]},
        1,
    )
    # without the current versions nothing can be said of either
    assert dependencies.stale(records, {"agents.q_mlp"}) == ({}, 2)
    line = dependencies.summary(*dependencies.stale(records, {"agents.q_mlp"}, {"q-mlp": "now"}))
    assert "agents.q_mlp (source) (1)" in line and "1 record(s) predate" in line


SOURCE_PLUGIN = """\
    from dataclasses import dataclass

    import numpy as np

    from study.registry import register

    @dataclass(frozen=True)
    class PushConfig:
        force: float = 10.0
    {extra}

    class Push:
        def __init__(self, task, config, rng):
            self.f = np.array([config.force * {gain}])

        def begin_episode(self, obs, learn):
            return self.f

        def step(self, reward, obs):
            return self.f

        def end_episode(self, reward, obs, terminated):
            pass

    @register("srcdrift", config=PushConfig, summary="a constant push (test)")
    def make(task, config, rng):
        return Push(task, config, rng)
    """


def test_rerun_brings_records_of_a_changed_method_up_to_date_and_keeps_the_old(tmp_path):
    """The planted fault: the method's own module changes (its key's code_version with it);
    `study rerun` runs the record's spec again at the new code, refuses while the method has a
    parameter the record lacks, and keeps the old record in superseded.jsonl.gz."""
    plugins = tmp_path / "plugins"
    module = plugins / "srcplug/method.py"
    _write(plugins / "srcplug/__init__.py", "")
    _write(module, SOURCE_PLUGIN.format(extra="", gain="1.0"))
    res = tmp_path / "res"
    run = ["run", "--plugin", "srcplug.method", "--tasks", "1a", "--agents", "srcdrift",
           "--seeds", "0,1", "--max-episodes", "3", "--set", "force=8", "--workers", "1",
           "--no-progress", "--results", str(res)]  # fmt: skip
    rerun = ["rerun", "--plugin", "srcplug.method", "--results", str(res), "--workers", "1",
             "--no-progress"]  # fmt: skip
    made = _study(run, plugins)
    assert made.returncode == 0, made.stderr
    before = {r["spec"]["seed"]: r for r in ResultsDir(res).scan()[0]}
    quiet = _study(rerun, plugins)
    assert quiet.returncode == 0 and "current source" in quiet.stderr, quiet.stderr

    # the method's own module changes: pushes a tenth as hard, and gains a parameter
    _write(module, SOURCE_PLUGIN.format(extra="    gain: float = 0.1", gain="config.gain"))
    reported = _study(["report", "--plugin", "srcplug.method", "--results", str(res)], plugins)
    assert "srcplug.method (source) (2)" in reported.stderr, reported.stderr
    refused = _study(rerun, plugins)
    assert refused.returncode == 2, refused.stderr
    assert "gain=0.1" in refused.stderr and "--set gain=VALUE" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert {r["key"] for r in ResultsDir(res).scan()[0]} == {r["key"] for r in before.values()}

    done = _study([*rerun, "--set", "gain=0.1"], plugins)
    assert done.returncode == 0, done.stderr
    assert "2 record(s) replaced" in done.stderr
    folder = ResultsDir(res)
    after = {r["spec"]["seed"]: r for r in folder.scan()[0]}
    assert set(after) == {0, 1}
    for seed, new in after.items():
        old = before[seed]
        assert new["spec"]["config"] == {**old["spec"]["config"], "gain": 0.1}
        assert new["spec"]["budgets"] == old["spec"]["budgets"]
        assert new["spec"]["code_version"] != old["spec"]["code_version"]
        assert new["env_steps"] != old["env_steps"]  # the new code's behaviour: 0.8 N, not 8 N
    assert {r["key"] for r in folder.superseded()} == {r["key"] for r in before.values()}
    assert not any((res / "records").glob(f"*{before[0]['key']}*"))
    assert "`study.dependencies`): 0" in (res / "PROVENANCE.md").read_text()
    again = _study([*rerun, "--set", "gain=0.1"], plugins)
    assert again.returncode == 0 and "current source" in again.stderr, again.stderr
