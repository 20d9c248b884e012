"""The three-compartment controller (3CC) model of the paper's Section 3.2, written once.

Each fatigue joint has resting ``M_R``, active ``M_A`` and fatigued ``M_F`` fractions of its strength,
``M_R + M_A + M_F = 1`` (Eq. 34), with the flows (Eq. 8–10) and the drive ``C(t)`` (fraction/s, Eq. 11–13)::

    dM_R/dt = -C(t) + R·M_F                                   (8)
    dM_A/dt =  C(t) - F·M_A                                   (9)
    dM_F/dt =  F·M_A - R·M_F                                  (10)
    M_A < TL and M_R > TL - M_A:  C = L_D·(TL - M_A)          (11)
    M_A < TL and M_R < TL - M_A:  C = L_D·M_R                 (12)
    M_A >= TL:                    C = L_R·(TL - M_A)          (13)

and the target load ``TL`` of Eq. 14. ``F``, ``R`` (Table 3), ``L_D``, ``L_R`` (Section 3.2) are rates in 1/s;
times are in s. ``C`` is continuous across the regimes (no sliding modes). Failure (Section 4.3.8): the residual
capacity ``RC = M_R + M_A = 1 - M_F`` drops below ``TL``; for a constant ``TL`` exactly the entry into regime 12.

The functions take numbers, numpy arrays or CasADi expressions (:func:`.backend.backend_of`), so the optimizer's
constraints and the simulators share one statement of the maths; ``p`` is anything with ``F``, ``R``, ``L_D``,
``L_R`` (a :class:`ThreeCompartmentParams`, or a namespace of CasADi symbols).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from collections.abc import Sequence

from ..errors import InputError, shown
from ..params import PaperParameters, load_parameters
from .backend import backend_of, is_casadi

__all__ = ["Regime", "ThreeCompartmentParams", "InitialSpec", "target_load", "joint_target_load", "activation_drive",
           "derivatives", "steady_state", "infinite_endurance_threshold", "failure_margin", "constant_load_state",
           "initial_state", "full_state", "validate_target_load", "is_real", "SUM_TOL", "TL_FLOOR", "BOUNDARY_TOL",
           "joint_params", "leaves_downward", "R_RULES", "R_THRESHOLD", "recovery_rate", "regime_system", "relax_time"]

InitialSpec = str | Sequence[float]

#: allowed |M_R + M_A + M_F - 1| of a user-supplied state
SUM_TOL = 1e-9
#: smallest target load used inside logarithms (an unloaded joint is held forever)
TL_FLOOR = 1e-9
#: a state this close to a regime boundary is on it
BOUNDARY_TOL = 1e-15
#: when the 3CC-r rest multiplier ``r`` applies (Looft, Herkert & Frey-Law 2018; see :func:`recovery_rate`)
R_RULES = ("rest", "threshold", "relaxing")
#: target load at or below which the ``"threshold"`` rule counts the muscle as resting (fraction)
R_THRESHOLD = 0.01


class Regime(IntEnum):
    """The three cases of ``C(t)``, numbered by the paper's equation."""

    DEVELOP = 11  #: Eq. 11, ``C = L_D (TL - M_A)``: the deficit is recruited from M_R
    EXHAUSTED = 12  #: Eq. 12, ``C = L_D M_R``: M_R cannot cover the deficit (failed)
    RELAX = 13  #: Eq. 13, ``C = L_R (TL - M_A) <= 0``: excess M_A relaxes into M_R


