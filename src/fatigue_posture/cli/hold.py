"""Subcommands about one held posture: ``torques``, ``simulate``, ``solve``, ``plot``, ``show``."""

from __future__ import annotations

import math
import time

from ..errors import EXIT_NO_ANSWER, EXIT_OK, InputError
from .output import Console, bad_input, check_json_target, finite, fmt_deg

__all__ = ["cmd_torques", "cmd_simulate", "cmd_solve", "cmd_plot", "cmd_show", "box_size_override"]


def _check_dir(path, option: str = "--out") -> None:
    from ..io import check_output_dir

    if path is not None:
        check_output_dir(path, option)


def _check_file(path, option: str, image: bool = False) -> None:
    from ..io import check_output_file

    if path is not None:
        check_output_file(path, option, image=image)


# ---------------------------------------------------------------- torques
#: ``torques --q``: a value may lie this far outside its joint limit (rad or m), so limits typed to 4 decimals pass
Q_LIMIT_SLACK = 1e-4


def _check_posture_values(model, q) -> None:
    """``--q`` within the model's joint limits (Table 4, the URDF's ``<limit>``): revolute in rad, translations in m."""
    lo, hi = model.limits()
    for name, v, a, b in zip(model.joint_names, q, lo, hi):
        if not a - Q_LIMIT_SLACK <= v <= b + Q_LIMIT_SLACK:
            unit = "rad" if model.params.joint(name).revolute else "m"
            raise bad_input(f"--q {name} = {v:g} {unit} is outside its joint limits [{a:.4f}, {b:.4f}] {unit} (Table 4)")


def cmd_torques(args) -> int:
    from ..limits import MAX_MASS_KG
    from ..optimize.session import session_for

    con = Console(args)
    check_json_target(args.json)
    session = session_for(args.urdf)
    model = session.model
    if len(args.q) != model.nq:
        raise bad_input(f"--q takes {model.nq} values in the order {' '.join(model.joint_names)} (m, rad); got {len(args.q)}")
    finite("--q", args.q)
    _check_posture_values(model, args.q)
    finite("--box-mass", [args.box_mass])
    if not 0 <= args.box_mass <= MAX_MASS_KG:
        raise bad_input(f"--box-mass must be in [0, {MAX_MASS_KG:g}] kg (the max-load bound), got {args.box_mass:g}")
    result = session.statics.evaluate(args.q, args.box_mass)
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
        payload = {
            "torques": result.torques,
            "frames": result.frames,
            "zmp_z_m": result.zmp_z_m,
            "ground_reaction": result.ground_reaction,
            "segment_angles_rad": result.segment_angles_rad,
            "com": result.com,
            "q": result.q,
            "box_mass_kg": result.box_mass_kg,
            "units": {"torques": "N·m (revolute), N (prismatic)", "frames": "m", "angles": "rad"},
        }
        con.write_json(args.json, payload)
    return EXIT_OK


# ---------------------------------------------------------------- simulate
def cmd_simulate(args) -> int:
    from ..params import load_parameters
    from ..task import Task
    from .workrest import cmd_simulate_timeline, fatigue_task

    con = Console(args)
    params = load_parameters()
    valid = list(params.fatigue.joints)
    if args.joint not in valid:
        raise bad_input(f"--joint {args.joint!r} has no fatigue parameters; valid joints: {', '.join(valid)}")
    tl = args.target_load
    if not (math.isfinite(tl) and 0.0 < tl <= 1.0):
        raise bad_input(f"--target-load must be a fraction of strength in (0, 1], got {tl}")
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise bad_input(f"--t-end must be a positive number of seconds, got {args.t_end}")
    if not 2 <= args.samples <= 1_000_000:
        raise bad_input(f"--samples must be >= 2 and <= 1000000, got {args.samples}")
    check_json_target(args.json)
    _check_file(args.plot, "--plot", image=True)
    task = fatigue_task(args, Task.from_params(params))
    if args.work_s is not None:
        if args.t_end is not None:
            raise bad_input("--t-end is for a constant load; with --work-s the cycles end the simulation (--cycles)")
        return cmd_simulate_timeline(args, con, task, params)
    for name in ("rest_s", "cycles", "recover"):
        if getattr(args, name) is not None:
            raise bad_input(f"--{name.replace('_', '-')} needs --work-s (a work–rest cycle)")
    if args.duty_cycle:
        raise bad_input("--duty-cycle needs --work-s and --rest-s (a work–rest cycle)")
    from ..api import constant_load_run

    sim, traj, payload = constant_load_run(args.joint, tl, initial=args.initial, task=task, samples=args.samples,
                                           t_end_s=args.t_end)
    if sim.holds_forever:
        con.result(f"{args.joint}: target load {tl:g} can be held forever (RC stays above TL; threshold analysis in the README)")
    elif sim.failed_at_start:
        con.result(f"{args.joint}: target load {tl:g} exceeds the residual capacity at t = 0 (endurance 0 s)")
    else:
        con.result(f"{args.joint}: endurance time {sim.endurance_time_s:.4f} s at target load {tl:g} (initial state: {args.initial})")
    if args.json:
        con.write_json(args.json, payload)
    if args.plot:
        from ..views.plots import plot_compartments

        plot_compartments(traj, tl, sim.endurance_time_s, args.joint, args.plot)
        con.log(f"wrote {args.plot}")
    return EXIT_OK


