"""Solving a built endurance NLP, with deterministic multi-start and the exact re-check.

:func:`solve` never builds (except, on first use, the small companion NLPs
of a problem: the held-forever check and the feasibility diagnosis); it takes
an :class:`~fatigue_posture.optimize.endurance.EnduranceProblem` and a task.
Every returned :class:`~fatigue_posture.results.SolveResult` is re-checked by
:func:`fatigue_posture.task.recheck_posture`: the posture is re-simulated
joint by joint with the exact simulator, the constraints are re-evaluated,
and ``success`` is True only when IPOPT converged, the constraints hold, and
(converged formulation) the exact re-simulation agrees with the optimizer's T
within 1 %. A failed solve names the constraint that could not be met.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..body.model import HumanModel
from ..body.statics import feet_on_ground_posture
from ..limits import MAX_STARTS
from ..errors import InputError
from ..results import RESIM_REL_TOL, SolveResult
from ..task import Task, recheck_posture, resimulate
from .endurance import EnduranceProblem, build_forever_problem
from .feasibility import build_feasibility_stages, diagnose
from .nlp import FEASIBILITY_TOL, NLPRun

__all__ = ["solve", "initial_guess", "clear_random_posture", "DEFAULT_STARTS", "MAX_STARTS"]

#: default number of deterministic starts (``solve --starts``, ``[solver] starts``)
DEFAULT_STARTS = 4
#: largest number of starts accepted


_CLEAR_DRAWS = 100


def clear_random_posture(model: HumanModel, statics, task: Task, rng, lo, hi) -> np.ndarray:
    """A random posture (feet on the ground) whose body is clear of the box, when one is found in 100 draws.

    A start with the trunk through the box tends to end infeasible (IPOPT
    cannot pull the body out through the clearance rows); the draws come
    from ``rng``, so the starts stay deterministic.
    """
    q = feet_on_ground_posture(model, model.q_dict(rng.uniform(lo, hi)))
    if statics is None:
        return q
    center, size = (task.wrist_z, task.wrist_y), task.box_size_m
    for _ in range(_CLEAR_DRAWS):
        if float(np.min(np.asarray(statics.clearance(q, center, size)))) >= 0.0:
            return q
        q = feet_on_ground_posture(model, model.q_dict(rng.uniform(lo, hi)))
    return q


def initial_guess(problem: EnduranceProblem, model: HumanModel, task: Task, start: int, seed: int = 0, statics=None) -> np.ndarray:
    """Deterministic starting point ``start`` (0 = the paper's, Section 4.2).

    Start 0: q = 0, M_A = 0.6, M_R = 0.4, M_F = 0 on every control point,
    T = 10 s (all from the parameter file). Start k ≥ 1: joint angles drawn
    uniformly inside the bounds from ``numpy.random.default_rng(seed + k)``,
    the global translations then set so the ankle is on its ground point
    (redrawn, up to 100 times, while the body overlaps the box), and
    T drawn in [5, 60] s; for the paper formulation the control points are
    then a least-squares fit of the exact 3CC solution at that posture (so
    the start is consistent with the compartment equations).
    """
    disc = model.params.discretization
    lbx, ubx, _, _ = problem.bounds_for(model, task)
    qs = problem.x.slice("q")
    if start == 0:
        q = np.zeros(model.nq)
        T = disc.initial_guess_T
    else:
        rng = np.random.default_rng(seed + start)
        q = clear_random_posture(model, statics, task, rng, lbx[qs], ubx[qs])
        T = rng.uniform(5.0, 60.0)
    values = {"q": np.clip(q, lbx[qs], ubx[qs])}
    if problem.log_T:
        values["log_T"] = math.log(T)
    else:
        values["T"] = T
        m = problem.spline["control_points"]
        n = len(problem.fatigue_joints)
        P = np.empty((m, 3 * n))
        P[:, :n] = disc.initial_guess_MR
        P[:, n : 2 * n] = disc.initial_guess_MA
        P[:, 2 * n :] = disc.initial_guess_MF
        if start > 0:
            if statics is None:
                from ..body.statics import build_statics

                statics = build_statics(model)
            P = _fitted_control_points(problem, model, statics, task, values["q"], T, P)
        values["P"] = P.ravel(order="F")
    return problem.x.pack(values)


def _fitted_control_points(problem, model, statics, task, q, T, P):
    """Control points fitted to the exact 3CC solution of posture ``q`` over [0, T]."""
    from ..fatigue.splines import fit_control_points

    check = recheck_posture(model, statics, task, q, joints=problem.fatigue_joints)
    n = len(problem.fatigue_joints)
    m = problem.spline["control_points"]
    t = np.linspace(0.0, T, 20 * m)
    for i, j in enumerate(problem.fatigue_joints):
        tr = resimulate(task, j, check.target_load[j]).sample(t, continue_past_failure=True)
        fit = fit_control_points(t, np.column_stack([tr.MR, tr.MA, tr.MF]), T, m, problem.spline["degree"])
        fit = np.clip(fit, 0.0, 1.0)
        fit /= fit.sum(axis=1, keepdims=True)
        P[:, i], P[:, n + i], P[:, 2 * n + i] = fit.T
    return P


def _start_summary(k, run: NLPRun, T: float) -> dict:
    return {
        "start": k,
        "status": run.status,
        "success": run.feasible_optimum,
        "iterations": run.iterations,
        "wall_time_s": run.wall_time_s,
        "T": T,
        "max_violation": run.max_violation,
    }


def solve(
    problem: EnduranceProblem,
    model: HumanModel,
    statics,
    task: Task,
    starts: int = 1,
    seed: int = 0,
    progress: Callable[[int, int, dict], None] | None = None,
) -> SolveResult:
    """Solve ``problem`` for ``task`` from ``starts`` deterministic starting points.

    Args:
        problem: from :func:`fatigue_posture.optimize.endurance.build_problem`.
        model, statics: the model it was built from.
        task: the task (box, wrist, fatigue parameters, ranges).
        starts: number of starting points (start 0 is the paper's guess).
        seed: seed of the extra starting points.
        progress: called after each start with (k, starts, summary).

    Returns:
        The best converged start (largest T), re-checked; if none converged,
        the start with the smallest constraint violation, with
        ``success=False`` and a message naming the violated constraint.
    """
    task.validate()
    if isinstance(starts, bool) or not isinstance(starts, int) or not 1 <= starts <= MAX_STARTS:
        raise InputError(f"starts must be an integer in [1, {MAX_STARTS}], got {starts!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    p = problem.parameters(task)
    lbx, ubx, lbg, ubg = problem.bounds_for(model, task)
    if problem.log_T:
        forever = _held_forever(problem, model, statics, task, p, lbx, ubx, lbg, ubg)
        if forever is not None:
            return forever
    runs = []
    for k in range(starts):
        x0 = initial_guess(problem, model, task, k, seed, statics)
        run = problem.run(x0, p, lbx, ubx, lbg, ubg)
        summary = _start_summary(k, run, problem.q_and_T(run.x)[1])
        runs.append((summary, run))
        if progress:
            progress(k, starts, summary)
    good = [r for r in runs if r[0]["success"]]
    if good:
        best_T = max(r[0]["T"] for r in good)
        # among starts tied on T, prefer IPOPT's full convergence over "acceptable level"
        tied = [r for r in good if r[0]["T"] >= best_T * (1 - 1e-9)]
        summary, run = max(tied, key=lambda r: (r[0]["status"] == "Solve_Succeeded", r[0]["T"]))
    else:
        summary, run = min(runs, key=lambda r: r[0]["max_violation"])
    return _result(problem, model, statics, task, summary, run.x, run.violations, [r[0] for r in runs])


def _held_forever(problem, model, statics, task, p, lbx, ubx, lbg, ubg) -> SolveResult | None:
    """The converged formulation's first question: can the task be held forever?

    Solves the held-forever NLP; when some posture keeps every target load
    below its infinite-endurance limit (and the exact simulator confirms
    every joint holds forever), that posture is the answer, with
    ``endurance_time_s = inf``. Otherwise returns None and T is maximized.
    """
    if problem.forever is None:
        problem.forever = build_forever_problem(model, statics, problem.fatigue_joints, problem.fatigue_model)
    fp = problem.forever
    q_lo, q_hi = lbx[problem.x.slice("q")], ubx[problem.x.slice("q")]  # the task's posture bounds
    flbg, fubg = fp.constraint_bounds(task)
    flbx, fubx = fp.lbx.copy(), fp.ubx.copy()
    qs = fp.x.slice("q")
    flbx[qs], fubx[qs] = q_lo, q_hi
    q0 = np.clip(feet_on_ground_posture(model, {}), q_lo, q_hi)
    run = fp.run(fp.x.pack({"q": q0, "delta": 0.0}), p, flbx, fubx, flbg, fubg)
    delta = fp.x.unpack(run.x)["delta"][0]
    if not run.ipopt_success or delta <= 1e-6 or run.max_violation > FEASIBILITY_TOL:
        return None
    q = fp.x.unpack(run.x)["q"]
    x_main = problem.x.pack({"q": q, "log_T": math.log(problem.T_bounds[1])})
    viol = problem.violations(np.asarray(problem.g_function(x_main, p)).ravel(), lbg, ubg)
    summary = {
        "start": "forever",
        "status": run.status,
        "success": True,
        "iterations": run.iterations,
        "wall_time_s": run.wall_time_s,
        "T": math.inf,
        "max_violation": max(v[0] for v in viol.values()),
    }
    result = _result(problem, model, statics, task, summary, x_main, viol, [summary])
    return result if math.isinf(result.endurance_time_s) else None


def _result(problem: EnduranceProblem, model, statics, task, summary, x, viol, starts) -> SolveResult:
    q_vec, T = problem.q_and_T(x)
    check = recheck_posture(model, statics, task, q_vec, joints=problem.fatigue_joints, T=T)
    st = check.statics
    resim_T = check.endurance_s
    at_bound = T >= problem.T_bounds[1] * (1 - 1e-6)
    if at_bound and math.isinf(resim_T):
        T = math.inf  # the optimizer stopped at its T bound; the exact simulation holds forever
    failing, co_failing = check.failing_joint, check.co_failing_joints
    fc = dict(check.failure_condition)
    fc_opt = dict(fc)
    spline = {}
    if problem.formulation == "paper":
        m = problem.spline["control_points"]
        n = len(problem.fatigue_joints)
        P = problem.x.unpack(x)["P"].reshape((m, 3 * n), order="F")
        for i, j in enumerate(problem.fatigue_joints):
            fc_opt[j] = float(P[-1, i] + P[-1, n + i] - check.target_load[j])
            spline[j] = {"MR": P[:, i].tolist(), "MA": P[:, n + i].tolist(), "MF": P[:, 2 * n + i].tolist()}
        spline["_grid"] = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in problem.spline.items()}
    success = summary["success"]
    together = f" (together with {', '.join(co_failing[1:])})" if len(co_failing) > 1 else ""
    if success and math.isinf(T):
        message = "converged: the load can be held forever (every fatigue joint stays below its endurance limit)"
    elif success and at_bound:
        success = False
        message = (
            f"not an answer: T reached its upper bound {problem.T_bounds[1]:g} s but the exact re-simulation"
            f" fails at {resim_T:.3f} s"
        )
    elif success:
        message = (
            f"converged ({summary['status']}): T = {T:.3f} s, re-simulated {resim_T:.3f} s, "
            f"{failing} fails first{together}"
        )
    else:
        if not problem.feasibility_stages:
            problem.feasibility_stages.extend(build_feasibility_stages(model, statics))
        message = diagnose(problem, problem.feasibility_stages, model, statics, task, x, viol, len(starts), summary["status"])
    if success and not check.clears_box:  # the exact capsule–rectangle check vetoes the sampled constraint
        success = False
        message = f"not an answer: {check.clearance_message()}"
    if success and problem.formulation == "converged" and math.isfinite(T):
        if abs(T - resim_T) > RESIM_REL_TOL * resim_T:
            success = False
            message = (
                f"not an answer: the exact re-simulation ({resim_T:.4g} s) disagrees with the optimizer's"
                f" T = {T:.4g} s by more than {RESIM_REL_TOL:.0%}"
            )
    elif success and problem.formulation == "paper" and abs(T - resim_T) > 0.05 * resim_T:
        message += (
            f"; note: the exact re-simulation of this posture differs by {abs(T - resim_T) / resim_T:.0%}"
            " (discretization of the paper formulation)"
        )
    solver = {k: summary[k] for k in ("status", "success", "iterations", "wall_time_s")}
    inputs = {
        "task": task.to_dict(),
        "problem": dict(problem.builder_args),
        "starts": len(starts),
        "urdf": str(model.urdf_path),
    }
    return SolveResult(
        formulation=problem.formulation,
        success=success,
        message=message,
        endurance_time_s=T,
        resimulated_endurance_time_s=resim_T,
        failing_joint=failing,
        co_failing_joints=co_failing,
        joint_endurance_s=check.joint_endurance_s,
        q=st.q,
        segment_angles_rad=st.segment_angles_rad,
        torques=st.torques,
        target_load=check.target_load,
        failure_condition=fc,
        failure_condition_optimizer=fc_opt,
        zmp_z_m=st.zmp_z_m,
        ground_reaction=st.ground_reaction,
        frames=st.frames,
        com=st.com,
        solver=solver,
        starts=starts,
        inputs=inputs,
        spline=dict(spline),
    )
