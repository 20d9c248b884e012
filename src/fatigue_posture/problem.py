"""Building the posture–fatigue NLPs (Section 4 of the paper), separate from solving.

Two formulations share the posture part (Eq. 26–30, 36–38):

* ``"paper"`` — the paper's design vector (Eq. 25): q, the B-spline control
  points of M_R, M_A, M_F for each fatigue joint, and T. The 3CC equations are
  collocated on a uniform time grid (paper: 11 points, step T/10).
* ``"converged"`` — an exact reduction for a held posture: the target loads
  are constant in time, so the 3CC state of each joint has a closed form
  (piecewise exponential, regimes Eq. 13 then Eq. 11), and the endurance of
  joint i is set by its own target load. The NLP is over (q, T) only, with
  one exact failure-margin constraint ``RC_i(T) − TL_i ≥ 0`` per joint; the
  discretization error is zero, so T does not depend on any grid.

Consistent statement of the paper's equalities (``"paper"``): imposing
unity (Eq. 34) at every grid point together with all three compartment
equations (Eq. 31–33) and all three initial conditions (Eq. 40–42) gives
linearly dependent equalities (the sum of Eq. 31–33 is d/dt of Eq. 34), which
violates the constraint qualification a Newton-type solver relies on. We
impose unity on the control points (the B-spline partition of unity then
carries it to every t), Eq. 31 and 32 at the grid points (Eq. 33 follows
from them and unity), and the initial conditions of M_A and M_R (M_F(0)
follows). Likewise the feet: the ankle point (z, y) and the ball height y are
imposed; the ball's forward position then follows from the fixed foot
length.

Task data that change between cases (box mass, wrist target, fatigue
parameters, initial state) are NLP parameters, so a built problem is reused
across cases without rebuilding; bounds (lower-body ranges, support) are
passed at solve time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from .fatigue import target_load_casadi
from .model import GLOBAL_JOINTS, HumanModel
from .params import PaperParameters
from .statics import Statics

__all__ = [
    "Task",
    "BuiltProblem",
    "build_problem",
    "failure_margin",
    "FORMULATIONS",
    "FeasibilityStage",
    "build_forever_problem",
    "infinite_endurance_limit",
    "build_feasibility_stages",
    "FATIGUE_JOINTS_DEFAULT",
]

FORMULATIONS = ("paper", "converged")
#: the five joints with published 3CC parameters (Table 3), in the paper's order
FATIGUE_JOINTS_DEFAULT = ("spine", "shoulder", "elbow", "knee", "ankle")
_T_MIN_S = 1e-2
_T_MAX_S = 1e5
_TL_FLOOR = 1e-9  # keeps logarithms finite when a joint carries no load


@dataclass(frozen=True)
class Task:
    """One box-carrying task (defaults: the paper's, Sections 4.3.3–4.3.11).

    Attributes:
        box_mass: box mass, kg.
        wrist_z, wrist_y: wrist (box) position, m.
        fatigue: joint name → (F, R) in 1/s, for the joints whose fatigue is
            modelled (default Table 3: spine, shoulder, elbow, knee, ankle).
        L_D, L_R: 3CC development and relaxation factors, 1/s.
        initial_state: (M_R, M_A, M_F) at t = 0 for every fatigue joint.
        lower_body_reference: joint → reference angle of Eq. 36–38, rad.
        lower_body_half_range: half width of the Eq. 36–38 ranges, rad.
        support: (heel z, toe z) of the support segment, m.
        coupled_failure_tolerance: ε of Eq. 39.
    """

    box_mass: float
    wrist_z: float
    wrist_y: float
    fatigue: Mapping[str, tuple[float, float]]
    L_D: float
    L_R: float
    initial_state: tuple[float, float, float]
    lower_body_reference: Mapping[str, float]
    lower_body_half_range: float
    support: tuple[float, float]
    coupled_failure_tolerance: float

    @classmethod
    def from_params(cls, params: PaperParameters, **overrides) -> "Task":
        """The paper's task from the parameter file; keyword overrides replace fields."""
        t = params.task
        base = cls(
            box_mass=t.box_mass,
            wrist_z=t.wrist_z,
            wrist_y=t.wrist_y,
            fatigue={n: (params.fatigue.joints[n].F, params.fatigue.joints[n].R) for n in FATIGUE_JOINTS_DEFAULT},
            L_D=params.fatigue.L_D,
            L_R=params.fatigue.L_R,
            initial_state=(t.initial_MR, t.initial_MA, t.initial_MF),
            lower_body_reference=dict(t.lower_body_reference),
            lower_body_half_range=t.lower_body_half_range,
            support=(params.foot.heel_z, params.foot.toe_z),
            coupled_failure_tolerance=t.coupled_failure_tolerance,
        )
        return replace(base, **overrides) if overrides else base

    @classmethod
    def from_dict(cls, data: Mapping) -> "Task":
        """Inverse of ``dataclasses.asdict`` (as stored in a result's ``inputs["task"]``)."""
        d = dict(data)
        d["fatigue"] = {k: tuple(v) for k, v in d["fatigue"].items()}
        d["initial_state"] = tuple(d["initial_state"])
        d["support"] = tuple(d["support"])
        d["lower_body_reference"] = dict(d["lower_body_reference"])
        return cls(**d)

    @property
    def fatigue_joints(self) -> tuple[str, ...]:
        return tuple(self.fatigue)

    def validate(self) -> None:
        """Raise ValueError with one line naming the bad field and the valid range."""
        for name, value in (("box mass", self.box_mass), ("wrist z", self.wrist_z), ("wrist y", self.wrist_y)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value}")
        if self.box_mass < 0:
            raise ValueError(f"box mass must be >= 0 kg, got {self.box_mass}")
        mr, ma, mf = self.initial_state
        if min(self.initial_state) < 0 or max(self.initial_state) > 1 or abs(mr + ma + mf - 1) > 1e-9:
            raise ValueError(f"initial state (M_R, M_A, M_F) must be in [0, 1] and sum to 1, got {self.initial_state}")
        for name, (f, r) in self.fatigue.items():
            if not (f > 0 and r > 0 and math.isfinite(f) and math.isfinite(r)):
                raise ValueError(f"fatigue parameters of {name} must be positive finite F, R (1/s), got F={f}, R={r}")
        if not (self.L_D > 0 and self.L_R > 0):
            raise ValueError(f"L_D and L_R must be > 0 1/s, got {self.L_D}, {self.L_R}")
        if not self.support[0] < self.support[1]:
            raise ValueError(f"support segment must have heel z < toe z, got {self.support}")

    def parameter_vector(self, joints: Sequence[str]) -> np.ndarray:
        """NLP parameter vector [m, wrist z, wrist y, L_D, L_R, M_R0, M_A0, M_F0, F_1, R_1, …] for ``joints``."""
        missing = [j for j in joints if j not in self.fatigue]
        if missing:
            raise ValueError(f"task has no fatigue parameters for {', '.join(missing)}")
        vals = [self.box_mass, self.wrist_z, self.wrist_y, self.L_D, self.L_R, *self.initial_state]
        for j in joints:
            vals.extend(self.fatigue[j])
        return np.array(vals, dtype=float)


def failure_margin(T, TL, F, R, L_D, L_R, MR0, MA0, MF0):
    """Exact failure margin RC(T) − TL of the 3CC model under a constant load (CasADi).

    Under a constant target load the 3CC model (Eq. 8–13) is linear in each
    regime. From a state with M_A ≥ TL it is in regime Eq. 13 (C = L_R (TL −
    M_A)) until M_A falls to TL at t_s, then in regime Eq. 11 (C = L_D (TL −
    M_A)) until failure; from M_A < TL it starts in Eq. 11 (t_s = 0). In
    either regime, with L the active factor and k = L + F,

        M_A(t) = a∞ + (a₀ − a∞) e^{−kτ},           a∞ = L·TL/k,
        M_F(t) = f∞ + c₁ e^{−kτ} + c₂ e^{−Rτ},     f∞ = F a∞/R,
        c₁ = F (a₀ − a∞)/(R − k),  c₂ = M_F0 − f∞ − c₁,

    with τ the time since the regime began, and
    t_s = ln((M_A0 − a∞)/(TL − a∞))/k for the Eq. 13 phase. Since
    M_R + M_A + M_F = 1, RC(T) − TL = 1 − M_F(T) − TL. The task fails when
    this reaches zero (entry into regime Eq. 12). Works on floats and on
    CasADi symbols (exact derivatives).

    Args:
        T: time, s. TL: target load (0, 1]. F, R, L_D, L_R: 1/s.
        MR0, MA0, MF0: initial state (sums to one).
    """
    TL = ca.fmax(TL, _TL_FLOOR)

    def phase(tau, a0, mf0, L):
        k = L + F
        a_inf = L * TL / k
        f_inf = F * a_inf / R
        c1 = F * (a0 - a_inf) / (R - k)
        c2 = mf0 - f_inf - c1
        ma = a_inf + (a0 - a_inf) * ca.exp(-k * tau)
        mf = f_inf + c1 * ca.exp(-k * tau) + c2 * ca.exp(-R * tau)
        return ma, mf

    k13 = L_R + F
    a13 = L_R * TL / k13
    ratio = ca.fmax((MA0 - a13) / (TL - a13), 1.0)
    t_s = ca.if_else(MA0 >= TL, ca.log(ratio) / k13, 0.0)
    _, mf_13_T = phase(T, MA0, MF0, L_R)
    ma_s, mf_s = phase(t_s, MA0, MF0, L_R)
    a0_11 = ca.if_else(MA0 >= TL, ma_s, MA0)
    mf0_11 = ca.if_else(MA0 >= TL, mf_s, MF0)
    _, mf_11_T = phase(T - t_s, a0_11, mf0_11, L_D)
    mf_T = ca.if_else(T < t_s, mf_13_T, mf_11_T)
    return 1 - mf_T - TL


@dataclass
class BuiltProblem:
    """A built NLP: the CasADi solver and everything needed to call and read it.

    Attributes:
        formulation: ``"paper"`` or ``"converged"``.
        solver: ``casadi.nlpsol`` Function (IPOPT).
        nx: number of design variables.
        lbx, ubx: default variable bounds (joint limits ∩ lower-body ranges,
            control points in [0, 1], T range).
        lbg, ubg: constraint bounds.
        groups: constraint group name → (slice into g, description with the
            paper's equation), used to name the constraint that cannot be met.
        fatigue_joints: fatigue joints in the order used by the NLP.
        unpack: Function x → (q, T) (T in s).
        log_T: the last design variable is ln T (converged) rather than T.
        T_bounds: (lower, upper) bound of T, s; a solution at the upper bound
            means "held at least that long".
        spline: for ``"paper"``: dict with ``m`` (control points) and the grid.
        builder_args: the arguments that built it.
    """

    formulation: str
    solver: ca.Function
    nx: int
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    groups: dict
    fatigue_joints: tuple[str, ...]
    unpack: ca.Function
    g_function: ca.Function
    log_T: bool = False
    T_bounds: tuple[float, float] = (_T_MIN_S, _T_MAX_S)
    spline: dict = field(default_factory=dict)
    builder_args: dict = field(default_factory=dict)
    feasibility_stages: list = field(default_factory=list, repr=False)
    forever: dict = field(default_factory=dict, repr=False)

    def bounds_for(self, model: HumanModel, task: Task) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Variable and constraint bounds for ``task`` (lower-body ranges, support)."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        q_lo, q_hi = _posture_bounds(model, task)
        lbx[: model.nq], ubx[: model.nq] = q_lo, q_hi
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        zmp = self.groups["zmp"][0]
        lbg[zmp], ubg[zmp] = task.support
        if "coupled_failure" in self.groups:
            s = self.groups["coupled_failure"][0]
            lbg[s], ubg[s] = -task.coupled_failure_tolerance, task.coupled_failure_tolerance
        return lbx, ubx, lbg, ubg


@dataclass
class FeasibilityStage:
    """A posture-only NLP with a subset of the constraints, to name what makes a task infeasible.

    Attributes:
        name: the constraint group added by this stage.
        reason: what it means when this stage is the first infeasible one.
        solver: IPOPT over q with parameters [m, wrist z, wrist y].
        lbg, ubg, groups: as in :class:`BuiltProblem`.
    """

    name: str
    reason: str
    solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    groups: dict


def build_feasibility_stages(model: HumanModel, statics: Statics) -> list[FeasibilityStage]:
    """Three nested posture problems: reach (feet + wrist), + balance (ZMP), + strength (torques).

    The first one without a feasible point names the constraint the task
    cannot meet; fatigue constraints come after all three.
    """
    par = ca.SX.sym("p", 3)
    q = ca.SX.sym("q", model.nq)
    _, groups = _posture_constraints(model, statics, q, par[0], par[1], par[2])
    by_name = {g[0]: g for g in groups}
    plan = [
        (["feet", "wrist"], "wrist", "the wrist target is out of reach with the feet in place"),
        (["feet", "wrist", "zmp"], "zmp", "the posture cannot keep the ZMP inside the foot support"),
        (["feet", "wrist", "zmp", "torque_limits"], "torque_limits", "the box is too heavy for the joint strengths"),
    ]
    stages = []
    for names, added, reason in plan:
        g, lbg, ubg, index = _stack([by_name[n] for n in names])
        solver = ca.nlpsol(
            f"feasibility_{added}",
            "ipopt",
            {"x": q, "p": par, "f": _regularization(model, q, 1e-3), "g": g},
            {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 500},
        )
        stages.append(FeasibilityStage(added, reason, solver, lbg, ubg, index))
    return stages


def infinite_endurance_limit(F, R, L_D):
    """Target load below which a constant load is held forever (CasADi or float).

    In the Eq. 11 steady state M_A* = L_D·TL/(L_D + F) and M_F* = F·M_A*/R;
    the joint never fails when M_F* < 1 − TL, i.e.
    TL < TL_c = R (L_D + F) / (R (L_D + F) + F L_D).
    """
    return R * (L_D + F) / (R * (L_D + F) + F * L_D)


def build_forever_problem(model: HumanModel, statics: Statics, fatigue_joints: Sequence[str]) -> dict:
    """NLP over (q, δ): maximize δ s.t. the posture constraints and TL_i ≤ (1 − δ) TL_c,i for every joint.

    δ > 0 at the optimum means some posture keeps every fatigue joint below
    its infinite-endurance limit: the task can be held forever (confirmed by
    the exact simulator before it is reported). Parameters as in
    :meth:`Task.parameter_vector`.
    """
    n = len(fatigue_joints)
    par = ca.SX.sym("p", 8 + 2 * n)
    q = ca.SX.sym("q", model.nq)
    delta = ca.SX.sym("delta")
    tau, groups = _posture_constraints(model, statics, q, par[0], par[1], par[2])
    lo_t, hi_t = model.torque_limits()
    rows = []
    for i, j in enumerate(fatigue_joints):
        k = model.index(j)
        tl = target_load_casadi(tau[k], lo_t[k], hi_t[k])
        rows.append(tl - (1 - delta) * infinite_endurance_limit(par[8 + 2 * i], par[9 + 2 * i], par[3]))
    groups.append(("forever", ca.vertcat(*rows), -np.inf, 0.0, "every target load below its endurance limit"))
    g, lbg, ubg, index = _stack(groups)
    x = ca.vertcat(q, delta)
    solver = ca.nlpsol(
        "forever",
        "ipopt",
        {"x": x, "p": par, "f": -delta + _regularization(model, q, 1e-6), "g": g},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9, "ipopt.max_iter": 1000},
    )
    return {"solver": solver, "lbg": lbg, "ubg": ubg, "groups": index}


