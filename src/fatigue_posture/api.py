"""The Python API: the command line's operations as functions with the command line's defaults.

::

    import fatigue_posture as fp
    r = fp.solve(box_mass_kg=20, wrist=(0.4, 1.0))     # SolveResult; r.success says whether it is an answer
    s = fp.solve(strategy="switching", phases=3)       # StrategyResult: 3 postures in turn, and the gain
    fp.plot_fatigue(r)                                 # a matplotlib Figure
    fp.show(r)                                         # the 3D viewer inline in a notebook
    m = fp.max_load(60)                                # heaviest box held for 60 s at the paper's wrist
    fp.simulate("elbow", 0.8).endurance_time_s         # one joint, exact 3CC
    fp.run_experiment("examples/box_mass_sweep.toml", out="results/sweep")

The model, its statics and the NLPs are built once per process and reused
(:func:`fatigue_posture.optimize.session.session_for`), so repeated calls
cost a solve, not a build. Bad input raises
:class:`~fatigue_posture.errors.InputError` (a ``ValueError``) with the
command line's one-line message; a run without an answer returns a result
whose ``success`` is False and whose ``message`` says why.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING
from collections.abc import Callable, Sequence

import numpy as np

from .errors import InputError
from .limits import DEFAULT_SEARCH_POINTS
from .optimize.polish import DEFAULT_CANDIDATES
from .optimize.session import session_for
from .results import MaxLoadResult, SolveResult
from .task import Task

if TYPE_CHECKING:
    from .results.strategy import StrategyResult

__all__ = ["paper_task", "solve", "max_load", "simulate", "simulate_timeline", "schedule", "work_rest", "run_experiment",
           "load_experiment", "load_result", "show", "lift", "constant_load_run"]


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def paper_task(box_mass_kg: float | None = None, wrist: Sequence[float] | None = None, *, urdf=None, **overrides) -> Task:
    """The paper's task (Section 5), with the box mass (kg), the wrist (z, y) in m and any :class:`Task` field replaced."""
    params = session_for(urdf).params
    if box_mass_kg is not None:
        overrides["box_mass"] = _finite("box_mass_kg", box_mass_kg)
    if wrist is not None:
        try:
            z, y = wrist
        except (TypeError, ValueError):
            raise InputError(f"wrist must be (z, y) in m, got {wrist!r}") from None
        overrides["wrist_z"], overrides["wrist_y"] = _finite("wrist z", z), _finite("wrist y", y)
    task = Task.from_params(params, **overrides)
    task.validate()
    return task


