"""Benchmark: statics function and its Jacobian (CasADi) next to numeric Pinocchio.

Prints median wall times over repeated evaluations at seeded random postures.
Usage: python scripts/bench_statics.py [--repeats N]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine, median_time  # noqa: E402

from fatigue_posture.body.model import GLOBAL_JOINTS, load_model  # noqa: E402
from fatigue_posture.body.statics import build_statics  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5000, help="evaluations per figure (default 5000)")
    args = parser.parse_args(argv)
    model = load_model()
    statics = build_statics(model)
    jac = statics.statics.jacobian()
    rng = np.random.default_rng(0)
    lo, hi = model.limits()
    q = np.clip(rng.uniform(lo, hi), -1.0, 1.0)
    m = 25.5
    outs = statics.statics(q, m)

    pm = model.pin_model
    data = pm.createData()
    qp = model.to_pinocchio(q)
    zero = np.zeros(pm.nv)
    cid = model.frame_ids[model.contact_frame]
    glob = [model.index(n) for n in GLOBAL_JOINTS]

    def pinocchio_statics():
        tau = model.from_pinocchio(pin.rnea(pm, data, qp, zero, zero))
        jac_c = pin.computeFrameJacobian(pm, data, qp, cid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, list(model.idx_q)]
        basis = np.column_stack([jac_c[2], jac_c[1], jac_c[3]])
        return tau - basis @ np.linalg.solve(basis[glob], tau[glob])

    rows = [
        ("CasADi statics(q, m) [tau, grf, zmp, com]", median_time(lambda: statics.statics(q, m), args.repeats)),
        ("CasADi Jacobian of statics wrt (q, m)", median_time(lambda: jac(q, m, *outs), args.repeats)),
        ("Pinocchio rnea + frame Jacobian + balance", median_time(pinocchio_statics, args.repeats)),
        ("Pinocchio computeGeneralizedGravity only", median_time(lambda: pin.computeGeneralizedGravity(pm, data, qp), args.repeats)),
    ]
    print(f"machine: {machine()}; median of {args.repeats} evaluations")
    for name, t in rows:
        print(f"{name:<45} {t * 1e6:9.1f} µs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
