"""The app's quick pool (fatigue_posture.app.lanes.Pool): worker processes answering as the Python API, a 422 before any
queue, a drag's older positions dropped unsolved, cancel, budgets, a dead worker, turns, a clean close.

No test depends on the machine's speed: each waits for a condition (a job has started, a gate file exists), the
deadline only turns a hang into a failure.
"""

from __future__ import annotations

import functools
import os
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest

import fatigue_posture as fp
from fatigue_posture.app import engine
from fatigue_posture.app.lanes import Pool, Superseded, TookTooLong, WorkerError, error_of, quick_job
from fatigue_posture.io import encode_json

from conftest import without_timings

DEADLINE_S = 900.0
WRISTS = [(0.4, 1.0), (0.35, 1.05), (0.5, 0.95), (0.3, 1.15)]


# ------------------------------------------------------------------ jobs the pool's processes run (module level: sent pickled)
def gated(gate: str, log: str, name: str, cancelled, *, obey: bool = True):
    """Write that ``name`` started, wait until the file ``gate`` exists (or, with ``obey``, until cancelled), write that it ended."""
    with open(log, "a") as f:
        f.write(f"start {name} {os.getpid()}\n")
    while not os.path.exists(gate):
        if obey and cancelled():
            raise engine.Cancelled()
        time.sleep(0.002)
    with open(log, "a") as f:
        f.write(f"end {name}\n")
    return name, os.getpid()


def _lines(log: Path) -> list[str]:
    return log.read_text().splitlines() if log.exists() else []


def _wait_started(log: Path, *names: str) -> None:
    t0 = time.perf_counter()
    while not all(any(line.startswith(f"start {n} ") for line in _lines(log)) for n in names):
        assert time.perf_counter() - t0 < DEADLINE_S, _lines(log)
        time.sleep(0.01)


@pytest.fixture
def files(tmp_path):
    """(the gate, the log, a job factory: ``job(name, **kw)``)."""
    gate, log = tmp_path / "gate", tmp_path / "log"
    return gate, log, lambda name, **kw: functools.partial(gated, str(gate), str(log), name, **kw)


@pytest.fixture
def pool():
    p = Pool("test", processes=1)
    yield p
    p.close()


# ------------------------------------------------------------------ the same answers
@pytest.mark.slow
def test_the_pool_answers_as_the_python_api():
    """Holds solved side by side in two worker processes: the JSON of fp.solve, and the page's drawing as made here."""
    from fatigue_posture.app.present import drawn

    pool = Pool("test", processes=2)
    try:
        jobs = [pool.submit(functools.partial(quick_job, "hold", {"box_mass_kg": 20, "wrist": list(w)}, True)) for w in WRISTS]
        for w, job in zip(WRISTS, jobs):
            c, view = job.future.result(DEADLINE_S)
            expected = fp.solve(20, w)
            assert c.result.endurance_s == expected.endurance_s
            assert without_timings(c.payload) == without_timings(encode_json(expected.to_dict()))
            assert view == drawn(engine.run("hold", {"box_mass_kg": 20, "wrist": list(w)}))
        assert len(pool.pids()) == 2
    finally:
        pool.close()


@pytest.mark.slow
def test_concurrent_api_clients_get_the_python_apis_answers(app_server):
    got: dict = {}

    def ask(w):
        with httpx.Client(base_url=app_server.url, timeout=DEADLINE_S) as c:
            got[w] = c.post("/api/solve", json={"box_mass_kg": 20, "wrist": list(w)})

    threads = [threading.Thread(target=ask, args=(w,)) for w in WRISTS]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for w in WRISTS:
        assert got[w].status_code == 200
        assert without_timings(got[w].json()) == without_timings(encode_json(fp.solve(20, w).to_dict()))


