"""Case specs: the normalized content of an experiment file, and the model and task of a case.

An :class:`Experiment`'s ``base`` is the normalized case: a plain, JSON-able dict with the tables ``model``, ``subject``, ``task``,
``fatigue``, ``solver``, every default filled in (the paper's case), paths absolute. A sweep case is ``base`` with some leaves replaced
(:meth:`Experiment.case_spec`, checked against :data:`~fatigue_posture.studies.schema.SWEEPABLE`). :func:`case_id` hashes a case's resolved
inputs (files by content); :func:`experiment_fingerprint` what makes a study's results (stored in every row as ``experiment_id``).

Every case is solved with ``[solver] search`` (default: the global search) plus ``[solver] starts`` extra
starts. ``[solver] strategy = "switching"`` also solves a K-phase strategy per case (``phases`` default 2,
``transition_s`` default 0 s): these keys are in the normalized spec only then, so other files keep their ids.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import math
import os
import tempfile
import tomllib
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any
from collections.abc import Mapping

from ..errors import InputError
from ..io import atomic_write_text
from ..optimize import session as sessions
from ..optimize.session import Session
from ..limits import DEFAULT_SEARCH_POINTS
from ..optimize.solve import DEFAULT_STARTS
from ..params import PaperParameters, load_parameters
from ..subject import DEFAULT_STRENGTH_SCALING, scale_factors, scale_parameters
from ..task import Task
from ..results.strategy import STRATEGIES
from .schema import REST_MULTIPLIER, SWEEPABLE, Choice, Str, check_each, check_leaves, check_table, fail, get_path, leaf, leaf_spec

__all__ = ["Experiment", "apply_overrides", "check_case", "normalize_case", "is_scaled", "base_parameters", "parameters_for",
           "subject_factors", "model_key", "model_source", "session_for_spec", "task_from_spec", "case_id", "experiment_fingerprint",
           "solver_options", "strategy_options", "TOP_KEYS"]

_ID_LENGTH = 16
_DEFAULT_PHASES = 2  # of a switching strategy without [solver] phases
#: the top-level keys of an experiment file
TOP_KEYS = ("name", "description", "model", "subject", "task", "fatigue", "solver", "sweep", "uncertainty", "max_load", "timeline", "lift")


def _file_sha256(path: str) -> str:
    st = os.stat(path)
    return _file_sha256_cached(str(path), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=64)
def _file_sha256_cached(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def base_parameters(spec: Mapping) -> PaperParameters:
    """The (unscaled) parameter set of a case spec: its ``model.parameters`` file, else the paper's."""
    return load_parameters(spec["model"]["parameters"]) if spec["model"]["parameters"] else load_parameters()


def _subject_args(spec: Mapping) -> tuple:
    sub = spec["subject"]
    return base_parameters(spec), sub["stature_m"], sub["body_mass_kg"], sub["strength_scaling"]


def parameters_for(spec: Mapping) -> PaperParameters:
    """The (scaled) parameter set of a case spec."""
    return scale_parameters(*_subject_args(spec))


def subject_factors(spec: Mapping) -> dict:
    """The length, mass and strength factors of the case's subject against its parameter set's."""
    return scale_factors(*_subject_args(spec))


def is_scaled(spec: Mapping) -> bool:
    """True when the case's subject differs from its parameter set's."""
    f = subject_factors(spec)
    return not (f["length"] == 1.0 and f["mass"] == 1.0 and f["strength"] == 1.0)


def model_key(spec: Mapping) -> str:
    """A string naming the model of a case (URDF and subject): cases with equal keys share a model."""
    return json.dumps({"model": spec["model"], "subject": spec["subject"]}, sort_keys=True)


#: scaled-subject URDFs kept in the cache directory: the most recently used ones; older ones go once a minute old
MAX_CACHED_URDFS = 64
_PRUNE_AFTER_S = 60.0


