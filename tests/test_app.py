"""The app's JSON API and page endpoints (fatigue_posture.app): the CLI's answers, one-line 422s, lanes, exports."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
import threading
import time

import httpx
import pytest

import fatigue_posture as fp
from fatigue_posture.app.lanes import Lane, ProcessLane, Superseded
from fatigue_posture.app.requests import RequestError, case_spec, reach_grid
from fatigue_posture.io import encode_json

from conftest import without_timings

CASE = {"box_mass_kg": 20, "wrist": [0.4, 1.0]}

#: every wait in these tests is for a condition; this deadline (s) only turns a hang into a failure,
#: far above the normal case (a lift in the app: 15 s quiet, 130 s on a loaded machine)
DEADLINE_S = 900.0


@pytest.fixture(scope="module")
def client(app_server):
    with httpx.Client(base_url=app_server.url, timeout=DEADLINE_S) as c:
        yield c


def _cli_json(*args) -> object:
    proc = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", *args, "--json", "-", "-q"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


# ------------------------------------------------------------------ the CLI's answers
@pytest.mark.slow
def test_solve_answers_the_cli_json(client):
    r = client.post("/api/solve", json=CASE)
    assert r.status_code == 200
    got = r.json()
    assert got["success"] and got["endurance_s"] > 0
    cli = _cli_json("solve", "--box-mass-kg", "20", "--wrist", "0.4", "1.0")
    assert without_timings(got) == without_timings(cli)


@pytest.mark.slow
def test_max_load_and_simulate_answer_the_cli_json(client):
    got = client.post("/api/max-load", json={"required_endurance_s": 60, "wrist": [0.4, 1.05]}).json()
    cli = _cli_json("max-load", "--required-endurance-s", "60", "--wrist", "0.4", "1.05")
    assert without_timings(got) == without_timings(cli)
    assert got[0]["success"] and 20 < got[0]["box_mass_kg"] < 30
    sim = client.post("/api/simulate", json={"joint": "elbow", "target_load": 0.5}).json()
    cli = _cli_json("simulate", "--joint", "elbow", "--target-load", "0.5")
    assert sim == cli


def test_schedule_answers_like_the_python_api(client):
    got = client.post("/api/schedule", json={**CASE, "work_s": 20, "rest_s": 10}).json()
    want = encode_json(fp.schedule(fp.work_rest(20, 10), task=fp.paper_task(20, (0.4, 1.0))).to_dict())
    assert without_timings(got) == without_timings(want)
    assert got["success"] and got["cycles_completed"] >= 1


@pytest.mark.slow
def test_no_answer_is_a_200_with_the_solvers_sentence(client):
    r = client.post("/api/solve", json={"box_mass_kg": 20, "wrist": [2.0, 2.0]})
    assert r.status_code == 200
    got = r.json()
    assert got["success"] is False
    assert got["message"] == fp.solve(20, (2.0, 2.0)).message
    assert "out of reach" in got["message"]
    page = client.post("/app/run", json={"task": "hold", "request": {"box_mass_kg": 20, "wrist": [2.0, 2.0]}}).json()
    assert page["success"] is False and page["message"] == got["message"]
    assert page["view"]["scene"] is None and page["view"]["curves"] is None and page["exports"] == {}
    assert page["headline"].startswith("no answer:")


@pytest.mark.parametrize(
    "path, body, field, start",
    [
        ("/api/solve", {"box_mass_kg": -1}, "box_mass_kg", "box_mass_kg: "),
        ("/api/solve", {"box_mass_kg": "heavy"}, "box_mass_kg", "box_mass_kg: "),
        ("/api/solve", {"wrist": [0.4]}, "wrist", "wrist must be [z, y]"),
        ("/api/solve", {"wrist": [0.4, float("nan")]}, None, "the request body is not valid JSON"),
        ("/api/solve", {"box_mas_kg": 20}, "box_mas_kg", "unknown key 'box_mas_kg'"),
        ("/api/solve", {"subject": {"stature_m": -1}}, "subject.stature_m", "subject.stature_m: "),
        ("/api/solve", {"fatigue_model": "3cc", "r": 15}, "r", 'r: needs fatigue_model = "3cc-r"'),
        ("/api/solve", {"fatigue_model": "4cc"}, "fatigue_model", "fatigue_model: "),
        ("/api/solve", {"phases": 3}, "phases", 'phases: needs strategy = "switching"'),
        ("/api/solve", {"strategy": "switching", "phases": 99}, "phases", "phases: "),
        ("/api/max-load", {}, "required_endurance_s", "required_endurance_s (s) is required"),
        ("/api/max-load", {"required_endurance_s": -5}, "required_endurance_s", "required_endurance_s must be > 0 s"),
        ("/api/simulate", {"joint": "wrist", "target_load": 0.5}, "joint", "joint 'wrist' has no fatigue parameters"),
        ("/api/simulate", {"joint": "elbow", "target_load": 1.5}, "target_load", "target_load must be"),
        ("/api/schedule", {"work_s": 0}, "work_s", "work_s must be > 0 s"),
        ("/api/lift", {"pick": [0.35, 0.75]}, "box_mass_kg", "box_mass_kg (kg) is required"),
        ("/api/reach-map", {"grid": {"z": [0.1, 0.5, 0]}}, "grid", "grid.z must be"),
        ("/api/reach-map", {"grid": {"z": [0.1, 0.8, 100], "y": [0.5, 1.6, 100]}}, "grid", "grid has 10000 wrist positions"),
        ("/api/solve", {"fatigue_parameters": {"elbow": {"F_per_s": -1}}}, "fatigue_parameters",
         "fatigue_parameters.elbow.F_per_s: must be a number > 0"),
        ("/api/solve", {"box_mass_kg": 10**400}, "box_mass_kg", "box_mass_kg must be a finite number, got an integer of 401 digits"),
        ("/api/schedule", {"work_s": 10**400}, "work_s", "work_s must be a finite number"),
        ("/api/lift", {"box_mass_kg": 20, "cycle_s": 0.001}, "cycle_s", "cycle time 0.001 s is too short"),
        ("/api/lift", {"box_mass_kg": 20, "rest_s": 0.0001}, "rest_s", "rest time must be 0 or at least"),
    ],
)
@pytest.mark.slow
def test_bad_input_is_a_422_with_one_line_naming_the_key(client, path, body, field, start):
    content = json.dumps(body)  # Python writes NaN, which is not JSON: the server refuses it
    r = client.post(path, content=content, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    err = r.json()
    assert err["field"] == field
    assert err["error"].startswith(start), err["error"]
    assert "\n" not in err["error"] and "Traceback" not in err["error"]


def test_a_body_that_is_not_a_request_is_a_422(client):
    for content, start in ((b"[" * 100000, "the request body is nested too deeply"), (b"{\"box_mass_kg\": ", "the request body is not valid JSON"),
                           (b"[1, 2]", "the request must be a JSON object"), (b"\xff\xfe", "the request body is not valid JSON")):
        r = client.post("/api/solve", content=content, headers={"content-type": "application/json"})
        assert r.status_code == 422 and r.json()["error"].startswith(start), (content[:20], r.text[:200])


def test_the_request_keys_are_the_experiment_files_checks():
    # the same case as a [task] table: normalize_case's values, so a request and a file mean the same case
    spec = case_spec({"box_mass_kg": 12.5, "wrist": [0.3, 0.9], "fatigue_model": "3cc-r", "r": 7, "subject": {"stature_m": 1.8}})
    assert spec["task"]["box_mass_kg"] == 12.5 and (spec["task"]["wrist_z_m"], spec["task"]["wrist_y_m"]) == (0.3, 0.9)
    assert spec["fatigue"]["model"] == "3cc-r" and {v["r"] for v in spec["fatigue"]["joints"].values()} == {7.0}
    assert spec["subject"]["stature_m"] == 1.8
    with pytest.raises(RequestError) as e:
        case_spec({"box_mass_kg": 1e9})
    assert e.value.field == "box_mass_kg" and str(e.value).startswith("box_mass_kg: ")
    cells = reach_grid({"grid": {"z": [0.0, 0.2, 3], "y": [1.0, 1.0, 1]}})
    assert cells == [(0.0, 1.0), (0.1, 1.0), (0.2, 1.0)]


@pytest.mark.slow
def test_a_scaled_subject_holds_the_scaled_box_as_long(client):
    """Similarity (subject.py): H×s_L, M×s_M with the box × s_M at the wrist × s_L has the paper subject's endurance."""
    base = client.post("/api/solve", json=CASE).json()
    sL, sM = 1.1, 1.25
    scaled = client.post("/api/solve", json={"box_mass_kg": 20 * sM, "wrist": [0.4 * sL, 1.0 * sL],
                                             "subject": {"stature_m": 1.763 * sL, "body_mass_kg": 83.727 * sM}}).json()
    assert base["success"] and scaled["success"]
    assert scaled["endurance_s"] == pytest.approx(base["endurance_s"], rel=1e-5)
    other = client.post("/api/solve", json={**CASE, "subject": {"stature_m": 1.763 * sL, "body_mass_kg": 83.727 * sM}}).json()
    assert other["endurance_s"] > 1.05 * base["endurance_s"]  # a bigger, stronger subject with the same box


