"""Three-compartment controller (3CC) fatigue model of the paper's Section 3.2.

Every joint *i* with fatigue parameters has three compartments, dimensionless
fractions of its maximum strength: resting ``M_R``, active ``M_A`` and fatigued
``M_F``, with ``M_R + M_A + M_F = 1`` (Eq. 34). Their flows (Eq. 8–10) are::

    dM_R/dt = -C(t) + R·M_F                                   (8)
    dM_A/dt =  C(t) - F·M_A                                   (9)
    dM_F/dt =  F·M_A - R·M_F                                  (10)

with the bidirectional drive ``C(t)`` (1/s × fraction) of Eq. 11–13::

    M_A < TL and M_R > TL - M_A:  C = L_D·(TL - M_A)          (11)
    M_A < TL and M_R < TL - M_A:  C = L_D·M_R                 (12)
    M_A >= TL:                    C = L_R·(TL - M_A)          (13)

and the target load ``TL`` of Eq. 14 (``tau/tau_U`` for ``tau >= 0``,
``tau/tau_L`` for ``tau < 0``). ``F`` and ``R`` (Table 3) and ``L_D``, ``L_R``
(Section 3.2) are rates in 1/s; times are in s. ``C`` is continuous across the
regime boundaries (both sides of 11|13 give 0 at ``M_A = TL``, both sides of
11|12 give ``L_D·M_R`` at ``M_R = TL - M_A``), so the vector field is
continuous and there are no sliding modes.

Failure (Section 4.3.8): the residual capacity ``RC = M_R + M_A = 1 - M_F``
drops below ``TL``. For a constant ``TL`` this is *exactly* the entry into
regime 12 (``M_F > 1 - TL``), and the endurance time is the first such time.

Two independent simulators are provided:

* :func:`simulate_constant_load` — exact, piecewise closed form for a constant
  ``TL``. In every regime ``x = (M_A, M_F)`` obeys an affine 2×2 system
  ``x' = A x + b`` (``M_R = 1 - M_A - M_F``); regimes 11 and 13 are
  triangular and give the closed form documented in
  :func:`simulate_constant_load`; regime 12 is solved through the eigenvalues
  of ``A``. Switching and failure times are located analytically or by
  ``brentq`` on intervals where the switching function is monotone (its
  extrema are known analytically), so no crossing can be missed.
* :func:`simulate_time_varying` — ``scipy.integrate.solve_ivp`` for any
  ``TL(t)``, integrating regime by regime with event functions
  ``M_A - TL(t)`` and ``RC - TL(t)``, restarting at each event.

All numbers come from :func:`fatigue_posture.params.load_parameters`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Callable, Mapping, Sequence, Union

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .params import PaperParameters, load_parameters

__all__ = [
    "Regime",
    "ThreeCompartmentParams",
    "Trajectory",
    "ConstantLoadResult",
    "TimeVaryingResult",
    "target_load",
    "target_load_casadi",
    "joint_target_load",
    "activation_drive",
    "activation_drive_casadi",
    "derivatives",
    "steady_state",
    "infinite_endurance_threshold",
    "initial_state",
    "simulate_constant_load",
    "simulate_time_varying",
    "endurance_time",
    "joint_endurance_times",
]

InitialSpec = Union[str, Sequence[float]]

_SUM_TOL = 1e-9  # allowed |M_R + M_A + M_F - 1| of a user-supplied state
_BOUNDARY_TOL = 1e-15  # a state this close to a regime boundary is on it
_MAX_SEGMENTS = 10_000


class Regime(IntEnum):
    """The three cases of ``C(t)``, numbered by the paper's equation."""

    DEVELOP = 11  #: Eq. 11, ``C = L_D (TL - M_A)``: the deficit is recruited from M_R
    EXHAUSTED = 12  #: Eq. 12, ``C = L_D M_R``: M_R cannot cover the deficit (failed)
    RELAX = 13  #: Eq. 13, ``C = L_R (TL - M_A) <= 0``: excess M_A relaxes into M_R


# ---------------------------------------------------------------------------
# Eq. 14: target load
# ---------------------------------------------------------------------------


def _check_torque_limits(torque_lower: float, torque_upper: float) -> None:
    if not (torque_lower < 0.0 < torque_upper):
        raise ValueError(
            f"torque limits must satisfy torque_lower < 0 < torque_upper, got "
            f"({torque_lower}, {torque_upper})"
        )


def target_load(tau, torque_lower: float, torque_upper: float):
    """Target load of Eq. 14 (numpy; scalar or array).

    ``TL = tau/tau_U`` for ``tau >= 0`` and ``TL = tau/tau_L`` for ``tau < 0``,
    so ``TL >= 0`` is the torque as a fraction of the strength in its direction.

    Args:
        tau: joint torque(s), N·m (N for prismatic joints).
        torque_lower: strength limit ``tau_L < 0`` (Table 5), N·m.
        torque_upper: strength limit ``tau_U > 0`` (Table 5), N·m.

    Returns:
        Dimensionless target load, a float for scalar input, else an array.
        Values above 1 mean the torque exceeds the strength.

    Raises:
        ValueError: if the limits are not ``tau_L < 0 < tau_U``.
    """
    _check_torque_limits(torque_lower, torque_upper)
    t = np.asarray(tau, dtype=float)
    tl = np.where(t >= 0.0, t / torque_upper, t / torque_lower)
    return float(tl) if tl.ndim == 0 else tl


def target_load_casadi(tau, torque_lower: float, torque_upper: float):
    """Target load of Eq. 14 for CasADi expressions (``casadi.if_else``).

    Args:
        tau: CasADi ``SX``/``MX``/``DM`` torque expression, N·m.
        torque_lower: ``tau_L < 0``, N·m.
        torque_upper: ``tau_U > 0``, N·m.

    Returns:
        The CasADi expression ``if_else(tau >= 0, tau/tau_U, tau/tau_L)``.
    """
    import casadi as ca

    _check_torque_limits(torque_lower, torque_upper)
    return ca.if_else(tau >= 0, tau / torque_upper, tau / torque_lower)


def joint_target_load(tau, joint: str, parameters: PaperParameters | None = None):
    """Eq. 14 with the Table 5 limits of ``joint`` (numpy or CasADi input).

    Args:
        tau: torque(s), N·m; a CasADi expression gives a CasADi expression.
        joint: joint name, e.g. ``"elbow"``.
        parameters: parameter set (default: the paper's).

    Returns:
        Dimensionless target load.
    """
    p = parameters or load_parameters()
    j = p.joint(joint)
    if type(tau).__module__.startswith("casadi"):
        return target_load_casadi(tau, j.torque_lower, j.torque_upper)
    return target_load(tau, j.torque_lower, j.torque_upper)