def _scaled_urdf_cache(params: PaperParameters, key: str) -> Path:
    """Export the scaled URDF once per machine into a cache directory (atomic write), bounded: the :data:`MAX_CACHED_URDFS` most
    recently used files stay, the others are removed once they are a minute old (another process may still be reading a new one)."""
    from ..body.urdf import urdf_string

    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    folder = Path(tempfile.gettempdir()) / "fatigue-posture-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"subject_{digest}.urdf"
    text = urdf_string(params)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        atomic_write_text(path, text)
        _prune(folder)  # the folder grows only here
    else:
        os.utime(path)  # used now: among the newest
    return path


def _prune(folder: Path) -> None:
    """Remove the cached URDFs beyond the :data:`MAX_CACHED_URDFS` most recently used, once a minute old."""
    import time

    files = []
    for p in folder.glob("subject_*.urdf"):
        with contextlib.suppress(OSError):
            files.append((p.stat().st_mtime, p))
    files.sort(reverse=True)
    for mtime, p in files[MAX_CACHED_URDFS:]:
        if time.time() - mtime > _PRUNE_AFTER_S:
            with contextlib.suppress(OSError):
                p.unlink()


def model_source(spec: Mapping) -> tuple[Path | None, PaperParameters]:
    """The URDF (None: the bundled model) and parameter set of a case spec.

    A scaled subject gets its URDF exported from the scaled parameter set (to a per-machine cache); a custom
    ``model.urdf`` is loaded with the (unscaled) parameter set.
    """
    params = parameters_for(spec)
    urdf = spec["model"]["urdf"]
    if is_scaled(spec):
        if urdf:
            raise InputError("subject: scaling applies to the parameter set's own model; "
                             "with model.urdf give no [subject] (or the URDF's subject)")
        urdf = _scaled_urdf_cache(params, model_key(spec))
    return (Path(urdf) if urdf else None), params


def session_for_spec(spec: Mapping) -> Session:
    """The model, statics and NLPs of a case spec (this thread's cache; built on first use)."""
    urdf, params = model_source(spec)
    return sessions.session_for(urdf, params, key=model_key(spec))  # looked up at call time (tests patch it)


def task_from_spec(spec: Mapping, params: PaperParameters | None = None) -> Task:
    """The :class:`~fatigue_posture.task.Task` of a case spec (``params``: its parameter set)."""
    params = params or parameters_for(spec)
    t, f = spec["task"], spec["fatigue"]
    heel = params.foot.heel_z if t["support_heel_z_m"] is None else t["support_heel_z_m"]
    toe = params.foot.toe_z if t["support_toe_z_m"] is None else t["support_toe_z_m"]
    s = f["initial_state"]
    task = Task(box_mass_kg=float(t["box_mass_kg"]), wrist_z_m=float(t["wrist_z_m"]), wrist_y_m=float(t["wrist_y_m"]),
                fatigue={j: {"F": float(v["F_per_s"]), "R": float(v["R_per_s"])} for j, v in f["joints"].items()},
                L_D=float(f["L_D_per_s"]), L_R=float(f["L_R_per_s"]), initial_state=(float(s["MR"]), float(s["MA"]), float(s["MF"])),
                lower_body_reference={k: math.radians(v) for k, v in t["lower_body_reference_deg"].items()},
                lower_body_half_range=math.radians(t["lower_body_half_range_deg"]), support=(float(heel), float(toe)),
                coupled_failure_tolerance=float(t["coupled_failure_tolerance"]),
                box_size_m=(float(t["box_depth_m"]), float(t["box_height_m"])))
    if f.get("model", "3cc") != "3cc":  # 3CC-r: every joint's r is in the normalized spec
        task = task.with_fatigue_model(f["model"], f.get("r_rule"), r={j: float(v["r"]) for j, v in f["joints"].items()})
    return task


def _content_addressed(spec: Mapping) -> dict:
    """A deep copy of a spec with its model files named by content (``sha256:…``), not by path."""
    payload = copy.deepcopy(dict(spec))
    for key in ("urdf", "parameters"):
        p = payload["model"][key]
        payload["model"][key] = f"sha256:{_file_sha256(p)}" if p else None
    return payload


def _digest(payload) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:_ID_LENGTH]


