"""Fatigue over repetitions of a lifting motion: a sampled target load repeated cycle after cycle, exact.

A lift of period ``P`` (s) gives joint *i* a step-function target load (Eq. 14): ``loads[i]`` (``TL_i,k >= 0``)
for ``durations`` ``d_k`` (s, ``Σ d_k = P``), then ``rest_s`` s at ``TL = 0``; its cycle (:func:`cycle_phases`) is
``(d_1, TL_i,1), …, (d_n, TL_i,n), (rest_s, 0)``, of period ``P + rest_s``, and ``(M_R, M_A, M_F)`` carries over.
It fails at the first ``t`` with ``RC(t) = M_R + M_A < TL_i(t)`` (entry into Eq. 12); each sub-interval is solved
in closed form (:func:`~fatigue_posture.fatigue.phases.step_phase`), so the chain is exact up to rounding.

* :func:`repeat_cycles`: each joint's :func:`~fatigue_posture.fatigue.timeline.simulate_timeline`, the body's first
  failure, and per-cycle records: exact passes until ``M_A`` settles, then ``M_F,n = M_F* + α^n (M_F,0 − M_F*)``.
  Stepping every cycle costs about 9–17 µs per sub-interval and joint (2.6–5 s for 100 cycles × 600 sub-intervals
  × 5 joints); the closed form agrees with it to rounding (~3e-13 after 100 cycles) at no cost.
* :func:`step_cycle`: one exact cycle of all joints from given states (re-planning, the motion changing per cycle).
* :func:`resimulate_cycles`: the independent ``solve_ivp`` check on the same step function.

Per-joint parameters come from the task's fatigue model: ``{j: task.joint_params(j) for j in task.fatigue_joints}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple
from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import InputError
from ..io import encode_json
from ..limits import MAX_PHASE_S, MIN_PHASE_S
from .piecewise import sequence_boundaries, step_load
from .three_compartment import ThreeCompartmentParams, full_state, initial_state
from .timeline import MAX_CYCLES, JointTimeline, LoadPhase, cycle_pass, settling_cycles, simulate_timeline, state_at

__all__ = ["CycleFailure", "CycleStep", "JointCycle", "CycleRecord", "RepetitionOutcome", "Resimulation", "cycle_phases",
           "step_cycle", "repeat_cycles", "resimulate_cycles", "DEFAULT_RECORD_CYCLES", "TIE_REL"]

State = tuple  # (M_R, M_A, M_F), fractions summing to one
#: per-cycle records kept by default (the cap for long runs: 10 000 lifts is a long shift)
DEFAULT_RECORD_CYCLES = 10_000
#: failures this close (relative, in time) are one failure: every such joint is a failing joint
TIE_REL = 1e-12


def _vector(values, what: str, lo: float, hi: float, n: int | None = None) -> np.ndarray:
    """``values`` as a 1-D float array with every entry finite in ``[lo, hi]``; one-line InputError otherwise."""
    try:
        v = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a sequence of numbers, got {values!r}") from None
    if v.ndim != 1 or v.size == 0 or (n is not None and v.size != n):
        need = "a non-empty 1-D sequence" if n is None else f"{n} values, one per duration"
        raise InputError(f"{what} must be {need}, got shape {v.shape}")
    bad = np.flatnonzero(~(np.isfinite(v) & (v >= lo) & (v <= hi)))
    if bad.size:
        valid = f"{lo:g} … {hi:g} s" if n is None else "a finite fraction >= 0 (Eq. 14)"
        raise InputError(f"{what}[{int(bad[0])}] = {float(v[bad[0]])!r}: must be {valid}")
    return v


def _rest(rest_s) -> float:
    r = float(rest_s) if isinstance(rest_s, (int, float, np.floating)) and not isinstance(rest_s, bool) else math.nan
    if not (r == 0.0 or MIN_PHASE_S <= r <= MAX_PHASE_S):
        raise InputError(f"rest_s must be 0 or {MIN_PHASE_S:g} … {MAX_PHASE_S:g} s, got {rest_s!r}")
    return r


def _count(value, what: str, lo: int, none_ok: bool = False):
    if not ((value is None and none_ok) or (type(value) is int and lo <= value <= MAX_CYCLES)):
        raise InputError(f"{what} must be an integer in {lo} … {MAX_CYCLES}{' or None' if none_ok else ''}, got {value!r}")
    return value


def _same_joints(what: str, given, joints) -> None:
    if not isinstance(given, Mapping) or set(given) != set(joints):
        keys = sorted(map(str, given)) if isinstance(given, Mapping) else type(given).__name__
        raise InputError(f"{what} must name exactly the joints of params {sorted(joints)}, got {keys}")


def _inputs(durations, loads, params, initial, rest_s):
    """Checked ``(params, phases, states)``: joint → parameters, → its cycle, → ``(1 − M_A − M_F, M_A, M_F)``."""
    if not isinstance(params, Mapping) or not params or not all(isinstance(p, ThreeCompartmentParams) for p in params.values()):
        raise InputError("params must be a non-empty mapping joint → ThreeCompartmentParams (task.joint_params(j))")
    _same_joints("loads", loads, params)
    if isinstance(initial, Mapping):
        _same_joints("initial", initial, params)
    phases, states = {}, {}
    for j in params:
        phases[j] = cycle_phases(durations, loads[j], rest_s, joint=j)
        spec = initial[j] if isinstance(initial, Mapping) else initial
        _, ma, mf = initial_state(tuple(spec) if isinstance(spec, np.ndarray) else spec)
        states[j] = full_state(ma, mf)
    return dict(params), phases, states


def cycle_phases(durations: Sequence[float], loads_of_joint: Sequence[float], rest_s: float = 0.0,
                 *, joint: str = "") -> tuple[LoadPhase, ...]:
    """One joint's cycle as :class:`~fatigue_posture.fatigue.timeline.LoadPhase` s: ``n`` holds (``kind="hold"``, also where ``TL = 0``),
    then a rest if ``rest_s > 0``.

    ``durations`` (s, each 1 ms … 1e7 s) and ``loads_of_joint`` (``n`` finite fractions ``>= 0``; above 1 fails at once) give the
    sub-intervals, ``rest_s`` the rest at ``TL = 0`` (0: none, else 1 ms … 1e7 s), ``joint`` the name for messages. A length mismatch, a
    non-finite or negative value or a duration out of range is a one-line InputError.
    """
    d = _vector(durations, "durations", MIN_PHASE_S, MAX_PHASE_S)
    tl = _vector(loads_of_joint, f"loads[{joint!r}]" if joint else "loads", 0.0, math.inf, d.size)
    rest = _rest(rest_s)
    return tuple(LoadPhase(float(a), float(b)) for a, b in zip(d, tl)) + ((LoadPhase(rest, 0.0, "rest"),) if rest else ())


def _first(times: Mapping[str, float]) -> tuple[float, tuple[str, ...]]:
    """The earliest time and every joint within :data:`TIE_REL` of it, in time order (none if all are inf)."""
    t0 = min(times.values())
    tied = [] if math.isinf(t0) else [j for j in times if times[j] <= t0 + TIE_REL * max(1.0, t0)]
    return t0, tuple(sorted(tied, key=lambda j: times[j]))


class CycleFailure(NamedTuple):
    """Where in a cycle a joint fails: ``interval`` (0-based index into ``durations``; ``n`` is the rest) and
    ``time_in_cycle_s`` (s from the cycle start)."""

    interval: int
    time_in_cycle_s: float


@dataclass(frozen=True)
class CycleStep:
    """One exact cycle of every joint (:func:`step_cycle`); each joint runs on its own until its failure.

    Attributes:
        states: joint → ``(M_R, M_A, M_F)`` at the cycle end, or at the joint's failure.
        failures: joint → :class:`CycleFailure`, or ``None`` (held through the cycle).
        peak_load: joint → largest ``TL`` of the cycle (fraction).
        rc: joint → ``RC = M_R + M_A`` of ``states`` (fraction; at a failure ``= TL``, or ``< TL`` at a jump of TL).
        margin: joint → smallest ``RC − TL`` over the developing parts of the cycle (``inf``: none).
    """

    states: Mapping[str, State]
    failures: Mapping[str, CycleFailure | None]
    peak_load: Mapping[str, float]
    rc: Mapping[str, float]
    margin: Mapping[str, float]

    @property
    def first_failure(self) -> tuple[float, tuple[str, ...]]:
        """``(time from the cycle start s, joints)`` of the first failure (ties: :data:`TIE_REL`); ``(inf, ())``: none."""
        return _first({j: math.inf if f is None else f.time_in_cycle_s for j, f in self.failures.items()})


def step_cycle(states, durations: Sequence[float], loads: Mapping[str, Sequence[float]],
               params: Mapping[str, ThreeCompartmentParams], rest_s: float = 0.0) -> CycleStep:
    """One exact cycle of every joint (:func:`~fatigue_posture.fatigue.timeline.cycle_pass`) from ``states``, joint →
    ``(M_R, M_A, M_F)`` (or one triple / ``"active"`` / ``"rest"`` for all); the rest as for :func:`repeat_cycles`."""
    params, phases, start = _inputs(durations, loads, params, states, rest_s)
    new, fails, margins = {}, {}, {}
    for j, p in params.items():
        ma, mf, failure, margins[j], _ = cycle_pass(start[j][1], start[j][2], phases[j], p)
        new[j] = full_state(ma, mf)
        fails[j] = None if failure is None else CycleFailure(
            failure[0], math.fsum(ph.duration_s for ph in phases[j][: failure[0]]) + failure[1])
    return CycleStep(states=new, failures=fails, peak_load={j: max(ph.target_load for ph in phases[j]) for j in params},
                     rc={j: s[0] + s[1] for j, s in new.items()}, margin=margins)


@dataclass(frozen=True)
class JointCycle:
    """One joint in a :class:`CycleRecord`: ``peak_load`` (largest ``TL`` of the cycle), ``state`` at the record's end."""

    peak_load: float
    state: State  # (M_R, M_A, M_F)
    failed: bool = False  # this joint fails at the record's end

    @property
    def rc(self) -> float:
        """Residual capacity ``RC = M_R + M_A`` at the record's end (fraction)."""
        return self.state[0] + self.state[1]


