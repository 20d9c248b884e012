"""Reading experiment files (TOML) into :class:`~fatigue_posture.studies.spec.Experiment` records.

Every table and key is optional (the defaults are the paper's case; ``examples/reference.toml`` lists and explains every key): ``name``,
``description``, ``[model]``, ``[subject]``, ``[task]``, ``[fatigue]``, ``[solver]`` (:mod:`.spec`), and the studies ``[sweep]``
(:mod:`.sweep`), ``[uncertainty]`` (:mod:`.uncertainty`), ``[max_load]`` (:mod:`.maxload_study`), ``[timeline]`` (:mod:`.timeline_spec`) and
``[lift]`` (:mod:`.lift_study`). Unknown keys and wrong types raise :class:`~fatigue_posture.errors.InputError` with one line naming the key
by its table path and listing the valid keys or the expected type.
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any
from collections.abc import Callable, Mapping

from ..errors import InputError
from ..io import MAX_EXPERIMENT_BYTES, check_input_file
from .lift_study import normalize_lift
from .maxload_study import normalize_max_load
from .schema import Str, check_table
from .spec import TOP_KEYS, Experiment, base_parameters, normalize_case
from .sweep import normalize_sweep
from .timeline_spec import normalize_timeline
from .uncertainty import normalize_uncertainty

__all__ = ["load_experiment", "experiment_from_dict"]


def _revolute_joints(base: Mapping) -> list[str]:
    params = base_parameters(base)
    return [n for n in params.joint_names if params.joint(n).revolute]


#: the study tables of an experiment file, normalized in this order (the first error is the one reported)
_STUDY_TABLES: dict[str, Callable[[Any, Experiment], dict]] = {
    "sweep": normalize_sweep, "uncertainty": normalize_uncertainty, "max_load": normalize_max_load,
    "timeline": lambda raw, exp: normalize_timeline(raw, _revolute_joints(exp.base)), "lift": lambda raw, exp: normalize_lift(raw)}


def _normalize_experiment(raw: Mapping, base_dir: Path, source: Path | None, default_name: str) -> Experiment:
    check_table("", raw, TOP_KEYS, name="top level")
    name = Str().check("name", raw.get("name", default_name))
    description = Str().check("description", raw.get("description", ""))
    exp = Experiment(name=name, description=description, source=source, base=normalize_case(raw, base_dir))
    studies: dict[str, Any] = {key: normalize(raw[key], exp) for key, normalize in _STUDY_TABLES.items() if key in raw}
    return replace(exp, **studies)


def experiment_from_dict(raw: Mapping, base_dir: str | Path | None = None, name: str = "experiment") -> Experiment:
    """An :class:`Experiment` from a dict with the layout of an experiment file (relative paths against ``base_dir``, default cwd).

    ``name``: the default name when ``raw`` has none.
    """
    return _normalize_experiment(raw, Path(base_dir or Path.cwd()), None, name)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (TOML); InputError (one line): file not found, TOML syntax error, unknown key or wrong type."""
    path = Path(path)
    check_input_file(path, "experiment file", MAX_EXPERIMENT_BYTES)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"experiment file not found: {path}") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read experiment file {path}: {exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    try:
        return _normalize_experiment(raw, path.resolve().parent, path.resolve(), path.stem)
    except ValueError as exc:
        raise InputError(f"{path.name}: {exc}") from None