def solve(
    box_mass_kg: float | None = None,
    wrist: Sequence[float] | None = None,
    *,
    task: Task | None = None,
    formulation: str = "converged",
    starts: int | None = None,
    seed: int = 0,
    urdf: str | Path | None = None,
    grid_points: int | None = None,
    control_points: int | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    search: str = "global",
    search_points: int = DEFAULT_SEARCH_POINTS,
    candidates: int = DEFAULT_CANDIDATES,
    seeds: Sequence[Sequence[float]] = (),
    strategy: str = "single",
    phases: int | None = None,
    transition_s: float = 0.0,
) -> SolveResult | StrategyResult:
    """The posture that holds the box longest, and how long (``fatigue-posture solve``).

    With ``strategy="switching"``, the hold is split into ``phases`` postures held
    in turn (``solve --strategy switching``): the single-posture optimum is solved
    first, as above, and is the switching strategy's reference (its gain) and start.

    Args:
        box_mass_kg: box mass, kg (default: the paper's 25.5).
        wrist: (z, y) wrist position, m (default: the paper's (0.4, 1.05)).
        task: a whole :class:`Task` instead (box_mass_kg and wrist then replace its fields).
        formulation: ``"converged"`` (exact, default) or ``"paper"`` (B-spline collocation).
        starts: extra deterministic starting points besides the global search
            (default 0); with ``search="local"`` the only ones (≥ 1, default 4). seed: their seed.
        urdf: the human model (default: the bundled paper model).
        grid_points, control_points: the paper formulation's discretization.
        progress: called after each polish with (k, polishes, summary); with ``strategy="switching"``
            then after each run of the switching NLP with (k, runs, summary).
        search: ``"global"`` (grid over the held postures, then polish of the
            distinct candidates; default) or ``"local"`` (multi-start only).
        search_points: postures of the global grid (about; default 4000).
        candidates: distinct grid candidates polished (default 3).
        seeds: extra postures (configuration order) to polish.
        strategy: ``"single"`` (one posture held until failure; default) or ``"switching"``
            (``phases`` postures in turn, :func:`fatigue_posture.optimize.strategy.solve_strategy`;
            needs ``formulation="converged"`` and ``search="global"``).
        phases: switching only: K, the number of postures held in turn, 1 …
            :data:`~fatigue_posture.limits.MAX_PHASES` (12; default 2).
        transition_s: switching only: duration of every switch between two postures, s, 0 … :data:`~fatigue_posture.limits.MAX_TRANSITION_S` (60)
            (default 0: instantaneous switches).

    Returns:
        A :class:`SolveResult`; with ``strategy="switching"`` a
        :class:`~fatigue_posture.results.strategy.StrategyResult` (``success``, ``phases``,
        ``endurance_time_s``, ``single_posture_endurance_s``, ``gain_s``).

    Raises:
        InputError: a bad value, e.g. an unknown ``strategy`` (the message lists the valid
            ones), or ``phases`` / ``transition_s`` without ``strategy="switching"``.
    """
    from .optimize.solve import solve as solve_problem

    phases, transition_s = _strategy_options(strategy, phases, transition_s, formulation, search)
    session = session_for(urdf)
    if task is None:
        task = paper_task(box_mass_kg, wrist, urdf=urdf)
    else:
        overrides = {}
        if box_mass_kg is not None:
            overrides["box_mass"] = _finite("box_mass_kg", box_mass_kg)
        if wrist is not None:
            overrides["wrist_z"], overrides["wrist_y"] = (_finite("wrist", v) for v in wrist)
        task = replace(task, **overrides)
    problem = session.endurance_problem(formulation, task.fatigue_joints, task.fatigue_model, grid_points, control_points)
    single = solve_problem(problem, session.model, session.statics, task, starts=starts, seed=seed, progress=progress,
                           search=search, grid_points=search_points, candidates=candidates,
                           seeds=[np.asarray(q, float) for q in seeds])
    if strategy == "single":
        return single
    from .optimize.strategy import solve_strategy

    return solve_strategy(session, task, phases, transition_s=transition_s, search_points=search_points, seed=seed,
                          single=single, progress=progress)


def _strategy_options(strategy, phases, transition_s, formulation, search) -> tuple[int | None, float]:
    """``solve``'s strategy arguments, checked: ``(phases, transition_s)`` (K defaults to 2 for "switching")."""
    from .optimize.strategy_nlp import check_strategy_args
    from .results.strategy import STRATEGIES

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


def max_load(
    endurance_s: float | Sequence[float],
    wrist: Sequence[float] | None = None,
    *,
    task: Task | None = None,
    starts: int = 0,
    check: bool = False,
    urdf: str | Path | None = None,
    progress: Callable | None = None,
    search: str = "global",
) -> MaxLoadResult | list[MaxLoadResult]:
    """The heaviest box (kg) that can be held for ``endurance_s`` seconds (``fatigue-posture max-load``).

    A sequence of times gives a list (one built NLP, each answer warm-starting
    the next). ``search="global"`` (default) scores every posture of the
    global grid by its largest mass and polishes the distinct best;
    ``starts`` adds multi-start points (``search="local"``: only those, ≥ 1).
    ``check`` adds the bisection cross-check with the global endurance solver.
    """
    from .optimize.maxload import max_load_curve

    session = session_for(urdf)
    task = task or paper_task(urdf=urdf)
    times = [endurance_s] if isinstance(endurance_s, (int, float)) else list(endurance_s)
    if not times:
        raise InputError("endurance_s needs at least one required time (s)")
    problem = session.max_load_problem(task.fatigue_joints, task.fatigue_model)
    out = max_load_curve(session.model, session.statics, times, wrist, task=task, problem=problem, starts=starts,
                         bisection_check=check, progress=progress, search=search)
    return out[0] if isinstance(endurance_s, (int, float)) else out


def simulate(joint: str, target_load: float, *, initial="active", task: Task | None = None):
    """Exact 3CC solution of one joint under a constant target load (``fatigue-posture simulate``).

    Args:
        joint: a fatigue joint of the task (default task: the paper's Table 3 joints).
        target_load: fraction of strength in (0, 1].
        initial: ``"active"`` (the paper's M_A(0) = 1), ``"rest"`` or (M_R, M_A, M_F).
        task: its fatigue model and parameters (default: the paper's).

    Returns:
        A :class:`~fatigue_posture.fatigue.exact.ConstantLoadResult`
        (``endurance_time_s``, ``holds_forever``, ``sample(t)``, ``dense()``).
    """
    from .fatigue.three_compartment import initial_state, validate_target_load

    task = task or paper_task()
    tl = validate_target_load(target_load)
    state = initial_state(initial, session_for().params)
    return task.model.simulate_constant_load(tl, task.joint_params(joint), state)