# ---------------------------------------------------------------------------
# Table 3 + Section 3.2 parameters of one joint
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ThreeCompartmentParams:
    """3CC parameters of one joint.

    Attributes:
        F: fatigue coefficient, 1/s (Table 3).
        R: recovery coefficient, 1/s (Table 3).
        L_D: force development factor, 1/s (Section 3.2).
        L_R: relaxation factor, 1/s (Section 3.2).
        joint: joint name, informative only.
    """

    F: float
    R: float
    L_D: float
    L_R: float
    joint: str = ""

    def __post_init__(self) -> None:
        for name in ("F", "R", "L_D", "L_R"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"3CC parameter {name} must be a finite positive rate in 1/s, got {v!r}")

    @classmethod
    def from_parameters(
        cls,
        joint: str,
        parameters: PaperParameters | None = None,
        *,
        F: float | None = None,
        R: float | None = None,
        L_D: float | None = None,
        L_R: float | None = None,
    ) -> "ThreeCompartmentParams":
        """The parameters of ``joint`` from the parameter file (Table 3, Section 3.2).

        Any of ``F``, ``R``, ``L_D``, ``L_R`` given overrides the file. A joint
        of the model without Table 3 values (the paper's hip) needs both ``F``
        and ``R``.

        Args:
            joint: joint name, e.g. ``"spine"``.
            parameters: parameter set (default: the paper's).
            F, R: fatigue / recovery coefficients, 1/s.
            L_D, L_R: development / relaxation factors, 1/s.

        Raises:
            KeyError: ``joint`` is not a joint of the model.
            ValueError: ``joint`` has no fatigue parameters and ``F``/``R`` are missing.
        """
        p = parameters or load_parameters()
        table = p.fatigue.joints
        if joint not in table:
            if joint not in p.joint_names:
                raise KeyError(
                    f"unknown joint {joint!r}; joints with fatigue parameters: {', '.join(table)}; "
                    f"all joints: {', '.join(p.joint_names)}"
                )
            if F is None or R is None:
                raise ValueError(
                    f"joint {joint!r} has no fatigue parameters in {p.source_file or 'the parameter file'} "
                    f"(Table 3 covers: {', '.join(table)}); pass both F and R (1/s) to use it"
                )
        row = table.get(joint)
        return cls(
            F=float(F if F is not None else row.F),
            R=float(R if R is not None else row.R),
            L_D=float(L_D if L_D is not None else p.fatigue.L_D),
            L_R=float(L_R if L_R is not None else p.fatigue.L_R),
            joint=joint,
        )


def _as_params(params: ThreeCompartmentParams | str, parameters: PaperParameters | None) -> ThreeCompartmentParams:
    if isinstance(params, ThreeCompartmentParams):
        return params
    if isinstance(params, str):
        return ThreeCompartmentParams.from_parameters(params, parameters)
    raise TypeError(f"expected ThreeCompartmentParams or a joint name, got {type(params).__name__}")


# ---------------------------------------------------------------------------
# Eq. 8–13 pointwise
# ---------------------------------------------------------------------------


def _smooth_max(a, b, eps, sqrt):
    return 0.5 * (a + b + sqrt((a - b) ** 2 + eps**2))


def _smooth_min(a, b, eps, sqrt):
    return 0.5 * (a + b - sqrt((a - b) ** 2 + eps**2))


def activation_drive(MR, MA, TL, params: ThreeCompartmentParams, smoothing: float = 0.0):
    """The drive ``C`` of Eq. 11–13 (numpy, broadcasting), fraction/s.

    With ``smoothing = eps > 0`` the equivalent form (valid for ``M_R >= 0``)
    ``C = L_R·min(D, 0) + L_D·min(max(D, 0), M_R)``, ``D = TL - M_A``, is used
    with ``min/max(a, b) -> (a + b ∓ sqrt((a - b)² + eps²))/2``; the error is
    O(eps). ``smoothing = 0`` is the paper's exact switching.

    Args:
        MR, MA: resting and active fractions.
        TL: target load (fraction).
        params: 3CC parameters (uses ``L_D``, ``L_R``, 1/s).
        smoothing: ``eps`` (fraction), 0 for exact switching.

    Returns:
        ``C`` with the broadcast shape of the inputs (float for scalars).
    """
    MR, MA, TL = (np.asarray(v, dtype=float) for v in (MR, MA, TL))
    D = TL - MA
    if smoothing > 0.0:
        c = params.L_R * _smooth_min(D, 0.0, smoothing, np.sqrt) + params.L_D * _smooth_min(
            _smooth_max(D, 0.0, smoothing, np.sqrt), MR, smoothing, np.sqrt
        )
    else:
        c = np.where(MA >= TL, params.L_R * D, np.where(MR > D, params.L_D * D, params.L_D * MR))
    return float(c) if c.ndim == 0 else c


def activation_drive_casadi(MR, MA, TL, params: ThreeCompartmentParams, smoothing: float = 0.0):
    """``C`` of Eq. 11–13 as a CasADi expression (see :func:`activation_drive`).

    Exact switching uses nested ``casadi.if_else``::

        if_else(M_A >= TL, L_R (TL - M_A), if_else(M_R > TL - M_A, L_D (TL - M_A), L_D M_R))
    """
    import casadi as ca

    D = TL - MA
    if smoothing > 0.0:
        return params.L_R * _smooth_min(D, 0.0, smoothing, ca.sqrt) + params.L_D * _smooth_min(
            _smooth_max(D, 0.0, smoothing, ca.sqrt), MR, smoothing, ca.sqrt
        )
    return ca.if_else(MA >= TL, params.L_R * D, ca.if_else(MR > D, params.L_D * D, params.L_D * MR))


def derivatives(MR, MA, MF, TL, params: ThreeCompartmentParams, smoothing: float = 0.0):
    """Right-hand side of Eq. 8–10: ``(dM_R/dt, dM_A/dt, dM_F/dt)`` in 1/s.

    Returns:
        Tuple of three floats/arrays; they sum to zero.
    """
    C = activation_drive(MR, MA, TL, params, smoothing)
    MF = np.asarray(MF, dtype=float)
    MA = np.asarray(MA, dtype=float)
    return (-C + params.R * MF, C - params.F * MA, params.F * MA - params.R * MF)


def steady_state(TL: float, params: ThreeCompartmentParams) -> tuple[float, float, float]:
    """Fixed point of regime 11 for a constant ``TL``: ``(M_R*, M_A*, M_F*)``.

    ``M_A* = L_D·TL/(L_D + F)`` (Eq. 9 with Eq. 11), ``M_F* = F·M_A*/R``
    (Eq. 10), ``M_R* = 1 - M_A* - M_F*``. It is a state of regime 11 (and the
    joint never fails once there) iff ``M_F* < 1 - TL``; otherwise ``M_R* < TL
    - M_A*`` and regime 11 has no fixed point of its own.
    """
    ma = params.L_D * TL / (params.L_D + params.F)
    mf = params.F * ma / params.R
    return (1.0 - ma - mf, ma, mf)


