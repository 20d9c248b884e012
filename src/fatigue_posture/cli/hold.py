"""Subcommands about one held posture: ``torques``, ``simulate``, ``solve``, ``plot``, ``show``."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Mapping
from typing import Any

from ..errors import EXIT_NO_ANSWER, EXIT_OK, InputError
from .output import (Console, check_count, check_fields, check_out_dir, check_output_path, check_outputs, check_value, ctrl_c_ends, finite,
                     fmt_deg, option_name, polish_progress, report)

__all__ = ["cmd_torques", "cmd_simulate", "cmd_solve", "cmd_plot", "cmd_show", "box_size_override", "certificate_line", "resolve_starts"]


# ---------------------------------------------------------------- torques
#: ``torques --q``: a value may lie this far outside its joint limit (rad or m), so limits typed to 4 decimals pass
Q_LIMIT_SLACK = 1e-4
#: the keys of the ``torques --json`` file, each an attribute of the statics result
_STATICS_KEYS = ("torques", "frames", "zmp_z_m", "ground_reaction", "segment_angles_rad", "com", "q", "box_mass_kg")


def cmd_torques(args: argparse.Namespace) -> int:
    """``torques --q Q… [--box-mass-kg KG]``: joint torques, ground reaction and ZMP of a held posture."""
    from ..analyses.hold import BOX_MASS_KG
    from ..optimize.session import session_for

    con = Console(args)
    check_outputs(args)
    session = session_for(args.urdf)
    model = session.model
    if len(args.q) != model.nq:
        raise InputError(f"--q takes {model.nq} values in the order {' '.join(model.joint_names)} (m, rad); got {len(args.q)}")
    finite("--q", args.q)
    for name, v, a, b in zip(model.joint_names, args.q, *model.limits()):  # Table 4, the URDF's <limit>: rad, or m (translations)
        if not a - Q_LIMIT_SLACK <= v <= b + Q_LIMIT_SLACK:
            unit = "rad" if model.params.joint(name).revolute else "m"
            raise InputError(f"--q {name} = {v:g} {unit} is outside its joint limits [{a:.4f}, {b:.4f}] {unit} (Table 4)")
    check_value("--box-mass-kg", args.box_mass_kg, BOX_MASS_KG, " (the max-load bound)")
    result = session.statics.evaluate(args.q, args.box_mass_kg)
    lo, hi = model.torque_limits()
    con.result(f"{'joint':<16} {'q':>10}     {'torque':>11}  {'Table 5 range':>18}")
    for k, name in enumerate(model.joint_names):
        prismatic = not model.params.joint(name).revolute
        q_txt = f"{result.q[name]:>8.4f} m  " if prismatic else f"{fmt_deg(result.q[name]):>8} deg"
        unit_t = "N" if prismatic else "N·m"
        con.result(f"{name:<16} {q_txt} {result.torques[name]:>9.2f} {unit_t:<4} [{lo[k]:.1f}, {hi[k]:.1f}]")
    grf = result.ground_reaction
    con.result(f"ground reaction: fz = {grf['fz']:.2f} N, fy = {grf['fy']:.2f} N, moment = {grf['moment']:.2f} N·m (about x at the ankle)")
    con.result(f"ZMP z = {result.zmp_z_m:.4f} m; combined COM (z, y) = ({result.com['z']:.4f}, {result.com['y']:.4f}) m")
    if args.json:
        units = {"torques": "N·m (revolute), N (prismatic)", "frames": "m", "angles": "rad"}
        con.write_json(args.json, {**{k: getattr(result, k) for k in _STATICS_KEYS}, "units": units})
    return EXIT_OK


# ---------------------------------------------------------------- simulate
def cmd_simulate(args: argparse.Namespace) -> int:
    """``simulate --joint J --target-load TL``: one joint under a constant load (with ``--work-s``: hold–rest cycles)."""
    from ..params import load_parameters
    from ..task import Task
    from .workrest import cmd_simulate_timeline, fatigue_task

    con = Console(args)
    params = load_parameters()
    valid = list(params.fatigue.joints)
    if args.joint not in valid:
        raise InputError(f"--joint {args.joint!r} has no fatigue parameters; valid joints: {', '.join(valid)}")
    tl = args.target_load
    if not (math.isfinite(tl) and 0.0 < tl <= 1.0):
        raise InputError(f"--target-load must be a fraction of strength in (0, 1], got {tl}")
    if args.t_end_s is not None and not (math.isfinite(args.t_end_s) and args.t_end_s > 0):
        raise InputError(f"--t-end-s must be a positive number of seconds, got {args.t_end_s}")
    check_count("--samples", args.samples, 2, 1_000_000)
    check_outputs(args)
    task = fatigue_task(args, Task.from_params(params))
    if args.work_s is not None:
        if args.t_end_s is not None:
            raise InputError("--t-end-s is for a constant load; with --work-s the cycles end the simulation (--cycles)")
        return cmd_simulate_timeline(args, con, task, params)
    for name in ("rest_s", "cycles", "recover"):
        if getattr(args, name) is not None:
            raise InputError(f"{option_name(name)} needs --work-s (a work–rest cycle)")
    if args.duty_cycle:
        raise InputError("--duty-cycle needs --work-s and --rest-s (a work–rest cycle)")
    from ..api import constant_load_run

    sim, traj, payload = constant_load_run(args.joint, tl, initial=args.initial, task=task, samples=args.samples, t_end_s=args.t_end_s)
    if sim.holds_forever:
        con.result(f"{args.joint}: target load {tl:g} can be held forever (RC stays above TL; the infinite-endurance limit TL_c: docs/model.md)")
    elif sim.failed_at_start:
        con.result(f"{args.joint}: target load {tl:g} exceeds the residual capacity at t = 0 (endurance 0 s)")
    else:
        con.result(f"{args.joint}: endurance time {sim.endurance_s:.4f} s at target load {tl:g} (initial state: {args.initial})")
    if args.json:
        con.write_json(args.json, payload)
    if args.plot:
        from ..views.plots import plot_compartments

        plot_compartments(traj, tl, sim.endurance_s, args.joint, args.plot)
        con.log(f"wrote {args.plot}")
    return EXIT_OK


# ---------------------------------------------------------------- solve
def _paper_cell(paper: Mapping[str, Any] | None, key: str, j: str, width: int, text: Any) -> str:
    """The paper's value of joint ``j`` in table ``key`` as one more column (blank if it has none; nothing off the paper's case)."""
    if not paper:
        return ""
    v = paper[key].get(j)
    return f" {'' if v is None else text(v):>{width}}"


def _print_tables(con: Console, result: Any, paper: Mapping[str, Any] | None) -> None:
    """The Table 6 and Table 7 analogues; the paper's columns when the task is the paper's (``paper``)."""
    con.result()
    con.result(f"Table 6 analogue ({result.formulation} formulation)" + ("   ours vs paper" if paper else ""))
    ref = f" {'paper':>8}" if paper else ""
    con.result(f"{'joint':<10} {'angle (deg)':>12}{ref} {'torque (N·m)':>13}{ref} {'TL':>7}")
    for j in result.target_load:
        pa, pt = _paper_cell(paper, "angles_rad", j, 8, fmt_deg), _paper_cell(paper, "torques_N_m", j, 8, lambda v: f"{v:.1f}")
        con.result(f"{j:<10} {fmt_deg(result.q[j]):>12}{pa} {result.torques[j]:>13.1f}{pt} {result.target_load[j]:>7.3f}")
    con.result()
    con.result("Table 7 analogue: failure condition RC(T) − TL(T), exact re-simulation at the optimizer's T")
    con.result(f"{'joint':<10} {'ours':>10}" + (f" {'paper':>10}" if paper else "") + f" {'endurance (s)':>14}")
    for j in sorted(result.failure_condition, key=result.failure_condition.get):
        ref = _paper_cell(paper, "failure_condition", j, 10, lambda v: f"{v:.6f}")
        con.result(f"{j:<10} {result.failure_condition[j]:>10.6f}{ref} {result.joint_endurance_s[j]:>14.3f}")
    con.result()
    paper_T = f"; paper: {paper['endurance_s']} s" if paper else ""
    con.result(f"endurance time T = {result.endurance_s:.3f} s (optimizer), {result.resimulated_endurance_s:.3f} s"
               f" (exact re-simulation){paper_T}")
    together = [j for j in result.failing_joints if j != result.failing_joint]
    also = f" (within 0.01 %: {', '.join(together)})" if together else ""
    first = result.failing_joint or "none (every fatigue joint holds forever)"
    con.result(f"first to fail: {first}{also}; ZMP z = {result.zmp_z_m:.4f} m")
    s = result.solver
    con.result(f"solver: {s['status']}, {s['iterations']} iterations, {s['wall_time_s']:.3f} s wall time (kept polish)")
    line = certificate_line(result.search)
    if line:
        con.result(line)
    for k, alt in enumerate(result.alternatives, 1):
        T = alt["endurance_s"]
        gain = f" ({(T / result.endurance_s - 1) * 100:+.1f} %)" if math.isfinite(result.endurance_s) else ""
        con.result(f"alternative {k}: {alt['label']}: {T:.3f} s{gain}")


def resolve_starts(args: argparse.Namespace, local_default: int) -> None:
    """``--starts``: its default for ``--search`` (0 global, ``local_default`` local), checked against the limits."""
    from ..limits import MAX_STARTS

    if args.starts is None:
        args.starts = 0 if args.search == "global" else local_default
    check_count("--starts", args.starts, 1 if args.search == "local" else 0, MAX_STARTS, f" with --search {args.search}")


def certificate_line(search: dict) -> str:
    """One line: how the global search covered the postures (empty for a plain multi-start)."""
    if not search:
        return ""
    res = search.get("grid_resolution_deg")
    grid = f"grid {'×'.join(map(str, search.get('grid_shape', [])))} at {res:g} deg" if res else search.get("method", "")
    best = search.get("grid_best_endurance_s")
    gap = f", best grid posture {best:.3f} s" if isinstance(best, float) and math.isfinite(best) else ""
    return (f"search: {search.get('method')}, {search.get('postures_evaluated', 0)} postures evaluated ({grid}),"
            f" {search.get('candidates_polished', 0)} candidates polished{gap}; held-forever check"
            f" {search.get('held_forever_check', 'n/a')}")


def box_size_override(args: argparse.Namespace) -> dict:
    """``--box-size DEPTH HEIGHT`` (m, >= 0) as a :class:`~fatigue_posture.task.Task` override."""
    size = getattr(args, "box_size", None)
    if size is None:
        return {}
    finite("--box-size", size)
    if min(size) < 0 or max(size) > 10:
        raise InputError(f"--box-size takes depth and height in m, each in [0, 10], got {size[0]:g} {size[1]:g}")
    return {"box_size_m": (float(size[0]), float(size[1]))}


def _check_solve_options(args: argparse.Namespace) -> None:
    """``solve``'s options (their ranges those of the strategy request's fields) and its outputs, checked before computing."""
    from ..analyses.strategy import StrategyRequest
    from ..limits import LOCAL_DEFAULT_STARTS
    from .strategy import check_strategy_options

    resolve_starts(args, LOCAL_DEFAULT_STARTS)
    if args.formulation == "converged" and (args.grid_points is not None or args.control_points is not None):
        raise InputError("--grid-points and --control-points apply to --formulation paper only")
    check_strategy_options(args)  # --strategy, --phases, --transition-s: their defaults with switching
    check_fields(args, StrategyRequest, "box_mass_kg", "search_points", "seed", "grid_points", "control_points", "phases", "transition_s")
    check_outputs(args, "solve")  # an experiment's or another kind of run's folder is refused up front


def cmd_solve(args: argparse.Namespace) -> int:
    """``solve``: the posture held longest (one posture, or ``--strategy switching``); the Table 6 and 7 analogues."""
    from ..api import paper_task, solve
    from ..optimize.session import session_for
    from .strategy import cmd_solve_strategy
    from .workrest import fatigue_task

    con = Console(args)
    _check_solve_options(args)
    if args.wrist is not None:
        finite("--wrist", args.wrist)  # here, so that the message names the option
    task = fatigue_task(args, paper_task(args.box_mass_kg, args.wrist, urdf=args.urdf, **box_size_override(args)))
    if args.strategy == "switching":
        return cmd_solve_strategy(args, con, task)
    session = session_for(args.urdf)
    # built (and checked) here, reused from the session's cache by solve()
    problem = session.endurance_problem(args.formulation, task.fatigue_joints, task.fatigue_model, args.grid_points, args.control_points)
    how = "a global search, then polish" if args.search == "global" else f"{args.starts} start(s)"
    extra = f" and {args.starts} extra start(s)" if args.search == "global" and args.starts else ""
    con.log(f"solving the {args.formulation} formulation ({problem.nx} variables) by {how}{extra}")
    result = solve(task=task, formulation=args.formulation, starts=args.starts, seed=args.seed, urdf=args.urdf,
                   grid_points=args.grid_points, control_points=args.control_points, progress=polish_progress(con, "polish"),
                   search=args.search, search_points=args.search_points)
    paper = session.params.paper_results if (args.urdf is None and task.is_paper_case(session.params)) else None

    def draw(out: Any) -> list:
        from ..views.offline_page import write_static_html
        from ..views.plots import write_plots

        return [*write_plots(result, out, allow_failure=args.allow_failure), write_static_html(result, out / "viewer.html")]

    return report(con, args, result, lambda c, r: _print_tables(c, r, paper), result.to_dict,
                  "the numbers below are the solver's last iterate, NOT an optimum", "solve", "result.json", draw,
                  " (result.json, plots, viewer.html)")


# ---------------------------------------------------------------- plot / show
def _load_solve_result(path: Any) -> Any:
    """A checked result of ``solve`` (:func:`fatigue_posture.results.load_result`, formulations from the solver's
    list): a :class:`~fatigue_posture.results.SolveResult` or a switching strategy's result."""
    from ..optimize.endurance import FORMULATIONS
    from ..results import SolveResult, load_result
    from ..results.lift import LiftResult
    from ..results.strategy import StrategyResult

    result = load_result(path, formulations=FORMULATIONS)
    if isinstance(result, StrategyResult):
        return result
    if isinstance(result, LiftResult):
        raise InputError(f"{path} is a lift result; its plots and viewer.html are written by 'lift --out DIR'")
    if not isinstance(result, SolveResult):
        raise InputError(f"{path} is a max-load result; plot and show take a result of 'solve'")
    return result