def constant_load_run(joint: str, target_load: float, *, initial="active", task: Task | None = None, samples: int = 1001,
                      t_end_s: float | None = None):
    """One joint under a constant load, exact 3CC, as the CLI's ``simulate --json`` writes it.

    Args:
        joint, target_load, initial, task: as in :func:`simulate`.
        samples: points of the sampled curves (plus every switch time).
        t_end_s: end of the samples, s (default: the endurance time; the curves then continue past the failure).

    Returns:
        ``(simulation, trajectory, record)``: the :class:`~fatigue_posture.fatigue.exact.ConstantLoadResult`,
        its sampled :class:`~fatigue_posture.fatigue.exact.Trajectory`, and the JSON record (``joint``,
        ``target_load``, ``initial``, ``model``, ``r_rule``, ``r``, ``endurance_time_s``, ``holds_forever``,
        ``t`` (s), ``MR``, ``MA``, ``MF`` (fractions), ``units``).
    """
    from .fatigue.three_compartment import initial_state, validate_target_load

    task = task or paper_task()
    tl = validate_target_load(target_load)
    jp = task.joint_params(joint)
    sim = task.model.simulate_constant_load(tl, jp, initial_state(initial, session_for().params))
    traj = sim.dense(samples, t_end_s, continue_past_failure=t_end_s is not None)
    record = {
        "joint": joint,
        "target_load": tl,
        "initial": initial,
        "model": task.model.family,
        "r_rule": task.model.options.get("r_rule"),
        "r": getattr(jp, "r", 1.0),
        "endurance_time_s": sim.endurance_time_s,
        "holds_forever": sim.holds_forever,
        "t": traj.t.tolist(),
        "MR": traj.MR.tolist(),
        "MA": traj.MA.tolist(),
        "MF": traj.MF.tolist(),
        "units": {"t": "s", "MR": "fraction", "MA": "fraction", "MF": "fraction"},
    }
    return sim, traj, record


def _fatigue_task(task: Task | None, fatigue_model: str | None, r, r_rule, preset) -> Task:
    """``task`` (default: the paper's) with the fatigue model and parameters asked for (None: unchanged)."""
    return (task or paper_task()).with_fatigue(fatigue_model, r_rule, r, preset)


def simulate_timeline(joint: str, target_load: float, work_s: float, rest_s: float, cycles: int | None = None, *,
                      fatigue_model: str | None = None, r=None, r_rule: str | None = None, preset: str | None = None,
                      initial="active", task: Task | None = None):
    """One joint through hold–rest cycles, exact (``fatigue-posture simulate --work-s … --rest-s …``).

    Args:
        joint: a fatigue joint. target_load: the hold's TL (fraction of strength in (0, 1]).
        work_s, rest_s: hold and rest durations, s (``rest_s = 0``: a continuous hold).
        cycles: cycles of the shift (``None``: until failure).
        fatigue_model: ``"3cc"`` or ``"3cc-r"`` (default: the task's, the paper's 3CC; ``r``,
        ``r_rule`` or ``preset`` alone mean 3CC-r); r: rest multiplier (default 15);
        r_rule: ``"rest"`` (default), ``"threshold"``, ``"relaxing"``; preset: a named parameter set.
        initial: ``"active"``, ``"rest"`` or (M_R, M_A, M_F).

    Returns:
        A :class:`~fatigue_posture.fatigue.timeline.JointTimeline` (``cycles_completed``,
        ``endurance_time_s``, ``holds_forever``, ``final_state``, ``orbit``).
    """
    from .fatigue.three_compartment import initial_state, validate_target_load
    from .fatigue.timeline import simulate_timeline as run
    from .schedules import work_rest as make

    task = _fatigue_task(task, fatigue_model, r, r_rule, preset)
    tl = validate_target_load(target_load)
    sched = make(work_s, rest_s, cycles)
    phases = sched.load_phases({0: tl})
    return run(phases, task.joint_params(joint), initial_state(initial, session_for().params), cycles)


