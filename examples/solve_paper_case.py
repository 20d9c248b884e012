"""The paper's case in a few lines: solve, read the answer, draw it, save it.

Run: python examples/solve_paper_case.py [OUT_DIR]   (default OUT_DIR: results/example)
"""

import math
import sys
from pathlib import Path

import fatigue_posture as fp

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/example")
out.mkdir(parents=True, exist_ok=True)

r = fp.solve()  # the paper's task: 25.5 kg box, wrist at (0.4, 1.05) m; converged formulation, global search
print(r)  # one-line summary: endurance, re-simulated endurance, failing joints
if not r.success:
    raise SystemExit(r.message)

try:  # one row per joint: angle (rad, deg), torque (N·m), TL, endurance (s); pandas: pip install "fatigue-posture[pandas]"
    table = r.to_dataframe()
except ImportError as exc:  # the base install has no pandas: the same table as plain text
    print(f"({exc}; the table as text:)")
    print(f"{'joint':<12}{'q_deg':>9}{'torque':>10}{'target_load':>13}{'endurance_s':>13}")
    for j, tl in r.target_load.items():
        print(f"{j:<12}{math.degrees(r.q[j]):>9.3f}{r.torques[j]:>10.3f}{tl:>13.3f}{r.joint_endurance_s[j]:>13.3f}")
else:
    print(table[["q_deg", "torque", "target_load", "endurance_s"]].dropna().round(3))

fp.plot_fatigue(r, out / "fatigue.png")  # the paper's Figs. 4–8 from the exact 3CC solution
fp.plot_posture(r, out / "posture.png")  # the paper's Fig. 3
r.save(out / "result.json")
again = fp.load_result(out / "result.json")
print(f"saved and reloaded: T = {again.endurance_s:.3f} s")
