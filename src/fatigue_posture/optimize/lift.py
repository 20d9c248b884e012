"""Predict a repetitive lift: the motion by optimal control, its fatigue over cycles, re-planned as joints tire.

:func:`solve_lift` solves the lift NLP (:mod:`.lift_nlp`) from the static optima at the pick and the place joined by smooth steps, re-checks
the motion at 10× the collocation grid (:mod:`fatigue_posture.results.motion`), and repeats its fine piecewise-constant target loads (with the rest) exactly
until a joint fails (:mod:`fatigue_posture.fatigue.repetition`). With ``replan`` the motion is re-optimized every ``replan_every`` cycles
with each fatigue joint bounded by its residual capacity at the cycle's start, ``RC_i τ_L,i ≤ τ_i ≤ RC_i τ_U,i``, the effort weighted by
``1/RC_i²`` and warm-started from the previous motion, until no feasible lift exists or a joint fails within a cycle (RC keeps falling
during a cycle). Also the revised NIOSH lifting equation (:mod:`fatigue_posture.niosh`). Nothing is an answer unless IPOPT converged and the
10× re-check passed.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from collections.abc import Callable

import numpy as np

from ..errors import InputError
from ..lifting import LiftTask
from ..limits import MAX_LIFT_CYCLES
from ..fatigue.repetition import step_cycle
from ..results.lift import LiftResult, cycle_table, fixed_motion_outcome
from ..results.motion import CHECK_FACTOR, PHASES, check_motion, fatigue_loads, fine_motion, lift_niosh, motion_dict
from .lift_nlp import smooth_step_guess
from .posture import initial_state, q_vector

__all__ = ["solve_lift", "DEFAULT_REPLAN_CYCLES"]

#: cycles re-planned at most when none is given (each re-plan is one warm-started solve)
DEFAULT_REPLAN_CYCLES = 300
_MIN_CAPACITY = 1e-3


def _static_posture(session, lift: LiftTask, wrist) -> np.ndarray:
    """The endurance-optimal held posture with the box at ``wrist`` (the start of the motion), or the upright pose."""
    from ..body.statics import feet_on_ground_posture
    from .solve import solve
    task = replace(lift.task, box_mass_kg=lift.box_mass_kg, wrist_z_m=wrist[0], wrist_y_m=wrist[1])
    problem = session.endurance_problem("converged", task.fatigue_joints, task.fatigue_model)
    result = solve(problem, session.model, session.statics, task)
    return q_vector(session.model, result.q) if result.success else feet_on_ground_posture(session.model, {})


def _run(problem, lift: LiftTask, x0, capacity, warm=None):
    lbg, ubg = problem.lbg.copy(), problem.ubg.copy()
    for ph in PHASES:
        rows = problem.groups[f"{ph}_zmp"].rows
        lbg[rows], ubg[rows] = lift.task.support
    multipliers = {} if warm is None else {"lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
    p = problem.p.pack({"box_mass_kg": lift.box_mass_kg, "pick": lift.pick, "place": lift.place, "durations": lift.durations,
                        "capacity": capacity, "box_size": lift.task.box_size_m})
    return problem.run(x0, p, lbg=lbg, ubg=ubg, **multipliers)


def _replan(session, problem, dynamics, lift: LiftTask, first, loads_first, max_cycles: int, every: int, progress):
    """The fatigue-aware re-planning loop (module docstring, step 4); a JSON-ready dict."""
    params = {j: lift.task.joint_params(j) for j in lift.task.fatigue_joints}
    states = {j: initial_state(lift.task) for j in params}
    durations, loads = loads_first
    previous, t, records, plans = first, 0.0, [], []
    stopped, failure = "max_cycles", None
    for c in range(1, max_cycles + 1):
        if c > 1 and (c - 1) % every == 0:
            run, nodes, plan, why = _replan_once(session, problem, dynamics, lift, previous, states, list(params), c)
            plans.append(plan)
            if why:
                stopped = why
                break
            previous = run
            durations, loads = fatigue_loads(problem.feet, dynamics, lift, nodes)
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


def _replan_once(session, problem, dynamics, lift: LiftTask, previous, states: dict, joints: list[str], c: int):
    """Re-plan cycle ``c`` from the previous motion, torques bounded by the capacities left: (run, nodes, plan, why stop or "")."""
    model = session.model
    cap = np.ones(model.nq)
    for j, s in states.items():
        cap[model.index(j)] = max(s[0] + s[1], _MIN_CAPACITY)
    run = _run(problem, lift, previous.x, cap, warm=previous)
    nodes = problem.node_values(run.x)
    capacity = {j: float(cap[model.index(j)]) for j in joints}
    check = check_motion(model, session.statics, lift, fine_motion(problem.feet, dynamics, lift, nodes), cap) if run.feasible_optimum else None
    if check is not None and check["passed"]:
        return run, nodes, {"cycle": c, "converged": True, "status": run.status, "iterations": run.iterations, "objective": run.f,
                            "capacity": capacity,
                            "postures": {ph: nodes[ph]["s"][:: max(1, problem.intervals // 5)].tolist() for ph in PHASES}}, ""
    why = ("no feasible lift" if run.status == "Infeasible_Problem_Detected" else
           f"the re-planned motion of cycle {c} failed the 10x re-check" if run.feasible_optimum else
           f"the re-plan of cycle {c} did not converge (IPOPT {run.status})")
    return run, nodes, {"cycle": c, "converged": run.feasible_optimum, "status": run.status, "capacity": capacity, "fine_check": check}, why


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
    problem, dynamics = session.lift_problem(lift.intervals), session.dynamics
    t0 = time.perf_counter()
    run = _first_lift(session, problem, lift)
    nodes = problem.node_values(run.x)
    motion = fine_motion(problem.feet, dynamics, lift, nodes)
    check = check_motion(model, session.statics, lift, motion)
    success = run.feasible_optimum and check["passed"]
    durations, loads, outcome = np.zeros(0), {}, None
    if success:  # an unconverged or unchecked motion is not an answer: no loads, no fatigue figures for it
        durations, loads = fatigue_loads(problem.feet, dynamics, lift, nodes)
        outcome = fixed_motion_outcome(lift, durations, loads, max_cycles=max_cycles)
    solver = {"status": run.status, "converged": run.feasible_optimum, "iterations": run.iterations,
              "wall_time_s": time.perf_counter() - t0, "nlp_time_s": run.wall_time_s, "objective": run.f,
              "max_violation": run.max_violation, "intervals_per_phase": lift.intervals, "check_samples_per_interval": CHECK_FACTOR}
    message = _lift_message(run, check, outcome, max_cycles)
    replanned = None
    if replan and success:
        cap_cycles = replan_cycles or max_cycles or DEFAULT_REPLAN_CYCLES
        replanned = _replan(session, problem, dynamics, lift, run, (durations, loads), cap_cycles, replan_every, progress)
    return LiftResult(success=bool(success), message=message, inputs={**lift.to_dict(), "urdf": str(model.urdf_path)}, solver=solver, motion=motion_dict(model, motion),
                      fine_check=check, dynamics_residual_max=check["dynamics_residual_N_m"],
                      fatigue_loads={"durations_s": durations.tolist(), "loads": {j: v.tolist() for j, v in loads.items()}},
                      cycles_to_failure=outcome.cycles_to_failure if outcome else None,
                      failing_joint=outcome.failing_joint if outcome and outcome.failed else None,
                      failing_joints=list(outcome.failing_joints) if outcome and outcome.failed else [],
                      endurance_s=_endurance(outcome), cycles=cycle_table(outcome) if outcome else [],
                      fatigue=outcome.to_json_dict() if outcome else {}, replanned=replanned, niosh=lift_niosh(model, lift).to_json_dict(),
                      nodes={ph: {k: v.tolist() for k, v in nodes[ph].items()} for ph in PHASES}, free_joints=list(problem.feet.free))


def _check_lift_args(lift: LiftTask, **counts: int | None) -> None:
    """One line naming a bad argument of :func:`solve_lift` (the lift's type, a cycle count out of range)."""
    if not isinstance(lift, LiftTask):
        raise InputError(f"lift must be a LiftTask, got {type(lift).__name__}")
    for name, v in counts.items():
        if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_LIFT_CYCLES):
            raise InputError(f"{name} must be an integer in 1 … {MAX_LIFT_CYCLES}, got {v!r}")
    lift.task.validate()


def _first_lift(session, problem, lift: LiftTask):
    """The fresh lift's NLP run from the static optima at the pick and the place joined by smooth steps (step 1)."""
    qa, qb = _static_posture(session, lift, lift.pick), _static_posture(session, lift, lift.place)
    sa, sb = problem.feet.free_values(qa), problem.feet.free_values(qb)
    carry, back = lift.durations
    x0 = problem.pack_motion({"carry": smooth_step_guess(sa, sb, carry, lift.intervals),
                              "return": smooth_step_guess(sb, sa, back, lift.intervals)})
    return _run(problem, lift, x0, np.ones(session.model.nq))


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
