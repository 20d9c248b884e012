"""The result of a switching strategy: K postures in turn, their loads, durations and the exact endurance (SI units).

What :func:`fatigue_posture.optimize.strategy.solve_strategy` returns and ``solve --strategy switching --json`` writes. Read back, nothing
is trusted: the keys and types are checked, and the endurance, the failing joints and each joint's state at the switches are derived again
from the stored target loads and durations by the exact piecewise simulator (:func:`~fatigue_posture.fatigue.piecewise.hold_sequence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, cast

from ..errors import InputError
from ..fatigue.piecewise import hold_sequence
from ..params import load_parameters
from ..task import Task, co_failing
from .base import ResultRecord, relative_difference, task_where
from .checks import check_posture, check_statics, eq14

__all__ = ["StrategyResult", "STRATEGIES", "STRATEGY_RESIM_REL_TOL", "strategy_loads", "exact_outcome"]

#: the posture strategies of ``solve --strategy``
STRATEGIES = ("single", "switching")
#: an answer's ``solve_ivp`` re-simulation agrees with its exact endurance within this (relative)
STRATEGY_RESIM_REL_TOL = 1e-6


def strategy_loads(phases: list, transitions: list, joint: str) -> tuple[list, list]:
    """One joint's target loads and durations (s) in time order: phase, transition, phase, …, last phase."""
    loads, durations = [], []
    for k, ph in enumerate(phases):
        loads.append(float(ph["target_load"][joint]))
        if k < len(phases) - 1:
            durations.append(float(ph["duration_s"]))
            if k < len(transitions):
                loads.append(float(transitions[k]["target_load"][joint]))
                durations.append(float(transitions[k]["duration_s"]))
    return loads, durations


def exact_outcome(task: Task, phases: list, transitions: list) -> dict:
    """Per fatigue joint the exact :class:`~fatigue_posture.fatigue.piecewise.SequenceOutcome`, last phase held until failure."""
    out = {}
    for j in task.fatigue_joints:
        loads, durations = strategy_loads(phases, transitions, j)
        out[j] = hold_sequence(loads, durations, task.joint_params(j), cast("tuple[float, float, float]", tuple(task.initial_state)))
    return out


@dataclass(repr=False)
class StrategyResult(ResultRecord):
    """A K-phase posture strategy and how long it holds (SI units).

    Attributes:
        strategy: ``"switching"``.
        success: the NLP converged, every posture meets its constraints and the ``solve_ivp`` re-simulation agrees
            with the exact endurance (:mod:`fatigue_posture.optimize.strategy`); when False, ``message`` says why.
        endurance_s: exact endurance of the strategy (the last phase held until the first failure), s.
        optimizer_endurance_s: the NLP's T = Σ durations (+ transitions), s.
        resimulated_endurance_s: the same strategy integrated by ``solve_ivp``, s.
        single_posture_endurance_s: the best single posture's endurance (``solve``), s.
        gain_s: endurance_s − single_posture_endurance_s, s; gain_percent: the same in %.
        failing_joint, failing_joints: the first joint to fail, and every joint within 0.01 % of it.
        joint_endurance_s: fatigue joint → its failure time under the strategy, s (``inf``: never).
        phases: per phase ``{"q", "segment_angles_rad", "torques", "target_load", "start_s", "duration_s",
            "zmp_z_m"}`` (m, rad, N·m, fractions, s); the last phase's duration runs to the failure.
        transitions: per switch ``{"start_s", "duration_s", "target_load", "postures": [{"q", "target_load"}]}``:
            each joint's load through the transition is its largest on the way (``target_load``).
        transition_s: length of every transition, s (0: instantaneous switches).
        states: fatigue joint → ``(M_R, M_A, M_F)`` at the start of every phase and transition, then at the failure.
        alternatives: the other distinct converged strategies, best first (``endurance_s``, ``from``).
        solver: ``{"status", "iterations", "wall_time_s"}`` of the kept run, ``"runs"``: every run's summary.
        search: how the starts were found (grid postures, pairs scored, seeds).
        inertia: quasi-static check of the transitions (largest inertial / static torque), when there are transitions.
        inputs: everything needed to rerun (task, phases, transition_s, search settings).
    """

    strategy: str
    success: bool
    message: str
    endurance_s: float
    optimizer_endurance_s: float
    resimulated_endurance_s: float
    single_posture_endurance_s: float
    gain_s: float
    gain_percent: float
    failing_joint: str
    failing_joints: list
    joint_endurance_s: dict
    phases: list
    transitions: list
    transition_s: float
    states: dict
    solver: dict
    search: dict
    inputs: dict
    alternatives: list = field(default_factory=list)
    inertia: dict = field(default_factory=dict)

    kind: ClassVar[str] = "strategy"

    @property
    def task(self) -> Task:
        return Task.from_dict(self.inputs["task"])

    @property
    def relative_resimulation_error(self) -> float:
        return relative_difference(self.endurance_s, self.resimulated_endurance_s)

    @classmethod
    def from_json_dict(cls, data: dict, *, source: str = "result") -> StrategyResult:
        """A result from its JSON object, checked against the exact simulator (module docstring)."""
        what = f"{source}: not a strategy result"
        d = cls._fields_of(data, f"{what}: the JSON is not an object", f"{what}: missing keys ")
        _check(d, source)
        return cls(**d)

    def summary(self) -> str:
        where = task_where(self.inputs)
        if not self.success:
            return f"{where}NO ANSWER: {self.message}"
        K = len(self.phases)
        return (f"{where}{K} phase{'s' if K > 1 else ''}: endurance {self.endurance_s:.3f} s (re-simulated"
                f" {self.resimulated_endurance_s:.3f} s), single posture {self.single_posture_endurance_s:.3f} s,"
                f" gain {self.gain_s:+.3f} s ({self.gain_percent:+.2f} %), failing: {', '.join(self.failing_joints) or 'none'}")


