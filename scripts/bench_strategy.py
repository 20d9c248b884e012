"""Benchmark: wall time of the switching strategy (``solve_strategy``) at the paper's case, per number of phases.

Prints, for K = 2, 4, 6 instantaneous switches and K = 2 with 1 s transitions,
the build time of the switching NLP (once per K, excluded from the solve
times), the median wall time of ``solve_strategy`` over repeated runs (the
posture pool, the pair scores, every NLP start and the exact re-checks; the
model is built once and the single-posture optimum solved once and given to
every run), the strategy's endurance and its gain over the single posture.
Usage: python scripts/bench_strategy.py [--repeats N] [--phases 2,4,6] [--no-transition] [--search-points N]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine  # noqa: E402

from fatigue_posture.optimize.session import session_for  # noqa: E402
from fatigue_posture.optimize.solve import solve  # noqa: E402
from fatigue_posture.optimize.strategy import solve_strategy  # noqa: E402
from fatigue_posture.task import Task  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration (default 3)")
    parser.add_argument("--phases", default="2,4,6", help="comma-separated K with instantaneous switches (default 2,4,6)")
    parser.add_argument("--no-transition", action="store_true", help="skip K = 2 with transition_s = 1")
    parser.add_argument("--search-points", type=int, default=4000, help="postures of the global grid (default 4000)")
    args = parser.parse_args(argv)
    try:
        phases = [int(k) for k in args.phases.split(",") if k.strip()]
    except ValueError:
        parser.error(f"--phases takes comma-separated integers, got {args.phases!r}")
    if args.repeats < 1 or any(not 1 <= k <= 12 for k in phases):
        parser.error("--repeats must be >= 1 and every K in --phases in 1 … 12")
    configs = [(k, 0.0) for k in phases] + ([] if args.no_transition else [(2, 1.0)])

    t0 = time.perf_counter()
    session = session_for()
    model, statics = session.model, session.statics
    task = Task.from_params(model.params)
    built_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    single = solve(session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model), model, statics, task,
                   grid_points=args.search_points)
    t_single = time.perf_counter() - t0
    if not single.success:
        print(f"the single posture has no answer: {single.message}", file=sys.stderr)
        return 1
    T1 = single.resimulated_endurance_s
    print(f"machine: {machine()}; median of {args.repeats} runs; search points {args.search_points}")
    print(f"model + statics {built_model:.2f} s; single posture (solve, incl. its NLP build) {t_single:.2f} s: T = {T1:.3f} s")
    print(f"{'K':>2} {'transition (s)':>14} {'NLP build (s)':>13} {'solve median (s)':>16} {'min-max (s)':>13}"
          f" {'endurance (s)':>13} {'gain (s)':>9} {'gain (%)':>8}  runs/converged")
    for K, trans in configs:
        t0 = time.perf_counter()
        session.switching_problem(task.fatigue_joints, task.fatigue_model, K, trans > 0).solver.function()  # the build, once per K
        build = time.perf_counter() - t0
        times, res = [], None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = solve_strategy(session, task, K, transition_s=trans, search_points=args.search_points, single=single)
            times.append(time.perf_counter() - t0)
        if not res.success:
            print(f"K = {K}, transition {trans:g} s: no answer: {res.message}", file=sys.stderr)
            return 1
        runs = res.solver.get("runs", [])
        print(f"{K:>2} {trans:>14g} {build:>13.2f} {statistics.median(times):>16.2f} {f'{min(times):.2f}-{max(times):.2f}':>13}"
              f" {res.endurance_s:>13.3f} {res.gain_s:>+9.3f} {res.gain_percent:>+8.2f}  {len(runs)}/{sum(r['success'] for r in runs)}",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