def _posture_bounds(model: HumanModel, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """Table 4 limits intersected with the lower-body ranges of Eq. 36–38 (rad, m)."""
    lo, hi = model.limits()
    for name, ref in task.lower_body_reference.items():
        k = model.index(name)
        lo[k] = max(lo[k], ref - task.lower_body_half_range)
        hi[k] = min(hi[k], ref + task.lower_body_half_range)
        if lo[k] > hi[k]:
            raise ValueError(
                f"lower-body range of {name} ({math.degrees(ref):.1f} ± {math.degrees(task.lower_body_half_range):.1f} deg)"
                " does not overlap its joint limits"
            )
    return lo, hi


def _posture_constraints(model: HumanModel, statics: Statics, q, m, wrist_z, wrist_y):
    """Torque (Eq. 27), feet (Eq. 28), ZMP (Eq. 29) and wrist (Eq. 30) constraints, and the torques."""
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
        ("torque_limits", tau_norm, 0.0, 1.0, "normalized torque limits (Eq. 27, Table 5)"),
        ("feet", feet, 0.0, 0.0, "feet flat on the ground at the given place (Eq. 28)"),
        ("zmp", zmp, 0.0, 0.0, "ZMP inside the foot support segment (Eq. 29)"),
        ("wrist", wrist_res, 0.0, 0.0, "wrist at the box position (Eq. 30)"),
    ]
    return tau, groups


