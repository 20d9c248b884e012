"""Sweeps: declaration, stable case ids, the results table, resume after a real kill, serial = processes = Dask."""

import math
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fatigue_posture.io import file_mode
from fatigue_posture.studies import sweep as sw
from fatigue_posture.studies.engine import connect_scheduler, progress_bar
from fatigue_posture.studies.load import experiment_from_dict, load_experiment
from fatigue_posture.studies.table import ResultsTable, read_table

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def small_experiment(n=6, **extra):
    raw = {"name": "small", "sweep": {"axes": {"task": {"box_mass_kg": {"start": 10.0, "stop": 42.0, "num": n}}}}}
    raw.update(extra)
    return experiment_from_dict(raw)


def by_id(rows):
    return {r["case_id"]: r for r in rows}


def assert_same_table(a, b, rel=1e-9):
    ra, rb = by_id(a), by_id(b)
    assert ra.keys() == rb.keys()
    for k, r in ra.items():
        s = rb[k]
        assert r["success"] == s["success"] and r["failing_joint"] == s["failing_joint"], (r, s)
        for col in ("endurance_s", "resimulated_endurance_s"):
            x, y = r[col], s[col]
            assert x == y or abs(x - y) <= rel * abs(x), (col, x, y)


# --------------------------------------------------------------------------- declaration
def test_axes_ranges_and_arrays():
    exp = experiment_from_dict({"sweep": {"axes": {"task": {"box_mass_kg": {"start": 5.0, "stop": 40.0, "step": 2.5}}}}})
    values = exp.sweep["axes"]["task.box_mass_kg"]
    assert values[0] == 5.0 and values[-1] == 40.0 and len(values) == 15 and values[1] == 7.5
    exp = experiment_from_dict({"sweep": {"axes": {"task.wrist_z_m": {"start": 0.1, "stop": 0.3, "step": 0.1}}}})
    assert exp.sweep["axes"]["task.wrist_z_m"] == [0.1, 0.2, 0.3]  # no 0.30000000000000004
    exp = experiment_from_dict({"sweep": {"axes": {"subject": {"stature_m": {"start": 1.6, "stop": 1.9, "num": 4}}}}})
    assert exp.sweep["axes"]["subject.stature_m"] == [1.6, 1.7, 1.8, 1.9]


def test_grid_is_a_cartesian_product_in_declaration_order():
    exp = experiment_from_dict(
        {"sweep": {"mode": "grid", "axes": {"task": {"wrist_z_m": [0.3, 0.4], "wrist_y_m": [1.0, 1.1, 1.2]}}, "cases": [{"task": {"box_mass_kg": 5.0}}]}}
    )
    cases = sw.plan_cases(exp)
    assert len(cases) == 7
    assert [c["values"] for c in cases[:3]] == [{"task.wrist_z_m": 0.3, "task.wrist_y_m": y} for y in (1.0, 1.1, 1.2)]
    assert cases[-1]["values"] == {"task.box_mass_kg": 5.0}
    assert [c["index"] for c in cases] == list(range(7))


def test_list_mode_zips_axes():
    exp = experiment_from_dict(
        {"sweep": {"mode": "list", "axes": {"subject.stature_m": [1.6, 1.8], "subject.body_mass_kg": [60.0, 80.0]}}}
    )
    cases = sw.plan_cases(exp)
    assert [c["values"] for c in cases] == [
        {"subject.stature_m": 1.6, "subject.body_mass_kg": 60.0},
        {"subject.stature_m": 1.8, "subject.body_mass_kg": 80.0},
    ]
    assert cases[0]["spec"]["subject"]["stature_m"] == 1.6


def test_case_ids_are_stable_and_depend_on_every_input():
    a, b = sw.plan_cases(small_experiment()), sw.plan_cases(small_experiment())
    assert [c["id"] for c in a] == [c["id"] for c in b]
    assert len({c["id"] for c in a}) == len(a)
    other = sw.plan_cases(small_experiment(task={"wrist_z_m": 0.35}))
    assert not {c["id"] for c in a} & {c["id"] for c in other}
    dup = experiment_from_dict({"sweep": {"axes": {"task.box_mass_kg": [5.0, 5.0, 6.0]}}})
    assert len(sw.plan_cases(dup)) == 2  # the same case once


def test_table_columns():
    exp = small_experiment()
    cols = sw.table_columns(sw.plan_cases(exp), exp)
    assert cols[:4] == ["case_id", "case_index", "experiment_id", "task.box_mass_kg"]
    for c in ("success", "message", "endurance_s", "resimulated_endurance_s", "failing_joint", "TL_elbow", "T_elbow", "q_spine", "wall_time_s", "inputs"):
        assert c in cols
    # angles in rad (q_<joint>) with a degree column beside each revolute joint; translations (m) have none
    assert cols[cols.index("q_spine") + 1] == "q_spine_deg"
    assert "q_global_forward" in cols and "q_global_forward_deg" not in cols


