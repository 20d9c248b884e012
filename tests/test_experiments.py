"""Experiment files: loading, one-line errors naming the key, subject scaling, running."""

import json
import math
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from fatigue_posture.body.model import default_urdf_path, load_model
from fatigue_posture.body.statics import build_statics
from fatigue_posture.body.urdf import write_urdf
from fatigue_posture.cli import main
from fatigue_posture.io import file_mode, write_json
from fatigue_posture.optimize.endurance import build_problem
from fatigue_posture.optimize.solve import DEFAULT_STARTS, solve
from fatigue_posture.studies.load import experiment_from_dict, load_experiment
from fatigue_posture.studies.run import default_out_dir, run_experiment
from fatigue_posture.studies.spec import case_id, model_source, parameters_for, session_for_spec
from fatigue_posture.studies.table import read_table
from fatigue_posture.subject import scale_factors, scale_parameters
from fatigue_posture.task import Task

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.toml"))
PAPER_T = 52.29651315504585  # converged formulation, paper's case (tests/test_solve.py)


def write(tmp_path, text, name="exp.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def error_of(tmp_path, text) -> str:
    with pytest.raises(ValueError) as info:
        load_experiment(write(tmp_path, text))
    msg = str(info.value)
    assert "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_loads(path):
    exp = load_experiment(path)
    assert exp.name and exp.base["solver"]["formulation"] in ("converged", "paper")


def test_examples_exist():
    names = {p.name for p in EXAMPLES}
    assert {"reference.toml", "box_mass_sweep.toml", "reach_map.toml", "uncertainty.toml", "max_load.toml"} <= names


def test_empty_file_is_the_papers_task(tmp_path, params):
    exp = load_experiment(write(tmp_path, ""))
    assert exp.name == "exp"
    assert exp.task() == Task.from_params(params)
    assert exp.sweep is None and exp.uncertainty is None and exp.max_load is None


def test_reference_example_equals_defaults(params):
    exp = load_experiment(next(p for p in EXAMPLES if p.name == "reference.toml"))
    assert exp.task() == Task.from_params(params)


@pytest.mark.parametrize(
    "text, names",
    [
        ("colour = 1", ["colour", "valid keys in [top level]", "task", "sweep"]),
        ("[task]\nbox_mas_kg = 3", ["task.box_mas_kg", "unknown key", "box_mass_kg", "wrist_z_m"]),
        ("[fatigue.joints.elbow]\nF = 0.1", ["fatigue.joints.elbow.F", "F_per_s", "R_per_s"]),
        ("[fatigue.joints.wrist]\nF_per_s = 0.1", ["fatigue.joints.wrist", "elbow", "hip"]),
        ("[solver]\nmethod = 'x'", ["solver.method", "formulation", "starts", "seed"]),
        ("[subject]\nheight_m = 1.8", ["subject.height_m", "stature_m", "body_mass_kg"]),
        ("[sweep]\nmode = 'grid'\n[sweep.axes]\ntask.colour = [1, 2]", ["sweep.axes.task.colour", "task.box_mass_kg"]),
        ("[sweep]\nrepeat = 2\n[sweep.axes]\ntask.box_mass_kg = [1]", ["sweep.repeat", "mode", "axes", "cases"]),
        ("[uncertainty]\nsample = 3", ["uncertainty.sample", "samples", "cv_F"]),
        ("[max_load]\nendurance = 60", ["max_load.endurance", "required_endurance_s"]),
    ],
)
def test_unknown_keys_are_named_with_the_valid_ones(tmp_path, text, names):
    msg = error_of(tmp_path, text)
    assert msg.startswith("exp.toml: ")
    for n in names:
        assert n in msg, (n, msg)


@pytest.mark.parametrize(
    "text, names",
    [
        ("[task]\nbox_mass_kg = 'heavy'", ["task.box_mass_kg", "a number >= 0 and <= 1000 (kg)", "string 'heavy'"]),
        ("[task]\nbox_mass_kg = -1.0", ["task.box_mass_kg", ">= 0", "-1.0"]),
        ("[task]\nwrist_z_m = true", ["task.wrist_z_m", "a number (m)", "boolean"]),
        ("[solver]\nstarts = 1.5", ["solver.starts", "an integer >= 0"]),
        ("[solver]\nformulation = 'fast'", ["solver.formulation", '"converged"', '"paper"']),
        ("task = 3", ["task", "must be a table"]),
        ("[fatigue]\ninitial_state = { MR = 0.5, MA = 0.6, MF = 0.0 }", ["fatigue.initial_state", "must be 1"]),
        ("[fatigue]\ninitial_state = { MR = 0.0, MA = 1.0 }", ["fatigue.initial_state", "MF"]),
        ("[fatigue.joints.hip]\nF_per_s = 0.01", ["fatigue.joints.hip", "R_per_s", "Table 3"]),
        ("[fatigue]\nmodelled = ['elbow', 'hip']", ["fatigue.modelled", "hip", "[fatigue.joints.hip]"]),
        ("[fatigue.joints.knee]\nR_per_s = 0", ["fatigue.joints.knee.R_per_s", "> 0 (1/s)"]),
        ("[model]\nurdf = 'missing.urdf'", ["model.urdf", "file not found"]),
        ("[sweep.axes]\ntask.box_mass_kg = { start = 1, stop = 2 }", ["sweep.axes.task.box_mass_kg", "step", "num"]),
        ("[sweep.axes]\ntask.box_mass_kg = [5, -2]", ["sweep.axes.task.box_mass_kg[1]", ">= 0"]),
        ("[sweep]\nmode = 'list'\n[sweep.axes]\ntask.wrist_z_m = [0.3, 0.4]\ntask.wrist_y_m = [1.0]", ["equal length"]),
        ("[sweep.axes]\nfatigue.joints.hip.F_per_s = [0.01]", ["hip", "not a modelled fatigue joint"]),
        ("[task\nbox_mass_kg = 1", ["not valid TOML"]),
    ],
)
def test_wrong_types_and_values_are_named(tmp_path, text, names):
    msg = error_of(tmp_path, text)
    for n in names:
        assert n in msg, (n, msg)


def test_missing_file_is_one_line(tmp_path):
    with pytest.raises(ValueError, match="experiment file not found"):
        load_experiment(tmp_path / "nope.toml")


def test_fatigue_joints_hip_added_and_modelled_subset(tmp_path):
    exp = load_experiment(write(tmp_path, "[fatigue.joints.hip]\nF_per_s = 0.01\nR_per_s = 0.001\n"))
    assert list(exp.base["fatigue"]["joints"]) == ["spine", "shoulder", "elbow", "knee", "ankle", "hip"]
    assert exp.task().fatigue["hip"] == {"F": 0.01, "R": 0.001}
    exp = load_experiment(write(tmp_path, "[fatigue]\nmodelled = ['elbow', 'shoulder']\n[fatigue.joints.elbow]\nF_per_s = 0.02\n"))
    assert exp.task().fatigue == {"elbow": {"F": 0.02, "R": 0.00094}, "shoulder": {"F": 0.0182, "R": 0.00168}}


def test_relative_urdf_path_and_content_hashed_ids(tmp_path):
    sub = tmp_path / "models"
    sub.mkdir()
    shutil.copy(default_urdf_path(), sub / "copy.urdf")
    exp = load_experiment(write(tmp_path, "[model]\nurdf = 'models/copy.urdf'\n"))
    assert exp.base["model"]["urdf"] == str((sub / "copy.urdf").resolve())
    default = experiment_from_dict({"model": {"urdf": str(default_urdf_path())}})
    assert case_id(exp.base) == case_id(default.base)  # same content, other path: same case
    assert case_id(exp.base) != case_id(exp.case_spec({"task.box_mass_kg": 10.0}))
    urdf, params = model_source(exp.base)
    assert urdf == (sub / "copy.urdf").resolve() and params is not None
    assert session_for_spec(exp.base).model.urdf_path == (sub / "copy.urdf").resolve()
    assert model_source(default.base)[0] == default_urdf_path().resolve()


def test_subject_with_custom_urdf_is_rejected(tmp_path):
    shutil.copy(default_urdf_path(), tmp_path / "copy.urdf")
    msg = error_of(tmp_path, "[model]\nurdf = 'copy.urdf'\n[subject]\nstature_m = 1.9\n")
    assert "subject" in msg and "model.urdf" in msg


def test_apply_overrides_checks_paths_and_types():
    exp = experiment_from_dict({})
    spec = exp.case_spec({"task.box_mass_kg": 10, "fatigue.joints.elbow.F_per_s": 0.02})
    assert spec["task"]["box_mass_kg"] == 10.0 and spec["fatigue"]["joints"]["elbow"]["F_per_s"] == 0.02
    assert exp.base["task"]["box_mass_kg"] == 25.5  # the base is not modified
    with pytest.raises(ValueError, match="model.urdf: not a parameter that can be varied"):
        exp.case_spec({"model.urdf": "x"})
    with pytest.raises(ValueError, match="task.box_mass_kg: must be a number"):
        exp.case_spec({"task.box_mass_kg": "x"})


# --------------------------------------------------------------------------- scaling
def test_scale_parameters_rule(params):
    sp = scale_parameters(params, stature_m=1.90, body_mass_kg=100.0)
    s_l, s_m = 1.90 / params.stature, 100.0 / params.segment_mass_total
    assert sp.stature == pytest.approx(1.90, rel=1e-15)
    assert sp.segment_mass_total == pytest.approx(100.0, rel=1e-12)
    for name, seg in params.segments.items():
        new = sp.segments[name]
        assert new.length == pytest.approx(seg.length * s_l, rel=1e-15)
        assert new.mass == pytest.approx(seg.mass * s_m, rel=1e-15)
        assert new.com_dh == pytest.approx(tuple(c * s_l for c in seg.com_dh), rel=1e-15)
        assert new.inertia_dh == pytest.approx(tuple(i * s_m * s_l**2 for i in seg.inertia_dh), rel=1e-15)
    for old, new in zip(params.joints, sp.joints):
        assert new.dh_a == pytest.approx(old.dh_a * s_l, rel=1e-15)
        assert (new.lower, new.upper) == (old.lower, old.upper)
        factor = 1.0 if old.name.startswith("global") else s_m * s_l
        assert new.torque_upper == pytest.approx(old.torque_upper * factor, rel=1e-15)
    assert sp.foot.ball_z == pytest.approx(params.foot.ball_z * s_l) and sp.foot.heel_z == pytest.approx(params.foot.heel_z * s_l)
    weak = scale_parameters(params, 1.90, 100.0, strength_scaling="none")
    assert [j.torque_upper for j in weak.joints] == [j.torque_upper for j in params.joints]
    assert scale_parameters(params) is params
    with pytest.raises(ValueError, match="strength_scaling"):
        scale_parameters(params, 1.8, 80.0, strength_scaling="cube")


def test_scaled_urdf_exports_and_loads(params, tmp_path):
    sp = scale_parameters(params, stature_m=1.60, body_mass_kg=60.0)
    path = write_urdf(tmp_path / "subject.urdf", sp)
    model = load_model(path, sp)
    assert model.body_mass == pytest.approx(60.0, rel=1e-9)
    statics = build_statics(model)
    q = [0.0] * model.nq
    frames = statics.evaluate(q, 0.0).frames
    # q = 0: arms hang straight down from the shoulder; the wrist is (upper arm + forearm) below it
    arm = sp.segments["humerus"].length + sp.segments["radius_ulna"].length
    assert frames["shoulder"]["y"] - frames["wrist"]["y"] == pytest.approx(arm, abs=1e-12)


@pytest.mark.slow
def test_similar_subject_has_the_same_endurance(params, tmp_path):
    """Scaled subject, box mass × s_M at wrist × s_L: identical target loads, so identical T."""
    sp = scale_parameters(params, stature_m=1.90, body_mass_kg=100.0)
    f = scale_factors(params, 1.90, 100.0)
    model = load_model(write_urdf(tmp_path / "s.urdf", sp), sp)
    statics = build_statics(model)
    task = Task.from_params(sp, box_mass_kg=25.5 * f["mass"], wrist_z_m=0.4 * f["length"], wrist_y_m=1.05 * f["length"])
    r = solve(build_problem(model, statics), model, statics, task)
    assert r.success
    assert r.endurance_s == pytest.approx(PAPER_T, rel=1e-8)


# --------------------------------------------------------------------------- running
@pytest.mark.slow
def test_run_experiment_scaled_subject(tmp_path):
    path = write(tmp_path, 'name = "tall"\n[subject]\nstature_m = 1.85\nbody_mass_kg = 95.0\n[task]\nbox_mass_kg = 20.0\n')
    out = tmp_path / "out"
    outcome = run_experiment(load_experiment(path), out, progress=False)
    assert outcome.ok
    for name in ("experiment.json", "result.json", "summary.json", "subject.urdf", "subject_parameters.json"):
        assert (out / name).is_file(), name
    sub = json.loads((out / "subject_parameters.json").read_text())
    assert sub["factors"]["length"] == pytest.approx(1.85 / 1.763)
    model = load_model(out / "subject.urdf", parameters_for(load_experiment(path).base))
    assert model.body_mass == pytest.approx(95.0, rel=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["base_case"]["success"] and summary["base_case"]["endurance_s"] > 0


def run_cli(path, out, *options) -> int:
    """``fatigue-posture run PATH --out OUT [options]`` in this process; returns the exit code."""
    return main(["run", str(path), "--out", str(out), *map(str, options)])


@pytest.mark.slow
def test_run_experiment_cli_exit_codes(tmp_path, capsys):
    good = write(tmp_path, "[task]\nbox_mass_kg = 15.0\n", "good.toml")
    assert run_cli(good, tmp_path / "g") == 0
    out = capsys.readouterr()
    assert "base case: converged" in out.out and "wrote" in out.err  # results on stdout, logs on stderr
    assert "wrote" not in out.out
    heavy = write(tmp_path, "[task]\nbox_mass_kg = 60.0\n", "heavy.toml")
    assert run_cli(heavy, tmp_path / "h", "--quiet") == 1
    assert "too heavy" in capsys.readouterr().out  # the reason; "no feasible posture found" by local solves
    bad = write(tmp_path, "[task]\nbox_mass = 1\n", "bad.toml")
    assert run_cli(bad, tmp_path / "b", "--quiet") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "task.box_mass:" in err[0] and "box_mass_kg" in err[0] and "valid keys" in err[0]
    assert run_cli(tmp_path / "missing.toml", tmp_path / "m", "--quiet") == 2


def test_default_solver_is_the_global_search_without_extra_starts():
    exp = experiment_from_dict({})
    assert exp.base["solver"]["starts"] == DEFAULT_STARTS == 0  # as `fatigue-posture solve --starts`
    assert exp.base["solver"]["search"] == "global"
    assert experiment_from_dict({"solver": {"starts": 1}}).base["solver"]["starts"] == 1


@pytest.mark.parametrize("examples_with_solver", ["box_mass_sweep.toml", "reach_map.toml", "uncertainty.toml", "scaled_subject_with_hip.toml", "reference.toml"])
def test_examples_use_the_global_search(examples_with_solver):
    path = next(p for p in EXAMPLES if p.name == examples_with_solver)
    solver = load_experiment(path).base["solver"]
    assert solver["search"] == "global" and solver["starts"] == 0
    assert "global" in path.read_text() and "best of 4" not in path.read_text()


def test_write_json_leaves_nothing_when_the_write_fails(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    assert write_json(target, {"a": 1}) == target and json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
    # ordinary permissions (0666 minus the umask, as open() gives), not a temporary file's 0600
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask == file_mode()

    def broken_replace(self, other):
        raise OSError("rename failed")

    monkeypatch.setattr(Path, "replace", broken_replace)
    with pytest.raises(OSError, match="rename failed"):
        write_json(tmp_path / "new.json", {"b": 2})
    monkeypatch.undo()
    original_write = Path.write_text

    def partial_write(self, text, *a, **k):
        original_write(self, text[:3], *a, **k)
        raise OSError("disk full")

    monkeypatch.setattr(Path, "write_text", partial_write)
    with pytest.raises(OSError, match="disk full"):
        write_json(tmp_path / "other.json", {"c": 3})
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no target, no .NAME.tmp


def _must_not_solve(*args, **kwargs):
    raise AssertionError("the base case was solved before the scheduler was checked")


def _forbid_solving(monkeypatch):
    """Any solve of the run (base case, sweep cases in this process) fails the test."""
    import fatigue_posture.studies.run
    import fatigue_posture.studies.sweep

    monkeypatch.setattr(fatigue_posture.studies.run, "solve", _must_not_solve)
    monkeypatch.setattr(fatigue_posture.studies.sweep, "solve", _must_not_solve)


@pytest.mark.parametrize(
    "address, phrase",
    [
        ("tcp://127.0.0.1:1", "cannot connect to the Dask scheduler tcp://127.0.0.1:1"),
        ("127.0.0.1", "missing port"),
        ("foo://127.0.0.1:8786", "unknown protocol"),
    ],
)
def test_run_with_a_bad_scheduler_fails_fast_and_writes_nothing(tmp_path, capsys, monkeypatch, address, phrase):
    pytest.importorskip("distributed")
    import time

    _forbid_solving(monkeypatch)
    path = write(tmp_path, "[sweep.axes]\ntask.box_mass_kg = [10.0, 20.0]\n")
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert run_cli(path, out, "--quiet", "--scheduler", address) == 2
    assert time.perf_counter() - t0 < 60.0  # fails at once, not after a connect timeout (a hang bound, not a speed test)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and phrase in err[0] and "Traceback" not in err[0], err
    assert not out.exists()


def test_run_checks_the_files_scheduler_before_solving(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    _forbid_solving(monkeypatch)
    path = write(tmp_path, '[sweep]\nscheduler = "tcp://127.0.0.1:1"\n[sweep.axes]\ntask.box_mass_kg = [10.0]\n')
    assert run_cli(path, tmp_path / "out", "--quiet") == 2
    assert "cannot connect" in capsys.readouterr().err and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_run_on_a_dask_scheduler_address(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    path = write(tmp_path, "[sweep.axes]\ntask.box_mass_kg = [10.0, 20.0]\n[uncertainty]\nsamples = 2\n")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://", dashboard_address=None) as cluster:
        assert run_cli(path, tmp_path / "out", "--quiet", "--no-plots", "--scheduler", cluster.scheduler_address) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["sweep"]["executor"] == "dask" and summary["sweep"]["succeeded"] == 2
    assert summary["uncertainty"]["succeeded"] == 2 and summary["uncertainty"]["starts"] == DEFAULT_STARTS
    assert "is among the co-failing joints" in capsys.readouterr().out


def _die(case, save_dir=None):
    """Stands in for execute_case in a spawned worker: the worker process dies."""
    import os

    os._exit(3)


@pytest.mark.slow
def test_run_turns_a_broken_worker_pool_into_one_line(tmp_path, capsys, monkeypatch):
    from fatigue_posture.studies import sweep as sw

    monkeypatch.setattr(sw, "execute_case", _die)  # pickled by reference: the spawned workers import it from here
    path = write(tmp_path, "[sweep.axes]\ntask.box_mass_kg = [10.0, 20.0, 30.0]\n")
    assert run_cli(path, tmp_path / "out", "--quiet", "--workers", 2) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "worker process died" in err[0] and "run again to resume" in err[0], err
    assert (tmp_path / "out" / "sweep.csv").read_text().count("\n") == 1  # the header only: no case recorded as done


_PLAIN_SCRIPT = """import os

import fatigue_posture as fp

with open("ran.txt", "a") as f:  # once per run of this top level
    f.write("top level\\n")
outcome = fp.run_experiment("tiny.toml", out="out", workers=2, progress=False, plots=False)
print(outcome.ok, outcome.summary["sweep"]["executor"], outcome.summary["sweep"]["succeeded"], os.getpid())
"""


@pytest.mark.slow
def test_run_experiment_from_a_plain_script_without_a_main_guard(tmp_path):
    """Spawned workers used to re-run an unguarded script (which ran the experiment again, then died in multiprocessing's bootstrapping
    check): now they never import the caller's ``__main__``."""
    write(tmp_path, 'name = "tiny"\n[sweep]\nseed_neighbours = false\n[sweep.axes]\ntask.box_mass_kg = [10.0, 20.0]\n', "tiny.toml")
    (tmp_path / "plain.py").write_text(_PLAIN_SCRIPT, encoding="utf-8")
    proc = subprocess.run([sys.executable, "plain.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    *said, pid = proc.stdout.split()
    assert said == ["True", "processes", "2"], proc.stdout
    assert (tmp_path / "ran.txt").read_text(encoding="utf-8").splitlines() == ["top level"]
    rows = read_table(tmp_path / "out" / "sweep.csv")
    assert len(rows) == 2 and all(r["success"] and r["worker"].split(":")[1] != pid for r in rows)  # solved in the workers


def test_default_out_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert default_out_dir("some/dir/study.toml") == tmp_path / "results" / "study"


def test_task_from_spec_support_follows_the_subject(params):
    exp = experiment_from_dict({"subject": {"stature_m": 1.1 * params.stature}})
    assert exp.task().support == pytest.approx((1.1 * params.foot.heel_z, 1.1 * params.foot.toe_z))
    exp = experiment_from_dict({"subject": {"stature_m": 1.1 * params.stature}, "task": {"support_heel_z_m": -0.01, "support_toe_z_m": 0.1}})
    assert exp.task().support == (-0.01, 0.1)
    assert math.isclose(exp.task().lower_body_half_range, math.radians(15.0))


def test_main_hidden_blocks_may_overlap_and_restore_the_callers_main():
    """Overlapping blocks (two app lanes starting at once) put the caller's ``__main__`` back at the last exit; an absent one stays absent."""
    import types

    from fatigue_posture.interrupts import main_hidden

    main = sys.modules["__main__"]
    a, b = main_hidden(), main_hidden()
    a.__enter__()
    assert sys.modules["__main__"] is not main and not hasattr(sys.modules["__main__"], "__file__")
    b.__enter__()
    a.__exit__(None, None, None)
    assert sys.modules["__main__"] is not main  # b still spawning
    b.__exit__(None, None, None)
    assert sys.modules["__main__"] is main
    with main_hidden(on=False):
        assert sys.modules["__main__"] is main
    del sys.modules["__main__"]
    try:
        with main_hidden():
            assert isinstance(sys.modules["__main__"], types.ModuleType)
        assert "__main__" not in sys.modules
    finally:
        sys.modules["__main__"] = main