@dataclass(frozen=True)
class CycleRecord:
    """Every joint after cycle ``cycle`` (1-based), at ``t_end_s`` s from ``t = 0`` (rests counted). The failing
    cycle's record ends at the body's first failure (``ended_by_failure``): every joint's state is taken then."""

    cycle: int
    t_end_s: float
    ended_by_failure: bool
    joints: Mapping[str, JointCycle]


@dataclass(frozen=True)
class RepetitionOutcome:
    """The exact outcome of repeating a lift (:func:`repeat_cycles`); times in s, compartments as fractions.

    Attributes:
        lift_s, rest_s, cycle_s: the lift ``P``, the rest after it and the cycle ``P + rest_s``.
        max_cycles: the cycles asked for (``None``: repeated until failure, or for ever).
        initial: joint → ``(M_R, M_A, M_F)`` at ``t = 0``.
        timelines: joint → its :class:`~fatigue_posture.fatigue.timeline.JointTimeline` (``cycles = max_cycles``).
        holds_forever: no joint ever fails, however often the lift is repeated (proved by the periodic orbits).
        failure_cycle: 1-based cycle of the body's first failure with the lift repeated indefinitely (``None`` iff
            ``holds_forever``); it does not depend on ``max_cycles``.
        failure_interval: sub-interval of that failure (0-based index into ``durations``; ``n`` is the rest).
        failing_joints: the joints failing at that moment (ties within :data:`TIE_REL`, in time order; empty iff ``holds_forever``).
        endurance_s: time of that failure from ``t = 0``, rests counted (``inf`` iff ``holds_forever``).
        failed: that failure falls within ``max_cycles`` (always, if it fails and ``max_cycles`` is ``None``).
        cycles_to_failure: whole cycles completed before that failure, ``failure_cycle − 1``, if ``failed``;
            ``None`` otherwise (it holds forever, or fails only after ``max_cycles``).
        records: a :class:`CycleRecord` per cycle ``1 … min(record_cycles, last)`` (``last``: ``failure_cycle −
            1`` if ``failed``, else ``max_cycles``, else ``record_cycles``), then, if ``failed``, the failing cycle's.
    """

    lift_s: float
    rest_s: float
    cycle_s: float
    max_cycles: int | None
    initial: Mapping[str, State]
    timelines: Mapping[str, JointTimeline]
    holds_forever: bool
    failure_cycle: int | None
    failure_interval: int | None
    failing_joints: tuple[str, ...]
    endurance_s: float
    failed: bool
    cycles_to_failure: int | None
    records: tuple[CycleRecord, ...]

    @property
    def failing_joint(self) -> str | None:
        """The first joint to fail (``None`` if none ever does)."""
        return self.failing_joints[0] if self.failing_joints else None

    @property
    def cycles_completed(self) -> int | None:
        """Whole cycles completed: ``cycles_to_failure`` if ``failed``, else ``max_cycles`` (``None``: for ever)."""
        return self.cycles_to_failure if self.failed else self.max_cycles

    def to_json_dict(self) -> dict:
        """A JSON-safe dict (SI units) by :func:`fatigue_posture.io.encode_json` (``inf`` as ``"inf"``, NaN and
        ``None`` as ``null``); states as ``{"MR", "MA", "MF"}``, per joint its timeline's outcome."""
        st = lambda s: {"MR": float(s[0]), "MA": float(s[1]), "MF": float(s[2])}  # noqa: E731
        keys = ("lift_s", "rest_s", "cycle_s", "max_cycles", "holds_forever", "failed", "cycles_to_failure",
                "cycles_completed", "failure_cycle", "failure_interval", "failing_joint", "endurance_s")
        joints = {j: {"cycles_completed": jt.cycles_completed, "failed_within_cycles": jt.failed,
                      "holds_forever": jt.holds_forever, "failure_cycle": jt.failure_cycle,
                      "failure_interval": jt.failure_phase, "endurance_s": jt.endurance_s,
                      "final_state": None if jt.cycles is None and jt.holds_forever else st(jt.final_state),
                      "periodic_state": {**st(jt.orbit.state), "margin": jt.orbit.margin} if jt.orbit.sustainable
                      else None} for j, jt in self.timelines.items()}
        records = [{"cycle": r.cycle, "t_end_s": r.t_end_s, "ended_by_failure": r.ended_by_failure,
                    "joints": {j: {"peak_load": c.peak_load, **st(c.state), "RC": c.rc, "failed": c.failed}
                               for j, c in r.joints.items()}} for r in self.records]
        return encode_json({**{k: getattr(self, k) for k in keys}, "failing_joints": list(self.failing_joints),
                            "initial": {j: st(s) for j, s in self.initial.items()}, "joints": joints, "records": records})


