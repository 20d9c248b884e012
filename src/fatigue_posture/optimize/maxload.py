"""Maximum acceptable load: the heaviest box that can be held for a required time.

The NLP (converged formulation): maximize m over (q, m) s.t. the posture constraints (Eq. 26–30, 36–38) with the box
mass a variable and RC_i(T_req) − TL_i ≥ 0 for every fatigue joint (exact closed-form failure margin); T_req, the
wrist, the fatigue parameters and the initial state are NLP parameters (one built NLP serves a whole curve).
:func:`max_load_bisection` cross-checks by bisection on m with :func:`fatigue_posture.optimize.solve.solve`.

Every answer is re-checked at its mass (:func:`fatigue_posture.task.recheck_posture`): ``success`` needs the exact
endurance ≥ T_req (relative 1e-6) and the constraints held. The NLP's margin, met to ~1e-10, can miss T_req exactly:
near the infinite-endurance limit (T_req ≳ 1e4 s) 1e-10 of margin is seconds, and the fatigued compartment overshoots
its steady state so RC can dip below the load before T_req (the paper's case: endurance jumps from ≈ 1.4e4 s to "held
forever" within 0.02 kg); for T_req ≲ 0.01 s 1e-6 is below the margin's resolution. Then the mass is lowered at the
same posture by bisection (:func:`polish_mass`) until the exact simulation and every NLP constraint hold, said so.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from collections.abc import Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from ..body.model import GLOBAL_JOINTS, HumanModel
from ..errors import InputError
from ..limits import MAX_MASS_KG
from ..fatigue.models import DEFAULT_FATIGUE_MODEL, get_fatigue_model
from ..results import MaxLoadResult
from ..results.checks import MAX_LOAD_RESIM_REL
from ..task import Task, recheck_posture
from .endurance import build_problem, initial_state_symbols, joint_fatigue_symbols
from .feasibility import build_feasibility_stages, posture_infeasibility
from .nlp import FEASIBILITY_TOL, BuiltNLP, Layout, built_once, ipopt_options, solver_fields, task_parameter_layout
from .polish import DEFAULT_CANDIDATES, TRUST_RADIUS_STEPS, Polisher
from .search import DEFAULT_GRID_POINTS, coverage, grid_candidates, search_grid
from .starts import check_search_args, clear_random_posture
from .posture import checked_statics, fatigue_joints_of, joint_target_loads, posture_bounds, posture_constraints, regularization

__all__ = ["build_max_load_problem", "max_load", "max_load_curve", "max_load_bisection", "polish_mass", "MAX_MASS_KG"]

_M_SCALE = 10.0
_RESIM_REL_TOL = MAX_LOAD_RESIM_REL  # the answer's re-check, shared with the check of a loaded file
_ACTIVE_TOL = 1e-6


def build_max_load_problem(model: HumanModel, statics, fatigue_joints: Sequence[str] | None = None, regularization_weight: float = 1e-6,
                           ipopt_options_override: Mapping[str, object] | None = None, fatigue_model: str = DEFAULT_FATIGUE_MODEL,
                           clearance: bool = True) -> BuiltNLP:
    """Build the NLP "maximize m s.t. posture constraints and RC_i(T_req) ≥ TL_i" (module docstring).

    Variables ``q``, ``box_mass_kg``; parameters ``required_endurance``, ``wrist`` and the fatigue blocks of :meth:`Task.nlp_values`.
    """
    fm, joints = get_fatigue_model(fatigue_model), fatigue_joints_of(model, fatigue_joints)
    p_layout = task_parameter_layout(fm, len(joints), first=(("required_endurance", 1), ("wrist", 2), ("box_size", 2)))
    par, P = p_layout.symbols("p")
    T = P["required_endurance"]
    q, m = ca.SX.sym("q", model.nq), ca.SX.sym("m")
    tau, groups = posture_constraints(model, statics, q, m, P["wrist"][0], P["wrist"][1], P["box_size"], clearance=clearance)
    margins = [fm.failure_margin(T, tl, jp, initial_state_symbols(P))
               for tl, jp in zip(joint_target_loads(model, tau, joints), joint_fatigue_symbols(fm, P, joints))]
    groups.append(("failure_margin", ca.vertcat(*margins), 0.0, np.inf, "residual capacity ≥ target load at the required time (Eq. 35)",
                   joints))
    f = -m / _M_SCALE + regularization(model, q, regularization_weight)
    opts = ipopt_options(ipopt_options_override, tol=1e-10, constr_viol_tol=1e-10, acceptable_iter=None, linear_solver=None)
    q_lo, q_hi = model.limits()
    return BuiltNLP(name="max_load", x=Layout.of(("q", model.nq), ("box_mass_kg", 1)), p=p_layout, lbx=np.append(q_lo, 0.0),
                    ubx=np.append(q_hi, MAX_MASS_KG), fatigue_joints=joints, extras={"fatigue_model": fm.name, "clearance": clearance},
                    **solver_fields("max_load", ca.vertcat(q, m), par, f, groups, opts))


def _task_for(model: HumanModel, task: Task | None, wrist) -> Task:
    task = task or Task.from_params(model.params)
    if wrist is not None:
        z, y = (float(v) for v in wrist)
        task = replace(task, wrist_z_m=z, wrist_y_m=y)  # checked as it is made
    return task


def lean_max_load_problem(problem: BuiltNLP, model, statics) -> BuiltNLP:
    """The max-load NLP without the clearance rows (built on first use; the global search polishes with it)."""
    return built_once(problem.extras, "lean", lambda: build_max_load_problem(
        model, statics, problem.fatigue_joints, fatigue_model=problem.extras["fatigue_model"], clearance=False))


def _check_required_time(t) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t > 0):
        raise InputError(f"required endurance must be a positive finite number of seconds, got {t}")
    return float(t)


def max_load(model: HumanModel, statics, required_endurance_s: float, wrist: tuple[float, float] | None = None, *,
             task: Task | None = None, problem: BuiltNLP | None = None, starts: int = 0, seed: int = 0,
             warm_start: np.ndarray | None = None, bisection_check: bool = False, search: str = "global",
             grid_points: int = DEFAULT_GRID_POINTS, candidates: int = DEFAULT_CANDIDATES) -> MaxLoadResult:
    """The heaviest box that can be held for ``required_endurance_s`` and the posture to use.

    With ``search="global"`` every :func:`~fatigue_posture.optimize.search.search_grid` posture is scored by its largest
    mass in closed form and the distinct best are polished by the NLP (trust region, then free; lean unless the box enters).

    Args:
        wrist: (z, y) wrist position, m (default: the task's). problem: a built max-load NLP (default: built here).
        task: fatigue parameters, initial state, ranges and support (default: the paper's); its box mass is ignored.
        starts: extra multi-start points (0: q = 0, m = 10 kg; more: seeded random); the only ones (≥ 1) when local.
        warm_start: x = (q, m) of a previous answer, polished too.
        bisection_check: also run :func:`max_load_bisection` (global) and store its mass.
        search, grid_points, candidates: as for :func:`fatigue_posture.optimize.solve.solve`.
    """
    T_req = _check_required_time(required_endurance_s)
    check_search_args(starts, seed, search, grid_points, candidates)
    task = _task_for(model, task, wrist)
    problem = problem or build_max_load_problem(model, statics, task.fatigue_joints, fatigue_model=task.fatigue_model)
    p = problem.p.pack({**task.nlp_values(problem.fatigue_joints), "required_endurance": T_req})
    full_b = problem.bounds_for(model, task)
    t0 = time.perf_counter()
    grid = search_grid(model, statics, task, problem.fatigue_joints, *posture_bounds(model, task), grid_points, seed=seed,
                       required_endurance_s=T_req) if search == "global" else None
    t_grid = time.perf_counter() - t0
    lean = lean_max_load_problem(problem, model, statics)  # the lean NLP first (:class:`~.polish.Polisher` over (q, m))
    step = min((s for s in (grid.steps_rad if grid is not None else ()) if s > 0), default=0.0)
    pol = Polisher(problem, lean, model, p, full_b, lean.bounds_for(model, task), TRUST_RADIUS_STEPS * step,
                   lambda q, m: problem.x.pack({"q": q, "box_mass_kg": min(max(m, 0.0), MAX_MASS_KG)}),
                   lambda nlp, x: float(nlp.x.unpack(x)["box_mass_kg"][0]), key="box_mass_kg")
    jobs = _jobs(model, statics, task, problem, full_b, grid, candidates, warm_start, starts, seed)
    recs = [pol.polish(label, q, m, trust=trust and m > 0) for label, q, m, trust in jobs]
    wall = sum(r["wall_time_s"] for r in pol.runs)
    best = max(recs, key=lambda r: (r[0]["success"], r[0]["box_mass_kg"] if r[0]["success"] else -r[0]["max_violation"]))
    res = _result(model, statics, problem, task, T_req, best[3], p, *full_b[2:], wall)
    if grid is not None:
        best_mass = float(np.max(grid.score)) if np.isfinite(grid.score).any() else None
        res.search = coverage(grid, len(recs), t_grid, time.perf_counter() - t0, grid_best_mass_kg=best_mass)
    if bisection_check:  # the converged endurance NLP of the max-load NLP's joints, built on first use
        endurance = built_once(problem.extras, "endurance", lambda: build_problem(
            model, statics, "converged", fatigue_joints=problem.fatigue_joints, fatigue_model=problem.extras["fatigue_model"]))
        res.bisection_mass_kg = max_load_bisection(model, statics, T_req, task=task, problem=endurance)
    return res


def _jobs(model, statics, task: Task, problem: BuiltNLP, full_b, grid, candidates: int, warm_start, starts: int, seed: int) -> list:
    """``(label, q, mass guess, trust region)`` of every polish: the grid candidates, the warm start, the multi-starts
    (q = standing, m = 10 kg, then seeded random postures clear of the box)."""
    jobs = [(f"grid {k + 1}", c.q, c.score, True) for k, c in enumerate(grid_candidates(grid, candidates))] if grid else []
    lbx, ubx = full_b[0], full_b[1]
    extra = [warm_start] if warm_start is not None else []
    extra += [problem.x.pack({"q": np.zeros(model.nq), "box_mass_kg": 10.0})] if starts else []
    for k in range(1, starts):
        rng = np.random.default_rng(seed + k)
        q = clear_random_posture(model, statics, task, rng, lbx[: model.nq], ubx[: model.nq])
        extra.append(problem.x.pack({"q": q, "box_mass_kg": rng.uniform(1.0, 40.0)}))
    for k, x0 in enumerate(extra):
        v = problem.x.unpack(np.clip(x0, lbx, ubx))
        jobs.append((f"start {k}", v["q"], float(v["box_mass_kg"][0]), False))
    if not jobs:
        jobs.append(("standing", np.clip(np.zeros(model.nq), *posture_bounds(model, task)), 10.0, False))
    return jobs


def _fmt_s(t: float) -> str:
    return "held forever" if not math.isfinite(t) else f"{t:.7g} s"


def polish_mass(model, statics, problem: BuiltNLP, task: Task, T_req: float, q, m_hi: float, p, lbg, ubg, tol_kg: float = 1e-9):
    """The largest mass ≤ ``m_hi`` that holds ``T_req`` at the fixed posture ``q`` (bisection; module docstring).

    A mass counts when the exact re-simulation holds for ``T_req`` and every constraint of ``problem`` holds within
    :data:`~fatigue_posture.optimize.nlp.FEASIBILITY_TOL`. Returns ``(mass, check)``, None when even an empty hand fails.
    """

    def verified(m: float):
        g = problem.g_values(problem.x.pack({"q": q, "box_mass_kg": m}), p)
        if max((v for v, _ in problem.violations(g, lbg, ubg).values()), default=0.0) > FEASIBILITY_TOL:
            return None
        check = recheck_posture(model, statics, task, q, box_mass_kg=m, joints=problem.fatigue_joints)
        return check if check.endurance_s >= T_req else None  # no tolerance: the answer passes its own re-check

    lo, best = 0.0, verified(0.0)
    if best is None:
        return None
    hi = float(m_hi)
    while hi - lo > tol_kg:
        mid = 0.5 * (lo + hi)
        check = verified(mid)
        lo, hi, best = (lo, mid, best) if check is None else (mid, hi, check)
    return lo, best


def _result(model, statics, problem: BuiltNLP, task: Task, T_req: float, run, p, lbg, ubg, wall: float) -> MaxLoadResult:
    """The re-checked :class:`MaxLoadResult` of the kept run (module docstring): the mass lowered if the exact simulation asks."""
    xs = problem.x.unpack(run.x)
    q, m = np.clip(xs["q"], *posture_bounds(model, task)), float(xs["box_mass_kg"][0])  # IPOPT may end 1e-8 outside a bound
    check = recheck_posture(model, statics, task, q, box_mass_kg=m, joints=problem.fatigue_joints)
    polished = ""
    if run.feasible_optimum and check.endurance_s < T_req * (1 - _RESIM_REL_TOL):
        found = polish_mass(model, statics, problem, task, T_req, q, m, p, lbg, ubg)
        if found is not None and found[0] > 0:
            polished = f"; the NLP's {m:.10g} kg fails at {_fmt_s(check.endurance_s)} when re-simulated, lowered at the same posture"
            m, check = found
    jt, resim = check.joint_endurance_s, check.endurance_s
    failing = min(jt, key=jt.__getitem__)
    limiting, limiting_joints = _limiting(model, problem, run.g, jt)
    if polished:
        limiting, limiting_joints = "fatigue", [failing] if math.isfinite(resim) else []
    ok = run.feasible_optimum
    success = bool(ok and resim >= T_req * (1 - _RESIM_REL_TOL) and m > 0 and check.clears_box)
    if success:
        what = (f"fatigue of {', '.join(limiting_joints)}" if limiting == "fatigue" and limiting_joints else
                "fatigue (every heavier box fails before the required time)" if limiting == "fatigue" else
                f"the strength of {', '.join(limiting_joints)}" if limiting == "strength" else "no active constraint")
        resim_s = "held forever" if not math.isfinite(resim) else f"re-simulated {resim:.7g} s"
        message = f"max load {m:.6g} kg for {T_req:.7g} s ({resim_s}); limited by {what}{polished}"
    else:
        message = _failure_message(model, statics, problem, task, T_req, run, m, check)
    st = checked_statics(check)
    return MaxLoadResult(
        required_endurance_s=T_req, wrist_z_m=task.wrist_z_m, wrist_y_m=task.wrist_y_m, box_mass_kg=m, success=success, message=message,
        resimulated_endurance_s=resim, joint_endurance_s=jt, failing_joint=failing, limiting=limiting,
        limiting_joints=limiting_joints, q=st.q, torques=st.torques, target_load=check.target_load,
        solver={"status": run.status, "success": bool(ok), "iterations": run.iterations, "wall_time_s": wall}, inputs=task.to_dict())


def _limiting(model, problem: BuiltNLP, g: np.ndarray, jt: dict) -> tuple[str, list[str]]:
    """What limits the mass at the NLP's answer ``g``: failure margins (``"fatigue"``), torque limits (``"strength"``), or ``"none"``."""
    margins, tau_norm = g[problem.groups["failure_margin"].rows], g[problem.groups["torque_limits"].rows]
    active_fatigue = [j for j, v in zip(problem.fatigue_joints, margins) if v <= _ACTIVE_TOL]
    active_strength = [j for j, v in zip(model.joint_names, tau_norm)
                       if (v <= _ACTIVE_TOL or v >= 1 - _ACTIVE_TOL) and j not in GLOBAL_JOINTS]
    if active_fatigue:
        return "fatigue", sorted(active_fatigue, key=jt.__getitem__)
    if active_strength:
        return "strength", active_strength
    return "none", []


def _failure_message(model, statics, problem: BuiltNLP, task: Task, T_req: float, run, m: float, check) -> str:
    """Why the kept run is not an answer: the box overlaps the body, the mass does not hold, or no feasible posture."""
    if run.feasible_optimum and not check.clears_box:
        return f"not an answer: {check.clearance_message()}"
    if run.feasible_optimum and check.endurance_s < T_req * (1 - _RESIM_REL_TOL):
        return (f"solver answer {m:.7g} kg does not hold for {T_req:.7g} s when re-simulated ({_fmt_s(check.endurance_s)}),"
                " not even lighter at that posture")
    if run.feasible_optimum:
        return f"no box can be held for {T_req:.7g} s at this wrist position (the best is an empty hand)"
    name = max(run.violations, key=lambda n: run.violations[n][0])
    message = f"no feasible posture found for {T_req:.7g} s: cannot meet {problem.groups[name].description} (IPOPT: {run.status})"
    stages = built_once(problem.extras, "feasibility_stages", lambda: build_feasibility_stages(model, statics))
    why = posture_infeasibility(model, replace(task, box_mass_kg=0.0), stages)  # the posture constraints with an empty hand
    return f"{why} (even with an empty hand; required {T_req:.7g} s)" if why else message


def max_load_curve(model: HumanModel, statics, required_endurances_s: Sequence[float], wrist: tuple[float, float] | None = None, *,
                   task: Task | None = None, problem: BuiltNLP | None = None, starts: int = 0, bisection_check: bool = False,
                   progress: Callable[[int, int, MaxLoadResult], None] | None = None, search: str = "global") -> list[MaxLoadResult]:
    """Maximum mass against required endurance, one :class:`MaxLoadResult` per time in the given order.

    One built NLP; solved in increasing T_req, each answer warm-starting the next; ``progress(done, total, result)`` after each.
    """
    times = [_check_required_time(t) for t in required_endurances_s]
    task = _task_for(model, task, wrist)
    problem = problem or build_max_load_problem(model, statics, task.fatigue_joints, fatigue_model=task.fatigue_model)
    order = sorted(range(len(times)), key=lambda i: times[i])
    out: list = [None] * len(times)
    warm = None
    for done, i in enumerate(order, 1):
        r = max_load(model, statics, times[i], task=task, problem=problem, starts=starts, warm_start=warm,
                     bisection_check=bisection_check, search=search)
        if r.success:
            warm = problem.x.pack({"q": [r.q[n] for n in model.joint_names], "box_mass_kg": r.box_mass_kg})
        out[i] = r
        if progress:
            progress(done, len(times), r)
    return out


def max_load_bisection(model: HumanModel, statics, required_endurance_s: float, wrist: tuple[float, float] | None = None, *,
                       task: Task | None = None, problem=None, tol_kg: float = 1e-6, starts: int = 0) -> float:
    """Cross-check: bisect on the box mass with :func:`~fatigue_posture.optimize.solve.solve` (max endurance at fixed m).

    Every step is a global endurance solve (grid, then polish), so the bisection does not follow the max-load answer's
    branch; a failed solve's endurance counts as 0. Returns the largest mass (within ``tol_kg``) whose maximum endurance
    is ≥ T_req, 0.0 when even an empty hand fails.
    """
    from .solve import solve
    task = _task_for(model, task, wrist)
    problem = problem or build_problem(model, statics, "converged", fatigue_joints=task.fatigue_joints, fatigue_model=task.fatigue_model)
    T_req = _check_required_time(required_endurance_s)

    def endurance(m: float) -> float:
        r = solve(problem, model, statics, replace(task, box_mass_kg=m), starts=starts)
        return r.resimulated_endurance_s if r.success else 0.0

    if endurance(0.0) < T_req:
        return 0.0
    lo, hi = 0.0, 10.0
    while endurance(hi) >= T_req:
        lo, hi = hi, 2 * hi
        if hi > MAX_MASS_KG:
            return math.inf
    while hi - lo > tol_kg:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if endurance(mid) >= T_req else (lo, mid)
    return lo
