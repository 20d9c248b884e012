"""Predict a repetitive lift: the motion by optimal control, its fatigue over cycles, re-planned as joints tire.

:func:`solve_lift` solves the lift NLP (:mod:`.lift_nlp`) coarse to fine (:func:`_first_lift`: on a coarser grid from the static optima at
the pick and the place joined by smooth steps, then on the lift's grid from that motion refined exactly; from the smooth steps if
that fails), re-checks the motion at 10× the collocation grid (:mod:`fatigue_posture.results.motion`), and repeats its fine piecewise-constant target loads (with the rest) exactly
until a joint fails (:mod:`fatigue_posture.fatigue.repetition`). With ``replan`` the motion is re-optimized every ``replan_every`` cycles
with each fatigue joint bounded by its residual capacity at the cycle's start, ``RC_i τ_L,i ≤ τ_i ≤ RC_i τ_U,i``, the effort weighted by
``1/RC_i²`` and warm-started from the previous motion, until no feasible lift exists or a joint fails within a cycle (RC keeps falling
during a cycle). Also the revised NIOSH lifting equation (:mod:`fatigue_posture.niosh`). Nothing is an answer unless IPOPT converged and the
10× re-check passed.

**An active set of clearance rows** (:func:`solve_active`; every solve: coarse, fine, fallback, re-plan). The full NLP has one clearance
row per body point ``i`` (112, ``statics.clearance_entries``) and carry clearance sample ``j`` (``CLEARANCE_SAMPLES`` = 5 per interval and
the last node: 76 at 15 intervals), ``g_ij = φ(d_ij(x)) ≥ 0`` with ``d_ij`` the point's signed clearance from the box at the wrist (m)
and ``φ(d) = C (1 − (1 − min(d/C, 1))³)``, C = :data:`~fatigue_posture.optimize.posture.CLEARANCE_RANGE_M` = 0.02 m: 8512 of the NLP's
11676 rows at 15 intervals, most of IPOPT's linear-algebra time. The rule:

1. *Select*: impose the rows of the points with ``min_j d_ij < R`` at the solve's start motion, R = :data:`ACTIVE_SET_RADIUS_M` = 0.1 m
   (plus, when re-planning, the previous plan's points: the subset only grows along a run and its NLPs stay built).
2. *Solve* that subset NLP (``session.lift_problem(intervals, points)``, built once per grid and subset and kept in the session).
3. *Verify*: evaluate every point's ``d_ij`` at the answer (:func:`~fatigue_posture.results.motion.carry_clearances`, the rows' own
   numbers before φ, all 112 points × all samples). If every left-out point has ``min_j d_ij ≥ m``, m = :data:`ACTIVE_SET_MARGIN_M`
   = C = 0.02 m, accept. Otherwise add those points and every left-out point with ``min_j d_ij < R`` and solve again **from the same
   start** (and multipliers), until none is missed: each round adds a point, so at most 112 rounds, the last one the full NLP.

Why it is exact: φ is constant (= C) for d ≥ C, so a left-out row with ``d_ij(x*) ≥ C`` is satisfied (``g = C > 0``) with zero
gradient and Hessian at x* (φ′(C) = φ″(C) = 0, φ is C² there: an open neighbourhood of a point with d > C has the row constant, and
at d = C exactly its first and second derivatives vanish). So the full NLP's KKT conditions at x* are the subset's with a zero
multiplier on every left-out row (stationarity, feasibility and complementarity unchanged) and its Lagrangian Hessian and active
Jacobian are the subset's (the same second-order conditions): the accepted answer is a KKT point — the same local minimum — of the full
NLP, within IPOPT's tolerances, not an approximation. A failed solve is tested the same way (its last iterate), so "no feasible lift"
is the full NLP's verdict at that point too. What the rule does not guarantee is that IPOPT on the full NLP would have reached the same
local minimum from the same start (the left-out rows' barrier terms change IPOPT's path): measured equal at 10, 15 and 20 kg (efforts
within 1e-12 … 3e-10 relative, the same cycles to failure and failing joint); a re-solve warm from a wrong answer (a missed point) ended
in another local minimum on the shared 8-interval test lift, hence the restart from the same start; a selection radius of 0.3 m moved
the 10 kg lift to another local minimum (0.390941 instead of 0.390829 s) through IPOPT's path, 0.1 m and 0.2 m did not.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InputError
from ..lifting import LiftTask
from ..limits import MAX_LIFT_CYCLES
from ..fatigue.repetition import step_cycle
from ..results.lift import LiftResult, cycle_table, fixed_motion_outcome
from ..results.motion import (CHECK_FACTOR, PHASES, carry_clearances, check_motion, fatigue_loads, fine_motion, lift_feet, lift_niosh,
                              motion_dict, sample_motion)
from .lift_nlp import CLEARANCE_SAMPLES, LiftProblem, smooth_step_guess
from .nlp import NLPRun
from .posture import CLEARANCE_RANGE_M, initial_state, q_vector

__all__ = ["solve_lift", "solve_active", "LiftSolve", "coarse_intervals", "refined_motion", "DEFAULT_REPLAN_CYCLES",
           "ACTIVE_SET_RADIUS_M", "ACTIVE_SET_MARGIN_M"]

#: cycles re-planned at most when none is given (each re-plan is one warm-started solve)
DEFAULT_REPLAN_CYCLES = 300
_MIN_CAPACITY = 1e-3
#: a solve imposes the clearance rows of the body points that come within this of the box (m) at a carry clearance sample of its start
ACTIVE_SET_RADIUS_M = 0.1
#: an answer stands when every left-out point is at least this clear of the box (m) at every carry clearance sample: the clearance
#: rows' saturation range, beyond which a row is constant (:func:`~fatigue_posture.optimize.posture.clearance_rows`)
ACTIVE_SET_MARGIN_M = CLEARANCE_RANGE_M


def _static_posture(session, lift: LiftTask, wrist) -> np.ndarray:
    """The endurance-optimal held posture with the box at ``wrist`` (the start of the motion), or the upright pose."""
    from ..body.statics import feet_on_ground_posture
    from .solve import solve
    task = replace(lift.task, box_mass_kg=lift.box_mass_kg, wrist_z_m=wrist[0], wrist_y_m=wrist[1])
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    result = solve(problem, session.model, session.statics, task)
    return q_vector(session.model, result.q) if result.success else feet_on_ground_posture(session.model, {})


def _run(problem, lift: LiftTask, x0, capacity, warm: tuple | None = None):
    lbg, ubg = problem.lbg.copy(), problem.ubg.copy()
    for ph in PHASES:
        rows = problem.groups[f"{ph}_zmp"].rows
        lbg[rows], ubg[rows] = lift.task.support
    multipliers = {} if warm is None else {"lam_x0": warm[0], "lam_g0": warm[1]}
    p = problem.p.pack({"box_mass_kg": lift.box_mass_kg, "pick": lift.pick, "place": lift.place, "durations": lift.durations,
                        "capacity": capacity, "box_size": lift.task.box_size_m})
    return problem.run(x0, p, lbg=lbg, ubg=ubg, **multipliers)


@dataclass
class LiftSolve:
    """One lift NLP answer of the active-set rule (module docstring): the accepted ``run`` of ``problem`` (the NLP of its clearance
    ``points``), every NLP solve it took (``rounds``: intervals, points, status, iterations, wall time s) and ``clearance_min_m``, each
    body point's smallest signed clearance (m) over the carry's clearance samples of the answer."""

    run: NLPRun
    problem: LiftProblem
    rounds: list[dict] = field(default_factory=list)
    clearance_min_m: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def nodes(self) -> dict[str, dict[str, np.ndarray]]:
        return self.problem.node_values(self.run.x)


def _clearance_minima(session, feet, lift: LiftTask, nodes) -> np.ndarray:
    """Each body point's smallest signed clearance from the box (m) over the carry's clearance samples of ``nodes`` (NaN stays NaN)."""
    return carry_clearances(feet, session.statics, lift, nodes, CLEARANCE_SAMPLES).min(axis=0)


def _warm_multipliers(problem: LiftProblem, warm: LiftSolve) -> tuple | None:
    """``(lam_x, lam_g)`` of ``warm``'s run in ``problem``'s rows: the same groups, the clearance rows by (sample, point), 0 for a point
    ``warm`` did not impose."""
    run, old = warm.run, warm.problem
    if run.lam_x is None or run.lam_g is None:
        return None
    lam = np.zeros(problem.lbg.size)
    for name, grp in problem.groups.items():
        if name != "clearance":
            lam[grp.rows] = run.lam_g[old.groups[name].rows]
    if "clearance" in problem.groups and "clearance" in old.groups:
        new = lam[problem.groups["clearance"].rows].reshape(-1, len(problem.points))
        prev = run.lam_g[old.groups["clearance"].rows].reshape(-1, len(old.points))
        where = {p: k for k, p in enumerate(old.points)}
        for k, p in enumerate(problem.points):
            if p in where:
                new[:, k] = prev[:, where[p]]
        lam[problem.groups["clearance"].rows] = new.ravel()
    return run.lam_x, lam


def solve_active(session, lift: LiftTask, nodes, capacity, *, keep: Sequence[int] = (), warm: LiftSolve | None = None, feet=None,
                 initial: Sequence[int] | None = None) -> LiftSolve:
    """The lift NLP on ``lift``'s grid from the motion ``nodes``, with the clearance rows of the points that can matter (module docstring).

    The points imposed first: ``keep`` and every point within :data:`ACTIVE_SET_RADIUS_M` of the box at a carry clearance sample of
    ``nodes`` (or exactly ``initial`` when given: a test's deliberately small subset). After each solve every point's clearance is
    evaluated at the answer; if a left-out point is less than :data:`ACTIVE_SET_MARGIN_M` clear anywhere (or its clearance is not a
    number), it and every left-out point within the radius are added and the NLP of the larger subset is solved again from the same
    start (``nodes`` and ``warm``'s multipliers: from the answer, IPOPT ended in another local minimum; module docstring), until no
    left-out point is that close. ``warm``: a previous answer whose motion is ``nodes`` (its multipliers start every solve). NLPs come
    from ``session.lift_problem(intervals, points)``, built once per subset.
    """
    feet = feet if feet is not None else lift_feet(session.model)
    radius_m, margin_m = ACTIVE_SET_RADIUS_M, ACTIVE_SET_MARGIN_M
    count = len(session.statics.clearance_entries)
    if initial is not None:
        chosen = {int(i) for i in initial}
    else:
        chosen = set(np.flatnonzero(_clearance_minima(session, feet, lift, nodes) < radius_m).tolist())
    chosen |= {int(i) for i in keep}
    rounds: list[dict] = []
    while True:
        problem = session.lift_problem(lift.intervals, sorted(chosen))
        multipliers = _warm_multipliers(problem, warm) if warm is not None else None
        run = _run(problem, lift, problem.pack_motion(nodes), capacity, warm=multipliers)
        minima = _clearance_minima(session, feet, lift, problem.node_values(run.x))
        left = np.setdiff1d(np.arange(count), np.asarray(problem.points, dtype=np.int64))
        missed = left[~(minima[left] >= margin_m)]  # NaN: missed
        rounds.append({"intervals": lift.intervals, "points": len(problem.points), "status": run.status, "iterations": run.iterations,
                       "wall_time_s": run.wall_time_s, "added": missed.tolist()})
        solved = LiftSolve(run, problem, rounds, minima)
        if missed.size == 0:
            return solved
        chosen |= set(missed.tolist()) | set(left[minima[left] < radius_m].tolist())


def _replan(session, feet, dynamics, lift: LiftTask, first: LiftSolve, loads_first, max_cycles: int, every: int, progress):
    """The fatigue-aware re-planning loop (module docstring, step 4); a JSON-ready dict."""
    params = {j: lift.task.joint_params(j) for j in lift.task.fatigue_joints}
    states = {j: initial_state(lift.task) for j in params}
    durations, loads = loads_first
    previous, t, records, plans = first, 0.0, [], []
    stopped, failure = "max_cycles", None
    for c in range(1, max_cycles + 1):
        if c > 1 and (c - 1) % every == 0:
            solved, nodes, plan, why = _replan_once(session, feet, dynamics, lift, previous, states, list(params), c)
            plans.append(plan)
            if why:
                stopped = why
                break
            previous = solved
            durations, loads = fatigue_loads(feet, dynamics, lift, nodes)
        step = step_cycle(states, durations, loads, params, rest_s=lift.rest_s)
        t_fail, joints = step.first_failure
        cycle_s = float(np.sum(durations)) + lift.rest_s
        records.append({"cycle": c, "t_end_s": t + (t_fail if joints else cycle_s), "ended_by_failure": bool(joints),
                        "peak_TL": dict(step.peak_load), "RC_end": dict(step.rc), "MF_end": {j: s[2] for j, s in step.states.items()}})
        if progress:
            progress(c, max_cycles, {"cycle": c, "RC": dict(step.rc)})
        if joints:
            stopped, failure = "joint failure", (t + t_fail, list(joints))
            break
        t += cycle_s
        states = dict(step.states)
    completed = sum(1 for r in records if not r["ended_by_failure"])
    failed = stopped in ("joint failure", "no feasible lift")  # an unconverged or unchecked re-plan proves nothing
    return {"cycles_to_failure": completed if failed else None, "cycles_completed": completed, "stopped_because": stopped,
            "failing_joint": failure[1][0] if failure else None, "failing_joints": failure[1] if failure else [],
            "endurance_s": failure[0] if failure else (t if failed else math.nan),
            "replan_every": every, "max_cycles": max_cycles, "cycles": records, "plans": plans}


def _replan_once(session, feet, dynamics, lift: LiftTask, previous: LiftSolve, states: dict, joints: list[str], c: int):
    """Re-plan cycle ``c`` from the previous motion, torques bounded by the capacities left: (solve, nodes, plan, why stop or "").

    The active-set rule of the first lift (module docstring), from the previous motion and its multipliers, its points kept."""
    model = session.model
    cap = np.ones(model.nq)
    for j, s in states.items():
        cap[model.index(j)] = max(s[0] + s[1], _MIN_CAPACITY)
    solved = solve_active(session, lift, previous.nodes, cap, keep=previous.problem.points, warm=previous, feet=feet)
    run, nodes = solved.run, solved.nodes
    capacity = {j: float(cap[model.index(j)]) for j in joints}
    check = check_motion(model, session.statics, lift, fine_motion(feet, dynamics, lift, nodes), cap) if run.feasible_optimum else None
    iterations = sum(r["iterations"] for r in solved.rounds)
    if check is not None and check["passed"]:
        return solved, nodes, {"cycle": c, "converged": True, "status": run.status, "iterations": iterations, "objective": run.f,
                               "capacity": capacity, "clearance_points": len(solved.problem.points),
                               "postures": {ph: nodes[ph]["s"][:: max(1, lift.intervals // 5)].tolist() for ph in PHASES}}, ""
    why = ("no feasible lift" if run.status == "Infeasible_Problem_Detected" else
           f"the re-planned motion of cycle {c} failed the 10x re-check" if run.feasible_optimum else
           f"the re-plan of cycle {c} did not converge (IPOPT {run.status})")
    return solved, nodes, {"cycle": c, "converged": run.feasible_optimum, "status": run.status, "capacity": capacity,
                           "fine_check": check}, why


def _endurance(outcome) -> float:
    """The time of the first failure (s); inf only if no joint ever fails; NaN if none within the cycles simulated."""
    if outcome is None or not (outcome.failed or outcome.holds_forever):
        return math.nan
    return outcome.endurance_s if outcome.failed else math.inf


def solve_lift(session, lift: LiftTask, *, replan: bool = False, replan_every: int = 1, max_cycles: int | None = None,
               replan_cycles: int | None = None, progress: Callable[[int, int, dict], None] | None = None) -> LiftResult:
    """Predict one lift and its fatigue over repetitions (module docstring).

    Args:
        session: the model's :class:`~fatigue_posture.optimize.session.Session`.
        replan: also re-plan the motion as the joints tire, every ``replan_every`` cycles.
        max_cycles: cycles simulated at most with the motion fixed (``None``: until failure, decided exactly).
        replan_cycles: cycles re-planned at most (default: ``max_cycles``, else :data:`DEFAULT_REPLAN_CYCLES`).
        progress: called with (cycle, max cycles, summary) while re-planning.
    """
    _check_lift_args(lift, replan_every=replan_every, max_cycles=max_cycles, replan_cycles=replan_cycles)
    model = session.model
    feet, dynamics = lift_feet(model), session.dynamics
    t0 = time.perf_counter()
    first, rounds = _first_lift(session, feet, lift)
    run, nodes = first.run, first.nodes
    motion = fine_motion(feet, dynamics, lift, nodes)
    check = check_motion(model, session.statics, lift, motion)
    success = run.feasible_optimum and check["passed"]
    durations, loads, outcome = np.zeros(0), {}, None
    if success:  # an unconverged or unchecked motion is not an answer: no loads, no fatigue figures for it
        durations, loads = fatigue_loads(feet, dynamics, lift, nodes)
        outcome = fixed_motion_outcome(lift, durations, loads, max_cycles=max_cycles)
    fine_rounds = [r for r in rounds if r["intervals"] == lift.intervals]
    solver = {"status": run.status, "converged": run.feasible_optimum, "iterations": sum(r["iterations"] for r in fine_rounds),
              "wall_time_s": time.perf_counter() - t0, "nlp_time_s": sum(r["wall_time_s"] for r in rounds), "objective": run.f,
              "max_violation": run.max_violation, "intervals_per_phase": lift.intervals, "check_samples_per_interval": CHECK_FACTOR,
              "clearance_points": len(first.problem.points), "clearance_min_m": _finite_or_none(np.min(first.clearance_min_m, initial=np.inf)),
              "nlp_solves": rounds}
    message = _lift_message(run, check, outcome, max_cycles)
    replanned = None
    if replan and success:
        cap_cycles = replan_cycles or max_cycles or DEFAULT_REPLAN_CYCLES
        replanned = _replan(session, feet, dynamics, lift, first, (durations, loads), cap_cycles, replan_every, progress)
    return LiftResult(success=bool(success), message=message, inputs={**lift.to_dict(), "urdf": str(model.urdf_path)}, solver=solver, motion=motion_dict(model, motion),
                      fine_check=check, dynamics_residual_max=check["dynamics_residual_N_m"],
                      fatigue_loads={"durations_s": durations.tolist(), "loads": {j: v.tolist() for j, v in loads.items()}},
                      cycles_to_failure=outcome.cycles_to_failure if outcome else None,
                      failing_joint=outcome.failing_joint if outcome and outcome.failed else None,
                      failing_joints=list(outcome.failing_joints) if outcome and outcome.failed else [],
                      endurance_s=_endurance(outcome), cycles=cycle_table(outcome) if outcome else [],
                      fatigue=outcome.to_json_dict() if outcome else {}, replanned=replanned, niosh=lift_niosh(model, lift).to_json_dict(),
                      nodes={ph: {k: v.tolist() for k, v in nodes[ph].items()} for ph in PHASES}, free_joints=list(feet.free))


def _finite_or_none(v) -> float | None:
    return float(v) if math.isfinite(float(v)) else None


def _check_lift_args(lift: LiftTask, **counts: int | None) -> None:
    """One line naming a bad argument of :func:`solve_lift` (the lift's type, a cycle count out of range)."""
    if not isinstance(lift, LiftTask):
        raise InputError(f"lift must be a LiftTask, got {type(lift).__name__}")
    for name, v in counts.items():
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_LIFT_CYCLES):
            raise InputError(f"{name} must be an integer in 1 … {MAX_LIFT_CYCLES}, got {v!r}")
    lift.task.validate()


def coarse_intervals(intervals: int) -> int | None:
    """The coarse grid of the first lift's start: the largest divisor of ``intervals`` in ``[3, intervals/2]`` (15 → 5, 8 → 4), or
    None (a prime or a small grid: the fine problem is solved from the smooth steps directly)."""
    return next((c for c in range(intervals // 2, 2, -1) if intervals % c == 0), None)


def refined_motion(nodes: dict[str, dict[str, np.ndarray]], durations, intervals: int) -> dict[str, dict[str, np.ndarray]]:
    """A motion's nodes on a grid ``intervals / coarse`` times finer: the same cubic spline exactly.

    The coarse spline's acceleration is linear on every coarse interval, so it is linear on every fine one too and the fine nodes
    sampled from it (:func:`~fatigue_posture.results.motion.sample_motion` at the fine nodes) satisfy the fine grid's defects exactly:
    the coarse optimum is a point of the fine NLP (its constraints hold at the coarse samples; between them they may not).
    """
    coarse = len(np.asarray(nodes[PHASES[0]]["s"])) - 1
    if intervals % coarse:
        raise InputError(f"a grid of {intervals} intervals does not refine one of {coarse}")
    out = {}
    for ph, d in zip(PHASES, durations):
        _, S, SD, SDD = sample_motion(nodes[ph], d, intervals // coarse)
        out[ph] = {"s": S, "sd": SD, "sdd": SDD}
    return out


def _smooth_start(session, feet, lift: LiftTask) -> dict[str, dict[str, np.ndarray]]:
    """The static optima at the pick and the place joined by smooth steps, on ``lift``'s grid (rest at both ends): nodes by phase."""
    qa, qb = _static_posture(session, lift, lift.pick), _static_posture(session, lift, lift.place)
    sa, sb = feet.free_values(qa), feet.free_values(qb)
    carry, back = lift.durations
    return {"carry": smooth_step_guess(sa, sb, carry, lift.intervals), "return": smooth_step_guess(sb, sa, back, lift.intervals)}


def _first_lift(session, feet, lift: LiftTask) -> tuple[LiftSolve, list[dict]]:
    """The fresh lift's NLP answer (step 1): coarse to fine, else from the smooth steps; and every NLP solve it took.

    First the lift on the coarse grid of :func:`coarse_intervals` (a third of the NLP's rows at 15 → 5 intervals) from the static
    optima at the pick and the place joined by smooth steps, then the fine NLP from that motion refined exactly
    (:func:`refined_motion`). This needs about half of the iterations of a fine solve from the smooth steps (15 kg: 36 + 56 instead of
    106; 20 kg: 39 + 54 instead of 181) and reaches the same optimum; at 10 kg the direct solve wanders into IPOPT's restoration and
    ends ``Infeasible_Problem_Detected`` (about 1100 iterations) where coarse to fine converges. If the coarse or the refined solve
    does not converge, the fine NLP is solved from the smooth steps (the former start).
    Every solve is :func:`solve_active`'s (the active set of clearance rows, module docstring).
    """
    cap = np.ones(session.model.nq)
    coarse = coarse_intervals(lift.intervals)
    solves: list[LiftSolve] = []
    rounds: list[dict] = []
    if coarse is not None:
        coarse_lift = replace(lift, intervals=coarse)
        first = solve_active(session, coarse_lift, _smooth_start(session, feet, coarse_lift), cap, feet=feet)
        rounds += first.rounds
        if first.run.feasible_optimum:
            solves.append(solve_active(session, lift, refined_motion(first.nodes, lift.durations, lift.intervals), cap, feet=feet))
            rounds += solves[-1].rounds
    if not solves or not solves[0].run.feasible_optimum:
        solves.append(solve_active(session, lift, _smooth_start(session, feet, lift), cap, feet=feet))
        rounds += solves[-1].rounds
    return solves[-1], rounds  # the refined solve when it converged, else the one from the smooth steps


def _lift_message(run, check: dict, outcome, max_cycles: int | None) -> str:
    """One line: why no lift was found, or when the fixed motion's first joint fails."""
    if not run.feasible_optimum:
        worst = max(run.violations, key=lambda g: run.violations[g][0])
        return f"no lift found: IPOPT {run.status} (largest violation {run.violations[worst][0]:.2g} in {worst})"
    if not check["passed"]:
        return "the motion failed the 10x re-check between collocation points: " + ", ".join(
            f"{k} {v:.3g}" for k, v in check.items() if k not in ("passed", "finite", "samples", "samples_per_interval"))
    assert outcome is not None  # a converged, re-checked motion has its fatigue outcome
    if outcome.failed:
        return f"{outcome.cycles_to_failure} whole cycles before the {outcome.failing_joint} fails"
    return "no joint ever fails with this lift repeated" if outcome.holds_forever else f"no failure within {max_cycles} cycles"