# ---------------------------------------------------------------- solve
def _print_tables(con: Console, result, paper) -> None:
    """The Table 6 and Table 7 analogues; the paper's columns when the task is the paper's (``paper``)."""
    angles = paper["angles_rad"] if paper else {}
    torques = paper["torques_N_m"] if paper else {}
    fail = paper["failure_condition"] if paper else {}
    con.result()
    head = f"Table 6 analogue ({result.formulation} formulation)" + ("   ours vs paper" if paper else "")
    con.result(head)
    if paper:
        con.result(f"{'joint':<10} {'angle (deg)':>12} {'paper':>8} {'torque (N·m)':>13} {'paper':>8} {'TL':>7}")
    else:
        con.result(f"{'joint':<10} {'angle (deg)':>12} {'torque (N·m)':>13} {'TL':>7}")
    for j in result.target_load:
        if paper:
            pa = f"{fmt_deg(angles[j]):>8}" if j in angles else f"{'':>8}"
            pt = f"{torques[j]:>8.1f}" if j in torques else f"{'':>8}"
            con.result(f"{j:<10} {fmt_deg(result.q[j]):>12} {pa} {result.torques[j]:>13.1f} {pt} {result.target_load[j]:>7.3f}")
        else:
            con.result(f"{j:<10} {fmt_deg(result.q[j]):>12} {result.torques[j]:>13.1f} {result.target_load[j]:>7.3f}")
    con.result()
    con.result("Table 7 analogue: failure condition RC(T) − TL(T), exact re-simulation at the optimizer's T")
    con.result(f"{'joint':<10} {'ours':>10}" + (f" {'paper':>10}" if paper else "") + f" {'endurance (s)':>14}")
    for j in sorted(result.failure_condition, key=result.failure_condition.get):
        ref = (f" {fail[j]:>10.6f}" if j in fail else f" {'':>10}") if paper else ""
        con.result(f"{j:<10} {result.failure_condition[j]:>10.6f}{ref} {result.joint_endurance_s[j]:>14.3f}")
    con.result()
    paper_T = f"; paper: {paper['endurance_time_s']} s" if paper else ""
    con.result(
        f"endurance time T = {result.endurance_time_s:.3f} s (optimizer), {result.resimulated_endurance_time_s:.3f} s"
        f" (exact re-simulation){paper_T}"
    )
    together = [j for j in result.co_failing_joints if j != result.failing_joint]
    also = f" (within 0.01 %: {', '.join(together)})" if together else ""
    first = result.failing_joint or "none (every fatigue joint holds forever)"
    con.result(f"first to fail: {first}{also}; ZMP z = {result.zmp_z_m:.4f} m")
    s = result.solver
    con.result(f"solver: {s['status']}, {s['iterations']} iterations, {s['wall_time_s']:.3f} s wall time (kept polish)")
    line = certificate_line(result.search, "endurance")
    if line:
        con.result(line)
    for k, alt in enumerate(result.alternatives, 1):
        con.result(f"alternative {k}: {alt['label']}: {alt['endurance_time_s']:.3f} s"
                   f" ({(alt['endurance_time_s'] / result.endurance_time_s - 1) * 100:+.1f} %)" if math.isfinite(result.endurance_time_s)
                   else f"alternative {k}: {alt['label']}: {alt['endurance_time_s']:.3f} s")


def resolve_starts(args, local_default: int) -> None:
    """``--starts``: its default for ``--search`` (0 global, ``local_default`` local), checked against the limits."""
    from ..limits import MAX_STARTS

    if args.starts is None:
        args.starts = 0 if args.search == "global" else local_default
    low = 1 if args.search == "local" else 0
    if not low <= args.starts <= MAX_STARTS:
        raise bad_input(f"--starts must be >= {low} and <= {MAX_STARTS} with --search {args.search}, got {args.starts}")


