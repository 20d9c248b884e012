"""What the analyses share: the paper's task with a box and a wrist replaced, and a finite-number check."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError, shown
from ..limits import is_finite_number
from ..task import Task

__all__ = ["paper_task", "finite", "check_task", "fatigue_task", "point", "task_wrist"]


def finite(name: str, value: Any) -> float:
    """``value`` as a float, or an InputError naming ``name`` when it is not a finite number."""
    if not is_finite_number(value):
        raise InputError(f"{name} must be a finite number, got {shown(value)}")
    return float(value)


def wrist_pair(wrist: Any) -> tuple[float, float]:
    """``wrist`` as (z, y) in m, or an InputError saying what is wrong (not a pair, not finite); its range is the Task's check."""
    try:
        z, y = wrist
    except (TypeError, ValueError):
        raise InputError(f"wrist must be (z, y) in m, got {shown(wrist)}") from None
    return finite("wrist z", z), finite("wrist y", y)


def check_task(task: Any) -> None:
    """A ``task`` argument is None or a :class:`~fatigue_posture.task.Task` (InputError otherwise, naming what it got)."""
    if task is not None and not isinstance(task, Task):
        raise InputError(f"task must be a Task (fp.paper_task(...)), got {type(task).__name__} {shown(task)}")


def paper_task(box_mass_kg: float | None = None, wrist: Sequence[float] | None = None, *, urdf: str | Path | None = None,
               **overrides: Any) -> Task:
    """The paper's task (Section 5), with the box mass (kg), the wrist (z, y) in m and any :class:`Task` field replaced."""
    from ..optimize.session import session_for

    params = session_for(urdf).params
    if box_mass_kg is not None:
        overrides["box_mass_kg"] = finite("box_mass_kg", box_mass_kg)
    if wrist is not None:
        overrides["wrist_z_m"], overrides["wrist_y_m"] = wrist_pair(wrist)
    return Task.from_params(params, **overrides)  # checked as it is made


def fatigue_task(task: Task | None, fatigue_model: str | None, r: Any, r_rule: str | None, preset: str | None) -> Task:
    """``task`` (default: the paper's) with the fatigue model and parameters asked for (None: unchanged)."""
    check_task(task)
    return (task or paper_task()).with_fatigue(fatigue_model, r_rule, r, preset)


def point(z: float | None, y: float | None, default: Callable[[], Sequence[float]]) -> tuple[float, float] | None:
    """A (z, y) pair in m from two optional coordinates: None when neither is given, else the missing one from ``default()``."""
    if z is None and y is None:
        return None
    if z is not None and y is not None:
        return (z, y)
    dz, dy = default()
    return (dz if z is None else z, dy if y is None else y)


def task_wrist(task: Task | None, urdf: str | Path | None) -> Callable[[], tuple[float, float]]:
    """The default of :func:`point` for a wrist: the task's (the paper's when None), built only when asked."""
    return lambda: ((base := task or paper_task(urdf=urdf)).wrist_z_m, base.wrist_y_m)
