"""The switching strategy: which postures to hold in turn, and for how long, to hold the box longest.

Under 3CC a joint whose load drops fatigues more slowly (and recovers at ``R``), so a sequence of postures can beat the best single one.
:func:`solve_strategy`: the single optimum (:func:`.polish.global_solve`: the K = 1 answer and the gain's reference); a pool of held grid
postures (:func:`strategy_pool`, thinned to :data:`POOL_SIZE` by farthest-point sampling in target-load space); every ordered pair "a for d
s, then b until failure" scored by a surrogate (:func:`pair_scores`: the develop-regime closed form of M_F with ``M_A`` at equilibrium); the
switching NLP (:mod:`.strategy_nlp`) from the single optimum and the best distinct pairs ("a then b", and a path a → b in family
coordinates); every converged run re-evaluated exactly (:func:`evaluate_strategy`), the best kept, else the single posture through all K
phases (gain 0, said so); the answer re-simulated by ``solve_ivp`` (:func:`~fatigue_posture.fatigue.piecewise.resimulate_sequence`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InputError
from ..fatigue.piecewise import resimulate_sequence
from ..results import SolveResult
from ..results.strategy import STRATEGY_RESIM_REL_TOL, StrategyResult, exact_outcome, strategy_loads
from ..task import CLEARANCE_TOL_M, Task, co_failing
from .batch import batched, family_of
from .nlp import FEASIBILITY_TOL
from .posture import initial_state, joint_target_loads, posture_bounds, q_vector
from .search import family_grid, sampled_candidates, valid_columns
from .transitions import inertia_check
from .strategy_nlp import SWITCH_MARGIN, TRANSITION_SUBSTEPS, SwitchingProblem, check_strategy_args

__all__ = ["solve_strategy", "strategy_pool", "pair_scores", "evaluate_strategy", "POOL_SIZE", "STRATEGY_RESIM_REL_TOL"]

#: most postures in the pool the pairs are drawn from
POOL_SIZE = 800
#: switch times scored per pair
_PAIR_TIMES = 33
#: distinct pairs the NLP starts from, the best by exact evaluation of the best by the surrogate
_PAIR_STARTS = 3
_PAIRS_CHECKED = 12


def strategy_pool(model, statics, task: Task, points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, dict]:
    """Held postures of the global search grid and their target loads: ``(Q (nq, M), TL (joints, M), info)``."""
    lo, hi = posture_bounds(model, task)
    family = family_of(statics)
    if family is not None:
        U, shape, steps = family_grid(family, lo, hi, points)
        Q, valid = family.postures(U, (task.wrist_z_m, task.wrist_y_m), lo, hi)
        method = f"family grid {'×'.join(map(str, shape))} at {math.degrees(max(steps)):.2f} deg"
    else:
        Q, valid = sampled_candidates(model, statics, task, lo, hi, min(points, 256), seed=seed)
        method = "sampled manifold"
    nq = Q.shape[1]
    Qv = valid_columns(Q, valid)[1]
    b = batched(statics)
    tau, zmp, _ = b.torques_zmp(Qv, task.box_mass_kg) if Qv.shape[1] else (np.zeros((nq, 0)), np.zeros(0), None)
    lo_t, hi_t = model.torque_limits()
    heel, toe = task.support
    ok = np.all((tau >= lo_t[:, None]) & (tau <= hi_t[:, None]), axis=0) & (zmp >= heel) & (zmp <= toe)
    idx = np.nonzero(ok)[0]
    if idx.size and max(task.box_size_m) > 0:
        idx = idx[b.clear(Qv[:, idx], (task.wrist_z_m, task.wrist_y_m), task.box_size_m) >= 0.0]
    joints = task.fatigue_joints
    TL = np.array(joint_target_loads(model, tau[:, idx], joints)).reshape(len(joints), idx.size)
    Qf = Qv[:, idx]
    info = {"method": method, "postures_evaluated": int(Qv.shape[1]), "feasible_postures": int(idx.size)}
    if idx.size > POOL_SIZE:
        keep = _farthest_points(TL, POOL_SIZE)
        Qf, TL = Qf[:, keep], TL[:, keep]
    info["pool_size"] = int(TL.shape[1])
    return Qf, TL, info


def _farthest_points(X: np.ndarray, k: int) -> np.ndarray:
    """Indices of ``k`` columns of ``X`` spread out (greedy farthest-point sampling from the lowest-load column)."""
    first = int(np.argmin(X.max(axis=0)))
    chosen = [first]
    dist = np.linalg.norm(X - X[:, [first]], axis=0)
    for _ in range(k - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(X - X[:, [nxt]], axis=0))
    return np.array(sorted(chosen))


def _time_to_cap(mf0, f_inf, R, cap):
    """Surrogate time (s) for M_F to rise from ``mf0`` to ``cap`` (inf if it never does, −1 if already above)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(f_inf > cap, np.log((f_inf - mf0) / (f_inf - cap)) / R, np.inf)
    return np.where(mf0 > cap, -1.0, t)


