"""Running an experiment: the base case, then each of its studies, into one output directory.

:func:`run_experiment` writes ``experiment.json`` (the normalized input), the base case's ``result.json``, ``summary.json`` (the key
numbers), for a scaled subject ``subject.urdf`` and ``subject_parameters.json``, and each study's files (with ``[solver] strategy =
"switching"`` also the base case's ``strategy.json``). Sweeps and Monte Carlo studies resume. Everything is checked before anything is
written: the scheduler, the directory's marker (``.fatigue-posture.json``: one kind of run — an experiment, a ``solve --out`` or a ``plot
--out`` — and one experiment, :func:`experiment_identity`), the tables (:meth:`~fatigue_posture.studies.engine.TablePlan.check`) and every
output path. ``restart=True`` accepts another experiment's directory and starts its tables afresh (emptied only once every check has
passed).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable, Iterator

from ..errors import InputError
from ..io import KNOWN_OUTPUT_FILES, check_output_claim, check_output_dir, check_output_file, claim_output_dir, write_json
from ..optimize.solve import solve
from .cluster import quiet_dask_logs
from .engine import connect_scheduler, progress_bar
from .maxload_study import run_max_load_study
from .spec import (Experiment, experiment_fingerprint, is_scaled, parameters_for, session_for_spec, solver_options,
                   strategy_options, subject_factors, task_from_spec)
from .sweep import run_sweep, sweep_plan
from .uncertainty import run_uncertainty, uncertainty_plan

__all__ = ["ExperimentOutcome", "run_experiment", "default_out_dir", "experiment_identity"]

#: the kind of run in an output directory's marker
RUN_KIND = "experiment"


def experiment_identity(exp: Experiment) -> str:
    """The identity of an experiment in its output directory's marker: the fingerprint of its base case."""
    return experiment_fingerprint(exp.base, RUN_KIND)


@dataclass
class ExperimentOutcome:
    """What :func:`run_experiment` did: ``files`` (name → path of every file written), ``summary`` (``summary.json``), ``ok``."""

    out_dir: Path
    files: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    ok: bool = True


def default_out_dir(path: str | Path) -> Path:
    """Default output directory of ``fatigue-posture run FILE``: ``results/<file stem>`` in the cwd."""
    return Path.cwd() / "results" / Path(path).stem


def run_experiment(exp: Experiment, out_dir: str | Path, *, scheduler=None, workers: int | None = None,
                   progress: bool | Callable | None = True, plots: bool = True, restart: bool = False) -> ExperimentOutcome:
    """Run every study of an experiment and write its outputs into ``out_dir`` (module docstring).

    Args:
        out_dir: output directory (created with its parents).
        scheduler: Dask scheduler address (or a ``distributed.Client``) for the sweep and Monte Carlo cases; default: local processes (the
            sweep: the file's ``sweep.scheduler``). Connected to and checked before anything is solved or written.
        workers: local worker processes (default: the file's, else all cores; 1 = serial in this process). They are spawned
            without the caller's ``__main__``, so a plain script may call this at its top level, without an ``if __name__ ==
            "__main__":`` guard: the workers never import (re-run) it.
        progress: True for progress bars (tqdm, on stderr or as a notebook widget), a callable
            ``progress(done, total, row)``, or False/None.
        restart: accept an output directory of another experiment and start the tables afresh.

    Returns:
        An :class:`ExperimentOutcome`; ``ok`` is False when the base case failed and there is no other study, or a
        study has no answer (every sweep case or Monte Carlo sample, a required time, the schedule, a lift, the strategy).

    Raises:
        InputError: bad input (nothing written then): an unreachable scheduler, an output directory of another kind
            of run or another experiment, a table of another experiment or locked by another run.
        InfrastructureError: a sweep's workers or cluster failed mid-run, or a case met an environment error
            (finished cases stay in their table; run again to resume and retry).
        OutputError: a file could not be written (names it).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"output directory {out} exists and is not a directory")
    check_output_dir(out)
    identity = experiment_identity(exp)
    plans = _check_everything(exp, out, identity, restart)  # the tables, the marker, every output path
    with _connections() as connected:
        # connect (and fail on a bad address) before the base solve and before any file is written
        scheduler = connected(scheduler)
        sweep_scheduler = connected(exp.sweep["scheduler"]) if exp.sweep is not None and scheduler is None else scheduler
        claim_output_dir(out, RUN_KIND, identity, restart=restart)  # the first write
        return _run_studies(_Run(exp, out, ExperimentOutcome(out_dir=out), plans, scheduler, sweep_scheduler, workers, progress,
                                 plots, restart))


@contextmanager
def _connections() -> Iterator[Callable]:
    """``connected(scheduler)``: one Dask client per address, connected here once and closed at the end (None, a Client: as is)."""
    opened: dict = {}

    def connected(s):
        if not isinstance(s, str):
            return s  # None or a distributed.Client
        if s not in opened:
            opened[s] = connect_scheduler(s)[0]
        return opened[s]

    try:
        yield connected
    finally:
        with quiet_dask_logs():
            for client in opened.values():
                try:
                    client.close()
                except Exception:  # noqa: BLE001 - a lost scheduler: nothing left to close
                    pass


def _check_everything(exp: Experiment, out: Path, identity: str, restart: bool) -> dict:
    """Plan the studies and check their tables, the directory's marker and every output path; nothing is written."""
    plans: dict = {}
    if exp.sweep is not None:
        plans["sweep"] = sweep_plan(exp, out)
        plans["sweep"].check(restart)
    if exp.uncertainty is not None:
        plans["uncertainty"] = uncertainty_plan(exp, out)
        plans["uncertainty"][0].check(restart)
    check_output_claim(out, RUN_KIND, identity, restart=restart)
    if out.is_dir():
        for name in KNOWN_OUTPUT_FILES:
            if (out / name).is_dir():
                check_output_file(out / name, "output file")
        if exp.sweep is not None and exp.sweep["save_results"] and (out / "sweep_cases").exists() and not (out / "sweep_cases").is_dir():
            raise InputError(f"{out / 'sweep_cases'} exists and is not a directory (sweep.save_results writes there)")
    return plans