# ------------------------------------------------------------------ validation before any queue
def test_a_bad_request_is_answered_while_every_worker_is_busy(files):
    from starlette.testclient import TestClient

    from fatigue_posture.app.server import AppState, create_app

    gate, log, job = files
    state = AppState(Pool("quick", processes=2))
    try:
        blockers = [state.quick.submit(job(f"busy{k}")) for k in range(2)]
        queued = state.quick.submit(job("queued"))
        _wait_started(log, "busy0", "busy1")  # both workers are inside a job
        with TestClient(create_app(state)) as client:
            for body in ({"box_mass_kg": -3}, {"box_mas_kg": 20}, {"box_mass_kg": "heavy", "wrist": [0.4, 1.0]}):
                r = client.post("/api/solve", json=body)
                assert r.status_code == 422 and r.json()["field"] in ("box_mass_kg", "box_mas_kg"), r.text
            r = client.post("/app/run", json={"task": "hold", "request": {"box_mass_kg": 20, "wrist": "up"}})
            assert r.status_code == 422 and r.json()["field"] == "wrist"
            assert not any(b.future.done() for b in blockers) and not queued.future.done()  # answered while the pool was busy
            gate.touch()
            assert sorted(b.future.result(DEADLINE_S)[0] for b in blockers) == ["busy0", "busy1"]
            assert queued.future.result(DEADLINE_S)[0] == "queued"
    finally:
        gate.touch()
        state.close()


# ------------------------------------------------------------------ a drag: only the newest position is solved
def test_a_drags_queued_positions_are_dropped_and_only_the_newest_is_solved(pool, files):
    gate, log, job = files
    blocker = pool.submit(job("busy"), channel="other-page")
    _wait_started(log, "busy")
    drag = [pool.submit(job(f"pos{k}"), channel="page-run", seq=k) for k in range(1, 6)]
    for older in drag[:-1]:  # answered 409 at once, before the worker is free
        assert older.future.done()
        with pytest.raises(Superseded):
            older.future.result(0)
    assert not drag[-1].future.done()
    gate.touch()
    assert blocker.future.result(DEADLINE_S)[0] == "busy" and drag[-1].future.result(DEADLINE_S)[0] == "pos5"
    assert [line.split()[1] for line in _lines(log) if line.startswith("start")] == ["busy", "pos5"]  # pos1-4 never ran


def test_a_late_request_cannot_supersede_a_newer_one_on_the_pool(pool, files):
    gate, log, job = files
    gate.touch()
    newer = pool.submit(job("five"), channel="page", seq=5)
    older = pool.submit(job("three"), channel="page", seq=3)
    assert older.future.done()
    with pytest.raises(Superseded):
        older.future.result(0)
    assert newer.future.result(DEADLINE_S)[0] == "five"


