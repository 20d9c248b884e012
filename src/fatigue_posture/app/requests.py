"""Requests of the app's JSON API: keys like the Python API (docs/guide/app.md), checked by the experiment files' rules.

A request is one JSON object keyed like :func:`fatigue_posture.solve` (``{"box_mass_kg": 20, "wrist": [0.4, 1.0]}``). :func:`case_spec`
turns its case keys into the normalized case of an experiment file (:func:`~fatigue_posture.studies.spec.normalize_case`): the same value
checks, subject scaling and fatigue-model rules, their messages renamed from the file's keys (``task.box_mass_kg``) to the request's
(``box_mass_kg``). Each kind's own keys (:data:`FIELDS`) are checked by :func:`checked`, on the ranges the analyses declare where the app
takes the same. The key a message is about is kept in :attr:`RequestError.field`, so the page puts the sentence next to the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..analyses.lift import LiftRequest
from ..analyses.max_load import MaxLoadRequest
from ..analyses.schedule import ScheduleRequest
from ..errors import InputError, shown
from ..fields import Bool, Choice, Num
from ..lifting import DEFAULT_CYCLE_S, DEFAULT_PICK, DEFAULT_PLACE
from ..limits import MAX_LIFT_CYCLES, MAX_LIFT_INTERVALS

__all__ = ["RequestError", "KINDS", "FIELDS", "FATIGUE_KEYS", "POINT", "case_spec", "check_keys", "checked", "point", "reach_grid",
           "reach_request", "DEFAULT_REACH_GRID", "MAX_REACH_CELLS", "APP_LIFT_INTERVALS"]

#: the keys of the subject and the fatigue model, every kind's
FATIGUE_KEYS = ("subject", "fatigue_model", "r", "r_rule", "preset", "fatigue_parameters")
_HOLD = ("box_mass_kg", "wrist", "search_points", "seed") + FATIGUE_KEYS
#: the keys each kind of request takes
KINDS = {
    "hold": _HOLD + ("strategy", "phases", "transition_s"),
    "switching": _HOLD + ("phases", "transition_s"),
    "workrest": _HOLD + ("work_s", "rest_s", "cycles", "posture"),
    "lift": ("box_mass_kg", "pick", "place", "cycle_s", "rest_s", "replan", "replan_every", "max_cycles", "intervals") + FATIGUE_KEYS,
    "max_load": ("required_endurance_s", "wrist") + FATIGUE_KEYS,
    "simulate": ("joint", "target_load", "initial", "samples", "t_end_s", "fatigue_model", "r", "r_rule", "preset"),
    "reach_map": _HOLD + ("grid",),
}
#: the app's default lift grid (collocation intervals per phase): 8, the tests' grid, ~10 s a lift (the CLI's is 15)
APP_LIFT_INTERVALS = 8
#: the reach map's default wrist grid: z forward and y up, (first, last, points), m
DEFAULT_REACH_GRID = {"z": (0.1, 0.8, 15), "y": (0.5, 1.6, 12)}
MAX_REACH_CELLS = 2500
#: the leaf of a point [z, y], m
POINT = "point"


def _declared(request: Any) -> dict[str, Any]:
    return {f.name: f.leaf for f in request.fields()}


_SCHEDULE, _LIFT = _declared(ScheduleRequest), _declared(LiftRequest)
#: each kind's own keys (not the case's) in the order they are checked: key → (leaf, default, the message when required)
FIELDS: dict[str, dict[str, tuple[Any, Any, str | None]]] = {
    "workrest": {"work_s": (_SCHEDULE["work_s"], 20.0, None), "rest_s": (_SCHEDULE["rest_s"], 10.0, None),
                 "cycles": (Num(ge=1, le=1_000_000, integer=True), None, None), "posture": (_SCHEDULE["posture"], "optimal", None)},
    "lift": {"box_mass_kg": (Num("kg", gt=0.0), None, "box_mass_kg (kg) is required for a lift"), "replan": (_LIFT["replan"], False, None),
             "pick": (POINT, DEFAULT_PICK, None), "place": (POINT, DEFAULT_PLACE, None),
             "cycle_s": (_LIFT["cycle_s"], DEFAULT_CYCLE_S, None), "rest_s": (_LIFT["rest_s"], 0.0, None),
             "intervals": (Num(ge=4, le=MAX_LIFT_INTERVALS, integer=True), APP_LIFT_INTERVALS, None),
             "replan_every": (Num(ge=1, le=MAX_LIFT_CYCLES, integer=True), 1, None),
             "max_cycles": (Num(ge=1, le=MAX_LIFT_CYCLES, integer=True), None, None)},
    "max_load": {"required_endurance_s": (_declared(MaxLoadRequest)["required_endurance_s"], None,
                                 "required_endurance_s (s) is required: the time the box must be held")},
    "simulate": {"target_load": (Num("(fraction of strength)", gt=0.0, le=1.0), None,
                                 "target_load is required: a fraction of strength in (0, 1]"),
                 "samples": (Num(ge=2, le=100_000, integer=True), 1001, None), "t_end_s": (Num("s", gt=0.0), None, None)},
}

#: request key → the experiment file's (``table.key``), in the order the file's tables are filled
_FILE_KEYS = {"box_mass_kg": "task.box_mass_kg", "fatigue_model": "fatigue.model", "r": "fatigue.r", "r_rule": "fatigue.r_rule",
              "preset": "fatigue.preset", "fatigue_parameters": "fatigue.joints", "search_points": "solver.search_points",
              "seed": "solver.seed", "phases": "solver.phases", "transition_s": "solver.transition_s", "strategy": "solver.strategy"}
#: file key (as the experiment checks name it: a FieldError's ``field``) → request key
_KEYS = {**{v: k for k, v in _FILE_KEYS.items()}, "task.wrist_z_m": "wrist", "task.wrist_y_m": "wrist", "fatigue": "fatigue_model"}
#: the experiment files' wording of other keys inside a message → the request's
_WORDING = (("[solver] strategy = ", "strategy = "), ("needs model = ", "needs fatigue_model = "),
            ("[fatigue.joints.", "[fatigue_parameters."))


class RequestError(InputError):
    """A bad request: one line (:class:`~fatigue_posture.errors.InputError`), the request key it is about, and its HTTP status
    (422; 413 for a body over the size limit)."""

    def __init__(self, message: str, field: str | None = None, status: int = 422):
        super().__init__(message)
        self.field, self.status = field, status


def _renamed(exc: InputError) -> RequestError:
    """An experiment check's error with its file key renamed to the request's, and that key as the field.

    The file key is the :class:`~fatigue_posture.fields.FieldError`'s ``field`` (else the message's first word);
    its longest prefix in :data:`_KEYS` names the request key (``fatigue.joints.elbow.F_per_s`` → ``fatigue_parameters``).
    """
    message = str(exc)
    for old, new in _WORDING:
        message = message.replace(old, new)
    where = getattr(exc, "field", None) or message.partition(" ")[0].rstrip(":")
    if where == "subject" or where.startswith("subject."):
        return RequestError(message, where)
    parts = where.split(".")
    file_key = next((k for k in (".".join(parts[:n]) for n in range(len(parts), 0, -1)) if k in _KEYS), None)
    if file_key is None or not message.startswith(file_key):
        return RequestError(message, None)
    return RequestError(_KEYS[file_key] + message[len(file_key):], _KEYS[file_key])


def _finite(v: Any) -> bool:
    """A JSON number that is a finite float (a 400-digit integer is not: it has no float)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def check_keys(body: Any, kind: str) -> dict:
    """``body`` as a dict with only the keys of ``kind`` (a one-line :class:`RequestError` otherwise)."""
    if not isinstance(body, dict):
        raise RequestError(f"the request must be a JSON object keyed like the Python API, got {type(body).__name__}")
    valid = KINDS[kind]
    unknown = [k for k in body if k not in valid]
    if unknown:
        raise RequestError(f"unknown key {unknown[0]!r} for {kind.replace('_', '-')}; valid: {', '.join(valid)}", unknown[0])
    for key, value in body.items():
        _no_huge_integer(key, value, key)
    return dict(body)


