"""Maximum acceptable load: the heaviest box that can be held for a required time.

For a required endurance time T_req and a wrist position, the exact problem
with the converged formulation (see :mod:`fatigue_posture.problem`) is

    maximize m over (q, m)
    subject to the posture constraints of the paper (joint limits and
    lower-body ranges Eq. 26, 36–38; torque limits Eq. 27; feet Eq. 28; ZMP
    Eq. 29; wrist Eq. 30) with the box mass m a variable, and
    RC_i(T_req) − TL_i ≥ 0 for every fatigue joint i (the exact closed-form
    failure margin, :func:`fatigue_posture.problem.failure_margin`).

T_req, the wrist position, the 3CC parameters and the initial state are NLP
parameters, so one built NLP serves a whole curve of required times.
Independently, :func:`max_load_bisection` bisects on m with
:func:`fatigue_posture.solve.solve` (maximum endurance at fixed m, which
decreases with m) until the endurance equals T_req; the two agree (tested).

Every answer is re-checked: the posture is re-evaluated with the statics and
each joint re-simulated with the exact 3CC simulator at the answer's mass;
``success`` needs the re-simulated endurance to be at least T_req (relative
tolerance 1e-6) and the constraints to hold.

An experiment file can ask for a curve::

    [max_load]
    endurance_s = [30.0, 60.0, 120.0, 300.0]   # required endurance times, s
    bisection_check = false                    # also bisect with solve() and report both
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from .model import HumanModel
from .problem import (
    FATIGUE_JOINTS_DEFAULT,
    Task,
    _posture_bounds,
    _posture_constraints,
    _regularization,
    _stack,
    failure_margin,
)
from .fatigue import target_load, target_load_casadi
from .statics import Statics, feet_on_ground_posture

__all__ = [
    "MaxLoadProblem",
    "MaxLoadResult",
    "build_max_load_problem",
    "max_load",
    "max_load_curve",
    "max_load_bisection",
    "max_load_cli",
    "normalize_max_load",
    "run_max_load_study",
]

_M_MAX_KG = 1000.0
_M_SCALE = 10.0
_FEAS_TOL = 1e-6
_RESIM_REL_TOL = 1e-6
_ACTIVE_TOL = 1e-6


@dataclass
class MaxLoadProblem:
    """A built maximum-load NLP (reused across required times and wrist positions).

    Attributes:
        solver: IPOPT over x = (q, m); parameters [T_req, wrist z, wrist y,
            L_D, L_R, M_R0, M_A0, M_F0, F_1, R_1, …].
        nq: joints; x[nq] is the box mass.
        lbg, ubg, groups: constraint bounds and groups (as in BuiltProblem).
        fatigue_joints: the fatigue joints, in parameter order.
    """

    solver: ca.Function
    nq: int
    lbg: np.ndarray
    ubg: np.ndarray
    groups: dict
    fatigue_joints: tuple[str, ...]

    def parameter_vector(self, task: Task, required_endurance_s: float) -> np.ndarray:
        p = task.parameter_vector(self.fatigue_joints)
        p[0] = required_endurance_s  # slot 0 holds T_req instead of the box mass
        return p


def build_max_load_problem(
    model: HumanModel,
    statics: Statics,
    fatigue_joints: Sequence[str] = FATIGUE_JOINTS_DEFAULT,
    regularization: float = 1e-6,
    ipopt_options: Mapping[str, object] | None = None,
) -> MaxLoadProblem:
    """Build the NLP "maximize m s.t. posture constraints and RC_i(T_req) ≥ TL_i" (module docstring)."""
    fatigue_joints = tuple(fatigue_joints)
    n = len(fatigue_joints)
    par = ca.SX.sym("p", 8 + 2 * n)
    T, wz, wy, L_D, L_R, MR0, MA0, MF0 = (par[i] for i in range(8))
    q = ca.SX.sym("q", model.nq)
    m = ca.SX.sym("m")
    tau, groups = _posture_constraints(model, statics, q, m, wz, wy)
    lo_t, hi_t = model.torque_limits()
    margins = []
    for i, j in enumerate(fatigue_joints):
        k = model.index(j)
        TL = target_load_casadi(tau[k], lo_t[k], hi_t[k])
        margins.append(failure_margin(T, TL, par[8 + 2 * i], par[9 + 2 * i], L_D, L_R, MR0, MA0, MF0))
    groups.append(("failure_margin", ca.vertcat(*margins), 0.0, np.inf, "residual capacity ≥ target load at the required time (Eq. 35)"))
    g, lbg, ubg, index = _stack(groups)
    f = -m / _M_SCALE + _regularization(model, q, regularization)
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-10,
        "ipopt.constr_viol_tol": 1e-10,
        "ipopt.max_iter": 3000,
    }
    for k, v in (ipopt_options or {}).items():
        opts[k if k.startswith("ipopt.") else f"ipopt.{k}"] = v
    solver = ca.nlpsol("max_load", "ipopt", {"x": ca.vertcat(q, m), "p": par, "f": f, "g": g}, opts)
    return MaxLoadProblem(solver=solver, nq=model.nq, lbg=lbg, ubg=ubg, groups=index, fatigue_joints=fatigue_joints)


@dataclass
class MaxLoadResult:
    """The heaviest box for a required endurance time (SI units).

    Attributes:
        required_endurance_s: T_req, s.
        wrist_z_m, wrist_y_m: wrist position, m.
        mass_kg: the maximum box mass, kg (the solver's last iterate when not success).
        success: converged, feasible, and the re-simulated endurance ≥ T_req.
        message: one line: the answer and what limits it, or why there is none.
        resimulated_endurance_s: exact endurance of the returned posture with mass_kg, s.
        joint_endurance_s: exact endurance per fatigue joint, s.
        failing_joint: the joint that fails first in the re-simulation.
        limiting: "fatigue" (the failure margins bind) or "strength" (a torque limit binds).
        limiting_joints: joints whose margin (or torque limit) is active.
        q, torques, target_load: the posture (m, rad), its torques (N·m), TL per fatigue joint.
        solver: {status, success, iterations, wall_time_s}.
        bisection_mass_kg: the bisection cross-check (None unless asked).
        inputs: the task (``dataclasses.asdict``).
    """

    required_endurance_s: float
    wrist_z_m: float
    wrist_y_m: float
    mass_kg: float
    success: bool
    message: str
    resimulated_endurance_s: float
    joint_endurance_s: dict
    failing_joint: str
    limiting: str
    limiting_joints: list
    q: dict
    torques: dict
    target_load: dict
    solver: dict
    bisection_mass_kg: float | None = None
    inputs: dict = field(default_factory=dict)

    def to_json_dict(self) -> dict:
        from .results import _encode

        return _encode(asdict(self))


def _task_for(model: HumanModel, task: Task | None, wrist) -> Task:
    from dataclasses import replace

    task = task or Task.from_params(model.params)
    if wrist is not None:
        z, y = (float(v) for v in wrist)
        task = replace(task, wrist_z=z, wrist_y=y)
    task.validate()
    return task


def _starts(model: HumanModel, lbx: np.ndarray, ubx: np.ndarray, starts: int, seed: int, warm: np.ndarray | None):
    nq = model.nq
    out = []
    if warm is not None:
        out.append(np.clip(warm, lbx, ubx))
    base = np.zeros(nq + 1)
    base[nq] = 10.0
    out.append(np.clip(base, lbx, ubx))
    for k in range(1, starts):
        rng = np.random.default_rng(seed + k)
        x = np.empty(nq + 1)
        x[:nq] = feet_on_ground_posture(model, model.q_dict(rng.uniform(lbx[:nq], ubx[:nq])))
        x[nq] = rng.uniform(1.0, 40.0)
        out.append(np.clip(x, lbx, ubx))
    return out


def max_load(
    model: HumanModel,
    statics: Statics,
    required_endurance_s: float,
    wrist: tuple[float, float] | None = None,
    *,
    task: Task | None = None,
    problem: MaxLoadProblem | None = None,
    starts: int = 1,
    seed: int = 0,
    warm_start: np.ndarray | None = None,
    bisection_check: bool = False,
) -> MaxLoadResult:
    """The heaviest box that can be held for ``required_endurance_s`` and the posture to use.

    Args:
        model, statics: the human model.
        required_endurance_s: T_req > 0, s.
        wrist: (z, y) wrist position, m (default: the task's).
        task: fatigue parameters, initial state, lower-body ranges and
            support (default: the paper's task); its box mass is ignored.
        problem: a built :class:`MaxLoadProblem` (default: built here).
        starts: starting points (0: q = 0, m = 10 kg; more: seeded random).
        seed: seed of the random starts.
        warm_start: x = (q, m) of a previous answer, tried first.
        bisection_check: also run :func:`max_load_bisection` and store its mass.

    Returns:
        A :class:`MaxLoadResult`.
    """
    if not (isinstance(required_endurance_s, (int, float)) and math.isfinite(required_endurance_s) and required_endurance_s > 0):
        raise ValueError(f"required endurance must be a positive finite number of seconds, got {required_endurance_s}")
    task = _task_for(model, task, wrist)
    joints = task.fatigue_joints if problem is None else problem.fatigue_joints
    problem = problem or build_max_load_problem(model, statics, joints)
    T_req = float(required_endurance_s)
    p = problem.parameter_vector(task, T_req)
    q_lo, q_hi = _posture_bounds(model, task)
    lbx = np.concatenate([q_lo, [0.0]])
    ubx = np.concatenate([q_hi, [_M_MAX_KG]])
    lbg, ubg = problem.lbg.copy(), problem.ubg.copy()
    zmp = problem.groups["zmp"][0]
    lbg[zmp], ubg[zmp] = task.support
    best = None
    t0 = time.perf_counter()
    for x0 in _starts(model, lbx, ubx, starts, seed, warm_start):
        sol = problem.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = problem.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        viol = float(np.max(np.maximum(np.maximum(lbg - g, g - ubg), 0.0))) if g.size else 0.0
        ok = bool(stats["success"]) and viol <= _FEAS_TOL
        cand = (ok, x[-1] if ok else -viol, x, g, stats["return_status"], int(stats["iter_count"]))
        if best is None or (cand[0], cand[1]) > (best[0], best[1]):
            best = cand
    wall = time.perf_counter() - t0
    ok, _, x, g, status, iters = best
    res = _result(model, statics, problem, task, T_req, x, g, lbg, ubg, ok, status, iters, wall)
    if bisection_check:
        res.bisection_mass_kg = max_load_bisection(model, statics, T_req, task=task)
    return res


def _result(model, statics, problem, task, T_req, x, g, lbg, ubg, ok, status, iters, wall) -> MaxLoadResult:
    from .solve import resimulate

    nq = model.nq
    q, m = x[:nq], float(x[nq])
    st = statics.evaluate(q, m)
    lo, hi = model.torque_limits()
    tl, jt = {}, {}
    for j in problem.fatigue_joints:
        k = model.index(j)
        tl[j] = float(target_load(st.torques[j], lo[k], hi[k]))
        jt[j] = resimulate(task, j, tl[j]).endurance_time_s
    resim = min(jt.values())
    failing = min(jt, key=jt.get)
    margins = g[problem.groups["failure_margin"][0]]
    tau_norm = g[problem.groups["torque_limits"][0]]
    active_fatigue = [j for j, v in zip(problem.fatigue_joints, margins) if v <= _ACTIVE_TOL]
    active_strength = [model.joint_names[k] for k, v in enumerate(tau_norm) if v <= _ACTIVE_TOL or v >= 1 - _ACTIVE_TOL]
    active_strength = [j for j in active_strength if j not in ("global_forward", "global_up", "global_rotation")]
    if active_fatigue:
        limiting, limiting_joints = "fatigue", sorted(active_fatigue, key=jt.get)
    elif active_strength:
        limiting, limiting_joints = "strength", active_strength
    else:
        limiting, limiting_joints = "none", []
    holds = resim >= T_req * (1 - _RESIM_REL_TOL)
    success = bool(ok and holds and m > 0)
    if success:
        what = (
            f"fatigue of {', '.join(limiting_joints)}" if limiting == "fatigue" else
            f"the strength of {', '.join(limiting_joints)}" if limiting == "strength" else "no active constraint"
        )
        resim_s = "held forever" if not math.isfinite(resim) else f"re-simulated {resim:.3f} s"
        message = f"max load {m:.3f} kg for {T_req:g} s ({resim_s}); limited by {what}"
    elif ok and not holds:
        message = f"solver answer {m:.3f} kg does not hold for {T_req:g} s when re-simulated ({resim:.3f} s)"
    elif ok:
        message = f"no box can be held for {T_req:g} s at this wrist position (the best is an empty hand)"
    else:
        viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
        worst = max(problem.groups.items(), key=lambda kv: float(np.max(viol[kv[1][0]])) if viol[kv[1][0]].size else 0.0)
        message = f"no feasible posture found for {T_req:g} s: cannot meet {worst[1][1]} (IPOPT: {status})"
    return MaxLoadResult(
        required_endurance_s=T_req,
        wrist_z_m=task.wrist_z,
        wrist_y_m=task.wrist_y,
        mass_kg=m,
        success=success,
        message=message,
        resimulated_endurance_s=resim,
        joint_endurance_s=jt,
        failing_joint=failing,
        limiting=limiting,
        limiting_joints=limiting_joints,
        q=st.q,
        torques=st.torques,
        target_load=tl,
        solver={"status": status, "success": bool(ok), "iterations": iters, "wall_time_s": wall},
        inputs=json.loads(json.dumps({k: (dict(v) if hasattr(v, "items") else v) for k, v in asdict(task).items()})),
    )


def max_load_curve(
    model: HumanModel,
    statics: Statics,
    required_endurances_s: Sequence[float],
    wrist: tuple[float, float] | None = None,
    *,
    task: Task | None = None,
    problem: MaxLoadProblem | None = None,
    starts: int = 1,
    bisection_check: bool = False,
) -> list[MaxLoadResult]:
    """Maximum mass against required endurance (one built NLP, each answer warm-starting the next).

    Returns:
        One :class:`MaxLoadResult` per required time, in the given order.
    """
    task = _task_for(model, task, wrist)
    problem = problem or build_max_load_problem(model, statics, task.fatigue_joints)
    order = sorted(range(len(required_endurances_s)), key=lambda i: required_endurances_s[i])
    out: list = [None] * len(required_endurances_s)
    warm = None
    for i in order:
        r = max_load(model, statics, required_endurances_s[i], task=task, problem=problem, starts=starts, warm_start=warm, bisection_check=bisection_check)
        if r.success:
            warm = np.array([r.q[n] for n in model.joint_names] + [r.mass_kg])
        out[i] = r
    return out


def max_load_bisection(
    model: HumanModel,
    statics: Statics,
    required_endurance_s: float,
    wrist: tuple[float, float] | None = None,
    *,
    task: Task | None = None,
    problem=None,
    tol_kg: float = 1e-6,
    starts: int = 1,
) -> float:
    """Cross-check: bisect on the box mass with :func:`~fatigue_posture.solve.solve` (max endurance at fixed m).

    The endurance of a failed (infeasible) solve counts as 0. Returns the
    largest mass (within ``tol_kg``) whose maximum endurance is ≥ T_req, or
    0.0 when even an empty hand fails.
    """
    from dataclasses import replace

    from .problem import build_problem
    from .solve import solve

    task = _task_for(model, task, wrist)
    problem = problem or build_problem(model, statics, "converged", fatigue_joints=task.fatigue_joints)
    T_req = float(required_endurance_s)

    def endurance(m: float) -> float:
        r = solve(problem, model, statics, replace(task, box_mass=m), starts=starts)
        return r.resimulated_endurance_time_s if r.success else 0.0

    if endurance(0.0) < T_req:
        return 0.0
    lo, hi = 0.0, 10.0
    while endurance(hi) >= T_req:
        lo, hi = hi, 2 * hi
        if hi > _M_MAX_KG:
            return math.inf
    while hi - lo > tol_kg:
        mid = 0.5 * (lo + hi)
        if endurance(mid) >= T_req:
            lo = mid
        else:
            hi = mid
    return lo


# --------------------------------------------------------------------------- experiment files and CLI
def normalize_max_load(raw, exp) -> dict:
    """Validate a ``[max_load]`` table → {"endurance_s": [..], "bisection_check": bool, "starts": int}."""
    from . import experiments as ex

    ex._check_table("max_load", raw, ("endurance_s", "bisection_check", "starts"))
    if "endurance_s" not in raw:
        ex._fail("max_load.endurance_s", "required: the required endurance time(s), s (a number or an array)")
    values = raw["endurance_s"] if isinstance(raw["endurance_s"], list) else [raw["endurance_s"]]
    if not values:
        ex._fail("max_load.endurance_s", "must not be an empty array")
    num = ex._Num("s", gt=0.0)
    return {
        "endurance_s": [num.check(f"max_load.endurance_s[{i}]", v) for i, v in enumerate(values)],
        "bisection_check": ex._Bool().check("max_load.bisection_check", raw.get("bisection_check", False)),
        "starts": ex._Num(ge=1, integer=True).check("max_load.starts", raw.get("starts", 1)),
    }


def run_max_load_study(exp, model: HumanModel, statics: Statics, task: Task) -> list[MaxLoadResult]:
    """The ``[max_load]`` curve of an experiment (its base task and wrist)."""
    cfg = exp.max_load
    return max_load_curve(model, statics, cfg["endurance_s"], task=task, starts=cfg["starts"], bisection_check=cfg["bisection_check"])


def max_load_cli(
    endurance_s: float | Sequence[float],
    wrist: tuple[float, float] | None = None,
    *,
    urdf=None,
    json_path=None,
    plot_path=None,
    bisection_check: bool = False,
    starts: int = 1,
    keep_failures: bool = False,
    stream=None,
) -> int:
    """``fatigue-posture max-load --endurance S [S …] [--wrist Z Y] [--urdf PATH] [--json PATH] [--plot PNG] [--check]``.

    Checks ``json_path`` and ``plot_path`` first (their directory must exist;
    it is not created; a plot needs an image suffix), then prints one line per
    required time with an answer (mass, posture summary, limiting joints) to
    ``stream`` and one line per required time without an answer (the reason)
    on stderr. When some required time has no answer, the JSON and the plot
    are not written unless ``keep_failures`` (then the JSON holds every
    result with its ``success`` flag and the plot the answers found).

    Exit code: 0 every answer found; 1 some required time has no answer;
    2 bad input (nothing computed, nothing written).
    """
    from pathlib import Path

    from .model import load_model
    from .statics import build_statics
    from .study_plots import check_output_path

    stream = stream or sys.stdout
    values = [endurance_s] if isinstance(endurance_s, (int, float)) else list(endurance_s)
    try:
        if not values:
            raise ValueError("--endurance needs at least one value (s)")
        for v in values:
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"--endurance values must be positive finite seconds, got {v}")
        if wrist is not None and not all(math.isfinite(v) for v in wrist):
            raise ValueError(f"--wrist values must be finite numbers (m), got {list(wrist)}")
        if starts < 1:
            raise ValueError(f"--starts must be >= 1, got {starts}")
        if json_path:
            check_output_path(json_path, "--json")
        if plot_path:
            check_output_path(plot_path, "--plot", plot=True)
        model = load_model(urdf)
        statics = build_statics(model)
        results = max_load_curve(model, statics, values, wrist=wrist, starts=starts, bisection_check=bisection_check)
    except (ValueError, OSError, KeyError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"fatigue-posture: error: {msg}", file=sys.stderr)
        return 2
    for r in results:
        where = f"T = {r.required_endurance_s:g} s, wrist ({r.wrist_z_m:g}, {r.wrist_y_m:g}) m"
        if not r.success:
            print(f"fatigue-posture: {where}: no answer: {r.message}", file=sys.stderr)
            continue
        extra = f"; bisection with solve(): {r.bisection_mass_kg:.4f} kg" if r.bisection_mass_kg is not None else ""
        print(f"{where}: {r.message}{extra}", file=stream)
        angles = ", ".join(f"{j} {r.q[j]:.3f}" for j in ("spine", "shoulder", "elbow", "hip", "knee", "ankle") if j in r.q)
        print(f"  posture (rad): {angles}", file=stream)
    complete = all(r.success for r in results)
    if not complete and not keep_failures:
        if json_path or plot_path:
            print("fatigue-posture: nothing written (not every required time has an answer)", file=sys.stderr)
        return 1
    try:
        if json_path:
            from .experiments import _write_json

            _write_json(Path(json_path), [r.to_json_dict() for r in results])
            print(f"wrote {json_path}", file=stream)
        if plot_path and any(r.success for r in results):
            from .study_plots import plot_max_load_curve

            plot_max_load_curve(results, plot_path)
            print(f"wrote {plot_path}", file=stream)
    except (ValueError, OSError) as exc:
        print(f"fatigue-posture: error: {exc}", file=sys.stderr)
        return 2
    return 0 if complete else 1