def case_id(spec: Mapping) -> str:
    """Stable id of a case: a hash of its resolved inputs (files by content, not by path)."""
    return _digest(_content_addressed(spec))


def experiment_fingerprint(base: Mapping, kind: str = "experiment", exclude=(), extra: Mapping | None = None) -> str:
    """A fingerprint of what makes the results of a study of ``base``: stored as ``experiment_id``.

    Args:
        base: the experiment's normalized base case (model files count by content).
        kind: ``"experiment"`` (the output directory), ``"sweep"`` or ``"uncertainty"``.
        exclude: dotted paths left out (the leaves every case of a sweep overrides: the base value changes no row).
        extra: study settings that change the rows and are not in the case ids (the Monte Carlo distribution and seed).

    Names, descriptions, the file's path, the swept values, the number of cases or samples, workers, the
    scheduler and ``save_results`` are not in it: they change no row, so the table of an extended sweep resumes.
    """
    payload = _content_addressed(base)
    for path in exclude:
        parent, _, key = path.rpartition(".")
        try:
            node = get_path(payload, parent) if parent else payload
        except (KeyError, TypeError):
            continue
        if isinstance(node, dict):
            node.pop(key, None)
    return _digest({"format": 1, "kind": kind, "base": payload, "extra": extra})


def _defaults(params: PaperParameters) -> dict:
    """The paper's case as a normalized spec."""
    t = params.task
    return {
        "model": {"urdf": None, "parameters": None},
        "subject": {"stature_m": params.stature, "body_mass_kg": params.segment_mass_total, "strength_scaling": DEFAULT_STRENGTH_SCALING},
        "task": {"box_mass_kg": t.box_mass_kg, "wrist_z_m": t.wrist_z_m, "wrist_y_m": t.wrist_y_m, "box_depth_m": t.box_depth,
                 "box_height_m": t.box_height, "support_heel_z_m": None, "support_toe_z_m": None,
                 "lower_body_reference_deg": {k: round(math.degrees(v), 12) for k, v in t.lower_body_reference.items()},
                 "lower_body_half_range_deg": round(math.degrees(t.lower_body_half_range), 12),
                 "coupled_failure_tolerance": t.coupled_failure_tolerance},
        "fatigue": {"L_D_per_s": params.fatigue.L_D, "L_R_per_s": params.fatigue.L_R,
                    "initial_state": {"MR": t.initial_MR, "MA": t.initial_MA, "MF": t.initial_MF},
                    "joints": {j: {"F_per_s": v.F, "R_per_s": v.R} for j, v in params.fatigue.joints.items()}},
        "solver": {"formulation": "converged", "search": "global", "search_points": DEFAULT_SEARCH_POINTS, "starts": DEFAULT_STARTS,
                   "seed": 0},
    }


def _resolve_file(where: str, value, base_dir: Path) -> str:
    Str("a file path (string)").check(where, value)
    p = Path(value).expanduser()
    if not p.is_absolute():
        p = base_dir / p
    if not p.is_file():
        fail(where, f"file not found: {p}")
    return str(p.resolve())


def _model_table(raw: Mapping, base_dir: Path) -> tuple[dict, PaperParameters]:
    """``[model]``: the paper's case as a normalized spec with the file's model files (absolute), and its parameter set."""
    model_raw = check_table("model", raw.get("model", {}), ("urdf", "parameters"))
    parameters = _resolve_file("model.parameters", model_raw["parameters"], base_dir) if "parameters" in model_raw else None
    try:
        params = load_parameters(parameters) if parameters else load_parameters()
    except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError) as exc:
        fail("model.parameters", f"not a valid parameter file ({type(exc).__name__}: {exc})")
    spec = _defaults(params)
    spec["model"]["parameters"] = parameters
    if "urdf" in model_raw:
        spec["model"]["urdf"] = _resolve_file("model.urdf", model_raw["urdf"], base_dir)
    return spec, params


