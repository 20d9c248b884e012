"""The ``[max_load]`` study of an experiment file: the heaviest box for each required time.

::

    [max_load]
    endurance_s = [30.0, 60.0, 120.0, 300.0]   # required endurance times, s
    bisection_check = false                    # also bisect with the endurance solver and report both
    starts = 1                                 # starting points per required time

The curve is computed with :func:`fatigue_posture.optimize.maxload.max_load_curve`
at the experiment's base task and wrist position.
"""

from __future__ import annotations

from collections.abc import Callable

from ..optimize.maxload import max_load_curve
from ..optimize.solve import MAX_STARTS
from ..results import MaxLoadResult
from .schema import Bool, Num, check_table, fail

__all__ = ["normalize_max_load", "run_max_load_study", "MAX_REQUIRED_TIMES"]

#: most required times in one study
MAX_REQUIRED_TIMES = 1000


def normalize_max_load(raw, exp) -> dict:
    """Validate a ``[max_load]`` table → {"endurance_s": [..], "bisection_check": bool, "starts": int}."""
    check_table("max_load", raw, ("endurance_s", "bisection_check", "starts"))
    if "endurance_s" not in raw:
        fail("max_load.endurance_s", "required: the required endurance time(s), s (a number or an array)")
    values = raw["endurance_s"] if isinstance(raw["endurance_s"], list) else [raw["endurance_s"]]
    if not values:
        fail("max_load.endurance_s", "must not be an empty array")
    if len(values) > MAX_REQUIRED_TIMES:
        fail("max_load.endurance_s", f"{len(values)} required times is too many (at most {MAX_REQUIRED_TIMES})")
    num = Num("s", gt=0.0)
    return {
        "endurance_s": [num.check(f"max_load.endurance_s[{i}]", v) for i, v in enumerate(values)],
        "bisection_check": Bool().check("max_load.bisection_check", raw.get("bisection_check", False)),
        "starts": Num(ge=1, le=MAX_STARTS, integer=True).check("max_load.starts", raw.get("starts", 1)),
    }


def run_max_load_study(exp, session, task, progress: Callable | None = None) -> list[MaxLoadResult]:
    """The ``[max_load]`` curve of an experiment (its base task and wrist) with a built session."""
    cfg = exp.max_load
    problem = session.max_load_problem(task.fatigue_joints, task.fatigue_model)
    return max_load_curve(
        session.model, session.statics, cfg["endurance_s"], task=task, problem=problem, starts=cfg["starts"],
        bisection_check=cfg["bisection_check"], progress=progress,
    )