def infinite_endurance_threshold(params: ThreeCompartmentParams) -> float:
    """The target load ``TL_c`` below which the regime-11 steady state is sustainable.

    ``M_F*(TL) < 1 - TL`` ⇔ ``TL < TL_c = R (L_D + F) / (R (L_D + F) + F L_D)``.

    For ``TL > TL_c`` every trajectory fails in finite time (regime 13 is left in
    finite time, and regime 11 cannot be held because its fixed point lies in
    regime 12). For ``TL < TL_c`` trajectories converge to the fixed point;
    whether a *transient* crosses ``M_F = 1 - TL`` on the way is decided by the
    exact root search of :func:`simulate_constant_load`, not assumed. At
    ``TL_c`` the regime-11 and regime-12 fixed points coincide on the boundary.
    """
    a = params.R * (params.L_D + params.F)
    return a / (a + params.F * params.L_D)


# ---------------------------------------------------------------------------
# Initial states
# ---------------------------------------------------------------------------


def _validate_state(state: Sequence[float]) -> tuple[float, float, float]:
    try:
        mr, ma, mf = (float(v) for v in state)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"initial state must be 'active', 'rest' or a triple (MR, MA, MF), got {state!r}") from exc
    for name, v in (("MR", mr), ("MA", ma), ("MF", mf)):
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"initial {name} must be a fraction in [0, 1], got {v!r}")
    s = mr + ma + mf
    if abs(s - 1.0) > _SUM_TOL:
        raise ValueError(f"initial compartments must sum to 1 within {_SUM_TOL:g} (Eq. 34), got MR+MA+MF = {s!r}")
    return mr, ma, mf


def initial_state(initial: InitialSpec = "active", parameters: PaperParameters | None = None) -> tuple[float, float, float]:
    """Resolve an initial-state specification to ``(M_R, M_A, M_F)``.

    Args:
        initial: ``"active"`` — the paper's Eq. 40–42 (``p.task.initial_*``,
            ``M_A(0) = 1``); ``"rest"`` — ``M_R(0) = 1``; or a triple
            ``(M_R, M_A, M_F)`` of fractions in [0, 1] summing to 1 within 1e-9.
        parameters: parameter set for ``"active"`` (default: the paper's).

    Raises:
        ValueError: invalid name, fraction outside [0, 1], or sum not 1.
    """
    if isinstance(initial, str):
        if initial == "active":
            t = (parameters or load_parameters()).task
            return _validate_state((t.initial_MR, t.initial_MA, t.initial_MF))
        if initial == "rest":
            return (1.0, 0.0, 0.0)
        raise ValueError(f"initial state must be 'active', 'rest' or a triple (MR, MA, MF), got {initial!r}")
    return _validate_state(initial)


def _validate_tl(TL: float) -> float:
    try:
        tl = float(TL)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"target load must be a number in (0, 1], got {TL!r}") from exc
    if not (math.isfinite(tl) and 0.0 < tl <= 1.0):
        raise ValueError(
            f"constant target load must be in (0, 1] (fraction of strength, Eq. 14), got {TL!r}; "
            "TL > 1 exceeds the strength (fails at once), TL <= 0 is no load"
        )
    return tl


# ---------------------------------------------------------------------------
# Exact solution of an affine 2x2 system and root search
# ---------------------------------------------------------------------------


class _Signal:
    """A scalar solution component ``g(s)`` of an affine 2×2 ODE, ``s >= 0``.

    kind 0 (real, distinct eigenvalues): ``c + p1 e^{l1 s} + p2 e^{l2 s}``
    kind 1 (repeated eigenvalue l1):     ``c + (p1 + p2 s) e^{l1 s}``
    kind 2 (complex ``l1 ± i l2``):      ``c + e^{l1 s} (p1 cos(l2 s) + p2 sin(l2 s))``

    All ``l1 < 0`` (the 3CC regimes are stable), so ``g(∞) = c``. It is
    evaluated as ``g0 + p1·expm1(l1 s) + …`` with the exact start value ``g0``
    (taken from the state, not from ``c + p1 + p2``), which avoids the
    cancellation of large ``c`` and ``p`` (e.g. ``f∞ = F a∞/R ≫ 1``) at small ``s``.
    """

    __slots__ = ("kind", "g0", "c", "p1", "p2", "l1", "l2")

    def __init__(self, kind: int, g0: float, c: float, p1: float, p2: float, l1: float, l2: float):
        self.kind, self.g0, self.c, self.p1, self.p2, self.l1, self.l2 = kind, g0, c, p1, p2, l1, l2

    def combine(self, other: "_Signal", wa: float, wb: float, w0: float) -> "_Signal":
        """``wa·self + wb·other + w0`` (both from the same system, so same modes)."""
        return _Signal(
            self.kind, wa * self.g0 + wb * other.g0 + w0, wa * self.c + wb * other.c + w0,
            wa * self.p1 + wb * other.p1, wa * self.p2 + wb * other.p2, self.l1, self.l2,
        )

    def __call__(self, s: float) -> float:
        k = self.kind
        if k == 0:
            return self.g0 + self.p1 * math.expm1(self.l1 * s) + self.p2 * math.expm1(self.l2 * s)
        if k == 1:
            return self.g0 + self.p1 * math.expm1(self.l1 * s) + self.p2 * s * math.exp(self.l1 * s)
        w = self.l2 * s
        e = math.expm1(self.l1 * s)
        cos_m1 = -2.0 * math.sin(0.5 * w) ** 2
        return self.g0 + self.p1 * (e * math.cos(w) + cos_m1) + self.p2 * (e + 1.0) * math.sin(w)

    def array(self, s: np.ndarray) -> np.ndarray:
        k = self.kind
        if k == 0:
            return self.g0 + self.p1 * np.expm1(self.l1 * s) + self.p2 * np.expm1(self.l2 * s)
        if k == 1:
            return self.g0 + self.p1 * np.expm1(self.l1 * s) + self.p2 * s * np.exp(self.l1 * s)
        w = self.l2 * s
        e = np.expm1(self.l1 * s)
        return self.g0 + self.p1 * (e * np.cos(w) - 2.0 * np.sin(0.5 * w) ** 2) + self.p2 * (e + 1.0) * np.sin(w)

    def critical_points(self, s_max: float) -> list[float]:
        """The zeros of ``g'`` in ``(0, s_max)``, ascending (``g`` is monotone between them).

        Real: ``e^{(l1-l2) s} = -p2 l2 / (p1 l1)`` (at most one). Repeated:
        ``s = -(p2 + l1 p1)/(l1 p2)`` (at most one). Complex: ``g' = e^{l1 s}
        (α cos + β sin)``, zeros every ``π/l2``; enumerated up to ``s_max``.
        """
        k = self.kind
        if k == 0:
            a, b = self.p1 * self.l1, self.p2 * self.l2
            if a == 0.0 or b == 0.0 or self.l1 == self.l2:
                return []
            ratio = -b / a
            if ratio <= 0.0:
                return []
            s = math.log(ratio) / (self.l1 - self.l2)
            return [s] if 0.0 < s < s_max else []
        if k == 1:
            if self.p2 == 0.0:
                return []
            s = -(self.p2 + self.l1 * self.p1) / (self.l1 * self.p2)
            return [s] if 0.0 < s < s_max else []
        alpha = self.l1 * self.p1 + self.l2 * self.p2
        beta = self.l1 * self.p2 - self.l2 * self.p1
        if alpha == 0.0 and beta == 0.0:
            return []
        phase = math.atan2(beta, alpha) + 0.5 * math.pi  # α cos θ + β sin θ = ρ cos(θ - atan2(β, α))
        period = math.pi / self.l2
        s = phase / self.l2
        s -= math.floor(s / period) * period  # first zero in [0, period)
        out = []
        while s < s_max and len(out) < 100_000:
            if s > 0.0:
                out.append(s)
            s += period
        return out

    def horizon(self) -> float:
        """A finite time after which ``g`` is monotone towards ``c`` (kinds 0, 1) or has the sign of ``c`` (kind 2)."""
        if self.kind != 2:
            return 0.0
        rho = math.hypot(self.p1, self.p2)
        periods = 2.0 * 2.0 * math.pi / self.l2
        if self.c != 0.0 and rho > abs(self.c):
            return math.log(rho / abs(self.c)) / -self.l1 + periods
        return periods