def work_rest(work_s: float, rest_s: float, cycles: int | None = None, *, box_mass_kg: float | None = None,
              wrist: Sequence[float] | None = None, posture="optimal"):
    """A hold–rest :class:`~fatigue_posture.schedule.Schedule` (``posture``: "optimal", "shared" or joint angles)."""
    from .schedules import work_rest as make

    return make(work_s, rest_s, cycles, box_mass_kg=box_mass_kg, wrist=wrist, posture=posture)


def schedule(plan, *, task: Task | None = None, fatigue_model: str | None = None, r=None, r_rule: str | None = None,
             preset: str | None = None, posture: str | None = None, duty_cycle: bool = False, recover: float | None = None,
             search_points: int = DEFAULT_SEARCH_POINTS, seed: int = 0, urdf=None, progress=None):
    """A work–rest schedule on the whole body, exact (``fatigue-posture schedule``).

    Args:
        plan: a :class:`~fatigue_posture.schedule.Schedule` (e.g. :func:`work_rest`).
        task: box, wrist and fatigue defaults (default: the paper's); fatigue_model, r,
            r_rule, preset: as in :func:`simulate_timeline` (None: the task's model).
        posture: ``"shared"`` optimizes one posture for every hold for the schedule
            (``"optimal"``: each hold's continuous-hold optimum); None keeps the plan's.
        duty_cycle: also the largest sustainable work fraction at the cycle's period.
        recover: also the rest (s) after the schedule for every joint's RC to reach this fraction.

    Returns:
        A :class:`~fatigue_posture.results.schedule.ScheduleResult`.
    """
    from .optimize.schedule import run_schedule
    from .schedules import Schedule

    if not isinstance(plan, Schedule):
        raise InputError(f"schedule needs a Schedule (fp.work_rest(...)), got {type(plan).__name__}")
    if posture is not None:
        plan = _with_posture(plan, posture)
    task = _fatigue_task(task, fatigue_model, r, r_rule, preset)
    return run_schedule(session_for(urdf), task, plan, search_points=search_points, seed=seed, duty_cycle=duty_cycle,
                        recover=recover, progress=progress)


def _with_posture(plan, posture: str):
    from .schedules import POSTURE_CHOICES

    if posture not in POSTURE_CHOICES:
        raise InputError(f"posture must be one of {', '.join(POSTURE_CHOICES)}, got {posture!r}")
    return replace(plan, phases=tuple(replace(ph, posture=posture) if ph.kind == "hold" else ph for ph in plan.phases))


def lift(
    box_mass_kg: float | None = None,
    pick: Sequence[float] | None = None,
    place: Sequence[float] | None = None,
    *,
    cycle_s: float | None = None,
    rest_s: float = 0.0,
    lift=None,
    task: Task | None = None,
    fatigue_model: str | None = None,
    replan: bool = False,
    replan_every: int = 1,
    max_cycles: int | None = None,
    replan_cycles: int | None = None,
    urdf: str | Path | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    **options,
):
    """A repetitive lift predicted by optimal control and its fatigue over cycles (``fatigue-posture lift``).

    Args:
        box_mass_kg: box mass, kg (required unless ``lift`` is given).
        pick, place: wrist (z forward, y up) at the pick and the place, m (default: knuckle height
            (0.35, 0.75) → a 1.0 m shelf (0.35, 1.0)).
        cycle_s: period of one lift, s (default 6). rest_s: rest after each cycle, s.
        lift: a whole :class:`~fatigue_posture.lifting.LiftTask` instead.
        task: the fatigue model, its parameters, support and box size (default: the paper's).
        fatigue_model: ``"3cc"`` or ``"3cc-r"`` (replaces the task's).
        replan: also re-plan the motion as the joints tire. replan_every: cycles between re-plans.
        max_cycles: cycles simulated at most with the motion fixed (default: until failure, exact).
        replan_cycles: cycles re-planned at most (default: ``max_cycles``, else 300).
        urdf: the human model. progress: called with (cycle, max cycles, summary) while re-planning.
        **options: further :class:`~fatigue_posture.lifting.LiftTask` fields (``carry_fraction``,
            ``intervals``, ``work_hours``, ``coupling``).

    Returns:
        A :class:`~fatigue_posture.results.lift.LiftResult` (``success``, ``cycles_to_failure``,
        ``failing_joint``, ``endurance_time_s``, ``motion``, ``cycles``, ``replanned``, ``niosh``).
    """
    from .lifting import DEFAULT_CYCLE_S, DEFAULT_PICK, DEFAULT_PLACE, LiftTask
    from .optimize.lift import solve_lift

    if not isinstance(replan, bool):
        raise InputError(f"replan must be True or False, got {replan!r}")
    if not replan and (replan_every != 1 or replan_cycles is not None):
        raise InputError("replan_every and replan_cycles apply to replan=True only")
    if lift is None:
        if box_mass_kg is None:
            raise InputError("lift needs box_mass_kg (kg) or a LiftTask (lift=...)")
        base = task if task is not None else paper_task(urdf=urdf)
        if fatigue_model is not None:
            base = base.with_fatigue(fatigue_model)
        lift = LiftTask(box_mass_kg=_finite("box_mass_kg", box_mass_kg), pick=DEFAULT_PICK if pick is None else tuple(pick),
                        place=DEFAULT_PLACE if place is None else tuple(place), cycle_s=DEFAULT_CYCLE_S if cycle_s is None else cycle_s,
                        rest_s=rest_s, task=base, **options)
    elif any(v is not None for v in (box_mass_kg, pick, place, cycle_s, task, fatigue_model)) or options or rest_s:
        raise InputError("give either a LiftTask (lift=...) or its fields, not both")
    return solve_lift(session_for(urdf), lift, replan=replan, replan_every=replan_every, max_cycles=max_cycles,
                      replan_cycles=replan_cycles, progress=progress)