# ------------------------------------------------------------------ the page's endpoints
def test_page_answer_draws_the_result(client):
    page = client.post("/app/run", json={"task": "hold", "request": CASE}).json()
    assert page["success"] and page["kind"] == "hold"
    res, view = page["result"], page["view"]
    assert view["endurance_s"] == pytest.approx(res["endurance_s"])
    assert view["failing_joints"][0] == res["failing_joint"] and set(view["failing_joints"]) >= set(res["failing_joints"])
    pts = view["scene"]["points"]
    assert pts["wrist"] == pytest.approx([res["frames"]["wrist"]["z"], res["frames"]["wrist"]["y"]])
    assert view["scene"]["wrist_target"] == pytest.approx([0.4, 1.0])
    curves = view["curves"]["joints"]
    assert set(curves) == set(res["target_load"])
    first = res["failing_joint"]
    # at the endurance time the failing joint's RC has fallen to its TL (Eq. 16), and compartments stay in [0, 1]
    assert curves[first]["RC"][-1] == pytest.approx(curves[first]["TL"], abs=2e-3)
    assert all(0 <= v <= 1 for j in curves.values() for v in j["RC"])
    assert [a["endurance_s"] for a in view["alternatives"]] == [a["endurance_s"] for a in res["alternatives"]]


