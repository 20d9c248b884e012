"""The result of a work–rest schedule: per joint (:func:`joint_record`, SI units) and for the whole body, with save/load.

A loaded result is re-simulated from its own target loads and task: a file whose numbers the exact
simulator does not reproduce is refused with one line naming the file and key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, cast

from ..errors import InputError
from ..fatigue.timeline import JointTimeline, simulate_timeline, state_at
from ..schedules import Schedule
from ..task import Task, co_failing
from .base import ResultRecord

__all__ = ["joint_record", "body_records", "ScheduleResult", "load_schedule_result", "whole_body"]


def _state(s) -> dict:
    return {"MR": float(s[0]), "MA": float(s[1]), "MF": float(s[2])}


def joint_record(jt: JointTimeline, p) -> dict:
    """The JSON keys of one joint's timeline (times in s, compartments as fractions)."""
    return {
        "joint": jt.joint,
        "r": float(getattr(p, "r", 1.0)),
        "cycles": jt.cycles,
        "cycles_completed": jt.cycles_completed,
        "failed_within_cycles": jt.failed,
        "holds_forever": jt.holds_forever,
        "failure_cycle": jt.failure_cycle,
        "failure_phase": None if jt.failure_phase is None else jt.failure_phase + 1,
        "endurance_s": jt.endurance_s,
        # until failure and never failing, the schedule has no end: its state tends to the periodic one
        "final_state": None if jt.cycles is None and jt.holds_forever else _state(jt.final_state),
        # the cycle map's fixed point is a state only when it holds (else M_F* lies past failure, even above 1)
        "periodic_state": {**_state(jt.orbit.state), "margin": jt.orbit.margin} if jt.orbit.sustainable else None}


def body_records(task: Task, schedule: Schedule, target_loads) -> dict:
    """Every fatigue joint's :func:`joint_record`, its end state taken when the body's schedule ends. The body stops at its first joint's
    failure within the cycles: then every joint's ``cycles_completed`` and ``failed_within_cycles`` are the body's and ``final_state`` its
    state at that moment; ``failure_cycle`` and ``endurance_s`` stay the joint's own."""
    out, runs, start = {}, {}, cast("tuple[float, float, float]", tuple(task.initial_state))
    for j in task.fatigue_joints:
        p = task.joint_params(j)
        phases = schedule.load_phases({i: tl[j] for i, tl in target_loads.items()})
        runs[j] = (phases, p, simulate_timeline(phases, p, start, schedule.cycles))
        out[j] = joint_record(runs[j][2], p)
    first = min(out, key=lambda j: out[j]["endurance_s"])
    stop = runs[first][2]
    if not stop.failed:
        return out
    for j, (phases, p, jt) in runs.items():
        if j == first or jt.endurance_s == stop.endurance_s:
            continue
        out[j].update(cycles_completed=stop.cycles_completed, failed_within_cycles=False,
                      final_state=_state(state_at(phases, p, start, stop.endurance_s)))
    return out


def whole_body(records: dict) -> dict:
    """The body's outcome from the joints': the first failure (the cycle repeated), its joint and those failing with it. ``failing_joint``
    and ``failing_joints`` (within :data:`~fatigue_posture.task.CO_FAILING_REL` of the first) name joints only when the failure falls
    within the schedule's cycles; ``endurance_s`` and ``failure_cycle`` say when the body would fail with the cycle repeated
    (``inf``/None: holds forever)."""
    first = min(r["endurance_s"] for r in records.values())
    cycles_done = min((r["cycles_completed"] for r in records.values() if r["cycles_completed"] is not None), default=None)
    if math.isinf(first):
        return {"failing_joint": None, "failing_joints": [], "endurance_s": math.inf, "holds_forever": True,
                "failure_cycle": None, "cycles_completed": cycles_done}
    co = co_failing({j: r["endurance_s"] for j, r in records.items()})
    within = records[co[0]]["failed_within_cycles"]
    return {"failing_joint": co[0] if within else None, "failing_joints": co if within else [],
            "endurance_s": first, "holds_forever": False, "failure_cycle": records[co[0]]["failure_cycle"],
            "cycles_completed": cycles_done}