def _cycle_ends(phases, p, start, orbit, count: int) -> list:
    """``(M_R, M_A, M_F)`` at the end of cycles 1 … ``count``, none of which fails: exact passes until ``M_A`` has
    settled (:func:`~fatigue_posture.fatigue.timeline.settling_cycles`), then ``M_F,k = M_F* + α^k (M_F,s − M_F*)``."""
    _, ma, mf = start
    settling = settling_cycles(ma, mf, phases, p, orbit, count)
    mf = settling[-1][1] if settling else mf
    return ([full_state(a, f) for a, f in settling]
            + [full_state(orbit.ma, orbit.mf_after(mf, k)) for k in range(1, count - len(settling) + 1)])


def repeat_cycles(durations: Sequence[float], loads: Mapping[str, Sequence[float]],
                  params: Mapping[str, ThreeCompartmentParams], initial="active", *, rest_s: float = 0.0,
                  max_cycles: int | None = None, record_cycles: int = DEFAULT_RECORD_CYCLES) -> RepetitionOutcome:
    """The exact fatigue of every joint over repetitions of one lift (module docstring). The body's first failure is the earliest of the
    joints' timeline failures; the records before it follow the regime formulas (the timelines showed no failure there), the failing cycle's
    record is the state at the failure (``state_at`` for the joints still holding). ``initial`` is ``"active"``, ``"rest"``,
    ``(M_R, M_A, M_F)`` or a mapping joint → one of those; ``max_cycles`` 1 … ``MAX_CYCLES`` (``None``: until failure, or for ever);
    ``record_cycles >= 0`` whole cycles are recorded at most. A bad argument is a one-line InputError naming it."""
    params, phases, start = _inputs(durations, loads, params, initial, rest_s)
    max_cycles = _count(max_cycles, "max_cycles", 1, none_ok=True)
    record_cycles = _count(record_cycles, "record_cycles", 0)
    cycle = next(iter(phases.values()))
    cycle_s = math.fsum(ph.duration_s for ph in cycle)
    timelines = {j: simulate_timeline(phases[j], params[j], start[j], max_cycles) for j in params}
    t_fail, failing = _first({j: jt.endurance_s for j, jt in timelines.items()})
    first = timelines[failing[0]] if failing else None
    fail_cycle = first.failure_cycle if first else None
    failed = fail_cycle is not None and (max_cycles is None or fail_cycle <= max_cycles)
    last = fail_cycle - 1 if fail_cycle is not None and failed else (max_cycles or record_cycles)  # the last whole cycle
    peak = {j: max(ph.target_load for ph in phases[j]) for j in params}
    count = min(record_cycles, last)
    ends = {j: _cycle_ends(phases[j], params[j], start[j], timelines[j].orbit, count) for j in params}
    records = [CycleRecord(n, n * cycle_s, False, {j: JointCycle(peak[j], ends[j][n - 1]) for j in params}) for n in range(1, count + 1)]
    if failed:
        at = {j: timelines[j].final_state if j in failing else state_at(phases[j], params[j], start[j], t_fail) for j in params}
        records.append(CycleRecord(last + 1, t_fail, True, {j: JointCycle(peak[j], at[j], j in failing) for j in params}))
    return RepetitionOutcome(
        lift_s=math.fsum(ph.duration_s for ph in cycle if ph.kind == "hold"), rest_s=_rest(rest_s), cycle_s=cycle_s,
        max_cycles=max_cycles, initial=start, timelines=timelines, holds_forever=not failing,
        failure_cycle=fail_cycle, failure_interval=first.failure_phase if first else None,
        failing_joints=failing, endurance_s=t_fail, failed=failed,
        cycles_to_failure=last if failed else None, records=tuple(records))


