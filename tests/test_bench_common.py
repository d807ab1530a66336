"""benchmarks/_common.py: the CartPole-v1 interleaving, the header line, the ending."""

from __future__ import annotations

import importlib.util
import platform
import re
import time
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.fixture()
def common():
    # loaded from its file, so that a module named ``_common`` is not left on sys.path
    spec = importlib.util.spec_from_file_location("bench_common", BENCH / "_common.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_cartpole_step_s_is_a_small_positive_time(common):
    assert 0 < common.cartpole_step_s(200) < 0.01


def test_method_stands_between_two_cartpole_blocks(common, monkeypatch):
    calls, blocks = [], iter([1.0, 3.0, 2.0, 6.0, 4.0, 4.0])

    def fake_cartpole(steps):
        calls.append(("cartpole", steps))
        return next(blocks)

    monkeypatch.setattr(common, "cartpole_step_s", fake_cartpole)
    figures = iter([4.0, 2.0, 8.0])

    def method():
        calls.append(("method", None))
        return next(figures)

    results, cart = common.between_cartpole(method, 3, block=500)
    assert calls == [("cartpole", 500), ("method", None), ("cartpole", 500)] * 3
    assert results == [4.0, 2.0, 8.0]
    assert cart == [2.0, 4.0, 4.0]  # the mean of the two blocks around each call
    assert common.medians(results, cart) == (4.0, 4.0, 2.0)  # ratios 2, 0.5, 2


def test_ratio_to_cartpole_is_the_medians(common, monkeypatch):
    monkeypatch.setattr(common, "cartpole_step_s", lambda steps: 2e-6)
    assert common.ratio_to_cartpole(lambda: 1e-6, 2) == (1e-6, 2e-6, 0.5)


def test_stamp_has_the_shape_of_the_committed_headers(common):
    shape = re.compile(
        r"^`python benchmarks/(\w+)\.py` at commit \S+, ([^,]+), Python [\d.]+(, .+)?, "
        r"\d{4}-\d{2}-\d{2}\.$"
    )
    with_processor = f"{platform.processor() or ''} {platform.machine()}"
    for name, kwargs, where in [
        ("bench_agents", {}, with_processor),
        ("bench_vaps", {}, with_processor),
        ("bench_neuroevolution", {"processor": False}, platform.machine()),
        ("bench_sb3", {"extra": "stable-baselines3 2.9.2, torch 2.13.0+cpu"}, with_processor),
    ]:
        line = common.stamp(str(BENCH / f"{name}.py"), **kwargs)
        m = shape.match(line)
        assert m and m.group(1) == name and m.group(2) == where, line
        committed = BENCH / "results" / f"{name}.md"
        if committed.exists():
            header = committed.read_text(encoding="utf-8").splitlines()[2]
            assert shape.match(header), header
    assert common.stamp("bench_sb3.py", "stable-baselines3 2.9.2, torch 2.13.0+cpu").endswith(
        f", stable-baselines3 2.9.2, torch 2.13.0+cpu, {time.strftime('%Y-%m-%d')}."
    )


def test_emit_writes_only_when_asked(common, tmp_path, capsys):
    out = tmp_path / "results" / "x.md"
    common.emit("# µ ≤\n", out, write=False)
    assert not out.exists()
    assert capsys.readouterr().out == "# µ ≤\n\n"
    common.emit("# µ ≤\n", out, write=True)
    assert out.read_text(encoding="utf-8") == "# µ ≤\n"
    captured = capsys.readouterr()
    assert captured.out == "# µ ≤\n\n"
    assert captured.err == f"wrote {out}\n"
