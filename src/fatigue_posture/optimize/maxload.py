"""Maximum acceptable load: the heaviest box that can be held for a required time.

For a required endurance time T_req and a wrist position, the exact problem
with the converged formulation (see :mod:`fatigue_posture.optimize.endurance`) is

    maximize m over (q, m)
    subject to the posture constraints of the paper (joint limits and
    lower-body ranges Eq. 26, 36–38; torque limits Eq. 27; feet Eq. 28; ZMP
    Eq. 29; wrist Eq. 30) with the box mass m a variable, and
    RC_i(T_req) − TL_i ≥ 0 for every fatigue joint i (the exact closed-form
    failure margin of the fatigue model).

T_req, the wrist position, the fatigue parameters and the initial state are
named NLP parameters, so one built NLP serves a whole curve of required
times. Independently, :func:`max_load_bisection` bisects on m with
:func:`fatigue_posture.optimize.solve.solve` (maximum endurance at fixed m,
which decreases with m) until the endurance equals T_req; the two agree
(tested).

Every answer is re-checked with :func:`fatigue_posture.task.recheck_posture`
(statics and the exact simulator at the answer's mass): ``success`` needs the
re-simulated endurance to be at least T_req (relative tolerance 1e-6) and the
constraints to hold.

The NLP constrains the failure margin at T_req only, and IPOPT meets it to
~1e-10. Two cases make that answer miss T_req in the exact simulation: near
the infinite-endurance limit (T_req ≳ 1e4 s) the margin is so flat in T that
1e-10 of margin is seconds of endurance, and there the fatigued compartment
overshoots its steady state, so the residual capacity can dip below the load
before T_req although it is above it at T_req (the paper's case: endurance
jumps from ≈ 1.4e4 s to "held forever" within 0.02 kg, so for T_req above
that the answer is the largest mass held forever); and for T_req ≲ 0.01 s
1e-6 relative is below the margin's resolution. Then the mass is lowered at
the same posture by bisection (:func:`polish_mass`) until the exact
simulation holds for T_req and every constraint of the NLP still holds — a
verified answer, stated as such in the message.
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
from ..task import Task, recheck_posture
from .endurance import EnduranceProblem, initial_state_symbols, joint_fatigue_symbols
from .feasibility import build_feasibility_stages, posture_infeasibility
from .nlp import FEASIBILITY_TOL, BuiltNLP, Layout, built_once, ipopt_options, solver_fields, task_parameter_layout
from .polish import DEFAULT_CANDIDATES, TRUST_RADIUS_STEPS, Polisher
from .search import DEFAULT_GRID_POINTS, coverage, grid_candidates, search_grid
from .starts import check_search_args, clear_random_posture
from .posture import checked_statics, fatigue_joints_of, joint_target_loads, posture_bounds, posture_constraints, regularization

__all__ = ["build_max_load_problem", "max_load", "max_load_curve", "max_load_bisection", "polish_mass", "MAX_MASS_KG"]

_M_SCALE = 10.0
_RESIM_REL_TOL = 1e-6
_ACTIVE_TOL = 1e-6


def build_max_load_problem(model: HumanModel, statics, fatigue_joints: Sequence[str] | None = None, regularization_weight: float = 1e-6,
                           ipopt_options_override: Mapping[str, object] | None = None, fatigue_model: str = DEFAULT_FATIGUE_MODEL,
                           clearance: bool = True) -> BuiltNLP:
    """Build the NLP "maximize m s.t. posture constraints and RC_i(T_req) ≥ TL_i" (module docstring).

    Variables ``q``, ``box_mass``; parameters ``required_endurance``, ``wrist``
    and the fatigue blocks of :meth:`Task.nlp_values`.
    """
    fm = get_fatigue_model(fatigue_model)
    joints = fatigue_joints_of(model, fatigue_joints)
    p_layout = task_parameter_layout(fm, len(joints), first=(("required_endurance", 1), ("wrist", 2), ("box_size", 2)))
    par, P = p_layout.symbols("p")
    T = P["required_endurance"]
    initial = initial_state_symbols(P)
    q = ca.SX.sym("q", model.nq)
    m = ca.SX.sym("m")
    tau, groups = posture_constraints(model, statics, q, m, P["wrist"][0], P["wrist"][1], P["box_size"], clearance=clearance)
    margins = [fm.failure_margin(T, tl, jp, initial)
               for tl, jp in zip(joint_target_loads(model, tau, joints), joint_fatigue_symbols(fm, P, joints))]
    groups.append(("failure_margin", ca.vertcat(*margins), 0.0, np.inf, "residual capacity ≥ target load at the required time (Eq. 35)",
                   joints))
    f = -m / _M_SCALE + regularization(model, q, regularization_weight)
    opts = ipopt_options(ipopt_options_override, tol=1e-10, constr_viol_tol=1e-10, acceptable_iter=None, linear_solver=None)
    q_lo, q_hi = model.limits()
    return BuiltNLP(name="max_load", x=Layout.of(("q", model.nq), ("box_mass", 1)), p=p_layout, lbx=np.append(q_lo, 0.0),
                    ubx=np.append(q_hi, MAX_MASS_KG), fatigue_joints=joints, extras={"fatigue_model": fm.name, "clearance": clearance},
                    **solver_fields("max_load", ca.vertcat(q, m), par, f, groups, opts))


def _task_for(model: HumanModel, task: Task | None, wrist) -> Task:
    task = task or Task.from_params(model.params)
    if wrist is not None:
        z, y = (float(v) for v in wrist)
        task = replace(task, wrist_z=z, wrist_y=y)
    task.validate()
    return task


def _starts(model: HumanModel, statics, task: Task, problem: BuiltNLP, lbx, ubx, starts: int, seed: int):
    """Multi-start points: (q = standing, m = 10 kg), then seeded random postures clear of the box."""
    out = [problem.x.pack({"q": np.zeros(model.nq), "box_mass": 10.0})] if starts else []
    for k in range(1, starts):
        rng = np.random.default_rng(seed + k)
        q = clear_random_posture(model, statics, task, rng, lbx[: model.nq], ubx[: model.nq])
        out.append(problem.x.pack({"q": q, "box_mass": rng.uniform(1.0, 40.0)}))
    return out


def lean_max_load_problem(problem: BuiltNLP, model, statics) -> BuiltNLP:
    """The max-load NLP without the clearance rows (built on first use; the global search polishes with it)."""
    return built_once(problem.extras, "lean", lambda: build_max_load_problem(
        model, statics, problem.fatigue_joints, fatigue_model=problem.extras["fatigue_model"], clearance=False))


def _endurance_problem(problem: BuiltNLP, model, statics) -> EnduranceProblem:
    """The converged endurance NLP of the max-load NLP's joints (built on first use; the bisection cross-check solves it)."""
    from .endurance import build_problem

    return built_once(problem.extras, "endurance", lambda: build_problem(
        model, statics, "converged", fatigue_joints=problem.fatigue_joints, fatigue_model=problem.extras["fatigue_model"]))


