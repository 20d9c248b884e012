"""Exact solution of the 3CC model (Eq. 8–13) for a constant target load, from any state.

Every regime of ``C(t)`` is an affine 2×2 system in ``(M_A, M_F)`` (:mod:`.affine`), so the solution is
piecewise exponential; :func:`simulate_constant_load` follows it regime by regime, the switching and failure
times located analytically or by Brent's method on monotone pieces, so no crossing can be missed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Iterator, Mapping

import numpy as np

from ..errors import InputError
from ..params import PaperParameters, load_parameters
from .affine import Signal, affine_solution, first_up_crossing
from .three_compartment import (BOUNDARY_TOL, InitialSpec, Regime, ThreeCompartmentParams, initial_state, joint_params,
                                joint_target_load, leaves_downward, regime_system, relax_time, validate_target_load)

__all__ = ["segment_groups", "Trajectory", "ConstantLoadResult", "simulate_constant_load", "endurance_time",
           "joint_endurance_times", "MAX_SEGMENTS"]

#: most regime segments followed in one simulation (defensive bound)
MAX_SEGMENTS = 10_000


class _Segment:
    """One regime of the exact solution: ``t0 <= t <= t1`` (``t1`` may be ``inf``)."""

    __slots__ = ("regime", "t0", "t1", "ma", "mf")

    def __init__(self, regime: Regime, t0: float, t1: float, ma: Signal, mf: Signal):
        self.regime, self.t0, self.t1, self.ma, self.mf = regime, t0, t1, ma, mf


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
    sa, sf = affine_solution(*regime_system(regime, TL, p), ma0, mf0)
    if regime == Regime.RELAX and TL <= 0.0:  # rest: M_A decays to 0 and never reaches TL; nothing can fail
        return _Segment(regime, t0, math.inf, sa, sf), None, math.nan, math.nan
    if regime == Regime.RELAX:
        s_sw = relax_time(ma0, TL, p)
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


def segment_groups(starts: np.ndarray, t: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """``(i, sel)`` for every segment ``i`` (ascending ``starts``) holding some of the times ``t``; ``sel`` selects them. A time before the
    first start belongs to the first segment, one past the last start to the last."""
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
    for i in np.flatnonzero(np.bincount(idx, minlength=len(starts))):  # np.unique(idx), without importing numpy.ma (17 ms)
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
    """Exact 3CC solution for a constant target load ``TL`` (:func:`simulate_constant_load`). ``target_load``, ``params``, ``initial_state``
    (``(M_R, M_A, M_F)`` at 0); ``endurance_s``: first time ``RC < TL``, s, ``math.inf`` iff ``holds_forever`` (proved by the exact
    solution); ``failed_at_start``: ``RC(0) < TL``."""

    def __init__(self, TL: float, params: ThreeCompartmentParams, state0: tuple[float, float, float]):
        self.target_load, self.params, self.initial_state = TL, params, state0
        _, ma, mf = state0
        self._segments: list[_Segment] = []
        regime = _classify(ma, mf, TL, params)
        self._pending: tuple[Regime, float, float, float] | None = (regime, 0.0, ma, mf)
        self.failed_at_start = (1.0 - mf) - TL < -BOUNDARY_TOL
        self.endurance_s, self.holds_forever = math.inf, False
        if regime == Regime.EXHAUSTED:
            self.endurance_s = 0.0
            return
        while (nxt := self._step()) is not None:
            if nxt == Regime.EXHAUSTED:  # the first entry into regime 12: the failure
                self.endurance_s = self._segments[-1].t1
                return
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
        if self._pending is not None and self._pending[0] == Regime.EXHAUSTED and (not out or out[-1] != Regime.EXHAUSTED):
            out += (Regime.EXHAUSTED,)
        return out

    def sample(self, t, *, continue_past_failure: bool = False) -> Trajectory:
        """Exact ``M_R, M_A, M_F`` at the scalar or array ``t`` (s, any order, ``t >= 0``). ``continue_past_failure`` allows
        ``t > endurance_s``: the solution continues exactly into regime 12 (and back, if it returns); without it such times, or
        negative ones, are an InputError."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        if tt.size and (np.min(tt) < 0.0 or not np.all(np.isfinite(tt))):
            raise InputError("sample times must be finite and >= 0")
        t_max = float(np.max(tt)) if tt.size else 0.0
        if t_max > self.endurance_s and not continue_past_failure:
            raise InputError(f"t = {t_max:g} s is past the endurance time {self.endurance_s:g} s; "
                             "pass continue_past_failure=True to follow regime 12")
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
        """``n`` uniform samples on ``[0, t_end]`` plus every switch time (for plots); ``t_end`` defaults to the
        endurance time, or to ``5/R`` (five recovery time constants) if the load is held forever."""
        if t_end is None:
            t_end = self.endurance_s if math.isfinite(self.endurance_s) else 5.0 / self.params.R
        t = np.linspace(0.0, t_end, n)
        if continue_past_failure:
            self._extend_to(t_end)
        sw = [s for s in self.switch_times if s <= t_end]
        t = np.unique(np.concatenate([t, sw]))
        return self.sample(t, continue_past_failure=continue_past_failure)

    def __repr__(self) -> str:
        return (f"ConstantLoadResult(TL={self.target_load!r}, joint={self.params.joint!r}, endurance_s="
                f"{self.endurance_s!r}, holds_forever={self.holds_forever}, failed_at_start={self.failed_at_start})")