@pytest.mark.slow
def test_a_drag_through_the_server_answers_its_newest_position(app_server):
    """The page's requests on one channel sent at once: the newest is answered (the Python API's answer), no older one after it."""
    results: dict = {}
    h = {"X-Channel": "test-pool-drag"}

    def send(k, w):
        with httpx.Client(base_url=app_server.url, timeout=DEADLINE_S) as c:
            results[k] = c.post("/app/run", json={"task": "hold", "request": {"box_mass_kg": 20, "wrist": list(w)}},
                                headers={**h, "X-Seq": str(k)})

    threads = [threading.Thread(target=send, args=(k, w)) for k, w in enumerate(WRISTS, start=1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    last = len(WRISTS)
    assert results[last].status_code == 200
    assert without_timings(results[last].json()["result"]) == without_timings(encode_json(fp.solve(20, WRISTS[-1]).to_dict()))
    assert all(results[k].status_code in (200, 409) for k in results)


# ------------------------------------------------------------------ cancel, budgets, a dead worker
def test_a_running_job_superseded_stops_and_its_worker_stays(pool, files):
    gate, log, job = files
    first = pool.submit(job("first"), channel="c")
    _wait_started(log, "first")
    pid = pool.pids()
    second = pool.submit(job("second"), channel="c")
    with pytest.raises(Superseded):  # stopped at its next progress check, before the gate opened
        first.future.result(DEADLINE_S)
    gate.touch()
    assert second.future.result(DEADLINE_S) == ("second", pid[0])  # the same process: its NLPs stay built
    assert "end first" not in _lines(log)


def test_a_job_over_its_budget_is_stopped_and_answered_503(pool, files):
    gate, log, job = files
    pool.budget_s = 0.2
    with pytest.raises(TookTooLong) as exc:
        pool.submit(job("endless")).future.result(DEADLINE_S)
    err = error_of(exc.value)
    assert err["status"] == 503 and "took longer than 0.2 s" in err["error"]


@pytest.mark.slow  # a worker process terminated and started again: about 1.3 s
def test_a_job_that_never_checks_has_its_process_terminated(pool, files):
    """Inside a solver call no progress check comes: past its budget and the grace, the process is terminated."""
    gate, log, job = files
    gate.touch()
    _, old = pool.submit(job("warm")).future.result(DEADLINE_S)  # the worker is up
    gate.unlink()
    pool.budget_s, pool.kill_after_s = 0.2, 0.2
    with pytest.raises(TookTooLong):
        pool.submit(job("stuck", obey=False)).future.result(DEADLINE_S)
    gate.touch()
    pool.budget_s = 60.0
    name, pid = pool.submit(job("next")).future.result(DEADLINE_S)
    assert name == "next" and pid != old  # a fresh process serves the next job


def test_a_worker_process_that_dies_fails_its_job_with_one_line(pool, files):
    gate, log, job = files
    doomed = pool.submit(job("doomed"))
    _wait_started(log, "doomed")
    os.kill(pool.pids()[0], signal.SIGKILL)  # killed from outside (out of memory, an operator)
    with pytest.raises(WorkerError) as exc:
        doomed.future.result(DEADLINE_S)
    err = error_of(exc.value)
    assert err["status"] == 500 and "worker process stopped" in err["error"] and "\n" not in err["error"]
    gate.touch()
    assert pool.submit(job("after")).future.result(DEADLINE_S)[0] == "after"


def test_an_error_in_the_worker_is_answered_as_it_was_raised(pool):
    job = pool.submit(functools.partial(quick_job, "simulate", {"joint": "nose", "target_load": 0.5}, False))
    with pytest.raises(WorkerError) as exc:
        job.future.result(DEADLINE_S)
    try:
        engine.run("simulate", {"joint": "nose", "target_load": 0.5})
    except Exception as here:  # noqa: BLE001
        assert error_of(exc.value) == error_of(here)
        assert error_of(here)["status"] == 422 and error_of(here)["field"] == "joint"
    else:
        pytest.fail("the simulation of joint 'nose' did not fail")


# ------------------------------------------------------------------ turns and close
def test_the_pool_takes_its_clients_in_turn(pool, files):
    """Three API jobs queued before one page's: the page waits for one of them, not all three."""
    gate, log, job = files
    busy = pool.submit(job("busy"), "other-page")
    _wait_started(log, "busy")
    jobs = [pool.submit(job(f"api{k}")) for k in range(3)] + [pool.submit(job("page"), "page")]
    gate.touch()
    for j in [busy, *jobs]:
        j.future.result(DEADLINE_S)
    assert [line.split()[1] for line in _lines(log) if line.startswith("start")] == ["busy", "api0", "page", "api1", "api2"]


def test_close_stops_the_worker_processes(files):
    import psutil

    gate, log, job = files
    gate.touch()
    pool = Pool("test", processes=2)
    pool.start()
    pids = pool.pids()
    assert len(pids) == 2
    assert pool.submit(job("one")).future.result(DEADLINE_S)[0] == "one"
    pool.close()
    for pid in pids:
        try:
            psutil.Process(pid).wait(DEADLINE_S)
        except psutil.NoSuchProcess:
            pass
        assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
