"""Requests of the app's JSON API: keys like the Python API, checked by the experiment files' rules.

A request is one JSON object keyed like :func:`fatigue_posture.solve` and its
siblings (``{"box_mass_kg": 20, "wrist": [0.4, 1.0]}``). :func:`case_spec`
turns it into the normalized case of an experiment file
(:func:`~fatigue_posture.studies.spec.normalize_case`): the same value checks,
the same subject scaling and fatigue-model rules, so a request and a
``[task]``/``[subject]``/``[fatigue]``/``[solver]`` file mean the same case.
The messages of those checks name the file's keys (``task.box_mass_kg``); here
they are renamed to the request's (``box_mass_kg``), and the key is kept in
:attr:`RequestError.field` so the page can put the sentence next to the field.

Keys (SI units):

* every kind: ``subject`` (``{"stature_m", "body_mass_kg", "strength_scaling"}``),
  ``fatigue_model`` (``"3cc"``/``"3cc-r"``), ``r``, ``r_rule``, ``preset``,
  ``fatigue_parameters`` (``{joint: {"F_per_s", "R_per_s"}}``);
* hold: ``box_mass_kg`` (kg), ``wrist`` ([z, y], m), ``search_points``, ``seed``;
  ``strategy`` (``"single"``/``"switching"``) with ``phases``, ``transition_s`` (s);
* work–rest: the hold's keys and ``work_s``, ``rest_s`` (s), ``cycles`` (null: until failure), ``posture``;
* lift: ``box_mass_kg``, ``pick``, ``place`` ([z, y], m), ``cycle_s``, ``rest_s`` (s), ``replan``,
  ``replan_every``, ``max_cycles``, ``intervals``;
* max-load: ``endurance_s`` (s), ``wrist``;
* simulate: ``joint``, ``target_load`` (fraction of strength), ``initial``, ``samples``, ``t_end_s``;
* reach map: the hold's keys (``wrist`` ignored) and ``grid`` (``{"z": [z0, z1, n], "y": [y0, y1, n]}``, m).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, overload

from ..errors import InputError

__all__ = ["RequestError", "KINDS", "FATIGUE_KEYS", "case_spec", "check_keys", "number", "point", "integer", "reach_grid",
           "DEFAULT_REACH_GRID", "MAX_REACH_CELLS", "APP_LIFT_INTERVALS"]

#: the keys of the subject and the fatigue model, every kind's
FATIGUE_KEYS = ("subject", "fatigue_model", "r", "r_rule", "preset", "fatigue_parameters")
_HOLD = ("box_mass_kg", "wrist", "search_points", "seed") + FATIGUE_KEYS
#: the keys each kind of request takes
KINDS = {
    "hold": _HOLD + ("strategy", "phases", "transition_s"),
    "switching": _HOLD + ("phases", "transition_s"),
    "workrest": _HOLD + ("work_s", "rest_s", "cycles", "posture"),
    "lift": ("box_mass_kg", "pick", "place", "cycle_s", "rest_s", "replan", "replan_every", "max_cycles", "intervals") + FATIGUE_KEYS,
    "max_load": ("endurance_s", "wrist") + FATIGUE_KEYS,
    "simulate": ("joint", "target_load", "initial", "samples", "t_end_s", "fatigue_model", "r", "r_rule", "preset"),
    "reach_map": _HOLD + ("grid",),
}
#: the app's default lift grid (collocation intervals per phase): 8, the tests' grid, ~10 s a lift (the CLI's is 15)
APP_LIFT_INTERVALS = 8
#: the reach map's default wrist grid: z forward and y up, (first, last, points), m
DEFAULT_REACH_GRID = {"z": (0.1, 0.8, 15), "y": (0.5, 1.6, 12)}
MAX_REACH_CELLS = 2500

#: file key (as the experiment checks name it: a FieldError's ``field``) → request key
_KEYS = {
    "task.box_mass_kg": "box_mass_kg",
    "task.wrist_z_m": "wrist",
    "task.wrist_y_m": "wrist",
    "fatigue.model": "fatigue_model",
    "fatigue.r_rule": "r_rule",
    "fatigue.preset": "preset",
    "fatigue.r": "r",
    "fatigue.joints": "fatigue_parameters",
    "fatigue": "fatigue_model",
    "solver.strategy": "strategy",
    "solver.phases": "phases",
    "solver.transition_s": "transition_s",
    "solver.search_points": "search_points",
    "solver.seed": "seed",
}
#: the experiment files' wording of other keys inside a message → the request's
_WORDING = (('[solver] strategy = ', 'strategy = '), ('needs model = ', 'needs fatigue_model = '), ("[fatigue.joints.", "[fatigue_parameters."))


class RequestError(InputError):
    """A bad request: one line (:class:`~fatigue_posture.errors.InputError`), and the request key it is about."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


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


