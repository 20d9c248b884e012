"""A what-if study in Python: a more fatigable elbow, and the same box held closer to the body.

Task fields can be replaced one by one (fp.paper_task takes any Task field); F and R are in 1/s.
Run: python examples/what_if_fatigue.py
"""

import fatigue_posture as fp

base = fp.paper_task()
elbow = dict(base.fatigue["elbow"], F=1.5 * base.fatigue["elbow"]["F"])  # elbow fatigues 50 % faster
weaker = fp.paper_task(fatigue={**base.fatigue, "elbow": elbow})

for label, task in (("paper", base), ("elbow F x 1.5", weaker), ("box 10 cm closer", fp.paper_task(wrist=(0.3, 1.05)))):
    r = fp.solve(task=task)
    print(f"{label:<18} {r.summary()}")
