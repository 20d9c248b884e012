"""Benchmark: wall time of solving the paper's case, per formulation.

Prints the median over repeated solves (one start each, the paper's initial
guess for the converged formulation; for the paper formulation the first
of starts 1, 2, … that converges, as ``solve`` draws them) next to the paper's 5.04 s CPU for 64 SNOPT
major iterations. NLPs are built once; the build time is printed separately.
Usage: python scripts/bench_solve.py [--repeats N]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine  # noqa: E402

from fatigue_posture.body.model import load_model  # noqa: E402
from fatigue_posture.optimize.endurance import build_problem  # noqa: E402
from fatigue_posture.task import Task  # noqa: E402
from fatigue_posture.optimize.solve import initial_guess  # noqa: E402
from fatigue_posture.body.statics import build_statics  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="solves per formulation (default 7, at least 5)")
    args = parser.parse_args(argv)
    model = load_model()
    statics = build_statics(model)
    task = Task.from_params(model.params)
    paper_cpu = model.params.paper_results["cpu_time_s"]
    print(f"machine: {machine()}; median of {args.repeats} solves; paper: {paper_cpu} s CPU (SNOPT, i9-11900H)")
    print(f"{'formulation':<12} {'build (s)':>10} {'solve median (s)':>17} {'iterations':>11} {'T (s)':>8} {'speed-up vs paper':>18}")
    for formulation, first in (("converged", 0), ("paper", 1)):
        t0 = time.perf_counter()
        problem = build_problem(model, statics, formulation)
        solver = problem.solver.function()  # IPOPT's derivatives: built on first use (optimize/nlp.py DeferredSolver)
        build = time.perf_counter() - t0
        p = problem.parameters(task)
        lbx, ubx, lbg, ubg = problem.bounds_for(model, task)
        for start in range(first, first + 8):  # the first start that converges (the same draws as solve())
            x0 = initial_guess(problem, model, task, start, statics=statics)
            solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            if solver.stats()["success"]:
                break
        times, iters, T = [], None, None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            times.append(time.perf_counter() - t0)
            stats = solver.stats()
            if not stats["success"]:
                print(f"{formulation}: solver failed ({stats['return_status']})", file=sys.stderr)
                return 1
            iters, T = stats["iter_count"], problem.q_and_T(sol["x"])[1]
        med = statistics.median(times)
        print(f"{formulation:<12} {build:>10.3f} {med:>17.4f} {iters:>11d} {T:>8.2f} {paper_cpu / med:>17.0f}×  (start {start})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
