"""Neighbour seeding of sweeps (studies/seeding.py): who seeds whom, and a seeded case improves."""

import numpy as np

from fatigue_posture.studies import seeding
from fatigue_posture.studies.load import experiment_from_dict
from fatigue_posture.studies.sweep import execute_case, plan_cases


def _cases(axes):
    return plan_cases(experiment_from_dict({"sweep": {"mode": "grid", "axes": axes}}))


def test_neighbours_are_adjacent_along_each_axis_in_both_directions():
    cases = _cases({"task.wrist_z_m": [0.3, 0.4, 0.5], "task.wrist_y_m": [1.0, 1.1]})
    by_values = {(c["values"]["task.wrist_z_m"], c["values"]["task.wrist_y_m"]): c["id"] for c in cases}
    near = seeding.neighbours(cases)
    mid = by_values[(0.4, 1.0)]
    assert sorted(near[mid]) == sorted([by_values[(0.3, 1.0)], by_values[(0.5, 1.0)], by_values[(0.4, 1.1)]])
    corner = by_values[(0.3, 1.1)]
    assert sorted(near[corner]) == sorted([by_values[(0.4, 1.1)], by_values[(0.3, 1.0)]])
    assert all(a in near[b] for a in near for b in near[a])  # symmetric


def test_a_worse_answer_is_seeded_by_its_neighbour_and_improves():
    """Case B's row is made worse (its posture replaced by a poor one); A's answer carried over seeds B, and B's rerun is the best."""
    cases = _cases({"task.box_mass_kg": [25.0, 25.5]})
    a, b = cases
    rows = {c["id"]: execute_case(c) for c in cases}
    good_T = rows[b["id"]]["resimulated_endurance_s"]
    worse = dict(rows[b["id"]], resimulated_endurance_s=0.9 * good_T)
    seeded = seeding.seeded_cases(cases, {a["id"]: rows[a["id"]], b["id"]: worse})
    assert [c["id"] for c in seeded] == [b["id"]] and len(seeded[0]["seeds"]) == 1
    q_a = np.array([rows[a["id"]][f"q_{n}"] for n in ("global_forward", "global_up", "global_rotation", "spine", "shoulder",
                                                        "elbow", "hip", "knee", "ankle", "mtp")])
    assert np.allclose(seeded[0]["seeds"][0], q_a, atol=1e-9)  # same wrist: the same posture
    again = execute_case(seeded[0])
    assert again["success"] and again["resimulated_endurance_s"] >= good_T * (1 - 1e-9)
    # nothing to gain: no seeds
    assert seeding.seeded_cases(cases, rows) == []


def test_a_neighbour_at_another_wrist_is_carried_over_by_the_family():
    cases = _cases({"task.wrist_z_m": [0.40, 0.42]})
    rows = {c["id"]: execute_case(c) for c in cases}
    b = cases[1]
    seeded = seeding.seeded_cases(cases, {cases[0]["id"]: rows[cases[0]["id"]], b["id"]: dict(rows[b["id"]], success=False)})
    assert [c["id"] for c in seeded] == [b["id"]]
    from fatigue_posture.optimize.session import session_for

    s = session_for()
    p = np.asarray(s.statics.frames(np.array(seeded[0]["seeds"][0])))
    wrist = p[:, list(s.statics.frame_names).index("wrist")]
    assert np.allclose(wrist, (0.42, 1.05), atol=1e-10)  # the arm re-solved for B's wrist