def _check_required_time(required_endurance_s) -> float:
    if isinstance(required_endurance_s, bool) or not isinstance(required_endurance_s, (int, float)) or not (
        math.isfinite(required_endurance_s) and required_endurance_s > 0
    ):
        raise InputError(f"required endurance must be a positive finite number of seconds, got {required_endurance_s}")
    return float(required_endurance_s)


def max_load(model: HumanModel, statics, required_endurance_s: float, wrist: tuple[float, float] | None = None, *,
             task: Task | None = None, problem: BuiltNLP | None = None, starts: int = 0, seed: int = 0,
             warm_start: np.ndarray | None = None, bisection_check: bool = False, search: str = "global",
             grid_points: int = DEFAULT_GRID_POINTS, candidates: int = DEFAULT_CANDIDATES) -> MaxLoadResult:
    """The heaviest box that can be held for ``required_endurance_s`` and the posture to use.

    With ``search="global"`` (default) every posture of the global grid
    (:func:`~fatigue_posture.optimize.search.search_grid`) is scored by its
    largest box mass in closed form, and the distinct best candidates are
    polished by the max-load NLP (trust region, then free; without the
    clearance rows unless the answer enters the box).

    Args:
        model, statics: the human model.
        required_endurance_s: T_req > 0, s.
        wrist: (z, y) wrist position, m (default: the task's).
        task: fatigue parameters, initial state, lower-body ranges and
            support (default: the paper's task); its box mass is ignored.
        problem: a built max-load NLP (default: built here).
        starts: extra multi-start points (0: q = 0, m = 10 kg; more: seeded
            random); with ``search="local"`` the only ones (≥ 1).
        seed: seed of the random starts.
        warm_start: x = (q, m) of a previous answer, polished too.
        bisection_check: also run :func:`max_load_bisection` (global) and store its mass.
        search, grid_points, candidates: as for :func:`fatigue_posture.optimize.solve.solve`.
    """
    T_req = _check_required_time(required_endurance_s)
    check_search_args(starts, seed, search, grid_points, candidates)
    task = _task_for(model, task, wrist)
    problem = problem or build_max_load_problem(model, statics, task.fatigue_joints, fatigue_model=task.fatigue_model)
    values = task.nlp_values(problem.fatigue_joints)
    values["required_endurance"] = T_req
    p = problem.p.pack(values)
    full_b = problem.bounds_for(model, task)
    t0 = time.perf_counter()
    grid = None
    if search == "global":
        grid = search_grid(model, statics, task, problem.fatigue_joints, *posture_bounds(model, task), grid_points, seed=seed,
                           required_endurance_s=T_req)
    t_grid = time.perf_counter() - t0
    pol = _polisher(problem, model, statics, task, p, full_b, grid)
    jobs = _jobs(model, statics, task, problem, full_b, grid, candidates, warm_start, starts, seed)
    recs = [pol.polish(label, q, m, trust=trust and m > 0) for label, q, m, trust in jobs]
    wall = sum(r["wall_time_s"] for r in pol.runs)
    best = max(recs, key=lambda r: (r[0]["success"], r[0]["mass_kg"] if r[0]["success"] else -r[0]["max_violation"]))
    res = _result(model, statics, problem, task, T_req, best[3], p, *full_b[2:], wall)
    if grid is not None:
        best_mass = float(np.max(grid.score)) if np.isfinite(grid.score).any() else None
        res.search = coverage(grid, len(recs), t_grid, time.perf_counter() - t0, grid_best_mass_kg=best_mass)
    if bisection_check:
        res.bisection_mass_kg = max_load_bisection(model, statics, T_req, task=task, problem=_endurance_problem(problem, model, statics))
    return res