def _first_up_crossing(g: _Signal, s_max: float = math.inf) -> float | None:
    """First ``s`` in ``[0, s_max]`` after which ``g > 0``, given ``g(0) <= 0`` (up to rounding).

    ``g`` is split at its critical points into monotone pieces; the first piece
    whose end value is positive contains the crossing, found by ``brentq``
    (xtol 1e-13 s). Past the last critical point ``g`` tends monotonically to
    ``c``: a crossing exists iff ``c > 0``, bracketed by doubling. Returns
    ``None`` if ``g`` never becomes positive (touching 0 is not a crossing).
    Values within the rounding level ``tol = 4e-16 (|g0| + |p1| + |p2|)`` of
    zero count as zero, so rounding noise next to a boundary the segment
    starts on is not taken for a crossing.
    """
    if g.kind == 2 and math.isinf(s_max):
        s_max = g.horizon()
    tol = 4e-16 * (abs(g.g0) + abs(g.p1) + abs(g.p2))
    crit = g.critical_points(s_max)
    if not math.isinf(s_max):
        crit.append(s_max)
    a, ga = 0.0, g(0.0)
    for b in crit:
        gb = g(b)
        if gb > tol:
            if ga >= 0.0:  # on the boundary (up to rounding) and rising: leaving at once
                return a
            return brentq(g, a, b, xtol=1e-13, rtol=1e-15)
        a, ga = b, gb
    if not math.isinf(s_max) or g.c <= tol:
        return None
    # monotone tail from a towards c > 0
    step = 1.0 / min(abs(g.l1), abs(g.l2) if g.kind == 0 else abs(g.l1))
    b = a + step
    gb = g(b)
    for _ in range(2000):
        if gb > tol:
            break
        a, ga = b, gb
        step *= 2.0
        b = a + step
        gb = g(b)
    else:  # pragma: no cover - c > 0 guarantees a crossing
        raise RuntimeError("failed to bracket a crossing")
    if ga >= 0.0:
        return a
    return brentq(g, a, b, xtol=1e-13, rtol=1e-15)


def _affine_solution(a11, a12, a21, a22, b1, b2, x1, x2) -> tuple[_Signal, _Signal]:
    """Exact solution of ``x' = A x + b`` from ``x(0) = (x1, x2)``: one :class:`_Signal` per component.

    ``x(s) = x∞ + e^{As}(x(0) - x∞)``, ``x∞ = -A⁻¹b``; ``e^{As}`` by Sylvester's
    formula: distinct real eigenvalues ``e^{As} = [e^{l1 s}(A - l2 I) - e^{l2 s}(A - l1 I)]/(l1 - l2)``,
    repeated ``e^{ls}(I + (A - lI)s)``, complex ``-σ ± iω``:
    ``e^{-σs}(cos(ωs) I + sin(ωs)(A + σI)/ω)``.
    """
    det = a11 * a22 - a12 * a21
    c1 = (a12 * b2 - a22 * b1) / det
    c2 = (a21 * b1 - a11 * b2) / det
    d1, d2 = x1 - c1, x2 - c2
    if a12 == 0.0 or a21 == 0.0:  # triangular: eigenvalues are the diagonal, no rounding
        l1, l2, kind = a11, a22, 0
    else:
        h = 0.5 * (a11 + a22)
        disc = (0.5 * (a11 - a22)) ** 2 + a12 * a21
        if disc > 0.0:
            l1 = h - math.sqrt(disc)
            l2 = det / l1
            kind = 0
        elif disc < 0.0:
            sigma, omega = -h, math.sqrt(-disc)
            q1 = ((a11 + sigma) * d1 + a12 * d2) / omega
            q2 = (a21 * d1 + (a22 + sigma) * d2) / omega
            return _Signal(2, x1, c1, d1, q1, -sigma, omega), _Signal(2, x2, c2, d2, q2, -sigma, omega)
        else:
            l1 = l2 = h
            kind = 1
    if kind == 0 and abs(l1 - l2) <= 1e-10 * max(abs(l1), abs(l2)):
        l1 = l2 = 0.5 * (l1 + l2)
        kind = 1
    if kind == 1:
        n1 = (a11 - l1) * d1 + a12 * d2
        n2 = a21 * d1 + (a22 - l1) * d2
        return _Signal(1, x1, c1, d1, n1, l1, l1), _Signal(1, x2, c2, d2, n2, l1, l1)
    m1 = ((a11 - l2) * d1 + a12 * d2) / (l1 - l2)
    m2 = (a21 * d1 + (a22 - l2) * d2) / (l1 - l2)
    return _Signal(0, x1, c1, m1, d1 - m1, l1, l2), _Signal(0, x2, c2, m2, d2 - m2, l1, l2)


