"""What the app computes: a request in, the result and its JSON (the CLI's) out, on the library's own solvers.

Each ``run_*`` function checks a request (:mod:`.requests`), builds its experiment case (the rules of an experiment file: subject scaling,
fatigue model and parameters) and calls the solver the CLI calls (``hold``/``switching``: ``solve``, ``workrest``: ``run_schedule`` of
``work_rest``, ``lift``: ``solve_lift``, ``max_load``: ``max_load_curve``, ``simulate``: :func:`fatigue_posture.api.constant_load_run`). A
:class:`Computed`'s JSON is byte for byte what the CLI's ``--json`` writes for the same inputs, timings aside. Sessions (built NLPs) are the
calling thread's: the server runs the quick computations in worker processes, each on its main thread one at a time
(:class:`~.lanes.Pool`), so they stay built.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING, Any

from ..errors import InputError
from ..io import encode_json
from .requests import FATIGUE_KEYS, FIELDS, RequestError, case_spec, check_keys, checked, reach_request

if TYPE_CHECKING:
    from ..task import Task

__all__ = ["Computed", "Cancelled", "RUNNERS", "PAGE_KINDS", "run", "precheck", "run_hold", "run_workrest", "run_lift", "run_max_load", "run_simulate",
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


def _computed(kind: str, result: Any, payload: Any, body: Mapping, session: Any) -> Computed:
    return Computed(kind, result, payload, dict(body), str(session.model.urdf_path))


def _check(cancelled: IsCancelled) -> None:
    if cancelled is not None and cancelled():
        raise Cancelled()


def _progress(cancelled: IsCancelled) -> Callable[..., None]:
    return lambda *_args: _check(cancelled)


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


def _prepared(kind: str, body: Any) -> tuple[dict, dict, dict]:
    """A request of ``kind`` checked without a model: (its body, a copy; its normalized case, from the fatigue keys alone for a
    lift; its own keys checked, :func:`~.requests.checked`). The first step of every runner and the whole of :func:`precheck`."""
    body = check_keys(body, kind)
    if kind == "switching":
        body.setdefault("strategy", "switching")
    spec = case_spec({k: v for k, v in body.items() if k in FATIGUE_KEYS} if kind == "lift" else body)
    return body, spec, checked(body, kind) if kind in FIELDS else {}


def run_hold(body: Mapping, cancelled: IsCancelled = None, *, kind: str = "hold") -> Computed:
    """The optimal posture and endurance (``solve``; ``strategy="switching"`` or kind "switching": postures in turn)."""
    from ..optimize.solve import solve
    from ..studies.spec import solver_options, strategy_options

    body, spec, _ = _prepared(kind, body)
    session, task = task_of(spec)
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    single = solve(problem, session.model, session.statics, task, progress=_progress(cancelled), **solver_options(spec))
    options = strategy_options(spec)
    if options is None:
        return _computed("hold", single, encode_json(single.to_dict()), body, session)
    from ..optimize.strategy import solve_strategy

    _check(cancelled)
    result = solve_strategy(session, task, single=single, progress=_progress(cancelled), **options)
    return _computed("switching", result, encode_json(result.to_dict()), body, session)


def run_workrest(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """A hold–rest schedule on the whole body (``schedule``): work ``work_s``, rest ``rest_s``, ``cycles`` (None: until failure)."""
    from ..optimize.schedule import run_schedule
    from ..schedules import work_rest
    from ..studies.spec import solver_options

    body, spec, own = _prepared("workrest", body)
    session, task = task_of(spec)
    try:
        plan = work_rest(own["work_s"], own["rest_s"], own["cycles"], posture=own["posture"])
    except InputError as exc:
        raise RequestError(str(exc), "work_s") from None
    _check(cancelled)
    result = run_schedule(session, task, plan, search_points=solver_options(spec)["grid_points"], seed=spec["solver"]["seed"],
                          progress=_progress(cancelled))
    return _computed("workrest", result, encode_json(result.to_dict()), body, session)


#: how LiftTask's messages begin → the request key they are about
_LIFT_FIELDS = (("box mass", "box_mass_kg"), ("pick", "pick"), ("place", "place"), ("cycle time", "cycle_s"),
                ("rest time", "rest_s"), ("intervals", "intervals"), ("carry fraction", None), ("work duration", None))


def run_lift(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """A repetitive lift (``lift``): the motion by optimal control, then its fatigue over cycles, with NIOSH."""
    from ..lifting import LiftTask
    from ..optimize.lift import solve_lift

    body, spec, own = _prepared("lift", body)
    session, task = task_of(spec)
    try:  # LiftTask checks its fields as it is made
        lift = LiftTask(task=task, **{k: own[k] for k in ("box_mass_kg", "pick", "place", "cycle_s", "rest_s", "intervals")})
    except InputError as exc:
        text = str(exc)
        raise RequestError(text, next((k for words, k in _LIFT_FIELDS if text.startswith(words)), None)) from None
    if not own["replan"] and body.get("replan_every") is not None:
        raise RequestError("replan_every applies to replan = true only", "replan_every")
    _check(cancelled)
    result = solve_lift(session, lift, replan=own["replan"], replan_every=own["replan_every"], max_cycles=own["max_cycles"],
                        progress=_progress(cancelled))
    return _computed("lift", result, result.to_json_dict(), body, session)


def run_max_load(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """The heaviest box (kg) held for ``required_endurance_s`` seconds at ``wrist`` (``max-load``): the CLI's list of one answer."""
    from ..optimize.maxload import max_load_curve

    body, spec, own = _prepared("max_load", body)
    T = own["required_endurance_s"]
    session, task = task_of(spec)
    problem = session.max_load_problem(task.fatigue_joints, task.fatigue_model)
    out = max_load_curve(session.model, session.statics, [T], (task.wrist_z_m, task.wrist_y_m), task=task, problem=problem, starts=0,
                         search="global", progress=_progress(cancelled))
    return _computed("max_load", out[0], [encode_json(r.to_dict()) for r in out], body, session)