def simulate_constant_load(TL: float, params: ThreeCompartmentParams | str, initial: InitialSpec = "active", *,
                           parameters: PaperParameters | None = None) -> ConstantLoadResult:
    """Exact 3CC solution (Eq. 8–13) for a constant target load ``TL`` in (0, 1] from any state.

    Regimes 13 (``L = L_R``) and 11 (``L = L_D``) are triangular, with the closed forms of :func:`~.three_compartment.constant_load_state`.
    Regime 13 is left when ``M_A = TL`` (:func:`~.three_compartment.relax_time`), into regime 11 (or directly 12 if ``M_R = 0`` there). In
    regime 11 ``M_A`` moves monotonically to ``a∞ < TL`` so only failure (``M_F = 1 - TL``) can end it; ``M_F`` has at most one extremum,
    found analytically, and the crossing by Brent's method on the monotone pieces (a tail crossing exists iff ``f∞ > 1 - TL``, which also
    catches overshoot). Regime 12, ``M_A' = L_D (1 - M_A - M_F) - F M_A``, ``M_F' = F M_A - R M_F``, is solved by its eigenvalues and only
    followed past failure on request.

    ``params`` is the joint's parameters or a joint name of ``parameters``; ``initial`` is ``"active"`` (Eq. 40–42), ``"rest"`` or
    ``(M_R, M_A, M_F)`` (validated; the solver uses ``(M_A, M_F)``, so ``M_R = 1 - M_A - M_F`` sums to one exactly).
    ``endurance_s = math.inf`` with ``holds_forever`` if the load is held on ``[0, ∞)``.
    """
    return ConstantLoadResult(validate_target_load(TL), joint_params(params, parameters), initial_state(initial, parameters))


def endurance_time(TL: float, params: ThreeCompartmentParams | str, initial: InitialSpec = "active", *,
                   parameters: PaperParameters | None = None) -> float:
    """Endurance time (s) for a constant target load, the first time ``RC < TL`` (:func:`simulate_constant_load`);
    ``math.inf`` if the load can be held forever (never a placeholder number)."""
    return simulate_constant_load(TL, params, initial, parameters=parameters).endurance_s


def joint_endurance_times(torques_N_m: Mapping[str, float], parameters: PaperParameters | None = None,
                          initial: InitialSpec = "active") -> dict[str, tuple[float, float]]:
    """joint → ``(TL, endurance_s)``: the target load (Eq. 14) and endurance time of every joint of
    ``torques_N_m`` (joint → constant torque, N·m; joints with fatigue parameters)."""
    p = parameters or load_parameters()
    out = {}
    for name, tau in torques_N_m.items():
        tl = joint_target_load(float(tau), name, p)
        jp = ThreeCompartmentParams.from_parameters(name, p)
        out[name] = (tl, endurance_time(tl, jp, initial, parameters=p))
    return out