def _check_strategy_answer(result: Any, allow_failure: bool, verb: str) -> None:
    """A strategy result that is not an answer is refused (unless ``--allow-failure``), and one without phases always."""
    if not result.success and not allow_failure:
        raise InputError(f"the strategy is not an answer ({result.message}); --allow-failure {verb} it anyway")
    if not result.phases:
        raise InputError(f"the strategy has no phases to draw ({result.message})")


def cmd_plot(args: argparse.Namespace) -> int:
    """``plot RESULT.json --out DIR``: the figures of a result, all written or none (a DIR it created is removed)."""
    import shutil
    from pathlib import Path

    from ..io import MARKER_NAME, claim_output_dir
    from ..views.plots import write_plots

    con = Console(args)
    check_out_dir(args.out, "plot", compatible=("solve",))
    result = _load_solve_result(args.result)
    if getattr(result, "strategy", None):
        from ..views.strategy_plots import write_strategy_plots

        _check_strategy_answer(result, args.allow_failure, "draws")
        draw = lambda out: write_strategy_plots(result, out)
    else:
        draw = lambda out: write_plots(result, out, allow_failure=args.allow_failure)
    con.log(f"drawing the figures of {args.result} ...")
    out = Path(args.out)
    created = not out.exists()
    marker = out / MARKER_NAME
    had_marker = marker.exists()
    claim_output_dir(out, "plot", compatible=("solve",))
    try:
        # all or nothing: drawn in memory, then moved into place together (views.plots.write_plots)
        paths = draw(out)
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        elif not had_marker:
            marker.unlink(missing_ok=True)
        raise
    for p in paths:
        con.log(f"wrote {p}")
    return EXIT_OK


