"""The lift as an optimal-control problem: direct collocation of a C² motion, inverse dynamics along it.

A cycle has two phases of ``N`` intervals: **carry** (the box moves with the wrist from the pick to the place, ``T_c`` s)
and **return** (empty hands, ``T_r`` s); the hands stop at both ends (q̇ = 0: grasp, release) and the cycle is periodic.
The feet stay flat: q is an explicit function of the free joints ``s`` (:mod:`fatigue_posture.body.feet_fixed`; q3 is
held at 0, it only duplicates the spine and the hip: the q3/q4/q7 redundancy of Section 2). Node variables ``s_k``
(rad), ``ṡ_k``, ``s̈_k``; the acceleration is linear between nodes and the defects are its exact integrals::

    ṡ_{k+1} = ṡ_k + h (s̈_k + s̈_{k+1})/2,
    s_{k+1} = s_k + h ṡ_k + h² (2 s̈_k + s̈_{k+1})/6,

so the motion is a cubic spline defined everywhere (:func:`~fatigue_posture.results.motion.sample_motion`; C² within a phase, C¹ at the pick and the
place), with the torques from the inverse dynamics (:mod:`fatigue_posture.body.inverse_dynamics`) at any time.
Constraints hold at :data:`SAMPLES_PER_INTERVAL` points per interval (torque limits × capacity ``c_i τ_L ≤ τ_i ≤ c_i τ_U``,
Eq. 27, Table 5, c = 1 fresh and ``RC_i`` re-planning; dynamic ZMP, Eq. 29; the effort), :data:`CLEARANCE_SAMPLES`
while carrying (body clear of the level box at the wrist), :data:`LIMIT_SAMPLES` (joint limits, Table 4, of the free,
ankle and MTP joints; not the static hold's Eq. 36–38: a lift bends the knees), and the wrist at the pick and the place.

Objective (dynamic effort): ``J = Σ_phases ∫ Σ_i w_i TL_i(t)² dt`` (trapezoid rule), ``TL_i = τ_i/τ_U,i`` for ``τ ≥ 0``
and ``τ_i/τ_L,i`` below (Eq. 14) over the non-global joints, ``w_i = 1/c_i²``: the predictive-dynamics ∫ Σ (τ/τ_max)² dt
with the fatigue model's strengths. Built once per grid (MX, mapped, expanded to SX: about 15 s at 15 intervals). With
constraints at the nodes only the optimizer exploited the gaps (10× the effort, 1.4× the ankle's strength between
nodes): the sample counts make a converged lift pass the 10× re-check (:mod:`fatigue_posture.results.motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..body.feet_fixed import FeetFixed
from ..body.model import GLOBAL_JOINTS, HumanModel
from ..errors import InputError
from ..limits import MAX_LIFT_INTERVALS
from .nlp import BuiltNLP, Layout, ipopt_options, solver_fields
from ..results.motion import CHECK_FACTOR, PHASES, lift_feet, spline_columns
from .posture import clearance_rows

__all__ = ["LiftProblem", "build_lift_problem", "effort_rate", "smooth_step_guess", "SAMPLES_PER_INTERVAL",
           "LIMIT_SAMPLES"]

#: points of every collocation interval where torques, ZMP and the effort are evaluated (start, 1/3, 2/3)
SAMPLES_PER_INTERVAL = 3
#: points of every interval where the body–box clearance is imposed
CLEARANCE_SAMPLES = 5
#: points of every interval where the joint limits are imposed (rows linear in the motion: cheap; the 10× check's points)
LIMIT_SAMPLES = CHECK_FACTOR
#: the MX graph expanded to SX for IPOPT (build about 15-20 s at 15 intervals; iterations about 3x faster)
EXPAND = True
#: IPOPT options: warm-start settings, so that a re-plan from the previous lift and its multipliers takes about 40
#: iterations instead of about 200 (a cold lift from the smooth-step guess then takes about 180 instead of 80)
_IPOPT = {"tol": 1e-8, "constr_viol_tol": 1e-8, "max_iter": 1500, "mu_init": 1e-3, "warm_start_init_point": "yes",
          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6}


def effort_rate(model: HumanModel, tau, weights):
    """``Σ_i w_i TL_i²`` over the non-global joints (Eq. 14 per direction), dimensionless."""
    lo, hi = model.torque_limits()
    return sum(weights[k] * ca.if_else(tau[k] >= 0, (tau[k] / hi[k]) ** 2, (tau[k] / lo[k]) ** 2)
               for k, name in enumerate(model.joint_names) if name not in GLOBAL_JOINTS)


def _node_function(model: HumanModel, statics, dynamics, feet: FeetFixed, carrying: bool) -> ca.Function:
    """``node(s, sd, sdd, m, capacity)`` → torque rows, ZMP, effort rate and wrist at one sample."""
    ns, n = len(feet.free), model.nq
    s, sd, sdd = (ca.SX.sym(v, ns) for v in ("s", "sd", "sdd"))
    m, cap = ca.SX.sym("m"), ca.SX.sym("capacity", n)
    q, qd, qdd = feet.configuration(s, sd, sdd)
    tau, _, zmp, _, _ = dynamics.inverse_dynamics(q, qd, qdd, m if carrying else 0.0)
    lo, hi = model.torque_limits()
    actuated = [k for k, name in enumerate(model.joint_names) if name not in GLOBAL_JOINTS]
    torque_rows = ca.vertcat(*[(tau[i] - cap[i] * lo[i]) / (cap[i] * (hi[i] - lo[i])) for i in actuated])
    effort = effort_rate(model, tau, 1.0 / cap**2)
    wrist = statics.frames(q)[:, statics.frame_names.index(model.wrist_frame)]
    return ca.Function("lift_node", [s, sd, sdd, m, cap], [torque_rows, zmp, effort, wrist],
                       ["s", "sd", "sdd", "m", "capacity"], ["torque_rows", "zmp", "effort", "wrist"])


def _angles_function(model: HumanModel, feet: FeetFixed) -> ca.Function:
    """``angles(s)`` → the ankle, MTP and free joints' values (affine in ``s`` for the bundled model)."""
    s = ca.SX.sym("s", len(feet.free))
    zero = ca.SX.zeros(len(feet.free))
    q = feet.configuration(s, zero, zero)[0]
    return ca.Function("lift_angles", [s], [ca.vertcat(*[q[model.index(j)] for j in feet.dependent[2:]], s)], ["s"], ["q"])