def normalize_case(raw: Mapping, base_dir: Path) -> dict:
    """Model, subject, task, fatigue and solver tables of a file → normalized base spec."""
    spec, params = _model_table(raw, base_dir)
    spec["subject"].update(check_each("subject", raw.get("subject", {}), tuple(spec["subject"])))
    _task_table(raw.get("task", {}), spec["task"])
    _fatigue_table(raw.get("fatigue", {}), spec["fatigue"], list(params.anatomical_joint_names))
    _solver_table(raw.get("solver", {}), spec["solver"])
    check_case(spec, "")
    return spec


def _task_table(given, task: dict) -> None:
    """``[task]`` into the normalized ``task`` (in place)."""
    for k, v in check_table("task", given, tuple(task)).items():
        where = f"task.{k}"
        if k == "lower_body_reference_deg":
            # a partial table merges with the paper's: missing joints keep their reference
            task[k] = {**task[k], **check_each(where, v, tuple(task[k]), name=f"{where} (the lower-body joints)")}
        else:
            task[k] = leaf(where).check(where, v)


_STATE = ("MR", "MA", "MF")


def _fatigue_table(given, out: dict, joint_names: list[str]) -> None:
    """``[fatigue]`` into the normalized ``fatigue`` (in place): rates, initial state, 3CC-r, joints, modelled joints."""
    fat = check_table("fatigue", given, ("model", "r_rule", "r", "preset", "L_D_per_s", "L_R_per_s", "initial_state", "joints", "modelled"))
    out.update(check_each("fatigue", {k: fat[k] for k in ("L_D_per_s", "L_R_per_s") if k in fat}, ("L_D_per_s", "L_R_per_s")))
    if "initial_state" in fat:
        st = check_table("fatigue.initial_state", fat["initial_state"], _STATE)
        missing = [k for k in _STATE if k not in st]
        if missing:
            fail("fatigue.initial_state", f"give all of MR, MA, MF (missing {', '.join(missing)})")
        out["initial_state"] = check_each("fatigue.initial_state", {k: st[k] for k in _STATE}, _STATE)
    rest = _rest_recovery(fat, out)
    joints = _joint_parameters(fat, out["joints"], joint_names, rest is not None)
    if rest:
        joints = _with_rest_parameters(joints, fat, rest)
    if "modelled" in fat:
        joints = _modelled(fat["modelled"], joints, joint_names)
    out["joints"] = joints


def _joint_parameters(fat: Mapping, table3: Mapping, joint_names: list[str], rest: bool) -> dict:
    """Table 3's F and R per joint updated by the file's ``[fatigue.joints.NAME]`` (with ``r`` under 3CC-r)."""
    joints = dict(table3)
    if "joints" not in fat:
        return joints
    check_table("fatigue.joints", fat["joints"], joint_names)
    for j, v in fat["joints"].items():
        where = f"fatigue.joints.{j}"
        entry = {**table3.get(j, {}), **check_each(where, v, ("F_per_s", "R_per_s", "r") if rest else ("F_per_s", "R_per_s"))}
        missing = [k for k in ("F_per_s", "R_per_s") if k not in entry]
        if missing:
            fail(where, f"{j} has no Table 3 parameters: give {' and '.join(missing)} (1/s)")
        joints[j] = entry
    return joints


def _modelled(names, joints: dict, joint_names: list[str]) -> dict:
    """``[fatigue] modelled``: the fatigue joints kept, in the given order."""
    where = "fatigue.modelled"
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        fail(where, f"must be a non-empty array of joint names ({', '.join(joint_names)})")
    for n in names:
        if n not in joint_names:
            fail(where, f"unknown joint {n!r}; valid: {', '.join(joint_names)}")
        if n not in joints:
            fail(where, f"{n} has no fatigue parameters: add [fatigue.joints.{n}] with F_per_s and R_per_s")
    if len(set(names)) != len(names):
        fail(where, "joint names must not repeat")
    return {n: joints[n] for n in names}


def _solver_table(given, solver: dict) -> None:
    """``[solver]`` into the normalized ``solver`` (in place); the strategy keys only for a switching strategy."""
    solver.update(check_each("solver", given, tuple(solver) + ("strategy", "phases", "transition_s"), {"strategy": Choice(STRATEGIES)}))
    if solver.pop("strategy", "single") == "switching":  # the strategy keys only when used: the ids of other files unchanged
        solver.update(strategy="switching", phases=solver.get("phases", _DEFAULT_PHASES), transition_s=solver.get("transition_s", 0.0))
    if solver["search"] == "local" and solver["starts"] < 1:
        fail("solver.starts", "must be >= 1 with search = \"local\" (the multi-start is then the only search)")