def pair_scores(task: Task, TL: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surrogate endurance (s) of "posture a for d s, then b until failure" for every ordered pair: ``(T, d, T_single)``.

    ``T[a, b]``: the best over :data:`_PAIR_TIMES` switch times ``d`` in [0, T_a] (a held alone); −1 when none is valid.
    """
    P = [task.joint_params(j) for j in task.fatigue_joints]
    F, R, LD = (np.array([getattr(p, k) for p in P])[:, None] for k in ("F", "R", "L_D"))
    f_inf, cap = F * (LD * TL / (LD + F)) / R, 1.0 - TL  # per joint and posture: M_F's develop-regime equilibrium, capacity
    mf0 = float(task.initial_state[2])
    T_single = _time_to_cap(mf0, f_inf, R, cap).min(axis=0)
    M = TL.shape[1]
    best_T, best_d = np.full((M, M), -1.0), np.zeros((M, M))
    for a in range(M):
        Ta = T_single[a]
        if Ta <= 0:
            continue
        ds = np.linspace(0.0, min(Ta, 1e5) * (1 - 2e-3), _PAIR_TIMES)  # the surrogate's T_a is slightly late
        mf = f_inf[:, [a]] + (mf0 - f_inf[:, [a]]) * np.exp(-R * ds[None, :])  # joints × D
        t = _time_to_cap(mf[:, None, :], f_inf[:, :, None], R[:, :, None], cap[:, :, None] - SWITCH_MARGIN)  # joints × M × D
        tb = t.min(axis=0)
        total = np.where(tb >= 0, ds[None, :] + tb, -1.0)
        k = np.argmax(total, axis=1)
        best_T[a] = total[np.arange(M), k]
        best_d[a] = ds[k]
    return best_T, best_d, T_single


def _distinct_pairs(best_T: np.ndarray, TL: np.ndarray, count: int) -> list[tuple[int, int]]:
    """The best pairs whose postures differ (by 0.05 in target load) from every better pair kept."""
    order = np.argsort(-best_T, axis=None)
    kept: list[tuple[int, int]] = []
    for flat in order[: 20000]:
        a, b = np.unravel_index(int(flat), best_T.shape)
        if best_T[a, b] <= 0 or len(kept) >= count:
            break
        if all(np.max(np.abs(TL[:, a] - TL[:, ka])) > 0.05 or np.max(np.abs(TL[:, b] - TL[:, kb])) > 0.05 for ka, kb in kept):
            kept.append((int(a), int(b)))
    return kept


def _path(family, qa, qb, lams, task: Task, lo, hi):
    """Postures at fractions ``lams`` of the way from ``qa`` to ``qb`` in family coordinates (nearest valid branch)."""
    if family is None:
        return [(1 - t) * qa + t * qb for t in lams]
    ua, ub = family.coordinates(qa), family.coordinates(qb)
    U = np.array([(1 - t) * ua + t * ub for t in lams]).T
    Q, valid = family.postures(U, (task.wrist_z_m, task.wrist_y_m), lo, hi)
    out = []
    for s, t in enumerate(lams):
        ref = (1 - t) * qa + t * qb
        cand = [Q[br, :, s] for br in range(Q.shape[0]) if valid[br, s]]
        out.append(min(cand, key=lambda q: float(np.max(np.abs(q - ref)))) if cand else ref)
    return out


def evaluate_strategy(model, statics, task: Task, Q, durations, trans=None, transition_s: float = 0.0) -> dict:
    """Exact evaluation of a strategy from its postures (numeric statics, exact piecewise 3CC), independent of the NLP.

    Args:
        Q: the K phase postures. durations: the K − 1 first phases' durations, s (the last is held until failure).
        trans: switch k → its intermediate postures; each transition lasts ``transition_s`` s at each joint's largest load
            on the way (:mod:`.strategy_nlp`).

    Returns:
        ``{"phases", "transitions", "outcome", "endurance_s", "failing_joint", "failing_joints", "feasible",
        "last_phase_reached"}``.
    """
    trans = trans or {}
    joints = task.fatigue_joints
    checked = [_record(model, statics, task, q) for q in Q]
    phases, feasible = [r for r, _ in checked], all(ok for _, ok in checked)
    transitions, t = [], 0.0
    for k, ph in enumerate(phases):
        ph["start_s"] = t
        ph["duration_s"] = float(durations[k]) if k < len(Q) - 1 else math.inf
        if k < len(Q) - 1:
            t += float(durations[k])
            if k in trans:
                subs = [_record(model, statics, task, qs) for qs in trans[k]]
                feasible = feasible and all(ok for _, ok in subs)
                on_way = [ph, phases[k + 1], *(r for r, _ in subs)]
                transitions.append({"start_s": t, "duration_s": float(transition_s),
                                    "target_load": {j: max(r["target_load"][j] for r in on_way) for j in joints},
                                    "postures": [{"q": r["q"], "target_load": r["target_load"]} for r, _ in subs]})
                t += float(transition_s)
    outcome = exact_outcome(task, phases, transitions)
    times = {j: o.endurance_s for j, o in outcome.items()}
    first = min(times.values())
    co = co_failing(times)
    if math.isfinite(first):
        phases[-1]["duration_s"] = max(first - phases[-1]["start_s"], 0.0)
    return {"phases": phases, "transitions": transitions, "outcome": outcome, "endurance_s": first,
            "failing_joint": co[0] if co else "", "failing_joints": co, "feasible": feasible,
            "last_phase_reached": all(o.failure_phase is None or o.failure_phase >= len(phases) - 1 + len(transitions)
                                      for o in outcome.values())}


def _record(model, statics, task: Task, q) -> tuple[dict, bool]:
    """One posture of a strategy by numeric statics, and whether it meets every posture constraint (the NLP's tolerances)."""
    (lo_t, hi_t), (lo_q, hi_q) = model.torque_limits(), posture_bounds(model, task)
    heel, toe = task.support
    foot = model.params.foot
    q = np.asarray(q, float)
    feasible = not (np.any(q < lo_q - 1e-6) or np.any(q > hi_q + 1e-6))  # IPOPT may end 1e-8 outside a bound: clipped below
    q = np.clip(q, lo_q, hi_q)
    st = statics.evaluate(q, task.box_mass_kg)
    tau = q_vector(model, st.torques)
    fr = st.frames
    wrist = fr[model.wrist_frame]
    clear = statics.box_clearance(q, (wrist["z"], wrist["y"]), task.box_size_m) if max(task.box_size_m) > 0 else {}
    slack = FEASIBILITY_TOL * (hi_t - lo_t)  # the NLP's tolerance on the normalized torques
    feet = [fr[model.contact_frame]["z"] - foot.ankle_z, fr[model.contact_frame]["y"] - foot.ground_y,
            *(fr[n]["y"] - foot.ground_y for n in ("ball", "toe") if n in fr)]  # Eq. 28
    feasible = feasible and not (
        np.any(tau < lo_t - slack) or np.any(tau > hi_t + slack) or not heel - 1e-6 <= st.zmp_z_m <= toe + 1e-6
        or (clear and min(clear.values()) < -CLEARANCE_TOL_M) or max(map(abs, feet)) > 1e-6
        or abs(wrist["z"] - task.wrist_z_m) > 1e-6 or abs(wrist["y"] - task.wrist_y_m) > 1e-6)
    loads = joint_target_loads(model, tau, task.fatigue_joints)
    return ({"q": st.q, "segment_angles_rad": st.segment_angles_rad, "torques": st.torques, "zmp_z_m": st.zmp_z_m,
             "target_load": {j: float(tl) for j, tl in zip(task.fatigue_joints, loads)}}, feasible)


def _starts(problem: SwitchingProblem, model, statics, task: Task, single_q, single_T, Q, TL, transition_s):
    """Labelled start vectors of the NLP (module docstring, step 4) and the pair search's record."""
    K = problem.phases
    family = family_of(statics)
    lo, hi = posture_bounds(model, task)
    seeds = [("single posture", [single_q] * K, [single_T / K] * K)]
    info: dict[str, object] = {"pairs_scored": 0}
    if K > 1 and Q.shape[1] > 1:
        best_T, best_d, _ = pair_scores(task, TL)
        info["pairs_scored"] = int(best_T.size)
        checked = []
        for a, b in _distinct_pairs(best_T, TL, _PAIRS_CHECKED):
            ev = evaluate_strategy(model, statics, task, [Q[:, a], Q[:, b]], [best_d[a, b]])
            checked.append((ev["endurance_s"] if ev["last_phase_reached"] else -1.0, a, b))
        checked.sort(key=lambda c: -c[0])
        info["pairs_checked_exactly"] = len(checked)
        info["best_pair_exact_s"] = float(checked[0][0]) if checked else None
        for rank, (T2, a, b) in enumerate(checked[:_PAIR_STARTS]):
            qa, qb, d = Q[:, a], Q[:, b], float(best_d[a, b])
            h = K // 2
            seeds.append((f"pair {rank + 1}: a then b", [qa] * h + [qb] * (K - h), [d / h] * h + [(T2 - d) / (K - h)] * (K - h)))
            if K > 2:
                seeds.append((f"pair {rank + 1}: path a → b", _path(family, qa, qb, np.linspace(0, 1, K), task, lo, hi), [T2 / K] * K))
    out = []
    for label, qs, ds in seeds:
        trans = envelopes = None
        if problem.transitions:
            lams = (np.arange(TRANSITION_SUBSTEPS) + 0.5) / TRANSITION_SUBSTEPS
            trans = {k: _path(family, qs[k], qs[k + 1], lams, task, lo, hi) for k in range(K - 1)}
            ev = evaluate_strategy(model, statics, task, qs, ds[:-1], trans, transition_s)
            envelopes = [np.array([tr["target_load"][j] for j in task.fatigue_joints]) for tr in ev["transitions"]]
        out.append((label, problem.pack(np.array(qs), np.maximum(ds, 1e-3), trans, envelopes)))
    return out, info


def solve_strategy(session, task: Task, phases: int, *, transition_s: float = 0.0, search_points: int = 4000,
                   seed: int = 0, single: SolveResult | None = None, progress=None) -> StrategyResult:
    """The K-phase strategy that holds the box longest (module docstring).

    Args:
        session: :class:`~fatigue_posture.optimize.session.Session` (model, statics, built NLPs).
        phases: K (1 … :data:`~.strategy_nlp.MAX_PHASES`). transition_s: time of every switch, s (0: instantaneous).
        search_points: postures of the global grid. seed: for sampled (non-family) models.
        single: the single-posture optimum when the caller has it (else solved here).
        progress: called after each NLP run with (k, runs, summary).
    """
    from .solve import solve
    t0 = time.perf_counter()
    task.validate()
    phases, transition_s = check_strategy_args(phases, transition_s)
    model, statics = session.model, session.statics
    if single is None:
        problem1 = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
        single = solve(problem1, model, statics, task, grid_points=search_points, seed=seed)
    inputs = {"task": task.to_dict(), "phases": int(phases), "transition_s": float(transition_s),
              "search_points": int(search_points), "seed": int(seed), "urdf": str(model.urdf_path)}
    if single.formulation != "converged":
        raise InputError("the single posture must be the converged formulation's optimum (the gain's reference),"
                         f" got {single.formulation!r}")
    if not single.success:
        return _no_answer(task, inputs, f"no single posture holds the box: {single.message}", single)
    single_q, T1 = q_vector(model, single.q), single.resimulated_endurance_s
    problem = session.switching_problem(task.fatigue_joints, task.fatigue_model, phases, transition_s > 0)
    if math.isinf(T1):
        ev = evaluate_strategy(model, statics, task, [single_q] * phases, [1.0] * (phases - 1))
        return _assemble(model, statics, task, inputs, ev, single, [], {"status": "not run: the single posture holds forever"},
                         "the single posture holds the box forever: no strategy can hold longer (gain 0)", {}, t0)
    Q, TL, pool = strategy_pool(model, statics, task, search_points, seed)
    starts, pair_info = _starts(problem, model, statics, task, single_q, T1, Q, TL, transition_s)
    runs = _runs(problem, model, statics, task, starts, transition_s, progress)
    good = sorted((r for r in runs if r[0]["success"]), key=lambda r: -r[0]["exact_T"])
    search = {**pool, **pair_info, "starts": len(starts), "converged_runs": len(good)}
    solver: dict = {"runs": [r[0] for r in runs]}
    if good and good[0][0]["exact_T"] >= T1 * (1 - 1e-9):
        summary, ev = good[0]
        solver.update(status=summary["status"], iterations=summary["iterations"], wall_time_s=summary["wall_time_s"],
                      kept=summary["start"], optimizer_T=summary["T"])
        message = ""
    else:
        ev = evaluate_strategy(model, statics, task, [single_q] * phases, [T1 / phases] * (phases - 1))
        solver.update(status="single posture kept", kept="single posture (solve)", optimizer_T=T1)
        why = "no run converged" if not good else f"the best converged run held {good[0][0]['exact_T']:.3f} s"
        message = f"no switching strategy holds longer than the single posture ({why}); every phase holds it (gain 0)"
    return _assemble(model, statics, task, inputs, ev, single, _alternatives(good), solver, message, search, t0)


def _runs(problem: SwitchingProblem, model, statics, task: Task, starts: list, transition_s: float, progress) -> list[tuple]:
    """``(summary, exact evaluation or None)`` of the switching NLP from every start (module docstring, steps 4–5)."""
    p = problem.parameters(task, transition_s)
    lbx, ubx, lbg, ubg = problem.bounds(model, task)
    runs: list[tuple] = []
    for k, (label, x0) in enumerate(starts):
        run = problem.run(x0, p, lbx, ubx, lbg, ubg)
        Qs, ds, trans = problem.unpack(run.x)
        summary = {"start": label, "status": run.status, "success": run.feasible_optimum, "iterations": run.iterations,
                   "wall_time_s": run.wall_time_s, "T": float(np.sum(ds) + (problem.phases - 1) * transition_s)}
        ev = None
        if run.feasible_optimum:
            ev = evaluate_strategy(model, statics, task, Qs, ds[:-1], trans, transition_s)
            summary["exact_T"] = ev["endurance_s"]
            summary["success"] = ev["feasible"] and ev["last_phase_reached"]
            if not summary["success"]:
                summary["rejected"] = ("a posture misses a constraint in the exact re-check" if not ev["feasible"]
                                       else "a joint fails before the last phase in the exact re-check")
        runs.append((summary, ev))
        if progress:
            progress(k, len(starts), summary)
    return runs


def _alternatives(good) -> list:
    out: list[dict] = []
    seen: list[float] = []
    for summary, ev in good[1:]:
        T = ev["endurance_s"]
        if any(abs(T - s) <= 1e-4 * max(s, 1.0) for s in [good[0][1]["endurance_s"], *seen]):
            continue
        seen.append(T)
        out.append({"from": summary["start"], "endurance_s": T, "failing_joints": ev["failing_joints"],
                    "q": [ph["q"] for ph in ev["phases"]], "duration_s": [ph["duration_s"] for ph in ev["phases"]]})
    return out


def _resimulate(task: Task, ev: dict) -> float:
    """min over the joints of the ``solve_ivp`` failure time of the strategy's load sequence (inf: none within 2T + 10 s)."""
    T = ev["endurance_s"]
    if not math.isfinite(T):
        return math.inf
    sims = [resimulate_sequence(*strategy_loads(ev["phases"], ev["transitions"], j), task.joint_params(j), initial_state(task),
                                t_end=2 * T + 10) for j in task.fatigue_joints]
    return min((float(sim.endurance_s) for sim in sims if sim.endurance_s is not None), default=math.inf)


def _assemble(model, statics, task, inputs, ev, single, alternatives, solver, message, search, t0) -> StrategyResult:
    T = ev["endurance_s"]
    resim = _resimulate(task, ev)
    T1 = single.resimulated_endurance_s
    agree = (math.isinf(T) and math.isinf(resim)) or (math.isfinite(T) and abs(resim - T) <= STRATEGY_RESIM_REL_TOL * T)
    # the kept single posture: gain 0 (T equals T1 up to the rounding of re-simulating it in K pieces)
    gain = T - T1 if math.isfinite(T) and math.isfinite(T1) and solver.get("kept") != "single posture (solve)" else 0.0
    success = bool(ev["feasible"] and agree)
    if not success:
        message = ("not an answer: " + ("a posture misses its constraints in the exact re-check" if not ev["feasible"] else
                   f"the solve_ivp re-simulation ({resim:.6f} s) disagrees with the exact endurance ({T:.6f} s)"))
    elif not message:
        K, co = len(ev["phases"]), ev["failing_joints"]
        message = (f"converged ({solver.get('status')}): {K} phase{'s' if K > 1 else ''} hold {T:.3f} s, {gain:+.3f} s"
                   f" ({100 * gain / T1:+.2f} %) over the single posture; {', '.join(co)}"
                   f" {'fails' if len(co) == 1 else 'fail together'} at the end")
    search = dict(search, total_time_s=time.perf_counter() - t0)
    inertia = inertia_check(model, statics, task, ev["phases"], inputs["transition_s"]) if success else {}
    return StrategyResult(strategy="switching", success=success, message=message, endurance_s=T,
                          optimizer_endurance_s=float(solver.get("optimizer_T", T)), resimulated_endurance_s=resim,
                          single_posture_endurance_s=T1, gain_s=gain, gain_percent=100 * gain / T1 if math.isfinite(T1) and T1 > 0 else 0.0,
                          failing_joint=ev["failing_joint"], failing_joints=ev["failing_joints"],
                          joint_endurance_s={j: o.endurance_s for j, o in ev["outcome"].items()}, phases=ev["phases"],
                          transitions=ev["transitions"], transition_s=float(inputs["transition_s"]),
                          states={j: [list(s) for s in o.states] for j, o in ev["outcome"].items()}, solver=solver, search=search,
                          inputs=inputs, alternatives=alternatives, inertia=inertia)


def _no_answer(task, inputs, message, single) -> StrategyResult:
    nan = math.nan
    return StrategyResult(strategy="switching", success=False, message=message, endurance_s=nan, optimizer_endurance_s=nan,
                          resimulated_endurance_s=nan, single_posture_endurance_s=nan, gain_s=nan, gain_percent=nan, failing_joint="",
                          failing_joints=[], joint_endurance_s={}, phases=[], transitions=[], transition_s=float(inputs["transition_s"]),
                          states={}, solver={"status": single.solver.get("status")}, search={}, inputs=inputs)
