"""Exact solution of the 3CC model (Eq. 8–13) for a constant target load, from any state.

With ``x = (M_A, M_F)`` and ``M_R = 1 - M_A - M_F`` every regime of ``C(t)``
is an affine 2×2 system ``x' = A x + b``; regimes 11 and 13 are triangular,
regime 12 is solved through the eigenvalues of ``A``. The solution is
therefore piecewise exponential, and :func:`simulate_constant_load` follows
it regime by regime. Switching and failure times are located analytically or
by Brent's method on intervals where the switching function is monotone (its
extrema are known analytically), so no crossing can be missed.

The closed forms and the root search are in :mod:`.affine`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Iterator, Mapping

import numpy as np

from ..errors import InputError
from ..params import PaperParameters, load_parameters
from .affine import Signal, affine_solution, first_up_crossing
from .three_compartment import (
    BOUNDARY_TOL,
    InitialSpec,
    Regime,
    ThreeCompartmentParams,
    initial_state,
    joint_params,
    joint_target_load,
    leaves_downward,
    recovery_rate,
    validate_target_load,
)

__all__ = ["segment_groups", "Trajectory", "ConstantLoadResult", "simulate_constant_load", "endurance_time",
           "joint_endurance_times", "MAX_SEGMENTS"]

#: most regime segments followed in one simulation (defensive bound)
MAX_SEGMENTS = 10_000


class _Segment:
    """One regime of the exact solution: ``t0 <= t <= t1`` (``t1`` may be ``inf``)."""

    __slots__ = ("regime", "t0", "t1", "ma", "mf")

    def __init__(self, regime: Regime, t0: float, t1: float, ma: Signal, mf: Signal):
        self.regime, self.t0, self.t1, self.ma, self.mf = regime, t0, t1, ma, mf


def _regime_system(regime: Regime, TL: float, p: ThreeCompartmentParams) -> tuple[float, float, float, float, float, float]:
    """``(a11, a12, a21, a22, b1, b2)`` of ``(M_A, M_F)' = A (M_A, M_F) + b`` in ``regime``."""
    R = recovery_rate(p, TL, regime == Regime.RELAX)  # 3CC-r: r·R while resting
    if regime == Regime.RELAX:  # Eq. 9 + 13, Eq. 10
        return (-(p.L_R + p.F), 0.0, p.F, -R, p.L_R * TL, 0.0)
    if regime == Regime.DEVELOP:  # Eq. 9 + 11, Eq. 10
        return (-(p.L_D + p.F), 0.0, p.F, -R, p.L_D * TL, 0.0)
    # Eq. 9 + 12 with M_R = 1 - M_A - M_F, Eq. 10
    return (-(p.L_D + p.F), -p.L_D, p.F, -R, p.L_D, 0.0)


def _classify(ma: float, mf: float, TL: float, p: ThreeCompartmentParams) -> Regime:
    """Regime of a state; on the 11|12 boundary the direction of ``RC - TL`` decides."""
    if ma >= TL:
        return Regime.RELAX
    g = (1.0 - mf) - TL  # RC - TL
    if g > BOUNDARY_TOL:
        return Regime.DEVELOP
    if g < -BOUNDARY_TOL:
        return Regime.EXHAUSTED
    return Regime.EXHAUSTED if leaves_downward(ma, mf, TL, p) else Regime.DEVELOP


_Next = tuple[_Segment, Regime | None, float, float]


def _next_segment(regime: Regime, t0: float, ma0: float, mf0: float, TL: float, p: ThreeCompartmentParams) -> _Next:
    """Solve one regime exactly from ``(t0, M_A, M_F)``: ``(segment, next_regime, ma1, mf1)``."""
    sa, sf = affine_solution(*_regime_system(regime, TL, p), ma0, mf0)
    if regime == Regime.RELAX and TL <= 0.0:  # rest: M_A decays to 0 and never reaches TL; nothing can fail
        return _Segment(regime, t0, math.inf, sa, sf), None, math.nan, math.nan
    if regime == Regime.RELAX:
        # M_A(s) = a∞ + (a0 - a∞) e^{-k s}, a∞ = L_R TL/k < TL: crosses TL at s = ln((a0-a∞)/(TL-a∞))/k
        k = p.L_R + p.F
        a_inf = p.L_R * TL / k
        s_sw = math.log((ma0 - a_inf) / (TL - a_inf)) / k if ma0 > TL else 0.0
        mf1 = sf(s_sw)
        nxt = _classify(math.nextafter(TL, -math.inf), mf1, TL, p)  # M_A' = -F TL < 0 here
        if nxt == Regime.EXHAUSTED:
            mf1 = 1.0 - TL
        return _Segment(regime, t0, t0 + s_sw, sa, sf), nxt, TL, mf1
    if regime == Regime.DEVELOP:
        # failure: M_F(s) - (1 - TL) becomes positive (M_A stays below TL in regime 11)
        s = first_up_crossing(sf.combine(sa, 1.0, 0.0, -(1.0 - TL)))
        nxt = Regime.EXHAUSTED
    else:
        # back to regime 11: (1 - TL) - M_F becomes positive (M_A < RC < TL, so not 13 first)
        s = first_up_crossing(sf.combine(sa, -1.0, 0.0, 1.0 - TL))
        nxt = Regime.DEVELOP
    if s is None:
        return _Segment(regime, t0, math.inf, sa, sf), None, math.nan, math.nan
    return _Segment(regime, t0, t0 + s, sa, sf), nxt, sa(s), 1.0 - TL


