"""Running an experiment: the base case, then its sweep, Monte Carlo and max-load studies.

:func:`run_experiment` writes into one output directory:

* always: ``experiment.json`` (the normalized input), the base case's
  ``result.json`` and ``summary.json`` (the key numbers); for a scaled
  subject ``subject.urdf`` and ``subject_parameters.json``;
* ``[sweep]``: ``sweep.csv`` (+ ``sweep.parquet``) and a plot;
* ``[uncertainty]``: ``uncertainty.csv``, ``uncertainty_summary.json``, a histogram;
* ``[max_load]``: ``max_load.json`` and a plot.

Sweeps and Monte Carlo studies resume: cases already in their table are not
recomputed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..errors import InputError
from ..io import write_json
from ..optimize.solve import solve
from ..params import load_parameters
from ..subject import scale_factors
from .engine import connect_scheduler, progress_bar
from .maxload_study import run_max_load_study
from .spec import Experiment, is_scaled, parameters_for, session_for_spec, task_from_spec
from .sweep import run_sweep
from .uncertainty import run_uncertainty

__all__ = ["ExperimentOutcome", "run_experiment", "default_out_dir"]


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

    Returns:
        An :class:`ExperimentOutcome`; ``ok`` is False when the base case
        failed and there is no other study, when every sweep case failed, or
        when the maximum-load study gave no answer.

    Raises:
        InputError: bad input, e.g. an unreachable scheduler (nothing written then).
        InfrastructureError: a sweep's workers or cluster failed mid-run
            (finished cases stay in their table; run again to resume).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"output directory {out} exists and is not a directory")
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
        return _run_studies(exp, out, sweep_scheduler, scheduler, workers, progress, plots)
    finally:
        for client in opened.values():
            client.close()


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


def _run_studies(exp, out: Path, sweep_scheduler, scheduler, workers, progress, plots) -> ExperimentOutcome:
    out.mkdir(parents=True, exist_ok=True)
    outcome = ExperimentOutcome(out_dir=out)
    outcome.files["experiment"] = write_json(out / "experiment.json", exp.to_dict())
    spec = exp.base
    summary: dict = {"name": exp.name, "source": str(exp.source) if exp.source else None}
    if is_scaled(spec):
        _subject_files(spec, out, outcome)
    session = session_for_spec(spec)
    task = task_from_spec(spec, session.params)
    problem = session.endurance_problem(spec["solver"]["formulation"], task.fatigue_joints, task.fatigue_model)
    result = solve(problem, session.model, session.statics, task, starts=spec["solver"]["starts"], seed=spec["solver"]["seed"])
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
    if exp.sweep is not None:
        studies += 1
        res = run_sweep(exp, out, scheduler=sweep_scheduler, workers=workers, progress=progress)
        outcome.files.update({f"sweep_{k}": v for k, v in res.files.items()})
        summary["sweep"] = res.summary()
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
    if studies == 0 and not result.success:
        ok = False
    summary["ok"] = ok
    outcome.summary = summary
    outcome.ok = ok
    outcome.files["summary"] = write_json(out / "summary.json", summary)
    return outcome