@pytest.mark.slow
def test_page_scene_and_exports(client):
    page = client.post("/app/run", json={"task": "hold", "request": CASE}).json()
    scene = client.post("/app/scene", json={"key": page["key"]}).json()
    cmds = [base64.b64decode(c) for c in scene["commands"]]
    assert len(cmds) > 10 and all(c[:1] in (b"\x83", b"\x84", b"\x85", b"\x86", b"\x82") for c in cmds)  # msgpack maps
    js = client.get(page["exports"]["json"])
    assert js.status_code == 200 and js.json() == page["result"]
    png = client.get(page["exports"]["png"])
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    svg = client.get(page["exports"]["svg"])
    assert svg.status_code == 200 and b"<svg" in svg.content[:2000]
    rep = client.get(page["exports"]["report"])
    assert rep.status_code == 200 and f"{page['result']['endurance_s']:.2f}" in rep.text
    missing = client.get("/app/export/0123456789abcdef0123/report.html")
    assert missing.status_code == 422 and "solve again" in missing.json()["error"]
    assert client.get(f"/app/export/{page['key']}/secrets.txt").status_code == 422


@pytest.mark.slow
def test_page_switching_and_work_rest(client):
    sw = client.post("/app/run", json={"task": "switching", "request": {**CASE, "phases": 2}}).json()
    assert sw["kind"] == "switching" and sw["success"], sw.get("error")
    assert sw["result"]["endurance_s"] >= sw["result"]["single_posture_endurance_s"]
    t = sw["view"]["curves"]["joints"][sw["result"]["failing_joint"]]["t"]
    assert t[-1] == pytest.approx(sw["result"]["endurance_s"], abs=1e-5)  # the curves carry 6 decimals
    wr = client.post("/app/run", json={"task": "workrest", "request": {**CASE, "work_s": 20, "rest_s": 10}}).json()
    assert wr["kind"] == "workrest" and wr["success"]
    assert wr["view"]["cycles_to_failure"] == wr["result"]["cycles_completed"]
    assert wr["view"]["scene"] is not None