def _polisher(problem: BuiltNLP, model, statics, task: Task, p, full_b, grid) -> Polisher:
    """The polish of the max-load candidates (:class:`~.polish.Polisher` over (q, m), the lean NLP first)."""
    lean = lean_max_load_problem(problem, model, statics)
    step = min((s for s in (grid.steps_rad if grid is not None else ()) if s > 0), default=0.0)
    return Polisher(problem, lean, model, p, full_b, lean.bounds_for(model, task), TRUST_RADIUS_STEPS * step,
                    lambda q, m: problem.x.pack({"q": q, "box_mass": min(max(m, 0.0), MAX_MASS_KG)}),
                    lambda nlp, x: float(nlp.x.unpack(x)["box_mass"][0]), key="mass_kg")


def _jobs(model, statics, task: Task, problem: BuiltNLP, full_b, grid, candidates: int, warm_start, starts: int, seed: int) -> list:
    """``(label, q, mass guess, trust region)`` of every polish: the grid candidates, the warm start, the multi-starts."""
    jobs = [(f"grid {k + 1}", c.q, c.score, True) for k, c in enumerate(grid_candidates(grid, candidates))] if grid else []
    extra = ([warm_start] if warm_start is not None else []) + _starts(model, statics, task, problem, full_b[0], full_b[1], starts, seed)
    for k, x0 in enumerate(extra):
        v = problem.x.unpack(np.clip(x0, full_b[0], full_b[1]))
        jobs.append((f"start {k}", v["q"], float(v["box_mass"][0]), False))
    if not jobs:
        jobs.append(("standing", np.clip(np.zeros(model.nq), *posture_bounds(model, task)), 10.0, False))
    return jobs


