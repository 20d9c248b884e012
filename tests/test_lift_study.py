"""The ``[lift]`` table of experiment files (studies/lift_study.py): checked keys, the base lift, the sweep's table."""

from __future__ import annotations

import csv
import re

import pytest

from fatigue_posture.errors import InputError
from fatigue_posture.studies.lift_study import LIFT_SWEEP_COLUMNS
from fatigue_posture.studies.load import experiment_from_dict, load_experiment

from conftest import LIFT_INTERVALS


def test_the_example_file_loads():
    from pathlib import Path

    exp = load_experiment(Path(__file__).resolve().parents[1] / "examples" / "lift.toml")
    assert exp.lift["box_mass_kg"] == 15.0 and exp.lift["sweep"] == {"place_y_m": [0.9, 1.0, 1.2]}
    assert exp.lift["pick_m"] == [0.35, 0.75] and exp.lift["cycle_s"] == 6.0


@pytest.mark.parametrize("table, match", [
    ({"cycle_s": 0}, "lift.cycle_s: must be a number > 0"),
    ({"pick_m": [0.3]}, r"lift.pick_m: must be \[z, y\]"),
    ({"pick_m": [0.3, 1.0], "place_m": [0.3, 1.0]}, "lift.place_m: must differ"),
    ({"intervals": 1}, "lift.intervals: must be an integer >= 2"),
    ({"coupling": "sticky"}, "lift.coupling: must be one of"),
    ({"shelf": 1.0}, "lift.shelf: unknown key"),
    ({"sweep": {"wrist_z_m": [0.3]}}, "lift.sweep.wrist_z_m: unknown key; valid keys in [lift.sweep]: box_mass_kg, cycle_s, place_y_m"),
    ({"sweep": {"box_mass_kg": []}}, "lift.sweep.box_mass_kg: must be a non-empty array"),
    ({"sweep": {"box_mass_kg": [10, -1]}}, r"lift.sweep.box_mass_kg\[1\]: must be a number > 0"),
    ({"sweep": {"place_y_m": [1.0, 0.75]}}, "lift.sweep.place_y_m: a place height equal to the pick's"),
    ({"sweep": {"cycle_s": [6, 0.2]}}, "lift.sweep.cycle_s[1]: cycle time 0.2 s is too short"),
    ({"box_mass_kg": 0}, "lift.box_mass_kg: must be a number > 0"),
])
def test_bad_lift_tables_are_one_line_errors(table, match):
    with pytest.raises(InputError, match=match if "\\" in match else re.escape(match)) as err:
        experiment_from_dict({"lift": table})
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_a_lift_experiment_writes_the_base_lift_and_the_sweep_table(tmp_path, lift_result):
    from fatigue_posture.api import run_experiment

    exp = experiment_from_dict({"name": "lift-test", "task": {"box_mass_kg": 20.0},
                                "lift": {"intervals": LIFT_INTERVALS, "sweep": {"place_y_m": [1.0, 0.9]}}})
    outcome = run_experiment(exp, tmp_path / "out")
    out = tmp_path / "out"
    assert {"lift.json", "lift_sweep.csv", "lift_motion.png", "lift_cycles.png", "summary.json"} <= {p.name for p in out.iterdir()}
    base = outcome.summary["lift"]
    assert base["success"] and base["cycles_to_failure"] == lift_result.cycles_to_failure  # [task] box_mass_kg is the default
    rows = list(csv.DictReader((out / "lift_sweep.csv").open()))
    assert tuple(rows[0]) == LIFT_SWEEP_COLUMNS
    assert [float(r["place_y_m"]) for r in rows] == [1.0, 0.9]
    assert int(rows[0]["cycles_to_failure"]) == lift_result.cycles_to_failure  # the same lift as the base
    assert all(r["success"] == "True" for r in rows) and outcome.summary["lift"]["sweep"] == {"lifts": 2, "succeeded": 2}
    from fatigue_posture.niosh import niosh_lift

    for r in rows:  # each row is its own lift: NIOSH for its shelf height
        ref = niosh_lift(20.0, h_m=0.35, v_origin_m=0.75, v_destination_m=float(r["place_y_m"]), frequency_per_min=10.0,
                         duration_h=1.0, h_destination_m=0.35)
        assert float(r["niosh_lifting_index"]) == pytest.approx(ref.task_lifting_index)  # the governing point
    assert float(rows[1]["effort_s"]) < float(rows[0]["effort_s"])  # a lower shelf is less work