@dataclass(frozen=True)
class Resimulation:
    """One joint's lifts integrated by ``solve_ivp`` (:func:`resimulate_cycles`).

    Attributes:
        cycle_end_states: ``(M_R, M_A, M_F)`` at the end of each whole cycle completed (cycle 1 first).
        failure_time_s, failure_cycle, failure_state: the failure's time from ``t = 0`` (s), 1-based cycle and
            ``(M_R, M_A, M_F)`` (all ``None``: no failure within the cycles).
    """

    cycle_end_states: tuple[State, ...]
    failure_time_s: float | None
    failure_cycle: int | None
    failure_state: State | None


def _clean(ma: float, mf: float) -> State:
    """A solver state as a valid triple: rounding-level negatives (> −1e-12) set to 0, ``M_R = 1 − M_A − M_F``."""
    ma, mf = (0.0 if -1e-12 < v < 0.0 else float(v) for v in (ma, mf))
    return full_state(ma, mf)


def resimulate_cycles(durations: Sequence[float], loads: Mapping[str, Sequence[float]],
                      params: Mapping[str, ThreeCompartmentParams], initial, cycles: int, rest_s: float = 0.0,
                      *, rtol: float = 1e-10, atol: float = 1e-12) -> dict[str, Resimulation]:
    """joint → :class:`Resimulation`: the lifts of :func:`repeat_cycles` integrated by ``solve_ivp``, joint by joint, for ``cycles >= 1``
    cycles or until the joint fails (``rtol``, ``atol``: the solver's tolerances).

    ``TL(t)`` is the step function of :func:`cycle_phases` (right-continuous); ``simulate_time_varying`` runs one cycle at a time
    (``t_end = P + rest_s``) from the previous cycle's end state, with every sub-interval boundary as a breakpoint. It shares only the
    model's equations (Eq. 8–13) with the exact solver. About 0.4 s per cycle and joint for 600 sub-intervals.
    """
    from .ode import simulate_time_varying  # scipy.integrate (about 0.7 s to import): only for this cross-check
    params, phases, start = _inputs(durations, loads, params, initial, rest_s)
    cycles = _count(cycles, "cycles", 1)
    out = {}
    for j, p in params.items():  # one joint at a time: each restarts at every breakpoint
        durations_j = [ph.duration_s for ph in phases[j]]
        TL, stops = step_load([ph.target_load for ph in phases[j]], durations_j)
        cycle_s = float(sequence_boundaries(durations_j)[-1])
        state, states = start[j], []
        fail: tuple[float | None, int | None, State | None] = (None, None, None)
        for n in range(1, cycles + 1):
            sim = simulate_time_varying(TL, p, state, t_end=cycle_s, breakpoints=stops, rtol=rtol, atol=atol)
            if (t_f := sim.endurance_s) is not None:  # failed
                at = sim.sample(t_f)
                fail = ((n - 1) * cycle_s + t_f, n, _clean(at.MA[0], at.MF[0]))
                break
            states.append(state := _clean(sim.MA[-1], sim.MF[-1]))
        out[j] = Resimulation(tuple(states), *fail)
    return out