def _fmt_s(t: float) -> str:
    return "held forever" if not math.isfinite(t) else f"{t:.7g} s"


def polish_mass(model, statics, problem: BuiltNLP, task: Task, T_req: float, q, m_hi: float, p, lbg, ubg, tol_kg: float = 1e-9):
    """The largest mass ≤ ``m_hi`` that holds ``T_req`` at the fixed posture ``q`` (bisection; module docstring).

    A mass counts when the exact re-simulation holds for ``T_req`` (relative
    1e-6) and every constraint of ``problem`` holds within
    :data:`~fatigue_posture.optimize.nlp.FEASIBILITY_TOL` at ``(q, m)``.
    Returns ``(mass, check)`` or ``None`` when even an empty hand fails there.
    """

    def verified(m: float):
        x = problem.x.pack({"q": q, "box_mass": m})
        g = problem.g_values(x, p)
        if max((v for v, _ in problem.violations(g, lbg, ubg).values()), default=0.0) > FEASIBILITY_TOL:
            return None
        check = recheck_posture(model, statics, task, q, box_mass=m, joints=problem.fatigue_joints)
        return check if check.endurance_s >= T_req else None  # no tolerance: the answer passes its own re-check

    lo, best = 0.0, verified(0.0)
    if best is None:
        return None
    hi = float(m_hi)
    while hi - lo > tol_kg:
        mid = 0.5 * (lo + hi)
        check = verified(mid)
        if check is None:
            hi = mid
        else:
            lo, best = mid, check
    return lo, best


def _result(model, statics, problem: BuiltNLP, task: Task, T_req: float, run, p, lbg, ubg, wall: float) -> MaxLoadResult:
    """The re-checked :class:`MaxLoadResult` of the kept run (module docstring): the mass lowered if the exact simulation asks."""
    xs = problem.x.unpack(run.x)
    q, m = np.clip(xs["q"], *posture_bounds(model, task)), float(xs["box_mass"][0])  # IPOPT may end 1e-8 outside a bound
    check = recheck_posture(model, statics, task, q, box_mass=m, joints=problem.fatigue_joints)
    polished = ""
    if run.feasible_optimum and check.endurance_s < T_req * (1 - _RESIM_REL_TOL):
        found = polish_mass(model, statics, problem, task, T_req, q, m, p, lbg, ubg)
        if found is not None and found[0] > 0:
            polished = f"; the NLP's {m:.10g} kg fails at {_fmt_s(check.endurance_s)} when re-simulated, lowered at the same posture"
            m, check = found
    jt = check.joint_endurance_s
    resim = check.endurance_s
    failing = min(jt, key=jt.__getitem__)
    limiting, limiting_joints = _limiting(model, problem, run.g, jt)
    if polished:
        limiting, limiting_joints = "fatigue", [failing] if math.isfinite(resim) else []
    ok = run.feasible_optimum
    success = bool(ok and resim >= T_req * (1 - _RESIM_REL_TOL) and m > 0 and check.clears_box)
    if success:
        what = (
            f"fatigue of {', '.join(limiting_joints)}" if limiting == "fatigue" and limiting_joints else
            "fatigue (every heavier box fails before the required time)" if limiting == "fatigue" else
            f"the strength of {', '.join(limiting_joints)}" if limiting == "strength" else "no active constraint"
        )
        resim_s = "held forever" if not math.isfinite(resim) else f"re-simulated {resim:.7g} s"
        message = f"max load {m:.6g} kg for {T_req:.7g} s ({resim_s}); limited by {what}{polished}"
    else:
        message = _failure_message(model, statics, problem, task, T_req, run, m, check)
    st = checked_statics(check)
    return MaxLoadResult(
        required_endurance_s=T_req, wrist_z_m=task.wrist_z, wrist_y_m=task.wrist_y, mass_kg=m, success=success, message=message,
        resimulated_endurance_s=resim, joint_endurance_s=jt, failing_joint=failing, limiting=limiting,
        limiting_joints=limiting_joints, q=st.q, torques=st.torques, target_load=check.target_load,
        solver={"status": run.status, "success": bool(ok), "iterations": run.iterations, "wall_time_s": wall}, inputs=task.to_dict(),
    )


