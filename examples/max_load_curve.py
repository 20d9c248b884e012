"""The heaviest box that can be held for a required time, and what limits it.

Run: python examples/max_load_curve.py
"""

import fatigue_posture as fp

for m in fp.max_load([30.0, 60.0, 120.0, 300.0]):  # required endurance times, s
    print(m.summary())
