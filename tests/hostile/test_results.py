"""Hostile result files, URDFs and ``torques`` values: every bad input is one line (exit 2), never drawn.

A real result is solved once per module (``fatigue_posture.api.solve``) and
saved; each case of the catalogue edits one thing in its JSON, the way a
person (or a broken script) would, and checks that ``load_result`` refuses
it with one line naming the file and the key, and that ``plot`` / ``show``
exit 2 with that one line and write nothing.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

import fatigue_posture as fp
from fatigue_posture.cli import main
from fatigue_posture.errors import InputError
from fatigue_posture.optimize.endurance import FORMULATIONS
from fatigue_posture.results import RESIM_REL_TOL, MaxLoadResult, SolveResult, load_result

Q_OK = ["0", "0.9", "0", "0.5", "-0.7", "-1.0", "0", "0.2", "0.05", "0"]


@pytest.fixture(scope="module")
def solved():
    """The paper's case (converged formulation, one start), as its JSON object."""
    r = fp.solve(starts=1)
    assert r.success, r.message
    return r.to_json_dict()


@pytest.fixture(scope="module")
def forever():
    """A 1 kg box: held forever (T = inf), as its JSON object."""
    r = fp.solve(1.0, starts=1)
    assert r.success and math.isinf(r.endurance_s), r.summary()
    return r.to_json_dict()


@pytest.fixture(scope="module")
def max_loads():
    """``max-load --json`` of two required times (a list of answers)."""
    return [r.to_json_dict() for r in fp.max_load([100.0, 200.0])]


def _write(tmp_path: Path, data, name: str = "RESULT.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")  # NaN stays NaN: json writes it, as a script would
    return path


def _set(key: str, value):
    """An edit: ``key`` ("a.b.c") set to ``value``."""

    def edit(d):
        *parents, last = key.split(".")
        for k in parents:
            d = d[k]
        d[last] = value

    return edit


def _drop(key: str):
    def edit(d):
        *parents, last = key.split(".")
        for k in parents:
            d = d[k]
        del d[last]

    return edit


def _scale(key: str, factor: float):
    def edit(d):
        *parents, last = key.split(".")
        for k in parents:
            d = d[k]
        d[last] *= factor

    return edit


def _with_T(data: dict, T: float) -> dict:
    """``data`` with the optimizer's T set to ``T`` and RC(T) − TL re-derived there (a consistent file)."""
    from fatigue_posture.task import Task, resimulate

    task = Task.from_dict(data["inputs"]["task"])
    data["endurance_s"] = T
    for j, tl in data["target_load"].items():
        data["failure_condition"][j] = float(resimulate(task, j, tl).sample([T], continue_past_failure=True).RC[0]) - tl
    return data


