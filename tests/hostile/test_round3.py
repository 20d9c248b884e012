"""Issue 26, the third hostile round: each example the campaign found is a case here, and each case checks its class's root.

Data loss (devices and FIFOs are written in place or refused, never replaced; a damaged table is refused at its line), silent
wrong answers (edited result files, unchecked Task fields), tracebacks (the Python API's arguments, a closed stdout, huge numbers),
hangs (inputs that are not regular files), resources (request bodies, subjects). Real 0.2.0 result files
(``tests/data/legacy-0.2.0``) are the inputs, so no case needs a solve of its own.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import stat
import sys
import threading
from pathlib import Path

import pytest

import fatigue_posture as fp
from fatigue_posture.cli import main
from fatigue_posture.errors import InputError
from fatigue_posture.studies.table import ResultsTable, read_table

DATA = Path(__file__).resolve().parents[1] / "data" / "legacy-0.2.0"
Q_OK = ["0", "0.9", "0", "0.5", "-0.7", "-1.0", "0", "0.2", "0.05", "0"]
HUGE = 10**400


def _one_line(capsys, code: int, expect: int) -> str:
    err = capsys.readouterr().err.strip()
    assert code == expect, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def _device(path: Path, major: int, minor: int) -> Path:
    """A character device like /dev/null (1, 3), /dev/zero (1, 5) or /dev/full (1, 7) at ``path`` (root only)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(major, minor))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc})")
    return path


def _still(path: Path, test) -> None:
    assert test(os.stat(path).st_mode), f"{path} was replaced by a regular file"


# ---------------------------------------------------------------- data loss: devices and FIFOs are never replaced
def test_json_onto_a_copy_of_dev_null_writes_through_it(tmp_path, capsys):
    null = _device(tmp_path / "null", 1, 3)
    assert main(["torques", "--q", *Q_OK, "--json", str(null), "-q"]) == 0
    _still(null, stat.S_ISCHR)


def test_json_onto_a_copy_of_dev_full_fails_in_one_line_and_leaves_the_device(tmp_path, capsys):
    full = _device(tmp_path / "full", 1, 7)
    err = _one_line(capsys, main(["torques", "--q", *Q_OK, "--json", str(full), "-q"]), 3)
    assert "No space left on device" in err
    _still(full, stat.S_ISCHR)
    assert [p.name for p in tmp_path.iterdir()] == ["full"]  # no temporary file left beside it


def test_a_page_onto_dev_full_is_refused_and_the_device_stays(tmp_path, capsys):
    full = _device(tmp_path / "full", 1, 7)
    _one_line(capsys, main(["show", str(DATA / "hold.json"), "--html", str(full), "--no-serve", "-q"]), 3)
    _still(full, stat.S_ISCHR)


def test_a_fifo_nobody_reads_is_refused_at_once(tmp_path, capsys):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    err = _one_line(capsys, main(["torques", "--q", *Q_OK, "--json", str(fifo), "-q"]), 2)
    assert "FIFO" in err
    _still(fifo, stat.S_ISFIFO)


def test_a_fifo_with_a_reader_gets_the_json(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    assert main(["torques", "--q", *Q_OK, "--json", str(fifo), "-q"]) == 0
    reader.join(60)
    assert json.loads(got[0])["box_mass_kg"] == 0.0
    _still(fifo, stat.S_ISFIFO)


def test_an_output_folder_with_a_fifo_in_it_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "fatigue.png")
    _one_line(capsys, main(["plot", str(DATA / "hold.json"), "--out", str(out), "-q"]), 2)
    _still(out / "fatigue.png", stat.S_ISFIFO)