def _subject_files(spec, out: Path, outcome: ExperimentOutcome) -> None:
    from ..body.urdf import write_urdf

    params = parameters_for(spec)
    outcome.files["subject_urdf"] = write_urdf(out / "subject.urdf", params)
    foot = params.foot
    outcome.files["subject_parameters"] = write_json(out / "subject_parameters.json", {
        "subject": spec["subject"], "factors": subject_factors(spec),
        "segments": {n: {"length_m": s.length, "mass_kg": s.mass, "com_dh_m": list(s.com_dh), "inertia_dh_kg_m2": list(s.inertia_dh)}
                     for n, s in params.segments.items()},
        "torque_limits": {j.name: [j.torque_lower, j.torque_upper] for j in params.joints},
        "foot": {"ankle_z_m": foot.ankle_z, "ball_z_m": foot.ball_z, "heel_z_m": foot.heel_z, "toe_z_m": foot.toe_z}})


@dataclass
class _Run:
    """One run of an experiment: its settings, and (once solved) the base case's session, task and result that the studies share."""

    exp: Experiment
    out: Path
    outcome: ExperimentOutcome
    plans: dict
    scheduler: Any
    sweep_scheduler: Any
    workers: int | None
    progress: bool | Callable | None
    plots: bool
    restart: bool
    session: Any = None
    task: Any = None
    result: Any = None

    @property
    def summary(self) -> dict:
        return self.outcome.summary

    def add(self, name: str, path: Path) -> Path:
        self.outcome.files[name] = path
        return path


def _run_studies(run: _Run) -> ExperimentOutcome:
    """The base case, then every study of the file (each adds its files and its part of ``summary.json``)."""
    exp, out, outcome = run.exp, run.out, run.outcome
    run.add("experiment", write_json(out / "experiment.json", exp.to_dict()))
    outcome.summary = {"name": exp.name, "source": str(exp.source) if exp.source else None}
    ok = _base_case(run)
    studies = [(study, getattr(exp, name)) for name, study in _STUDIES if getattr(exp, name) is not None]
    for study, table in studies:
        ok = study(run, table) and ok
    outcome.ok = outcome.summary["ok"] = bool(ok and (studies or run.result.success))
    run.add("summary", write_json(out / "summary.json", outcome.summary))
    return outcome


def _base_case(run: _Run) -> bool:
    """The base case's ``result.json`` (and subject files, and its switching strategy); False when its strategy has no answer."""
    spec = run.exp.base
    if is_scaled(spec):
        _subject_files(spec, run.out, run.outcome)
    session = run.session = session_for_spec(spec)
    task = run.task = task_from_spec(spec, session.params)
    problem = session.endurance_problem(spec["solver"]["formulation"], task.fatigue_joints, task.fatigue_model)
    result = run.result = solve(problem, session.model, session.statics, task, **solver_options(spec))
    run.add("result", result.save(run.out / "result.json"))
    run.summary["base_case"] = {k: getattr(result, k) for k in ("success", "message", "endurance_s", "resimulated_endurance_s",
                                                                 "failing_joint", "failing_joints")}
    strategy = strategy_options(spec)
    return True if strategy is None else _base_strategy(run, strategy)