def _limiting(model, problem: BuiltNLP, g: np.ndarray, jt: dict) -> tuple[str, list[str]]:
    """What limits the mass at the NLP's answer ``g``: failure margins (``"fatigue"``), torque limits (``"strength"``), or ``"none"``."""
    margins = g[problem.groups["failure_margin"].rows]
    tau_norm = g[problem.groups["torque_limits"].rows]
    active_fatigue = [j for j, v in zip(problem.fatigue_joints, margins) if v <= _ACTIVE_TOL]
    active_strength = [model.joint_names[k] for k, v in enumerate(tau_norm) if v <= _ACTIVE_TOL or v >= 1 - _ACTIVE_TOL]
    active_strength = [j for j in active_strength if j not in GLOBAL_JOINTS]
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
    if not problem.extras.get("feasibility_stages"):
        problem.extras["feasibility_stages"] = build_feasibility_stages(model, statics)
    stages = problem.extras["feasibility_stages"]
    why = posture_infeasibility(model, replace(task, box_mass=0.0), stages)  # the posture constraints with an empty hand
    return f"{why} (even with an empty hand; required {T_req:.7g} s)" if why else message


def max_load_curve(model: HumanModel, statics, required_endurances_s: Sequence[float], wrist: tuple[float, float] | None = None, *,
                   task: Task | None = None, problem: BuiltNLP | None = None, starts: int = 0, bisection_check: bool = False,
                   progress: Callable[[int, int, MaxLoadResult], None] | None = None, search: str = "global") -> list[MaxLoadResult]:
    """Maximum mass against required endurance (one built NLP, each answer warm-starting the next).

    Returns:
        One :class:`MaxLoadResult` per required time, in the given order;
        ``progress(done, total, result)`` is called after each.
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
            warm = problem.x.pack({"q": [r.q[n] for n in model.joint_names], "box_mass": r.mass_kg})
        out[i] = r
        if progress:
            progress(done, len(times), r)
    return out


def max_load_bisection(model: HumanModel, statics, required_endurance_s: float, wrist: tuple[float, float] | None = None, *,
                       task: Task | None = None, problem=None, tol_kg: float = 1e-6, starts: int = 0) -> float:
    """Cross-check: bisect on the box mass with :func:`~fatigue_posture.optimize.solve.solve` (max endurance at fixed m).

    Independent of the max-load NLP: every step is a global endurance solve
    (grid over the postures at that mass, then polish), so the bisection
    does not follow the max-load answer's branch. The endurance of a failed
    (infeasible) solve counts as 0. Returns the largest mass (within
    ``tol_kg``) whose maximum endurance is ≥ T_req, or 0.0 when even an
    empty hand fails.
    """
    from .endurance import build_problem
    from .solve import solve

    task = _task_for(model, task, wrist)
    problem = problem or build_problem(model, statics, "converged", fatigue_joints=task.fatigue_joints, fatigue_model=task.fatigue_model)
    T_req = _check_required_time(required_endurance_s)

    def endurance(m: float) -> float:
        r = solve(problem, model, statics, replace(task, box_mass=m), starts=starts)
        return r.resimulated_endurance_time_s if r.success else 0.0

    if endurance(0.0) < T_req:
        return 0.0
    lo, hi = 0.0, 10.0
    while endurance(hi) >= T_req:
        lo, hi = hi, 2 * hi
        if hi > MAX_MASS_KG:
            return math.inf
    while hi - lo > tol_kg:
        mid = 0.5 * (lo + hi)
        if endurance(mid) >= T_req:
            lo = mid
        else:
            hi = mid
    return lo