def test_json_to_a_closed_stdout_is_one_line(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", None)
    err = _one_line(capsys, main(["simulate", "--joint", "elbow", "--target-load", "0.5", "--json", "-"]), 2)
    assert "standard output is closed" in err


# ---------------------------------------------------------------- data loss: a damaged table
def _damaged_table(tmp_path: Path) -> Path:
    lines = (DATA / "sweep.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    table = tmp_path / "sweep.csv"
    table.write_text(lines[0] + lines[1] + 'garbage,row,"unterminated\n' + "".join(lines[2:]), encoding="utf-8")
    return table


def test_a_broken_line_is_refused_with_its_number_and_nothing_is_appended(tmp_path):
    table = _damaged_table(tmp_path)
    before = table.read_bytes()
    header = before.decode().splitlines()[0].split(",")
    with pytest.raises(InputError, match=r"line 3 is not a whole row of the table \(unexpected end of data"):
        read_table(table)
    with pytest.raises(InputError, match=r"line 3 is not a whole row of the table \(unexpected end of data"), ResultsTable(table, header):
        pass
    assert table.read_bytes() == before


def test_a_short_row_is_refused_too(tmp_path):
    table = tmp_path / "sweep.csv"
    lines = (DATA / "sweep.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    table.write_text(lines[0] + "case_x,7\n" + "".join(lines[1:]), encoding="utf-8")
    with pytest.raises(InputError, match=r"line 2 is not a whole row of the table \(2 fields, the header has 43"):
        read_table(table)


# ---------------------------------------------------------------- silent wrong answers: edited result files
def _edited(tmp_path: Path, name: str, edit) -> Path:
    data = json.loads((DATA / name).read_text(encoding="utf-8"))
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data), encoding="utf-8")
    return path


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["frames"].__setitem__("wrist", {"z": 5.0, "y": 5.0}), "frames.wrist.z"),
    (lambda d: d["inputs"]["task"].__setitem__("box_mass", 25.5), "torques."),
    (lambda d: d["q"].__setitem__("elbow", d["q"]["elbow"] + 0.05), "torques."),
    (lambda d: d["com"].__setitem__("y", d["com"]["y"] + 0.01), "com.y"),
    (lambda d: d.__setitem__("zmp_z_m", d["zmp_z_m"] + 0.01), "zmp_z_m"),
])
def test_an_edited_hold_result_is_refused_naming_the_key(tmp_path, edit, key):
    with pytest.raises(InputError, match=re.escape(key)):
        fp.load_result(_edited(tmp_path, "hold.json", edit))


@pytest.mark.parametrize("field, value", [("mass_kg", 20.0), ("required_endurance_s", 120.0), ("required_endurance_s", 30.0)])
def test_an_edited_max_load_answer_is_refused(tmp_path, field, value):
    with pytest.raises(InputError, match=r"torques\.|required_endurance_s"):
        fp.load_result(_edited(tmp_path, "max_load.json", lambda d: d[0].__setitem__(field, value)))


def _scaled(block: dict, factor: float) -> None:
    for k, v in block.items():
        block[k] = [x * factor for x in v]


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["niosh"].__setitem__("lifting_index", 0.5), "niosh.lifting_index"),
    (lambda d: d["niosh"]["task"].__setitem__("lifting_index", 0.9), "niosh.task.lifting_index"),
    (lambda d: d.__setitem__("dynamics_residual_max", 1e-8), "dynamics_residual_max"),
    (lambda d: d["fine_check"].__setitem__("zmp_excess_m", 0.001), "fine_check.zmp_excess_m"),
    (lambda d: _scaled(d["motion"]["tau"], 1.01), "motion.tau."),
    (lambda d: d["inputs"].__setitem__("box_mass_kg", 8.0), "motion.tau."),
    (lambda d: d["nodes"]["carry"]["s"][3].__setitem__(0, d["nodes"]["carry"]["s"][3][0] + 0.01), "motion.q."),
    (lambda d: d["fatigue_loads"]["loads"]["elbow"].__setitem__(7, 0.01), "fatigue_loads.loads.elbow"),
    (lambda d: d["motion"]["ground_reaction"]["fy"].__setitem__(0, 1.0), "motion.ground_reaction.fy"),
])
def test_an_edited_lift_file_is_refused_naming_the_key(tmp_path, edit, key):
    """The motion, its re-check, the loads and the NIOSH figures are derived again from the nodes and the inputs."""
    with pytest.raises(InputError, match=re.escape(key)):
        fp.load_result(_edited(tmp_path, "lift.json", edit))


@pytest.mark.parametrize("name, edit, key", [
    ("strategy.json", lambda d: d["phases"][0]["q"].__setitem__("elbow", d["phases"][0]["q"]["elbow"] + 0.05), "phases[0]: torques."),
    ("strategy.json", lambda d: d["phases"][1]["segment_angles_rad"].__setitem__("trunk", 0.3), "phases[1]: segment_angles_rad.trunk"),
    ("schedule.json", lambda d: d["holds"][0]["q"].__setitem__("knee", d["holds"][0]["q"]["knee"] + 0.05), "holds[0]: torques."),
    ("schedule.json", lambda d: d["holds"][0].__setitem__("box_mass_kg", 20.0), "holds[0]: must hold its phase's box"),
    ("schedule.json", lambda d: d["holds"][0]["q"].pop("knee"), "holds[0]: q must give every joint"),
])
def test_an_edited_strategy_or_schedule_posture_is_refused(tmp_path, name, edit, key):
    with pytest.raises(InputError, match=re.escape(key)):
        fp.load_result(_edited(tmp_path, name, edit))