def certificate_line(search: dict, what: str) -> str:
    """One line: how the global search covered the postures (empty for a plain multi-start)."""
    if not search:
        return ""
    res = search.get("grid_resolution_deg")
    grid = f"grid {'×'.join(map(str, search.get('grid_shape', [])))} at {res:g} deg" if res else search.get("method", "")
    if what == "endurance":
        best = search.get("grid_best_endurance_s")
        gap = f", best grid posture {best:.3f} s" if isinstance(best, float) and math.isfinite(best) else ""
    else:
        best = search.get("grid_best_mass_kg")
        gap = f", best grid posture {best:.3f} kg" if isinstance(best, float) and math.isfinite(best) else ""
    return (f"search: {search.get('method')}, {search.get('postures_evaluated', 0)} postures evaluated ({grid}),"
            f" {search.get('candidates_polished', 0)} candidates polished{gap}; held-forever check"
            f" {search.get('held_forever_check', 'n/a')}")


def _task_from_args(args):
    """The paper's task with --box-mass and --wrist (checked here so the message names the option)."""
    from ..api import paper_task

    from ..limits import MAX_MASS_KG

    if args.box_mass is not None:
        finite("--box-mass", [args.box_mass])
        if not 0 <= args.box_mass <= MAX_MASS_KG:
            raise bad_input(f"--box-mass must be in [0, {MAX_MASS_KG:g}] kg, got {args.box_mass:g}")
    if args.wrist is not None:
        finite("--wrist", args.wrist)
    return paper_task(args.box_mass, args.wrist, urdf=args.urdf, **box_size_override(args))


def box_size_override(args) -> dict:
    """``--box-size DEPTH HEIGHT`` (m, >= 0) as a :class:`~fatigue_posture.task.Task` override."""
    size = getattr(args, "box_size", None)
    if size is None:
        return {}
    finite("--box-size", size)
    if min(size) < 0 or max(size) > 10:
        raise bad_input(f"--box-size takes depth and height in m, each in [0, 10], got {size[0]:g} {size[1]:g}")
    return {"box_size_m": (float(size[0]), float(size[1]))}


def cmd_solve(args) -> int:
    from ..api import solve
    from ..optimize.session import session_for
    from ..limits import LOCAL_DEFAULT_STARTS, MAX_CONTROL_POINTS, MAX_GRID_POINTS, MAX_SEARCH_POINTS

    con = Console(args)
    resolve_starts(args, LOCAL_DEFAULT_STARTS)
    if not 8 <= args.search_points <= MAX_SEARCH_POINTS:
        raise bad_input(f"--search-points must be >= 8 and <= {MAX_SEARCH_POINTS}, got {args.search_points}")
    if args.seed < 0:
        raise bad_input(f"--seed must be >= 0, got {args.seed}")
    for opt, hi in (("grid_points", MAX_GRID_POINTS), ("control_points", MAX_CONTROL_POINTS)):
        v = getattr(args, opt)
        if v is not None and not 4 <= v <= hi:
            raise bad_input(f"--{opt.replace('_', '-')} must be >= 4 and <= {hi}, got {v}")
    if args.formulation == "converged" and (args.grid_points is not None or args.control_points is not None):
        raise bad_input("--grid-points and --control-points apply to --formulation paper only")
    from .strategy import check_strategy_options, cmd_solve_strategy

    check_strategy_options(args)  # --strategy, --phases, --transition-s
    check_json_target(args.json)
    _check_dir(args.out)
    if args.out is not None:
        from ..io import check_output_claim

        check_output_claim(args.out, "solve")  # an experiment's or another kind of run's folder is refused up front
    from .workrest import fatigue_task

    task = fatigue_task(args, _task_from_args(args))
    if args.strategy == "switching":
        return cmd_solve_strategy(args, con, task)
    session = session_for(args.urdf)
    # built (and checked) here, reused from the session's cache by solve()
    problem = session.endurance_problem(args.formulation, task.fatigue_joints, task.fatigue_model, args.grid_points, args.control_points)
    how = "a global search, then polish" if args.search == "global" else f"{args.starts} start(s)"
    extra = f" and {args.starts} extra start(s)" if args.search == "global" and args.starts else ""
    con.log(f"solving the {args.formulation} formulation ({problem.nx} variables) by {how}{extra}")

    def progress(k, n, summary):
        con.log(f"  polish {k + 1}/{n} ({summary['start']}): {summary['status']}, T = {summary['T']:.3f} s,"
                f" {summary['iterations']} iterations", level=2)

    result = solve(task=task, formulation=args.formulation, starts=args.starts, seed=args.seed, urdf=args.urdf,
                   grid_points=args.grid_points, control_points=args.control_points, progress=progress,
                   search=args.search, search_points=args.search_points)
    if not result.success:
        con.no_answer(result.message)
        if not args.allow_failure:
            return EXIT_NO_ANSWER
        con.log("--allow-failure: the numbers below are the solver's last iterate, NOT an optimum")
    paper = session.params.paper_results if (args.urdf is None and task.is_paper_case(session.params)) else None
    _print_tables(con, result, paper)
    if args.out:
        _write_outputs(con, args, result)
    if args.json:
        con.write_json(args.json, result.to_dict())
    return EXIT_OK