def _rest_recovery(fat: Mapping, out: dict) -> dict | None:
    """``[fatigue] model / r_rule / r / preset``: the normalized 3CC-r settings (None for the plain 3CC)."""
    from ..fatigue.models import DEFAULT_R, model_name
    from ..fatigue.presets import get_preset
    from ..fatigue.three_compartment import R_RULES

    family = Choice(("3cc", "3cc-r")).check("fatigue.model", fat["model"]) if "model" in fat else None
    preset = None
    if "preset" in fat:
        name = Str("a preset name").check("fatigue.preset", fat["preset"])
        try:
            preset = get_preset(name)
        except InputError as exc:
            fail("fatigue.preset", str(exc))
        family = family or preset.model
    joint_r = isinstance(fat.get("joints"), dict) and any(isinstance(v, dict) and "r" in v for v in fat["joints"].values())
    if family is None and (any(k in fat for k in ("r", "r_rule")) or joint_r):
        family = "3cc-r"
    if family in (None, "3cc"):
        for k in ("r", "r_rule", "preset"):
            if k in fat:
                fail(f"fatigue.{k}", 'needs model = "3cc-r" (the rest recovery of Looft et al. 2018)')
        if joint_r:
            fail("fatigue.joints", 'a joint\'s r needs model = "3cc-r" (the rest recovery of Looft et al. 2018)')
        return None
    rule, r = check_leaves("fatigue", fat, {"r_rule": (Choice(R_RULES), "rest"), "r": (REST_MULTIPLIER, None)}).values()
    model_name(family, rule)
    out["model"], out["r_rule"] = family, rule
    if preset is not None:
        out["preset"] = preset.name
    return {"preset": preset, "r": r if r is not None else (None if preset else DEFAULT_R)}


def _with_rest_parameters(joints: dict, fat: Mapping, rest: dict) -> dict:
    """Every joint's F, R and r under 3CC-r: the file's per-joint values, else the preset's, else ``[fatigue] r``."""
    preset = rest["preset"]
    given = fat.get("joints", {})
    out = {}
    for j, entry in joints.items():
        e, default_r = dict(entry), rest["r"]
        if preset is not None:
            values = preset.joint_values(j, {"F": e["F_per_s"], "R": e["R_per_s"]})[0]
            e.update({f"{k}_per_s": values[k] for k in "FR" if f"{k}_per_s" not in given.get(j, {})})
            default_r = values["r"] if default_r is None else default_r
        out[j] = {**e, "r": e.get("r", default_r)}
    return out


def check_case(spec: Mapping, where: str = "") -> None:
    """Cross-field checks of a normalized case (one-line ValueError naming the keys)."""
    pre = f"{where}: " if where else ""
    s = spec["fatigue"]["initial_state"]
    total = s["MR"] + s["MA"] + s["MF"]
    if abs(total - 1.0) > 1e-9:
        raise InputError(f"{pre}fatigue.initial_state: MR + MA + MF must be 1, got {total:.12g}")
    t = spec["task"]
    heel, toe = t["support_heel_z_m"], t["support_toe_z_m"]
    if heel is not None and toe is not None and not heel < toe:
        raise InputError(f"{pre}task.support_heel_z_m must be < task.support_toe_z_m, got {heel} and {toe}")
    sol, extra = spec["solver"], [k for k in ("phases", "transition_s") if k in spec["solver"]]
    if extra and sol.get("strategy") != "switching":
        raise InputError(f'{pre}solver.{extra[0]}: needs [solver] strategy = "switching" (a single posture has one phase)')
    if sol.get("strategy") == "switching" and (sol["formulation"], sol.get("search", "global")) != ("converged", "global"):
        raise InputError(f'{pre}solver.strategy: "switching" needs formulation = "converged" and search = "global", '
                         f'got {sol["formulation"]!r} and {sol.get("search")!r}')
    if spec["model"]["urdf"] and is_scaled(spec):
        raise InputError(f"{pre}subject: scaling (stature, body mass) applies to the parameter set's own model, not to model.urdf;"
                         " remove [subject] or model.urdf")


