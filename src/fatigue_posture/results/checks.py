"""Checks of a result read from a file: nothing in it is trusted.

:func:`check_solve` and :func:`check_max_load` take the decoded JSON object (``inf`` as a float) and raise one
:class:`~fatigue_posture.errors.InputError` line naming the file and the key ("R.json: endurance_s must be
> 0 s or inf, got -5") at the first rule broken:

* types and names: numbers are numbers (not NaN or booleans; finite unless said), every key present; ``q`` and
  ``torques`` over exactly the model's joints, ``frames`` over its points, the fatigue joints the task's; the
  task valid, its fatigue model registered; ``formulation`` among ``formulations`` when given;
* ranges: T > 0 s or inf, endurances >= 0 s or inf, q within the joint limits (Table 4), TL >= 0 (<= 1 for a
  successful result), masses >= 0 kg;
* consistency: TL is Eq. 14 of the stored torque; each joint's endurance the exact re-simulation of its TL (within ``task.CO_FAILING_REL``);
  the re-simulated endurance their minimum, the failing and co-failing joints the first; RC(T) − TL exact at T; T = inf only when every
  joint holds forever; a successful result has a converged solver status (:data:`CONVERGED_STATUSES`) and, converged formulation, T within
  :data:`RESIM_REL_TOL` of the re-simulation.
"""

from __future__ import annotations

import json
import math

from ..errors import InputError
from ..io import encode_json
from ..limits import MAX_STARTS
from ..params import load_parameters
from ..task import CO_FAILING_REL, Task, co_failing, resimulate

__all__ = ["check_solve", "check_max_load", "check_posture", "check_statics", "MAX_LOAD_RESIM_REL", "RESIM_REL_TOL", "CONVERGED_STATUSES"]

#: converged formulation: an answer's optimizer T and its exact re-simulation agree within this relative tolerance
RESIM_REL_TOL = 0.01
#: IPOPT statuses of a converged run (CasADi's ``stats["success"]``); a successful result has one of them
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Point_Found")
_ROUNDOFF = 1e-9  # relative: a value the file repeats (TL from the torque, RC(T) − TL, the min endurance) re-derived
_BOUND_SLACK = 1e-6  # rad, m or kg: IPOPT keeps variables inside their bounds up to its bound_relax_factor (1e-8)


def _show(v) -> str:
    """A value as the file has it (JSON; numbers to 10 digits, ``inf``, ``NaN``), shortened."""
    if isinstance(v, float):
        return "NaN" if math.isnan(v) else f"{v:.10g}"
    text = json.dumps(encode_json(v))
    return text if len(text) <= 60 else text[:57] + "..."


def _bad(src: str, key: str, text: str) -> InputError:
    return InputError(f"{src}: {key} {text}")  # a one-line message naming the file and the key


def _typed(src: str, key: str, v, kind: type, what: str):
    if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
        raise _bad(src, key, f"must be {what}, got {_show(v)}")
    return v


def _number(src: str, key: str, v, *, lo=None, lo_open=False, hi=None, inf=False, unit="", slack=0.0) -> float:
    """``v`` as a float: a number (not NaN, not a bool), finite unless ``inf`` allows +inf, within [lo, hi] (± ``slack``)."""
    u = f" {unit}" if unit else ""
    want = (f"in [{lo:.6g}, {hi:.6g}]{u}" if hi is not None else f"{'>' if lo_open else '>='} {lo:g}{u}") if lo is not None \
        else f"a finite number{f' ({unit})' if unit else ''}"
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v) and (math.isfinite(v) or (inf and v > 0))
    if ok and math.isfinite(v):
        ok = (lo is None or v > lo - slack or (v == lo and not lo_open)) and (hi is None or v <= hi + slack)
    if not ok:
        raise _bad(src, key, f"must be {want}{' or inf' if inf else ''}, got {_show(v)}")
    return float(v)


def _names(src: str, key: str, keys, valid, what: str = "joint") -> None:
    """The names ``keys`` are exactly ``valid`` (no unknown one, none missing)."""
    unknown, missing = [k for k in keys if k not in valid], [n for n in valid if n not in keys]
    if unknown:
        raise _bad(src, key, f"has an unknown {what} {unknown[0]!r}; valid: {', '.join(valid)}")
    if missing:
        raise _bad(src, key, f"lacks the {what} {missing[0]!r}; it needs: {', '.join(valid)}")