def _stack(groups):
    g, lbg, ubg, index = [], [], [], {}
    start = 0
    for name, expr, lo, hi, desc in groups:
        n = expr.shape[0]
        g.append(expr)
        lbg.extend(np.broadcast_to(lo, n).tolist())
        ubg.extend(np.broadcast_to(hi, n).tolist())
        index[name] = (slice(start, start + n), desc)
        start += n
    return ca.vertcat(*g), np.array(lbg, float), np.array(ubg, float), index


def _regularization(model: HumanModel, q, weight: float):
    """Tiny secondary objective making the posture unique (q3/q4/q7 redundancy, free MTP)."""
    return weight * (q[model.index(GLOBAL_JOINTS[2])] ** 2 + q[model.index("mtp")] ** 2)


def build_problem(
    model: HumanModel,
    statics: Statics,
    formulation: str = "converged",
    fatigue_joints: Sequence[str] = FATIGUE_JOINTS_DEFAULT,
    grid_points: int | None = None,
    control_points: int | None = None,
    ipopt_options: Mapping[str, object] | None = None,
    regularization: float = 1e-6,
    T_scale: float = 10.0,
    bounded_control_points: bool = True,
) -> BuiltProblem:
    """Build the NLP of one formulation (see the module docstring).

    Args:
        model, statics: the human model and its statics functions.
        formulation: ``"paper"`` or ``"converged"``.
        fatigue_joints: joints with a 3CC model (each needs F, R in the task).
        grid_points: collocation points of the paper formulation (default:
            the paper's 11).
        control_points: B-spline control points (default: the paper's 13).
        ipopt_options: extra IPOPT options.
        regularization: weight of the secondary objective q3² + q10² (rad²),
            relative to the main objective (−ln T for ``"converged"``,
            −T/T_scale for ``"paper"``); it picks one posture out of the
            redundant family without changing T measurably.
        T_scale: s, scaling of the paper formulation's objective −T/T_scale.
        bounded_control_points: keep the paper formulation's control points in
            [0, 1] (then, by the convex-hull property, every compartment stays
            in [0, 1] at every t). The paper does not say; False lets the
            spline leave [0, 1] between grid points.

    Returns:
        A :class:`BuiltProblem`.
    """
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {', '.join(FORMULATIONS)} (got {formulation!r})")
    if formulation == "converged" and (grid_points is not None or control_points is not None):
        raise ValueError("grid points and control points apply to the paper formulation only (--formulation paper)")
    fatigue_joints = tuple(fatigue_joints)
    for j in fatigue_joints:
        model.index(j)
    n = len(fatigue_joints)
    nq = model.nq
    par = ca.SX.sym("p", 8 + 2 * n)
    m, wz, wy, L_D, L_R, MR0, MA0, MF0 = (par[i] for i in range(8))
    F = [par[8 + 2 * i] for i in range(n)]
    R = [par[9 + 2 * i] for i in range(n)]
    lo_t, hi_t = model.torque_limits()

    q = ca.SX.sym("q", nq)
    T = ca.SX.sym("T")
    tau, groups = _posture_constraints(model, statics, q, m, wz, wy)
    TL = [target_load_casadi(tau[model.index(j)], lo_t[model.index(j)], hi_t[model.index(j)]) for j in fatigue_joints]
    spline_info: dict = {}
    log_T = formulation == "converged"
    if log_T:
        # design variable ln T: endurance spans 1e-2 … 1e5 s (a light box is held
        # forever), and max ln T has the same maximizer as max T, well scaled
        s_T = ca.SX.sym("lnT")
        T = ca.exp(s_T)
        x = ca.vertcat(q, s_T)
        margins = ca.vertcat(*[failure_margin(T, TL[i], F[i], R[i], L_D, L_R, MR0, MA0, MF0) for i in range(n)])
        groups.append(("failure_margin", margins, 0.0, np.inf, "residual capacity ≥ target load until T (Eq. 35, 39)"))
        lbx_extra, ubx_extra = [math.log(_T_MIN_S)], [math.log(_T_MAX_S)]
        objective = -s_T
    else:
        from . import splines

        disc = model.params.discretization
        mcp = control_points or disc.control_points
        ngrid = grid_points or disc.grid_points
        if ngrid < 2 or mcp < disc.spline_degree + 1:
            raise ValueError(
                f"the paper formulation needs >= 2 grid points and >= {disc.spline_degree + 1} control points"
                f" (got {ngrid} and {mcp})"
            )
        if mcp < ngrid + 2:
            # per joint: 3m unknowns, m (unity) + 2 (initial) + 2·ngrid (Eq. 31–32) equalities
            raise ValueError(
                f"control points ({mcp}) must be at least grid points + 2 ({ngrid + 2}): with fewer, the compartment"
                " equations outnumber the spline's degrees of freedom"
            )
        P = ca.SX.sym("P", mcp, 3 * n)  # columns: MR_1..MR_n, MA_1..MA_n, MF_1..MF_n
        x = ca.vertcat(q, ca.vec(P), T)
        fractions = np.linspace(0.0, 1.0, ngrid)
        res_r, res_a, unity, rc, init, final = [], [], [], [], [], []
        for i in range(n):
            rates = SimpleNamespace(F=F[i], R=R[i], L_D=L_D, L_R=L_R)  # symbolic NLP parameters
            e = splines.joint_constraint_expressions(
                P[:, i], P[:, n + i], P[:, 2 * n + i], T, TL[i], rates, mcp, disc.spline_degree, fractions,
                (MR0, MA0, MF0),
            )
            res_r.append(e["ode_R"])  # Eq. 31 at the grid points (C of Eq. 11–13, exact switching)
            res_a.append(e["ode_A"])  # Eq. 32 (Eq. 33 follows from these and unity)
            unity.append(e["unity"])  # Eq. 34 on the control points
            rc.append(e["rc"])  # Eq. 35 at the grid points
            init.append(e["initial"][:2])  # Eq. 40–41 (Eq. 42 by unity)
            final.append(e["failure"])  # RC(T) − TL(T): M(T) = last control point
        groups += [
            ("compartment_R", ca.vertcat(*res_r), 0.0, 0.0, "resting compartment equation (Eq. 31)"),
            ("compartment_A", ca.vertcat(*res_a), 0.0, 0.0, "active compartment equation (Eq. 32)"),
            ("unity", ca.vertcat(*unity), 0.0, 0.0, "unit summation (Eq. 34)"),
            ("residual_capacity", ca.vertcat(*rc), 0.0, np.inf, "residual capacity ≥ target load (Eq. 35)"),
            ("initial_state", ca.vertcat(*init), 0.0, 0.0, "initial compartments (Eq. 40–42)"),
            ("coupled_failure", splines.coupled_failure_product(final), 0.0, 0.0, "coupled failure (Eq. 39)"),
        ]
        lbx_extra = [0.0 if bounded_control_points else -np.inf] * (mcp * 3 * n) + [_T_MIN_S]
        ubx_extra = [1.0 if bounded_control_points else np.inf] * (mcp * 3 * n) + [_T_MAX_S]
        spline_info = {"control_points": mcp, "grid_points": ngrid, "degree": disc.spline_degree, "fractions": fractions}
    g, lbg, ubg, index = _stack(groups)
    if not log_T:
        objective = -T / T_scale
    f = objective + _regularization(model, q, regularization)
    nlp = {"x": x, "p": par, "f": f, "g": g}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-9,
        "ipopt.constr_viol_tol": 1e-9,
        "ipopt.max_iter": 3000,
        "ipopt.acceptable_iter": 0,  # no early "acceptable level" stop: converge to tol or report failure
        "ipopt.linear_solver": "mumps",
    }
    for k, v in (ipopt_options or {}).items():
        opts[k if k.startswith("ipopt.") or k in ("print_time",) else f"ipopt.{k}"] = v
    solver = ca.nlpsol(f"posture_{formulation}", "ipopt", nlp, opts)
    q_lo, q_hi = model.limits()
    lbx = np.concatenate([q_lo, lbx_extra])
    ubx = np.concatenate([q_hi, ubx_extra])
    return BuiltProblem(
        formulation=formulation,
        solver=solver,
        nx=int(x.shape[0]),
        lbx=lbx,
        ubx=ubx,
        lbg=lbg,
        ubg=ubg,
        groups=index,
        fatigue_joints=fatigue_joints,
        unpack=ca.Function("unpack", [x], [q, T], ["x"], ["q", "T"]),
        g_function=ca.Function("g", [x, par], [g], ["x", "p"], ["g"]),
        log_T=log_T,
        spline=spline_info,
        builder_args={
            "formulation": formulation,
            "fatigue_joints": list(fatigue_joints),
            "grid_points": spline_info.get("grid_points"),
            "control_points": spline_info.get("control_points"),
            "regularization": regularization,
            "bounded_control_points": bounded_control_points,
        },
    )

