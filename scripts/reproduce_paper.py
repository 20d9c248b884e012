"""Reproduce the paper's box case with both formulations and write a Markdown report.

Usage: python scripts/reproduce_paper.py [--out reproduction.md] [--starts N] [--start-time-limit S]

Sections: paper vs paper formulation vs converged formulation (T, failing
joint, angles, torques, failure conditions); a refinement study of the paper
formulation (T against the number of collocation points); the exact
endurance of the paper's own Table 6 torques; and whether the Table 6 angles
can meet the paper's wrist constraint. Nothing here is tuned to the paper's
numbers: every figure is computed.

The report opens with where it was computed (machine, library versions) and ends with the wall time of each
part. Every IPOPT run of the paper formulation is stopped after --start-time-limit seconds (default 60; 0: no
limit): a start that runs into a badly conditioned region (seen: the random start 1 of the 81-point row, 594
iterations and 40 s with two BLAS threads, 2062 iterations and 590 s with one) then counts as a failed start
instead of taking ten minutes. Starts that converge take at most about 25 s on two cores, so the rows keep
their answer: the optimum (T) of the kept start, or of the start seeded at the converged optimum.
"""

import argparse
import math
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from fatigue_posture.fatigue.exact import joint_endurance_times
from fatigue_posture.body.model import load_model
from fatigue_posture.optimize.endurance import build_problem
from fatigue_posture.task import Task
from fatigue_posture.optimize.solve import solve
from fatigue_posture.body.statics import build_statics, feet_on_ground_posture