def _numbers(src: str, key: str, v, names=None, what: str = "joint", **rule) -> dict:
    _typed(src, key, v, dict, f"an object of {what} → number")
    if names is not None:
        _names(src, key, list(v), list(names), what)
    return {k: _number(src, f"{key}.{k}", x, **rule) for k, x in v.items()}


def _agree(a: float, b: float, rel: float) -> bool:
    """Equal within ``rel`` (relative), or both infinite."""
    return a == b if math.isinf(a) or math.isinf(b) else abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)


def _task(src: str, key: str, data, joint_names) -> Task:
    _typed(src, key, data, dict, "an object (the task)")
    try:
        task = Task.from_dict(data)
        task.validate()
        _number(src, f"{key}.lower_body_half_range", task.lower_body_half_range, lo=0.0, unit="rad")
        _number(src, f"{key}.coupled_failure_tolerance", task.coupled_failure_tolerance, lo=0.0)
        _numbers(src, f"{key}.lower_body_reference", dict(task.lower_body_reference), unit="rad")
        for what in ("fatigue", "lower_body_reference"):
            unknown = [j for j in getattr(task, what) if j not in joint_names]
            if unknown:
                raise _bad(src, f"{key}.{what}", f"has an unknown joint {unknown[0]!r}; valid: {', '.join(joint_names)}")
    except InputError as exc:
        raise InputError(str(exc) if str(exc).startswith(f"{src}: ") else f"{src}: {key}: {exc}") from None
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        why = f"missing {exc.args[0]!r}" if isinstance(exc, KeyError) else (str(exc).splitlines() or [type(exc).__name__])[0]
        raise _bad(src, key, f"is not a valid task ({why})") from None
    return task


def check_posture(src: str, data: dict, params) -> None:
    """q within the joint limits (Table 4) and the torques, both over exactly the model's joints."""
    for j, v in _numbers(src, "q", data["q"], params.joint_names).items():
        p = params.joint(j)
        _number(src, f"q.{j}", v, lo=p.lower, hi=p.upper, unit="rad" if p.revolute else "m", slack=_BOUND_SLACK)
    _numbers(src, "torques", data["torques"], params.joint_names)


def eq14(joint: str, tau: float) -> float:
    """Eq. 14: the target load (fraction of strength) of the torque ``tau`` (N·m) at ``joint``, with Table 5's strengths."""
    from ..fatigue.three_compartment import target_load

    p = load_parameters().joint(joint)
    return float(target_load(float(tau), p.torque_lower, p.torque_upper))


def _fatigue(src: str, data: dict, task: Task | None, success: bool, *, forever_blank: bool) -> tuple[dict, float]:
    """TL and the joint endurances against Eq. 14 and the exact re-simulation; the failing joint. Returns (TL, min endurance)."""
    joints = list(task.fatigue) if task is not None else list(data["target_load"])
    tl = _numbers(src, "target_load", data["target_load"], joints, lo=0.0, hi=1.0 if success else None)
    jt = _numbers(src, "joint_endurance_s", data["joint_endurance_s"], joints, lo=0.0, inf=True, unit="s")
    for j, v in tl.items():
        tau = float(data["torques"][j])
        expect = eq14(j, tau)
        if abs(v - expect) > _ROUNDOFF * max(1.0, expect):
            raise _bad(src, f"target_load.{j}", f"= {v:.6g} does not match its torque {tau:.6g} (Eq. 14 gives {expect:.6g})")
        exact = resimulate(task, j, v).endurance_s if task is not None else jt[j]
        if not _agree(jt[j], exact, CO_FAILING_REL):
            raise _bad(src, f"joint_endurance_s.{j}", f"= {_show(jt[j])} s disagrees with the exact re-simulation of its"
                       f" target load {v:.6g} ({_show(exact)} s)")
    first = min(jt.values()) if jt else math.inf
    failing = _typed(src, "failing_joint", data["failing_joint"], str, "a string (a fatigue joint)")
    if forever_blank and math.isinf(first):
        if failing:
            raise _bad(src, "failing_joint", f"must be empty when every fatigue joint holds forever, got {failing!r}")
    elif failing not in jt or not _agree(jt[failing], first, _ROUNDOFF):
        raise _bad(src, "failing_joint", f"must be the fatigue joint that fails first ({min(jt, key=lambda j: jt[j])!r}), got {failing!r}")
    return tl, first


