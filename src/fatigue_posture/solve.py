"""Solving a built posture–fatigue NLP, with deterministic multi-start and re-checks.

Every returned :class:`~fatigue_posture.results.SolveResult` is re-checked:
the posture is re-simulated joint by joint with the exact 3CC simulator
(:func:`fatigue_posture.fatigue.simulate_constant_load`), the constraint
values are recomputed, and ``success`` is True only when IPOPT converged and
the constraints hold. A failed solve names the constraint group with the
largest violation.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from typing import Callable

import numpy as np

from .fatigue import ThreeCompartmentParams, simulate_constant_load, target_load
from .model import HumanModel
from .problem import BuiltProblem, Task
from .results import SolveResult
from .statics import Statics, build_statics, feet_on_ground_posture

__all__ = ["solve", "initial_guess", "resimulate", "fatigue_histories"]

_FEAS_TOL = 1e-6  # constraint violation accepted as feasible (scaled units of each group)
_TL_MIN = 1e-12  # smallest target load passed to the exact simulator
_CO_FAIL_REL = 1e-4
_RESIM_REL_TOL = 0.01  # converged formulation: optimizer T and exact re-simulation must agree  # joints failing within 0.01 % of the first are reported as failing together


def initial_guess(
    problem: BuiltProblem, model: HumanModel, task: Task, start: int, seed: int = 0, statics: Statics | None = None
) -> np.ndarray:
    """Deterministic starting point ``start`` (0 = the paper's, Section 4.2).

    Start 0: q = 0, M_A = 0.6, M_R = 0.4, M_F = 0 on every control point,
    T = 10 s (all from the parameter file). Start k ≥ 1: joint angles drawn
    uniformly inside the bounds from ``numpy.random.default_rng(seed + k)``,
    the global translations then set so the ankle is on its ground point, and
    T drawn in [5, 60] s; for the paper formulation the control points are
    then a least-squares fit of the exact 3CC solution at that posture (so
    the start is consistent with the compartment equations).
    """
    disc = model.params.discretization
    lbx, ubx, _, _ = problem.bounds_for(model, task)
    nq = model.nq
    x0 = np.zeros(problem.nx)
    if start == 0:
        q = np.zeros(nq)
        T = disc.initial_guess_T
    else:
        rng = np.random.default_rng(seed + start)
        q = rng.uniform(lbx[:nq], ubx[:nq])
        q = feet_on_ground_posture(model, model.q_dict(q))
        T = rng.uniform(5.0, 60.0)
    x0[:nq] = np.clip(q, lbx[:nq], ubx[:nq])
    x0[-1] = math.log(T) if problem.log_T else T
    if problem.formulation == "paper":
        m = problem.spline["control_points"]
        n = len(problem.fatigue_joints)
        P = np.empty((m, 3 * n))
        P[:, :n] = disc.initial_guess_MR
        P[:, n : 2 * n] = disc.initial_guess_MA
        P[:, 2 * n :] = disc.initial_guess_MF
        if start > 0:
            P = _fitted_control_points(problem, model, statics or build_statics(model), task, x0[:nq], T, P)
        x0[nq:-1] = P.ravel(order="F")
    return x0


def _fitted_control_points(problem, model, statics, task, q, T, P):
    """Control points fitted to the exact 3CC solution of posture ``q`` over [0, T]."""
    from .splines import fit_control_points

    tau = np.asarray(statics.statics(q, task.box_mass)[0]).ravel()
    lo, hi = model.torque_limits()
    n = len(problem.fatigue_joints)
    m = problem.spline["control_points"]
    t = np.linspace(0.0, T, 20 * m)
    for i, j in enumerate(problem.fatigue_joints):
        k = model.index(j)
        sim = resimulate(task, j, float(target_load(tau[k], lo[k], hi[k])))
        tr = sim.sample(t, continue_past_failure=True)
        fit = fit_control_points(t, np.column_stack([tr.MR, tr.MA, tr.MF]), T, m, problem.spline["degree"])
        fit = np.clip(fit, 0.0, 1.0)
        fit /= fit.sum(axis=1, keepdims=True)
        P[:, i], P[:, n + i], P[:, 2 * n + i] = fit.T
    return P


def _violations(problem: BuiltProblem, g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> dict[str, tuple[float, int]]:
    """Constraint group → (largest violation, index within the group)."""
    out = {}
    viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
    for name, (sl, _) in problem.groups.items():
        v = viol[sl]
        k = int(np.argmax(v)) if v.size else 0
        out[name] = (float(v[k]) if v.size else 0.0, k)
    return out


def _describe_violation(problem: BuiltProblem, model: HumanModel, name: str, k: int, value: float) -> str:
    desc = problem.groups[name][1]
    detail = ""
    if name == "torque_limits":
        detail = f" at the {model.joint_names[k]} joint"
    elif name == "failure_margin":
        detail = f" at the {problem.fatigue_joints[k]} joint"
    elif name == "wrist":
        detail = f" ({'z' if k == 0 else 'y'} off by {value:.3g} m)"
    return f"cannot meet {desc}{detail}; violation {value:.3g}"


def _diagnose(problem, model, statics, task, summary, viol, n_starts) -> str:
    """One line saying which constraint no start could meet, or that the solver did not converge.

    Three nested posture problems (reach; + balance; + strength) are solved
    from two starting points; the first without a feasible point names the
    reason. All solvers here are local: "no feasible posture found" means
    none was found, not a proof that none exists.
    """
    from .problem import _posture_bounds, build_feasibility_stages

    if not problem.feasibility_stages:
        problem.feasibility_stages.extend(build_feasibility_stages(model, statics))
    lbx, ubx = _posture_bounds(model, task)
    p = [task.box_mass, task.wrist_z, task.wrist_y]
    guesses = [feet_on_ground_posture(model, {}), np.clip(np.zeros(model.nq), lbx, ubx)]
    for stage in problem.feasibility_stages:
        lbg, ubg = stage.lbg.copy(), stage.ubg.copy()
        if "zmp" in stage.groups:
            lbg[stage.groups["zmp"][0]], ubg[stage.groups["zmp"][0]] = task.support
        best = None
        for x0 in guesses:
            sol = stage.solver(x0=np.clip(x0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            g = np.asarray(sol["g"]).ravel()
            v = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
            if best is None or v.max() < best[0].max():
                best = (v, np.asarray(sol["x"]).ravel())
        v, x = best
        if v.max() > _FEAS_TOL:
            name, sl = max(((n, sl) for n, (sl, _) in stage.groups.items()), key=lambda ns: v[ns[1]].max())
            k = int(np.argmax(v[sl]))
            detail = _describe_violation(problem, model, name, k, float(v[sl][k]))
            return f"no feasible posture found: {stage.reason}; the closest point found misses: {detail}"
        guesses = [x]
    # the posture constraints alone can be met: look at the fatigue side at the solver's best point
    q = np.asarray(problem.unpack(summary["x"])[0]).ravel() if "x" in summary else None
    rc0 = task.initial_state[0] + task.initial_state[1]
    if q is not None and rc0 < 1.0:
        tau = np.asarray(statics.statics(q, task.box_mass)[0]).ravel()
        lo, hi = model.torque_limits()
        for j in problem.fatigue_joints:
            k = model.index(j)
            tl = float(target_load(tau[k], lo[k], hi[k]))
            if tl > rc0:
                return (
                    f"no feasible posture found: the initial fatigue state leaves RC(0) = {rc0:.3g} of strength,"
                    f" below the target load of the {j} ({tl:.3g}) at the closest posture found"
                )
    name, (value, k) = max(viol.items(), key=lambda kv: kv[1][0])
    return (
        f"not converged: no start of {n_starts} reached a feasible optimum (best: IPOPT {summary['status']},"
        f" largest violation {value:.3g} in {problem.groups[name][1]}); the posture constraints alone can be met"
    )


def resimulate(task: Task, joint: str, TL: float):
    """Exact 3CC solution of one joint under the constant load ``TL``.

    Eq. 14 gives TL ≥ 0; an unloaded joint (TL = 0, outside the simulator's
    (0, 1]) is simulated at TL = 1e-12, which it holds forever.
    """
    F, R = task.fatigue[joint]
    p = ThreeCompartmentParams(F=F, R=R, L_D=task.L_D, L_R=task.L_R, joint=joint)
    return simulate_constant_load(min(max(TL, _TL_MIN), 1.0), p, tuple(task.initial_state))


def solve(
    problem: BuiltProblem,
    model: HumanModel,
    statics: Statics,
    task: Task,
    starts: int = 1,
    seed: int = 0,
    progress: Callable[[int, int, dict], None] | None = None,
) -> SolveResult:
    """Solve ``problem`` for ``task`` from ``starts`` deterministic starting points.

    Args:
        problem: from :func:`fatigue_posture.problem.build_problem`.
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
    if starts < 1:
        raise ValueError(f"starts must be >= 1, got {starts}")
    p = task.parameter_vector(problem.fatigue_joints)
    lbx, ubx, lbg, ubg = problem.bounds_for(model, task)
    if problem.log_T:
        forever = _held_forever(problem, model, statics, task, p, lbx, ubx, lbg, ubg)
        if forever is not None:
            return forever
    runs = []
    for k in range(starts):
        x0 = initial_guess(problem, model, task, k, seed, statics)
        t0 = time.perf_counter()
        sol = problem.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        wall = time.perf_counter() - t0
        stats = problem.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        T_k = float(problem.unpack(x)[1])
        viol = _violations(problem, g, lbg, ubg)
        worst = max(viol.items(), key=lambda kv: kv[1][0])
        summary = {
            "start": k,
            "status": stats["return_status"],
            "success": bool(stats["success"]) and worst[1][0] <= _FEAS_TOL,
            "iterations": int(stats.get("iter_count", 0)),
            "wall_time_s": wall,
            "T": T_k,
            "max_violation": worst[1][0],
        }
        runs.append((summary, x, viol))
        if progress:
            progress(k, starts, summary)
    good = [r for r in runs if r[0]["success"]]
    if good:
        best_T = max(r[0]["T"] for r in good)
        # among starts tied on T, prefer IPOPT's full convergence over "acceptable level"
        tied = [r for r in good if r[0]["T"] >= best_T * (1 - 1e-9)]
        summary, x, viol = max(tied, key=lambda r: (r[0]["status"] == "Solve_Succeeded", r[0]["T"]))
    else:
        summary, x, viol = min(runs, key=lambda r: r[0]["max_violation"])
    return _result(problem, model, statics, task, summary, x, viol, runs)


def _held_forever(problem, model, statics, task, p, lbx, ubx, lbg, ubg) -> SolveResult | None:
    """The converged formulation's first question: can the task be held forever?

    Solves :func:`fatigue_posture.problem.build_forever_problem`; when some
    posture keeps every target load below its infinite-endurance limit (and
    the exact simulator confirms every joint holds forever), that posture is
    the answer, with ``endurance_time_s = inf``. Otherwise returns None and
    T is maximized as usual.
    """
    from .problem import build_forever_problem

    if not problem.forever:
        problem.forever.update(build_forever_problem(model, statics, problem.fatigue_joints))
    fp = problem.forever
    nq = model.nq
    flbg, fubg = fp["lbg"].copy(), fp["ubg"].copy()
    zmp = fp["groups"]["zmp"][0]
    flbg[zmp], fubg[zmp] = task.support
    q0 = np.clip(feet_on_ground_posture(model, {}), lbx[:nq], ubx[:nq])
    t0 = time.perf_counter()
    sol = fp["solver"](
        x0=np.append(q0, 0.0), p=p, lbx=np.append(lbx[:nq], -1.0), ubx=np.append(ubx[:nq], 1.0), lbg=flbg, ubg=fubg
    )
    wall = time.perf_counter() - t0
    stats = fp["solver"].stats()
    x = np.asarray(sol["x"]).ravel()
    g = np.asarray(sol["g"]).ravel()
    if not stats["success"] or x[-1] <= 1e-6 or np.max(np.maximum(np.maximum(flbg - g, g - fubg), 0)) > _FEAS_TOL:
        return None
    q = x[:nq]
    x_main = np.append(q, math.log(problem.T_bounds[1]))
    g_main = np.asarray(problem.g_function(x_main, p)).ravel()
    viol = _violations(problem, g_main, lbg, ubg)
    summary = {
        "start": "forever",
        "status": stats["return_status"],
        "success": True,
        "iterations": int(stats["iter_count"]),
        "wall_time_s": wall,
        "T": math.inf,
        "max_violation": max(v[0] for v in viol.values()),
    }
    result = _result(problem, model, statics, task, summary, x_main, viol, [(summary, x_main, viol)])
    return result if math.isinf(result.endurance_time_s) else None


def _result(problem, model, statics, task, summary, x, viol, runs) -> SolveResult:
    q_vec, T = (np.asarray(v).ravel() for v in problem.unpack(x))
    T = float(T[0])
    st = statics.evaluate(q_vec, task.box_mass)
    lo, hi = model.torque_limits()
    joint_T, tl, fc = {}, {}, {}
    for j in problem.fatigue_joints:
        k = model.index(j)
        tl[j] = float(target_load(st.torques[j], lo[k], hi[k]))
        sim = resimulate(task, j, tl[j])
        joint_T[j] = sim.endurance_time_s
        tr = sim.sample([T], continue_past_failure=True)
        fc[j] = float(tr.RC[0] - tl[j])
    resim_T = min(joint_T.values())
    at_bound = T >= problem.T_bounds[1] * (1 - 1e-6)
    if at_bound and math.isinf(resim_T):
        T = math.inf  # the optimizer stopped at its T bound; the exact simulation holds forever
    failing = min(joint_T, key=joint_T.get) if math.isfinite(min(joint_T.values())) else ""
    co_failing = sorted(
        (j for j, t in joint_T.items() if t <= resim_T * (1 + _CO_FAIL_REL)), key=joint_T.get
    ) if math.isfinite(resim_T) else []
    fc_opt = dict(fc)
    spline = {}
    if problem.formulation == "paper":
        m = problem.spline["control_points"]
        n = len(problem.fatigue_joints)
        P = x[model.nq : -1].reshape((m, 3 * n), order="F")
        for i, j in enumerate(problem.fatigue_joints):
            fc_opt[j] = float(P[-1, i] + P[-1, n + i] - tl[j])
            spline[j] = {"MR": P[:, i].tolist(), "MA": P[:, n + i].tolist(), "MF": P[:, 2 * n + i].tolist()}
        spline["_grid"] = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in problem.spline.items()}
    success = summary["success"]
    if success:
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
        message = _diagnose(problem, model, statics, task, dict(summary, x=x), viol, len(runs))
    if success and problem.formulation == "converged" and math.isfinite(T):
        if abs(T - resim_T) > _RESIM_REL_TOL * resim_T:
            success = False
            message = (
                f"not an answer: the exact re-simulation ({resim_T:.4g} s) disagrees with the optimizer's"
                f" T = {T:.4g} s by more than {_RESIM_REL_TOL:.0%}"
            )
    elif success and problem.formulation == "paper" and abs(T - resim_T) > 0.05 * resim_T:
        message += (
            f"; note: the exact re-simulation of this posture differs by {abs(T - resim_T) / resim_T:.0%}"
            " (discretization of the paper formulation)"
        )
    solver = {k: summary[k] for k in ("status", "success", "iterations", "wall_time_s")}
    inputs = json.loads(
        json.dumps(
            {
                "task": {k: (dict(v) if hasattr(v, "items") else v) for k, v in asdict(task).items()},
                "problem": dict(problem.builder_args),
                "starts": len(runs),
                "urdf": str(model.urdf_path),
            }
        )
    )
    return SolveResult(
        formulation=problem.formulation,
        success=success,
        message=message,
        endurance_time_s=T,
        resimulated_endurance_time_s=resim_T,
        failing_joint=failing,
        co_failing_joints=co_failing,
        joint_endurance_s=joint_T,
        q=st.q,
        segment_angles_rad=st.segment_angles_rad,
        torques=st.torques,
        target_load=tl,
        failure_condition=fc,
        failure_condition_optimizer=fc_opt,
        zmp_z_m=st.zmp_z_m,
        ground_reaction=st.ground_reaction,
        frames=st.frames,
        com=st.com,
        solver=solver,
        starts=[r[0] for r in runs],
        inputs=inputs,
        spline=spline,
    )


def fatigue_histories(result: SolveResult, n: int = 600, t_end: float | None = None) -> dict:
    """Exact compartment histories of every fatigue joint of a result (for plots and animations).

    Args:
        result: a solve result (its ``inputs["task"]`` gives the fatigue parameters).
        n: samples on [0, t_end] (switch times are added).
        t_end: s; default the optimizer's endurance time T.

    Returns:
        joint → :class:`fatigue_posture.fatigue.Trajectory` (``t``, ``MR``, ``MA``, ``MF``,
        ``RC``), plus the constant target load under key ``(joint, "TL")``.
    """
    from .problem import Task

    task = Task.from_dict(result.inputs["task"])
    t_end = result.endurance_time_s if t_end is None else t_end
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"cannot sample histories up to t_end = {t_end} s")
    out = {}
    for joint, tl in result.target_load.items():
        out[joint] = resimulate(task, joint, tl).dense(n, t_end, continue_past_failure=True)
        out[(joint, "TL")] = tl
    return out