def is_real(x) -> bool:
    """``x`` is a finite ``int`` or ``float`` (a ``bool`` is not a number here)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def target_load(tau, torque_lower: float, torque_upper: float):
    """Target load of Eq. 14: ``tau/tau_U`` for ``tau >= 0``, ``tau/tau_L`` for ``tau < 0`` (dimensionless, >= 0). ``tau`` (N·m, N for
    prismatic joints) is a number, an array or a CasADi expression, and so is the result; above 1 the torque exceeds the strength. The Table
    5 limits, N·m, must satisfy ``tau_L < 0 < tau_U`` (InputError otherwise)."""
    if not (torque_lower < 0.0 < torque_upper):
        raise InputError(f"torque limits must satisfy torque_lower < 0 < torque_upper, got ({torque_lower}, {torque_upper})")
    xp = backend_of(tau)
    (tau,) = xp.arrays(tau)
    return xp.finish(xp.where(tau >= 0, tau / torque_upper, tau / torque_lower))


def joint_target_load(tau, joint: str, parameters: PaperParameters | None = None):
    """Eq. 14 with the Table 5 limits of ``joint`` (numbers, arrays or CasADi)."""
    j = (parameters or load_parameters()).joint(joint)
    return target_load(tau, j.torque_lower, j.torque_upper)


def validate_target_load(TL) -> float:
    """A constant target load as a float in (0, 1]; InputError otherwise."""
    try:
        tl = float(TL)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"target load must be a number in (0, 1], got {shown(TL)}") from None
    if not (math.isfinite(tl) and 0.0 < tl <= 1.0):
        raise InputError(f"constant target load must be in (0, 1] (fraction of strength, Eq. 14), got {shown(TL)}; "
                         "TL > 1 exceeds the strength (fails at once), TL <= 0 is no load")
    return tl


@dataclass(frozen=True)
class ThreeCompartmentParams:
    """3CC (or 3CC-r) parameters of one joint.

    Attributes:
        F, R: fatigue and recovery coefficients, 1/s (Table 3).
        L_D, L_R: force development and relaxation factors, 1/s (Section 3.2).
        joint: joint name, informative only.
        r: 3CC-r rest recovery multiplier (> 0): ``M_F`` recovers at ``r·R`` while the muscle rests (Looft,
            Herkert & Frey-Law 2018); ``r = 1`` is the plain 3CC model exactly (``R·1.0 == R``).
        r_rule: when the muscle counts as resting, one of :data:`R_RULES` (:func:`recovery_rate`).
    """

    F: float
    R: float
    L_D: float
    L_R: float
    joint: str = ""
    r: float = 1.0
    r_rule: str = "rest"

    def __post_init__(self) -> None:
        for name in ("F", "R", "L_D", "L_R", "r"):
            v = getattr(self, name)
            if not (is_real(v) and v > 0.0):
                what = "the 3CC-r rest multiplier r must be a finite number > 0" if name == "r" else (
                    f"3CC parameter {name} must be a finite positive rate in 1/s")
                raise InputError(f"{what}, got {v!r}")
        if self.r_rule not in R_RULES:
            raise InputError(f"3CC-r rule must be one of {', '.join(R_RULES)}, got {self.r_rule!r}")
        if self.r_rule == "threshold" and self.r != 1.0 and not R_THRESHOLD < infinite_endurance_threshold(self):
            raise InputError(
                f"3CC-r threshold rule: {self.joint or 'the joint'}'s endurance limit "
                f"{infinite_endurance_threshold(self):.4g} is not above TL = {R_THRESHOLD:g}; use the rest rule")

    @classmethod
    def from_parameters(cls, joint: str, parameters: PaperParameters | None = None, *, F: float | None = None,
                        R: float | None = None, L_D: float | None = None, L_R: float | None = None, r: float = 1.0,
                        r_rule: str = "rest") -> ThreeCompartmentParams:
        """The parameters of ``joint`` from the parameter file (Table 3, Section 3.2). Any of ``F``, ``R``, ``L_D``, ``L_R`` given overrides
        the file; ``r`` and ``r_rule`` make it a 3CC-r record (default ``r = 1``: plain 3CC). A joint without Table 3 values (the paper's
        hip) needs both ``F`` and ``R``; an unknown joint, or missing ``F``/``R`` there, is an InputError."""
        p = parameters or load_parameters()
        F, R = _table3_rates(joint, p, F, R)
        return cls(F=F, R=R, L_D=float(L_D if L_D is not None else p.fatigue.L_D),
                   L_R=float(L_R if L_R is not None else p.fatigue.L_R), joint=joint, r=float(r), r_rule=r_rule)


def _table3_rates(joint: str, p: PaperParameters, F: float | None, R: float | None) -> tuple[float, float]:
    table = p.fatigue.joints
    row = table.get(joint)
    if row is None:
        if joint not in p.joint_names:
            raise InputError(f"unknown joint {joint!r}; joints with fatigue parameters: {', '.join(table)}; "
                             f"all joints: {', '.join(p.joint_names)}")
        if F is None or R is None:
            raise InputError(f"joint {joint!r} has no fatigue parameters in {p.source_file or 'the parameter file'} "
                             f"(Table 3 covers: {', '.join(table)}); pass both F and R (1/s) to use it")
        return float(F), float(R)
    return float(F if F is not None else row.F), float(R if R is not None else row.R)


def joint_params(params: ThreeCompartmentParams | str, parameters: PaperParameters | None = None) -> ThreeCompartmentParams:
    """``params`` itself, or the parameters of the joint named ``params`` from the parameter file."""
    if isinstance(params, ThreeCompartmentParams):
        return params
    if isinstance(params, str):
        return ThreeCompartmentParams.from_parameters(params, parameters)
    raise TypeError(f"expected ThreeCompartmentParams or a joint name, got {type(params).__name__}")


def leaves_downward(ma: float, mf: float, TL: float, p: ThreeCompartmentParams, dtl: float = 0.0, d2tl: float = 0.0) -> bool:
    """On ``RC = TL`` (with ``M_A < TL``): does ``RC - TL`` decrease, i.e. is regime 12 entered?

    Decided by the first non-zero of ``(RC - TL)' = R M_F - F M_A - TL'`` and ``(RC - TL)'' = -(F M_A' - R M_F')
    - TL''`` with ``M_A' = L_D M_R - F M_A`` (``C`` is the same on both sides) and ``M_F' = F M_A - R M_F``.
    """
    R = recovery_rate(p, TL, False)
    d1 = R * mf - p.F * ma - dtl
    if d1 != 0.0:
        return d1 < 0.0
    dma, dmf = p.L_D * (TL - ma) - p.F * ma, p.F * ma - R * mf  # M_R = TL - M_A on the boundary
    return -(p.F * dma - R * dmf) - d2tl < 0.0


def recovery_rate(p, TL, relaxing):
    """The recovery rate of ``M_F`` (1/s): ``R``, or ``r·R`` while the muscle rests (3CC-r).

    Looft, Herkert & Frey-Law (2018, J Biomech 77:16–25) multiply ``R`` by ``r`` during rest; implementations
    differ on what "rest" is, so ``p.r_rule`` (absent: plain 3CC) says:

    * ``"rest"`` (default) — ``TL = 0`` exactly: the box is put down (Looft et al. 2018's rest intervals;
      Rakshit, Xiang & Yang 2021 apply ``r`` only at ``TL = 0``). A continuous hold is then plain 3CC exactly.
    * ``"threshold"`` — ``TL <= R_THRESHOLD`` (0.01): near-zero loads count as rest.
    * ``"relaxing"`` — whenever ``M_A >= TL`` (``relaxing``: the state is in regime 13), as MyoSuite's and User-in-the-Box's 3CC-r code
      does; this also speeds the recovery during the paper's first 0.1 s from ``M_A(0) = 1``.

    ``p`` and ``TL`` (fraction) may be numbers or CasADi.
    """
    r = getattr(p, "r", 1.0)
    rule = getattr(p, "r_rule", "rest")
    if type(r) is float and type(p.R) is float and type(TL) is float:  # the exact simulators' path: plain numbers, no dispatch
        resting = r != 1.0 and (relaxing if rule == "relaxing" else TL <= (R_THRESHOLD if rule == "threshold" else 0.0))
        return p.R * r if resting else p.R
    if not is_casadi(r) and r == 1.0:
        return p.R
    if rule == "relaxing":
        if isinstance(relaxing, bool):
            return p.R * r if relaxing else p.R
        return backend_of(relaxing, r).where(relaxing, p.R * r, p.R)
    limit = R_THRESHOLD if rule == "threshold" else 0.0
    if isinstance(TL, (int, float)) and not is_casadi(r) and not is_casadi(p.R):
        return p.R * r if TL <= limit else p.R
    return backend_of(TL, r, p.R).where(TL <= limit, p.R * r, p.R)


def regime_system(regime: Regime, TL: float, p: ThreeCompartmentParams) -> tuple[float, float, float, float, float, float]:
    """``(a11, a12, a21, a22, b1, b2)`` of the affine ``(M_A, M_F)' = A (M_A, M_F) + b`` in ``regime``."""
    R = recovery_rate(p, TL, regime == Regime.RELAX)  # 3CC-r: r·R while resting
    if regime == Regime.RELAX:  # Eq. 9 + 13, Eq. 10
        return (-(p.L_R + p.F), 0.0, p.F, -R, p.L_R * TL, 0.0)
    if regime == Regime.DEVELOP:  # Eq. 9 + 11, Eq. 10
        return (-(p.L_D + p.F), 0.0, p.F, -R, p.L_D * TL, 0.0)
    # Eq. 9 + 12 with M_R = 1 - M_A - M_F, Eq. 10
    return (-(p.L_D + p.F), -p.L_D, p.F, -R, p.L_D, 0.0)


