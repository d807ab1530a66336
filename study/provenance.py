"""Where a result came from: code, packages, machine, command (habit 8)."""

from __future__ import annotations

import contextlib
import functools
import importlib.metadata
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = [
    "git_commit",
    "machine",
    "float_kernels",
    "package_versions",
    "command_line",
    "pin_threads",
]

PACKAGES = (
    "numpy",
    "numba",
    "gymnasium",
    "scipy",
    "pandas",
    "scikit-learn",
    "matplotlib",
    "stable-baselines3",
    "sb3-contrib",
    "torch",
    "cma",
    "neat-python",
    "polestudy",
)
#: numpy's SIMD targets, best first: the first this machine dispatches to is recorded.
_SIMD = ("AVX512_SPR", "AVX512_ICL", "AVX512_SKX", "AVX512F", "AVX2", "SSE42", "ASIMD", "VSX")
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMBA_NUM_THREADS",
)

ROOT = Path(__file__).resolve().parent.parent


def pin_threads() -> None:
    """One BLAS/OpenMP/numba/torch thread per process, so CPU seconds mean one core's seconds.

    Environment variables only bind libraries loaded later; threadpoolctl and torch are set too.
    """
    for var in THREAD_VARS:
        os.environ[var] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - scikit-learn brings threadpoolctl
        pass
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@functools.cache
def git_commit() -> str:
    """The project's commit, ``+dirty`` if tracked files differ from it; "unknown" outside git.

    Outputs (``results/``, ``benchmarks/results/``) do not count: a sweep rewriting the folder it
    writes to does not make the code it runs dirty."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":(exclude)results",
                ":(exclude)benchmarks/results",
            ],  # fmt: skip
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout
        return head + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@functools.cache
def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out[name] = importlib.metadata.version(name)
    return out


#: The reference machine CPU seconds are normalised to (``study table --normalise-cpu``): the
#: machine this project's committed results were measured on, and its calibration figure
#: (``envs.calibrate``, measured there on 2026-12-13 with the machine otherwise loaded by two
#: sweeps, as the committed runs were).
REFERENCE_MACHINE = {"cpu": "Intel(R) Xeon(R) Processor (2 cores)", "calibration_s": 0.0466}


@functools.lru_cache(maxsize=1)
def calibration() -> dict[str, Any]:
    """This process's calibration figure (once per process; see ``envs.calibrate``)."""
    from envs import calibrate

    return {
        "calibration_s": round(calibrate.calibration_s(), 6),
        "calibration_workload": f"2a physics, {calibrate.DECISIONS:,} decisions, best of 3",
    }


def float_kernels() -> str:
    """What decides floating-point results besides the code and the package versions: the
    SIMD target numpy dispatches its ufuncs to and the kernels OpenBLAS picks for this CPU
    (e.g. ``numpy AVX512_SKX; openblas SkylakeX``). Machines whose kernels differ give results
    that differ in the last bits, so a method that uses them (``cma``'s linear algebra, BLAS
    products, numpy's transcendental functions) can take another course on the same spec: its
    records reproduce exactly only where this string is the same."""
    parts = []
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features

        best = next((f for f in _SIMD if features.get(f)), "baseline")
        parts.append(f"numpy {best}")
    except ImportError:  # another numpy layout: say nothing rather than guess
        pass
    try:
        import scipy.linalg  # noqa: F401 - its BLAS too, whatever the caller imported before
        import threadpoolctl

        libs = sorted(
            {
                f"{i['internal_api']} {i.get('architecture') or '?'}"
                for i in threadpoolctl.threadpool_info()
            }
        )
        parts.extend(libs)
    except ImportError:
        pass
    return "; ".join(parts)


@functools.cache
def machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "host": platform.node(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "float_kernels": float_kernels(),
        **calibration(),
    }


def command_line(argv: list[str] | None = None) -> str:
    """The command as a user can paste it (``python -m study ...`` for ``__main__.py``), without
    ``--stop-by``: that option decides only which runs start, not what a run does, and a clock
    time pasted another day would be refused as past."""
    argv = list(sys.argv if argv is None else argv)
    prog = Path(argv[0]).name if argv else "python"
    if prog == "__main__.py":
        parent = Path(argv[0]).resolve().parent.name
        prog = f"python -m {parent}"
    elif prog in ("cli.py",):
        prog = "study"
    args, rest = [], iter(argv[1:])
    for a in rest:
        if a == "--stop-by":
            next(rest, None)
        elif not a.startswith("--stop-by="):
            args.append(a)
    return " ".join([prog, *(shlex.quote(a) for a in args)])
