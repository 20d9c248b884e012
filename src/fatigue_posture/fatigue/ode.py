"""An independent 3CC simulator for a time-varying target load: ``scipy.integrate.solve_ivp``.

It integrates Eq. 8–13 regime by regime with event functions
``M_A - TL(t)`` and ``RC - TL(t)``, restarting at each event, so no step
crosses a switch of ``C(t)``. It shares no code with the exact solver of
:mod:`fatigue_posture.fatigue.exact` beyond the model's equations and is the
tests' second integration method (and the re-simulation of time-varying
loads).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import InputError
from ..params import PaperParameters
from .exact import MAX_SEGMENTS, Trajectory
from .three_compartment import (
    BOUNDARY_TOL,
    InitialSpec,
    Regime,
    ThreeCompartmentParams,
    derivatives,
    initial_state,
    joint_params,
    leaves_downward,
    recovery_rate,
)

__all__ = ["TimeVaryingResult", "simulate_time_varying"]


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
                raise InputError(f"sample time beyond the simulated span [0, {self.t[-1]:g}] s")
            y[:, sel] = sol(np.clip(tt[sel], t0, t1)) if t1 > t0 else np.repeat(sol(t0)[:, None], sel.sum(), 1)
        return Trajectory(t=tt, MR=y[0], MA=y[1], MF=y[2])


def _regime_rhs(regime: Regime, TL_fn, p: ThreeCompartmentParams):
    F, L_D, L_R = p.F, p.L_D, p.L_R
    relaxing = regime == Regime.RELAX

    def rhs(t, y):
        mr, ma, mf = y
        tl = TL_fn(t)
        R = recovery_rate(p, float(tl), relaxing)  # 3CC-r (Looft et al. 2018): r·R while the muscle rests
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
    breakpoints=(),
) -> TimeVaryingResult:
    """Integrate Eq. 8–13 for a time-varying target load ``TL(t)`` with ``solve_ivp``.

    The integration is done regime by regime: in each regime the right-hand
    side is smooth (one of Eq. 11–13), and terminal events stop it at the
    switches — ``M_A - TL(t)`` (11 ↔ 13, 12 → 13) and ``RC - TL(t)``
    (11 → 12 = failure, 12 → 11) — where it restarts with the new regime. No
    fixed step ever crosses a switch. ``TL`` should be continuous in ``t``
    between ``breakpoints``: at each breakpoint (a jump of ``TL``, e.g. a work–rest
    phase boundary; ``TL`` right-continuous there) the integration stops and
    restarts with the regime of the new load, and within a piece the load is
    read only inside it, so no step straddles a jump.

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
        breakpoints: times (s) where ``TL`` jumps (ignored with smoothing).

    Returns:
        :class:`TimeVaryingResult`. Without a failure before ``t_end`` it reports
        "no failure within horizon" (``endurance_time_s = None``), never "forever".
    """
    p = joint_params(params, parameters)
    y0 = np.array(initial_state(initial, parameters), dtype=float)
    y0[0] = 1.0 - y0[1] - y0[2]  # as in the exact solver: the sum is exactly one
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise InputError(f"t_end must be a finite positive time in s, got {t_end!r}")

    def TL(t: float) -> float:
        v = float(target_load_fn(t))
        if not (math.isfinite(v) and v >= 0.0):
            raise InputError(f"target load must be a finite fraction >= 0, got TL({t:g}) = {v!r}")
        return v

    stops = sorted({float(b) for b in breakpoints if 0.0 < float(b) < t_end})

    def piece(t0: float):
        """End of the piece starting at ``t0`` and ``TL`` read inside it only."""
        i = next((k for k, b in enumerate(stops) if b > t0), None)
        if i is None:
            return t_end, TL
        end = stops[i]
        last = math.nextafter(end, -math.inf)
        return end, (lambda t: TL(min(t, last)))

    def g_ma(t, y, tl_fn=TL):
        tl = tl_fn(t)
        # at rest (TL = 0) M_A >= 0 decays towards 0 and cannot cross TL; its rounding-level
        # undershoot is no switch (it made the relaxation chatter between Eq. 13 and Eq. 11)
        return y[1] - tl if tl > 0.0 else 1.0

    def g_rc(t, y, tl_fn=TL):
        return y[0] + y[1] - tl_fn(t)

    tl0 = TL(0.0)
    failed_at_start = bool((1.0 - y0[2]) - tl0 < -BOUNDARY_TOL)  # RC(0) < TL(0), same test as the exact solver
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
        if g > BOUNDARY_TOL:
            return Regime.DEVELOP
        if g < -BOUNDARY_TOL:
            return Regime.EXHAUSTED
        h2 = 1e-4 * max(1.0, t)
        d2tl = (TL(t + 2 * h2) - 2 * TL(t + h2) + tl) / h2**2
        return Regime.EXHAUSTED if leaves_downward(ma, mf, tl, p, dtl, d2tl) else Regime.DEVELOP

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
    for _ in range(MAX_SEGMENTS + 4 * len(stops)):  # each breakpoint restarts a segment
        t_stop, tl_piece = piece(t)
        gm = lambda tt, yy, f=tl_piece: g_ma(tt, yy, f)  # noqa: E731
        gr = lambda tt, yy, f=tl_piece: g_rc(tt, yy, f)  # noqa: E731
        if regime == Regime.RELAX:
            events = [(_event(gm, -1, t), "ma")]
        elif regime == Regime.DEVELOP:
            events = [(_event(gm, +1, t), "ma"), (_event(gr, -1, t), "rc")]
        else:
            events = [(_event(gr, +1, t), "rc"), (_event(gm, +1, t), "ma")]
        rhs = _regime_rhs(regime, tl_piece, p)
        evs = [e for e, _ in events]
        sol = solve_ivp(rhs, (t, t_stop), y, events=evs, **kw)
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
                sol2 = solve_ivp(rhs, (t_prev, min(t_stop, t_ev + h)), y_prev, events=evs, **kw2)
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
            if t_stop >= t_end:
                break
            # a breakpoint: the load jumps; restart in the regime of the new load
            t, y = t_stop, sol.y[:, -1].copy()
            y[0] = 1.0 - y[1] - y[2]
            new = classify(t, y)
        else:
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
        if new != regime or sol.status == 1:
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