def test_the_unedited_files_still_load(tmp_path):
    assert fp.load_result(_edited(tmp_path, "hold.json", lambda d: None)).success
    assert fp.load_result(_edited(tmp_path, "max_load.json", lambda d: None))[0].success
    for name in ("lift.json", "strategy.json", "schedule.json"):
        assert fp.load_result(_edited(tmp_path, name, lambda d: None)).success, name


def test_repeated_alternatives_are_refused(tmp_path):
    def repeat(d):
        alt = {"endurance_s": d["endurance_time_s"], "failing_joints": d["co_failing_joints"], "label": "x", "q": d["q"]}
        d["alternatives"] = [copy.deepcopy(alt) for _ in range(3)]
    with pytest.raises(InputError, match=r"alternatives\[1\] repeats alternatives\[0\]"):
        fp.load_result(_edited(tmp_path, "hold.json", repeat))


# ---------------------------------------------------------------- silent wrong answers: every Task field checked
@pytest.mark.parametrize("override, fragment", [
    ({"lower_body_half_range": math.nan}, "lower_body_half_range"),
    ({"lower_body_half_range": -0.1}, "lower_body_half_range"),
    ({"lower_body_reference": {"hip": math.nan}}, "lower_body_reference"),
    ({"support": (-math.inf, math.inf)}, "support"),
    ({"support": (0.2, 0.1)}, "heel z < toe z"),
    ({"coupled_failure_tolerance": math.nan}, "coupled_failure_tolerance"),
    ({"initial_state": (math.nan, 1.0, 0.0)}, "initial state"),
    ({"L_D": math.inf}, "L_D and L_R"),
    ({"fatigue": {}}, "fatigue must map"),
])
def test_a_task_with_a_bad_field_is_refused_where_it_is_made(override, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        fp.paper_task(**override)


def test_a_nan_half_range_no_longer_solves():
    with pytest.raises(InputError, match="lower_body_half_range"):
        fp.solve(task=fp.paper_task(lower_body_half_range=float("nan")))


# ---------------------------------------------------------------- tracebacks: the Python API checks its arguments
@pytest.mark.parametrize("call, fragment", [
    (lambda: fp.solve(box_mass_kg=HUGE), "an integer of 401 digits"),
    (lambda: fp.solve(wrist=(HUGE, 1.0)), "an integer of 401 digits"),
    (lambda: fp.max_load(HUGE), "an integer of 401 digits"),
    (lambda: fp.simulate("elbow", HUGE), "an integer of 401 digits"),
    (lambda: fp.lift(HUGE), "an integer of 401 digits"),
    (lambda: fp.solve(task="x"), "task must be a Task"),
    (lambda: fp.max_load(60, task=3), "task must be a Task"),
    (lambda: fp.simulate("elbow", 0.5, task="x"), "task must be a Task"),
    (lambda: fp.solve(seeds=[[0.1, 0.2]]), "seeds[0] must be 10 finite numbers"),
    (lambda: fp.run_experiment(5), "experiment must be a path"),
    (lambda: fp.load_result(5), "named by a path"),
])
def test_a_bad_api_argument_is_one_input_error(call, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)) as exc:
        call()
    assert len(str(exc.value).splitlines()) == 1 and len(str(exc.value)) < 400


def test_run_experiment_takes_a_dict_of_tables(tmp_path):
    with pytest.raises(InputError, match="task.box_mass"):
        fp.run_experiment({"task": {"box_mass": 1}}, tmp_path / "out")  # checked as the file would be


# ---------------------------------------------------------------- hangs: inputs that are not regular files, sizes bounded
@pytest.mark.parametrize("argv", [["plot", "{input}", "--out", "{tmp}/o"], ["run", "{input}", "--out", "{tmp}/o"],
                                  ["show", "{input}", "--html", "{tmp}/p.html", "--no-serve"]])