def load_result(path: str | Path):
    """A result file written by ``save`` / ``solve --json``, checked on load (types, ranges, consistency).

    A :class:`SolveResult`, the list of ``max-load --json``, or (``"strategy": "switching"``) a
    :class:`~fatigue_posture.results.strategy.StrategyResult`, its endurance re-derived from its phases.

    Raises:
        InputError: one line naming the file and the key that is wrong.
    """
    from .optimize.endurance import FORMULATIONS
    from .results import load_result as _load

    return _load(path, formulations=FORMULATIONS)


def load_experiment(path: str | Path):
    """Read and check an experiment file (TOML); see ``examples/reference.toml``."""
    from .studies.load import load_experiment as load

    return load(path)


def run_experiment(experiment, out: str | Path | None = None, *, scheduler=None, workers: int | None = None,
                   progress: bool | Callable | None = True, plots: bool = True):
    """Run every study of an experiment (a path or a loaded experiment) into ``out`` (``fatigue-posture run``).

    ``out`` defaults to ``results/<file stem>``. Returns an
    :class:`~fatigue_posture.studies.run.ExperimentOutcome` (files written, summary).
    """
    from .studies.run import default_out_dir
    from .studies.run import run_experiment as run

    if isinstance(experiment, (str, Path)):
        path = Path(experiment)
        experiment = load_experiment(path)
        out = out if out is not None else default_out_dir(path)
    elif out is None:
        out = Path.cwd() / "results" / experiment.name
    return run(experiment, out, scheduler=scheduler, workers=workers, progress=progress, plots=plots)


def show(result: SolveResult, *, serve: bool = False, height_px: int = 520, **kwargs):
    """Show a result's 3D scene: inline in a notebook (the self-contained page in an iframe), or served live.

    Args:
        result: a :class:`SolveResult`.
        serve: start meshcat's server instead and return the
            :class:`~fatigue_posture.views.server.LiveViewer` (its ``url``; ``close()`` stops it).
        height_px: height of the inline frame.
        kwargs: passed to :func:`~fatigue_posture.views.viewer.static_html` or
            :func:`~fatigue_posture.views.server.serve` (e.g. ``allow_failure`` is not needed:
            an unconverged result is shown titled NOT CONVERGED).

    Returns:
        An ``IPython.display.HTML`` object (displays itself in Jupyter) or the live viewer.
    """
    if not isinstance(result, SolveResult):
        hint = (" (a switching strategy's viewer: fatigue_posture.views.strategy_viewer.write_strategy_html)"
                if getattr(result, "strategy", None) == "switching" else "")
        raise InputError(f"show needs a SolveResult, got {type(result).__name__}{hint}")
    if serve:
        from .views.server import serve as serve_live

        return serve_live(result, **kwargs)[0]
    import html

    from .views.offline_page import static_html

    page = static_html(result, **kwargs)
    frame = (
        f'<div class="fatigue-posture-viewer"><iframe srcdoc="{html.escape(page, quote=True)}"'
        f' style="width:100%;height:{int(height_px)}px;border:0" sandbox="allow-scripts"></iframe></div>'
    )
    try:
        from IPython.display import HTML
    except ImportError:
        return frame
    return HTML(frame)
