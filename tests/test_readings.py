"""study.readings: one row per (task, method, reading), success rates, censored medians, and the
track share of the unsolved runs' last failures, from runs tables of several folders."""

from __future__ import annotations

import numpy as np
import pandas as pd

from study import readings


def test_rows_per_reading_with_counts_and_track_share(tmp_path, capsys):
    runs = pd.DataFrame(
        {
            "task": ["1b"] * 4,
            "agent": ["q-mlp"] * 4,
            "seed": [0, 1, 0, 1],
            "solved": [True, False, False, False],
            "evaluations": [500, 1000, 1000, 1000],
            "cpu_s": [2.0, 9.0, 9.0, 9.0],
            "reading": ["anderson/difference"] * 2 + ["env/raw"] * 2,
            "last100_track": [np.nan, 90.0, 40.0, 60.0],
            "last100_angle": [np.nan, 10.0, 60.0, 40.0],
        }
    )
    df = readings.readings_frame(runs).set_index("reading")
    assert df.loc["anderson/difference", "solved"] == 1
    assert df.loc["anderson/difference", "mean_solved"] == 500
    assert df.loc["anderson/difference", "unsolved_track_share"] == 0.9
    assert df.loc["env/raw", "solved"] == 0
    assert np.isinf(df.loc["env/raw", "median_censored"])
    assert df.loc["env/raw", "unsolved_track_share"] == 0.5
    assert df.loc["env/raw", "published_mean"] == 11331  # Gomez 2008 Table 2
    for i, part in enumerate([runs.iloc[:2], runs.iloc[2:]]):
        (tmp_path / str(i)).mkdir()
        part.to_csv(tmp_path / str(i) / "runs.csv", index=False)
    assert readings.main([str(tmp_path / "0"), str(tmp_path / "1")]) == 0
    out = capsys.readouterr().out
    assert "| 1b | q-mlp | env/raw | 0/2 |" in out and "90%" in out
    assert readings.main([str(tmp_path / "missing")]) == 2


def test_a_cmac_runs_reading_names_each_tile_choice_that_is_not_the_default():
    """SARSA-CMAC's runs under other tile choices (agents.sarsa_cmac: action coding, ranges,
    offsets, traces) are told apart in runs.csv and the readings table."""
    import copy
    import gzip
    import json
    from pathlib import Path

    from study import collect

    path = Path(__file__).parent.parent / "results" / "sarsa-cmac" / "records.jsonl.gz"
    with gzip.open(path, "rt") as f:
        record = json.loads(f.readline())
    assert collect.runs_frame([record])["reading"][0] == "env/difference"
    other = copy.deepcopy(record)
    other["spec"]["config"].update(action_coding="tiled", velocity_span=0.5, traces="accumulating")
    assert collect.runs_frame([other])["reading"][0] == (
        "env/difference, tiled action, velocity span 0.5, traces accumulating"
    )


def test_a_value_function_runs_reading_names_a_force_set_other_than_the_26():
    """SARSA-CMAC with two forces (``--set actions=-10,10``, results/sarsa-cmac-choices/two-forces)
    is told apart from the default 26 forces in runs.csv and the readings table; so is any other
    value-function method's set. (Planted fault, 2026-12-25: comparing against a copy of the 26
    without one force made the default read ', forces ...' and this test failed.)"""
    import copy
    import gzip
    import json
    from pathlib import Path

    from agents.q_mlp import ACTIONS
    from study import collect

    root = Path(__file__).parent.parent / "results"
    with gzip.open(root / "sarsa-cmac" / "records.jsonl.gz", "rt") as f:
        record = json.loads(f.readline())
    assert tuple(record["spec"]["config"]["actions"]) == ACTIONS
    assert collect.runs_frame([record])["reading"][0] == "env/difference"
    two = copy.deepcopy(record)
    two["spec"]["config"]["actions"] = [-10.0, 10.0]
    assert collect.runs_frame([two])["reading"][0] == "env/difference, forces ±10 N"
    six = copy.deepcopy(record)
    six["spec"]["config"]["actions"] = [-10.0, -5.0, -1.0, 1.0, 5.0, 10.0]
    assert collect.runs_frame([six])["reading"][0] == "env/difference, forces ±1, ±5, ±10 N"
    lopsided = copy.deepcopy(record)
    lopsided["spec"]["config"].update(actions=[-10.0, 2.0], action_coding="tiled")
    assert collect.runs_frame([lopsided])["reading"][0] == (
        "env/difference, tiled action, forces -10, 2 N"
    )
    with gzip.open(root / "sarsa-cmac-choices" / "two-forces" / "records.jsonl.gz", "rt") as f:
        committed = [json.loads(line) for line in f]
    assert set(collect.runs_frame(committed)["reading"]) == {"env/difference, forces ±10 N"}