def _sweep_study(run: _Run, sweep: dict) -> bool:
    exp = run.exp
    res = run_sweep(exp, run.out, scheduler=run.sweep_scheduler, workers=run.workers, progress=run.progress, restart=run.restart,
                    plan=run.plans["sweep"])
    run.outcome.files.update({f"sweep_{k}": v for k, v in res.files.items()})
    summary = run.summary["sweep"] = res.summary()
    if strategy_options(exp.base) is not None:
        summary["strategy_succeeded"] = sum(1 for r in res.rows if r.get("strategy_success") is True)
    if run.plots:
        from ..views import study_plots

        try:
            run.outcome.files.update(study_plots.plot_sweep(res.rows, sweep, run.out, stem="sweep"))
        except ValueError as exc:  # e.g. nothing plottable
            summary["plot"] = f"no plot: {exc}"
    return not (res.total and res.succeeded == 0)


def _uncertainty_study(run: _Run, _cfg: dict) -> bool:
    result = run.result
    mc = run_uncertainty(run.exp, run.out, scheduler=run.scheduler, workers=run.workers, progress=run.progress,
                         nominal_endurance_s=result.resimulated_endurance_s if result.success else None, restart=run.restart,
                         plan=run.plans["uncertainty"])
    run.outcome.files.update(mc.files)
    run.summary["uncertainty"] = mc.summary
    if run.plots and mc.endurance_s:
        from ..views import study_plots

        study_plots.plot_endurance_histogram(mc, run.add("uncertainty_plot", run.out / "uncertainty_histogram.png"))
    return mc.summary.get("succeeded", 0) != 0


def _max_load_study(run: _Run, cfg: dict) -> bool:
    n = len(cfg["required_endurance_s"])
    bar = progress_bar(n, label="max load") if run.progress is True else (run.progress or None)
    ml = run_max_load_study(run.exp, run.session, run.task, progress=bar)
    run.add("max_load", write_json(run.out / "max_load.json", [r.to_dict() for r in ml]))
    run.summary["max_load"] = [{k: getattr(r, k) for k in ("required_endurance_s", "box_mass_kg", "success", "resimulated_endurance_s",
                                                           "message")} for r in ml]
    if run.plots and any(r.success for r in ml):
        from ..views import study_plots

        study_plots.plot_max_load_curve(ml, run.add("max_load_plot", run.out / "max_load.png"))
    return all(r.success for r in ml)


def _timeline_study(run: _Run, _timeline: dict) -> bool:
    from .schedule_study import run_schedule_study

    sched, curve = run_schedule_study(run.exp, run.session, run.task)
    run.add("schedule", sched.save(run.out / "schedule.json"))
    run.summary["schedule"] = {k: getattr(sched, k) for k in ("success", "message", "failing_joint", "endurance_s",
                                                               "cycles_completed", "holds_forever", "failure_cycle")}
    if run.plots and sched.success:
        from ..views import timeline_plots

        timeline_plots.plot_timeline(sched, run.add("timeline_plot", run.out / "timeline.png"))
        if curve:
            timeline_plots.plot_cycles_vs_box_mass(curve, run.add("cycles_vs_box_mass_plot", run.out / "cycles_vs_box_mass.png"))
    return bool(sched.success)


def _lift_study(run: _Run, _lift: dict) -> bool:
    from .lift_study import run_lift_study

    files, run.summary["lift"] = run_lift_study(run.exp, run.session, run.task, run.out, run.plots)
    run.outcome.files.update(files)
    return bool(run.summary["lift"]["ok"])


#: the studies of an experiment file, in the order they run: the attribute of :class:`Experiment` that holds each table,
#: and the study (``study(run, table)``: its files and its part of the summary; False when it has no answer)
_STUDIES: tuple[tuple[str, Callable[[_Run, dict], bool]], ...] = (
    ("sweep", _sweep_study), ("uncertainty", _uncertainty_study), ("max_load", _max_load_study), ("timeline", _timeline_study),
    ("lift", _lift_study))


def _base_strategy(run: _Run, strategy: dict) -> bool:
    """The base case's K-phase strategy from its single posture: strategy.json, its plots; False when it has no answer."""
    from ..optimize.strategy import solve_strategy

    summary, result = run.summary["base_case"], run.result
    if not result.success:
        summary["strategy"] = {"success": False, "message": "not run: the single posture has no answer"}
        return False
    strat = solve_strategy(run.session, run.task, **strategy, single=result)
    run.add("strategy", strat.save(run.out / "strategy.json"))
    summary["strategy"] = {k: getattr(strat, k) for k in (
        "success", "message", "endurance_s", "resimulated_endurance_s", "single_posture_endurance_s", "gain_s",
        "gain_percent", "failing_joint", "failing_joints")}
    if run.plots and strat.success:
        from ..views.strategy_plots import write_strategy_plots

        for path in write_strategy_plots(strat, run.out):
            run.add(path.stem + path.suffix.replace(".", "_"), path)
    return bool(strat.success)
