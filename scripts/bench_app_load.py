"""Benchmark: the app serving a room, 20 concurrent clients sending continuous holds.

The server is ``fatigue-posture app`` run as its own process (as a user starts it). Each client
(a thread with its own HTTP connection) sends ``POST /api/solve`` at a wrist position of its own
(no two requests of the run alike), waits for the answer and sends the next one. After a warm-up
(every worker's NLPs built), each run lasts ``--seconds``; printed per run and as the median over
``--repeats`` runs: the answers per second, the median and the 90th percentile of the time from a
request sent to its answer.

Usage: python scripts/bench_app_load.py [--clients N] [--seconds S] [--repeats N] [--port P]
"""

import argparse
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine  # noqa: E402

import httpx  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wrist(client: int, k: int) -> tuple[float, float]:
    """Client ``client``'s ``k``-th wrist position, m: a grid of 20 × 24 positions in reach, each client on its own column."""
    z = 0.30 + 0.25 * (client % 20) / 19 + 0.0001 * (k // 24)
    y = 0.90 + 0.25 * (k % 24) / 23
    return round(z, 5), round(y, 5)


def _serve(port: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "app", "--port", str(port), "-q"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        if proc.poll() is not None or time.perf_counter() - t0 > 120:
            proc.kill()
            raise SystemExit(f"the app did not start: {proc.stderr.read() if proc.stderr else ''}")
        time.sleep(0.2)


def _run(url: str, clients: int, seconds: float, offset: int) -> tuple[list[float], int, float]:
    """One run: (every answer's latency s, errors, the run's wall time s)."""
    latencies: list[float] = []
    errors = [0]
    lock = threading.Lock()
    start = threading.Barrier(clients + 1)
    end = [0.0]

    def client(i: int) -> None:
        with httpx.Client(base_url=url, timeout=600) as c:
            k = offset
            start.wait()
            while time.perf_counter() < end[0]:
                z, y = _wrist(i, k)
                k += 1
                t0 = time.perf_counter()
                r = c.post("/api/solve", json={"box_mass_kg": 20, "wrist": [z, y]})
                dt = time.perf_counter() - t0
                with lock:
                    if r.status_code == 200 and "endurance_s" in r.json():
                        latencies.append(dt)
                    else:
                        errors[0] += 1

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    t0 = time.perf_counter()
    end[0] = t0 + seconds
    start.wait()
    for t in threads:
        t.join()
    return latencies, errors[0], time.perf_counter() - t0


def _p90(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=10)[-1] if len(xs) > 1 else xs[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=20, help="concurrent clients (default 20)")
    parser.add_argument("--seconds", type=float, default=20.0, help="length of a run, s (default 20)")
    parser.add_argument("--repeats", type=int, default=3, help="runs (default 3)")
    parser.add_argument("--port", type=int, default=0, help="the port of an app already running (default: start one)")
    args = parser.parse_args(argv)
    print(f"machine: {machine()}; load average {os.getloadavg()[0]:.2f} (other work on the machine slows every figure)")
    proc = None if args.port else _serve(port := _free_port())
    url = f"http://127.0.0.1:{args.port or port}"
    try:
        _run(url, args.clients, 5.0, 10_000)  # warm-up: every worker's NLPs built
        rates, medians, p90s = [], [], []
        for k in range(args.repeats):
            lat, errors, wall = _run(url, args.clients, args.seconds, 100 * k)
            rates.append(len(lat) / wall)
            medians.append(statistics.median(lat))
            p90s.append(_p90(lat))
            print(f"run {k + 1}: {len(lat)} answers in {wall:.1f} s, {rates[-1]:.1f} per s; median {medians[-1]:.2f} s,"
                  f" p90 {p90s[-1]:.2f} s; {errors} errors")
        print(f"{args.clients} clients, continuous holds (POST /api/solve), median of {args.repeats} runs: "
              f"{statistics.median(rates):.1f} solves/s, median {statistics.median(medians):.2f} s, p90 {statistics.median(p90s):.2f} s")
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(60)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
