"""Subject scaling: the paper's subject scaled to another stature and body mass.

A subject of stature H and body mass M is the paper's subject (H₀ = 1.763 m, M₀ = 83.727 kg, the sum of Table 2's segment masses) scaled
uniformly with s_L = H/H₀ and s_M = M/M₀: every length (segment lengths = DH link lengths a, DH offsets d, segment COMs, the foot points:
ankle, ball, heel, toe) × s_L; every segment mass × s_M; every segment inertia × s_M·s_L²; joint strengths (Table 5 torque limits of the
anatomical joints) × s_M·s_L (``strength_scaling = "mass_stature"``, the default) or unchanged (``"none"``).

Lengths as fixed fractions of stature, masses as fixed fractions of body mass and radii of gyration as fixed fractions of segment length
(hence inertia ∝ M·H²) is the premise of the proportional anthropometric tables (Drillis & Contini 1966; Dempster 1955), as compiled in
Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., 2009, Table 4.1 and Fig. 4.1. Scaling joint moments with body mass ×
height is the dimensionless normalization of Hof (1996), "Scaling gait data to body size", *Gait & Posture* 4:222–223. With both, the body's
own gravity torques and the strengths scale alike, so a scaled subject holding a box of s_M times the mass at s_L times the wrist position
has exactly the paper subject's target loads and endurance (tested). This is a similarity model: it keeps the GEBOD proportions of the
paper's subject and does not model how proportions or strength change with body size or composition. Joint limits (angles), the lower-body
ranges and the 3CC parameters are not scaled; the global translation limits (±5 m) are kept.

Subjects are offered from :data:`STATURE_RANGE_M` and :data:`BODY_MASS_RANGE_KG` only (our choice, a model assumption, not a
survey's range): adults of 1.40–2.10 m and 35–160 kg, a little wider than a working population, within which one man's proportions
scaled uniformly are a fair first guess (length factors 0.79–1.19, mass factors 0.42–1.91 of the paper's subject).
"""

from __future__ import annotations

from dataclasses import replace
from types import MappingProxyType

from .errors import InputError
from .limits import range_problem
from .params import JointParams, PaperParameters, SegmentParams, load_parameters

__all__ = ["scale_factors", "scale_parameters", "DEFAULT_STRENGTH_SCALING", "STRENGTH_SCALINGS", "STATURE_RANGE_M", "BODY_MASS_RANGE_KG"]

#: statures (m) and body masses (kg) a subject may have (module docstring: an assumption of the similarity model, not data)
STATURE_RANGE_M = (1.40, 2.10)
BODY_MASS_RANGE_KG = (35.0, 160.0)
DEFAULT_STRENGTH_SCALING = "mass_stature"
STRENGTH_SCALINGS = ("mass_stature", "none")


def scale_factors(params: PaperParameters, stature_m: float | None, body_mass_kg: float | None,
                  strength_scaling: str = DEFAULT_STRENGTH_SCALING) -> dict[str, float]:
    """Scale factors of a subject relative to ``params`` (module docstring): {"length": s_L, "mass": s_M, "inertia": s_M s_L²,
    "strength": s_M s_L or 1}."""
    if strength_scaling not in STRENGTH_SCALINGS:
        raise InputError(f"strength_scaling must be one of {', '.join(STRENGTH_SCALINGS)}, got {strength_scaling!r}")
    for name, v, (lo, hi), unit in (("stature", stature_m, STATURE_RANGE_M, "m"), ("body mass", body_mass_kg, BODY_MASS_RANGE_KG, "kg")):
        if v is not None and (problem := range_problem(name, v, lo, hi, f"{unit} (the subjects the scaling is offered for)")):
            raise InputError(problem)
    s_l = 1.0 if stature_m is None else float(stature_m) / params.stature
    s_m = 1.0 if body_mass_kg is None else float(body_mass_kg) / params.segment_mass_total
    strength = s_m * s_l if strength_scaling == "mass_stature" else 1.0
    return {"length": s_l, "mass": s_m, "inertia": s_m * s_l * s_l, "strength": strength}


def scale_parameters(params: PaperParameters | None = None, stature_m: float | None = None, body_mass_kg: float | None = None,
                     strength_scaling: str = DEFAULT_STRENGTH_SCALING) -> PaperParameters:
    """A parameter set for a subject of ``stature_m`` and ``body_mass_kg`` (uniform scaling, module docstring). ``body_mass_kg`` is the
    total segment mass (the URDF's mass); the reference is the sum of the segments of ``params`` (83.727 kg for the paper's). Export the
    matching URDF with :func:`fatigue_posture.body.urdf.write_urdf`. ``params``: the reference set (default: the paper's); ``stature_m``
    (m), ``body_mass_kg`` (kg): default the reference's (no length, no mass scaling); ``strength_scaling``: ``"mass_stature"`` (Hof 1996) or
    ``"none"``."""
    params = params or load_parameters()
    f = scale_factors(params, stature_m, body_mass_kg, strength_scaling)
    s_l, s_m, s_t = f["length"], f["mass"], f["strength"]
    if s_l == 1.0 and s_m == 1.0 and s_t == 1.0:
        return params
    stature, mass = params.stature * s_l, params.segment_mass_total * s_m
    return replace(
        params, stature=stature, body_mass_stated=mass, joints=_scaled_joints(params, s_l, s_t),
        segments=MappingProxyType({name: _scaled_segment(seg, s_l, s_m, f["inertia"]) for name, seg in params.segments.items()}),
        foot=replace(params.foot, **{k: getattr(params.foot, k) * s_l for k in ("ankle_z", "ball_z", "heel_z", "toe_z")}),
        source_file=f"{params.source_file} scaled to stature {stature:.4f} m, body mass {mass:.3f} kg (strength: {strength_scaling})")


def _scaled_segment(seg: SegmentParams, s_l: float, s_m: float, s_i: float) -> SegmentParams:
    """``seg`` with its length and COM × s_L, its mass × s_M, its inertia × s_I = s_M s_L²."""
    x, y, z = (c * s_l for c in seg.com_dh)
    ix, iy, iz = (i * s_i for i in seg.inertia_dh)
    return replace(seg, length=seg.length * s_l, mass=seg.mass * s_m, com_dh=(x, y, z), inertia_dh=(ix, iy, iz))


def _scaled_joints(params: PaperParameters, s_l: float, s_t: float) -> tuple[JointParams, ...]:
    """The joints with their DH a and d × s_L and, but for the global ones (their limits are not strengths), torques × s_T."""
    joints = []
    for j in params.joints:
        t = 1.0 if j.name in params.global_joint_names else s_t
        joints.append(replace(j, dh_a=j.dh_a * s_l, dh_d=j.dh_d * s_l, torque_lower=j.torque_lower * t, torque_upper=j.torque_upper * t))
    return tuple(joints)
