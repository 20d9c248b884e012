"""A lift's motion from its nodes: sampled, re-checked independently, turned into target loads — and re-derived on load.

The motion is the cubic spline of the collocation nodes (:func:`sample_motion`, the formula of
:mod:`fatigue_posture.optimize.lift_nlp`). :func:`fine_motion` samples both phases at :data:`CHECK_FACTOR` (10) points per
interval. :func:`check_motion` re-checks them with numbers independent of the NLP: torques by numeric Pinocchio
(``pinocchio.rnea`` with the box as an external force; the largest difference is the *dynamics residual*, N·m), feet by
forward kinematics (m), torque limits (fraction of strength × capacity), ZMP (m), joint limits (rad), exact body–box
clearance (m). Between collocation samples nothing is imposed, so small excesses are possible: each is reported,
:data:`~fatigue_posture.lifting.CHECK_TOLERANCES` says what passes. :func:`fatigue_loads`: Eq. 14 at the midpoints of the
sub-intervals, for the exact repetition simulator. :func:`check_lift_file`: a saved lift's motion, re-check, fatigue loads
and NIOSH figures derived again from its nodes and inputs; a file that disagrees is refused, naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..body.dynamics import joint_torques
from ..body.model import GLOBAL_JOINTS, PLANE_AXES
from ..errors import InputError
from ..fatigue.three_compartment import target_load
from ..lifting import CHECK_TOLERANCES, FATIGUE_SUBSTEPS, LiftTask
from ..niosh import niosh_lift

__all__ = ["FineMotion", "PHASES", "CHECK_FACTOR", "spline_columns", "sample_motion", "lift_feet", "fine_motion", "fatigue_loads",
           "carry_clearances", "check_motion", "motion_dict", "lift_niosh", "check_lift_file"]

#: the two phases of a cycle, in order
PHASES = ("carry", "return")
#: samples per collocation interval of the re-check (the issue's 10×; the joint limits are imposed there too)
CHECK_FACTOR = FATIGUE_SUBSTEPS
#: how far a saved lift's numbers may be from their re-derivation (relative to max(1, |value|)): round-off only
_REDERIVE_REL = 1e-7


@dataclass(frozen=True)
class FineMotion:
    """One cycle sampled finely (rows: samples, columns: configuration order): ``t`` (s from the cycle start), ``phase``
    (``"carry"``/``"return"``), ``q``, ``qd``, ``qdd`` (m, rad; /s; /s²), ``tau`` (torques with the ground reaction),
    ``grf`` (``[fz, fy, moment]``: N, N, N·m about x at the ankle), ``zmp_z`` (m), ``box_mass_kg`` (kg).
    """

    t: np.ndarray
    phase: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    grf: np.ndarray
    zmp_z: np.ndarray
    box_mass_kg: np.ndarray


def spline_columns(S, SD, SDD, h, fractions, last: bool = True) -> list[list]:
    """``[s, ṡ, s̈]`` columns of the spline (nodes ``S``, ``SD``, ``SDD`` by column, CasADi or numpy) at ``fractions``
    of every interval, then the last node when ``last``: the one formula of the motion."""
    N = S.shape[1] - 1
    out: list[list] = [[], [], []]
    for k in range(N):
        a0, da = SDD[:, k], SDD[:, k + 1] - SDD[:, k]
        for f in fractions:
            out[0].append(S[:, k] + SD[:, k] * f * h + a0 * (f * h) ** 2 / 2 + da * f**3 * h**2 / 6)
            out[1].append(SD[:, k] + a0 * f * h + da * f**2 * h / 2)
            out[2].append(a0 + da * f)
    if last:
        for v, block in zip(out, (S, SD, SDD)):
            v.append(block[:, N])
    return out


def sample_motion(nodes: dict[str, np.ndarray], duration: float, per_interval: int, offset: float = 0.0, midpoints: bool = False):
    """``(t, q, qd, qdd)``: times (s, from ``offset``) and the cubic-spline motion of one phase (rows per sample).

    ``nodes``: {"s", "sd", "sdd"}: (N+1) × n; ``per_interval`` samples per interval, at the middle of each sub-interval
    with ``midpoints`` (the fatigue's piecewise-constant loads), else at its start, then the phase's last node.
    """
    S, SD, SDD = (np.asarray(nodes[s], float).T for s in ("s", "sd", "sdd"))
    N = S.shape[1] - 1
    h = duration / N
    frac = (np.arange(per_interval) + (0.5 if midpoints else 0.0)) / per_interval
    t = (offset + (np.arange(N)[:, None] + frac[None, :]) * h).ravel()
    if not midpoints:
        t = np.append(t, offset + duration)
    Q, V, A = (np.column_stack(c).T for c in spline_columns(S, SD, SDD, h, frac, last=not midpoints))
    return t, Q, V, A


def lift_feet(model):
    """The lift's map from the free joints to q with the feet flat (:class:`~fatigue_posture.body.feet_fixed.FeetFixed`);
    the global rotation is held at 0: it only duplicates the spine and the hip (Section 2)."""
    from ..body.feet_fixed import FeetFixed

    return FeetFixed(model, held={GLOBAL_JOINTS[2]: 0.0})


def _evaluate(feet, dynamics, lift, nodes, per_interval: int, midpoints: bool) -> FineMotion:
    cols: dict[str, list] = {k: [] for k in ("t", "phase", "q", "qd", "qdd", "tau", "grf", "zmp", "m")}
    offset = 0.0
    for ph, d in zip(PHASES, lift.durations):
        t, S, SD, SDD = sample_motion(nodes[ph], d, per_interval, offset=offset, midpoints=midpoints)
        offset += d
        m = lift.box_mass_kg if ph == "carry" else 0.0
        for k in range(len(t)):
            q, qd, qdd = feet.evaluate(S[k], SD[k], SDD[k])
            tau, grf, zmp, _, _ = (np.asarray(v).ravel() for v in dynamics.inverse_dynamics(q, qd, qdd, m))
            for key, v in zip(cols, (t[k], ph, q, qd, qdd, tau, grf, float(zmp[0]), m)):
                cols[key].append(v)
    fields: list[Any] = [tuple(v) if k == "phase" else np.array(v) for k, v in cols.items()]  # cols in the fields' order
    return FineMotion(*fields)


def fine_motion(feet, dynamics, lift, nodes, per_interval: int = CHECK_FACTOR) -> FineMotion:
    """Both phases at ``per_interval`` points per interval, both ends included (the re-check's samples)."""
    return _evaluate(feet, dynamics, lift, nodes, per_interval, False)


def fatigue_loads(feet, dynamics, lift, nodes, per_interval: int = CHECK_FACTOR):
    """``(durations s, {joint: TL per sub-interval})``: Eq. 14 at the midpoints of ``per_interval`` sub-intervals."""
    motion = _evaluate(feet, dynamics, lift, nodes, per_interval, True)
    model = feet.model
    intervals = len(np.asarray(nodes[PHASES[0]]["s"])) - 1
    widths = np.concatenate([np.full(intervals * per_interval, d / (intervals * per_interval)) for d in lift.durations])
    lo, hi = model.torque_limits()
    idx = {j: model.index(j) for j in lift.task.fatigue_joints}
    return widths, {j: np.asarray(target_load(motion.tau[:, k], lo[k], hi[k]), float) for j, k in idx.items()}


def carry_clearances(feet, statics, lift, nodes, per_interval: int) -> np.ndarray:
    """Signed clearance (m, ≥ 0: clear) of every body point (``statics.clearance_entries``, columns) from the box at the wrist, at the
    carry's ``per_interval`` points per interval and its last node (rows, the spline's samples in time order): the numbers of the lift
    NLP's clearance rows before their saturation (:func:`~fatigue_posture.optimize.posture.clearance_rows`), all points at once."""
    model = feet.model
    intervals = len(np.asarray(nodes[PHASES[0]]["s"])) - 1
    _, S, SD, SDD = sample_motion(nodes[PHASES[0]], lift.durations[0], per_interval)
    n = len(S)
    Q = feet.configuration.map(n)(S.T, SD.T, SDD.T)[0]
    frames = np.asarray(statics.frames.map(n)(Q)).reshape(2, n, -1)  # 2 × samples × frames (mapped outputs side by side)
    wrist = frames[:, :, statics.frame_names.index(model.wrist_frame)]
    clear = statics.clearance.map(n)(Q, wrist, np.tile(np.asarray(lift.task.box_size_m, float)[:, None], (1, n)))
    assert n == intervals * per_interval + 1
    return np.asarray(clear).T


def check_motion(model, statics, lift, motion: FineMotion, capacity: np.ndarray | None = None) -> dict:
    """The independent re-check of a finely sampled cycle (module docstring); every number and ``passed``."""
    pm, foot, (z_ax, y_ax) = model.pin_model, model.params.foot, PLANE_AXES
    data = pm.createData()
    cap = np.ones(model.nq) if capacity is None else np.asarray(capacity, float)
    (lo, hi), (qlo, qhi) = model.torque_limits(), model.limits()
    residual, feet, torque, joint, penetration = [0.0], [0.0], [0.0], [0.0], [0.0]  # np.max below: a NaN fails the check
    for k in range(len(motion.t)):
        q, qd, qdd, m = motion.q[k], motion.qd[k], motion.qdd[k], motion.box_mass_kg[k]
        residual.append(np.abs(joint_torques(model, q, qd, qdd, m) - motion.tau[k]).max())
        pin.framesForwardKinematics(pm, data, model.to_pinocchio(q))
        pts = {n: data.oMf[model.frame_ids[n]].translation for n in (model.contact_frame, "ball", "toe")}
        feet += [abs(pts[model.contact_frame][z_ax] - foot.ankle_z), abs(pts[model.contact_frame][y_ax] - foot.ground_y),
                 abs(pts["ball"][y_ax] - foot.ground_y), abs(pts["toe"][y_ax] - foot.ground_y)]
        tau = motion.tau[k]
        torque.append(np.max(np.maximum(tau - cap * hi, cap * lo - tau) / (cap * (hi - lo))))
        joint.append(np.max(np.maximum(q - qhi, qlo - q)))
        if motion.phase[k] == "carry" and lift.task.box_size_m[0] > 0:
            wrist = data.oMf[model.frame_ids[model.wrist_frame]].translation
            clear = statics.box_clearance(q, (wrist[z_ax], wrist[y_ax]), lift.task.box_size_m)
            penetration.append(-min(clear.values()))
    heel, toe = lift.task.support
    zmp_excess = float(np.max(np.maximum(motion.zmp_z - toe, heel - motion.zmp_z)))  # NaN propagates
    fy = motion.grf[:, 1]
    out = {"samples": int(len(motion.t)), "samples_per_interval": CHECK_FACTOR, "dynamics_residual_N_m": float(np.max(residual)),
           "feet_error_m": float(np.max(feet)), "torque_limit_excess": float(np.max(torque)),
           "zmp_excess_m": float(np.max([zmp_excess, 0.0])), "joint_limit_excess_rad": float(np.max(joint)),
           "box_penetration_m": float(np.max(penetration)), "min_vertical_ground_force_N": float(np.min(fy))}
    finite = all(math.isfinite(v) for v in out.values()) and bool(np.isfinite(motion.tau).all() and np.isfinite(motion.zmp_z).all())
    out["finite"] = finite
    out["passed"] = bool(finite and all(out[k] <= tol for k, tol in CHECK_TOLERANCES.items()) and fy.min() > 0.0)
    return out


def motion_dict(model, motion: FineMotion) -> dict:
    """The JSON form of a :class:`FineMotion` (joint → list per quantity)."""
    names = model.joint_names
    by_joint = lambda a: {n: a[:, k].tolist() for k, n in enumerate(names)}  # noqa: E731
    return {"t": motion.t.tolist(), "phase": list(motion.phase), "q": by_joint(motion.q), "qd": by_joint(motion.qd),
            "qdd": by_joint(motion.qdd), "tau": by_joint(motion.tau),
            "ground_reaction": {k: motion.grf[:, i].tolist() for i, k in enumerate(("fz", "fy", "moment"))},
            "zmp_z_m": motion.zmp_z.tolist(), "box_mass_kg": motion.box_mass_kg.tolist()}


def lift_niosh(model, lift: LiftTask):
    """The revised NIOSH lifting equation of the lift (distances from the ankle and the ground, m)."""
    foot = model.params.foot
    return niosh_lift(lift.box_mass_kg, h_m=lift.pick[0] - foot.ankle_z, v_origin_m=lift.pick[1] - foot.ground_y,
                      v_destination_m=lift.place[1] - foot.ground_y, frequency_per_min=lift.lifts_per_minute,
                      duration_h=lift.work_hours, coupling=lift.coupling, h_destination_m=lift.place[0] - foot.ankle_z)


#: (feet, dynamics) by a lift file's model (its URDF path), built once per process for the re-derivation
_BUILT: dict[str, tuple] = {}


def _built(urdf: str) -> tuple | None:
    """(model, statics, feet, dynamics) for a result's URDF (:func:`~.checks.statics_of`), or None when that file is not here."""
    from ..body.inverse_dynamics import build_inverse_dynamics
    from .checks import statics_of

    pair = statics_of(urdf)
    if pair is None:
        return None
    model, statics = pair
    key = str(model.urdf_path)
    if key not in _BUILT:
        _BUILT[key] = (lift_feet(model), build_inverse_dynamics(model))
    return (model, statics, *_BUILT[key])


def _same(stored, derived, floor: float = 1.0) -> bool:
    """Numbers (or arrays) equal up to :data:`_REDERIVE_REL` of max(``floor``, |value|); anything else equal."""
    if isinstance(derived, (str, bool)) or derived is None or (isinstance(derived, (list, tuple)) and derived
                                                               and isinstance(derived[0], str)):
        return stored == derived or (isinstance(derived, tuple) and stored == list(derived))
    try:
        a, b = np.asarray(stored, float), np.asarray(derived, float)
    except (TypeError, ValueError):
        return False
    close = np.abs(a - b) <= _REDERIVE_REL * np.maximum(floor, np.abs(b)) if a.shape == b.shape else np.zeros(1, bool)
    return a.shape == b.shape and bool(np.all(close | (np.isnan(a) & np.isnan(b)) | (np.isinf(a) & (a == b))))


def _differ(source: str, key: str, stored, derived, floor: float = 1.0) -> None:
    """Refuse ``stored`` (nested dicts of numbers, arrays or strings) unless it is ``derived``, naming the first key that is not."""
    if isinstance(derived, dict):
        if not isinstance(stored, dict) or set(stored) != set(derived):
            raise InputError(f"{source}: {key} must have the keys {', '.join(map(str, derived))}")
        for k, v in derived.items():
            _differ(source, f"{key}.{k}", stored[k], v, floor)
    elif not _same(stored, derived, floor):
        raise InputError(f"{source}: {key} is not what the lift's nodes and inputs give: the file was edited or belongs to another model")


def check_lift_file(source: str, data: dict, lift: LiftTask) -> None:
    """A successful lift file's motion, 10× re-check, dynamics residual, fatigue loads and NIOSH figures, derived again from
    its nodes and inputs (one InputError line naming the first key that disagrees). Skipped when its URDF is not here."""
    built = _built(str(data["inputs"].get("urdf", "") or ""))
    if built is None:
        return
    model, statics, feet, dynamics = built
    _differ(source, "free_joints", list(data["free_joints"]), list(feet.free))
    try:
        nodes = {ph: {v: np.asarray(data["nodes"][ph][v], float).reshape(lift.intervals + 1, len(feet.free)) for v in ("s", "sd", "sdd")}
                 for ph in PHASES}
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{source}: nodes: {lift.intervals + 1} nodes of the free joints per phase are needed ({exc})") from None
    motion = fine_motion(feet, dynamics, lift, nodes)
    _differ(source, "motion", data["motion"], motion_dict(model, motion))
    check = check_motion(model, statics, lift, motion)
    _differ(source, "fine_check", data["fine_check"], check, floor=1e-3)  # the residual is round-off: 1e-10 N·m tells an edit
    _differ(source, "dynamics_residual_max", data["dynamics_residual_max"], check["dynamics_residual_N_m"], floor=1e-3)
    durations, loads = fatigue_loads(feet, dynamics, lift, nodes)
    _differ(source, "fatigue_loads", data["fatigue_loads"], {"durations_s": durations, "loads": loads})
    _differ(source, "niosh", data["niosh"], lift_niosh(model, lift).to_json_dict())