# --------------------------------------------------------------------------- the table
def test_results_table_drops_a_partial_last_line_and_checks_the_header(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, ["case_id", "x"]) as t:
        t.append({"case_id": "a", "x": 1.0})
        t.append({"case_id": "b", "x": "two, with comma"})
    with open(path, "ab") as fh:
        fh.write(b"c,3.0")  # a killed writer: no newline
    with ResultsTable(path, ["case_id", "x"]) as t:
        assert t.dropped_partial and set(t.done) == {"a", "b"}
        t.append({"case_id": "c", "x": 3.5})
    rows = read_table(path)
    assert [r["case_id"] for r in rows] == ["a", "b", "c"] and rows[1]["x"] == "two, with comma" and rows[2]["x"] == 3.5
    with pytest.raises(ValueError, match="another sweep"):
        ResultsTable(path, ["case_id", "y"]).open()


def test_results_table_is_locked_while_open(tmp_path):
    path = tmp_path / "t.csv"
    with ResultsTable(path, ["case_id"]):
        with pytest.raises(ValueError, match="locked"):
            ResultsTable(path, ["case_id"]).open()
    with ResultsTable(path, ["case_id"]):  # released on close
        pass


# --------------------------------------------------------------------------- running
@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    exp = small_experiment()
    out = tmp_path_factory.mktemp("serial")
    return exp, sw.run_sweep(exp, out, workers=1, progress=False)


@pytest.mark.slow
def test_serial_sweep_records_infeasible_cases_and_goes_on(serial_run):
    exp, res = serial_run
    assert res.total == 6 and res.computed == 6 and res.skipped == 0 and res.executor == "serial"
    rows = res.rows
    assert [r["task.box_mass_kg"] for r in rows] == exp.sweep["axes"]["task.box_mass_kg"]
    last = rows[-1]  # 42 kg: no start finds a feasible posture (a local verdict); the reason is recorded
    assert last["success"] is False and "too heavy" in last["message"]
    ok = [r for r in rows if r["success"]]
    assert len(ok) == 5 and res.failed == 1
    T = [r["resimulated_endurance_s"] for r in ok]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(T, T[1:]))
    assert all(0 < r["TL_elbow"] <= 1 for r in ok) and all(r["wall_time_s"] > 0 for r in rows)
    for r in ok:
        for j in ("spine", "shoulder", "elbow", "knee", "ankle"):
            assert r[f"q_{j}_deg"] == pytest.approx(math.degrees(r[f"q_{j}"]), rel=1e-12, abs=1e-12)


@pytest.mark.slow
def test_resume_computes_nothing_twice(serial_run, tmp_path):
    exp, res = serial_run
    again = sw.run_sweep(exp, res.table.parent, workers=1, progress=False)
    assert again.computed == 0 and again.skipped == 6
    assert_same_table(res.rows, again.rows, rel=0.0)


@pytest.mark.slow
def test_parquet_matches_csv(serial_run):
    pa = pytest.importorskip("pyarrow.parquet")
    _, res = serial_run
    assert res.parquet is not None and res.parquet.is_file()
    table = pa.read_table(res.parquet).to_pylist()
    assert [r["case_id"] for r in table] == [r["case_id"] for r in res.rows]
    assert [r["endurance_s"] for r in table] == [r["endurance_s"] for r in res.rows]
    assert table[-1]["success"] is False
    # ordinary permissions (0666 minus the umask), as for any file the package writes
    assert stat.S_IMODE(res.parquet.stat().st_mode) == file_mode() == stat.S_IMODE(res.table.stat().st_mode)


@pytest.mark.slow
def test_local_processes_give_the_same_table(serial_run, tmp_path):
    exp, res = serial_run
    par = sw.run_sweep(exp, tmp_path, workers=2, progress=False)
    assert par.executor == "processes" and par.computed == 6
    assert len({r["worker"] for r in par.rows}) >= 1 and all(r["worker"].split(":")[1] != str(os.getpid()) for r in par.rows)
    assert_same_table(res.rows, par.rows)


@pytest.mark.slow
def test_dask_worker_processes_give_the_same_table(serial_run, tmp_path):
    """A LocalCluster of real worker processes (the distributed path: pickling, worker-side NLP cache)."""
    distributed = pytest.importorskip("distributed")
    exp, res = serial_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dsk = sw.run_sweep(exp, tmp_path / "by_address", scheduler=cluster.scheduler_address, progress=False)
        with distributed.Client(cluster) as client:
            worker_pids = set(client.run(os.getpid).values())
            dsk2 = sw.run_sweep(exp, tmp_path / "by_client", scheduler=client, progress=False)
    assert dsk.executor == "dask" and dsk.computed == 6
    pids = {int(r["worker"].rsplit(":", 1)[1]) for r in dsk.rows + dsk2.rows}
    assert pids <= worker_pids and os.getpid() not in pids  # every case ran in a worker process
    assert_same_table(res.rows, dsk.rows)
    assert_same_table(res.rows, dsk2.rows)


