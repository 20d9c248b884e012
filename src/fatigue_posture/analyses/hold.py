"""The hold: the posture that holds the box longest, and how long (paper Section 4; ``fatigue-posture solve``).

Request: :class:`HoldRequest`; run: :func:`run`; result: :class:`~fatigue_posture.results.SolveResult`
(kind ``"hold"``). :func:`solve` is the Python API's ``fp.solve`` (``strategy="switching"`` hands over to
:mod:`.strategy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, overload

from ..errors import InputError, shown
from ..fields import Choice, Num, Str
from ..limits import DEFAULT_SEARCH_POINTS, MAX_CONTROL_POINTS, MAX_GRID_POINTS, MAX_MASS_KG, MAX_SEARCH_POINTS, MAX_STARTS, is_finite_number
from .base import Analysis, Progress, Request, declare, register
from .common import check_task, finite, paper_task, point, task_wrist, wrist_pair

if TYPE_CHECKING:
    from ..results import SolveResult
    from ..results.strategy import StrategyResult
    from ..task import Task

__all__ = ["HoldRequest", "run", "solve", "strategy_options", "ANALYSIS", "BOX_MASS_KG", "WRIST_M", "SEARCH_POINTS"]

#: the box mass, kg: one declaration for every analysis that holds a box
BOX_MASS_KG = Num("kg", ge=0.0, le=MAX_MASS_KG)
#: a wrist coordinate, m (z forward, y up, from the ankle)
WRIST_M = Num("m")
SEARCH_POINTS = Num("", ge=8, le=MAX_SEARCH_POINTS, integer=True)


@dataclass(frozen=True)
class HoldRequest(Request):
    """One box held still until the first joint fails (fields: API keywords, ``--options``, JSON keys)."""

    box_mass_kg: float | None = declare(BOX_MASS_KG, None, "box mass, kg (default: the paper's)")
    wrist_z_m: float | None = declare(WRIST_M, None, "wrist forward of the ankle, m (default: the paper's)")
    wrist_y_m: float | None = declare(WRIST_M, None, "wrist height above the ankle, m (default: the paper's)")
    formulation: str = declare(Choice(("converged", "paper")), "converged",
                               "converged: exact 3CC reduction; paper: B-spline collocation as in the paper")
    search: str = declare(Choice(("global", "local")), "global", "global: grid, then polish; local: multi-start only")
    search_points: int = declare(SEARCH_POINTS, DEFAULT_SEARCH_POINTS, "postures of the global search grid")
    candidates: int | None = declare(Num("", ge=1, le=MAX_STARTS, integer=True), None, "distinct grid candidates polished (default 3)")
    starts: int | None = declare(Num("", ge=0, le=MAX_STARTS, integer=True), None,
                                 "extra deterministic starting points (default 0; with search local the only ones, default 4)")
    seed: int = declare(Num("", ge=0, integer=True), 0, "seed of the extra starting points")
    grid_points: int | None = declare(Num("", ge=4, le=MAX_GRID_POINTS, integer=True), None, "paper formulation: collocation points")
    control_points: int | None = declare(Num("", ge=6, le=MAX_CONTROL_POINTS, integer=True), None,
                                         "paper formulation: B-spline control points")
    urdf: str | None = declare(Str("a path to a URDF file"), None, "the human model (default: the bundled paper model)")
    #: Python only (not a file key): a whole task instead, and extra postures to polish
    task: Task | None = None
    seeds: tuple = ()

    def solve_kwargs(self) -> dict[str, Any]:
        """The keywords of :func:`solve` (the wrist as one (z, y) pair)."""
        kw = {k: v for k, v in self.to_dict().items() if k not in ("wrist_z_m", "wrist_y_m")}
        kw["wrist"] = point(self.wrist_z_m, self.wrist_y_m, task_wrist(self.task, self.urdf))
        return {**{k: v for k, v in kw.items() if v is not None}, "task": self.task, "seeds": self.seeds}


def run(request: HoldRequest, session: Any = None, progress: Progress | None = None) -> SolveResult:
    """The optimal posture and endurance of ``request`` (the session is the request's model's)."""
    return solve(**request.solve_kwargs(), progress=progress)


@overload
def solve(box_mass_kg: float | None = ..., wrist: Sequence[float] | None = ..., *, strategy: Literal["single"] = ...,
          **kwargs: Any) -> SolveResult: ...
@overload
def solve(box_mass_kg: float | None = ..., wrist: Sequence[float] | None = ..., *, strategy: Literal["switching"],
          **kwargs: Any) -> StrategyResult: ...
@overload
def solve(box_mass_kg: float | None = ..., wrist: Sequence[float] | None = ..., *, strategy: str = ...,
          **kwargs: Any) -> SolveResult | StrategyResult: ...


def solve(box_mass_kg: float | None = None, wrist: Sequence[float] | None = None, *, task: Task | None = None,  # type: ignore[misc]
          formulation: str = "converged", starts: int | None = None, seed: int = 0, urdf: str | Path | None = None,
          grid_points: int | None = None, control_points: int | None = None, progress: Progress | None = None,
          search: str = "global", search_points: int = DEFAULT_SEARCH_POINTS, candidates: int | None = None,
          seeds: Sequence[Sequence[float]] = (), strategy: str = "single", phases: int | None = None,
          transition_s: float = 0.0) -> SolveResult | StrategyResult:
    """The posture that holds the box longest, and how long (``fatigue-posture solve``).

    With ``strategy="switching"``, ``phases`` postures are held in turn (:mod:`.strategy`): the single-posture
    optimum is solved first and is the switching strategy's reference (its gain) and start.

    Args:
        box_mass_kg: box mass, kg (default: the paper's 25.5 kg).
        wrist: wrist (z, y), m (default: the paper's (0.4, 1.05)).
        task: a whole :class:`Task` instead (box_mass_kg and wrist then replace its fields).
        formulation: ``"converged"`` (default) or ``"paper"``; this and the next arguments are the fields of :class:`HoldRequest`
            (meaning, range and default in its declarations).
        starts: deterministic local starts added to the candidates.
        seed: seed of the random starts.
        urdf: the human model (default: the bundled paper model).
        grid_points: the paper formulation's collocation points.
        control_points: the paper formulation's B-spline control points.
        search: ``"global"`` (default) or ``"local"``.
        search_points: about how many postures the global search's grid has.
        candidates: distinct grid candidates polished at most.
        progress: called after each polish with (k, polishes, summary); switching: after each run of its NLP.
        seeds: extra postures (configuration order) to polish.
        strategy: ``"single"`` (one posture held until failure; default) or ``"switching"`` (needs
            ``formulation="converged"`` and ``search="global"``).
        phases: switching only: K postures, 1 … 12 (default 2); :class:`~.strategy.StrategyRequest`.
        transition_s: switching only: every switch's duration, 0 … 60 s (default 0: instantaneous).

    Returns:
        A :class:`SolveResult`; with ``strategy="switching"`` a :class:`~fatigue_posture.results.strategy.StrategyResult`
        (``success``, ``phases``, ``endurance_s``, ``single_posture_endurance_s``, ``gain_s``).

    Raises:
        InputError: a bad value (the message lists what is valid), or ``phases`` / ``transition_s`` without switching.
    """

    from ..optimize.polish import DEFAULT_CANDIDATES
    from ..optimize.session import session_for
    from ..optimize.solve import solve as solve_problem

    candidates = DEFAULT_CANDIDATES if candidates is None else candidates
    phases, transition_s = strategy_options(strategy, phases, transition_s, formulation, search)
    session = session_for(urdf)
    task = _task_of(task, box_mass_kg, wrist, urdf)
    problem = session.endurance_problem(formulation, task.fatigue_joints, task.fatigue_model, grid_points, control_points)
    single = solve_problem(problem, session.model, session.statics, task, starts=starts, seed=seed, progress=progress,
                           search=search, grid_points=search_points, candidates=candidates,
                           seeds=_seeds(seeds, session.model.joint_names))
    if strategy == "single":
        return single
    from ..optimize.strategy import solve_strategy

    assert phases is not None  # strategy_options gives K for "switching"
    return solve_strategy(session, task, phases, transition_s=transition_s, search_points=search_points, seed=seed,
                          single=single, progress=progress)


def _task_of(task: Task | None, box_mass_kg: float | None, wrist: Sequence[float] | None, urdf: str | Path | None) -> Task:
    """The task to solve: the paper's, or ``task``, with the box mass (kg) and the wrist (z, y) in m replaced."""
    check_task(task)
    if task is None:
        return paper_task(box_mass_kg, wrist, urdf=urdf)
    overrides: dict[str, Any] = {} if box_mass_kg is None else {"box_mass_kg": finite("box_mass_kg", box_mass_kg)}
    if wrist is not None:
        overrides["wrist_z_m"], overrides["wrist_y_m"] = wrist_pair(wrist)
    return replace(task, **overrides)


def _seeds(seeds: Any, names: Sequence[str]) -> list:
    """``seeds`` as arrays of one finite value per joint (configuration order ``names``); InputError naming the bad one."""
    import numpy as np

    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence):
        raise InputError(f"seeds must be a list of postures ({len(names)} values each: {' '.join(names)}), got {shown(seeds)}")
    for k, q in enumerate(seeds):
        if isinstance(q, (str, bytes)) or not isinstance(q, Sequence | np.ndarray) or len(q) != len(names) or not all(
                is_finite_number(v) for v in q):
            raise InputError(f"seeds[{k}] must be {len(names)} finite numbers ({' '.join(names)}: m, rad), got {shown(q)}")
    return [np.asarray(q, float) for q in seeds]


def strategy_options(strategy: Any, phases: int | None, transition_s: float, formulation: str, search: str) -> tuple[int | None, float]:
    """``solve``'s strategy arguments, checked: ``(phases, transition_s)`` (K defaults to 2 for "switching")."""
    from ..optimize.strategy_nlp import check_strategy_args
    from ..results.strategy import STRATEGIES

    if not isinstance(strategy, str) or strategy not in STRATEGIES:
        raise InputError(f"strategy must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    if strategy == "single":
        given = [n for n, v in (("phases", phases), ("transition_s", transition_s)) if (v is not None if n == "phases" else v != 0)]
        if given:
            raise InputError(f"{' and '.join(given)} appl{'y' if len(given) > 1 else 'ies'} to strategy='switching' only"
                             " (strategy='single' holds one posture)")
        return None, 0.0
    if formulation != "converged":
        raise InputError(f"strategy='switching' needs formulation='converged' (exact 3CC across the switches), got {formulation!r}")
    if search != "global":
        raise InputError(f"strategy='switching' needs search='global' (its postures come from the global grid), got {search!r}")
    return check_strategy_args(2 if phases is None else phases, transition_s)


def load(data: Any, source: str) -> SolveResult:
    """A hold result file, checked; its formulation must be one the solver knows."""
    from ..optimize.endurance import FORMULATIONS
    from ..results import SolveResult

    return SolveResult.from_json_dict(data, source=source, formulations=FORMULATIONS)


ANALYSIS = register(Analysis("hold", HoldRequest, run, "fatigue_posture.results:SolveResult",
                             "optimal posture and endurance time of a box-carrying task", command="solve", cli_handler="hold:cmd_solve",
                             api_name="solve", route="solve", loader=load))