@dataclass(repr=False)
class ScheduleResult(ResultRecord):
    """A schedule's exact outcome (SI units).

    Attributes:
        success: every hold has a posture that is an answer (converged, feasible) and the timeline was
            simulated; when False ``message`` (one line) says why and the numbers are not an answer.
        model: fatigue model family (``"3cc"``, ``"3cc-r"``); ``r_rule`` its rule.
        schedule: the :class:`Schedule` as a dict (phases, cycles, cycle_s).
        holds: per hold phase: ``phase`` (1-based), ``box_mass_kg``, ``wrist``, ``posture`` (how it was chosen),
            ``q``, ``target_load`` (joint → TL), ``continuous_endurance_s`` (that posture held without rest).
        joints: joint → :func:`joint_record`.
        cycles_completed, endurance_s, failing_joint, failing_joints, holds_forever, failure_cycle: the
            whole body (the first joint to fail).
        answers: ``sustainable_duty_cycle`` and ``minimum_rest`` when asked.
        comparison: the same schedule held in the continuous-hold optimum (when the posture was optimized for it).
        search: how the shared posture was searched (when it was); inputs: the task (``inputs["task"]``); times_s: wall times, s.
    """

    success: bool
    message: str
    model: str
    r_rule: str | None
    schedule: dict
    holds: list
    joints: dict
    cycles_completed: int | None
    endurance_s: float
    failing_joint: str | None
    failing_joints: list
    holds_forever: bool
    failure_cycle: int | None
    answers: dict = field(default_factory=dict)
    comparison: dict = field(default_factory=dict)
    search: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    times_s: dict = field(default_factory=dict)
    kind: ClassVar[str] = "schedule"

    @property
    def task(self) -> Task:
        return Task.from_dict(self.inputs["task"])

    def summary(self) -> str:
        return self.message if self.success else f"NO ANSWER: {self.message}"

    @classmethod
    def from_json_dict(cls, data: dict, source: str = "result") -> ScheduleResult:
        """A checked result: keys and types, then every joint re-simulated from the stored target loads."""
        kw = cls._fields_of(data, f"{source}: not a schedule result (a JSON object)", f"{source}: not a schedule result: missing ",
                            sort=True)
        try:
            res = cls(**kw)
            task = res.task
            task.validate()
            sched = Schedule.from_dict(res.schedule)
            sched.validate()
        except (TypeError, KeyError, ValueError) as exc:
            raise InputError(f"{source}: not a schedule result: {exc}") from None
        if res.success:
            check_schedule(res, task, sched, source)
        return res