def cmd_show(args: argparse.Namespace) -> int:
    """Serve the viewer until Ctrl-C (exit 0), a signal (:class:`~fatigue_posture.errors.Terminated`,
    re-raised: exit 128 + N) or the server's end (exit 1); the server is stopped in ``finally``, whatever ends the wait."""
    from ..views.figure import check_plottable
    from ..views.offline_page import write_static_html
    from ..views.server import LOOPBACK_HOSTS, serve

    con = Console(args)
    if args.no_serve and not args.html:
        raise InputError("--no-serve needs --html PATH (otherwise there is nothing to do)")
    if args.port is not None and not 1 <= args.port <= 65535:
        raise InputError(f"--port must be in [1, 65535], got {args.port}")
    check_output_path(args.html, "--html")
    if args.result is not None:
        result = _load_solve_result(args.result)
        if getattr(result, "strategy", None):
            return _show_strategy(con, args, result)
    else:
        from ..api import solve

        con.log("no result file given: solving the paper's case (converged formulation) first")
        result = solve()
    check_plottable(result, args.allow_failure)
    if args.html:
        write_static_html(result, args.html, urdf=args.urdf)
        con.log(f"wrote {args.html} (self-contained, opens offline)")
        if args.no_serve:
            return EXIT_OK
    if args.host not in LOOPBACK_HOSTS:
        con.warn(f"--host {args.host}: the viewer page is reachable from other machines on the network")
    viewer = None
    try:
        with ctrl_c_ends():
            viewer, url = serve(result, open_browser=args.open, urdf=args.urdf, host=args.host, port=args.port)
            con.result(f"Meshcat viewer: {url}  (Ctrl-C to stop)")
            while viewer.running:
                time.sleep(0.2)
            con.no_answer("the meshcat server stopped")
            return EXIT_NO_ANSWER
        con.log("stopped")
        return EXIT_OK
    finally:
        if viewer is not None:
            viewer.close()


def _show_strategy(con: Console, args: argparse.Namespace, result: Any) -> int:
    """``show STRATEGY.json --html PATH``: the strategy's offline page (the live viewer shows one posture)."""
    if not args.html:
        raise InputError(f"{args.result} is a switching strategy: it opens as an offline page, add --html PATH")
    _check_strategy_answer(result, args.allow_failure, "shows")
    from ..views.strategy_viewer import write_strategy_html

    write_strategy_html(result, args.html, urdf=args.urdf)
    con.log(f"wrote {args.html} (self-contained, opens offline; the live viewer shows single postures)")
    return EXIT_OK