@dataclass(frozen=True)
class Experiment:
    """A loaded experiment file.

    Attributes:
        name: ``name`` of the file (default: the file's stem).
        source: the file it was read from (None for :func:`~fatigue_posture.studies.load.experiment_from_dict`).
        base: the normalized base case (tables model, subject, task, fatigue, solver).
        sweep, uncertainty, max_load, timeline, lift: the normalized study tables, or None.
    """

    name: str
    description: str
    source: Path | None
    base: dict
    sweep: dict | None = None
    uncertainty: dict | None = None
    max_load: dict | None = None
    timeline: dict | None = None
    lift: dict | None = None

    def case_spec(self, overrides: Mapping[str, Any] | None = None, where: str = "") -> dict:
        """``base`` with the dotted-path ``overrides`` applied and checked (a new dict)."""
        return apply_overrides(self.base, overrides or {}, where)

    def task(self, overrides: Mapping[str, Any] | None = None) -> Task:
        """The :class:`~fatigue_posture.task.Task` of the base case (with overrides)."""
        return task_from_spec(self.case_spec(overrides))

    def study_table(self, name: str) -> dict:
        """The normalized ``[name]`` study table (InputError when the file has none)."""
        if getattr(self, name) is None:
            raise InputError(f"experiment {self.name} has no [{name}] table")
        return getattr(self, name)

    def to_dict(self) -> dict:
        """Every attribute, ``source`` as text (the content of ``experiment.json``)."""
        return {**{f.name: getattr(self, f.name) for f in fields(self)}, "source": str(self.source) if self.source else None}


def apply_overrides(base: Mapping, overrides: Mapping[str, Any], where: str = "") -> dict:
    """A copy of ``base`` with sweepable leaves replaced; each value type-checked."""
    spec = copy.deepcopy(dict(base))
    for path, value in overrides.items():
        loc = f"{where}.{path}" if where else path
        leaf = leaf_spec(path)
        if leaf is None:
            raise InputError(f"{loc}: not a parameter that can be varied; valid: {', '.join(SWEEPABLE)} (* = joint name)")
        parent, _, key = path.rpartition(".")
        try:
            node = get_path(spec, parent)
        except KeyError:
            node = None
        if not isinstance(node, dict) or key not in node:
            if path.startswith("fatigue.joints.") and key == "r" and isinstance(node, dict):
                raise InputError(f'{loc}: the rest multiplier r needs [fatigue] model = "3cc-r"')
            if path.startswith("fatigue.joints."):
                raise InputError(f"{loc}: {path.split('.')[2]} is not a modelled fatigue joint; "
                                 f"modelled: {', '.join(spec['fatigue']['joints'])}")
            if path.startswith("task.lower_body_reference_deg."):
                raise InputError(f"{loc}: no lower-body reference for {key}; set: {', '.join(spec['task']['lower_body_reference_deg'])}")
        node[key] = leaf.check(loc, value)
    check_case(spec, where)
    return spec


def solver_options(spec: Mapping) -> dict:
    """The keyword arguments of :func:`fatigue_posture.optimize.solve.solve` from a case's ``[solver]`` table."""
    sol = spec["solver"]
    return {"starts": sol["starts"], "seed": sol["seed"], "search": sol.get("search", "global"),
            "grid_points": sol.get("search_points", DEFAULT_SEARCH_POINTS)}


def strategy_options(spec: Mapping) -> dict | None:
    """The keyword arguments of :func:`fatigue_posture.optimize.strategy.solve_strategy` of a case (None: a single posture)."""
    s = spec["solver"]
    return {"phases": s["phases"], "transition_s": s["transition_s"], "search_points": s.get("search_points", DEFAULT_SEARCH_POINTS),
            "seed": s["seed"]} if s.get("strategy") == "switching" else None
