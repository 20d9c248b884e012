"""Benchmark: one lift optimization, a 100-cycle fatigue run and a re-planned run (``fatigue-posture lift``).

Prints the build time of every lift NLP the first lift builds (each grid and
clearance-point subset of the active set, its IPOPT solver included: the
``DeferredSolver`` forced), the median wall time of ``solve_lift`` end to end
without re-planning (static start postures, IPOPT, the 10x
re-check, the fatigue until failure), of the fatigue alone over 100 cycles
(exact: ``repeat_cycles`` with every cycle recorded, and ``step_cycle``
called 100 times as the re-planning loop does), and of a re-planned run of a
few cycles (one warm-started solve and its re-check per cycle), over repeated
runs. Usage: python scripts/bench_lift.py [--repeats N] [--intervals N] [--box-mass-kg KG] [--replan-cycles N]
"""

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine, median_with_result as _median  # noqa: E402

from fatigue_posture.fatigue.repetition import repeat_cycles, step_cycle  # noqa: E402
from fatigue_posture.lifting import LiftTask  # noqa: E402
from fatigue_posture.optimize.lift import solve_lift  # noqa: E402
from fatigue_posture.optimize.session import session_for  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement (default 3)")
    parser.add_argument("--intervals", type=int, default=15, help="collocation intervals per phase (default 15)")
    parser.add_argument("--box-mass-kg", "--box-mass", type=float, default=20.0, help="box mass, kg (default 20)")
    parser.add_argument("--replan-cycles", type=int, default=5, help="cycles of the re-planned run (default 5)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.replan_cycles < 2:
        parser.error("--repeats must be >= 1 and --replan-cycles >= 2")
    session = session_for()
    lift = LiftTask(box_mass_kg=args.box_mass_kg, intervals=args.intervals)
    builds: list[tuple[tuple, float]] = []
    original = session.lift_problem

    def timed_lift_problem(intervals, points=None):  # every NLP the lift asks for, built with its solver on first use
        t0 = time.perf_counter()
        problem = original(intervals, points)
        fresh = not problem.solver.built  # a new NLP (a kept one has run, so its solver is built)
        problem.solver.function()
        if fresh:
            builds.append(((intervals, len(problem.points)), time.perf_counter() - t0))
        return problem

    session.lift_problem = timed_lift_problem  # type: ignore[method-assign]
    print(f"machine: {machine()}")
    t0 = time.perf_counter()
    first = solve_lift(session, lift)
    cold = time.perf_counter() - t0
    for (n, points), dt in builds:
        print(f"lift NLP build ({n} intervals per phase, {points} clearance points), IPOPT solver included: {dt:.2f} s (once)")
    print(f"lift NLP builds: {sum(dt for _, dt in builds):.2f} s in all; the first lift end to end {cold:.2f} s (builds included)")
    t, r = _median(lambda: solve_lift(session, lift), args.repeats)
    solves = ", ".join(f"{x['intervals']}x{x['points']}: {x['iterations']} it {x['wall_time_s']:.2f} s" for x in r.solver["nlp_solves"])
    print(f"one lift ({args.box_mass_kg:g} kg), solve_lift end to end (NLPs built): median {t:.2f} s over {args.repeats} runs;"
          f" {r.solver['iterations']} iterations on the lift's grid; NLP solves (intervals x clearance points) {solves};"
          f" success {r.success}, cycles to failure {r.cycles_to_failure} ({r.failing_joint}); effort {r.solver['objective']:.10g}")
    print(f"  the first lift and the repeats agree: {first.solver['objective'] == r.solver['objective']}")
    durations = np.asarray(r.fatigue_loads["durations_s"])
    loads = {j: np.asarray(v) for j, v in r.fatigue_loads["loads"].items()}
    params = {j: lift.task.joint_params(j) for j in loads}
    t, _ = _median(lambda: repeat_cycles(durations, loads, params, lift.task.initial_state, max_cycles=100, record_cycles=100),
                   args.repeats)
    print(f"100-cycle fatigue, exact ({len(durations)} sub-intervals x {len(loads)} joints, every cycle recorded): median {t:.3f} s")

    def stepped():
        states = {j: tuple(lift.task.initial_state) for j in loads}
        for _ in range(100):
            states = dict(step_cycle(states, durations, loads, params).states)
        return states

    t, _ = _median(stepped, args.repeats)
    print(f"100 cycles stepped one by one (the re-planning loop's fatigue): median {t:.3f} s")
    n = args.replan_cycles
    t, rp = _median(lambda: solve_lift(session, lift, replan=True, replan_cycles=n), args.repeats)
    plans = rp.replanned["plans"]
    iters = [p.get("iterations") for p in plans if p.get("iterations") is not None]
    print(f"re-planned run of {n} cycles ({len(plans)} re-plans, {statistics.median(iters) if iters else 0:g} iterations each, median):"
          f" median {t:.2f} s, about {t / (len(plans) + 1):.2f} s per solve (the first lift included)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