class _Segment:
    """One regime of the exact solution: ``t0 <= t <= t1`` (``t1`` may be ``inf``)."""

    __slots__ = ("regime", "t0", "t1", "ma", "mf")

    def __init__(self, regime: Regime, t0: float, t1: float, ma: _Signal, mf: _Signal):
        self.regime, self.t0, self.t1, self.ma, self.mf = regime, t0, t1, ma, mf


def _regime_system(regime: Regime, TL: float, p: ThreeCompartmentParams):
    """``(a11, a12, a21, a22, b1, b2)`` of ``(M_A, M_F)' = A (M_A, M_F) + b`` in ``regime``."""
    if regime == Regime.RELAX:  # Eq. 9 + 13, Eq. 10
        return (-(p.L_R + p.F), 0.0, p.F, -p.R, p.L_R * TL, 0.0)
    if regime == Regime.DEVELOP:  # Eq. 9 + 11, Eq. 10
        return (-(p.L_D + p.F), 0.0, p.F, -p.R, p.L_D * TL, 0.0)
    # Eq. 9 + 12 with M_R = 1 - M_A - M_F, Eq. 10
    return (-(p.L_D + p.F), -p.L_D, p.F, -p.R, p.L_D, 0.0)


def _leaves_downward(ma: float, mf: float, TL: float, p: ThreeCompartmentParams, dtl: float = 0.0, d2tl: float = 0.0) -> bool:
    """On ``RC = TL`` (with ``M_A < TL``): does ``RC - TL`` decrease, i.e. is regime 12 entered?

    Decided by the first non-zero of ``(RC - TL)' = R M_F - F M_A - TL'`` and
    ``(RC - TL)'' = -(F M_A' - R M_F') - TL''`` with ``M_A' = L_D M_R - F M_A``
    (``C`` is the same on both sides of the boundary) and ``M_F' = F M_A - R M_F``.
    """
    d1 = p.R * mf - p.F * ma - dtl
    if d1 != 0.0:
        return d1 < 0.0
    mr = TL - ma
    dma = p.L_D * mr - p.F * ma
    dmf = p.F * ma - p.R * mf
    return -(p.F * dma - p.R * dmf) - d2tl < 0.0


def _classify(ma: float, mf: float, TL: float, p: ThreeCompartmentParams) -> Regime:
    """Regime of a state; on the 11|12 boundary the direction of ``RC - TL`` decides."""
    if ma >= TL:
        return Regime.RELAX
    g = (1.0 - mf) - TL  # RC - TL
    if g > _BOUNDARY_TOL:
        return Regime.DEVELOP
    if g < -_BOUNDARY_TOL:
        return Regime.EXHAUSTED
    return Regime.EXHAUSTED if _leaves_downward(ma, mf, TL, p) else Regime.DEVELOP


def _next_segment(regime: Regime, t0: float, ma0: float, mf0: float, TL: float, p: ThreeCompartmentParams):
    """Solve one regime exactly from ``(t0, M_A, M_F)``: ``(segment, next_regime, ma1, mf1)``."""
    sa, sf = _affine_solution(*_regime_system(regime, TL, p), ma0, mf0)
    if regime == Regime.RELAX:
        # M_A(s) = a∞ + (a0 - a∞) e^{-k s}, a∞ = L_R TL/k < TL: crosses TL at s = ln((a0-a∞)/(TL-a∞))/k
        k = p.L_R + p.F
        a_inf = p.L_R * TL / k
        s = math.log((ma0 - a_inf) / (TL - a_inf)) / k if ma0 > TL else 0.0
        mf1 = sf(s)
        ma1 = TL
        nxt = _classify(math.nextafter(TL, -math.inf), mf1, TL, p)  # M_A' = -F TL < 0 here
        if nxt == Regime.EXHAUSTED:
            mf1 = 1.0 - TL
        return _Segment(regime, t0, t0 + s, sa, sf), nxt, ma1, mf1
    if regime == Regime.DEVELOP:
        # failure: M_F(s) - (1 - TL) becomes positive (M_A stays below TL in regime 11)
        s = _first_up_crossing(sf.combine(sa, 1.0, 0.0, -(1.0 - TL)))
        nxt = Regime.EXHAUSTED
    else:
        # back to regime 11: (1 - TL) - M_F becomes positive (M_A < RC < TL, so not 13 first)
        s = _first_up_crossing(sf.combine(sa, -1.0, 0.0, 1.0 - TL))
        nxt = Regime.DEVELOP
    if s is None:
        return _Segment(regime, t0, math.inf, sa, sf), None, math.nan, math.nan
    return _Segment(regime, t0, t0 + s, sa, sf), nxt, sa(s), 1.0 - TL


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """Compartment fractions sampled at times ``t`` (s); ``RC = M_R + M_A``."""

    t: np.ndarray
    MR: np.ndarray
    MA: np.ndarray
    MF: np.ndarray

    @property
    def RC(self) -> np.ndarray:
        """Residual capacity ``M_R + M_A`` (Eq. 35)."""
        return self.MR + self.MA