def run_simulate(body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """One joint under a constant target load, exact 3CC (``simulate``; the CLI's JSON)."""
    from ..api import constant_load_run

    body, spec, own = _prepared("simulate", body)
    session, task = task_of(spec)
    joint = body.get("joint")
    valid = list(task.fatigue_joints)
    if joint not in valid:
        raise RequestError(f"joint {joint!r} has no fatigue parameters; valid joints: {', '.join(valid)}", "joint")
    try:
        _, _, record = constant_load_run(str(joint), own["target_load"], initial=body.get("initial", "active"), task=task,
                                         samples=own["samples"], t_end_s=own["t_end_s"])
    except InputError as exc:
        raise RequestError(str(exc), "initial") from None
    return _computed("simulate", record, encode_json(record), body, session)


#: the page's tasks (``/app/run``): a hold, a switching strategy, a work–rest schedule, a lift
PAGE_KINDS = ("hold", "switching", "workrest", "lift")
#: task type → runner(body, cancelled) → Computed
RUNNERS: dict[str, Callable[..., Computed]] = {"hold": run_hold, "switching": partial(run_hold, kind="switching"), "workrest": run_workrest,
                                               "lift": run_lift, "max_load": run_max_load, "simulate": run_simulate}


def _runner(kind: str) -> Callable[..., Computed]:
    if kind not in RUNNERS:
        raise RequestError(f"task must be one of {', '.join(PAGE_KINDS)}, got {kind!r}", "task")
    return RUNNERS[kind]


def precheck(kind: str, body: Any) -> None:
    """The checks of a request that need no model or solver (:func:`_prepared`): run before the request joins a queue, so a
    bad request is answered at once (a :class:`RequestError`, HTTP 422)."""
    _runner(kind)
    _prepared(kind, body)


def run(kind: str, body: Mapping, cancelled: IsCancelled = None) -> Computed:
    """Run the request ``body`` of ``kind`` (a key of :data:`RUNNERS`)."""
    return _runner(kind)(body, cancelled)


def reach_cells(body: Mapping, cancelled: IsCancelled = None, on_cell: Callable[[dict], None] | None = None) -> list[dict]:
    """The continuous-hold endurance at every wrist position of the reach grid (the task's box, subject and fatigue).

    Each cell is ``{"z", "y"}`` (m) with ``success``, ``endurance_s`` (s, ``"inf"``; ``None`` without an answer),
    ``failing_joint`` and ``message`` (the solver's one line: why there is no answer, e.g. out of reach).
    """
    from ..optimize.solve import solve
    from ..studies.spec import solver_options

    grid, spec = reach_request(body)
    session, task = task_of(spec)
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    cells = []
    for z, y in grid:
        _check(cancelled)
        cell: dict[str, Any] = {"z": z, "y": y}
        try:
            t = replace(task, wrist_z_m=z, wrist_y_m=y)
            t.validate()
            r = solve(problem, session.model, session.statics, t, **solver_options(spec))
            cell.update(success=bool(r.success), endurance_s=r.endurance_s if r.success else None,
                        failing_joint=r.failing_joint if r.success else None, message=r.message)
        except InputError as exc:
            cell.update(success=False, endurance_s=None, failing_joint=None, message=str(exc))
        cell = encode_json(cell)
        cells.append(cell)
        if on_cell is not None:
            on_cell(cell)
    return cells

