"""Experiment files: one TOML file describes a model, a subject, a task, the
fatigue parameters, the solver options and, optionally, a sweep, a Monte Carlo
uncertainty study and a maximum-load study.

Layout (every table and key is optional; the defaults are the paper's case;
``examples/`` has annotated files)::

    name = "box-mass-sweep"            # used in messages and output names
    description = "..."

    [model]
    urdf = "my_model.urdf"             # default: the bundled model (relative paths: to this file)
    parameters = "my_parameters.toml"  # parameter file with the layout of data/paper_parameters.toml

    [subject]                          # default: the paper's subject
    stature_m = 1.80
    body_mass_kg = 90.0
    strength_scaling = "mass_stature"  # or "none"

    [task]
    box_mass_kg = 25.5
    wrist_z_m = 0.4
    wrist_y_m = 1.05
    support_heel_z_m = -0.05           # default: the (scaled) foot of the parameter set
    support_toe_z_m = 0.20
    lower_body_reference_deg = { hip = -0.974, knee = 4.183, ankle = -3.209 }
    lower_body_half_range_deg = 15.0
    coupled_failure_tolerance = 1e-5

    [fatigue]
    L_D_per_s = 10.0
    L_R_per_s = 10.0
    initial_state = { MR = 0.0, MA = 1.0, MF = 0.0 }
    modelled = ["spine", "shoulder", "elbow", "knee", "ankle", "hip"]   # optional
    [fatigue.joints.elbow]             # overrides Table 3; other joints (hip) are added
    F_per_s = 0.00912
    R_per_s = 0.00094

    [solver]
    formulation = "converged"          # or "paper"
    starts = 4                         # best of N deterministic local solves (as ``solve --starts``)
    seed = 0

    [sweep]        -> fatigue_posture.sweep       (grid or list of cases)
    [uncertainty]  -> fatigue_posture.uncertainty (Monte Carlo over F and R)
    [max_load]     -> fatigue_posture.maxload     (largest box for required endurance times)

The file is read into an :class:`Experiment`: ``base`` is the normalized case
(a plain, JSON-able dict with the key names above, every default filled in,
paths absolute); every case (the base case, each sweep case and each
Monte Carlo sample) is solved from ``[solver] starts`` deterministic starting
points (default :data:`DEFAULT_STARTS` = 4, the ``solve --starts`` default)
and keeps the best converged one: the best of N local solves, not a
certified global optimum. A sweep case is ``base`` with some leaves replaced
(:meth:`Experiment.case_spec`). Unknown keys and wrong types raise
``ValueError`` with one line naming the key by its table path and listing the
valid keys or the expected type.

Subject scaling (:func:`scale_parameters`)
------------------------------------------
A subject of stature H and body mass M is the paper's subject (H₀ = 1.763 m,
M₀ = 83.727 kg, the sum of Table 2's segment masses) scaled uniformly with
s_L = H/H₀ and s_M = M/M₀:

* every length (segment lengths = DH link lengths a, DH offsets d, segment
  COMs, the foot points: ankle, ball, heel, toe) × s_L;
* every segment mass × s_M;
* every segment inertia × s_M·s_L²;
* joint strengths (Table 5 torque limits of the anatomical joints) × s_M·s_L
  (``strength_scaling = "mass_stature"``, the default) or unchanged (``"none"``).

Lengths as fixed fractions of stature, masses as fixed fractions of body mass
and radii of gyration as fixed fractions of segment length (hence inertia ∝
M·H²) is the premise of the proportional anthropometric tables (Drillis &
Contini 1966; Dempster 1955), as compiled in Winter, *Biomechanics and Motor
Control of Human Movement*, 4th ed., 2009, Table 4.1 and Fig. 4.1. Scaling
joint moments with body mass × height is the dimensionless normalization of
Hof (1996), "Scaling gait data to body size", *Gait & Posture* 4:222–223.
With both, the body's own gravity torques and the strengths scale alike, so a
scaled subject holding a box of s_M times the mass at s_L times the wrist
position has exactly the paper subject's target loads and endurance (tested).
This is a similarity model: it keeps the GEBOD proportions of the paper's
subject and does not model how proportions or strength change with body size
or composition. Joint limits (angles), the lower-body ranges and the 3CC
parameters are not scaled; the global translation limits (±5 m) are kept.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping, Sequence

from .params import PaperParameters, load_parameters
from .results import atomic_write_text

__all__ = [
    "Experiment",
    "load_experiment",
    "experiment_from_dict",
    "run_experiment",
    "run_experiment_cli",
    "default_out_dir",
    "ExperimentOutcome",
    "apply_overrides",
    "is_scaled",
    "scale_parameters",
    "scale_factors",
    "parameters_for",
    "model_for",
    "task_from_spec",
    "case_id",
    "get_path",
    "set_path",
    "SWEEPABLE",
    "DEFAULT_STRENGTH_SCALING",
    "DEFAULT_STARTS",
]

DEFAULT_STRENGTH_SCALING = "mass_stature"
#: default ``[solver] starts``: like ``fatigue-posture solve --starts``; one start can stop at a local optimum
DEFAULT_STARTS = 4
STRENGTH_SCALINGS = ("mass_stature", "none")
_GLOBAL_JOINTS = ("global_forward", "global_up", "global_rotation")
_FORMULATIONS = ("converged", "paper")
_ID_LENGTH = 16


# --------------------------------------------------------------------------- errors and leaf types
def _fail(where: str, text: str):
    raise ValueError(f"{where}: {text}")


def _type_name(v) -> str:
    if isinstance(v, bool):
        return f"boolean {str(v).lower()}"
    if isinstance(v, str):
        return f"string {v!r}"
    if isinstance(v, (int, float)):
        return f"number {v!r}"
    if isinstance(v, dict):
        return "table"
    if isinstance(v, list):
        return "array"
    return type(v).__name__


@dataclass(frozen=True)
class _Num:
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        rng = f" {' and '.join(parts)}" if parts else ""
        unit = f" ({self.unit})" if self.unit else ""
        return f"{kind}{rng}{unit}"

    def check(self, where: str, v):
        ok_type = isinstance(v, int) if self.integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type:
            _fail(where, f"must be {self.describe()}, got {_type_name(v)}")
        v = int(v) if self.integer else float(v)
        if not math.isfinite(v):
            _fail(where, f"must be {self.describe()}, got {v}")
        if (self.gt is not None and not v > self.gt) or (self.ge is not None and not v >= self.ge) or (
            self.le is not None and not v <= self.le
        ):
            _fail(where, f"must be {self.describe()}, got {v!r}")
        return v


@dataclass(frozen=True)
class _Choice:
    choices: tuple[str, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(f'"{c}"' for c in self.choices)

    def check(self, where: str, v):
        if not isinstance(v, str) or v not in self.choices:
            _fail(where, f"must be {self.describe()}, got {_type_name(v)}")
        return v


@dataclass(frozen=True)
class _Str:
    what: str = "a string"

    def describe(self) -> str:
        return self.what

    def check(self, where: str, v):
        if not isinstance(v, str):
            _fail(where, f"must be {self.what}, got {_type_name(v)}")
        return v


@dataclass(frozen=True)
class _Bool:
    def describe(self) -> str:
        return "true or false"

    def check(self, where: str, v):
        if not isinstance(v, bool):
            _fail(where, f"must be true or false, got {_type_name(v)}")
        return v


_LENGTH = _Num("m")
_RATE = _Num("1/s", gt=0.0)
_FRACTION = _Num("fraction", ge=0.0, le=1.0)

#: Leaves of a case that a sweep (or the Monte Carlo study) may vary; ``*`` is a joint name.
SWEEPABLE: Mapping[str, object] = MappingProxyType(
    {
        "subject.stature_m": _Num("m", gt=0.0),
        "subject.body_mass_kg": _Num("kg", gt=0.0),
        "subject.strength_scaling": _Choice(STRENGTH_SCALINGS),
        "task.box_mass_kg": _Num("kg", ge=0.0),
        "task.wrist_z_m": _LENGTH,
        "task.wrist_y_m": _LENGTH,
        "task.support_heel_z_m": _LENGTH,
        "task.support_toe_z_m": _LENGTH,
        "task.lower_body_reference_deg.*": _Num("deg"),
        "task.lower_body_half_range_deg": _Num("deg", ge=0.0),
        "task.coupled_failure_tolerance": _Num("", gt=0.0),
        "fatigue.L_D_per_s": _RATE,
        "fatigue.L_R_per_s": _RATE,
        "fatigue.initial_state.MR": _FRACTION,
        "fatigue.initial_state.MA": _FRACTION,
        "fatigue.initial_state.MF": _FRACTION,
        "fatigue.joints.*.F_per_s": _RATE,
        "fatigue.joints.*.R_per_s": _RATE,
        "solver.formulation": _Choice(_FORMULATIONS),
        "solver.starts": _Num("", ge=1, integer=True),
        "solver.seed": _Num("", ge=0, integer=True),
    }
)

_TOP_KEYS = ("name", "description", "model", "subject", "task", "fatigue", "solver", "sweep", "uncertainty", "max_load")


def _leaf_spec(path: str):
    """The leaf type of a sweepable ``path`` (joint wildcards matched), or None."""
    if path in SWEEPABLE:
        return SWEEPABLE[path]
    parts = path.split(".")
    for pattern, spec in SWEEPABLE.items():
        pp = pattern.split(".")
        if len(pp) == len(parts) and all(a == "*" or a == b for a, b in zip(pp, parts)):
            return spec
    return None


def _check_table(where: str, value, valid: Sequence[str], name: str | None = None) -> dict:
    """``value`` must be a table whose keys are all in ``valid``."""
    label = name or where
    if not isinstance(value, dict):
        _fail(where, f"must be a table with keys {', '.join(valid)}, got {_type_name(value)}")
    for k in value:
        if k not in valid:
            _fail(f"{where}.{k}" if where else k, f"unknown key; valid keys in [{label}]: {', '.join(valid)}")
    return value


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


# --------------------------------------------------------------------------- paths in a spec
def get_path(spec: Mapping, path: str):
    """The value at dotted ``path`` of a nested dict (KeyError if absent)."""
    node = spec
    for part in path.split("."):
        node = node[part]
    return node


def set_path(spec: dict, path: str, value) -> None:
    """Set the value at dotted ``path`` (intermediate tables must exist)."""
    parts = path.split(".")
    node = spec
    for part in parts[:-1]:
        node = node[part]
    node[parts[-1]] = value


def flatten(table: Mapping, prefix: str = "", is_leaf: Callable[[Any], bool] | None = None) -> dict:
    """Nested dict → {dotted path: leaf}; ``is_leaf`` stops the descent at special tables."""
    out = {}
    for k, v in table.items():
        p = _join(prefix, k)
        if isinstance(v, dict) and not (is_leaf and is_leaf(v)):
            out.update(flatten(v, p, is_leaf))
        else:
            out[p] = v
    return out


# --------------------------------------------------------------------------- subject scaling
def scale_factors(params: PaperParameters, stature_m: float | None, body_mass_kg: float | None, strength_scaling: str = DEFAULT_STRENGTH_SCALING) -> dict:
    """Scale factors of a subject relative to ``params`` (see the module docstring).

    Returns:
        {"length": s_L, "mass": s_M, "inertia": s_M s_L², "strength": s_M s_L or 1}.
    """
    if strength_scaling not in STRENGTH_SCALINGS:
        raise ValueError(f"strength_scaling must be one of {', '.join(STRENGTH_SCALINGS)}, got {strength_scaling!r}")
    s_l = 1.0 if stature_m is None else float(stature_m) / params.stature
    s_m = 1.0 if body_mass_kg is None else float(body_mass_kg) / params.segment_mass_total
    if not (s_l > 0 and s_m > 0 and math.isfinite(s_l) and math.isfinite(s_m)):
        raise ValueError(f"stature and body mass must be positive finite numbers, got {stature_m}, {body_mass_kg}")
    strength = s_m * s_l if strength_scaling == "mass_stature" else 1.0
    return {"length": s_l, "mass": s_m, "inertia": s_m * s_l * s_l, "strength": strength}


def scale_parameters(
    params: PaperParameters | None = None,
    stature_m: float | None = None,
    body_mass_kg: float | None = None,
    strength_scaling: str = DEFAULT_STRENGTH_SCALING,
) -> PaperParameters:
    """A parameter set for a subject of ``stature_m`` and ``body_mass_kg`` (uniform scaling).

    Lengths ∝ stature, masses ∝ body mass, inertias ∝ mass·length², strengths
    ∝ mass·stature (or unchanged); the rule and its sources are in the module
    docstring. ``body_mass_kg`` is the total segment mass (the URDF's mass);
    the reference is the sum of the segments of ``params`` (83.727 kg for the
    paper's). Export the matching URDF with
    :func:`fatigue_posture.urdf.write_urdf`.

    Args:
        params: the reference set (default: the paper's).
        stature_m: m (default: the reference's, no length scaling).
        body_mass_kg: kg (default: the reference's, no mass scaling).
        strength_scaling: ``"mass_stature"`` (Hof 1996) or ``"none"``.
    """
    params = params or load_parameters()
    f = scale_factors(params, stature_m, body_mass_kg, strength_scaling)
    s_l, s_m, s_i, s_t = f["length"], f["mass"], f["inertia"], f["strength"]
    if s_l == 1.0 and s_m == 1.0 and s_t == 1.0:
        return params
    segments = {
        name: replace(
            seg,
            length=seg.length * s_l,
            mass=seg.mass * s_m,
            com_dh=tuple(c * s_l for c in seg.com_dh),
            inertia_dh=tuple(i * s_i for i in seg.inertia_dh),
        )
        for name, seg in params.segments.items()
    }
    joints = []
    for j in params.joints:
        anatomical = j.name not in _GLOBAL_JOINTS
        joints.append(
            replace(
                j,
                dh_a=j.dh_a * s_l,
                dh_d=j.dh_d * s_l,
                torque_lower=j.torque_lower * (s_t if anatomical else 1.0),
                torque_upper=j.torque_upper * (s_t if anatomical else 1.0),
            )
        )
    foot = replace(
        params.foot,
        ankle_z=params.foot.ankle_z * s_l,
        ball_z=params.foot.ball_z * s_l,
        heel_z=params.foot.heel_z * s_l,
        toe_z=params.foot.toe_z * s_l,
    )
    return replace(
        params,
        stature=params.stature * s_l,
        body_mass_stated=params.segment_mass_total * s_m,
        joints=tuple(joints),
        segments=MappingProxyType(segments),
        foot=foot,
        source_file=(
            f"{params.source_file} scaled to stature {params.stature * s_l:.4f} m, body mass "
            f"{params.segment_mass_total * s_m:.3f} kg (strength: {strength_scaling})"
        ),
    )


def _file_sha256(path: str) -> str:
    st = os.stat(path)
    return _file_sha256_cached(str(path), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=64)
def _file_sha256_cached(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def parameters_for(spec: Mapping) -> PaperParameters:
    """The (scaled) parameter set of a case spec."""
    base = load_parameters(spec["model"]["parameters"]) if spec["model"]["parameters"] else load_parameters()
    sub = spec["subject"]
    return scale_parameters(base, sub["stature_m"], sub["body_mass_kg"], sub["strength_scaling"])


def is_scaled(spec: Mapping) -> bool:
    """True when the case's subject differs from its parameter set's."""
    base = load_parameters(spec["model"]["parameters"]) if spec["model"]["parameters"] else load_parameters()
    f = scale_factors(base, spec["subject"]["stature_m"], spec["subject"]["body_mass_kg"], spec["subject"]["strength_scaling"])
    return not (f["length"] == 1.0 and f["mass"] == 1.0 and f["strength"] == 1.0)


def model_key(spec: Mapping) -> str:
    """A string naming the model of a case (URDF and subject): cases with equal keys share a model."""
    payload = {"model": spec["model"], "subject": spec["subject"]}
    return json.dumps(payload, sort_keys=True)


def _scaled_urdf_cache(params: PaperParameters, key: str) -> Path:
    """Export the scaled URDF once per machine into a cache directory (atomic write)."""
    from .urdf import urdf_string

    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    folder = Path(tempfile.gettempdir()) / "fatigue-posture-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"subject_{digest}.urdf"
    text = urdf_string(params)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        atomic_write_text(path, text)
    return path


def model_for(spec: Mapping):
    """Load the :class:`~fatigue_posture.model.HumanModel` of a case spec.

    A scaled subject gets its URDF exported from the scaled parameter set (to
    a per-machine cache); a custom ``model.urdf`` is loaded with the
    (unscaled) parameter set.
    """
    from .model import load_model

    params = parameters_for(spec)
    urdf = spec["model"]["urdf"]
    if is_scaled(spec):
        if urdf:
            raise ValueError("subject: scaling applies to the parameter set's own model; with model.urdf give no [subject] (or the URDF's subject)")
        urdf = _scaled_urdf_cache(params, model_key(spec))
    return load_model(urdf or None, params)


def task_from_spec(spec: Mapping, params: PaperParameters | None = None):
    """The :class:`~fatigue_posture.problem.Task` of a case spec (``params``: its parameter set)."""
    from .problem import Task

    params = params or parameters_for(spec)
    t, f = spec["task"], spec["fatigue"]
    heel = params.foot.heel_z if t["support_heel_z_m"] is None else t["support_heel_z_m"]
    toe = params.foot.toe_z if t["support_toe_z_m"] is None else t["support_toe_z_m"]
    s = f["initial_state"]
    return Task(
        box_mass=float(t["box_mass_kg"]),
        wrist_z=float(t["wrist_z_m"]),
        wrist_y=float(t["wrist_y_m"]),
        fatigue={j: (float(v["F_per_s"]), float(v["R_per_s"])) for j, v in f["joints"].items()},
        L_D=float(f["L_D_per_s"]),
        L_R=float(f["L_R_per_s"]),
        initial_state=(float(s["MR"]), float(s["MA"]), float(s["MF"])),
        lower_body_reference={k: math.radians(v) for k, v in t["lower_body_reference_deg"].items()},
        lower_body_half_range=math.radians(t["lower_body_half_range_deg"]),
        support=(float(heel), float(toe)),
        coupled_failure_tolerance=float(t["coupled_failure_tolerance"]),
    )


def case_id(spec: Mapping) -> str:
    """Stable id of a case: a hash of its resolved inputs (files by content, not by path)."""
    payload = copy.deepcopy(dict(spec))
    for key in ("urdf", "parameters"):
        p = payload["model"][key]
        payload["model"][key] = f"sha256:{_file_sha256(p)}" if p else None
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:_ID_LENGTH]


# --------------------------------------------------------------------------- normalization
def _defaults(params: PaperParameters) -> dict:
    """The paper's case as a normalized spec."""
    t = params.task
    return {
        "model": {"urdf": None, "parameters": None},
        "subject": {
            "stature_m": params.stature,
            "body_mass_kg": params.segment_mass_total,
            "strength_scaling": DEFAULT_STRENGTH_SCALING,
        },
        "task": {
            "box_mass_kg": t.box_mass,
            "wrist_z_m": t.wrist_z,
            "wrist_y_m": t.wrist_y,
            "support_heel_z_m": None,
            "support_toe_z_m": None,
            "lower_body_reference_deg": {k: round(math.degrees(v), 12) for k, v in t.lower_body_reference.items()},
            "lower_body_half_range_deg": round(math.degrees(t.lower_body_half_range), 12),
            "coupled_failure_tolerance": t.coupled_failure_tolerance,
        },
        "fatigue": {
            "L_D_per_s": params.fatigue.L_D,
            "L_R_per_s": params.fatigue.L_R,
            "initial_state": {"MR": t.initial_MR, "MA": t.initial_MA, "MF": t.initial_MF},
            "joints": {j: {"F_per_s": v.F, "R_per_s": v.R} for j, v in params.fatigue.joints.items()},
        },
        "solver": {"formulation": "converged", "starts": DEFAULT_STARTS, "seed": 0},
    }


def _resolve_file(where: str, value, base_dir: Path) -> str:
    _Str("a file path (string)").check(where, value)
    p = Path(value).expanduser()
    if not p.is_absolute():
        p = base_dir / p
    if not p.is_file():
        _fail(where, f"file not found: {p}")
    return str(p.resolve())


def _normalize_case(raw: Mapping, base_dir: Path) -> dict:
    """Model, subject, task, fatigue and solver tables of a file → normalized base spec."""
    model_raw = _check_table("model", raw.get("model", {}), ("urdf", "parameters"))
    parameters = _resolve_file("model.parameters", model_raw["parameters"], base_dir) if "parameters" in model_raw else None
    try:
        params = load_parameters(parameters) if parameters else load_parameters()
    except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError) as exc:
        _fail("model.parameters", f"not a valid parameter file ({type(exc).__name__}: {exc})")
    spec = _defaults(params)
    spec["model"]["parameters"] = parameters
    if "urdf" in model_raw:
        spec["model"]["urdf"] = _resolve_file("model.urdf", model_raw["urdf"], base_dir)
    joint_names = [n for n in params.joint_names if n not in _GLOBAL_JOINTS]

    sub = _check_table("subject", raw.get("subject", {}), ("stature_m", "body_mass_kg", "strength_scaling"))
    for k, v in sub.items():
        spec["subject"][k] = _leaf_spec(f"subject.{k}").check(f"subject.{k}", v)

    task_keys = tuple(spec["task"])
    task = _check_table("task", raw.get("task", {}), task_keys)
    for k, v in task.items():
        where = f"task.{k}"
        if k == "lower_body_reference_deg":
            _check_table(where, v, joint_names)
            spec["task"][k] = {j: _Num("deg").check(f"{where}.{j}", x) for j, x in v.items()}
        else:
            spec["task"][k] = _leaf_spec(where).check(where, v)

    fat = _check_table("fatigue", raw.get("fatigue", {}), ("L_D_per_s", "L_R_per_s", "initial_state", "joints", "modelled"))
    for k in ("L_D_per_s", "L_R_per_s"):
        if k in fat:
            spec["fatigue"][k] = _RATE.check(f"fatigue.{k}", fat[k])
    if "initial_state" in fat:
        st = _check_table("fatigue.initial_state", fat["initial_state"], ("MR", "MA", "MF"))
        missing = [k for k in ("MR", "MA", "MF") if k not in st]
        if missing:
            _fail("fatigue.initial_state", f"give all of MR, MA, MF (missing {', '.join(missing)})")
        spec["fatigue"]["initial_state"] = {k: _FRACTION.check(f"fatigue.initial_state.{k}", st[k]) for k in ("MR", "MA", "MF")}
    table3 = spec["fatigue"]["joints"]
    joints = dict(table3)
    if "joints" in fat:
        _check_table("fatigue.joints", fat["joints"], joint_names)
        for j, v in fat["joints"].items():
            where = f"fatigue.joints.{j}"
            _check_table(where, v, ("F_per_s", "R_per_s"))
            entry = dict(table3.get(j, {}))
            for k, x in v.items():
                entry[k] = _RATE.check(f"{where}.{k}", x)
            missing = [k for k in ("F_per_s", "R_per_s") if k not in entry]
            if missing:
                _fail(where, f"{j} has no Table 3 parameters: give {' and '.join(missing)} (1/s)")
            joints[j] = entry
    if "modelled" in fat:
        where = "fatigue.modelled"
        names = fat["modelled"]
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            _fail(where, f"must be a non-empty array of joint names ({', '.join(joint_names)})")
        for n in names:
            if n not in joint_names:
                _fail(where, f"unknown joint {n!r}; valid: {', '.join(joint_names)}")
            if n not in joints:
                _fail(where, f"{n} has no fatigue parameters: add [fatigue.joints.{n}] with F_per_s and R_per_s")
        if len(set(names)) != len(names):
            _fail(where, "joint names must not repeat")
        joints = {n: joints[n] for n in names}
    spec["fatigue"]["joints"] = joints

    sol = _check_table("solver", raw.get("solver", {}), tuple(spec["solver"]))
    for k, v in sol.items():
        spec["solver"][k] = _leaf_spec(f"solver.{k}").check(f"solver.{k}", v)
    check_case(spec, "")
    return spec


def check_case(spec: Mapping, where: str = "") -> None:
    """Cross-field checks of a normalized case (one-line ValueError naming the keys)."""
    pre = f"{where}: " if where else ""
    s = spec["fatigue"]["initial_state"]
    total = s["MR"] + s["MA"] + s["MF"]
    if abs(total - 1.0) > 1e-9:
        raise ValueError(f"{pre}fatigue.initial_state: MR + MA + MF must be 1, got {total:.12g}")
    t = spec["task"]
    if t["support_heel_z_m"] is not None and t["support_toe_z_m"] is not None and not t["support_heel_z_m"] < t["support_toe_z_m"]:
        raise ValueError(f"{pre}task.support_heel_z_m must be < task.support_toe_z_m, got {t['support_heel_z_m']} and {t['support_toe_z_m']}")
    if spec["model"]["urdf"] and is_scaled(spec):
        raise ValueError(
            f"{pre}subject: scaling (stature, body mass) applies to the parameter set's own model, not to model.urdf;"
            " remove [subject] or model.urdf"
        )


# --------------------------------------------------------------------------- the experiment
@dataclass(frozen=True)
class Experiment:
    """A loaded experiment file.

    Attributes:
        name: ``name`` of the file (default: the file's stem).
        description: free text.
        source: the file it was read from (None for :func:`experiment_from_dict`).
        base: the normalized base case (tables model, subject, task, fatigue, solver).
        sweep: the normalized ``[sweep]`` table, or None.
        uncertainty: the normalized ``[uncertainty]`` table, or None.
        max_load: the normalized ``[max_load]`` table, or None.
    """

    name: str
    description: str
    source: Path | None
    base: dict
    sweep: dict | None = None
    uncertainty: dict | None = None
    max_load: dict | None = None

    def case_spec(self, overrides: Mapping[str, Any] | None = None, where: str = "") -> dict:
        """``base`` with the dotted-path ``overrides`` applied and checked (a new dict)."""
        return apply_overrides(self.base, overrides or {}, where)

    def task(self, overrides: Mapping[str, Any] | None = None):
        """The :class:`~fatigue_posture.problem.Task` of the base case (with overrides)."""
        return task_from_spec(self.case_spec(overrides))

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "source": str(self.source) if self.source else None,
            "base": self.base,
            "sweep": self.sweep,
            "uncertainty": self.uncertainty,
            "max_load": self.max_load,
        }


def apply_overrides(base: Mapping, overrides: Mapping[str, Any], where: str = "") -> dict:
    """A copy of ``base`` with sweepable leaves replaced; each value type-checked."""
    spec = copy.deepcopy(dict(base))
    for path, value in overrides.items():
        loc = f"{where}.{path}" if where else path
        leaf = _leaf_spec(path)
        if leaf is None:
            raise ValueError(f"{loc}: not a parameter that can be varied; valid: {', '.join(SWEEPABLE)} (* = joint name)")
        parent, _, key = path.rpartition(".")
        try:
            node = get_path(spec, parent)
        except KeyError:
            node = None
        if not isinstance(node, dict) or key not in node:
            if path.startswith("fatigue.joints."):
                raise ValueError(f"{loc}: {path.split('.')[2]} is not a modelled fatigue joint; modelled: {', '.join(spec['fatigue']['joints'])}")
            if path.startswith("task.lower_body_reference_deg."):
                raise ValueError(f"{loc}: no lower-body reference for {key}; set: {', '.join(spec['task']['lower_body_reference_deg'])}")
        node[key] = leaf.check(loc, value)
    check_case(spec, where)
    return spec


def _normalize_experiment(raw: Mapping, base_dir: Path, source: Path | None, default_name: str) -> Experiment:
    _check_table("", raw, _TOP_KEYS, name="top level")
    name = _Str().check("name", raw.get("name", default_name))
    description = _Str().check("description", raw.get("description", ""))
    base = _normalize_case(raw, base_dir)
    exp = Experiment(name=name, description=description, source=source, base=base)
    sweep = uncertainty = max_load = None
    if "sweep" in raw:
        from .sweep import normalize_sweep

        sweep = normalize_sweep(raw["sweep"], exp)
    if "uncertainty" in raw:
        from .uncertainty import normalize_uncertainty

        uncertainty = normalize_uncertainty(raw["uncertainty"], exp)
    if "max_load" in raw:
        from .maxload import normalize_max_load

        max_load = normalize_max_load(raw["max_load"], exp)
    return replace(exp, sweep=sweep, uncertainty=uncertainty, max_load=max_load)


def experiment_from_dict(raw: Mapping, base_dir: str | Path | None = None, name: str = "experiment") -> Experiment:
    """An :class:`Experiment` from a dict with the layout of an experiment file.

    Args:
        raw: the parsed TOML (or an equivalent dict).
        base_dir: directory relative paths are resolved against (default: cwd).
        name: default name when ``raw`` has none.
    """
    return _normalize_experiment(raw, Path(base_dir or Path.cwd()), None, name)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (TOML).

    Raises:
        ValueError: one line: file not found, TOML syntax error, unknown key
            (named with its table path, with the valid keys) or wrong type.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"experiment file not found: {path}") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read experiment file {path}: {exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    try:
        return _normalize_experiment(raw, path.resolve().parent, path.resolve(), path.stem)
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from None


# --------------------------------------------------------------------------- running
@dataclass
class ExperimentOutcome:
    """What :func:`run_experiment` did.

    Attributes:
        out_dir: output directory.
        files: name → path of every file written.
        summary: the content of ``summary.json``.
        ok: True when every study gave an answer (see :func:`run_experiment`).
    """

    out_dir: Path
    files: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    ok: bool = True


def _write_json(path: Path, payload) -> Path:
    """Write JSON atomically (:func:`fatigue_posture.results.atomic_write_text`); inf as "inf"."""
    from .results import _encode

    return atomic_write_text(path, json.dumps(_encode(payload), indent=2, sort_keys=False) + "\n")


def run_experiment(
    exp: Experiment,
    out_dir: str | Path,
    *,
    scheduler=None,
    workers: int | None = None,
    progress: bool | Callable | None = True,
    plots: bool = True,
) -> ExperimentOutcome:
    """Run every study of an experiment and write its outputs into ``out_dir``.

    Always: ``experiment.json`` (the normalized input), the base case's
    ``result.json`` and, for a scaled subject, ``subject.urdf`` and
    ``subject_parameters.json``. Then, when the file has them, the sweep
    (``sweep.csv`` [+ ``.parquet``] and a plot), the Monte Carlo study
    (``uncertainty.csv``, ``uncertainty_summary.json``, a histogram) and the
    maximum-load study (``max_load.json``, a plot). ``summary.json`` lists
    the key numbers. Sweeps and Monte Carlo studies resume: cases already in
    their table are not recomputed.

    Args:
        exp: from :func:`load_experiment`.
        out_dir: output directory (created).
        scheduler: Dask scheduler address (or a ``distributed.Client``) for
            the sweep and Monte Carlo cases; default: local processes (the
            sweep: the file's ``sweep.scheduler``). An address is connected
            to and checked (a worker that can import fatigue_posture) before
            anything is solved or written.
        workers: local worker processes (default: the file's, else all
            cores; 1 = serial in this process).
        progress: True for a progress line on stderr, a callable
            ``progress(done, total, row)``, or False/None.
        plots: write the PNG plots.

    Returns:
        An :class:`ExperimentOutcome`; ``ok`` is False when the base case
        failed and there is no other study, when every sweep case failed, or
        when the maximum-load study gave no answer.

    Raises:
        ValueError: bad input, e.g. an unreachable scheduler (nothing written then).
        RuntimeError: a sweep's workers or cluster failed mid-run (finished
            cases stay in their table; run again to resume).
    """
    from . import sweep

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output directory {out} exists and is not a directory")
    opened: dict = {}  # address → the client connected here (closed at the end)

    def connected(s):
        if not isinstance(s, str):
            return s  # None or a distributed.Client
        if s not in opened:
            opened[s] = sweep.connect_scheduler(s)[0]
        return opened[s]

    try:
        # connect (and fail on a bad address) before the base solve and before any file is written
        if scheduler is not None:
            scheduler = connected(scheduler)
        sweep_scheduler = scheduler
        if exp.sweep is not None and sweep_scheduler is None:
            sweep_scheduler = connected(exp.sweep["scheduler"])
        return _run_studies(exp, out, sweep_scheduler, scheduler, workers, progress, plots)
    finally:
        for client in opened.values():
            client.close()


def _run_studies(exp, out: Path, sweep_scheduler, scheduler, workers, progress, plots) -> ExperimentOutcome:
    from . import maxload, sweep, uncertainty
    from .problem import build_problem
    from .solve import solve
    from .statics import build_statics

    out.mkdir(parents=True, exist_ok=True)
    outcome = ExperimentOutcome(out_dir=out)
    outcome.files["experiment"] = _write_json(out / "experiment.json", exp.to_dict())
    spec = exp.base
    params = parameters_for(spec)
    summary: dict = {"name": exp.name, "source": str(exp.source) if exp.source else None}
    if is_scaled(spec):
        from .urdf import write_urdf

        outcome.files["subject_urdf"] = write_urdf(out / "subject.urdf", params)
        base_params = load_parameters(spec["model"]["parameters"]) if spec["model"]["parameters"] else load_parameters()
        factors = scale_factors(base_params, spec["subject"]["stature_m"], spec["subject"]["body_mass_kg"], spec["subject"]["strength_scaling"])
        outcome.files["subject_parameters"] = _write_json(
            out / "subject_parameters.json",
            {
                "subject": spec["subject"],
                "factors": factors,
                "segments": {n: {"length_m": s.length, "mass_kg": s.mass, "com_dh_m": list(s.com_dh), "inertia_dh_kg_m2": list(s.inertia_dh)} for n, s in params.segments.items()},
                "torque_limits": {j.name: [j.torque_lower, j.torque_upper] for j in params.joints},
                "foot": {"ankle_z_m": params.foot.ankle_z, "ball_z_m": params.foot.ball_z, "heel_z_m": params.foot.heel_z, "toe_z_m": params.foot.toe_z},
            },
        )
    model = model_for(spec)
    statics = build_statics(model)
    problem = build_problem(model, statics, spec["solver"]["formulation"], fatigue_joints=tuple(spec["fatigue"]["joints"]))
    task = task_from_spec(spec, params)
    result = solve(problem, model, statics, task, starts=spec["solver"]["starts"], seed=spec["solver"]["seed"])
    outcome.files["result"] = result.save(out / "result.json")
    summary["base_case"] = {
        "success": result.success,
        "message": result.message,
        "endurance_time_s": result.endurance_time_s,
        "resimulated_endurance_time_s": result.resimulated_endurance_time_s,
        "failing_joint": result.failing_joint,
        "co_failing_joints": result.co_failing_joints,
    }
    studies = 0
    ok = True
    if exp.sweep is not None:
        studies += 1
        res = sweep.run_sweep(exp, out, scheduler=sweep_scheduler, workers=workers, progress=progress)
        outcome.files.update({f"sweep_{k}": v for k, v in res.files.items()})
        summary["sweep"] = res.summary()
        if plots:
            from . import study_plots

            try:
                outcome.files.update(study_plots.plot_sweep(res.rows, exp.sweep, out, stem="sweep"))
            except ValueError as exc:  # e.g. nothing plottable
                summary["sweep"]["plot"] = f"no plot: {exc}"
        if res.total and res.succeeded == 0:
            ok = False
    if exp.uncertainty is not None:
        studies += 1
        mc = uncertainty.run_uncertainty(
            exp,
            out,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            nominal_endurance_s=result.resimulated_endurance_time_s if result.success else None,
        )
        outcome.files.update(mc.files)
        summary["uncertainty"] = mc.summary
        if plots and mc.endurance_s:
            from . import study_plots

            outcome.files["uncertainty_plot"] = study_plots.plot_endurance_histogram(mc, out / "uncertainty_histogram.png")
        if mc.summary.get("succeeded", 0) == 0:
            ok = False
    if exp.max_load is not None:
        studies += 1
        ml = maxload.run_max_load_study(exp, model, statics, task)
        outcome.files["max_load"] = _write_json(out / "max_load.json", [r.to_json_dict() for r in ml])
        summary["max_load"] = [
            {"required_endurance_s": r.required_endurance_s, "mass_kg": r.mass_kg, "success": r.success, "resimulated_endurance_s": r.resimulated_endurance_s, "message": r.message}
            for r in ml
        ]
        if plots and any(r.success for r in ml):
            from . import study_plots

            outcome.files["max_load_plot"] = study_plots.plot_max_load_curve(ml, out / "max_load.png")
        if not all(r.success for r in ml):
            ok = False
    if studies == 0 and not result.success:
        ok = False
    summary["ok"] = ok
    outcome.summary = summary
    outcome.ok = ok
    outcome.files["summary"] = _write_json(out / "summary.json", summary)
    return outcome


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def default_out_dir(path: str | Path) -> Path:
    """Default output directory of ``fatigue-posture run FILE``: ``results/<file stem>`` in the cwd."""
    return Path.cwd() / "results" / Path(path).stem


def run_experiment_cli(
    path: str | Path,
    out_dir: str | Path | None = None,
    progress: bool = True,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    plots: bool = True,
    stream=None,
) -> int:
    """``fatigue-posture run EXPERIMENT.toml [--out DIR] [--scheduler ADDRESS] [--workers N]``.

    Prints a short summary to ``stream`` (stdout) and errors as one line on
    stderr (no traceback). Returns the exit code: 0 done; 1 ran but no valid
    answer (see :func:`run_experiment`), or the sweep's workers / Dask cluster
    failed mid-run (finished cases are kept; rerun to resume); 2 bad input
    (the file, an option, an unreachable or unusable Dask scheduler, checked
    before anything is solved or written); 130 interrupted (Ctrl-C; rerun to
    resume).
    """
    stream = stream or sys.stdout
    try:
        exp = load_experiment(path)
        if workers is not None and workers < 1:
            raise ValueError(f"--workers must be >= 1, got {workers}")
        out = Path(out_dir) if out_dir is not None else default_out_dir(path)
        t0 = time.perf_counter()
        outcome = run_experiment(exp, out, scheduler=scheduler, workers=workers, progress=progress, plots=plots)
    except (ValueError, OSError) as exc:
        print(f"fatigue-posture: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # broken worker pool, lost Dask cluster: the run started, results so far are kept
        print(f"fatigue-posture: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fatigue-posture: interrupted; finished cases are in the results table, run again to resume", file=sys.stderr)
        return 130
    s = outcome.summary
    base = s["base_case"]
    print(f"experiment {exp.name}: base case: {base['message']}", file=stream)
    if "sweep" in s:
        w = s["sweep"]
        print(
            f"sweep: {w['total']} cases ({w['computed']} computed, {w['skipped']} already done), {w['succeeded']} succeeded,"
            f" {w['failed']} failed (no feasible posture found, or not converged); table {w['table']}",
            file=stream,
        )
    if "uncertainty" in s:
        u = s["uncertainty"]
        pct = ", ".join(f"P{k}={v:.2f}" for k, v in u.get("percentiles_s", {}).items())
        print(f"uncertainty: {u['samples']} samples, {u['succeeded']} succeeded; endurance {pct} s", file=stream)
        co = ", ".join(f"{j} {100 * f:.1f} %" for j, f in u.get("co_failing_fraction", {}).items())
        if co:
            print(f"uncertainty: share of the failing samples in which each joint is among the co-failing joints: {co}", file=stream)
    if "max_load" in s:
        for r in s["max_load"]:
            mark = "" if r["success"] else f" (FAILED: {r['message']})"
            print(f"max load for {r['required_endurance_s']:g} s: {r['mass_kg']:.3f} kg{mark}", file=stream)
    print(f"wrote {outcome.out_dir} in {time.perf_counter() - t0:.1f} s", file=stream)
    if not outcome.ok:
        print(f"fatigue-posture: experiment {exp.name}: some studies gave no valid answer (see {outcome.out_dir / 'summary.json'})", file=sys.stderr)
        return 1
    return 0
