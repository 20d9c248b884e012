"""The answer of an endurance solve: the kept run re-checked exactly (:func:`make_result`) and described.

The posture is re-simulated joint by joint (:func:`fatigue_posture.task.recheck_posture`), with the constraints and the
exact body–box clearance; ``success`` needs IPOPT converged, the constraints held and T within
:data:`~fatigue_posture.results.RESIM_REL_TOL` (1 %) of the exact re-simulation (for the paper formulation a larger gap
is its discretization error, stated in the message). A failed solve names the constraint that could not be met.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..results import RESIM_REL_TOL, SolveResult
from ..task import recheck_posture
from .endurance import EnduranceProblem
from .feasibility import build_feasibility_stages, diagnose
from .nlp import NLPRun
from .posture import checked_statics, posture_bounds

__all__ = ["make_result", "start_summary", "best_run", "discretization_error"]


def discretization_error(T: float, resim_T: float) -> float:
    """|T − T_exact| / T_exact of an answer (inf when the exact re-simulation is 0 or only one is infinite)."""
    if math.isinf(T) and math.isinf(resim_T):
        return 0.0
    if resim_T <= 0 or math.isinf(T) or math.isinf(resim_T):
        return math.inf
    return abs(T - resim_T) / resim_T


def start_summary(k: int | str, run: NLPRun, T: float) -> dict:
    """One start's record in a result's ``starts``: IPOPT's verdict, the effort, T (s) and the largest violation."""
    return {"start": k, "status": run.status, "success": run.feasible_optimum, "iterations": run.iterations,
            "wall_time_s": run.wall_time_s, "T": T, "max_violation": run.max_violation}


def best_run(runs: Sequence[tuple]) -> tuple:
    """The kept (summary, run) pair: the largest converged T, else the smallest violation."""
    good = [r for r in runs if r[0]["success"]]
    if good:
        best_T = max(r[0]["T"] for r in good)
        # among starts tied on T, prefer IPOPT's full convergence over "acceptable level"
        tied = [r for r in good if r[0]["T"] >= best_T * (1 - 1e-9)]
        return max(tied, key=lambda r: (r[0]["status"] == "Solve_Succeeded", r[0]["T"]))
    return min(runs, key=lambda r: r[0]["max_violation"])


def urdf_limits_applied(model) -> dict:
    """``{"urdf_limits": {joint: {bound: value}}}`` for the URDF limits tighter than Table 4 (the ones that applied); ``{}`` if none."""
    lo, hi = model.limits()
    applied = {n: {b: float((lo if b == "lower" else hi)[k]) for b, src in model.limit_sources()[n].items() if src == "urdf"}
               for k, n in enumerate(model.joint_names)}
    return {"urdf_limits": {n: v for n, v in applied.items() if v}} if any(applied.values()) else {}


def make_result(problem: EnduranceProblem, model, statics, task, summary: dict, x, viol: dict, starts: list) -> SolveResult:
    """The re-checked :class:`SolveResult` of solution ``x`` (summary: the kept run; starts: every run's summary)."""
    q_vec, T = problem.q_and_T(x)
    q_vec = np.clip(q_vec, *posture_bounds(model, task))  # IPOPT may end 1e-8 outside a bound (bound_relax_factor); the answer is inside
    check = recheck_posture(model, statics, task, q_vec, joints=problem.fatigue_joints, T=T)
    st = checked_statics(check)
    resim_T = check.endurance_s
    at_bound = T >= problem.T_bounds[1] * (1 - 1e-6)
    if at_bound and math.isinf(resim_T):
        T = math.inf  # the optimizer stopped at its T bound; the exact simulation holds forever
    fc = dict(check.failure_condition)
    fc_opt, spline = dict(fc), {}
    if problem.formulation == "paper":  # the failure condition as the optimizer sees it: RC(T) − TL from the last control points
        m, n = problem.spline["control_points"], len(problem.fatigue_joints)
        P = problem.x.unpack(x)["P"].reshape((m, 3 * n), order="F")
        for i, j in enumerate(problem.fatigue_joints):
            fc_opt[j] = float(P[-1, i] + P[-1, n + i] - check.target_load[j])
            spline[j] = {"MR": P[:, i].tolist(), "MA": P[:, n + i].tolist(), "MF": P[:, 2 * n + i].tolist()}
        spline["_grid"] = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in problem.spline.items()}
    success, message = _verdict(problem, summary, T, resim_T, at_bound, check)
    if not success and not summary["success"]:
        if not problem.feasibility_stages:
            problem.feasibility_stages.extend(build_feasibility_stages(model, statics))
        message = diagnose(problem, problem.feasibility_stages, model, statics, task, x, viol, len(starts), summary["status"])
    inputs = {"task": task.to_dict(), "problem": dict(problem.builder_args), "starts": len(starts), "urdf": str(model.urdf_path),
              "search": {"method": "local"}, **urdf_limits_applied(model)}
    return SolveResult(
        formulation=problem.formulation, success=success, message=message, endurance_s=T, resimulated_endurance_s=resim_T,
        failing_joint=check.failing_joint, failing_joints=check.failing_joints, joint_endurance_s=check.joint_endurance_s,
        q=st.q, segment_angles_rad=st.segment_angles_rad, torques=st.torques, target_load=check.target_load,
        failure_condition=fc, failure_condition_optimizer=fc_opt, zmp_z_m=st.zmp_z_m, ground_reaction=st.ground_reaction,
        frames=st.frames, com=st.com, solver={k: summary[k] for k in ("status", "success", "iterations", "wall_time_s")},
        starts=starts, inputs=inputs, spline=dict(spline))


def _verdict(problem: EnduranceProblem, summary: dict, T: float, resim_T: float, at_bound: bool, check) -> tuple[bool, str]:
    """``(success, message)`` of a kept run re-checked exactly (module docstring); "" for a failed run (diagnosed by the caller)."""
    co_failing = check.failing_joints
    together = f" (together with {', '.join(co_failing[1:])})" if len(co_failing) > 1 else ""
    if not summary["success"]:
        return False, ""
    if math.isinf(T):
        message = "converged: the load can be held forever (every fatigue joint stays below its endurance limit)"
    elif at_bound:
        return False, (f"not an answer: T reached its upper bound {problem.T_bounds[1]:g} s but the exact re-simulation"
                       f" fails at {resim_T:.3f} s")
    else:
        message = (f"converged ({summary['status']}): T = {T:.3f} s, re-simulated {resim_T:.3f} s,"
                   f" {check.failing_joint} fails first{together}")
    if not check.clears_box:  # the exact capsule–rectangle check vetoes the sampled constraint
        return False, f"not an answer: {check.clearance_message()}"
    if problem.formulation == "converged" and math.isfinite(T):
        if abs(T - resim_T) > RESIM_REL_TOL * resim_T:
            return False, (f"not an answer: the exact re-simulation ({resim_T:.4g} s) disagrees with the optimizer's"
                           f" T = {T:.4g} s by more than {RESIM_REL_TOL:.0%}")
    elif problem.formulation == "paper" and discretization_error(T, resim_T) > RESIM_REL_TOL:
        return False, (f"not an answer: discretization error {discretization_error(T, resim_T):.1%} (the optimizer's T = {T:.4g} s,"
                       f" the exact re-simulation of its posture {resim_T:.4g} s; more than {RESIM_REL_TOL:.0%}); try more"
                       " --grid-points and --control-points, or --formulation converged")
    return True, message
