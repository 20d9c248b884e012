"""What the app computes: a request in, the result and its JSON (the CLI's) out, on the library's own solvers.

Each ``run_*`` function checks a request (:mod:`.requests`), builds the
experiment case of it (the same rules as an experiment file: subject scaling,
fatigue model and parameters), and calls the solver the CLI calls:

* ``hold`` and ``switching``: :func:`fatigue_posture.optimize.solve.solve` (global
  search, then polish) and :func:`~fatigue_posture.optimize.strategy.solve_strategy`;
* ``workrest``: :func:`~fatigue_posture.optimize.schedule.run_schedule` of
  :func:`~fatigue_posture.schedules.work_rest`;
* ``lift``: :func:`~fatigue_posture.optimize.lift.solve_lift`;
* ``max_load``: :func:`~fatigue_posture.optimize.maxload.max_load_curve`;
* ``simulate``: the exact 3CC of one joint under a constant load
  (:func:`fatigue_posture.api.constant_load_run`, the CLI's JSON).

A :class:`Computed` holds the result object (for the views and exports) and
its JSON dict, which is byte for byte what the CLI's ``--json`` writes for
the same inputs, timings aside. Sessions (built NLPs) are the calling
thread's (:func:`~fatigue_posture.optimize.session.session_for`): the server
runs every computation of a lane on one thread, so they stay built.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ..io import encode_json
from .requests import APP_LIFT_INTERVALS, FATIGUE_KEYS, RequestError, case_spec, check_keys, integer, number, point, reach_grid

if TYPE_CHECKING:
    from ..task import Task

__all__ = ["Computed", "Cancelled", "RUNNERS", "PAGE_KINDS", "run", "run_hold", "run_workrest", "run_lift", "run_max_load", "run_simulate",
           "reach_cells", "task_of"]


#: ``cancelled()``: whether a newer request replaced this one (None: never)
IsCancelled = Callable[[], bool] | None


class Cancelled(Exception):
    """A newer request replaced this one while it ran (raised from a progress callback)."""


@dataclass
class Computed:
    """One answer: ``kind``, the result object, its JSON dict (the CLI's), the request it answers, the model's URDF."""

    kind: str
    result: Any
    payload: Any
    request: dict
    urdf: str | None = None

    @property
    def success(self) -> bool:
        if isinstance(self.payload, list):
            return all(bool(p.get("success")) for p in self.payload)
        return bool(getattr(self.result, "success", True))


def _urdf(session: Any) -> str:
    return str(session.model.urdf_path)


def _check(cancelled: IsCancelled) -> None:
    if cancelled is not None and cancelled():
        raise Cancelled()


def _progress(cancelled: IsCancelled) -> Callable[..., None]:
    def progress(*_args: Any) -> None:
        _check(cancelled)
    return progress


def task_of(spec: Mapping) -> tuple[Any, Task]:
    """(session, task) of a normalized case; the task checked as the CLI checks it (one line naming the field)."""
    from ..studies.spec import session_for_spec, task_from_spec

    session = session_for_spec(spec)
    task = task_from_spec(spec, session.params)
    try:
        task.validate()
    except InputError as exc:
        text = str(exc)
        field = "box_mass_kg" if text.startswith("box mass") else ("wrist" if "wrist" in text else None)
        raise RequestError(text, field) from None
    return session, task


def run_hold(body: Mapping, cancelled: IsCancelled = None, *, kind: str = "hold") -> Computed:
    """The optimal posture and endurance (``solve``; ``strategy="switching"`` or kind "switching": postures in turn)."""
    from ..optimize.solve import solve
    from ..studies.spec import solver_options, strategy_options

    body = check_keys(body, kind)
    if kind == "switching":
        body.setdefault("strategy", "switching")
    spec = case_spec(body)
    session, task = task_of(spec)
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    single = solve(problem, session.model, session.statics, task, progress=_progress(cancelled), **solver_options(spec))
    options = strategy_options(spec)
    if options is None:
        return Computed("hold", single, encode_json(single.to_dict()), dict(body), _urdf(session))
    from ..optimize.strategy import solve_strategy

    _check(cancelled)
    result = solve_strategy(session, task, single=single, progress=_progress(cancelled), **options)
    return Computed("switching", result, encode_json(result.to_dict()), dict(body), _urdf(session))


def run_workrest(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """A hold–rest schedule on the whole body (``schedule``): work ``work_s``, rest ``rest_s``, ``cycles`` (None: until failure)."""
    from ..optimize.schedule import run_schedule
    from ..schedules import POSTURE_CHOICES, work_rest
    from ..studies.spec import solver_options

    body = check_keys(body, "workrest")
    spec = case_spec(body)
    session, task = task_of(spec)
    work = number(body, "work_s", unit="s", gt=0.0, default=20.0)
    rest = number(body, "rest_s", unit="s", lo=0.0, default=10.0)
    cycles = integer(body, "cycles", lo=1, hi=1_000_000)
    posture = body.get("posture", "optimal")
    if posture not in POSTURE_CHOICES:
        raise RequestError(f"posture must be one of {', '.join(POSTURE_CHOICES)}, got {posture!r}", "posture")
    try:
        plan = work_rest(work, rest, cycles, posture=posture)
    except InputError as exc:
        raise RequestError(str(exc), "work_s") from None
    _check(cancelled)
    result = run_schedule(session, task, plan, search_points=solver_options(spec)["grid_points"], seed=spec["solver"]["seed"],
                          progress=_progress(cancelled))
    return Computed("workrest", result, encode_json(result.to_dict()), dict(body), _urdf(session))


#: how LiftTask's messages begin → the request key they are about
_LIFT_FIELDS = (("box mass", "box_mass_kg"), ("pick", "pick"), ("place", "place"), ("cycle time", "cycle_s"),
                ("rest time", "rest_s"), ("intervals", "intervals"), ("carry fraction", None), ("work duration", None))


def run_lift(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """A repetitive lift (``lift``): the motion by optimal control, then its fatigue over cycles, with NIOSH."""
    from ..lifting import DEFAULT_CYCLE_S, DEFAULT_PICK, DEFAULT_PLACE, LiftTask
    from ..limits import MAX_LIFT_CYCLES, MAX_LIFT_INTERVALS
    from ..optimize.lift import solve_lift

    body = check_keys(body, "lift")
    if body.get("box_mass_kg") is None:
        raise RequestError("box_mass_kg (kg) is required for a lift", "box_mass_kg")
    spec = case_spec({k: v for k, v in body.items() if k in FATIGUE_KEYS})
    session, task = task_of(spec)
    replan = body.get("replan", False)
    if not isinstance(replan, bool):
        raise RequestError(f"replan must be true or false, got {replan!r}", "replan")
    pick, place = point(body, "pick", DEFAULT_PICK), point(body, "place", DEFAULT_PLACE)
    mass = number(body, "box_mass_kg", unit="kg", gt=0.0, default=0.0)  # (given: checked above)
    cycle_s = number(body, "cycle_s", unit="s", gt=0.0, default=DEFAULT_CYCLE_S)
    rest_s = number(body, "rest_s", unit="s", lo=0.0, default=0.0)
    intervals = integer(body, "intervals", lo=4, hi=MAX_LIFT_INTERVALS, default=APP_LIFT_INTERVALS)
    try:  # LiftTask checks its fields as it is made
        lift = LiftTask(box_mass_kg=mass, pick=pick, place=place, cycle_s=cycle_s, rest_s=rest_s, intervals=intervals, task=task)
    except InputError as exc:
        text = str(exc)
        field = next((k for words, k in _LIFT_FIELDS if text.startswith(words)), None)
        raise RequestError(text, field) from None
    every = integer(body, "replan_every", lo=1, hi=MAX_LIFT_CYCLES, default=1)
    max_cycles = integer(body, "max_cycles", lo=1, hi=MAX_LIFT_CYCLES)
    if not replan and body.get("replan_every") is not None:
        raise RequestError("replan_every applies to replan = true only", "replan_every")
    _check(cancelled)
    result = solve_lift(session, lift, replan=replan, replan_every=every, max_cycles=max_cycles, progress=_progress(cancelled))
    return Computed("lift", result, result.to_json_dict(), dict(body), _urdf(session))


def run_max_load(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """The heaviest box (kg) held for ``endurance_s`` seconds at ``wrist`` (``max-load``): the CLI's list of one answer."""
    from ..optimize.maxload import max_load_curve

    body = check_keys(body, "max_load")
    T = number(body, "endurance_s", unit="s", gt=0.0)
    if T is None:
        raise RequestError("endurance_s (s) is required: the time the box must be held", "endurance_s")
    spec = case_spec({k: v for k, v in body.items() if k != "endurance_s"})
    session, task = task_of(spec)
    wrist = (task.wrist_z, task.wrist_y)
    problem = session.max_load_problem(task.fatigue_joints, task.fatigue_model)
    out = max_load_curve(session.model, session.statics, [T], wrist, task=task, problem=problem, starts=0, search="global",
                         progress=_progress(cancelled))
    return Computed("max_load", out[0], [encode_json(r.to_dict()) for r in out], dict(body), _urdf(session))


def run_simulate(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """One joint under a constant target load, exact 3CC (``simulate``; the CLI's JSON)."""
    from ..api import constant_load_run

    body = check_keys(body, "simulate")
    spec = case_spec({k: v for k, v in body.items() if k in ("fatigue_model", "r", "r_rule", "preset")})
    session, task = task_of(spec)
    joint = body.get("joint")
    valid = list(task.fatigue_joints)
    if joint not in valid:
        raise RequestError(f"joint {joint!r} has no fatigue parameters; valid joints: {', '.join(valid)}", "joint")
    tl = number(body, "target_load", unit="(fraction of strength)", gt=0.0, hi=1.0)
    if tl is None:
        raise RequestError("target_load is required: a fraction of strength in (0, 1]", "target_load")
    initial = body.get("initial", "active")
    samples = integer(body, "samples", lo=2, hi=100_000, default=1001)
    t_end = number(body, "t_end_s", unit="s", gt=0.0)
    try:
        _, _, record = constant_load_run(str(joint), tl, initial=initial, task=task, samples=samples, t_end_s=t_end)
    except InputError as exc:
        raise RequestError(str(exc), "initial") from None
    return Computed("simulate", record, encode_json(record), dict(body), _urdf(session))


#: the page's tasks (``/app/run``): a hold, a switching strategy, a work–rest schedule, a lift
PAGE_KINDS = ("hold", "switching", "workrest", "lift")
#: task type → runner(body, cancelled) → Computed
RUNNERS: dict[str, Callable[..., Computed]] = {
    "hold": run_hold,
    "switching": partial(run_hold, kind="switching"),
    "workrest": run_workrest,
    "lift": run_lift,
    "max_load": run_max_load,
    "simulate": run_simulate,
}


def run(kind: str, body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """Run the request ``body`` of ``kind`` (a key of :data:`RUNNERS`)."""
    if kind not in RUNNERS:
        raise RequestError(f"task must be one of {', '.join(PAGE_KINDS)}, got {kind!r}", "task")
    return RUNNERS[kind](body, cancelled)


def reach_cells(body: Mapping, cancelled: IsCancelled = None, on_cell: Callable[[dict], None] | None = None) -> list[dict]:
    """The continuous-hold endurance at every wrist position of the reach grid (the task's box, subject and fatigue).

    Each cell is ``{"z", "y"}`` (m) with ``success``, ``endurance_s`` (s, ``"inf"``; ``None`` without an answer),
    ``failing_joint`` and ``message`` (the solver's one line: why there is no answer, e.g. out of reach).
    """
    from ..optimize.solve import solve
    from ..studies.spec import solver_options

    body = check_keys(body, "reach_map")
    grid = reach_grid(body)
    spec = case_spec({k: v for k, v in body.items() if k not in ("grid", "wrist")}, with_wrist=False)
    session, task = task_of(spec)
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    cells = []
    for z, y in grid:
        _check(cancelled)
        cell: dict[str, Any] = {"z": z, "y": y}
        try:
            t = replace(task, wrist_z=z, wrist_y=y)
            t.validate()
            r = solve(problem, session.model, session.statics, t, **solver_options(spec))
            cell.update(success=bool(r.success), endurance_s=r.endurance_time_s if r.success else None,
                        failing_joint=r.failing_joint if r.success else None, message=r.message)
        except InputError as exc:
            cell.update(success=False, endurance_s=None, failing_joint=None, message=str(exc))
        cell = encode_json(cell)
        cells.append(cell)
        if on_cell is not None:
            on_cell(cell)
    return cells