def relax_time(ma: float, TL: float, p: ThreeCompartmentParams) -> float:
    """Time (s) regime 13 takes to bring ``M_A`` from ``ma >= TL`` down to ``TL``; ``inf`` at rest (``TL = 0``).
    ``M_A(s) = a∞ + (a0 - a∞) e^{-k s}`` with ``k = L_R + F``, ``a∞ = L_R TL/k < TL``: ``s = ln((a0-a∞)/(TL-a∞))/k``."""
    if TL <= 0.0:
        return math.inf
    k = p.L_R + p.F
    a_inf = p.L_R * TL / k
    return math.log((ma - a_inf) / (TL - a_inf)) / k


def _smooth_max(a, b, eps, xp):
    return 0.5 * (a + b + xp.sqrt((a - b) ** 2 + eps**2))


def _smooth_min(a, b, eps, xp):
    return 0.5 * (a + b - xp.sqrt((a - b) ** 2 + eps**2))


def activation_drive(MR, MA, TL, p, smoothing: float = 0.0):
    """The drive ``C`` of Eq. 11–13 (fraction/s), elementwise.

    Exact switching (``smoothing = 0``, the paper's)::

        C = L_R (TL - M_A)  if M_A >= TL               (13)
            L_D (TL - M_A)  elif M_R > TL - M_A        (11)
            L_D M_R         otherwise                  (12)

    With ``smoothing = eps > 0`` (a fraction) the equivalent form (valid for ``M_R >= 0``) ``C = L_R·min(D, 0)
    + L_D·min(max(D, 0), M_R)``, ``D = TL - M_A``, is used with ``min/max(a, b) -> (a + b ∓ sqrt((a - b)² +
    eps²))/2``; the error is O(eps). Inputs are numbers, arrays or CasADi expressions.
    """
    xp = backend_of(MR, MA, TL)
    MR, MA, TL = xp.arrays(MR, MA, TL)
    D = TL - MA
    if smoothing > 0.0:
        c = p.L_R * _smooth_min(D, 0.0, smoothing, xp) + p.L_D * _smooth_min(_smooth_max(D, 0.0, smoothing, xp), MR, smoothing, xp)
    else:
        c = xp.where(MA >= TL, p.L_R * D, xp.where(MR > D, p.L_D * D, p.L_D * MR))
    return xp.finish(c)