class ConstantLoadResult:
    """Exact 3CC solution for a constant target load (see :func:`simulate_constant_load`).

    Attributes:
        target_load: the constant ``TL`` (fraction).
        params: the joint's :class:`ThreeCompartmentParams`.
        initial_state: ``(M_R, M_A, M_F)`` at ``t = 0``.
        endurance_time_s: first time ``RC < TL``, s; ``math.inf`` iff ``holds_forever``.
        holds_forever: the load is held on ``[0, ∞)`` (proved by the exact solution).
        failed_at_start: ``RC(0) < TL`` (then ``endurance_time_s == 0``).
    """

    def __init__(self, TL: float, params: ThreeCompartmentParams, state0: tuple[float, float, float]):
        self.target_load = TL
        self.params = params
        self.initial_state = state0
        _, ma, mf = state0
        self._segments: list[_Segment] = []
        self._pending = (_classify(ma, mf, TL, params), 0.0, ma, mf)
        self.failed_at_start = (1.0 - mf) - TL < -_BOUNDARY_TOL
        self.endurance_time_s = math.inf
        self.holds_forever = False
        if self._pending[0] == Regime.EXHAUSTED:
            self.endurance_time_s = 0.0
            return
        while self._pending is not None:
            regime_before = self._pending[0]
            self._step()
            nxt = self._pending[0] if self._pending is not None else None
            if nxt == Regime.EXHAUSTED and regime_before != Regime.EXHAUSTED:
                self.endurance_time_s = self._segments[-1].t1
                return
        self.holds_forever = True

    def _step(self) -> None:
        if len(self._segments) >= _MAX_SEGMENTS:  # pragma: no cover - defensive
            raise RuntimeError("too many regime switches")
        regime, t0, ma, mf = self._pending
        seg, nxt, ma1, mf1 = _next_segment(regime, t0, ma, mf, self.target_load, self.params)
        self._segments.append(seg)
        self._pending = None if nxt is None else (nxt, seg.t1, ma1, mf1)

    def _extend_to(self, t: float) -> None:
        while self._pending is not None and (not self._segments or self._segments[-1].t1 < t):
            self._step()

    @property
    def switch_times(self) -> tuple[float, ...]:
        """Times (s) of the regime switches computed so far, including the failure time."""
        return tuple(s.t1 for s in self._segments if math.isfinite(s.t1))

    @property
    def regimes(self) -> tuple[Regime, ...]:
        """Regime sequence computed so far (one entry per segment, zero-length ones included)."""
        out = tuple(s.regime for s in self._segments)
        if self._pending is not None and self._pending[0] == Regime.EXHAUSTED and (
            not out or out[-1] != Regime.EXHAUSTED
        ):
            out += (Regime.EXHAUSTED,)
        return out

    def sample(self, t, *, continue_past_failure: bool = False) -> Trajectory:
        """Exact ``M_R, M_A, M_F`` at times ``t`` (s, any order, ``t >= 0``).

        Args:
            t: scalar or array of times.
            continue_past_failure: allow ``t > endurance_time_s``; the solution
                then continues exactly into regime 12 (and back, if it returns).

        Raises:
            ValueError: negative times, or times past failure without ``continue_past_failure``.
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if tt.size and (np.min(tt) < 0.0 or not np.all(np.isfinite(tt))):
            raise ValueError("sample times must be finite and >= 0")
        t_max = float(np.max(tt)) if tt.size else 0.0
        if t_max > self.endurance_time_s and not continue_past_failure:
            raise ValueError(
                f"t = {t_max:g} s is past the endurance time {self.endurance_time_s:g} s; "
                "pass continue_past_failure=True to follow regime 12"
            )
        self._extend_to(t_max)
        starts = np.array([s.t0 for s in self._segments])
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(self._segments) - 1)
        ma = np.empty_like(tt)
        mf = np.empty_like(tt)
        for i in np.unique(idx):
            seg = self._segments[i]
            sel = idx == i
            s = tt[sel] - seg.t0
            ma[sel] = seg.ma.array(s)
            mf[sel] = seg.mf.array(s)
        return Trajectory(t=tt, MR=1.0 - ma - mf, MA=ma, MF=mf)

    def dense(self, n: int = 1001, t_end: float | None = None, *, continue_past_failure: bool = False) -> Trajectory:
        """``n`` uniform samples on ``[0, t_end]`` plus every switch time (for plots).

        ``t_end`` defaults to the endurance time, or to ``5/R`` (five recovery
        time constants) if the load is held forever.
        """
        if t_end is None:
            t_end = self.endurance_time_s if math.isfinite(self.endurance_time_s) else 5.0 / self.params.R
        t = np.linspace(0.0, t_end, n)
        if continue_past_failure:
            self._extend_to(t_end)
        sw = [s for s in self.switch_times if s <= t_end]
        t = np.unique(np.concatenate([t, sw]))
        return self.sample(t, continue_past_failure=continue_past_failure)

    def __repr__(self) -> str:
        return (
            f"ConstantLoadResult(TL={self.target_load!r}, joint={self.params.joint!r}, "
            f"endurance_time_s={self.endurance_time_s!r}, holds_forever={self.holds_forever}, "
            f"failed_at_start={self.failed_at_start})"
        )


def simulate_constant_load(
    TL: float,
    params: ThreeCompartmentParams | str,
    initial: InitialSpec = "active",
    *,
    parameters: PaperParameters | None = None,
) -> ConstantLoadResult:
    """Exact 3CC solution (Eq. 8–13) for a constant target load from any state.

    With ``x = (M_A, M_F)`` and ``M_R = 1 - M_A - M_F`` every regime is affine.
    Regimes 13 (``L = L_R``) and 11 (``L = L_D``) are triangular::

        M_A(s) = a∞ + (a0 - a∞) e^{-k s},       k = L + F,  a∞ = L·TL/k
        M_F(s) = f∞ + c1 e^{-k s} + c2 e^{-R s}, f∞ = F a∞/R,
                 c1 = F (a0 - a∞)/(R - k),       c2 = MF0 - f∞ - c1

    (``s`` = time since the regime was entered). Regime 13 is left when
    ``M_A = TL``, at ``s = ln((a0 - a∞)/(TL - a∞))/k`` (``a∞ < TL``), into
    regime 11 (or directly 12 if ``M_R = 0`` there). In regime 11 ``M_A``
    moves monotonically to ``a∞ < TL`` so only failure (``M_F = 1 - TL``) can
    end it; ``M_F`` has at most one extremum, found analytically, and the
    crossing is found with ``brentq`` on the monotone pieces (a tail crossing
    exists iff ``f∞ > 1 - TL``, which also catches overshoot). Regime 12 is the
    2×2 system ``M_A' = L_D (1 - M_A - M_F) - F M_A``, ``M_F' = F M_A - R M_F``
    solved by its eigenvalues; it is only followed past failure on request.

    Args:
        TL: constant target load in (0, 1].
        params: the joint's parameters, or a joint name of the parameter file.
        initial: ``"active"`` (paper, Eq. 40–42), ``"rest"`` or ``(M_R, M_A, M_F)``
            (validated, then ``M_R`` is taken as ``1 - M_A - M_F``).
        parameters: parameter set for joint names and ``"active"``.

    Returns:
        :class:`ConstantLoadResult`; ``endurance_time_s = math.inf`` with
        ``holds_forever = True`` if the load is held on ``[0, ∞)``.

    Raises:
        ValueError: ``TL`` outside (0, 1] or an invalid initial state.
    """
    tl = _validate_tl(TL)
    p = _as_params(params, parameters)
    state0 = initial_state(initial, parameters)
    # the exact solver uses (M_A, M_F); M_R = 1 - M_A - M_F makes the sum exactly one
    return ConstantLoadResult(tl, p, state0)


def endurance_time(
    TL: float,
    params: ThreeCompartmentParams | str,
    initial: InitialSpec = "active",
    *,
    parameters: PaperParameters | None = None,
) -> float:
    """Endurance time (s) for a constant target load: first time ``RC < TL``.

    Returns ``math.inf`` if the load can be held forever (never a placeholder
    number). See :func:`simulate_constant_load` for the arguments.
    """
    return simulate_constant_load(TL, params, initial, parameters=parameters).endurance_time_s


def joint_endurance_times(
    torques_N_m: Mapping[str, float],
    parameters: PaperParameters | None = None,
    initial: InitialSpec = "active",
) -> dict[str, tuple[float, float]]:
    """Target load (Eq. 14) and endurance time of every joint for constant torques.

    Args:
        torques_N_m: joint name → torque, N·m (joints with fatigue parameters).
        parameters: parameter set (default: the paper's).
        initial: initial state specification.

    Returns:
        joint name → ``(TL, endurance_time_s)``.
    """
    p = parameters or load_parameters()
    out = {}
    for name, tau in torques_N_m.items():
        tl = joint_target_load(float(tau), name, p)
        jp = ThreeCompartmentParams.from_parameters(name, p)
        out[name] = (tl, endurance_time(tl, jp, initial, parameters=p))
    return out


# ---------------------------------------------------------------------------
# General simulator for TL(t): solve_ivp regime by regime
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class TimeVaryingResult:
    """Numerical 3CC solution for a time-varying target load (see :func:`simulate_time_varying`).

    Attributes:
        t, MR, MA, MF, TL: solver output times (s), compartments and ``TL(t)``.
        endurance_time_s: first time ``RC < TL`` within the horizon, or ``None``.
        failed: a failure happened within ``[0, horizon_s]``.
        failed_at_start: ``RC(0) < TL(0)``.
        horizon_s: the simulated horizon ``t_end``.
        switch_times: times of the regime changes (s), including the failure.
        switch_regimes: ``(from, to)`` per switch.
        regimes: regime of each integrated segment (empty with smoothing).
    """

    t: np.ndarray = field(repr=False)
    MR: np.ndarray = field(repr=False)
    MA: np.ndarray = field(repr=False)
    MF: np.ndarray = field(repr=False)
    TL: np.ndarray = field(repr=False)
    endurance_time_s: float | None
    failed: bool
    failed_at_start: bool
    horizon_s: float
    switch_times: tuple[float, ...]
    switch_regimes: tuple[tuple[Regime, Regime], ...]
    regimes: tuple[Regime, ...]
    _dense: tuple = field(default=(), repr=False)

    @property
    def RC(self) -> np.ndarray:
        """Residual capacity ``M_R + M_A``."""
        return self.MR + self.MA

    @property
    def holds_forever(self) -> bool:
        """Always ``False``: a finite-horizon simulation never proves infinite endurance."""
        return False

    @property
    def no_failure_within_horizon(self) -> bool:
        """No failure on ``[0, horizon_s]`` (says nothing about later times)."""
        return not self.failed

    @property
    def status(self) -> str:
        if self.failed_at_start:
            return "failed at start"
        if self.failed:
            return f"failed at t = {self.endurance_time_s:.6g} s"
        return f"no failure within horizon ({self.horizon_s:g} s)"

    def sample(self, t) -> Trajectory:
        """Dense-output interpolation (solver order) at times ``t`` within the simulated span."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        y = np.empty((3, tt.size))
        starts = np.array([d[0] for d in self._dense])
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(self._dense) - 1)
        for i in np.unique(idx):
            t0, t1, sol = self._dense[i]
            sel = idx == i
            if np.any(tt[sel] > t1 + 1e-9 * max(1.0, t1)):
                raise ValueError(f"sample time beyond the simulated span [0, {self.t[-1]:g}] s")
            y[:, sel] = sol(np.clip(tt[sel], t0, t1)) if t1 > t0 else np.repeat(sol(t0)[:, None], sel.sum(), 1)
        return Trajectory(t=tt, MR=y[0], MA=y[1], MF=y[2])


