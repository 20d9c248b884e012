"""The Python API: the command line's operations as functions with the command line's defaults.

::

    import fatigue_posture as fp
    r = fp.solve(box_mass_kg=20, wrist=(0.4, 1.0))     # SolveResult; r.success says whether it is an answer
    s = fp.solve(strategy="switching", phases=3)       # StrategyResult: 3 postures in turn, and the gain
    fp.plot_fatigue(r)                                 # a matplotlib Figure
    fp.show(r)                                         # the 3D viewer inline in a notebook
    m = fp.max_load(60)                                # heaviest box held for 60 s at the paper's wrist
    fp.simulate("elbow", 0.8).endurance_s              # one joint, exact 3CC
    fp.run_experiment("examples/box_mass_sweep.toml", out="results/sweep")

The model, its statics and the NLPs are built once per process and reused (:func:`fatigue_posture.optimize.session.session_for`), so
repeated calls cost a solve, not a build. Bad input raises :class:`~fatigue_posture.errors.InputError` (a ``ValueError``) with the command
line's one-line message; a run without an answer returns a result whose ``success`` is False and whose ``message`` says why.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from .analyses import load_result, run
from .analyses.common import check_task, fatigue_task, paper_task
from .analyses.hold import solve
from .analyses.lift import lift
from .analyses.max_load import max_load
from .analyses.schedule import schedule
from .errors import InputError
from .optimize import session as _session
from .results import SolveResult
from .schedules import work_rest
from .task import Task

__all__ = ["paper_task", "solve", "max_load", "simulate", "simulate_timeline", "schedule", "work_rest", "run_experiment",
           "load_experiment", "load_result", "show", "lift", "constant_load_run", "run"]


def simulate(joint: str, target_load: float, *, initial="active", task: Task | None = None):
    """Exact 3CC solution of one joint under a constant target load (``fatigue-posture simulate``).

    Args:
        joint: a fatigue joint of the task (default task: the paper's Table 3 joints).
        target_load: fraction of strength in (0, 1].
        initial: ``"active"`` (the paper's M_A(0) = 1), ``"rest"`` or (M_R, M_A, M_F).
        task: its fatigue model and parameters (default: the paper's).

    Returns:
        A :class:`~fatigue_posture.fatigue.exact.ConstantLoadResult`
        (``endurance_s``, ``holds_forever``, ``sample(t)``, ``dense()``).
    """
    from .fatigue.three_compartment import initial_state, validate_target_load

    check_task(task)
    task = task or paper_task()
    tl = validate_target_load(target_load)
    state = initial_state(initial, _session.session_for().params)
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
        ``target_load``, ``initial``, ``model``, ``r_rule``, ``r``, ``endurance_s``, ``holds_forever``,
        ``t`` (s), ``MR``, ``MA``, ``MF`` (fractions), ``units``).
    """
    from .fatigue.three_compartment import validate_target_load

    task = task or paper_task()
    sim = simulate(joint, target_load, initial=initial, task=task)
    traj = sim.dense(samples, t_end_s, continue_past_failure=t_end_s is not None)
    curves = ("t", "MR", "MA", "MF")
    record = {"joint": joint, "target_load": validate_target_load(target_load), "initial": initial, "model": task.model.family,
              "r_rule": task.model.options.get("r_rule"), "r": getattr(task.joint_params(joint), "r", 1.0),
              "endurance_s": sim.endurance_s, "holds_forever": sim.holds_forever,
              **{k: getattr(traj, k).tolist() for k in curves}, "units": {k: "s" if k == "t" else "fraction" for k in curves}}
    return sim, traj, record


def simulate_timeline(joint: str, target_load: float, work_s: float, rest_s: float, cycles: int | None = None, *,
                      fatigue_model: str | None = None, r=None, r_rule: str | None = None, preset: str | None = None,
                      initial="active", task: Task | None = None):
    """One joint through hold–rest cycles, exact (``fatigue-posture simulate --work-s … --rest-s …``).

    Args:
        joint: a fatigue joint.
        target_load: the hold's TL (fraction of strength in (0, 1]).
        work_s: hold duration, s.
        rest_s: rest duration, s (``rest_s = 0``: a continuous hold).
        cycles: cycles of the shift (``None``: until failure).
        fatigue_model: ``"3cc"`` or ``"3cc-r"`` (default: the task's, the paper's 3CC; ``r``, ``r_rule`` or ``preset`` alone mean
            3CC-r).
        r: rest multiplier (default 15).
        r_rule: ``"rest"`` (default), ``"threshold"``, ``"relaxing"``.
        preset: a named parameter set.
        initial: ``"active"``, ``"rest"`` or (M_R, M_A, M_F).
        task: its fatigue parameters (default: the paper's).

    Returns:
        A :class:`~fatigue_posture.fatigue.timeline.JointTimeline` (``cycles_completed``,
        ``endurance_s``, ``holds_forever``, ``final_state``, ``orbit``).
    """
    from .fatigue.three_compartment import initial_state, validate_target_load
    from .fatigue.timeline import simulate_timeline as run

    task = fatigue_task(task, fatigue_model, r, r_rule, preset)
    tl = validate_target_load(target_load)
    phases = work_rest(work_s, rest_s, cycles).load_phases({0: tl})
    return run(phases, task.joint_params(joint), initial_state(initial, _session.session_for().params), cycles)


def load_experiment(path: str | Path):
    """Read and check an experiment file (TOML); see ``examples/reference.toml``."""
    from .studies.load import load_experiment as load

    return load(path)


def run_experiment(experiment, out: str | Path | None = None, *, scheduler=None, workers: int | None = None,
                   progress: bool | Callable | None = True, plots: bool = True):
    """Run every study of an experiment (a path or a loaded experiment) into ``out`` (``fatigue-posture run``).

    ``out`` defaults to ``results/<file stem>``. Returns an
    :class:`~fatigue_posture.studies.run.ExperimentOutcome` (files written, summary). Sweep and Monte Carlo cases run in spawned
    worker processes (``workers``; 1 = serial) that never import the caller's ``__main__``: a plain script may call this at its top
    level without an ``if __name__ == "__main__":`` guard, and its top level runs once.
    """
    from .studies.run import default_out_dir
    from .studies.run import run_experiment as run

    from .studies.load import experiment_from_dict
    from .studies.spec import Experiment

    if isinstance(experiment, Mapping):  # an experiment file's tables as a dict: checked as the file would be
        experiment = experiment_from_dict(dict(experiment))
    if isinstance(experiment, (str, Path)):
        path = Path(experiment)
        experiment = load_experiment(path)
        out = out if out is not None else default_out_dir(path)
    elif not isinstance(experiment, Experiment):
        raise InputError(f"experiment must be a path, a dict of an experiment file's tables or a loaded experiment, got "
                         f"{type(experiment).__name__}")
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
    frame = (f'<div class="fatigue-posture-viewer"><iframe srcdoc="{html.escape(page, quote=True)}"'
             f' style="width:100%;height:{int(height_px)}px;border:0" sandbox="allow-scripts"></iframe></div>')
    try:
        from IPython.display import HTML
    except ImportError:
        return frame
    return HTML(frame)