def _spline_samples(S, SD, SDD, h, fractions):
    """:func:`~fatigue_posture.results.motion.spline_columns` as symbolic matrices (columns in time)."""
    return [ca.horzcat(*v) for v in spline_columns(S, SD, SDD, h, fractions)]


def _clearance_function(model: HumanModel, statics, feet: FeetFixed) -> ca.Function:
    """``clear(s, box_size)`` → the clearance rows of the box at the wrist (every body capsule outside it)."""
    s, size = ca.SX.sym("s", len(feet.free)), ca.SX.sym("box_size", 2)
    zero = ca.SX.zeros(len(feet.free))
    q = feet.configuration(s, zero, zero)[0]
    wrist = statics.frames(q)[:, statics.frame_names.index(model.wrist_frame)]
    return ca.Function("lift_clearance", [s, size], [clearance_rows(statics.clearance(q, wrist, size))], ["s", "box_size"], ["rows"])


@dataclass
class LiftProblem(BuiltNLP):
    """The built lift NLP (:func:`build_lift_problem`): ``intervals`` per phase, motion in the free joints of ``feet``."""

    intervals: int = 0
    clearance: bool = True
    feet: FeetFixed | None = None

    def node_values(self, x) -> dict[str, dict[str, np.ndarray]]:
        """phase → {"s", "sd", "sdd": (N+1) × n_free arrays} of a solution vector."""
        values = self.x.unpack(x)
        assert self.feet is not None
        ns = len(self.feet.free)
        return {ph: {v: values[f"{ph}_{v}"].reshape(self.intervals + 1, ns) for v in ("s", "sd", "sdd")} for ph in PHASES}

    def pack_motion(self, motion: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
        """Inverse of :meth:`node_values`."""
        return self.x.pack({f"{ph}_{v}": np.asarray(motion[ph][v], float).reshape(-1) for ph in PHASES for v in ("s", "sd", "sdd")})


def build_lift_problem(model: HumanModel, statics, dynamics, intervals: int, clearance: bool = True) -> LiftProblem:
    """Build the lift NLP with ``intervals`` collocation intervals per phase (module docstring).

    Parameters: ``box_mass_kg`` (kg), ``pick``, ``place`` (wrist z, y, m), ``durations`` (carry, return, s), ``capacity`` (per
    joint, fraction of strength), ``box_size`` (depth, height, m).
    """
    if not (isinstance(intervals, int) and not isinstance(intervals, bool) and 2 <= intervals <= MAX_LIFT_INTERVALS):
        raise InputError(f"intervals per phase must be an integer in 2 … {MAX_LIFT_INTERVALS}, got {intervals!r}")
    feet = lift_feet(model)
    ns, N = len(feet.free), intervals
    xl = Layout.of(*[(f"{ph}_{v}", ns * (N + 1)) for ph in PHASES for v in ("s", "sd", "sdd")])
    pl = Layout.of(("box_mass_kg", 1), ("pick", 2), ("place", 2), ("durations", 2), ("capacity", model.nq), ("box_size", 2))
    x, p = ca.MX.sym("x", xl.size), ca.MX.sym("p", pl.size)
    xv, pv = {name: x[xl.slice(name)] for name in xl.names}, {name: p[pl.slice(name)] for name in pl.names}
    groups: list[tuple] = []
    objective = 0
    for j, ph in enumerate(PHASES):
        effort, phase_groups = _phase(model, statics, dynamics, feet, ph, xv, pv["durations"][j] / N, pv, N, clearance)
        objective += effort
        groups += phase_groups
    c = {ph: ca.reshape(xv[f"{ph}_s"], ns, N + 1) for ph in PHASES}
    link = ca.vertcat(c["carry"][:, 0] - c["return"][:, N], c["carry"][:, N] - c["return"][:, 0])
    groups.append(("cycle", link, 0.0, 0.0, "periodic cycle: the phases share the pick and place postures"))
    fields = solver_fields("lift", x, p, objective, groups, {**ipopt_options(_IPOPT), "expand": EXPAND})
    lbx, ubx = _motion_bounds(model, feet, xl, N)
    return LiftProblem(name="lift", x=xl, p=pl, lbx=lbx, ubx=ubx, intervals=N, clearance=clearance, feet=feet, **fields)


def _phase(model: HumanModel, statics, dynamics, feet: FeetFixed, ph: str, xv: dict, h, pv: dict, N: int, clearance: bool):
    """One phase's effort (``h ∫`` on the samples, trapezoid rule) and constraint groups (module docstring)."""
    ns = len(feet.free)
    qlo, qhi = model.limits()
    limited = list(feet.dependent[2:]) + list(feet.free)
    dep_lo, dep_hi = (np.array([v[model.index(j)] for j in limited]) for v in (qlo, qhi))
    M = SAMPLES_PER_INTERVAL
    weights = np.full(N * M + 1, 1.0 / M)  # trapezoid rule on the samples, in units of h
    weights[[0, N * M]] = 0.5 / M
    S, SD, SDD = (ca.reshape(xv[f"{ph}_{v}"], ns, N + 1) for v in ("s", "sd", "sdd"))
    dv = SD[:, 1:] - SD[:, :-1] - h * (SDD[:, :-1] + SDD[:, 1:]) / 2
    dq = S[:, 1:] - S[:, :-1] - h * SD[:, :-1] - h**2 * (2 * SDD[:, :-1] + SDD[:, 1:]) / 6
    groups: list[tuple] = [
        (f"{ph}_defects", ca.vertcat(ca.vec(dq), ca.vec(dv)), 0.0, 0.0, f"{ph}: exact integration of the linear acceleration")]
    samples = _spline_samples(S, SD, SDD, h, np.arange(M) / M)
    node = _node_function(model, statics, dynamics, feet, ph == "carry").map(N * M + 1)
    rows, zmp, effort, wrist = node(*samples, pv["box_mass_kg"], pv["capacity"])
    L = LIMIT_SAMPLES
    angles = _angles_function(model, feet).map(N * L + 1)(_spline_samples(S, SD, SDD, h, np.arange(L) / L)[0])
    groups += [
        (f"{ph}_torque_limits", ca.vec(rows), 0.0, 1.0, f"{ph}: torque limits × capacity (Eq. 27, Table 5)"),
        (f"{ph}_zmp", zmp.T, 0.0, 0.0, f"{ph}: dynamic ZMP inside the support (Eq. 29)"),
        (f"{ph}_joint_limits", ca.vec(angles), np.tile(dep_lo, N * L + 1), np.tile(dep_hi, N * L + 1),
         f"{ph}: joint limits (Table 4) at {L} points of every interval (the ankle and MTP joints keep the feet flat)",
         tuple(limited) * (N * L + 1))]
    if ph == "carry" and clearance:
        C = CLEARANCE_SAMPLES
        clear_at = _clearance_function(model, statics, feet).map(N * C + 1)
        clear = clear_at(_spline_samples(S, SD, SDD, h, np.arange(C) / C)[0], pv["box_size"])
        groups.append(("clearance", ca.vec(clear), 0.0, np.inf, "carry: body clear of the box at the wrist"))
    if ph == "carry":  # the return's ends are the carry's (the cycle rows): no duplicate equalities
        groups.append(("wrist", ca.vertcat(wrist[:, 0] - pv["pick"], wrist[:, N * M] - pv["place"]), 0.0, 0.0,
                       "wrist at the pick at the start, at the place at the end of the carry"))
    return h * ca.dot(ca.DM(weights), effort.T), groups


def _motion_bounds(model: HumanModel, feet: FeetFixed, xl: Layout, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``lbx, ubx``: the free joints within their limits at the nodes, the rates free but 0 at the pick and the place."""
    ns = len(feet.free)
    qlo, qhi = model.limits()
    lbx, ubx = np.full(xl.size, -np.inf), np.full(xl.size, np.inf)
    free_lo, free_hi = (np.array([v[model.index(n)] for n in feet.free]) for v in (qlo, qhi))
    for ph in PHASES:
        lbx[xl.slice(f"{ph}_s")], ubx[xl.slice(f"{ph}_s")] = np.tile(free_lo, N + 1), np.tile(free_hi, N + 1)
        for k in (0, N):  # the hands stop at the pick and the place
            rows = slice(xl.slice(f"{ph}_sd").start + k * ns, xl.slice(f"{ph}_sd").start + (k + 1) * ns)
            lbx[rows] = ubx[rows] = 0.0
    return lbx, ubx


def smooth_step_guess(q_start: np.ndarray, q_end: np.ndarray, duration: float, intervals: int) -> dict[str, np.ndarray]:
    """Nodes of ``q_start → q_end`` along the quintic smooth step ``10s³ − 15s⁴ + 6s⁵`` (rest at both ends)."""
    s, d = np.linspace(0.0, 1.0, intervals + 1)[:, None], (np.asarray(q_end, float) - np.asarray(q_start, float))[None, :]
    return {"s": q_start + d * (10 * s**3 - 15 * s**4 + 6 * s**5), "sd": d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
            "sdd": d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2}