def test_a_fifo_as_input_is_refused_at_once(tmp_path, capsys, argv):
    fifo = tmp_path / "in"
    os.mkfifo(fifo)
    args = [a.replace("{input}", str(fifo)).replace("{tmp}", str(tmp_path)) for a in argv]
    assert "FIFO" in _one_line(capsys, main([*args, "-q"]), 2)


def test_a_copy_of_dev_zero_as_input_is_refused(tmp_path, capsys):
    zero = _device(tmp_path / "zero", 1, 5)
    assert "character device" in _one_line(capsys, main(["plot", str(zero), "--out", str(tmp_path / "o"), "-q"]), 2)


def test_an_oversized_result_is_refused_before_it_is_read(tmp_path, capsys):
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:  # sparse: 65 MB that take no disk
        fh.truncate(65 * 2**20)
    assert "more than the 64 MB" in _one_line(capsys, main(["plot", str(big), "--out", str(tmp_path / "o"), "-q"]), 2)


# ---------------------------------------------------------------- resources: request bodies and subjects
def test_a_request_body_over_the_limit_gets_413_unread():
    pytest.importorskip("httpx")
    from starlette.testclient import TestClient

    from fatigue_posture.app.server import MAX_BODY_BYTES, create_app

    with TestClient(create_app()) as client:
        big = client.post("/api/solve", content=b"[" + b"0," * MAX_BODY_BYTES + b"0]", headers={"content-type": "application/json"})
        assert big.status_code == 413 and "over" in big.json()["error"]
        huge_subject = client.post("/api/solve", json={"subject": {"stature_m": 1e6}})
        assert huge_subject.status_code == 422 and "stature" in huge_subject.json()["error"]


@pytest.mark.parametrize("subject, fragment", [({"stature_m": 3.5}, "subject.stature_m"), ({"body_mass_kg": 400}, "subject.body_mass_kg"),
                                               ({"stature_m": 1e6}, "subject.stature_m")])