def _solver(src: str, key: str, v, success: bool) -> None:
    keys = ["status", "success", "iterations", "wall_time_s"]
    _typed(src, key, v, dict, "an object {status, success, iterations, wall_time_s}")
    _names(src, key, [k for k in keys if k in v], keys, "key")
    status = _typed(src, f"{key}.status", v["status"], str, "a string (IPOPT's status)")
    _typed(src, f"{key}.success", v["success"], bool, "true or false")
    _number(src, f"{key}.iterations", _typed(src, f"{key}.iterations", v["iterations"], int, "an integer >= 0"), lo=0)
    _number(src, f"{key}.wall_time_s", v["wall_time_s"], lo=0.0, unit="s")
    if success and not (v["success"] and status in CONVERGED_STATUSES):
        raise _bad(src, "success", f"is true but the solver did not converge ({key}.status {status!r}, {key}.success"
                   f" {_show(v['success'])}); converged statuses: {', '.join(CONVERGED_STATUSES)}")


#: a result's model and statics by its URDF (``""``: the bundled model), built once per process for the re-derivation
_STATICS: dict[str, tuple] = {}
_STATICS_KEYS = ("torques", "frames", "com", "zmp_z_m", "ground_reaction", "segment_angles_rad")


def statics_of(urdf: str) -> tuple | None:
    """(model, statics) of a result's URDF, or None when that file is not on this machine (nothing to re-derive with). A result
    of the bundled model written on another machine names the bundled file at that machine's path: it is checked with ours."""
    from pathlib import Path

    from ..body.model import default_urdf_path, load_model
    from ..body.statics import build_statics

    if urdf and not Path(urdf).is_file() and Path(urdf).name == default_urdf_path().name:
        urdf = ""
    if urdf not in _STATICS:
        if urdf and not Path(urdf).is_file():
            return None
        model = load_model(urdf or None)
        _STATICS[urdf] = (model, build_statics(model, backend="native"))
    return _STATICS[urdf]


def _differences(key: str, stored, derived):
    """(key, stored, derived) of every number of ``stored`` that is not ``derived`` (nested dicts, same keys)."""
    if isinstance(derived, dict):
        for k, v in derived.items():
            yield from _differences(f"{key}.{k}", stored[k], v)
    elif abs(float(stored) - float(derived)) > 1e-6 * max(1.0, abs(float(derived))):
        yield key, float(stored), float(derived)


def check_statics(src: str, data: dict, box_mass_kg: float, keys: tuple[str, ...] = _STATICS_KEYS) -> None:
    """Torques, frames, COM, ZMP, ground reaction and segment angles are what ``q`` and the task's box mass give: the statics
    re-evaluated with the result's model (an edited posture, box mass or drawing is refused, naming the key)."""
    import numpy as np

    pair = statics_of(str(data.get("inputs", {}).get("urdf", "") or ""))
    if pair is None:
        return
    model, statics = pair
    try:
        st = statics.evaluate(np.array([float(data["q"][j]) for j in model.joint_names]), box_mass_kg)
    except (KeyError, TypeError, ValueError) as exc:
        raise _bad(src, "q", f"must give every joint of the model ({exc})") from None
    for key in keys:
        try:
            wrong = next(_differences(key, data[key], getattr(st, key)), None)
        except (KeyError, TypeError, ValueError) as exc:
            raise _bad(src, key, f"must give every value of the statics ({exc})") from None
        if wrong is not None:
            where, stored, derived = wrong
            raise _bad(src, where, f"= {stored:.6g} is not what q and the box mass ({box_mass_kg:g} kg) give ({derived:.6g}):"
                       " the file was edited or belongs to another model")


