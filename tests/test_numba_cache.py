"""The compiled-code cache (envs/_numba_cache.py): its folder follows every file with compiled
code, and no module outside those files compiles anything (else its changes would be missed)."""

from __future__ import annotations

from pathlib import Path

from envs import _numba_cache

ROOT = Path(__file__).resolve().parent.parent


def test_every_module_with_compiled_code_is_hashed():
    covered = set()
    for src in _numba_cache.SOURCES:
        top = ROOT / src
        covered |= set(top.rglob("*.py")) if top.is_dir() else {top}
    compiled = {
        p
        for pkg in ("envs", "agents", "study")
        for p in (ROOT / pkg).rglob("*.py")
        if "numba.njit" in p.read_text() or "jitclass" in p.read_text()
    }
    assert compiled, "no compiled module found: the scan is broken"
    assert compiled <= covered, sorted(str(p.relative_to(ROOT)) for p in compiled - covered)


def test_the_folder_name_changes_when_a_hashed_file_changes(tmp_path, monkeypatch):
    (tmp_path / "envs").mkdir()
    (tmp_path / "agents").mkdir()
    (tmp_path / "study").mkdir()
    f = tmp_path / "agents" / "a.py"
    f.write_text("x = 1\n")
    (tmp_path / "study" / "fastloop.py").write_text("y = 1\n")
    (tmp_path / "study" / "report.py").write_text("z = 1\n")
    monkeypatch.setattr(_numba_cache, "_ROOT", tmp_path)
    first = _numba_cache.source_digest()
    (tmp_path / "study" / "report.py").write_text("z = 2\n")  # plain Python: same cache
    assert _numba_cache.source_digest() == first
    f.write_text("x = 2\n")  # compiled code changed: a fresh cache
    assert _numba_cache.source_digest() != first


_CABA_RUN = """
from study import registry, runner
from study.spec import Budgets
registry.load_builtin()
spec = runner.build_spec("1b", "sarsa-caba", 0, budgets=Budgets(max_episodes=3))
for door in ("step", "episode"):
    runner.run(spec, door=door)
"""


def test_a_second_process_loads_sarsa_caba_from_the_cache_instead_of_compiling():
    """The case memory is a structref, not a jitclass: a jitclass's numba type carries the
    class's id, different in every process, so every function taking the memory missed the
    cache, compiled again (about 45 s a process) and added one more entry to the cache each
    time (numba issues #6522, #9659). A second process running the same kernels through both
    doors must load every one of them (numba's cache debug output: no "data saved")."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_DEBUG_CACHE="1")
    outs = []
    for _ in range(2):
        done = subprocess.run(
            [sys.executable, "-c", _CABA_RUN],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=900,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-2000:]
        outs.append(done.stdout + done.stderr)
    saved = [line for line in outs[1].splitlines() if "data saved" in line]
    assert not saved, saved[:5]
    loaded = [line for line in outs[1].splitlines() if "data loaded" in line]
    for kernel in ("case_memory._new", "sarsa_caba._begin", "sarsa_caba._step", "sarsa_caba._run"):
        assert any(kernel in line for line in loaded), (kernel, loaded)


def test_configure_marks_its_folder_and_prunes_only_folders_unused_for_keep_days(
    tmp_path, monkeypatch
):
    import os
    import time

    import numba

    monkeypatch.setenv("NUMBA_CACHE_DIR", "")  # unset for configure(), restored afterwards
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    base = tmp_path / "polestudy"
    names = ("numba-0ld", "numba-recent", "numba-saved-to", "not-a-cache")
    old, recent, saved_to, other = (base / n for n in names)
    long_ago = time.time() - (_numba_cache.KEEP_DAYS + 1) * 86400
    recently = time.time() - (_numba_cache.KEEP_DAYS - 1) * 86400
    for p, when, sub_when in (
        (old, long_ago, long_ago),
        (recent, recently, long_ago),
        (saved_to, long_ago, recently),  # numba saved code into a subfolder lately: in use
        (other, long_ago, long_ago),
    ):
        (p / "sub").mkdir(parents=True)
        os.utime(p / "sub", (sub_when, sub_when))
        os.utime(p, (when, when))
    mine = base / f"numba-{_numba_cache.source_digest()}"
    mine.mkdir()
    os.utime(mine, (long_ago, long_ago))  # this tree's own folder, unused for long: kept, marked
    _numba_cache.configure()
    assert str(mine) == numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
    assert mine.is_dir() and mine.stat().st_mtime > time.time() - 60
    assert not old.exists()
    assert recent.is_dir() and saved_to.is_dir() and other.is_dir()

    # a worker inherits the folder through NUMBA_CACHE_DIR: it marks it used too
    os.utime(mine, (long_ago, long_ago))
    _numba_cache.configure()
    assert mine.stat().st_mtime > time.time() - 60
    # a folder the user chose is left alone
    own = tmp_path / "mine"
    own.mkdir()
    os.utime(own, (long_ago, long_ago))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(own))
    _numba_cache.configure()
    assert own.stat().st_mtime < time.time() - 86400