def test_static_page_and_meshcat_script_are_served(client):
    page = client.get("/")
    assert page.status_code == 200 and "<canvas" in page.text
    js = client.get("/static/meshcat/main.min.js")
    assert js.status_code == 200 and b"MeshCat" in js.content[:2_000_000]
    assert client.get("/static/app/app.js").status_code == 200


# ------------------------------------------------------------------ the reach map
@pytest.mark.slow
def test_reach_map_cells_equal_single_solves_and_cancel_stops_it(client):
    grid = {"z": [0.2, 0.6, 3], "y": [0.8, 1.2, 2]}
    start = client.post("/api/reach-map", json={"box_mass_kg": 20, "grid": grid}).json()
    assert start["total"] == 6
    job = _wait_job(client, start["job"])
    assert job["state"] == "done" and job["done"] == 6
    for cell in job["cells"]:
        r = fp.solve(20, (cell["z"], cell["y"]))
        assert cell["success"] == r.success
        assert cell["endurance_s"] == pytest.approx(r.endurance_s, rel=1e-9)
    # a big map, cancelled: it stops and reports so; ?since= returns only the new cells
    big = client.post("/api/reach-map", json={"box_mass_kg": 20}).json()
    time.sleep(1.0)
    client.delete(f"/api/jobs/{big['job']}")
    after = client.get(f"/api/jobs/{big['job']}").json()
    assert after["state"] == "cancelled" and after["done"] < after["total"]
    time.sleep(1.0)
    assert client.get(f"/api/jobs/{big['job']}?since={after['done']}").json()["cells"] == []
    assert client.get("/api/jobs/999999").status_code == 422


def _wait_job(client, job_id, timeout_s=DEADLINE_S):
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["state"] != "running":
            return job
        time.sleep(0.2)
    pytest.fail(f"reach-map job {job_id} did not finish in {timeout_s} s")


# ------------------------------------------------------------------ lanes: newer requests cancel older ones
def test_a_newer_job_on_a_channel_supersedes_the_queued_ones():
    lane = Lane("test")
    gate = threading.Event()
    try:
        blocker = lane.submit(lambda cancelled: gate.wait(DEADLINE_S) and "first", channel="other")
        old = lane.submit(lambda cancelled: "old", channel="page")
        new = lane.submit(lambda cancelled: "new", channel="page")
        free = lane.submit(lambda cancelled: "no channel")
        gate.set()
        assert blocker.future.result(DEADLINE_S) == "first"
        with pytest.raises(Superseded):
            old.future.result(DEADLINE_S)
        assert new.future.result(DEADLINE_S) == "new" and free.future.result(DEADLINE_S) == "no channel"
    finally:
        lane.close()


def test_a_channel_is_ordered_by_the_pages_sequence_numbers():
    lane = Lane("test")
    try:
        newer = lane.submit(lambda cancelled: "five", channel="page", seq=5)
        older = lane.submit(lambda cancelled: "three", channel="page", seq=3)  # sent before 5, arrived after it
        assert older.future.done()  # refused at once, never run
        with pytest.raises(Superseded):
            older.future.result(0)
        assert newer.future.result(DEADLINE_S) == "five"
        assert lane.submit(lambda cancelled: "six", channel="page", seq=6).future.result(DEADLINE_S) == "six"
        assert lane.submit(lambda cancelled: "other page", channel="other", seq=1).future.result(DEADLINE_S) == "other page"
    finally:
        lane.close()


def test_a_job_superseded_after_its_last_check_is_not_the_answer():
    lane = Lane("test")
    started, release = threading.Event(), threading.Event()
    try:
        first = lane.submit(lambda cancelled: (started.set(), release.wait(DEADLINE_S), "stale")[-1], channel="c")
        started.wait(DEADLINE_S)
        second = lane.submit(lambda cancelled: "fresh", channel="c")
        release.set()
        with pytest.raises(Superseded):
            first.future.result(DEADLINE_S)
        assert second.future.result(DEADLINE_S) == "fresh"
    finally:
        lane.close()