# -------- Results -----------------------------------------------------


def segment_groups(starts: np.ndarray, t: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """``(i, sel)`` for every segment ``i`` (ascending ``starts``) holding some of the times ``t``; ``sel`` selects them.

    A time before the first start belongs to the first segment, one past the last start to the last.
    """
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
    for i in np.unique(idx):
        yield int(i), idx == i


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
        regime = _classify(ma, mf, TL, params)
        self._pending: tuple[Regime, float, float, float] | None = (regime, 0.0, ma, mf)
        self.failed_at_start = (1.0 - mf) - TL < -BOUNDARY_TOL
        self.endurance_time_s = math.inf
        self.holds_forever = False
        if regime == Regime.EXHAUSTED:
            self.endurance_time_s = 0.0
            return
        while (nxt := self._step()) is not None:
            if nxt == Regime.EXHAUSTED and regime != Regime.EXHAUSTED:
                self.endurance_time_s = self._segments[-1].t1
                return
            regime = nxt
        self.holds_forever = True

    def _step(self) -> Regime | None:
        """Solve the pending segment; the regime that follows it (``None``: the last segment)."""
        if len(self._segments) >= MAX_SEGMENTS:  # pragma: no cover - defensive
            raise RuntimeError("too many regime switches")
        assert self._pending is not None  # stepped only while a segment is pending
        regime, t0, ma, mf = self._pending
        seg, nxt, ma1, mf1 = _next_segment(regime, t0, ma, mf, self.target_load, self.params)
        self._segments.append(seg)
        self._pending = None if nxt is None else (nxt, seg.t1, ma1, mf1)
        return nxt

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
            raise InputError("sample times must be finite and >= 0")
        t_max = float(np.max(tt)) if tt.size else 0.0
        if t_max > self.endurance_time_s and not continue_past_failure:
            raise InputError(
                f"t = {t_max:g} s is past the endurance time {self.endurance_time_s:g} s; "
                "pass continue_past_failure=True to follow regime 12"
            )
        self._extend_to(t_max)
        ma = np.empty_like(tt)
        mf = np.empty_like(tt)
        for i, sel in segment_groups(np.array([s.t0 for s in self._segments]), tt):
            seg = self._segments[i]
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


def simulate_constant_load(TL: float, params: ThreeCompartmentParams | str, initial: InitialSpec = "active", *,
                           parameters: PaperParameters | None = None) -> ConstantLoadResult:
    """Exact 3CC solution (Eq. 8–13) for a constant target load from any state.

    With ``x = (M_A, M_F)`` and ``M_R = 1 - M_A - M_F`` every regime is affine.
    Regimes 13 (``L = L_R``) and 11 (``L = L_D``) are triangular, with the closed
    forms of :func:`~.three_compartment.constant_load_state` (``k = L + F``,
    ``a∞ = L·TL/k``, ``f∞ = F a∞/R``; ``s`` = time since the regime was entered). Regime 13 is left when
    ``M_A = TL``, at ``s = ln((a0 - a∞)/(TL - a∞))/k`` (``a∞ < TL``), into
    regime 11 (or directly 12 if ``M_R = 0`` there). In regime 11 ``M_A``
    moves monotonically to ``a∞ < TL`` so only failure (``M_F = 1 - TL``) can
    end it; ``M_F`` has at most one extremum, found analytically, and the
    crossing is found with Brent's method on the monotone pieces (a tail crossing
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
    tl = validate_target_load(TL)
    p = joint_params(params, parameters)
    state0 = initial_state(initial, parameters)
    # the exact solver uses (M_A, M_F); M_R = 1 - M_A - M_F makes the sum exactly one
    return ConstantLoadResult(tl, p, state0)


def endurance_time(TL: float, params: ThreeCompartmentParams | str, initial: InitialSpec = "active", *,
                   parameters: PaperParameters | None = None) -> float:
    """Endurance time (s) for a constant target load: first time ``RC < TL``.

    Returns ``math.inf`` if the load can be held forever (never a placeholder
    number). See :func:`simulate_constant_load` for the arguments.
    """
    return simulate_constant_load(TL, params, initial, parameters=parameters).endurance_time_s


def joint_endurance_times(torques_N_m: Mapping[str, float], parameters: PaperParameters | None = None,
                          initial: InitialSpec = "active") -> dict[str, tuple[float, float]]:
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