def check_solve(data: dict, src: str, formulations) -> None:
    """Every rule of the module docstring for a solve result (``data`` decoded: ``inf`` as a float)."""
    from ..body.model import POINT_FRAMES, SEGMENT_LINKS

    params = load_parameters()
    form = _typed(src, "formulation", data["formulation"], str, "a string")
    if formulations is not None and form not in formulations:
        raise _bad(src, "formulation", f"must be one of {', '.join(formulations)}, got {form!r}")
    success = _typed(src, "success", data["success"], bool, "true or false")
    _typed(src, "message", data["message"], str, "a string")
    inputs = _typed(src, "inputs", data["inputs"], dict, "an object with the task")
    _typed(src, "inputs.urdf", inputs.get("urdf", ""), str, "a string (a path)")
    task = _task(src, "inputs.task", inputs.get("task"), params.joint_names)
    check_posture(src, data, params)
    _numbers(src, "segment_angles_rad", data["segment_angles_rad"], SEGMENT_LINKS, "segment", unit="rad")
    T = _number(src, "endurance_s", data["endurance_s"], lo=0.0, lo_open=True, inf=True, unit="s")
    resim = _number(src, "resimulated_endurance_s", data["resimulated_endurance_s"], lo=0.0, inf=True, unit="s")
    tl, first = _fatigue(src, data, task, success, forever_blank=True)
    if not _agree(resim, first, _ROUNDOFF):
        raise _bad(src, "resimulated_endurance_s", f"= {_show(resim)} s is not the shortest joint endurance ({_show(first)} s)")
    co, jt = _typed(src, "failing_joints", data["failing_joints"], list, "a list of fatigue joints"), data["joint_endurance_s"]
    expect = co_failing(jt)
    if sorted(map(str, co)) != sorted(expect) or (co and co[0] != data["failing_joint"]):
        raise _bad(src, "failing_joints", f"must be the joints failing within {CO_FAILING_REL:.0e} of the first, first"
                   f" first ({', '.join(expect) or 'none'}), got {_show(co)}")
    if math.isinf(T) and math.isfinite(resim):
        raise _bad(src, "endurance_s", f"is inf (held forever) but the exact re-simulation fails at {resim:.6g} s;"
                   " inf only for a result whose every fatigue joint holds forever")
    if success and form == "converged" and not _agree(T, resim, RESIM_REL_TOL):
        raise _bad(src, "endurance_s", f"= {_show(T)} s disagrees with the exact re-simulation ({_show(resim)} s)"
                   f" by more than {RESIM_REL_TOL:.0%}, so it is not a converged answer")
    for key in ("failure_condition", "failure_condition_optimizer"):  # every fatigue joint when T is finite
        _names(src, key, list(_numbers(src, key, data[key])), [j for j in tl if math.isfinite(T) or j in data[key]])
    for j, v in (data["failure_condition"] if math.isfinite(T) else {}).items():
        margin = float(resimulate(task, j, tl[j]).sample([T], continue_past_failure=True).RC[0]) - tl[j]
        if abs(v - margin) > _ROUNDOFF:
            raise _bad(src, f"failure_condition.{j}", f"= {v:.6g} is not RC(T) − TL of the exact re-simulation ({margin:.6g})")
    _number(src, "zmp_z_m", data["zmp_z_m"], unit="m")
    _numbers(src, "ground_reaction", data["ground_reaction"], ("fz", "fy", "moment"), "component")
    _typed(src, "frames", data["frames"], dict, 'an object of point → {"z": m, "y": m}')
    _names(src, "frames", list(data["frames"]), list(POINT_FRAMES), "point")
    for name, p in data["frames"].items():
        _numbers(src, f"frames.{name}", p, ("z", "y"), "coordinate", unit="m")
    _numbers(src, "com", data["com"], ("z", "y"), "coordinate", unit="m")
    _solver(src, "solver", data["solver"], success)
    for k, start in enumerate(_typed(src, "starts", data["starts"], list, "a list of the starts' summaries")):
        _typed(src, f"starts[{k}]", start, dict, "an object (one start's summary)")
    _typed(src, "spline", data.get("spline", {}), dict, "an object")
    _search(src, data.get("search", {}))
    alternatives = _typed(src, "alternatives", data.get("alternatives", []), list, "a list of alternative optima")
    if len(alternatives) > MAX_STARTS:  # at most one per polished candidate
        raise _bad(src, "alternatives", f"holds {len(alternatives)} optima, more than a search polishes ({MAX_STARTS})")
    seen: dict[tuple, int] = {}
    for k, alt in enumerate(alternatives):
        _typed(src, f"alternatives[{k}]", alt, dict, "an object (one alternative optimum)")
        _number(src, f"alternatives[{k}].endurance_s", alt.get("endurance_s"), lo=0.0, inf=True, unit="s")
        q = tuple(_numbers(src, f"alternatives[{k}].q", alt.get("q"), params.joint_names, "joint").values())
        if seen.setdefault(q, k) != k:  # the polish keeps distinct optima only
            raise _bad(src, f"alternatives[{k}]", f"repeats alternatives[{seen[q]}] (the same posture); alternatives are distinct optima")
        _typed(src, f"alternatives[{k}].failing_joints", alt.get("failing_joints"), list, "a list of joints")
    check_statics(src, data, task.box_mass_kg)