def test_a_subject_outside_the_declared_ranges_is_refused(tmp_path, subject, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        fp.run_experiment({"subject": subject}, tmp_path / "out")


def test_the_scaling_function_refuses_them_too():
    from fatigue_posture.subject import scale_parameters

    with pytest.raises(InputError, match=r"stature must be a number in \[1.4, 2.1\] m"):
        scale_parameters(stature_m=3.5)


@pytest.mark.slow
def test_a_fixed_number_of_cycles_all_held_is_not_shown_as_failing():
    """'cycles to failure 3, failing none' was shown for 3 cycles held; the view now says none failed and when it would."""
    pytest.importorskip("httpx")
    from starlette.testclient import TestClient

    from fatigue_posture.app.server import create_app

    with TestClient(create_app()) as client:
        body = {"box_mass_kg": 20, "wrist": [0.4, 1.0], "work_s": 20, "rest_s": 10, "cycles": 2}
        wr = client.post("/app/run", json={"task": "workrest", "request": body}).json()
    assert wr["success"] and wr["result"]["cycles_completed"] == 2 and not wr["result"]["failing_joint"]
    view = wr["view"]
    assert view["cycles_to_failure"] is None and view["cycles_completed"] == 2
    assert view["would_fail_in_cycle"] == wr["result"]["failure_cycle"] > 2


# ---------------------------------------------------------------- silent wrong answers: a URDF's own joint limits
def _urdf_with_elbow(tmp_path: Path, lower: str, upper: str) -> Path:
    from fatigue_posture.body.model import default_urdf_path

    text = default_urdf_path().read_text(encoding="utf-8")
    old = '<limit effort="120.6" velocity="10.0" lower="-2.617993877991" upper="0.0"/>'
    assert old in text
    path = tmp_path / "tight.urdf"
    path.write_text(text.replace(old, f'<limit effort="120.6" velocity="10.0" lower="{lower}" upper="{upper}"/>'), encoding="utf-8")
    return path


@pytest.mark.slow
def test_a_tighter_urdf_elbow_limit_is_honoured_and_reported(tmp_path):
    from fatigue_posture.body.model import load_model

    urdf = _urdf_with_elbow(tmp_path, "-2.617993877991", "-1.4")
    model = load_model(urdf)
    assert model.limits()[1][model.index("elbow")] == -1.4 and model.limit_sources()["elbow"] == {"lower": "table 4", "upper": "urdf"}
    r = fp.solve(box_mass_kg=20, urdf=urdf, search_points=1000)
    assert r.success and r.q["elbow"] <= -1.4 + 1e-6  # the untightened optimum bends the elbow to -1.26 rad
    assert r.inputs["urdf_limits"] == {"elbow": {"upper": -1.4}}
    assert "urdf_limits" not in fp.solve(box_mass_kg=20, search_points=1000).inputs  # the bundled URDF matches Table 4


@pytest.mark.parametrize("lower, upper, fragment", [("0.5", "-0.5", "lower must be <= upper"), ("nan", "0", "is not a valid float"),
                                                     ("0.5", "1.0", "leave nothing of its range")])
def test_inverted_or_impossible_urdf_limits_are_refused(tmp_path, lower, upper, fragment):
    from fatigue_posture.body.model import load_model

    with pytest.raises(InputError, match=re.escape(fragment)):
        load_model(_urdf_with_elbow(tmp_path, lower, upper))


def test_the_subject_urdf_cache_is_bounded(tmp_path, monkeypatch):
    """Every distinct subject left a 20 kB URDF in the temporary folder for ever; now the folder keeps the newest ones."""
    import time

    from fatigue_posture.studies import spec

    monkeypatch.setattr(spec.tempfile, "gettempdir", lambda: str(tmp_path))
    folder = tmp_path / "fatigue-posture-urdf"
    folder.mkdir()
    old = time.time() - 3600
    for k in range(spec.MAX_CACHED_URDFS + 10):  # stale entries of earlier runs, an hour old
        p = folder / f"subject_{k:020d}.urdf"
        p.write_text("x")
        os.utime(p, (old - k, old - k))
    from fatigue_posture.params import load_parameters
    from fatigue_posture.subject import scale_parameters

    path = spec._scaled_urdf_cache(scale_parameters(load_parameters(), stature_m=1.8), "a subject")
    left = sorted(folder.glob("subject_*.urdf"))
    assert path in left and len(left) == spec.MAX_CACHED_URDFS


# ---------------------------------------------------------------- hangs and tracebacks: signals
_NATIVE = """
import casadi as ca, signal, sys
signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))  # as the command line does (a Python handler, as for SIGINT)
from fatigue_posture.interrupts import exit_on_signal_in_native_code, native_call
x = ca.SX.sym("x")
long_native = ca.Function("f", [x], [ca.sin(x) + 0.5 * x]).fold(10**4).fold(10**5)  # 1e9 steps in C++, no Python callback
print("ready", flush=True)
with exit_on_signal_in_native_code(), native_call("testing"):
    long_native(0.1)
print("returned", flush=True)
"""


@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_inside_a_long_native_call_ends_the_command_at_once(sig, code):
    """Python's handlers cannot run until a native call returns (the lift's NLP build took 42 s to answer Ctrl-C): the watcher
    ends the process with one line. Without it this call would return after minutes and the message would differ."""
    import signal
    import subprocess

    proc = subprocess.Popen([sys.executable, "-c", _NATIVE], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    threading.Event().wait(0.3)
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    how = "interrupted" if sig == "SIGINT" else f"terminated by {sig}"
    assert err.strip() == f"fatigue-posture: {how} while testing; nothing was written"
    assert "returned" not in out


def test_the_guard_does_nothing_in_a_library():
    """Without the command line's opt-in (a notebook, a library) the block is the call itself: no watcher, no exit."""
    from fatigue_posture.interrupts import native_call

    before = threading.active_count()
    with native_call("testing"):
        assert threading.active_count() == before


def test_ctrl_c_on_the_app_during_a_lift_answers_503_without_a_traceback(tmp_path):
    import signal
    import socket
    import subprocess
    import urllib.error
    import urllib.request

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout is not None and "http://" in proc.stdout.readline()
        for _ in range(100):  # listening
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=5)
                break
            except urllib.error.URLError:
                threading.Event().wait(0.1)
        answer: dict = {}

        def post() -> None:
            req = urllib.request.Request(f"http://127.0.0.1:{port}/api/lift", data=b'{"box_mass_kg": 10, "intervals": 15, "replan": true}',
                                         headers={"content-type": "application/json"})
            try:
                answer.update(status=urllib.request.urlopen(req, timeout=60).status)
            except urllib.error.HTTPError as exc:
                answer.update(status=exc.code, body=json.loads(exc.read()))
            except OSError as exc:
                answer.update(error=repr(exc))

        client = threading.Thread(target=post)
        client.start()
        threading.Event().wait(1.5)  # the lift's worker is busy: a re-planned lift of up to 300 cycles takes minutes, not 2.5 s
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        client.join(60)
    finally:
        proc.kill()
    assert "Traceback" not in err and "Exception in ASGI" not in err, err
    assert answer == {"status": 503, "body": {"error": "the app is stopping: this request was not finished"}}


# ---------------------------------------------------------------- the app: budgets and turns
def test_a_job_over_the_lanes_budget_is_stopped_and_answered_503():
    from fatigue_posture.app.engine import Cancelled
    from fatigue_posture.app.lanes import Lane, TookTooLong, error_of

    lane = Lane("test")
    lane.budget_s = 0.2

    def endless(cancelled):
        while not cancelled():  # a solve checks at every progress step
            threading.Event().wait(0.01)
        raise Cancelled()

    with pytest.raises(TookTooLong) as exc:
        lane.submit(endless).future.result(timeout=30)
    err = error_of(exc.value)
    assert err["status"] == 503 and "took longer than 0.2 s" in err["error"]
    lane.close()


def test_the_quick_lane_takes_its_clients_in_turn():
    """Three API jobs queued before one page's: the page waits for one of them, not all three."""
    from fatigue_posture.app.lanes import Lane

    lane, order, gate = Lane("test"), [], threading.Event()
    first = lane.submit(lambda c: gate.wait(30), "other-page")
    jobs = [lane.submit(lambda c, k=k: order.append(f"api{k}")) for k in range(3)]
    jobs.append(lane.submit(lambda c: order.append("page"), "page"))
    gate.set()
    for j in [first, *jobs]:
        j.future.result(timeout=30)
    assert order == ["api0", "page", "api1", "api2"]
    lane.close()


def test_a_bad_request_is_answered_before_the_queue():
    """A 422 does not wait for the solve ahead of it on the quick lane."""
    from starlette.testclient import TestClient

    from fatigue_posture.app.lanes import Lane
    from fatigue_posture.app.server import AppState, create_app

    state = AppState(Lane("quick"))  # an in-process lane, so the test can block it with a local function (the pool: test_app_pool.py)
    gate = threading.Event()
    blocker = state.quick.submit(lambda c: gate.wait(60))
    with TestClient(create_app(state)) as client:
        r = client.post("/api/solve", json={"box_mass_kg": -3})
        assert r.status_code == 422 and "box" in r.json()["error"]
        assert not blocker.future.done()  # answered while the lane was still busy
    gate.set()


@pytest.mark.slow
def test_a_lift_over_its_budget_is_stopped_and_answered_503():
    from fatigue_posture.app.lanes import ProcessLane

    lane, answers, done = ProcessLane("lift"), [], threading.Event()
    lane.budget_s = 1.0
    # a re-planned lift runs for minutes: over its 1 s budget on any machine
    lane.submit("lift", {"box_mass_kg": 10, "intervals": 15, "replan": True},
                lambda kind, payload: (answers.append((kind, payload)), done.set()))
    assert done.wait(120)
    kind, payload = answers[0]
    assert kind == "error" and payload["status"] == 503 and "took longer than 1 s" in payload["error"]
    lane.close()


@pytest.mark.slow
def test_ctrl_c_during_a_lift_is_answered_at_once(tmp_path):
    """The campaign's case: SIGINT during the lift's NLP build was answered after 42 s (the build's length). The build now takes about a
    second, so the signal lands in the builds or the solves (both answer at once: interrupts.native_call); the answer is checked."""
    import signal
    import subprocess

    out = tmp_path / "lift.json"
    # re-planned up to 300 cycles: minutes of work, so the signal always arrives while it runs (building or solving)
    proc = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "lift", "--box-mass-kg", "15", "--replan", "--json", str(out)],
                            stderr=subprocess.PIPE, text=True, env=dict(os.environ, FATIGUE_POSTURE_CACHE_DIR="off"))
    assert proc.stderr is not None and proc.stderr.readline().startswith("solving the lift")
    threading.Event().wait(1.5)  # the static postures take about a second; then the builds (about 2 s, no cache) and the solves
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] in ("fatigue-posture: interrupted",
                                            "fatigue-posture: interrupted while building the lift problem; nothing was written")
    assert "Traceback" not in err and not out.exists()