def _regime_rhs(regime: Regime, TL_fn, p: ThreeCompartmentParams):
    F, R, L_D, L_R = p.F, p.R, p.L_D, p.L_R

    def rhs(t, y):
        mr, ma, mf = y
        tl = TL_fn(t)
        if regime == Regime.RELAX:
            C = L_R * (tl - ma)  # Eq. 13
        elif regime == Regime.DEVELOP:
            C = L_D * (tl - ma)  # Eq. 11
        else:
            C = L_D * mr  # Eq. 12
        return [-C + R * mf, C - F * ma, F * ma - R * mf]  # Eq. 8-10

    return rhs


def _event(fun, direction: int, t_start: float, terminal: bool = True):
    """A ``solve_ivp`` event for ``fun`` that ignores a zero at the segment start.

    A segment often starts *on* a switching surface (``fun = 0`` up to
    rounding) and moves away from it; without care the event root finder
    returns ``t_start`` (or a rounding-noise zero next to it) whenever the
    first step ends past a later crossing. Within ``1e-8·max(1, t_start)`` s of
    the start the event therefore reports a tiny value of the pre-crossing sign
    (``-direction``; the regime was chosen so that this is the actual sign),
    so only a genuine later crossing is located (to within that window).
    """
    window = 1e-8 * max(1.0, abs(t_start))

    def ev(t, y):
        if t - t_start <= window:
            return -direction * 1e-300
        return fun(t, y)

    ev.direction = direction
    ev.terminal = terminal
    return ev


