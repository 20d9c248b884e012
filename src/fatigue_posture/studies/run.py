"""Running an experiment: the base case, then its sweep, Monte Carlo and max-load studies.

:func:`run_experiment` writes into one output directory:

* always: ``experiment.json`` (the normalized input), the base case's
  ``result.json`` and ``summary.json`` (the key numbers); for a scaled
  subject ``subject.urdf`` and ``subject_parameters.json``;
* ``[sweep]``: ``sweep.csv`` (+ ``sweep.parquet``) and a plot;
* ``[uncertainty]``: ``uncertainty.csv``, ``uncertainty_summary.json``, a histogram;
* ``[max_load]``: ``max_load.json`` and a plot;
* ``[timeline]``: ``schedule.json`` and the timeline plot (and the box-mass curve);
* ``[lift]``: ``lift.json`` and its plots, and ``lift_sweep.csv`` for ``[lift.sweep]``;
* ``[solver] strategy = "switching"``: the base case's strategy too, ``strategy.json``
  and its plots (``strategy.png``/``.svg``, ``strategy_postures.png``).

Sweeps and Monte Carlo studies resume: cases already in their table are not
recomputed.

Everything is checked before anything is written: the scheduler, the output
directory's marker (``.fatigue-posture.json``: a directory holds one kind
of run — an experiment, a ``solve --out`` or a ``plot --out`` — and one
experiment, identified by :func:`experiment_identity`), the tables (lock,
columns, fingerprint: :meth:`~fatigue_posture.studies.engine.TablePlan.check`)
and every output path. ``restart=True`` accepts a directory of another
experiment and starts its tables afresh (emptied only once every check has
passed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Callable

from ..errors import InputError
from ..io import KNOWN_OUTPUT_FILES, check_output_claim, check_output_dir, check_output_file, claim_output_dir, write_json
from ..optimize.solve import solve
from ..params import load_parameters
from ..subject import scale_factors
from .cluster import quiet_dask_logs
from .engine import connect_scheduler, progress_bar
from .maxload_study import run_max_load_study
from .spec import (Experiment, experiment_fingerprint, is_scaled, parameters_for, session_for_spec, solver_options,
                   strategy_options, task_from_spec)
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
    """What :func:`run_experiment` did.

    Attributes:
        out_dir: output directory.
        files: name → path of every file written.
        summary: the content of ``summary.json``.
        ok: True when every study gave an answer (see :func:`run_experiment`).
    """

    out_dir: Path
    files: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    ok: bool = True


def default_out_dir(path: str | Path) -> Path:
    """Default output directory of ``fatigue-posture run FILE``: ``results/<file stem>`` in the cwd."""
    return Path.cwd() / "results" / Path(path).stem


def run_experiment(
    exp: Experiment,
    out_dir: str | Path,
    *,
    scheduler=None,
    workers: int | None = None,
    progress: bool | Callable | None = True,
    plots: bool = True,
    restart: bool = False,
) -> ExperimentOutcome:
    """Run every study of an experiment and write its outputs into ``out_dir`` (module docstring).

    Args:
        exp: from :func:`fatigue_posture.studies.load.load_experiment`.
        out_dir: output directory (created with its parents).
        scheduler: Dask scheduler address (or a ``distributed.Client``) for
            the sweep and Monte Carlo cases; default: local processes (the
            sweep: the file's ``sweep.scheduler``). An address is connected
            to and checked before anything is solved or written.
        workers: local worker processes (default: the file's, else all
            cores; 1 = serial in this process).
        progress: True for progress bars (tqdm, on stderr or as a notebook
            widget), a callable ``progress(done, total, row)``, or False/None.
        plots: write the PNG plots.
        restart: accept an output directory of another experiment and start
            the tables afresh (removed only after every check passed).

    Returns:
        An :class:`ExperimentOutcome`; ``ok`` is False when the base case
        failed and there is no other study, when every sweep case failed, or
        when the maximum-load study gave no answer.

    Raises:
        InputError: bad input (nothing written then): an unreachable
            scheduler, an output directory of another kind of run or another
            experiment, a table of another experiment or locked by another run.
        InfrastructureError: a sweep's workers or cluster failed mid-run, or a
            case met an environment error (finished cases stay in their table;
            run again to resume and retry).
        OutputError: a file could not be written (names it).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"output directory {out} exists and is not a directory")
    check_output_dir(out)
    identity = experiment_identity(exp)
    plans = _check_everything(exp, out, identity, restart)  # the tables, the marker, every output path
    opened: dict = {}  # address → the client connected here (closed at the end)

    def connected(s):
        if not isinstance(s, str):
            return s  # None or a distributed.Client
        if s not in opened:
            opened[s] = connect_scheduler(s)[0]
        return opened[s]

    try:
        # connect (and fail on a bad address) before the base solve and before any file is written
        if scheduler is not None:
            scheduler = connected(scheduler)
        sweep_scheduler = scheduler
        if exp.sweep is not None and sweep_scheduler is None:
            sweep_scheduler = connected(exp.sweep["scheduler"])
        claim_output_dir(out, RUN_KIND, identity, restart=restart)  # the first write
        return _run_studies(exp, out, sweep_scheduler, scheduler, workers, progress, plots, plans, restart)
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
    base_params = load_parameters(spec["model"]["parameters"]) if spec["model"]["parameters"] else load_parameters()
    sub = spec["subject"]
    factors = scale_factors(base_params, sub["stature_m"], sub["body_mass_kg"], sub["strength_scaling"])
    outcome.files["subject_parameters"] = write_json(
        out / "subject_parameters.json",
        {
            "subject": sub,
            "factors": factors,
            "segments": {
                n: {"length_m": s.length, "mass_kg": s.mass, "com_dh_m": list(s.com_dh), "inertia_dh_kg_m2": list(s.inertia_dh)}
                for n, s in params.segments.items()
            },
            "torque_limits": {j.name: [j.torque_lower, j.torque_upper] for j in params.joints},
            "foot": {"ankle_z_m": params.foot.ankle_z, "ball_z_m": params.foot.ball_z, "heel_z_m": params.foot.heel_z, "toe_z_m": params.foot.toe_z},
        },
    )