def test_page_requests_older_than_the_channels_newest_are_409(client):
    h = {"X-Channel": "test-order"}
    first = client.post("/app/run", json={"task": "hold", "request": CASE}, headers={**h, "X-Seq": "7"})
    late = client.post("/app/run", json={"task": "hold", "request": CASE}, headers={**h, "X-Seq": "6"})
    assert first.status_code == 200 and late.status_code == 409 and late.json()["superseded"] is True


def test_a_running_job_stops_at_its_next_progress_check():
    from fatigue_posture.app.engine import Cancelled

    lane = Lane("test")
    started = threading.Event()

    def long(cancelled):
        started.set()
        for _ in range(1000):
            if cancelled():
                raise Cancelled()
            time.sleep(0.01)
        return "finished"

    try:
        first = lane.submit(long, channel="c")
        started.wait(DEADLINE_S)
        second = lane.submit(lambda cancelled: "second", channel="c")
        with pytest.raises(Superseded):
            first.future.result(DEADLINE_S)
        assert second.future.result(DEADLINE_S) == "second"
    finally:
        lane.close()


@pytest.mark.slow
def test_a_cancelled_lift_has_its_worker_process_terminated():
    lane = ProcessLane("lift")
    events = []
    done = threading.Event()
    try:
        job = lane.submit("lift", {"box_mass_kg": 15, "intervals": 6},
                          lambda kind, payload: (events.append(kind), done.set()), channel="page")
        time.sleep(3.0)  # inside the NLP build or the solve
        proc = lane._proc
        assert proc is not None and proc.is_alive()
        lane.cancel(job)
        assert done.wait(DEADLINE_S) and events == ["cancelled"]
        t0 = time.perf_counter()
        while proc.exitcode is None and time.perf_counter() - t0 < DEADLINE_S:  # (the lane reaps it: no second join here)
            time.sleep(0.1)
        assert proc.exitcode is not None  # a solver call cannot be interrupted: its process was
        # the lane serves the next job with a fresh worker
        got = threading.Event()
        box = {}
        lane.submit("simulate", {"joint": "elbow", "target_load": 0.5},
                    lambda kind, payload: (box.update(kind=kind, payload=payload), got.set()))
        assert got.wait(DEADLINE_S) and box["kind"] == "done"
        assert box["payload"]["payload"]["endurance_s"] == pytest.approx(
            fp.simulate("elbow", 0.5).endurance_s, rel=1e-12)
    finally:
        lane.close()


@pytest.mark.slow
def test_a_worker_process_that_dies_fails_its_jobs_with_one_line():
    import os
    import signal

    lane = ProcessLane("reach")
    got, box = threading.Event(), []
    try:
        lane.submit("reach_map", {"box_mass_kg": 20}, lambda kind, payload: (box.append((kind, payload)), got.set() if kind != "cell" else None))
        t0 = time.perf_counter()
        while not any(k == "cell" for k, _ in box):  # the worker is up and solving
            assert time.perf_counter() - t0 < DEADLINE_S
            time.sleep(0.1)
        os.kill(lane._proc.pid, signal.SIGKILL)  # killed from outside (out of memory, an operator)
        assert got.wait(DEADLINE_S)
        kind, payload = box[-1]
        assert kind == "error" and "worker process stopped" in payload["error"] and "\n" not in payload["error"]
        assert not lane._handlers and not lane._queued and not lane._channels  # nothing left behind
    finally:
        lane.close()


# ------------------------------------------------------------------ the command
@pytest.mark.slow
def test_app_command_rejects_a_busy_port_and_a_bad_one(app_server):
    port = app_server.url.rsplit(":", 1)[1]
    proc = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", port], capture_output=True, text=True, timeout=DEADLINE_S)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and f"cannot serve on 127.0.0.1:{port}" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", "70000"], capture_output=True, text=True, timeout=DEADLINE_S)
    assert proc.returncode == 2 and "--port must be in 1 … 65535" in proc.stderr