def simulate_time_varying(
    target_load_fn: Callable[[float], float],
    params: ThreeCompartmentParams | str,
    initial: InitialSpec = "active",
    *,
    t_end: float,
    parameters: PaperParameters | None = None,
    stop_at_failure: bool = True,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    method: str = "DOP853",
    max_step: float = math.inf,
    smoothing: float = 0.0,
) -> TimeVaryingResult:
    """Integrate Eq. 8–13 for a time-varying target load ``TL(t)`` with ``solve_ivp``.

    The integration is done regime by regime: in each regime the right-hand
    side is smooth (one of Eq. 11–13), and terminal events stop it at the
    switches — ``M_A - TL(t)`` (11 ↔ 13, 12 → 13) and ``RC - TL(t)``
    (11 → 12 = failure, 12 → 11) — where it restarts with the new regime. No
    fixed step ever crosses a switch. ``TL`` should be continuous in ``t``
    (a jump is handled like any other switch, at the solver's step).

    Args:
        target_load_fn: ``TL(t)``, a fraction ``>= 0`` (``t`` in s).
        params: joint parameters or joint name.
        initial: ``"active"``, ``"rest"`` or ``(M_R, M_A, M_F)`` (validated, then
            ``M_R`` is taken as ``1 - M_A - M_F``).
        t_end: horizon, s.
        parameters: parameter set for joint names and ``"active"``.
        stop_at_failure: stop at the first failure (else continue to ``t_end``).
        rtol, atol: ``solve_ivp`` tolerances.
        method: ``solve_ivp`` method (explicit DOP853 by default).
        max_step: ``solve_ivp`` maximum step, s.
        smoothing: ``eps > 0`` integrates the smoothed ``C`` of
            :func:`activation_drive` as one smooth system instead (failure
            event only), to measure the effect of smoothing.

    Returns:
        :class:`TimeVaryingResult`. Without a failure before ``t_end`` it reports
        "no failure within horizon" (``endurance_time_s = None``), never "forever".
    """
    p = _as_params(params, parameters)
    y0 = np.array(initial_state(initial, parameters), dtype=float)
    y0[0] = 1.0 - y0[1] - y0[2]  # as in the exact solver: the sum is exactly one
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"t_end must be a finite positive time in s, got {t_end!r}")

    def TL(t: float) -> float:
        v = float(target_load_fn(t))
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"target load must be a finite fraction >= 0, got TL({t:g}) = {v!r}")
        return v

    def g_ma(t, y):
        return y[1] - TL(t)

    def g_rc(t, y):
        return y[0] + y[1] - TL(t)

    tl0 = TL(0.0)
    failed_at_start = bool((1.0 - y0[2]) - tl0 < -_BOUNDARY_TOL)  # RC(0) < TL(0), same test as the exact solver
    ts, ys, dense = [np.array([0.0])], [y0[:, None]], []
    switches: list[float] = []
    switch_regimes: list[tuple[Regime, Regime]] = []
    regimes: list[Regime] = []
    endurance = 0.0 if failed_at_start else None
    kw = dict(method=method, rtol=rtol, atol=atol, dense_output=True, max_step=max_step)

    if smoothing > 0.0:
        def rhs_s(t, y):
            return list(derivatives(y[0], y[1], y[2], TL(t), p, smoothing))

        ev = _event(g_rc, -1, 0.0, terminal=stop_at_failure)
        if not (failed_at_start and stop_at_failure):
            sol = solve_ivp(rhs_s, (0.0, t_end), y0, events=[ev], **kw)
            ts.append(sol.t[1:])
            ys.append(sol.y[:, 1:])
            dense.append((0.0, float(sol.t[-1]), sol.sol))
            if endurance is None and len(sol.t_events[0]):
                endurance = float(sol.t_events[0][0])
        else:
            dense.append((0.0, 0.0, lambda t: y0))
        return _tv_result(ts, ys, dense, TL, endurance, failed_at_start, t_end, switches, switch_regimes, regimes)

    def classify(t, y, below: bool = False) -> Regime:
        """Regime at (t, y); ``below``: M_A is known to be leaving TL downwards."""
        mr, ma, mf = y
        tl = TL(t)
        h = 1e-7 * max(1.0, t)
        dtl = (TL(t + h) - tl) / h
        if not below:
            if ma > tl:
                return Regime.RELAX
            if ma == tl and -p.F * tl - dtl >= 0.0:  # C = 0 on the boundary: M_A' = -F TL
                return Regime.RELAX
        g = mr + ma - tl
        if g > _BOUNDARY_TOL:
            return Regime.DEVELOP
        if g < -_BOUNDARY_TOL:
            return Regime.EXHAUSTED
        h2 = 1e-4 * max(1.0, t)
        d2tl = (TL(t + 2 * h2) - 2 * TL(t + h2) + tl) / h2**2
        return Regime.EXHAUSTED if _leaves_downward(ma, mf, tl, p, dtl, d2tl) else Regime.DEVELOP

    t, y = 0.0, y0
    regime = classify(t, y)
    if regime == Regime.EXHAUSTED and endurance is None:  # on the RC = TL boundary, falling
        endurance = 0.0
        if stop_at_failure:
            dense.append((0.0, 0.0, lambda tq, y0=y0: y0))
            return _tv_result(ts, ys, dense, TL, endurance, failed_at_start, t_end, switches, switch_regimes, regimes)
    if failed_at_start and stop_at_failure:
        dense.append((0.0, 0.0, lambda tq, y0=y0: y0))
        return _tv_result(ts, ys, dense, TL, endurance, failed_at_start, t_end, switches, switch_regimes, regimes)
    for _ in range(_MAX_SEGMENTS):
        if regime == Regime.RELAX:
            events = [(_event(g_ma, -1, t), "ma")]
        elif regime == Regime.DEVELOP:
            events = [(_event(g_ma, +1, t), "ma"), (_event(g_rc, -1, t), "rc")]
        else:
            events = [(_event(g_rc, +1, t), "rc"), (_event(g_ma, +1, t), "ma")]
        rhs = _regime_rhs(regime, TL, p)
        evs = [e for e, _ in events]
        sol = solve_ivp(rhs, (t, t_end), y, events=evs, **kw)
        if not sol.success:  # pragma: no cover
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        regimes.append(regime)
        if sol.status == 1:
            # The event was located on the step's interpolant, which is less accurate
            # than the step itself: redo the last step in >= 16 substeps and relocate.
            t_prev, y_prev, t_ev = float(sol.t[-2]), sol.y[:, -2], float(sol.t[-1])
            h = t_ev - t_prev
            if h > 0.0:
                kw2 = dict(kw, max_step=min(max_step, h / 16.0))
                sol2 = solve_ivp(rhs, (t_prev, min(t_end, t_ev + h)), y_prev, events=evs, **kw2)
                if sol2.success and sol2.status == 1:
                    ts.append(sol.t[1:-1])
                    ys.append(sol.y[:, 1:-1])
                    dense.append((t, t_prev, sol.sol))
                    sol = sol2
                    t = t_prev
        ts.append(sol.t[1:])
        ys.append(sol.y[:, 1:])
        dense.append((t, float(sol.t[-1]), sol.sol))
        if sol.status != 1:
            break
        fired = min(
            ((float(sol.t_events[i][0]), tag, sol.y_events[i][0]) for i, (_, tag) in enumerate(events) if len(sol.t_events[i])),
            key=lambda e: e[0],
        )
        t, tag, y = fired
        if regime == Regime.RELAX:
            new = classify(t, y, below=True)
        elif regime == Regime.DEVELOP:
            new = Regime.RELAX if tag == "ma" else Regime.EXHAUSTED
        else:
            new = Regime.DEVELOP if tag == "rc" else Regime.RELAX
        switches.append(t)
        switch_regimes.append((regime, new))
        if new == Regime.EXHAUSTED and endurance is None:
            endurance = t
            if stop_at_failure:
                break
        regime = new
        if t >= t_end:
            break
    else:  # pragma: no cover
        raise RuntimeError("too many regime switches")
    return _tv_result(ts, ys, dense, TL, endurance, failed_at_start, t_end, switches, switch_regimes, regimes)


def _tv_result(ts, ys, dense, TL, endurance, failed_at_start, t_end, switches, switch_regimes, regimes):
    t = np.concatenate(ts)
    y = np.concatenate(ys, axis=1)
    return TimeVaryingResult(
        t=t, MR=y[0], MA=y[1], MF=y[2], TL=np.array([TL(v) for v in t]),
        endurance_time_s=endurance, failed=endurance is not None, failed_at_start=failed_at_start,
        horizon_s=float(t_end), switch_times=tuple(switches), switch_regimes=tuple(switch_regimes),
        regimes=tuple(regimes), _dense=tuple(dense),
    )