def _shown(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters (a message stays one short line)."""
    try:
        text = repr(v)
    except ValueError:  # an integer too long to print
        text = type(v).__name__
    return text if len(text) <= limit else text[: limit - 1] + "…"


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


@overload
def number(body: Mapping, key: str, *, unit: str, lo: float | None = ..., hi: float | None = ..., gt: float | None = ...,
           default: float) -> float: ...
@overload
def number(body: Mapping, key: str, *, unit: str, lo: float | None = ..., hi: float | None = ..., gt: float | None = ...,
           default: None = ...) -> float | None: ...
def number(body: Mapping, key: str, *, unit: str, lo: float | None = None, hi: float | None = None, gt: float | None = None,
           default: float | None = None) -> float | None:
    """``body[key]`` as a finite float within the bounds (``default`` when absent or null)."""
    v = body.get(key)
    if v is None:
        return default
    if not _finite(v):
        raise RequestError(f"{key} must be a finite number ({unit}), got {_shown(v)}", key)
    v = float(v)
    bad = (lo is not None and v < lo) or (hi is not None and v > hi) or (gt is not None and v <= gt)
    if bad:
        low = f"> {gt:g}" if gt is not None else (f">= {lo:g}" if lo is not None else "")
        rng = " and ".join(s for s in (low, f"<= {hi:g}" if hi is not None else "") if s)
        raise RequestError(f"{key} must be {rng} {unit}, got {v:g}".replace("  ", " "), key)
    return v


@overload
def integer(body: Mapping, key: str, *, lo: int, hi: int, default: int) -> int: ...
@overload
def integer(body: Mapping, key: str, *, lo: int, hi: int, default: None = ...) -> int | None: ...
def integer(body: Mapping, key: str, *, lo: int, hi: int, default: int | None = None) -> int | None:
    """``body[key]`` as an int in [lo, hi] (``default`` when absent or null)."""
    v = body.get(key)
    if v is None:
        return default
    if not _finite(v) or not float(v).is_integer():
        raise RequestError(f"{key} must be a whole number in [{lo}, {hi}], got {_shown(v)}", key)
    if not lo <= v <= hi:
        raise RequestError(f"{key} must be a whole number in [{lo}, {hi}], got {int(v)}", key)
    return int(v)


@overload
def point(body: Mapping, key: str, default: tuple[float, float]) -> tuple[float, float]: ...
@overload
def point(body: Mapping, key: str, default: None = ...) -> tuple[float, float] | None: ...
def point(body: Mapping, key: str, default: tuple[float, float] | None = None) -> tuple[float, float] | None:
    """``body[key]`` as (z, y), m: two finite numbers."""
    v = body.get(key)
    if v is None:
        return default
    ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(_finite(x) for x in v)
    if not ok:
        raise RequestError(f"{key} must be [z, y] in m (two finite numbers), got {_shown(v)}", key)
    return float(v[0]), float(v[1])


def case_spec(body: Mapping, *, with_wrist: bool = True) -> dict:
    """The normalized experiment case (model, subject, task, fatigue, solver tables) of a request.

    Raises:
        RequestError: a bad value, with the message of the experiment check renamed to the request's keys.
    """
    from ..studies.spec import normalize_case

    raw: dict = {"task": {}, "fatigue": {}, "solver": {}}
    if "box_mass_kg" in body and body["box_mass_kg"] is not None:
        raw["task"]["box_mass_kg"] = body["box_mass_kg"]
    wrist = point(body, "wrist") if with_wrist else None
    if wrist is not None:
        raw["task"]["wrist_z_m"], raw["task"]["wrist_y_m"] = wrist
    if body.get("subject") is not None:
        raw["subject"] = body["subject"]
    for key, file_key in (("fatigue_model", "model"), ("r", "r"), ("r_rule", "r_rule"), ("preset", "preset")):
        if body.get(key) is not None:
            raw["fatigue"][file_key] = body[key]
    if body.get("fatigue_parameters") is not None:
        raw["fatigue"]["joints"] = body["fatigue_parameters"]
    for key in ("search_points", "seed", "phases", "transition_s"):
        if body.get(key) is not None:
            raw["solver"][key] = body[key]
    if body.get("strategy") is not None:
        raw["solver"]["strategy"] = body["strategy"]
    try:
        return normalize_case(raw, Path.cwd())
    except InputError as exc:
        raise _renamed(exc) from None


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
                               f" got {_shown(v)}", "grid")
        a, b, n = float(v[0]), float(v[1]), int(v[2])
        axes[axis] = [a] if n == 1 else [a + (b - a) * k / (n - 1) for k in range(n)]
    if len(axes["z"]) * len(axes["y"]) > MAX_REACH_CELLS:
        raise RequestError(f"grid has {len(axes['z']) * len(axes['y'])} wrist positions; at most {MAX_REACH_CELLS}", "grid")
    return [(z, y) for y in axes["y"] for z in axes["z"]]