def derivatives(MR, MA, MF, TL, p, smoothing: float = 0.0):
    """Right-hand side of Eq. 8–10: ``(dM_R/dt, dM_A/dt, dM_F/dt)`` in 1/s; they sum to zero."""
    C = activation_drive(MR, MA, TL, p, smoothing)
    xp = backend_of(MR, MA, MF, TL)
    MA, MF = xp.arrays(MA, MF)
    R = recovery_rate(p, TL, MA >= TL)  # 3CC-r: r·R while resting (R for the plain 3CC)
    return tuple(xp.finish(v) for v in (-C + R * MF, C - p.F * MA, p.F * MA - R * MF))


def steady_state(TL, p) -> tuple:
    """Fixed point of regime 11 for a constant ``TL``: ``(M_R*, M_A*, M_F*)``. ``M_A* = L_D·TL/(L_D + F)`` (Eq. 9 with Eq. 11),
    ``M_F* = F·M_A*/R`` (Eq. 10), ``M_R* = 1 - M_A* - M_F*``. It is a state of regime 11 (and the joint never fails once there) iff
    ``M_F* < 1 - TL``."""
    ma = p.L_D * TL / (p.L_D + p.F)
    return full_state(ma, p.F * ma / p.R)


def infinite_endurance_threshold(p):
    """The target load ``TL_c`` below which the regime-11 steady state is sustainable. ``M_F*(TL) < 1 - TL`` ⇔
    ``TL < TL_c = R (L_D + F) / (R (L_D + F) + F L_D)``. For ``TL > TL_c`` every trajectory fails in finite time; below, whether a
    *transient* crosses ``M_F = 1 - TL`` on the way to the fixed point is decided by the exact simulator, not assumed. Numbers or CasADi."""
    a = p.R * (p.L_D + p.F)
    return a / (a + p.F * p.L_D)


def failure_margin(T, TL, p, initial):
    """Exact ``RC(T) − TL = 1 − M_F(T) − TL`` under a constant load (:func:`constant_load_state`; numbers or CasADi)."""
    xp = backend_of(T, TL, p.F, p.R, p.L_D, p.L_R, *initial)
    TL = xp.fmax(TL, TL_FLOOR)
    _, mf_T = _closed_form(T, TL, p, initial, xp)
    return xp.finish(1 - mf_T - TL)