def test_a_caba_runs_reading_names_its_fit_when_it_is_not_the_default():
    import copy
    import gzip
    import json
    from pathlib import Path

    from study import collect

    path = Path(__file__).parent.parent / "results" / "sarsa-caba" / "records.jsonl.gz"
    with gzip.open(path, "rt") as f:
        record = json.loads(f.readline())
    # a record made before the switches ran what was then the default: the average fit with
    # ridge 0.1, and the widths in the representation's units (width_unit 1, no longer the
    # default since 2026-12-20)
    older = copy.deepcopy(record)
    for name in ("fit", "fit_ridge", "width_unit"):
        older["spec"]["config"].pop(name, None)
    assert collect.runs_frame([older])["reading"][0] == "anderson/difference, width unit 1"
    other = copy.deepcopy(older)
    other["spec"]["config"].update(fit="average", fit_ridge=0.1, width_unit=1.0)
    assert collect.runs_frame([other])["reading"][0] == "anderson/difference, width unit 1"
    other["spec"]["config"].update(width_unit=2.0)
    assert collect.runs_frame([other])["reading"][0] == "anderson/difference"
    other["spec"]["config"].update(fit="linear")
    assert collect.runs_frame([other])["reading"][0] == "anderson/difference, linear fit"
    other["spec"]["config"].update(fit_ridge=1.0)
    assert collect.runs_frame([other])["reading"][0] == (
        "anderson/difference, linear fit, fit ridge 1.0"
    )
    from dataclasses import fields

    from agents.sarsa_caba import SarsaCabaConfig

    defaults = {f.name: f.default for f in fields(SarsaCabaConfig)}
    assert {name: defaults[name] for name in collect._CABA_DEFAULTS} == collect._CABA_DEFAULTS


def test_the_readings_cmac_defaults_are_the_methods_own():
    """``study.collect`` names a SARSA-CMAC tile choice in a run's reading when it differs from
    the default; its table of defaults (kept there so that reports need not import the agents)
    must be ``CMACConfig``'s, or a default run would be labelled as a choice, or a choice missed."""
    from dataclasses import fields

    from agents.sarsa_cmac import CMACConfig
    from study.collect import _CMAC_DEFAULTS

    defaults = {f.name: f.default for f in fields(CMACConfig)}
    assert {name: defaults[name] for name in _CMAC_DEFAULTS} == _CMAC_DEFAULTS


def test_readings_come_from_a_folders_records_not_a_stale_runs_csv(tmp_path, capsys):
    """A ``runs.csv`` written before a choice was named in the reading (as velocity-span-0.5's
    was, at d7c1b9b) must not stand in for the records: the table is built from the records,
    and a folder with neither is refused with its name."""
    import shutil
    from pathlib import Path

    src = Path(__file__).parents[1] / "results" / "sarsa-cmac-choices" / "velocity-span-0.5"
    shutil.copy(src / "records.jsonl.gz", tmp_path / "records.jsonl.gz")
    stale = pd.read_csv(src / "runs.csv").assign(reading="env/difference")
    stale.to_csv(tmp_path / "runs.csv", index=False)
    assert readings.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| 1a | sarsa-cmac | env/difference, velocity span 0.5 | 2/20 |" in out
    (tmp_path / "empty").mkdir()
    assert readings.main([str(tmp_path / "empty")]) == 2
    assert "'" + str(tmp_path / "empty") + "'" in capsys.readouterr().err


def test_an_anchors_reading_names_its_divisors_when_they_are_not_the_envs():
    """A weight-search anchor's input divisors (agents.networks.NetworkInputs): nothing at the
    env's (the tables made before the switch stay as they were), named where another."""
    import copy
    import gzip
    import json
    from pathlib import Path

    from study import collect

    path = Path(__file__).parent.parent / "results" / "cosyne" / "records.jsonl.gz"
    with gzip.open(path, "rt") as f:
        record = json.loads(f.readline())
    assert collect.runs_frame([record])["reading"][0] == ""
    other = copy.deepcopy(record)
    other["spec"]["config"].update(angle_divisor="env", position_divisor=2.4)
    assert collect.runs_frame([other])["reading"][0] == ""
    other["spec"]["config"].update(angle_divisor="failure")
    assert collect.runs_frame([other])["reading"][0] == "angle / failure angle"
    other["spec"]["config"].update(position_divisor=4.8)
    assert collect.runs_frame([other])["reading"][0] == "angle / failure angle, x / 4.8 m"