def _bad(src, key, text):
    return InputError(f"{src}: {key} {text}")


def _num(src, key, v, lo=None, inf=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or (math.isinf(v) and not inf):
        raise _bad(src, key, f"must be a {'number or inf' if inf else 'finite number'}, got {v!r}")
    if lo is not None and v < lo:
        raise _bad(src, key, f"must be >= {lo:g}, got {v!r}")
    return float(v)


def _check(d: dict, src: str) -> None:
    """The rules of :meth:`StrategyResult.from_json_dict` (one InputError line at the first broken)."""
    if d["strategy"] != "switching":
        raise _bad(src, "strategy", f"must be \"switching\" in a strategy result, got {d['strategy']!r}")
    if not isinstance(d["success"], bool):
        raise _bad(src, "success", f"must be true or false, got {d['success']!r}")
    if not isinstance(d["inputs"], dict) or not isinstance(d["inputs"].get("task"), dict):
        raise _bad(src, "inputs.task", "must be the task object")
    try:
        task = Task.from_dict(d["inputs"]["task"])
        task.validate()
    except (InputError, KeyError, TypeError, ValueError) as exc:
        raise _bad(src, "inputs.task", f"is not a valid task: {exc}") from None
    if not d["success"]:
        return  # not an answer: nothing to re-derive
    phases, trans = d["phases"], d["transitions"]
    if not isinstance(phases, list) or not phases or not all(isinstance(p, dict) for p in phases):
        raise _bad(src, "phases", "must be a non-empty list of phase objects")
    if not isinstance(trans, list) or len(trans) not in (0, len(phases) - 1):
        raise _bad(src, "transitions", f"must be a list of 0 or {len(phases) - 1} transitions")
    S = _num(src, "transition_s", d["transition_s"], lo=0.0)
    _check_phases(src, task, phases, trans, S)
    for k, ph in enumerate(phases):  # each phase's torques, angles and ZMP are what its q and the box give
        check_statics(f"{src}: phases[{k}]", {**ph, "inputs": d["inputs"]}, task.box_mass_kg, ("torques", "segment_angles_rad", "zmp_z_m"))
    _check_outcome(src, task, d)


def _loads_of(src: str, where: str, record, joints: set, torques=None) -> None:
    """``record["target_load"]`` over exactly the fatigue joints, each >= 0 and, with the torques, Eq. 14 of its torque."""
    tl = record.get("target_load") if isinstance(record, dict) else None
    if not isinstance(tl, dict) or set(tl) != joints:
        raise _bad(src, f"{where}.target_load", f"must give every fatigue joint ({', '.join(sorted(joints))})")
    for j, v in tl.items():
        _num(src, f"{where}.target_load.{j}", v, lo=0.0)
        if torques is not None:
            expect = eq14(j, _num(src, f"{where}.torques.{j}", torques.get(j), inf=False))
            if not abs(v - expect) <= 1e-9 * max(expect, 1.0):
                raise _bad(src, f"{where}.target_load.{j}", f"is {v!r} but its torque gives {expect!r} (Eq. 14)")


def _check_phases(src: str, task: Task, phases: list, trans: list, S: float) -> None:
    """Postures in range, TL of each torque, start times cumulative, transitions of ``S`` s at the largest load on the way."""
    joints, params, start = set(task.fatigue_joints), load_parameters(), 0.0
    for k, ph in enumerate(phases):
        for key in ("q", "segment_angles_rad", "torques", "target_load", "start_s", "duration_s"):
            if key not in ph:
                raise _bad(src, f"phases[{k}]", f"has no {key}")
        check_posture(f"{src}: phases[{k}]", ph, params)
        _loads_of(src, f"phases[{k}]", ph, joints, ph["torques"])
        if not abs(_num(src, f"phases[{k}].start_s", ph["start_s"], lo=0.0) - start) <= 1e-9 * max(start, 1.0):
            raise _bad(src, f"phases[{k}].start_s", f"must be where the phases and transitions before it end ({start!r} s), got {ph['start_s']!r}")
        start += _num(src, f"phases[{k}].duration_s", ph["duration_s"], lo=0.0, inf=k == len(phases) - 1)
        if k < len(trans):
            tr = trans[k]
            if not isinstance(tr, dict) or not isinstance(tr.get("postures"), list) or not tr["postures"]:
                raise _bad(src, f"transitions[{k}]", "must be an object with the target load and the postures on the way")
            if _num(src, f"transitions[{k}].duration_s", tr.get("duration_s"), lo=0.0) != S:
                raise _bad(src, f"transitions[{k}].duration_s", f"must be transition_s ({S!r} s), got {tr['duration_s']!r}")
            if not abs(_num(src, f"transitions[{k}].start_s", tr.get("start_s"), lo=0.0) - start) <= 1e-9 * max(start, 1.0):
                raise _bad(src, f"transitions[{k}].start_s", f"must be the end of phase {k + 1} ({start!r} s), got {tr['start_s']!r}")
            for i, sub in enumerate(tr["postures"]):
                _loads_of(src, f"transitions[{k}].postures[{i}]", sub, joints)
            _loads_of(src, f"transitions[{k}]", tr, joints)
            start += S
    for k, tr in enumerate(trans):
        for j, tl in tr["target_load"].items():
            on_way = max(phases[k]["target_load"][j], phases[k + 1]["target_load"][j], *(sub["target_load"][j] for sub in tr["postures"]))
            if tl != on_way:
                raise _bad(src, f"transitions[{k}].target_load.{j}", f"must be the largest load on the way ({on_way!r}), got {tl!r}")


def _check_outcome(src: str, task: Task, d: dict) -> None:
    """The endurance, the failing joints, each joint's endurance and states, the re-simulation and the gain, derived again."""
    for key in ("endurance_s", "resimulated_endurance_s", "single_posture_endurance_s", "optimizer_endurance_s"):
        _num(src, key, d[key], lo=0.0, inf=True)
    for key in ("gain_s", "gain_percent"):
        _num(src, key, d[key])
    phases, trans = d["phases"], d["transitions"]
    outcome = exact_outcome(task, phases, trans)
    times = {j: o.endurance_s for j, o in outcome.items()}
    co = co_failing(times)
    first, failing = min(times.values()), (co[0] if co else "")
    T = d["endurance_s"]

    def same(a, b) -> bool:
        return (math.isinf(a) and math.isinf(b)) or abs(a - b) <= 1e-9 * max(abs(b), 1.0)

    if not same(T, first):
        raise _bad(src, "endurance_s", f"is {T!r} but the stored phases give {first!r} s (exact piecewise 3CC)")
    last = phases[-1]
    if math.isfinite(T) and not same(last["duration_s"], T - last["start_s"]):
        raise _bad(src, f"phases[{len(phases) - 1}].duration_s", f"must run to the failure ({T - last['start_s']!r} s), got {last['duration_s']!r}")
    if d["failing_joint"] != failing:
        raise _bad(src, "failing_joint", f"is {d['failing_joint']!r} but the stored phases make {failing or 'none'} fail first")
    if list(d["failing_joints"]) != co:
        raise _bad(src, "failing_joints", f"are {d['failing_joints']!r} but the stored phases make {co!r} fail together")
    for j, o in outcome.items():
        if not isinstance(d["joint_endurance_s"], dict) or not same(d["joint_endurance_s"].get(j, math.nan), o.endurance_s):
            raise _bad(src, f"joint_endurance_s.{j}", f"must be {o.endurance_s!r} s (the stored phases)")
        got = d["states"].get(j) if isinstance(d["states"], dict) else None
        if not isinstance(got, list) or len(got) != len(o.states) or not all(
                isinstance(a, list) and len(a) == 3 and all(same(x, y) for x, y in zip(a, b)) for a, b in zip(got, o.states)):
            raise _bad(src, f"states.{j}", "must be the compartments at every switch of the stored phases (exact piecewise 3CC)")
    resim = d["resimulated_endurance_s"]
    if not (math.isinf(T) and math.isinf(resim)) and not abs(resim - T) <= STRATEGY_RESIM_REL_TOL * max(T, 1e-9):
        raise _bad(src, "resimulated_endurance_s", f"is {resim!r} but an answer agrees with endurance_s ({T!r}) within"
                   f" {STRATEGY_RESIM_REL_TOL:g} (relative)")
    single = d["single_posture_endurance_s"]
    if math.isfinite(T) and math.isfinite(single):
        if not abs(d["gain_s"] - (T - single)) <= 1e-6 * max(T, 1.0):
            raise _bad(src, "gain_s", f"must be endurance_s − single_posture_endurance_s = {T - single!r}, got {d['gain_s']!r}")
        if not abs(d["gain_percent"] - 100 * d["gain_s"] / single) <= 1e-9 * max(abs(d["gain_percent"]), 1.0):
            raise _bad(src, "gain_percent", f"must be 100 · gain_s / single_posture_endurance_s, got {d['gain_percent']!r}")
