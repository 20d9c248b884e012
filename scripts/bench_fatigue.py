"""Benchmark: exact endurance evaluation and the B-spline fatigue constraint function.

Prints median wall times over repeated evaluations:

* one exact endurance evaluation (``endurance_time``) at the paper's Table 6
  elbow load, from ``M_A(0) = 1``;
* one full exact simulation + dense sampling (1001 points);
* one ``solve_ivp`` simulation of the same case (for comparison);
* one evaluation of the CasADi constraint function of
  ``multi_joint_constraint_function`` (13 control points, 5 joints, 11 grid
  points — the paper's discretisation) and of its Jacobian.

Usage: python scripts/bench_fatigue.py [--repeats N]
"""

import argparse
import os
import sys
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine, median_time  # noqa: E402

from fatigue_posture.fatigue.exact import endurance_time, simulate_constant_load  # noqa: E402
from fatigue_posture.fatigue.ode import simulate_time_varying  # noqa: E402
from fatigue_posture.fatigue.three_compartment import ThreeCompartmentParams, joint_target_load  # noqa: E402
from fatigue_posture.params import load_parameters  # noqa: E402
from fatigue_posture.fatigue.splines import multi_joint_constraint_function  # noqa: E402



def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5000, help="evaluations per figure (default 5000)")
    args = parser.parse_args(argv)
    p = load_parameters()
    jp = ThreeCompartmentParams.from_parameters("elbow", p)
    tl = joint_target_load(p.paper_results["torques_N_m"]["elbow"], "elbow", p)
    e = endurance_time(tl, jp)

    joints = tuple(p.fatigue.joints)
    jps = [ThreeCompartmentParams.from_parameters(n, p) for n in joints]
    f = multi_joint_constraint_function(jps, parameters=p)
    m, n = p.discretization.control_points, p.discretization.grid_points
    rng = np.random.default_rng(0)
    P = rng.dirichlet(np.ones(3), size=(m, len(jps)))
    TL = np.array([[joint_target_load(p.paper_results["torques_N_m"][j], j, p) for j in joints]])
    args_f = [P[..., 0], P[..., 1], P[..., 2], 15.0, TL]
    PR, PA, PF, T, TLs = (f.sx_in(i) for i in range(f.n_in()))
    x = ca.vertcat(ca.vec(PR), ca.vec(PA), ca.vec(PF), T)
    outs = ca.vertcat(*[ca.vec(o) for o in f(PR, PA, PF, T, TLs)])
    jac = ca.Function("fatigue_jacobian", [PR, PA, PF, T, TLs], [ca.jacobian(outs, x)])
    n_con = outs.numel()

    slow = max(50, args.repeats // 50)
    rows = [
        (f"endurance_time (exact, elbow, TL={tl:.4f} -> {e:.3f} s)", median_time(lambda: endurance_time(tl, jp), args.repeats)),
        ("simulate_constant_load + dense(1001)", median_time(lambda: simulate_constant_load(tl, jp).dense(1001), args.repeats // 5)),
        ("simulate_time_varying (solve_ivp DOP853, rtol 1e-10)",
         median_time(lambda: simulate_time_varying(lambda t: tl, jp, t_end=1.2 * e), slow, warmup=3)),
        (f"constraint function, {m} ctrl pts x {len(jps)} joints x {n} grid pts ({n_con} outputs)",
         median_time(lambda: f(*args_f), args.repeats)),
        (f"its Jacobian ({n_con} x {x.numel()})", median_time(lambda: jac(*args_f), args.repeats)),
    ]
    print(f"machine: {machine()}; nproc (os.sched_getaffinity) = {len(os.sched_getaffinity(0))}")
    print(f"median of {args.repeats} evaluations ({slow} for solve_ivp)")
    for name, t in rows:
        print(f"{name:<80} {t * 1e6:10.1f} µs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