#: (case id, edit of the solve result's JSON, fragment of the one-line message)
CATALOGUE = [
    ("nan-endurance", _set("endurance_s", math.nan), "endurance_s must be > 0 s or inf, got NaN"),
    ("negative-endurance", _set("endurance_s", -5), "endurance_s must be > 0 s or inf, got -5"),
    ("zero-endurance", _set("endurance_s", 0), "endurance_s must be > 0 s or inf, got 0"),
    ("string-endurance", _set("endurance_s", "long"), "endurance_s must be > 0 s or inf"),
    ("bool-endurance", _set("endurance_s", True), "endurance_s must be > 0 s or inf, got true"),
    ("inf-endurance-that-fails", _set("endurance_s", "inf"), "endurance_s is inf (held forever) but"),
    ("endurance-not-the-resimulation", _scale("endurance_s", 1.5), "disagrees with the exact re-simulation"),
    ("resimulated-not-the-minimum", _scale("resimulated_endurance_s", 1.1), "resimulated_endurance_s ="),
    ("negative-resimulated", _set("resimulated_endurance_s", -1), "resimulated_endurance_s must be >= 0 s or inf"),
    ("unknown-joint-in-q", _set("q.wristx", 0.1), "q has an unknown joint 'wristx'"),
    ("missing-joint-in-q", _drop("q.elbow"), "q lacks the joint 'elbow'"),
    ("q-outside-its-limits", _set("q.elbow", 1e6), "q.elbow must be in ["),
    ("q-not-a-number", _set("q.knee", "abc"), "q.knee must be a finite number, got \"abc\""),
    ("q-null", _set("q", None), "q must be an object of joint → number, got null"),
    ("torque-is-a-bool", _set("torques.elbow", False), "torques.elbow must be a finite number"),
    ("unknown-joint-in-torques", _set("torques.neck", 1.0), "torques has an unknown joint 'neck'"),
    ("unknown-formulation", _set("formulation", "magic"), "formulation must be one of paper, converged, got 'magic'"),
    ("formulation-not-a-string", _set("formulation", 3), "formulation must be a string, got 3"),
    ("unknown-fatigue-model", _set("inputs.task.fatigue_model", "4cc"), "unknown fatigue model '4cc'"),
    ("unknown-fatigue-joint", _set("inputs.task.fatigue.wrist", {"F": 0.01, "R": 0.001}), "inputs.task.fatigue has an unknown joint 'wrist'"),
    ("negative-fatigue-rate", _set("inputs.task.fatigue.elbow.F", -0.01), "fatigue parameter F of elbow must be a finite number in (0, 10]"),
    ("negative-box-mass", _set("inputs.task.box_mass_kg", -3), "box mass must be"),
    ("task-missing", _drop("inputs.task"), "inputs.task must be an object (the task), got null"),
    ("task-not-a-task", _set("inputs.task", {"box_mass_kg": 1}), "inputs.task is not a valid task"),
    ("com-null", _set("com", None), "com must be an object of coordinate → number, got null"),
    ("com-missing-y", _drop("com.y"), "com lacks the coordinate 'y'"),
    ("frame-missing", _drop("frames.wrist"), "frames lacks the point 'wrist'"),
    ("frame-not-a-point", _set("frames.elbow", [0.1, 1.1]), "frames.elbow must be an object of coordinate → number"),
    ("unknown-frame", _set("frames.nose", {"z": 0.1, "y": 1.6}), "frames has an unknown point 'nose'"),
    ("segment-missing", _drop("segment_angles_rad.trunk"), "segment_angles_rad lacks the segment 'trunk'"),
    ("zmp-infinite", _set("zmp_z_m", "inf"), "zmp_z_m must be a finite number (m), got inf"),
    ("ground-reaction-missing-fy", _drop("ground_reaction.fy"), "ground_reaction lacks the component 'fy'"),
    ("success-not-a-bool", _set("success", "yes"), "success must be true or false, got \"yes\""),
    ("success-with-a-failed-status", _set("solver.status", "Maximum_Iterations_Exceeded"), "success is true but the solver did not converge"),
    ("success-with-solver-failure", _set("solver.success", False), "success is true but the solver did not converge"),
    ("negative-iterations", _set("solver.iterations", -1), "solver.iterations must be >= 0"),
    ("solver-missing-status", _drop("solver.status"), "solver lacks the key 'status'"),
    ("target-load-above-one", _set("target_load.elbow", 1.5), "target_load.elbow must be in [0, 1]"),
    ("target-load-not-its-torque", _set("target_load.elbow", 0.6), "target_load.elbow = 0.6 does not match its torque"),
    ("target-load-unknown-joint", _set("target_load.hip", 0.2), "target_load has an unknown joint 'hip'"),
    ("joint-endurance-not-resimulated", _scale("joint_endurance_s.spine", 2.0), "joint_endurance_s.spine = "),
    ("joint-endurance-nan", _set("joint_endurance_s.knee", math.nan), "joint_endurance_s.knee must be >= 0 s or inf, got NaN"),
    ("failing-joint-not-first", _set("failing_joint", "spine"), "failing_joint must be the fatigue joint that fails first"),
    ("failing-joint-unknown", _set("failing_joint", "wrist"), "failing_joint must be the fatigue joint that fails first"),
    ("co-failing-incomplete", _set("failing_joints", ["elbow"]), "failing_joints must be the joints failing within"),
    ("co-failing-with-spine", lambda d: d["failing_joints"].append("spine"), "failing_joints must be"),
    ("failure-condition-edited", _set("failure_condition.spine", 0.1), "failure_condition.spine = 0.1 is not RC(T) − TL"),
    ("failure-condition-unknown-joint", _set("failure_condition.hip", 0.0), "failure_condition has an unknown joint 'hip'"),
    ("starts-not-a-list", _set("starts", {}), "starts must be a list"),
    ("message-missing", _drop("message"), "missing keys message"),
    ("frames-missing", _drop("frames"), "missing keys frames"),
    ("urdf-not-a-path", _set("inputs.urdf", 5), "inputs.urdf must be a string"),
]


def test_the_unedited_file_loads(solved, forever, tmp_path):
    """The control: a real result (and a held-forever one) passes every check, unchanged."""
    for data in (solved, forever):
        r = load_result(_write(tmp_path, data), formulations=FORMULATIONS)
        assert isinstance(r, SolveResult) and r.to_json_dict() == data


