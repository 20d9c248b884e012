"""Typed leaves and key checks of experiment files: one-line errors naming the key by its table path.

* :class:`Num`, :class:`Choice`, :class:`Str`, :class:`Bool` check one value
  (``check(where, value)``) and describe what is valid;
* :func:`check_table` checks a table's keys; :func:`fail` raises the one-line
  :class:`~fatigue_posture.errors.InputError`;
* :data:`SWEEPABLE` lists the leaves a sweep (or the Monte Carlo study) may
  vary, with their types; :func:`leaf_spec` matches joint wildcards;
* :func:`get_path` and :func:`flatten` address nested tables by dotted paths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any
from collections.abc import Callable, Mapping, Sequence

from ..errors import InputError
from ..optimize.endurance import FORMULATIONS
from ..optimize.strategy_nlp import MAX_PHASES
from ..limits import MAX_MASS_KG, MAX_SEARCH_POINTS, MAX_STARTS, MAX_TRANSITION_S
from ..subject import STRENGTH_SCALINGS

__all__ = [
    "fail",
    "type_name",
    "Num",
    "Choice",
    "Str",
    "Bool",
    "LENGTH",
    "RATE",
    "FRACTION",
    "SWEEPABLE",
    "leaf_spec",
    "check_table",
    "join",
    "get_path",
    "flatten",
]


def fail(where: str, text: str):
    raise InputError(f"{where}: {text}")


def type_name(v) -> str:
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


def _bound(x: float) -> str:
    """A limit as text: whole numbers in full (100000, not 1e+05)."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e16 else f"{x:g}"


@dataclass(frozen=True)
class Num:
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    le: float | None = None
    integer: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        parts = []
        if self.gt is not None:
            parts.append(f"> {_bound(self.gt)}")
        if self.ge is not None:
            parts.append(f">= {_bound(self.ge)}")
        if self.le is not None:
            parts.append(f"<= {_bound(self.le)}")
        rng = f" {' and '.join(parts)}" if parts else ""
        unit = f" ({self.unit})" if self.unit else ""
        return f"{kind}{rng}{unit}"

    def check(self, where: str, v):
        ok_type = isinstance(v, int) if self.integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type:
            fail(where, f"must be {self.describe()}, got {type_name(v)}")
        v = int(v) if self.integer else float(v)
        if not math.isfinite(v):
            fail(where, f"must be {self.describe()}, got {v}")
        if (self.gt is not None and not v > self.gt) or (self.ge is not None and not v >= self.ge) or (
            self.le is not None and not v <= self.le
        ):
            fail(where, f"must be {self.describe()}, got {v!r}")
        return v


@dataclass(frozen=True)
class Choice:
    choices: tuple[str, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(f'"{c}"' for c in self.choices)

    def check(self, where: str, v):
        if not isinstance(v, str) or v not in self.choices:
            fail(where, f"must be {self.describe()}, got {type_name(v)}")
        return v


@dataclass(frozen=True)
class Str:
    what: str = "a string"

    def describe(self) -> str:
        return self.what

    def check(self, where: str, v):
        if not isinstance(v, str):
            fail(where, f"must be {self.what}, got {type_name(v)}")
        return v


@dataclass(frozen=True)
class Bool:
    def describe(self) -> str:
        return "true or false"

    def check(self, where: str, v):
        if not isinstance(v, bool):
            fail(where, f"must be true or false, got {type_name(v)}")
        return v


LENGTH = Num("m")
RATE = Num("1/s", gt=0.0)
FRACTION = Num("fraction", ge=0.0, le=1.0)

#: Leaves of a case that a sweep (or the Monte Carlo study) may vary; ``*`` is a joint name.
SWEEPABLE: Mapping[str, object] = MappingProxyType(
    {
        "subject.stature_m": Num("m", gt=0.0),
        "subject.body_mass_kg": Num("kg", gt=0.0),
        "subject.strength_scaling": Choice(STRENGTH_SCALINGS),
        "task.box_mass_kg": Num("kg", ge=0.0, le=MAX_MASS_KG),
        "task.box_depth_m": Num("m", ge=0.0, le=10.0),
        "task.box_height_m": Num("m", ge=0.0, le=10.0),
        "task.wrist_z_m": LENGTH,
        "task.wrist_y_m": LENGTH,
        "task.support_heel_z_m": LENGTH,
        "task.support_toe_z_m": LENGTH,
        "task.lower_body_reference_deg.*": Num("deg"),
        "task.lower_body_half_range_deg": Num("deg", ge=0.0),
        "task.coupled_failure_tolerance": Num("", gt=0.0),
        "fatigue.L_D_per_s": RATE,
        "fatigue.L_R_per_s": RATE,
        "fatigue.initial_state.MR": FRACTION,
        "fatigue.initial_state.MA": FRACTION,
        "fatigue.initial_state.MF": FRACTION,
        "fatigue.joints.*.F_per_s": RATE,
        "fatigue.joints.*.R_per_s": RATE,
        "fatigue.joints.*.r": Num("", gt=0.0),
        "solver.formulation": Choice(FORMULATIONS),
        "solver.starts": Num("", ge=0, le=MAX_STARTS, integer=True),
        "solver.search": Choice(("global", "local")),
        "solver.search_points": Num("", ge=8, le=MAX_SEARCH_POINTS, integer=True),
        "solver.seed": Num("", ge=0, integer=True),
        # the switching strategy ([solver] strategy = "switching" only; studies.spec)
        "solver.phases": Num("", ge=1, le=MAX_PHASES, integer=True),
        "solver.transition_s": Num("s", ge=0.0, le=MAX_TRANSITION_S),
    }
)

def leaf_spec(path: str):
    """The leaf type of a sweepable ``path`` (joint wildcards matched), or None."""
    if path in SWEEPABLE:
        return SWEEPABLE[path]
    parts = path.split(".")
    for pattern, spec in SWEEPABLE.items():
        pp = pattern.split(".")
        if len(pp) == len(parts) and all(a == "*" or a == b for a, b in zip(pp, parts)):
            return spec
    return None


def check_table(where: str, value, valid: Sequence[str], name: str | None = None) -> dict:
    """``value`` must be a table whose keys are all in ``valid``."""
    label = name or where
    if not isinstance(value, dict):
        fail(where, f"must be a table with keys {', '.join(valid)}, got {type_name(value)}")
    for k in value:
        if k not in valid:
            fail(f"{where}.{k}" if where else k, f"unknown key; valid keys in [{label}]: {', '.join(valid)}")
    return value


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
