"""Benchmark: cases per second of one sweep, serial vs local processes vs Dask.

The same sweep (default: 40 box masses, 2–39 kg, the paper's wrist, the
global search per case as in the experiment files; ``--search local
--starts 1`` for the raw rate of one local solve)
runs three times into fresh tables: serially in this process, in 2 local
worker processes, and on a Dask ``LocalCluster`` of 2 worker processes (one
thread each). For each it prints the wall time including start-up (worker
spawn, imports, NLP build), the cases per second on that wall time, and the
steady-state rate after the first finished case; then it checks the three
tables agree (same case ids, same endurance within 1e-9 relative).
Usage: python scripts/bench_sweep.py [--cases N] [--search global|local] [--starts S] [--workers W] [--no-dask]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine  # noqa: E402

from fatigue_posture.optimize.solve import DEFAULT_STARTS  # noqa: E402
from fatigue_posture.studies import sweep as sw  # noqa: E402
from fatigue_posture.studies.load import experiment_from_dict  # noqa: E402


def _timed(run):
    t0 = time.perf_counter()
    stamps = []

    def progress(done, total, row):
        stamps.append(time.perf_counter() - t0)

    res = run(progress)
    wall = time.perf_counter() - t0
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 and stamps[-1] > stamps[0] else float("nan")
    return res, wall, steady, stamps[0] if stamps else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=40, help="box masses in the sweep (default 40)")
    parser.add_argument("--search", choices=("global", "local"), default="global", help="search per case (default global)")
    parser.add_argument("--starts", type=int, default=DEFAULT_STARTS, help=f"extra solver starts per case (default {DEFAULT_STARTS})")
    parser.add_argument("--workers", type=int, default=2, help="local / Dask worker processes (default 2)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask run")
    args = parser.parse_args(argv)
    exp = experiment_from_dict(
        {"name": "bench", "solver": {"search": args.search, "starts": args.starts}, "sweep": {"axes": {"task.box_mass_kg": {"start": 2.0, "stop": 39.0, "num": args.cases}}}}
    )
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    print(f"machine: {machine()}; sweep: {args.cases} box masses 2–39 kg, converged formulation, {args.search} search,"
          f" {args.starts} extra start(s) per case")
    print(f"{'executor':<28} {'wall (s)':>9} {'cases/s':>8} {'first row (s)':>14} {'steady cases/s':>15}")
    results = {}

    def report(name, res, wall, steady, first):
        results[name] = res
        print(f"{name:<28} {wall:>9.2f} {res.computed / wall:>8.1f} {first:>14.2f} {steady:>15.1f}", flush=True)

    res, wall, steady, first = _timed(lambda p: sw.run_sweep(exp, tmp / "serial", workers=1, progress=p, parquet=False))
    report("serial (this process)", res, wall, steady, first)
    res, wall, steady, first = _timed(lambda p: sw.run_sweep(exp, tmp / "processes", workers=args.workers, progress=p, parquet=False))
    report(f"local processes ({args.workers})", res, wall, steady, first)
    if not args.no_dask:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print('dask: not installed (pip install "fatigue-posture[dask]")')
        else:
            t0 = time.perf_counter()
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, Client(cluster) as client:
                up = time.perf_counter() - t0
                res, wall, steady, first = _timed(lambda p: sw.run_sweep(exp, tmp / "dask", scheduler=client, progress=p, parquet=False))
                report(f"dask LocalCluster ({args.workers} procs)", res, wall, steady, first)
                print(f"  (cluster start-up, not included above: {up:.2f} s)")
    base = {r["case_id"]: r["resimulated_endurance_s"] for r in results["serial (this process)"].rows}
    for name, res in results.items():
        other = {r["case_id"]: r["resimulated_endurance_s"] for r in res.rows}
        same = other.keys() == base.keys() and all(a == b or abs(a - b) <= 1e-9 * abs(a) for a, b in ((base[k], other[k]) for k in base))
        if not same:
            print(f"MISMATCH: {name} differs from the serial table", file=sys.stderr)
            return 1
    print(f"all {len(results)} tables agree ({len(base)} case ids, endurance within 1e-9 relative); tables in {tmp}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