def _run_studies(exp, out: Path, sweep_scheduler, scheduler, workers, progress, plots, plans, restart) -> ExperimentOutcome:
    outcome = ExperimentOutcome(out_dir=out)
    outcome.files["experiment"] = write_json(out / "experiment.json", exp.to_dict())
    spec = exp.base
    summary: dict = {"name": exp.name, "source": str(exp.source) if exp.source else None}
    if is_scaled(spec):
        _subject_files(spec, out, outcome)
    session = session_for_spec(spec)
    task = task_from_spec(spec, session.params)
    problem = session.endurance_problem(spec["solver"]["formulation"], task.fatigue_joints, task.fatigue_model)
    result = solve(problem, session.model, session.statics, task, **solver_options(spec))
    outcome.files["result"] = result.save(out / "result.json")
    summary["base_case"] = {
        "success": result.success,
        "message": result.message,
        "endurance_time_s": result.endurance_time_s,
        "resimulated_endurance_time_s": result.resimulated_endurance_time_s,
        "failing_joint": result.failing_joint,
        "co_failing_joints": result.co_failing_joints,
    }
    studies = 0
    ok = True
    strategy = strategy_options(spec)
    if strategy is not None:  # the base case's switching strategy
        ok = _base_strategy(session, task, result, strategy, out, outcome, summary, plots)
    if exp.sweep is not None:
        studies += 1
        res = run_sweep(exp, out, scheduler=sweep_scheduler, workers=workers, progress=progress, restart=restart, plan=plans["sweep"])
        outcome.files.update({f"sweep_{k}": v for k, v in res.files.items()})
        summary["sweep"] = res.summary()
        if strategy is not None:
            summary["sweep"]["strategy_succeeded"] = sum(1 for r in res.rows if r.get("strategy_success") is True)
        if plots:
            from ..views import study_plots

            try:
                outcome.files.update(study_plots.plot_sweep(res.rows, exp.sweep, out, stem="sweep"))
            except ValueError as exc:  # e.g. nothing plottable
                summary["sweep"]["plot"] = f"no plot: {exc}"
        if res.total and res.succeeded == 0:
            ok = False
    if exp.uncertainty is not None:
        studies += 1
        mc = run_uncertainty(
            exp,
            out,
            scheduler=scheduler,
            workers=workers,
            progress=progress,
            nominal_endurance_s=result.resimulated_endurance_time_s if result.success else None,
            restart=restart,
            plan=plans["uncertainty"],
        )
        outcome.files.update(mc.files)
        summary["uncertainty"] = mc.summary
        if plots and mc.endurance_s:
            from ..views import study_plots

            study_plots.plot_endurance_histogram(mc, out / "uncertainty_histogram.png")
            outcome.files["uncertainty_plot"] = out / "uncertainty_histogram.png"
        if mc.summary.get("succeeded", 0) == 0:
            ok = False
    if exp.max_load is not None:
        studies += 1
        n = len(exp.max_load["endurance_s"])
        bar = progress_bar(n, label="max load") if progress is True else (progress or None)
        ml = run_max_load_study(exp, session, task, progress=bar)
        outcome.files["max_load"] = write_json(out / "max_load.json", [r.to_dict() for r in ml])
        summary["max_load"] = [
            {"required_endurance_s": r.required_endurance_s, "mass_kg": r.mass_kg, "success": r.success, "resimulated_endurance_s": r.resimulated_endurance_s, "message": r.message}
            for r in ml
        ]
        if plots and any(r.success for r in ml):
            from ..views import study_plots

            study_plots.plot_max_load_curve(ml, out / "max_load.png")
            outcome.files["max_load_plot"] = out / "max_load.png"
        if not all(r.success for r in ml):
            ok = False
    if exp.timeline is not None:
        studies += 1
        from .schedule_study import run_schedule_study

        sched, curve = run_schedule_study(exp, session, task)
        outcome.files["schedule"] = sched.save(out / "schedule.json")
        summary["schedule"] = {k: getattr(sched, k) for k in ("success", "message", "failing_joint", "endurance_time_s",
                                                                "cycles_completed", "holds_forever", "failure_cycle")}
        if plots and sched.success:
            from ..views import timeline_plots

            timeline_plots.plot_timeline(sched, out / "timeline.png")
            outcome.files["timeline_plot"] = out / "timeline.png"
            if curve:
                timeline_plots.plot_cycles_vs_box_mass(curve, out / "cycles_vs_box_mass.png")
                outcome.files["cycles_vs_box_mass_plot"] = out / "cycles_vs_box_mass.png"
        if not sched.success:
            ok = False
    if exp.lift is not None:
        studies += 1
        from .lift_study import run_lift_study

        files, summary["lift"] = run_lift_study(exp, session, task, out, plots)
        outcome.files.update(files)
        if not summary["lift"]["ok"]:
            ok = False
    if studies == 0 and not result.success:
        ok = False
    summary["ok"] = ok
    outcome.summary = summary
    outcome.ok = ok
    outcome.files["summary"] = write_json(out / "summary.json", summary)
    return outcome


def _base_strategy(session, task, result, strategy: dict, out: Path, outcome: ExperimentOutcome, summary: dict, plots: bool) -> bool:
    """The base case's K-phase strategy from its single posture: strategy.json, its plots; False when it has no answer."""
    from ..optimize.strategy import solve_strategy

    if not result.success:
        summary["base_case"]["strategy"] = {"success": False, "message": "not run: the single posture has no answer"}
        return False
    strat = solve_strategy(session, task, strategy["phases"], transition_s=strategy["transition_s"],
                           search_points=strategy["search_points"], seed=strategy["seed"], single=result)
    outcome.files["strategy"] = strat.save(out / "strategy.json")
    summary["base_case"]["strategy"] = {k: getattr(strat, k) for k in (
        "success", "message", "endurance_time_s", "resimulated_endurance_time_s", "single_posture_endurance_s", "gain_s",
        "gain_percent", "failing_joint", "co_failing_joints")}
    if plots and strat.success:
        from ..views.strategy_plots import write_strategy_plots

        for path in write_strategy_plots(strat, out):
            outcome.files[path.stem + path.suffix.replace(".", "_")] = path
    return strat.success