REFINEMENT = (11, 21, 41, 81)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _since_process_start() -> float | None:
    """Seconds since this process started (Linux: /proc), or None."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text(encoding="utf-8").rsplit(")", 1)[1].split()[19])
        return float(Path("/proc/uptime").read_text(encoding="utf-8").split()[0]) - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _provenance(load: str) -> str:
    """One paragraph: the machine and the library versions this report was computed with."""
    import casadi
    import scipy
    import fatigue_posture
    threads = [f"{k}={os.environ[k]}" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_CORETYPE")
               if k in os.environ]
    return (f"Computed {datetime.now(UTC):%Y-%m-%d %H:%M} UTC on {_cpu_model()}, {os.cpu_count()} cores "
            f"({platform.system()} {platform.release()}, {load}; BLAS threads: {', '.join(threads) or 'library default'}), "
            f"with fatigue_posture {fatigue_posture.__version__}, Python {platform.python_version()}, CasADi {casadi.__version__} "
            f"(its bundled IPOPT, MUMPS and OpenBLAS), NumPy {np.__version__}, SciPy {scipy.__version__}. The converged "
            f"formulation's numbers agree on any machine to about 1e-9; the paper formulation's iteration counts, which of "
            f"several starts reaching the same T is kept, and its IPOPT status differ between machines (they follow the last "
            f"bits of the linear algebra: on one machine, only changing OpenBLAS's kernel took the seeded 11-point start from "
            f"542 to 516 or 1852 iterations, each ending at the same T to 1e-11); its T values, to the digits shown, have "
            f"agreed on every machine so far.")


def _fmt(x, nd=3):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return f"{x:.{nd}f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="write the Markdown here (default: stdout only)")
    parser.add_argument("--starts", type=int, default=5, help="starting points per solve (default 5)")
    parser.add_argument("--start-time-limit", type=float, default=60.0, metavar="S",
                        help="stop each IPOPT run of the paper formulation after S seconds of wall time (default 60; 0: no limit)")
    args = parser.parse_args(argv)
    t_start = time.perf_counter()
    startup = _since_process_start()
    try:
        load = f"load average {os.getloadavg()[0]:.2f} at the start"
    except OSError:
        load = "load average unknown"
    times: list[tuple[str, float]] = [] if startup is None else [("Python's start and imports", startup)]
    tick = [t_start]

    def took(part: str) -> None:
        now = time.perf_counter()
        times.append((part, now - tick[0]))
        tick[0] = now
        print(f"{part}: {times[-1][1]:.1f} s", file=sys.stderr, flush=True)

    limit = {"max_wall_time": float(args.start_time_limit)} if args.start_time_limit > 0 else None

    def paper_problem(**kw):
        return build_problem(model, statics, "paper", ipopt_options_override=limit, **kw)

    model = load_model()
    statics = build_statics(model)
    params = model.params
    paper = params.paper_results
    task = Task.from_params(params)
    lines = []
    w = lines.append
    took("loading the model")

    conv = solve(build_problem(model, statics, "converged"), model, statics, task, starts=args.starts)
    took("converged formulation")
    pap = solve(paper_problem(), model, statics, task, starts=args.starts)
    took("paper formulation, 11 points")
    for r in (conv, pap):
        if not r.success:
            print(f"warning: {r.formulation} formulation: {r.message}", file=sys.stderr)

    w("# The reproduction script's output\n")
    w(_provenance(load))
    w("")
    w(f"Paper's case: {task.box_mass_kg} kg box, wrist at z = {task.wrist_z_m} m, y = {task.wrist_y_m} m; "
      f"{args.starts} deterministic starts per formulation"
      + (f" (each IPOPT run of the paper formulation stopped after {args.start_time_limit:g} s)." if limit else "."))
    w("")
    w("| quantity | paper | paper formulation (11 points) | converged formulation |")
    w("|---|---|---|---|")
    w(f"| solver status | SNOPT, {paper['major_iterations']} major iterations | {pap.solver['status']}, {pap.solver['iterations']} it. | {conv.solver['status']}, {conv.solver['iterations']} it. |")
    w(f"| endurance T (s), optimizer | {paper['endurance_s']} | {_fmt(pap.endurance_s, 2)} | {_fmt(conv.endurance_s, 2)} |")
    w(f"| T (s), exact re-simulation of the posture | – | {_fmt(pap.resimulated_endurance_s, 2)} | {_fmt(conv.resimulated_endurance_s, 2)} |")
    fails_first_paper = min(paper["failure_condition"], key=paper["failure_condition"].get)
    w(f"| first joint to fail | {fails_first_paper} | {', '.join(pap.failing_joints)} | {', '.join(conv.failing_joints)} |")
    for j in task.fatigue_joints:
        w(f"| angle {j} (rad) | {_fmt(paper['angles_rad'][j])} | {_fmt(pap.q[j])} | {_fmt(conv.q[j])} |")
    for j in task.fatigue_joints:
        w(f"| torque {j} (N·m) | {_fmt(paper['torques_N_m'][j], 1)} | {_fmt(pap.torques[j], 1)} | {_fmt(conv.torques[j], 1)} |")
    for j in task.fatigue_joints:
        w(f"| target load {j} | – | {_fmt(pap.target_load[j])} | {_fmt(conv.target_load[j])} |")
    for j in task.fatigue_joints:
        w(
            f"| RC(T) − TL(T) {j} | {paper['failure_condition'][j]:.6f} | {pap.failure_condition_optimizer[j]:.6f} (spline), "
            f"{pap.failure_condition[j]:.6f} (exact) | {conv.failure_condition[j]:.6f} |"
        )
    for seg in conv.segment_angles_rad:
        w(f"| segment angle {seg} (rad) | – | {_fmt(pap.segment_angles_rad[seg])} | {_fmt(conv.segment_angles_rad[seg])} |")
    w(f"| ZMP z (m) | – | {_fmt(pap.zmp_z_m)} | {_fmt(conv.zmp_z_m)} |")
    w(f"| wall time of the kept start (s) | {paper['cpu_time_s']} (CPU) | {_fmt(pap.solver['wall_time_s'])} | {_fmt(conv.solver['wall_time_s'])} |")
    w("")
    joint_T = ", ".join(f"{j} {_fmt(t, 1)} s" for j, t in sorted(conv.joint_endurance_s.items(), key=lambda kv: kv[1]))
    w(f"Converged formulation, exact endurance of each joint at the optimal posture: {joint_T}.")
    w("")

    w("**Refinement of the paper formulation** (control points = grid points + 2, so the knots are the grid; "
      f"{min(args.starts, 3)} starts each, and one seeded at the converged optimum"
      + (f"; each IPOPT run stopped after {args.start_time_limit:g} s" if limit else "") + "):")
    w("")
    w("| collocation points | control points | T optimizer (s) | T re-simulated (s) | first to fail | status | wall time (s) |")
    w("|---|---|---|---|---|---|---|")
    for n in REFINEMENT:
        r = solve(paper_problem(grid_points=n, control_points=n + 2), model, statics, task, starts=min(args.starts, 3))
        status = r.solver["status"] if r.success else f"FAILED: {r.message}"
        w(f"| {n} | {n + 2} | {_fmt(r.endurance_s, 2)} | {_fmt(r.resimulated_endurance_s, 2)} | "
          f"{r.failing_joint} | {status} | {_fmt(r.solver['wall_time_s'])} |")
        took(f"refinement, {n} points")
    unb = solve(paper_problem(bounded_control_points=False), model, statics, task, starts=min(args.starts, 3))
    took("refinement, 11 points unbounded")
    w(f"| 11, control points not bounded to [0, 1] | 13 | {_fmt(unb.endurance_s, 2)} | "
      f"{_fmt(unb.resimulated_endurance_s, 2)} | {unb.failing_joint} | "
      f"{unb.solver['status'] if unb.success else 'FAILED: ' + unb.message} | {_fmt(unb.solver['wall_time_s'])} |")
    w(f"| exact (converged) | – | {_fmt(conv.endurance_s, 2)} | {_fmt(conv.resimulated_endurance_s, 2)} | "
      f"{conv.failing_joint} | {conv.solver['status']} | {_fmt(conv.solver['wall_time_s'])} |")
    w("")

    w("**The paper's own Table 6 torques, simulated exactly** (Eq. 8–14, constant load, M_A(0) = 1):")
    w("")
    w("| joint | torque (N·m) | target load | exact endurance (s) |")
    w("|---|---|---|---|")
    sims = joint_endurance_times(paper["torques_N_m"], params)
    for j, (tl, t) in sorted(sims.items(), key=lambda kv: kv[1][1]):
        w(f"| {j} | {paper['torques_N_m'][j]} | {tl:.3f} | {_fmt(t, 2)} |")
    took("Table 6 torques, exact")
    first = min(sims, key=lambda j: sims[j][1])
    w("")
    w(f"Held exactly, the paper's torques fail first at the **{first}** after {_fmt(sims[first][1], 2)} s, "
      f"not at the elbow after {paper['endurance_s']} s.")
    w("")

    # can the Table 6 angles put the wrist at the box? q3 is free within Table 4, q7 follows from flat feet
    ang = paper["angles_rad"]
    lo, hi = model.limits()
    k3 = model.index("global_rotation")
    best = None
    for q3 in np.linspace(lo[k3], hi[k3], 2001):
        d = dict(ang, global_rotation=q3, hip=-ang["knee"] - ang["ankle"] - q3)
        st = statics.evaluate(feet_on_ground_posture(model, d), task.box_mass_kg)
        err = math.hypot(st.frames["wrist"]["z"] - task.wrist_z_m, st.frames["wrist"]["y"] - task.wrist_y_m)
        if best is None or err < best[0]:
            best = (err, q3, st)
    err, q3, st = best
    w(f"**Consistency of Table 6 with the paper's wrist constraint.** With the Table 6 angles, flat feet "
      f"(q7 = −q8 − q9 − q3) and q3 anywhere in its Table 4 range, the wrist comes no closer than "
      f"{err * 100:.1f} cm to the box position (best q3 = {math.degrees(q3):.1f}°, wrist at "
      f"z = {st.frames['wrist']['z']:.3f} m, y = {st.frames['wrist']['y']:.3f} m).")
    took("Table 6 wrist consistency")

    w("")
    w("**Wall time of this run** (each part, including its NLP builds and, for the paper formulation, the global search "
      "of the converged formulation that seeds its last start):")
    w("")
    w("| part | wall time (s) |")
    w("|---|---|")
    for part, dt in times:
        w(f"| {part} | {dt:.1f} |")
    total = time.perf_counter() - t_start + (startup or 0.0)
    w(f"| **total**{' (after Python’s imports)' if startup is None else ''} | **{total:.1f}** |")

    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