def _same(a, b) -> bool:
    """Stored value ``a`` equals the re-computed ``b`` (floats to 1e-9 relative, dicts and lists elementwise)."""
    if isinstance(b, dict):
        return isinstance(a, dict) and set(a) == set(b) and all(_same(a[k], b[k]) for k in b)
    if isinstance(b, (list, tuple)):
        return isinstance(a, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(b, bool) or b is None or isinstance(b, str):
        return a == b and type(a) is type(b)
    if isinstance(b, (int, float)):
        return not isinstance(a, bool) and isinstance(a, (int, float)) and (a == b or abs(a - b) <= 1e-9 * max(1.0, abs(b)))
    return a == b


def _loads(src: str, holds, hold_index, task: Task, where: str) -> dict:
    if not isinstance(holds, list) or len(holds) != len(hold_index):
        raise InputError(f"{src}: {where}: {len(holds) if isinstance(holds, list) else 'no'} entries for {len(hold_index)} hold phases")
    out = {}
    for k, h in enumerate(holds):
        loads = h.get("target_load") if isinstance(h, dict) else None
        for j in task.fatigue_joints:
            tl = loads.get(j) if isinstance(loads, dict) else None
            if isinstance(tl, bool) or not isinstance(tl, (int, float)) or not math.isfinite(tl) or tl < 0:
                raise InputError(f"{src}: {where}[{k}].target_load.{j}: must be a fraction >= 0")
        out[hold_index[k]] = loads
    return out


def _check_body(src: str, prefix: str, stored: dict, joints: dict, again: dict) -> None:
    for j, rec in again.items():
        for key, value in rec.items():
            if not _same(joints[j].get(key), value):
                raise InputError(f"{src}: {prefix}joints.{j}.{key} = {joints[j].get(key)!r}, but the exact re-simulation"
                                 f" gives {value!r}")
    for key, value in whole_body(again).items():
        if not _same(stored.get(key), value):
            raise InputError(f"{src}: {prefix}{key} = {stored.get(key)!r}, but the joints' exact timelines give {value!r}")


def check_schedule(res: ScheduleResult, task: Task, sched: Schedule, source: str) -> None:
    """Everything the exact simulator gives, re-computed from the result's own target loads and task. Checked: the model, every joint's
    record (r, cycles, failure, final and periodic states), the body's outcome, the answers (sustainable duty cycle, minimum rest), the
    comparison and each hold's torques, angles and target loads from its q and box (:func:`_check_hold_statics`). Not re-derived: the
    box-mass curve's rows (other runs, stored as a summary)."""
    from ..fatigue.workrest import minimum_rest, sustainable_duty_cycle

    if res.model != task.model.family or res.r_rule != task.model.options.get("r_rule"):
        raise InputError(f"{source}: model/r_rule = {res.model!r}/{res.r_rule!r}, but the task's fatigue model is {task.fatigue_model!r}")
    if not isinstance(res.joints, dict) or set(res.joints) != set(task.fatigue_joints):
        raise InputError(f"{source}: joints: {sorted(res.joints) if isinstance(res.joints, dict) else res.joints!r}"
                         f" are not the task's fatigue joints {sorted(task.fatigue_joints)}")
    tls = _loads(source, res.holds, sched.holds, task, "holds")
    _check_hold_statics(source, res, task, sched)
    _check_body(source, "", res.to_dict(), res.joints, body_records(task, sched, tls))
    if res.comparison:
        c = res.comparison
        c_tls = {**tls, **{i: c.get("target_load") for i, h in zip(sched.holds, res.holds) if h.get("posture") == "shared"}}
        c_tls = _loads(source, [{"target_load": c_tls[i]} for i in sched.holds], sched.holds, task, "comparison")
        _check_body(source, "comparison.", c, c.get("joints", {}), body_records(task, sched, c_tls))
    dc = res.answers.get("sustainable_duty_cycle")
    if dc is not None:
        i = sched.holds[0]
        per = {j: 1.0 if tls[i][j] <= 0 else 0.0 if tls[i][j] > 1 else sustainable_duty_cycle(
            tls[i][j], sched.cycle_s, task.joint_params(j), tuple(task.initial_state)).duty_cycle for j in task.fatigue_joints}
        if not isinstance(dc, dict) or not _same(dc.get("joints"), per) or not _same(dc.get("duty_cycle"), min(per.values())):
            raise InputError(f"{source}: answers.sustainable_duty_cycle does not match the exact search ({min(per.values())!r})")
    mr = res.answers.get("minimum_rest")
    if mr is not None:
        endless = all(r["final_state"] is None for r in res.joints.values())
        states = {j: r["periodic_state"] if endless else r["final_state"] for j, r in res.joints.items()}
        per = {j: minimum_rest((st["MR"], st["MA"], st["MF"]), mr.get("fraction"), task.joint_params(j)) for j, st in states.items()}
        if not isinstance(mr, dict) or not _same(mr.get("joints"), per) or not _same(mr.get("rest_s"), max(per.values())):
            raise InputError(f"{source}: answers.minimum_rest does not match the exact rest ({max(per.values())!r} s)")


def _check_hold_statics(source: str, res: ScheduleResult, task: Task, sched: Schedule) -> None:
    """Each hold's box is its phase's (or the task's), and its torques, segment angles and target loads (Eq. 14) are what its q
    and that box give (the statics re-evaluated with the result's model)."""
    from .checks import check_statics, eq14

    for k, (h, i) in enumerate(zip(res.holds, sched.holds)):
        where, box = f"{source}: holds[{k}]", sched.phases[i].box_mass_kg
        box = task.box_mass_kg if box is None else box
        if not isinstance(h, dict) or not _same(h.get("box_mass_kg"), box) or not isinstance(h.get("q"), dict):
            raise InputError(f"{where}: must hold its phase's box ({box:g} kg) with a posture q")
        check_statics(where, {**h, "inputs": res.inputs}, box, ("torques", "segment_angles_rad"))
        for j in task.fatigue_joints:
            if not _same(h["target_load"][j], eq14(j, h["torques"][j])):
                raise InputError(f"{where}: target_load.{j} is not what its torque gives (Eq. 14)")


def load_schedule_result(path: str | Path) -> ScheduleResult:
    """Read and check a schedule result JSON (one InputError line naming the file and key)."""
    from . import read_result_json

    return ScheduleResult.from_json_dict(cast(dict, read_result_json(path)), source=str(path))  # its kind checked there
