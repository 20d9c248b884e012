"""Typed leaves and key checks of experiment files: one-line errors naming the key by its table path.

:data:`SWEEPABLE` lists the leaves a sweep (or the Monte Carlo study) may vary, with their types: every check
of a case's value goes through it (joint wildcards matched); leaves shared by other tables are declared here once.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any
from collections.abc import Callable, Mapping, Sequence

from ..fields import Bool, Choice, Num, Str, fail, type_name
from ..optimize.endurance import FORMULATIONS
from ..optimize.strategy_nlp import MAX_PHASES
from ..limits import MAX_MASS_KG, MAX_SEARCH_POINTS, MAX_STARTS, MAX_TRANSITION_S
from ..subject import BODY_MASS_RANGE_KG, STATURE_RANGE_M, STRENGTH_SCALINGS

__all__ = ["fail", "type_name", "Num", "Choice", "Str", "Bool", "Leaf", "MAX_WORKERS", "LENGTH", "ANGLE", "RATE", "FRACTION",
           "REST_MULTIPLIER", "WORKERS", "SEED", "SWEEPABLE", "leaf_spec", "leaf", "check_table", "check_each", "check_leaves",
           "check_values", "join", "get_path", "flatten"]

#: a typed leaf of an experiment file
Leaf = Num | Choice | Str | Bool

#: most local worker processes (each holds a model and its NLPs, ~160 MB)
MAX_WORKERS = 256

LENGTH = Num("m")
ANGLE = Num("deg")
RATE = Num("1/s", gt=0.0)
FRACTION = Num("fraction", ge=0.0, le=1.0)
#: the rest multiplier r of 3CC-r (``[fatigue] r``, ``[fatigue.joints.NAME] r``)
REST_MULTIPLIER = Num("", gt=0.0)
#: local worker processes of a study (``[sweep] workers``, ``[uncertainty] workers``)
WORKERS = Num(ge=1, le=MAX_WORKERS, integer=True)
#: a random seed (``[solver] seed``, ``[uncertainty] seed``)
SEED = Num("", ge=0, integer=True)

#: Leaves of a case that a sweep (or the Monte Carlo study) may vary; ``*`` is a joint name.
SWEEPABLE: Mapping[str, Num | Choice] = MappingProxyType({
    "subject.stature_m": Num("m", ge=STATURE_RANGE_M[0], le=STATURE_RANGE_M[1]),
    "subject.body_mass_kg": Num("kg", ge=BODY_MASS_RANGE_KG[0], le=BODY_MASS_RANGE_KG[1]), "subject.strength_scaling": Choice(STRENGTH_SCALINGS),
    "task.box_mass_kg": Num("kg", ge=0.0, le=MAX_MASS_KG), "task.box_depth_m": Num("m", ge=0.0, le=10.0),
    "task.box_height_m": Num("m", ge=0.0, le=10.0), "task.wrist_z_m": LENGTH, "task.wrist_y_m": LENGTH, "task.support_heel_z_m": LENGTH,
    "task.support_toe_z_m": LENGTH, "task.lower_body_reference_deg.*": ANGLE, "task.lower_body_half_range_deg": Num("deg", ge=0.0),
    "task.coupled_failure_tolerance": Num("", gt=0.0), "fatigue.L_D_per_s": RATE, "fatigue.L_R_per_s": RATE,
    "fatigue.initial_state.MR": FRACTION, "fatigue.initial_state.MA": FRACTION, "fatigue.initial_state.MF": FRACTION,
    "fatigue.joints.*.F_per_s": RATE, "fatigue.joints.*.R_per_s": RATE, "fatigue.joints.*.r": REST_MULTIPLIER,
    "solver.formulation": Choice(FORMULATIONS), "solver.starts": Num("", ge=0, le=MAX_STARTS, integer=True),
    "solver.search": Choice(("global", "local")), "solver.search_points": Num("", ge=8, le=MAX_SEARCH_POINTS, integer=True),
    "solver.seed": SEED,
    # the switching strategy ([solver] strategy = "switching" only; studies.spec)
    "solver.phases": Num("", ge=1, le=MAX_PHASES, integer=True), "solver.transition_s": Num("s", ge=0.0, le=MAX_TRANSITION_S),
})


def leaf_spec(path: str) -> Num | Choice | None:
    """The leaf type of a sweepable ``path`` (joint wildcards matched), or None."""
    if path in SWEEPABLE:
        return SWEEPABLE[path]
    parts = path.split(".")
    for pattern, spec in SWEEPABLE.items():
        pp = pattern.split(".")
        if len(pp) == len(parts) and all(a == "*" or a == b for a, b in zip(pp, parts)):
            return spec
    return None


def leaf(path: str) -> Num | Choice:
    """The leaf type of a sweepable ``path`` (a path of :data:`SWEEPABLE`; KeyError otherwise)."""
    spec = leaf_spec(path)
    if spec is None:
        raise KeyError(path)
    return spec


def check_table(where: str, value, valid: Sequence[str], name: str | None = None) -> dict:
    """``value`` must be a table whose keys are all in ``valid``."""
    label = name or where
    if not isinstance(value, dict):
        fail(where, f"must be a table with keys {', '.join(valid)}, got {type_name(value)}")
    for k in value:
        if k not in valid:
            fail(join(where, k), f"unknown key; valid keys in [{label}]: {', '.join(valid)}")
    return value


def check_each(where: str, value, valid: Sequence[str], leaves: Leaf | Mapping[str, Leaf] | None = None, name: str | None = None) -> dict:
    """``value`` as :func:`check_table` checks it, each given value checked by ``leaves[key]``, ``leaves``, else by its :func:`leaf`."""
    def spec(key: str) -> Leaf:
        return (leaves.get(key) if isinstance(leaves, Mapping) else leaves) or leaf(join(where, key))

    return {k: spec(k).check(join(where, k), v) for k, v in check_table(where, value, valid, name).items()}


def check_leaves(where: str, tab: Mapping, leaves: Mapping[str, tuple[Leaf, Any]]) -> dict:
    """Every key of ``leaves`` (key → (leaf, default)): ``tab``'s value checked, else the default (None: unchecked)."""
    out = {}
    for key, (spec, default) in leaves.items():
        v = tab.get(key, default)
        out[key] = None if v is None else spec.check(join(where, key), v)
    return out