def constant_load_state(T, TL, p, initial):
    """Exact ``(M_A(T), M_F(T))`` under a constant load from any state (numbers, arrays or CasADi).

    The model (Eq. 8–13) is linear in each regime. From ``M_A ≥ TL`` it is in regime 13 until M_A falls to TL at ``t_s``, then in regime 11
    until failure; from ``M_A < TL`` it starts in 11 (``t_s = 0``). With L the regime's factor and ``k = L + F``::

        M_A(t) = a∞ + (a₀ − a∞) e^{−kτ},           a∞ = L·TL/k,
        M_F(t) = f∞ + c₁ e^{−kτ} + c₂ e^{−Rτ},     f∞ = F a∞/R,
        c₁ = F (a₀ − a∞)/(R − k),  c₂ = M_F0 − f∞ − c₁,

    with τ the time since the regime began, ``R`` the regime's :func:`recovery_rate` (``r·R`` in Eq. 13 under the 3CC-r ``"relaxing"`` rule)
    and ``t_s = ln((M_A0 − a∞)/(TL − a∞))/k``. Valid until the first failure, ``1 − M_F − TL = 0`` (entry into Eq. 12). ``T`` in s, ``TL``
    in (0, 1], ``initial = (M_R0, M_A0, M_F0)``.
    """
    xp = backend_of(T, TL, p.F, p.R, p.L_D, p.L_R, *initial)
    ma_T, mf_T = _closed_form(T, xp.fmax(TL, TL_FLOOR), p, initial, xp)
    return xp.finish(ma_T), xp.finish(mf_T)


def _closed_form(T, TL, p, initial, xp):
    """``(M_A(T), M_F(T))`` of :func:`constant_load_state` for a floored ``TL`` (the expressions of both callers)."""
    _, MA0, MF0 = initial
    F, L_D, L_R = p.F, p.L_D, p.L_R

    def phase(tau, a0, mf0, L, R):
        k = L + F
        a_inf = L * TL / k
        f_inf = F * a_inf / R
        c1 = F * (a0 - a_inf) / (R - k)
        c2 = mf0 - f_inf - c1
        ma = a_inf + (a0 - a_inf) * xp.exp(-k * tau)
        mf = f_inf + c1 * xp.exp(-k * tau) + c2 * xp.exp(-R * tau)
        return ma, mf

    k13 = L_R + F
    a13 = L_R * TL / k13
    ratio = xp.fmax((MA0 - a13) / (TL - a13), 1.0)
    relaxing = MA0 >= TL
    t_s = xp.where(relaxing, xp.log(ratio) / k13, 0.0)
    R13, R11 = recovery_rate(p, TL, True), recovery_rate(p, TL, False)  # 3CC-r: r·R while resting
    ma_13_T, mf_13_T = phase(T, MA0, MF0, L_R, R13)
    ma_s, mf_s = phase(t_s, MA0, MF0, L_R, R13)
    a0_11 = xp.where(relaxing, ma_s, MA0)
    mf0_11 = xp.where(relaxing, mf_s, MF0)
    ma_11_T, mf_11_T = phase(T - t_s, a0_11, mf0_11, L_D, R11)
    return xp.where(T < t_s, ma_13_T, ma_11_T), xp.where(T < t_s, mf_13_T, mf_11_T)


def _validate_state(state: Sequence[float]) -> tuple[float, float, float]:
    try:
        mr, ma, mf = (float(v) for v in state)
    except (TypeError, ValueError):
        raise InputError(f"initial state must be 'active', 'rest' or a triple (MR, MA, MF), got {state!r}") from None
    for name, v in (("MR", mr), ("MA", ma), ("MF", mf)):
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise InputError(f"initial {name} must be a fraction in [0, 1], got {v!r}")
    s = mr + ma + mf
    if abs(s - 1.0) > SUM_TOL:
        raise InputError(f"initial compartments must sum to 1 within {SUM_TOL:g} (Eq. 34), got MR+MA+MF = {s!r}")
    return mr, ma, mf


def full_state(ma: float, mf: float) -> tuple[float, float, float]:
    """``(M_R, M_A, M_F)`` of an ``(M_A, M_F)`` state, ``M_R = 1 − M_A − M_F`` (Eq. 34)."""
    return (1.0 - ma - mf, ma, mf)


def initial_state(initial: InitialSpec = "active", parameters: PaperParameters | None = None) -> tuple[float, float, float]:
    """``(M_R, M_A, M_F)`` of ``initial``: ``"active"`` (the paper's Eq. 40–42, ``M_A(0) = 1``, from ``parameters``), ``"rest"``
    (``M_R(0) = 1``) or a triple of fractions in [0, 1] summing to 1 within 1e-9 (InputError otherwise)."""
    if isinstance(initial, str):
        if initial == "active":
            t = (parameters or load_parameters()).task
            return _validate_state((t.initial_MR, t.initial_MA, t.initial_MF))
        if initial == "rest":
            return (1.0, 0.0, 0.0)
        raise InputError(f"initial state must be 'active', 'rest' or a triple (MR, MA, MF), got {initial!r}")
    return _validate_state(initial)
