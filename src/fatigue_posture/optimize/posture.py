"""The posture part shared by every NLP: joint bounds and the constraints of a held posture.

* :func:`posture_bounds` — Table 4 joint limits intersected with the
  lower-body ranges of Eq. 36–38 (rad, m);
* :func:`posture_constraints` — normalized torque limits (Eq. 27, Table 5),
  feet on the ground (Eq. 28), ZMP inside the support (Eq. 29) and the wrist
  at the box (Eq. 30), as named constraint groups, plus the torques;
* :func:`regularization` — the tiny secondary objective that picks one
  posture out of the q3/q4/q7 redundancy.

Consistent statement of the feet (Eq. 28): the ankle point (z, y) and the
ball height y are imposed; the ball's forward position then follows from the
fixed foot length, and imposing it too would make the equalities linearly
dependent.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..body.model import GLOBAL_JOINTS, HumanModel
from ..errors import InputError

__all__ = ["posture_bounds", "posture_constraints", "regularization"]


def posture_bounds(model: HumanModel, task) -> tuple[np.ndarray, np.ndarray]:
    """Table 4 limits intersected with the lower-body ranges of Eq. 36–38 (rad, m).

    Raises:
        InputError: a lower-body range does not overlap its joint limits, or
            names a joint the model does not have.
    """
    lo, hi = model.limits()
    for name, ref in task.lower_body_reference.items():
        k = model.index(name)
        lo[k] = max(lo[k], ref - task.lower_body_half_range)
        hi[k] = min(hi[k], ref + task.lower_body_half_range)
        if lo[k] > hi[k]:
            raise InputError(
                f"lower-body range of {name} ({math.degrees(ref):.1f} ± {math.degrees(task.lower_body_half_range):.1f} deg)"
                " does not overlap its joint limits"
            )
    return lo, hi


def posture_constraints(model: HumanModel, statics, q, m, wrist_z, wrist_y):
    """Torque (Eq. 27), feet (Eq. 28), ZMP (Eq. 29) and wrist (Eq. 30) constraint groups, and the torques.

    Args:
        model, statics: the human model and its statics functions.
        q: CasADi configuration; m: box mass (kg); wrist_z, wrist_y: target (m) — symbols or numbers.

    Returns:
        ``(tau, groups)``: the joint torques with the ground reaction and the
        groups ``(name, expression, lower, upper, description, entries)`` for
        :func:`fatigue_posture.optimize.nlp.stack_groups`. The ZMP group's
        bounds are set per task (the support segment).
    """
    tau, _, zmp, _, _ = statics.statics(q, m)
    p = statics.frames(q)
    col = {name: k for k, name in enumerate(statics.frame_names)}
    lo, hi = model.torque_limits()
    tau_norm = (tau - lo) / (hi - lo)
    foot = model.params.foot
    ankle, ball, wrist = p[:, col[model.contact_frame]], p[:, col["ball"]], p[:, col[model.wrist_frame]]
    feet = ca.vertcat(ankle[0] - foot.ankle_z, ankle[1] - foot.ground_y, ball[1] - foot.ground_y)
    wrist_res = ca.vertcat(wrist[0] - wrist_z, wrist[1] - wrist_y)
    groups = [
        ("torque_limits", tau_norm, 0.0, 1.0, "normalized torque limits (Eq. 27, Table 5)", model.joint_names),
        ("feet", feet, 0.0, 0.0, "feet flat on the ground at the given place (Eq. 28)", ("ankle z", "ankle y", "ball y")),
        ("zmp", zmp, 0.0, 0.0, "ZMP inside the foot support segment (Eq. 29)", ("ZMP z",)),
        ("wrist", wrist_res, 0.0, 0.0, "wrist at the box position (Eq. 30)", ("z", "y")),
    ]
    return tau, groups


def regularization(model: HumanModel, q, weight: float):
    """Secondary objective ``weight·(q3² + q10²)`` (rad²): no global rotation and a flat fore foot.

    It makes the posture unique within the q3/q4/q7 redundancy and fixes the
    free MTP joint, without changing T measurably (weight 1e-6 against the
    main objective).
    """
    return weight * (q[model.index(GLOBAL_JOINTS[2])] ** 2 + q[model.index("mtp")] ** 2)