def check_values(where: str, v: Any, spec: Leaf | None, what: str | None = None, *, empty: str | None = None, most: int | None = None,
                 noun: str = "values", scalar: bool = False) -> list:
    """``v`` must be a non-empty array (``scalar``: or one value) of ``what`` (default: values, each as ``spec`` describes; ``empty``: the
    whole error), at most ``most`` ``noun``, each checked by ``spec`` (None: unchecked)."""
    values = [v] if scalar and not isinstance(v, list) else v
    what = what or ("values, each " + spec.describe() if spec else "values")
    if not isinstance(values, list) or not values:
        fail(where, empty or f"must be a non-empty array of {what}, got {type_name(v)}")
    if most is not None and len(values) > most:
        fail(where, f"{len(values)} {noun} is too many (at most {most})")
    return list(values) if spec is None else [spec.check(f"{where}[{k}]", x) for k, x in enumerate(values)]


def join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def get_path(spec: Mapping, path: str):
    """The value at dotted ``path`` of a nested dict (KeyError if absent)."""
    node = spec
    for part in path.split("."):
        node = node[part]
    return node


def flatten(table: Mapping, prefix: str = "", is_leaf: Callable[[Any], bool] | None = None) -> dict:
    """Nested dict → {dotted path: leaf}; ``is_leaf`` stops the descent at special tables."""
    out = {}
    for k, v in table.items():
        p = join(prefix, k)
        if isinstance(v, dict) and not (is_leaf and is_leaf(v)):
            out.update(flatten(v, p, is_leaf))
        else:
            out[p] = v
    return out