@pytest.mark.parametrize("case, edit, fragment", CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_an_edited_result_is_refused_in_one_line(solved, tmp_path, case, edit, fragment):
    data = copy.deepcopy(solved)
    edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(InputError) as exc:
        load_result(path, formulations=FORMULATIONS)
    text = str(exc.value)
    assert text.startswith(f"{path}: ") and fragment in text, text
    assert "\n" not in text


#: edits of a held-forever result (T = inf)
FOREVER = [
    ("forever-with-a-failing-joint", _set("failing_joint", "elbow"), "failing_joint must be empty when every fatigue joint holds forever"),
    ("forever-with-finite-joint-endurance", _set("joint_endurance_s.elbow", 50.0), "joint_endurance_s.elbow = 50"),
    ("forever-with-nan-T", _set("endurance_s", math.nan), "endurance_s must be > 0 s or inf, got NaN"),
    ("forever-finite-T", _set("endurance_s", 1e4), "disagrees with the exact re-simulation"),
    ("forever-with-co-failing", _set("failing_joints", ["elbow"]), "failing_joints must be"),
]


@pytest.mark.parametrize("case, edit, fragment", FOREVER, ids=[c[0] for c in FOREVER])
def test_an_edited_held_forever_result_is_refused(forever, tmp_path, case, edit, fragment):
    data = copy.deepcopy(forever)
    edit(data)
    with pytest.raises(InputError, match=None) as exc:
        load_result(_write(tmp_path, data))
    assert fragment in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_a_failed_result_may_be_a_last_iterate_but_not_garbage(solved, tmp_path):
    """success = false: T need not match the re-simulation, TL may exceed 1; the types and ranges still hold."""
    data = copy.deepcopy(solved)
    data.update(success=False, message="not converged")
    _with_T(data, 80.0)
    assert load_result(_write(tmp_path, data)).endurance_s == 80.0
    data["endurance_s"] = -5
    with pytest.raises(InputError, match="endurance_s must be > 0 s or inf, got -5"):
        load_result(_write(tmp_path, data))


def test_the_tolerance_is_the_solvers(solved, tmp_path):
    """T may differ from the re-simulation by less than the solver's RESIM_REL_TOL, not by more."""
    from fatigue_posture.optimize import solve as solve_module

    assert getattr(solve_module, "RESIM_REL_TOL", getattr(solve_module, "_RESIM_REL_TOL", None)) == RESIM_REL_TOL
    data = copy.deepcopy(solved)
    _with_T(data, data["resimulated_endurance_s"] * (1 + 0.5 * RESIM_REL_TOL))
    load_result(_write(tmp_path, data))
    _with_T(data, data["resimulated_endurance_s"] * (1 + 2 * RESIM_REL_TOL))
    with pytest.raises(InputError, match="by more than 1%"):
        load_result(_write(tmp_path, data))


@pytest.mark.parametrize("text, fragment", [
    ("[1, 2]", "not a fatigue-posture result"),
    ('"a string"', "not a fatigue-posture result"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ("{}", "missing keys formulation"),
])
def test_json_that_is_not_a_result(tmp_path, text, fragment):
    path = tmp_path / "R.json"
    path.write_text(text)
    with pytest.raises(InputError, match=fragment) as exc:
        load_result(path)
    assert "\n" not in str(exc.value)


MAX_LOAD_EDITS = [
    ("mass-negative", _set("box_mass_kg", -1), "box_mass_kg must be >= 0 kg, got -1"),
    ("mass-nan", _set("box_mass_kg", math.nan), "box_mass_kg must be >= 0 kg, got NaN"),
    ("required-time-zero", _set("required_endurance_s", 0), "required_endurance_s must be > 0 s or inf"),
    ("limiting-unknown", _set("limiting", "magic"), "limiting must be fatigue, strength or none"),
    ("limiting-joint-unknown", _set("limiting_joints", ["tail"]), "limiting_joints[0] is not a joint of the model"),
    ("q-unknown-joint", _set("q.tail", 0.0), "q has an unknown joint 'tail'"),
    ("success-unconverged", _set("solver.status", "Infeasible_Problem_Detected"), "success is true but the solver did not converge"),
    ("endurance-edited", _scale("joint_endurance_s.elbow", 3.0), "joint_endurance_s.elbow = "),
    ("resimulated-edited", _scale("resimulated_endurance_s", 3.0), "resimulated_endurance_s ="),
    ("failing-not-first", _set("failing_joint", "spine"), "failing_joint must be the fatigue joint that fails first"),
    ("bisection-negative", _set("bisection_mass_kg", -2.0), "bisection_mass_kg must be >= 0 kg"),
]


@pytest.mark.parametrize("case, edit, fragment", MAX_LOAD_EDITS, ids=[c[0] for c in MAX_LOAD_EDITS])
def test_an_edited_max_load_answer_is_refused(max_loads, tmp_path, case, edit, fragment):
    data = copy.deepcopy(max_loads)
    edit(data[1])
    path = _write(tmp_path, data, "ML.json")
    with pytest.raises(InputError) as exc:
        load_result(path)
    assert str(exc.value).startswith(f"{path}[1]: ") and fragment in str(exc.value), str(exc.value)


def test_max_load_answers_load(max_loads, tmp_path):
    back = load_result(_write(tmp_path, max_loads, "ML.json"))
    assert [type(r) for r in back] == [MaxLoadResult, MaxLoadResult]
    assert [r.to_json_dict() for r in back] == max_loads


# ------------------------------------------------------------------ the command line: exit 2, one line, nothing written
CLI_CASES = [c for c in CATALOGUE if c[0] in {
    "nan-endurance", "negative-endurance", "unknown-joint-in-q", "unknown-formulation", "unknown-fatigue-model",
    "com-null", "frame-missing", "success-with-a-failed-status", "target-load-above-one", "joint-endurance-nan",
}]


@pytest.mark.parametrize("command", ["plot", "show"])
@pytest.mark.parametrize("case, edit, fragment", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_plot_and_show_refuse_an_edited_result(solved, tmp_path, capsys, command, case, edit, fragment):
    data = copy.deepcopy(solved)
    edit(data)
    path = _write(tmp_path, data)
    out = tmp_path / "out"
    argv = ["plot", str(path), "--out", str(out)] if command == "plot" else ["show", str(path), "--html", str(tmp_path / "v.html"), "--no-serve"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fatigue-posture: error: ") and fragment in err[0], err
    assert not out.exists() and not (tmp_path / "v.html").exists()


# ------------------------------------------------------------------ URDF loading: one line, no C++ noise
BAD_URDFS = [
    ("truncated", '<robot name="x"><link name="a"/>', "is not well-formed XML"),
    ("not-xml", "hello", "is not well-formed XML"),
    ("not-a-robot", '<model name="x"/>', "the root element is <model>"),
    ("revolute-without-limits", '<robot name="x"><link name="a"/><link name="b"/><joint name="j" type="revolute">'
     '<parent link="a"/><child link="b"/></joint></robot>', "does not specify limits"),
    ("link-without-name", '<robot name="x"><link/></robot>', "No name given for the link"),
    ("entities", '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]><robot name="&b;"/>',
     "declares a DOCTYPE or entities"),
]


@pytest.mark.parametrize("case, text, fragment", BAD_URDFS, ids=[c[0] for c in BAD_URDFS])
@pytest.mark.slow
def test_a_malformed_urdf_is_one_line_on_stderr(tmp_path, case, text, fragment):
    """In a subprocess, so that urdfdom's C++ output (fd 2, beneath sys.stderr) would be seen."""
    bad = tmp_path / "BAD.urdf"
    bad.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", "torques", "--urdf", str(bad), "--q", *Q_OK],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("fatigue-posture: error: URDF ") and str(bad) in lines[0] and fragment in lines[0], lines[0]
    assert proc.stdout == ""


# ------------------------------------------------------------------ torques: bounded values
@pytest.mark.parametrize("argv, fragment", [
    (["--q", *Q_OK[:5], "1e6", *Q_OK[6:]], "--q elbow = 1e+06 rad is outside its joint limits"),
    (["--q", "1e4", *Q_OK[1:]], "--q global_forward = 10000 m is outside its joint limits [-5.0000, 5.0000] m"),
    (["--q", *Q_OK[:3], "-7", *Q_OK[4:]], "--q spine = -7 rad is outside its joint limits [0.0000, 2.0944] rad"),
    (["--q", *Q_OK, "--box-mass-kg", "1e300"], "--box-mass-kg must be in [0, 1000] kg"),
    (["--q", *Q_OK, "--box-mass-kg", "1000.5"], "--box-mass-kg must be in [0, 1000] kg"),
])
def test_torques_values_are_bounded(capsys, tmp_path, argv, fragment):
    out = tmp_path / "t.json"
    assert main(["torques", *argv, "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err
    assert not out.exists()


def test_torques_accepts_the_limits_themselves(capsys, tmp_path):
    """The joint limits (typed to 4 decimals) and the largest box are valid."""
    q = ["5", "-5", "0.1745", "2.0944", "-3.1416", "-2.6180", "1.5708", "2.4435", "-0.3491", "-1.0472"]
    assert main(["torques", "--q", *q, "--box-mass-kg", "1000", "--json", str(tmp_path / "t.json")]) == 0
