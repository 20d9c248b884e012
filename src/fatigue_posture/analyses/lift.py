"""A repetitive lift predicted by optimal control, and its fatigue over cycles (``fatigue-posture lift``).

Request: :class:`LiftRequest`; run: :func:`run`; result: :class:`~fatigue_posture.results.lift.LiftResult`
(kind ``"lift"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ..errors import InputError
from ..fields import Bool, Num, Str
from .base import Analysis, Progress, Request, declare, register
from .common import check_task, finite, paper_task, point
from .hold import BOX_MASS_KG, WRIST_M

if TYPE_CHECKING:
    from ..task import Task

__all__ = ["LiftRequest", "run", "lift", "ANALYSIS"]


@dataclass(frozen=True)
class LiftRequest(Request):
    """One lift from pick to place, repeated every ``cycle_s`` seconds."""

    box_mass_kg: float = declare(BOX_MASS_KG, help="box mass, kg")
    pick_z_m: float | None = declare(WRIST_M, None, "wrist forward at the pick, m (default 0.35)")
    pick_y_m: float | None = declare(WRIST_M, None, "wrist height at the pick, m (default 0.75)")
    place_z_m: float | None = declare(WRIST_M, None, "wrist forward at the place, m (default 0.35)")
    place_y_m: float | None = declare(WRIST_M, None, "wrist height at the place, m (default 1.0)")
    cycle_s: float | None = declare(Num("s", gt=0.0), None, "period of one lift, s (default 6)")
    rest_s: float = declare(Num("s", ge=0.0), 0.0, "rest after each cycle, s")
    replan: bool = declare(Bool(), False, "also re-plan the motion as the joints tire")
    max_cycles: int | None = declare(Num("", ge=1, integer=True), None, "cycles simulated at most (default: until failure)")
    urdf: str | None = declare(Str("a path to a URDF file"), None, "the human model (default: the bundled paper model)")
    task: Task | None = None


def run(request: LiftRequest, session: Any = None, progress: Progress | None = None) -> Any:
    """The lift of ``request``."""
    from ..lifting import DEFAULT_PICK, DEFAULT_PLACE

    r = request
    return lift(r.box_mass_kg, point(r.pick_z_m, r.pick_y_m, lambda: DEFAULT_PICK), point(r.place_z_m, r.place_y_m, lambda: DEFAULT_PLACE),
                cycle_s=r.cycle_s, rest_s=r.rest_s, task=r.task, replan=r.replan, max_cycles=r.max_cycles, urdf=r.urdf, progress=progress)


def lift(box_mass_kg: float | None = None, pick: Sequence[float] | None = None, place: Sequence[float] | None = None, *,
         cycle_s: float | None = None, rest_s: float = 0.0, lift=None, task: Task | None = None, fatigue_model: str | None = None,
         replan: bool = False, replan_every: int = 1, max_cycles: int | None = None, replan_cycles: int | None = None,
         urdf: str | Path | None = None, progress: Progress | None = None, **options):
    """A repetitive lift predicted by optimal control and its fatigue over cycles (``fatigue-posture lift``).

    Args:
        box_mass_kg: box mass, kg (required unless ``lift`` is given).
        pick: wrist (z forward, y up) at the pick, m (default: knuckle height (0.35, 0.75)).
        place: wrist at the place, m (default: a 1.0 m shelf, (0.35, 1.0)).
        cycle_s: period of one lift, s (default 6).
        rest_s: rest after each cycle, s.
        lift: a whole :class:`~fatigue_posture.lifting.LiftTask` instead.
        task: the fatigue model, its parameters, support and box size (default: the paper's).
        fatigue_model: ``"3cc"`` or ``"3cc-r"`` (replaces the task's).
        replan: also re-plan the motion as the joints tire.
        replan_every: cycles between re-plans.
        max_cycles: cycles simulated at most with the motion fixed (default: until failure, exact).
        replan_cycles: cycles re-planned at most (default: ``max_cycles``, else 300).
        urdf: the human model.
        progress: called with (cycle, max cycles, summary) while re-planning.
        **options: further :class:`~fatigue_posture.lifting.LiftTask` fields (``carry_fraction``,
            ``intervals``, ``work_hours``, ``coupling``).

    Returns:
        A :class:`~fatigue_posture.results.lift.LiftResult` (``success``, ``cycles_to_failure``,
        ``failing_joint``, ``endurance_s``, ``motion``, ``cycles``, ``replanned``, ``niosh``).
    """
    from ..lifting import DEFAULT_CYCLE_S, DEFAULT_PICK, DEFAULT_PLACE, LiftTask
    from ..optimize.lift import solve_lift
    from ..optimize.session import session_for

    if not isinstance(replan, bool):
        raise InputError(f"replan must be True or False, got {replan!r}")
    if not replan and (replan_every != 1 or replan_cycles is not None):
        raise InputError("replan_every and replan_cycles apply to replan=True only")
    if lift is None:
        if box_mass_kg is None:
            raise InputError("lift needs box_mass_kg (kg) or a LiftTask (lift=...)")
        check_task(task)
        base = task if task is not None else paper_task(urdf=urdf)
        if fatigue_model is not None:
            base = base.with_fatigue(fatigue_model)
        pick_zy = DEFAULT_PICK if pick is None else cast("tuple[float, float]", tuple(pick))
        place_zy = DEFAULT_PLACE if place is None else cast("tuple[float, float]", tuple(place))
        lift = LiftTask(box_mass_kg=finite("box_mass_kg", box_mass_kg), pick=pick_zy, place=place_zy,
                        cycle_s=DEFAULT_CYCLE_S if cycle_s is None else cycle_s, rest_s=rest_s, task=base, **options)
    elif any(v is not None for v in (box_mass_kg, pick, place, cycle_s, task, fatigue_model)) or options or rest_s:
        raise InputError("give either a LiftTask (lift=...) or its fields, not both")
    return solve_lift(session_for(urdf), lift, replan=replan, replan_every=replan_every, max_cycles=max_cycles,
                      replan_cycles=replan_cycles, progress=progress)


ANALYSIS = register(Analysis("lift", LiftRequest, run, "fatigue_posture.results.lift:LiftResult",
                             "a repeated lift by optimal control: cycles to failure, NIOSH", cli_handler="lift:cmd_lift"))