def _search(src: str, search) -> None:
    _typed(src, "search", search, dict, "an object (the global search's coverage)")
    for key in ("postures_evaluated", "candidates_polished"):
        if key in search and (isinstance(search[key], bool) or not isinstance(search[key], int) or search[key] < 0):
            raise _bad(src, f"search.{key}", f"must be a whole number >= 0, got {_show(search[key])}")


#: a max load's re-simulated endurance may fall short of the required time by this relative tolerance (the solver's)
MAX_LOAD_RESIM_REL = 1e-6
#: a fatigue-limited max load holds for its required time to this relative tolerance (its failure margins are active at T_req)
MAX_LOAD_ACTIVE_REL = 1e-3


def _max_load_holds(src: str, data: dict, success: bool) -> None:
    """An answer holds for its required time when re-simulated; a fatigue-limited one fails at it (its margins are active)."""
    T_req, resim = float(data["required_endurance_s"]), float(data["resimulated_endurance_s"])
    if success and resim < T_req * (1 - MAX_LOAD_RESIM_REL):
        raise _bad(src, "required_endurance_s", f"= {_show(T_req)} s, but the answer's posture and box hold only {_show(resim)} s")
    if success and data["limiting"] == "fatigue" and math.isfinite(T_req) and resim > T_req * (1 + MAX_LOAD_ACTIVE_REL):
        raise _bad(src, "required_endurance_s", f"= {_show(T_req)} s, but a fatigue-limited answer fails at its required time and"
                   f" this one holds {_show(resim)} s: the file was edited")


def check_max_load(data: dict, src: str) -> None:
    """The rules of the module docstring for one max-load answer (``data`` decoded)."""
    params = load_parameters()
    success = _typed(src, "success", data["success"], bool, "true or false")
    _typed(src, "message", data["message"], str, "a string")
    _number(src, "required_endurance_s", data["required_endurance_s"], lo=0.0, lo_open=True, inf=True, unit="s")
    for key in ("wrist_z_m", "wrist_y_m"):
        _number(src, key, data[key], unit="m")
    if _number(src, "box_mass_kg", data["box_mass_kg"], lo=0.0, unit="kg", slack=_BOUND_SLACK) <= 0 and success:
        raise _bad(src, "box_mass_kg", f"must be > 0 kg for a successful answer, got {_show(data['box_mass_kg'])}")
    inputs = _typed(src, "inputs", data.get("inputs", {}), dict, "an object (the task)")
    task = _task(src, "inputs", inputs, params.joint_names) if inputs else None
    check_posture(src, data, params)
    _, first = _fatigue(src, data, task, success, forever_blank=False)
    if not _agree(_number(src, "resimulated_endurance_s", data["resimulated_endurance_s"], lo=0.0, inf=True, unit="s"), first, _ROUNDOFF):
        raise _bad(src, "resimulated_endurance_s", f"= {_show(data['resimulated_endurance_s'])} s is not the shortest joint endurance")
    if _typed(src, "limiting", data["limiting"], str, "a string") not in ("fatigue", "strength", "none"):
        raise _bad(src, "limiting", f"must be fatigue, strength or none, got {data['limiting']!r}")
    for k, j in enumerate(_typed(src, "limiting_joints", data["limiting_joints"], list, "a list of joints")):
        if j not in params.joint_names:
            raise _bad(src, f"limiting_joints[{k}]", f"is not a joint of the model: {_show(j)}; valid: {', '.join(params.joint_names)}")
    _solver(src, "solver", data["solver"], success)
    _search(src, data.get("search", {}))
    _max_load_holds(src, data, success)
    check_statics(src, data, float(data["box_mass_kg"]), ("torques",))
    if data.get("bisection_mass_kg") is not None:
        _number(src, "bisection_mass_kg", data["bisection_mass_kg"], lo=0.0, unit="kg")