def _no_huge_integer(where: str, value: Any, field: str) -> None:
    """Refuse an integer no float can hold (a 400-digit number), naming where it is."""
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            raise RequestError(f"{where} must be a finite number, got an integer of {len(str(abs(value)))} digits", field) from None
    elif isinstance(value, dict):
        for k, v in value.items():
            _no_huge_integer(f"{where}.{k}", v, field)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _no_huge_integer(f"{where}[{i}]", v, field)


def _value(key: str, leaf: Any, v: Any) -> Any:
    """``v`` checked against ``leaf`` (:data:`POINT`, a Choice, a Bool or a Num), in the app's wording."""
    if leaf == POINT:
        if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(_finite(x) for x in v)):
            raise RequestError(f"{key} must be [z, y] in m (two finite numbers), got {shown(v)}", key)
        return float(v[0]), float(v[1])
    if isinstance(leaf, Choice) and v not in leaf.choices:
        raise RequestError(f"{key} must be one of {', '.join(leaf.choices)}, got {v!r}", key)
    if isinstance(leaf, Bool) and not isinstance(v, bool):
        raise RequestError(f"{key} must be true or false, got {v!r}", key)
    if isinstance(leaf, (Choice, Bool)):
        return v
    if leaf.integer:
        lo, hi = int(leaf.ge), int(leaf.le)
        if not _finite(v) or not float(v).is_integer():
            raise RequestError(f"{key} must be a whole number in [{lo}, {hi}], got {shown(v)}", key)
        if not lo <= v <= hi:
            raise RequestError(f"{key} must be a whole number in [{lo}, {hi}], got {int(v)}", key)
        return int(v)
    if not _finite(v):
        raise RequestError(f"{key} must be a finite number ({leaf.unit}), got {shown(v)}", key)
    v = float(v)
    if (leaf.ge is not None and v < leaf.ge) or (leaf.le is not None and v > leaf.le) or (leaf.gt is not None and v <= leaf.gt):
        low = f"> {leaf.gt:g}" if leaf.gt is not None else (f">= {leaf.ge:g}" if leaf.ge is not None else "")
        rng = " and ".join(s for s in (low, f"<= {leaf.le:g}" if leaf.le is not None else "") if s)
        raise RequestError(f"{key} must be {rng} {leaf.unit}, got {v:g}".replace("  ", " "), key)
    return v


