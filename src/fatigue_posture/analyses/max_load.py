"""The maximum acceptable load: the heaviest box (kg) held for a required time (``fatigue-posture max-load``).

Request: :class:`MaxLoadRequest`; run: :func:`run`; result: :class:`~fatigue_posture.results.MaxLoadResult`
(kind ``"max_load"``; a file may hold a list, one per required time).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ..errors import InputError, shown
from ..fields import Bool, Choice, Num, Str
from ..limits import MAX_STARTS, is_finite_number
from .base import Analysis, Progress, Request, declare, register
from .common import check_task, paper_task, point, task_wrist, wrist_pair
from .hold import WRIST_M

if TYPE_CHECKING:
    from ..results import MaxLoadResult
    from ..task import Task

__all__ = ["MaxLoadRequest", "run", "max_load", "ANALYSIS"]


@dataclass(frozen=True)
class MaxLoadRequest(Request):
    """The heaviest box held for ``required_endurance_s`` at the wrist (fields: API keywords, ``--options``, JSON keys)."""

    required_endurance_s: float = declare(Num("s", gt=0.0), help="required endurance time, s")
    wrist_z_m: float | None = declare(WRIST_M, None, "wrist forward of the ankle, m (default: the paper's)")
    wrist_y_m: float | None = declare(WRIST_M, None, "wrist height above the ankle, m (default: the paper's)")
    search: str = declare(Choice(("global", "local")), "global", "global: grid, then polish; local: multi-start only")
    starts: int = declare(Num("", ge=0, le=MAX_STARTS, integer=True), 0, "extra starting points")
    check: bool = declare(Bool(), False, "cross-check by bisection on the box mass with the endurance solver")
    urdf: str | None = declare(Str("a path to a URDF file"), None, "the human model (default: the bundled paper model)")
    task: Task | None = None


def run(request: MaxLoadRequest, session: Any = None, progress: Progress | None = None) -> MaxLoadResult:
    """The maximum load of ``request``."""
    r = request
    wrist = point(r.wrist_z_m, r.wrist_y_m, task_wrist(r.task, r.urdf))
    return max_load(r.required_endurance_s, wrist, task=r.task, starts=r.starts, check=r.check, urdf=r.urdf,  # type: ignore[return-value]
                    progress=progress, search=r.search)


def max_load(required_endurance_s: float | Sequence[float], wrist: Sequence[float] | None = None, *, task: Task | None = None, starts: int = 0,
             check: bool = False, urdf: str | Path | None = None, progress: Callable | None = None,
             search: str = "global") -> MaxLoadResult | list[MaxLoadResult]:
    """The heaviest box (kg) that can be held for ``required_endurance_s`` seconds (``fatigue-posture max-load``).

    A sequence of times gives a list (one built NLP, each answer warm-starting the next). ``search="global"``
    (default) scores every posture of the global grid by its largest mass and polishes the distinct best; ``starts``
    adds multi-start points (``search="local"``: only those, ≥ 1). ``check`` adds the bisection cross-check with
    the global endurance solver.
    """
    from ..optimize.maxload import max_load_curve
    from ..optimize.session import session_for

    session = session_for(urdf)
    check_task(task)
    task = task or paper_task(urdf=urdf)
    x = required_endurance_s  # one time, or many (a list, a tuple, a NumPy array)
    single = not isinstance(x, Iterable) or isinstance(x, (str, bytes)) or getattr(x, "ndim", 1) == 0
    given: list = [required_endurance_s] if single else list(cast("Iterable[float]", required_endurance_s))
    if not given:
        raise InputError("required_endurance_s needs at least one required time (s)")
    for t in given:
        if not (is_finite_number(t) and t > 0):
            raise InputError(f"required_endurance_s must be finite times > 0 s, got {shown(t)}")
    times = [float(t) for t in given]
    problem = session.max_load_problem(task.fatigue_joints, task.fatigue_model)
    pair = None if wrist is None else wrist_pair(wrist)
    out = max_load_curve(session.model, session.statics, times, pair, task=task, problem=problem, starts=starts,
                         bisection_check=check, progress=progress, search=search)
    return out[0] if single else out


ANALYSIS = register(Analysis("max_load", MaxLoadRequest, run, "fatigue_posture.results:MaxLoadResult",
                             "largest box mass (kg) that can be held for a required time, and the posture",
                             cli_handler="studies:cmd_max_load", many=True))