@pytest.mark.slow
def test_dask_scheduler_without_workers_is_refused(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://", dashboard_address=None) as cluster:
        with pytest.raises(ValueError, match="has no workers"):
            connect_scheduler(cluster.scheduler_address, timeout_s=1.0)


def _raise_in_worker(case, save_dir=None):
    raise MemoryError("worker out of memory")


def test_a_failing_dask_task_stops_the_run_with_a_runtime_error(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    exp = small_experiment(n=2)
    monkeypatch.setattr(sw, "execute_case", _raise_in_worker)  # threads: the patched function runs
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://", dashboard_address=None) as cluster:
        with pytest.raises(RuntimeError, match="Dask cluster failed.*MemoryError.*run again to resume"):
            sw.run_sweep(exp, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert read_table(tmp_path / "sweep.csv") == []  # nothing recorded as done


def test_invalid_case_is_recorded_and_the_sweep_goes_on(tmp_path):
    exp = experiment_from_dict({"sweep": {"axes": {"task.lower_body_reference_deg.knee": [4.183, -60.0]}}})
    res = sw.run_sweep(exp, tmp_path, workers=1, progress=False)
    good, bad = res.rows
    assert good["success"]
    # the package's bad-input error (fatigue_posture.errors.InputError, a ValueError) is named in the message
    assert not bad["success"] and bad["message"].startswith("invalid case: InputError") and "knee" in bad["message"]


def test_progress_line(capsys):
    p = progress_bar(4, skipped=1, label="sweep")
    for k in (2, 3, 4):
        p(k, 4, {"success": k != 3})
    p.close()
    out = capsys.readouterr()
    err = out.err
    assert out.out == ""  # progress is never on stdout
    # resumed count, done/total, failed count, rate and the [elapsed<remaining] ETA of the tqdm bar
    assert "sweep (resumed: 1 done)" in err and "4/4" in err and "failed=1" in err and "case/s" in err, err
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d", err), err


# --------------------------------------------------------------------------- a real kill
def _rows_in(path: Path) -> int:
    if not path.is_file():
        return 0
    return max(0, path.read_bytes().count(b"\n") - 1)


def _cli(*args) -> list[str]:
    """The console entry point as a user runs it (``fatigue-posture run …``)."""
    return [sys.executable, "-m", "fatigue_posture.cli", "run", *map(str, args)]


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.slow
def test_killed_sweep_resumes_without_losing_or_repeating_cases(tmp_path, workers):
    """`fatigue-posture run` the 50-case example, SIGKILL it half-way, run it again, check the table."""
    example = EXAMPLES / "box_mass_sweep.toml"
    out = tmp_path / "out"
    table = out / "sweep.csv"
    cmd = _cli(example, "--out", out, "--workers", workers, "--quiet", "--no-plots")
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _rows_in(table) < 12 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read().decode()[-2000:]}"
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its worker processes
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stderr.close()
    before = read_table(table)
    assert 12 <= len(before) < 50
    done_before = {r["case_id"] for r in before}

    again = subprocess.Popen(_cli(example, "--out", out, "--workers", 1, "--quiet", "--no-plots"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stdout, stderr = again.communicate(timeout=600)
    assert again.returncode == 0, stderr
    assert f"sweep: 50 cases ({50 - len(before)} computed, {len(before)} already done)" in stdout, stdout
    exp = load_experiment(example)
    lines = table.read_text().splitlines()
    assert len(lines) == 51  # header + one line per case: nothing lost, nothing twice
    rows = read_table(table)
    ids = [r["case_id"] for r in rows]
    assert len(ids) == len(set(ids)) == 50
    assert set(ids) == {c["id"] for c in sw.plan_cases(exp)}
    mine = [r for r in rows if r["worker"].endswith(f":{again.pid}")]  # serial: computed in the resuming process
    assert {r["case_id"] for r in mine} == set(ids) - done_before

    rows = sorted(rows, key=lambda r: r["task.box_mass_kg"])
    ok = [r for r in rows if r["success"]]
    T = [r["resimulated_endurance_s"] for r in ok]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(T, T[1:])), "endurance must not increase with the box mass"
    heavy = [r for r in rows if not r["success"]]
    # no start found a feasible posture for the heaviest boxes; the recorded reason names the strength limit
    assert heavy and all(r["success"] is False and r["task.box_mass_kg"] > 39.0 and "too heavy" in r["message"] for r in heavy)