@pytest.mark.slow
def test_app_command_serves_until_interrupted():
    import os
    import signal

    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t0 = time.perf_counter()
        _wait_health(proc, port)
        r = httpx.post(f"http://127.0.0.1:{port}/api/simulate", json={"joint": "knee", "target_load": 0.3}, timeout=DEADLINE_S)
        assert r.status_code == 200
        job = httpx.post(f"http://127.0.0.1:{port}/api/reach-map", json={"box_mass_kg": 20}, timeout=DEADLINE_S).json()["job"]
        while httpx.get(f"http://127.0.0.1:{port}/api/jobs/{job}", timeout=DEADLINE_S).json()["done"] < 1:  # its worker is busy
            assert time.perf_counter() - t0 < DEADLINE_S
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in a terminal: the whole process group, workers included
        out, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode == 0, err
        assert f"http://localhost:{port}/" in out
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.slow
def test_app_command_stops_on_sigterm_with_143():
    import signal

    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        _wait_health(proc, port)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode == 143, err  # 128 + SIGTERM, as every command (README "Command line")
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_health(proc, port: int, timeout_s: float = DEADLINE_S) -> None:
    t0 = time.perf_counter()
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).json()["ok"]:
                return
        except httpx.HTTPError:
            pass
        assert proc.poll() is None and time.perf_counter() - t0 < timeout_s
        time.sleep(0.2)


@pytest.mark.slow
def test_page_lift_runs_in_its_worker_and_answers_as_the_library(client, lift_result):
    page = client.post("/app/run", json={"task": "lift", "request": {"box_mass_kg": 20}}).json()
    assert page["kind"] == "lift" and page["success"], page.get("error") or page.get("message")
    res = page["result"]
    assert res["inputs"]["intervals"] == 8  # the app's lift grid (the tests' one)
    assert res["cycles_to_failure"] == lift_result.cycles_to_failure
    for j, tau in lift_result.motion["tau"].items():
        assert max(abs(a - b) for a, b in zip(res["motion"]["tau"][j], tau)) < 1e-6, j  # N·m: the same motion
    view = page["view"]
    assert view["cycles_to_failure"] == lift_result.cycles_to_failure
    assert view["niosh"]["lifting_index"] == pytest.approx(lift_result.niosh["task"]["lifting_index"])
    curves = view["curves"]
    assert curves["x"] == "cycle" and curves["cycles"] == len(lift_result.cycles)
    rc = curves["joints"][lift_result.failing_joint]["RC"]
    assert all(b <= a + 1e-12 for a, b in zip(rc, rc[1:]))  # a lift without rest only tires
    assert view["scene"]["wrist_target"] == pytest.approx(list(lift_result.inputs["pick_m"]))
    report = client.get(page["exports"]["report"]).text
    assert "NIOSH" in report and f"{lift_result.niosh['task']['lifting_index']:.2f}" in report


_PLAIN_LANE_SCRIPT = """import threading

from fatigue_posture.app.lanes import ProcessLane

with open("ran.txt", "a") as f:  # once per run of this top level
    f.write("top level\\n")
lane = ProcessLane("lift")
got, box = threading.Event(), {}
lane.submit("simulate", {"joint": "elbow", "target_load": 0.5}, lambda kind, payload: (box.update(kind=kind), got.set()))
print(got.wait(300), box.get("kind"))
lane.close()
"""


@pytest.mark.slow
def test_a_process_lane_started_from_a_plain_script_without_a_main_guard(tmp_path):
    """The lane's spawned worker used to re-run an unguarded script (and die in multiprocessing's bootstrapping check)."""
    import subprocess
    import sys

    (tmp_path / "plain.py").write_text(_PLAIN_LANE_SCRIPT, encoding="utf-8")
    proc = subprocess.run([sys.executable, "plain.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.split() == ["True", "done"], proc.stdout + proc.stderr[-2000:]
    assert (tmp_path / "ran.txt").read_text(encoding="utf-8").splitlines() == ["top level"]
