"""Records -> the tidy tables every report is computed from (habit 9).

``runs``: one row per run (the data contract of ``study.report`` and ``study.plots``).
``curves``: the learning curves in long form, one row per (run, trial or block of trials).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import pandas as pd

__all__ = ["RUN_COLUMNS", "runs_frame", "curves_frame"]

RUN_COLUMNS = [
    "task",
    "agent",
    "seed",
    "outcome",
    "solved",
    "evaluations",
    "episodes_with_tests",
    "env_steps",
    "cpu_s",
    "wall_s",
    "kind",
    "params_extrapolated",
    "generalization_balanced",
    "longest_balance",
    "calibration_s",
    "reading",
    "fitness",
    "fails_track",
    "fails_angle",
    "last100_track",
    "last100_angle",
    "key",
    "code_version",
    "message",
]


#: SARSA-CMAC's tile choices the sources leave open (agents.sarsa_cmac.CMACConfig), with their
#: defaults: a run that differs says so in its reading.
_CMAC_DEFAULTS = {
    "velocity_span": 1.0,
    "position_span": 1.0,
    "tile_offsets": "uniform",
    "traces": "replacing",
}
#: SARSA-CABA's memory choices (agents.sarsa_caba.SarsaCabaConfig): each one's default, the
#: value a record made before the choice existed ran with, and how a value that is not the
#: default is named in a reading.
_CABA_CHOICES = {
    "fit": ("average", "average", "{} fit"),
    "fit_ridge": (0.1, 0.1, "fit ridge {}"),
    "width_unit": (2.0, 1.0, "width unit {:g}"),
}
_CABA_DEFAULTS = {name: default for name, (default, _, _) in _CABA_CHOICES.items()}


def _forces_label(actions: Any) -> str:
    """``", forces ±10 N"`` for a value-function method's discrete force set when it is not the
    26 forces of Gomez 2008's Appendix B (``agents.q_mlp.ACTIONS``, every such method's default);
    ``""`` for those. A symmetric set is named by its magnitudes."""
    from agents.q_mlp import ACTIONS

    forces = tuple(float(a) for a in actions)
    if forces == tuple(float(a) for a in ACTIONS):
        return ""
    magnitudes = sorted({abs(a) for a in forces})
    if sorted(forces) == sorted([-m for m in magnitudes] + magnitudes) and 0.0 not in forces:
        return ", forces " + ", ".join(f"±{m:g}" for m in magnitudes) + " N"
    return ", forces " + ", ".join(f"{a:g}" for a in forces) + " N"


def _row(r: dict[str, Any]) -> dict[str, Any]:
    spec = r["spec"]
    gen = r.get("generalization") or {}
    fails = r.get("failures") or {}
    last = fails.get("last_100") or {}
    cfg = spec.get("config", {})
    # the input-representation reading of a value-function method (agents.representation)
    reading = (
        f"{cfg['scaling']}/{cfg['window_encoding']}"
        if "scaling" in cfg and "window_encoding" in cfg
        else ""
    )
    if "action_coding" in cfg:  # SARSA-CMAC: its tile choices, where not the default
        if cfg["action_coding"] != "per_action":
            reading += f", {cfg['action_coding']} action"
        for name, default in _CMAC_DEFAULTS.items():
            if name in cfg and cfg[name] != default:
                reading += f", {name.replace('_', ' ')} {cfg[name]}"
    if "actions" in cfg and "scaling" in cfg:  # a value-function method's force set, if not the 26
        reading += _forces_label(cfg["actions"])
    if "angle_divisor" in cfg:  # an anchor's input divisors (agents.networks), if not the env's
        parts = ["angle / failure angle"] if cfg["angle_divisor"] != "env" else []
        if cfg.get("position_divisor", 2.4) != 2.4:
            parts.append(f"x / {cfg['position_divisor']:g} m")
        reading = ", ".join(parts)
    if spec["agent"] == "sarsa-caba":  # SARSA-CABA: its memory's choices, where not the default
        for name, (default, before, label) in _CABA_CHOICES.items():
            value = cfg.get(name, before)
            if value != default:
                reading += ", " + label.format(value)
    return {
        "task": spec["task"],
        "longest_balance": _longest(r),
        # the machine's speed on a fixed workload (envs.calibrate); NaN for older records
        "calibration_s": (r["provenance"].get("machine") or {}).get("calibration_s", float("nan")),
        "agent": spec["agent"],
        "seed": int(spec["seed"]),
        "outcome": r["outcome"],
        "solved": bool(r["solved"]),
        "evaluations": int(r["evaluations"]),
        "episodes_with_tests": int(r["episodes_with_tests"]),
        "env_steps": int(r["env_steps"]),
        "cpu_s": float(r["cpu_s"]),
        "wall_s": float(r["wall_s"]),
        "kind": r.get("kind", "episodic"),
        "params_extrapolated": bool(r["provenance"].get("params_extrapolated", False)),
        "generalization_balanced": gen.get("balanced"),
        "reading": reading,
        # a population method's fitness ("damping": Gruau et al. 1996); "" where it has none
        "fitness": str(cfg.get("fitness", "")),
        "fails_track": fails.get("track"),
        "fails_angle": fails.get("angle"),
        "last100_track": last.get("track"),
        "last100_angle": last.get("angle"),
        "key": r["key"],
        "code_version": spec.get("code_version", ""),
        "message": r.get("message") or "",
    }


def _longest(r: dict[str, Any]) -> float:
    """The longest balance the run reached: its best greedy test (episodic methods), or its best
    network (population methods, exact while the curve is stored per network); NaN if unknown."""
    if r.get("tests"):
        return float(max(t[1] for t in r["tests"]))
    curve = r.get("curve") or {}
    if r.get("kind") == "population" and curve.get("block") == 1 and curve.get("steps"):
        return float(max(curve["steps"]))
    return float("nan")


def runs_frame(records: Iterable[dict[str, Any]]) -> pd.DataFrame:
    rows = [_row(r) for r in records]
    df = pd.DataFrame(rows, columns=RUN_COLUMNS)
    return df.sort_values(["task", "agent", "seed"], kind="stable").reset_index(drop=True)


def curves_frame(records: Iterable[dict[str, Any]]) -> pd.DataFrame:
    parts = []
    for r in records:
        c = r.get("curve") or {}
        if not c.get("episode"):
            continue
        spec = r["spec"]
        parts.append(
            pd.DataFrame(
                {
                    "task": spec["task"],
                    "agent": spec["agent"],
                    "seed": int(spec["seed"]),
                    "episode": c["episode"],
                    "steps": c["steps"],
                }
            )
        )
    if not parts:
        return pd.DataFrame(columns=["task", "agent", "seed", "episode", "steps"])
    return pd.concat(parts, ignore_index=True)