def _write_outputs(con: Console, args, result) -> None:
    """``--out DIR``: result.json, the plots and the offline viewer page (DIR created with its parents)."""
    from ..io import claim_output_dir
    from ..views.plots import write_plots
    from ..views.offline_page import write_static_html

    out = claim_output_dir(args.out, "solve")
    con.log(f"writing result.json, the plots and viewer.html to {out}/ ...")
    paths = [result.save(out / "result.json")]
    paths += write_plots(result, out, allow_failure=args.allow_failure)
    paths.append(write_static_html(result, out / "viewer.html"))
    for p in paths:
        con.log(f"wrote {p}", level=2)
    con.log(f"wrote {len(paths)} files to {out}/ (result.json, plots, viewer.html)")


# ---------------------------------------------------------------- plot / show
def _load_solve_result(path):
    """A checked result of ``solve`` (:func:`fatigue_posture.results.load_result`, formulations from the solver's
    list): a :class:`~fatigue_posture.results.SolveResult` or a switching strategy's result."""
    from ..optimize.endurance import FORMULATIONS
    from ..results import SolveResult, load_result
    from ..results.strategy import StrategyResult

    result = load_result(path, formulations=FORMULATIONS)
    if isinstance(result, StrategyResult):
        return result
    from ..results.lift import LiftResult

    if isinstance(result, LiftResult):
        raise InputError(f"{path} is a lift result; its plots and viewer.html are written by 'lift --out DIR'")
    if not isinstance(result, SolveResult):
        raise InputError(f"{path} is a max-load result; plot and show take a result of 'solve'")
    return result


def _strategy_figures(result, allow_failure: bool):
    """The drawing of a strategy result for ``plot``: refused when it is not an answer (unless ``--allow-failure``)."""
    if not result.success and not allow_failure:
        raise InputError(f"the strategy is not an answer ({result.message}); --allow-failure draws it anyway")
    if not result.phases:
        raise InputError(f"the strategy has no phases to draw ({result.message})")
    from ..views.strategy_plots import write_strategy_plots

    return lambda out: write_strategy_plots(result, out)


def cmd_plot(args) -> int:
    import shutil
    from pathlib import Path

    from ..io import MARKER_NAME, check_output_claim, claim_output_dir
    from ..views.plots import write_plots

    con = Console(args)
    _check_dir(args.out)
    check_output_claim(args.out, "plot", compatible=("solve",))
    result = _load_solve_result(args.result)
    draw = (_strategy_figures(result, args.allow_failure) if getattr(result, "strategy", None)
            else lambda out: write_plots(result, out, allow_failure=args.allow_failure))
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


def cmd_show(args) -> int:
    """Serve the viewer until Ctrl-C (exit 0), a signal (:class:`~fatigue_posture.errors.Terminated`,
    re-raised: exit 128 + N) or the server's end (exit 1); the server is stopped in ``finally``, whatever ends the wait."""
    from ..errors import Terminated
    from ..views.figure import check_plottable
    from ..views.server import LOOPBACK_HOSTS, serve
    from ..views.offline_page import write_static_html

    con = Console(args)
    if args.no_serve and not args.html:
        raise bad_input("--no-serve needs --html PATH (otherwise there is nothing to do)")
    if args.port is not None and not 1 <= args.port <= 65535:
        raise bad_input(f"--port must be in [1, 65535], got {args.port}")
    _check_file(args.html, "--html")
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
        viewer, url = serve(result, open_browser=args.open, urdf=args.urdf, host=args.host, port=args.port)
        con.result(f"Meshcat viewer: {url}  (Ctrl-C to stop)")
        while viewer.running:
            time.sleep(0.2)
        con.no_answer("the meshcat server stopped")
        return EXIT_NO_ANSWER
    except KeyboardInterrupt as exc:
        if isinstance(exc, Terminated):
            raise  # SIGTERM/SIGHUP: the server is stopped below, the CLI exits 128 + N
        from ..interrupts import acknowledge

        acknowledge()  # Ctrl-C is how this command ends: not an interruption to report
        con.log("stopped")
        return EXIT_OK
    finally:
        if viewer is not None:
            viewer.close()


def _show_strategy(con: Console, args, result) -> int:
    """``show STRATEGY.json --html PATH``: the strategy's offline page (the live viewer shows one posture)."""
    if not args.html:
        raise bad_input(f"{args.result} is a switching strategy: it opens as an offline page, add --html PATH")
    if not result.success and not args.allow_failure:
        raise InputError(f"the strategy is not an answer ({result.message}); --allow-failure shows it anyway")
    from ..views.strategy_viewer import write_strategy_html

    write_strategy_html(result, args.html, urdf=args.urdf)
    con.log(f"wrote {args.html} (self-contained, opens offline; the live viewer shows single postures)")
    return EXIT_OK