def checked(body: Mapping, kind: str) -> dict[str, Any]:
    """The own keys of a ``kind`` (:data:`FIELDS`), checked: key → value, the default when absent (a number: or null)."""
    out = {}
    for key, (leaf, default, required) in FIELDS[kind].items():
        flag = isinstance(leaf, (Choice, Bool))  # a null flag or choice is refused, a null number is its default
        v = body.get(key, default) if flag else body.get(key)
        if v is None and required and not flag:
            raise RequestError(required, key)
        out[key] = default if v is None and not flag else _value(key, leaf, v)
    return out


def point(body: Mapping, key: str) -> tuple[float, float] | None:
    """``body[key]`` as (z, y), m: two finite numbers (None when absent or null)."""
    return None if body.get(key) is None else _value(key, POINT, body[key])


def case_spec(body: Mapping, *, with_wrist: bool = True) -> dict:
    """The normalized experiment case (model, subject, task, fatigue, solver tables) of a request.

    Raises:
        RequestError: a bad value, with the message of the experiment check renamed to the request's keys.
    """
    from ..studies.spec import normalize_case

    raw: dict = {"task": {}, "fatigue": {}, "solver": {}}
    wrist = point(body, "wrist") if with_wrist else None
    for key, file_key in _FILE_KEYS.items():
        if body.get(key) is not None:
            table, _, name = file_key.partition(".")
            raw[table][name] = body[key]
    if wrist is not None:
        raw["task"]["wrist_z_m"], raw["task"]["wrist_y_m"] = wrist
    if body.get("subject") is not None:
        raw["subject"] = body["subject"]
    try:
        return normalize_case(raw, Path.cwd())
    except InputError as exc:
        raise _renamed(exc) from None


def reach_request(body: Any) -> tuple[list[tuple[float, float]], dict]:
    """A reach-map request checked: its wrist positions (:func:`reach_grid`) and its case (its ``wrist`` ignored)."""
    body = check_keys(body, "reach_map")
    return reach_grid(body), case_spec(body, with_wrist=False)


def reach_grid(body: Mapping) -> list[tuple[float, float]]:
    """The reach map's wrist positions (z, y), m, row by row from the bottom: ``grid`` or :data:`DEFAULT_REACH_GRID`."""
    grid = body.get("grid")
    spec = dict(DEFAULT_REACH_GRID)
    if grid is not None:
        if not isinstance(grid, dict) or set(grid) - {"z", "y"}:
            raise RequestError('grid must be {"z": [first, last, points], "y": [first, last, points]} in m', "grid")
        spec.update(grid)
    axes = {}
    for axis, v in spec.items():
        ok = isinstance(v, (list, tuple)) and len(v) == 3 and all(_finite(x) for x in v)
        if not ok or not float(v[2]).is_integer() or not 1 <= v[2] <= 200 or v[1] < v[0]:
            raise RequestError(f"grid.{axis} must be [first, last, points] in m with first <= last and 1..200 points,"
                               f" got {shown(v)}", "grid")
        a, b, n = float(v[0]), float(v[1]), int(v[2])
        axes[axis] = [a] if n == 1 else [a + (b - a) * k / (n - 1) for k in range(n)]
    if len(axes["z"]) * len(axes["y"]) > MAX_REACH_CELLS:
        raise RequestError(f"grid has {len(axes['z']) * len(axes['y'])} wrist positions; at most {MAX_REACH_CELLS}", "grid")
    return [(z, y) for y in axes["y"] for z in axes["z"]]
