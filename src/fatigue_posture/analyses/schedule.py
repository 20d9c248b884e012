"""A work–rest schedule on the whole body, exact across the phases (``fatigue-posture schedule``).

Request: a :class:`~fatigue_posture.schedules.Schedule` and the options of :class:`ScheduleRequest`; run:
:func:`run`; result: :class:`~fatigue_posture.results.schedule.ScheduleResult` (kind ``"schedule"``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ..fields import Bool, Choice, Num, Str
from ..limits import DEFAULT_SEARCH_POINTS
from .base import Analysis, Progress, Request, declare, register
from .common import fatigue_task
from .hold import SEARCH_POINTS

if TYPE_CHECKING:
    from ..task import Task

__all__ = ["ScheduleRequest", "run", "schedule", "ANALYSIS"]


@dataclass(frozen=True)
class ScheduleRequest(Request):
    """A schedule (``plan``, Python only) and how to run it."""

    work_s: float | None = declare(Num("s", gt=0.0), None, "hold phase of a work–rest cycle, s (with rest_s; or give plan)")
    rest_s: float = declare(Num("s", ge=0.0), 0.0, "rest phase of the cycle, s")
    cycles: int | None = declare(Num("", ge=1, le=10_000_000, integer=True), None, "cycles of the shift (default: until failure)")
    posture: str | None = declare(Choice(("optimal", "shared")), None,
                                  "optimal: each hold's continuous-hold optimum; shared: one posture optimized for the schedule")
    duty_cycle: bool = declare(Bool(), False, "also the largest sustainable work fraction at the cycle's period")
    search_points: int = declare(SEARCH_POINTS, DEFAULT_SEARCH_POINTS, "postures of the global search grids")
    seed: int = declare(Num("", ge=0, integer=True), 0, "seed of the searches")
    urdf: str | None = declare(Str("a path to a URDF file"), None, "the human model (default: the bundled paper model)")
    plan: Any = None
    task: Task | None = None


def run(request: ScheduleRequest, session: Any = None, progress: Progress | None = None) -> Any:
    """The schedule of ``request`` (``plan``, or a work–rest cycle of ``work_s`` and ``rest_s``)."""
    from ..schedules import work_rest

    r = request
    plan = r.plan
    if plan is None:
        if r.work_s is None:
            raise InputError("a schedule needs plan (fp.work_rest(...)) or work_s (s)")
        plan = work_rest(r.work_s, r.rest_s, r.cycles)
    return schedule(plan, task=r.task, posture=r.posture, duty_cycle=r.duty_cycle, search_points=r.search_points,
                    seed=r.seed, urdf=r.urdf, progress=progress)


def schedule(plan, *, task: Task | None = None, fatigue_model: str | None = None, r=None, r_rule: str | None = None,
             preset: str | None = None, posture: str | None = None, duty_cycle: bool = False, recover: float | None = None,
             search_points: int = DEFAULT_SEARCH_POINTS, seed: int = 0, urdf=None, progress=None):
    """A work–rest schedule on the whole body, exact (``fatigue-posture schedule``).

    Args:
        plan: a :class:`~fatigue_posture.schedule.Schedule` (e.g. :func:`work_rest`).
        task: box, wrist and fatigue defaults (default: the paper's).
        fatigue_model: as in :func:`~fatigue_posture.api.simulate_timeline` (None: the task's model); so are ``r``, ``r_rule``
            and ``preset``.
        posture: ``"shared"`` optimizes one posture for every hold for the schedule (``"optimal"``: each hold's
            continuous-hold optimum); None keeps the plan's.
        duty_cycle: also the largest sustainable work fraction at the cycle's period.
        recover: also the rest (s) after the schedule for every joint's RC to reach this fraction.

    Returns:
        A :class:`~fatigue_posture.results.schedule.ScheduleResult`.
    """
    from ..optimize.schedule import run_schedule
    from ..optimize.session import session_for
    from ..schedules import POSTURE_CHOICES, Schedule

    if not isinstance(plan, Schedule):
        raise InputError(f"schedule needs a Schedule (fp.work_rest(...)), got {type(plan).__name__}")
    if posture is not None:
        if posture not in POSTURE_CHOICES:
            raise InputError(f"posture must be one of {', '.join(POSTURE_CHOICES)}, got {posture!r}")
        plan = replace(plan, phases=tuple(replace(ph, posture=posture) if ph.kind == "hold" else ph for ph in plan.phases))
    task = fatigue_task(task, fatigue_model, r, r_rule, preset)
    return run_schedule(session_for(urdf), task, plan, search_points=search_points, seed=seed, duty_cycle=duty_cycle,
                        recover=recover, progress=progress)


ANALYSIS = register(Analysis("schedule", ScheduleRequest, run, "fatigue_posture.results.schedule:ScheduleResult",
                             "a work–rest schedule on the whole body: cycles to failure, failing joint (exact)",
                             cli_handler="workrest:cmd_schedule"))
