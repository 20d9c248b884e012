"""``solve --strategy switching``: K postures held in turn, each for its own time, to hold the box longest.

:func:`.hold.cmd_solve` checks the options every solve shares (box, wrist,
search points, seed, ``--json``, ``--out``), calls :func:`check_strategy_options`
before anything is computed, builds the task and hands a switching solve to
:func:`cmd_solve_strategy`: the single-posture optimum first (the reference of
the gain), then :func:`fatigue_posture.optimize.strategy.solve_strategy`
through :func:`fatigue_posture.api.solve`. Printed: the phases (start,
duration, target load of every fatigue joint), the endurance (exact and
re-simulated), the single posture's, the gain and the failing joints.

This module imports only the standard library at start-up: the parser shows
its constants in ``--help`` without the numerical stack.
"""

from __future__ import annotations

import math

from ..errors import EXIT_NO_ANSWER, EXIT_OK
from .output import Console, bad_input, finite

__all__ = ["STRATEGY_CHOICES", "DEFAULT_PHASES", "check_strategy_options",
           "cmd_solve_strategy", "print_strategy"]

#: for ``--help`` only, a mirror of :data:`fatigue_posture.results.strategy.STRATEGIES` (importing that loads the
#: numerics; tests/test_strategy_cli.py checks that they agree)
STRATEGY_CHOICES = ("single", "switching")
#: K when ``--phases`` is not given
DEFAULT_PHASES = 2


def check_strategy_options(args) -> None:
    """``--strategy``, ``--phases`` (K), ``--transition-s`` (s), checked up front; sets the switching defaults."""
    if args.strategy != "switching":
        given = [name for name, v in (("--phases", args.phases), ("--transition-s", args.transition_s)) if v is not None]
        if given:
            raise bad_input(f"{' and '.join(given)} appl{'y' if len(given) > 1 else 'ies'} to --strategy switching only")
        return
    from ..limits import MAX_PHASES, MAX_TRANSITION_S

    if args.formulation != "converged":
        raise bad_input("--strategy switching needs the converged formulation (exact 3CC across the switches);"
                        f" --formulation {args.formulation} is for a single posture")
    if args.search != "global":
        raise bad_input("--strategy switching needs --search global (its postures come from the global grid);"
                        f" --search {args.search} is for a single posture")
    if args.phases is None:
        args.phases = DEFAULT_PHASES
    if not 1 <= args.phases <= MAX_PHASES:
        raise bad_input(f"--phases must be >= 1 and <= {MAX_PHASES}, got {args.phases}")
    if args.transition_s is None:
        args.transition_s = 0.0
    finite("--transition-s", [args.transition_s])
    if not 0 <= args.transition_s <= MAX_TRANSITION_S:
        raise bad_input(f"--transition-s must be in [0, {MAX_TRANSITION_S:g}] s, got {args.transition_s:g}")


def cmd_solve_strategy(args, con: Console, task) -> int:
    """The switching strategy of ``task`` (options checked by :func:`check_strategy_options`); the exit code."""
    from ..api import solve

    K, trans = args.phases, args.transition_s
    switches = f"{trans:g} s transitions" if trans > 0 and K > 1 else "instantaneous switches"
    con.log(f"solving the switching strategy: {K} phase{'s' if K > 1 else ''}, {switches}; first the single posture (global search, then polish)")

    stage = ["polish"]  # the single posture's polishes, then the switching NLP's runs

    def progress(k, n, summary):
        con.log(f"  {stage[0]} {k + 1}/{n} ({summary['start']}): {summary['status']}, T = {summary['T']:.3f} s,"
                f" {summary['iterations']} iterations", level=2)
        if k + 1 == n:
            stage[0] = "switching run"

    result = solve(task=task, urdf=args.urdf, strategy="switching", phases=K, transition_s=trans, starts=args.starts,
                   seed=args.seed, search_points=args.search_points, progress=progress)
    if not result.success:
        con.no_answer(result.message)
        if not args.allow_failure:
            return EXIT_NO_ANSWER
        con.log("--allow-failure: the numbers below are NOT an answer")
    print_strategy(con, result)
    if args.out:
        _write_outputs(con, args, result)
    if args.json:
        con.write_json(args.json, result.to_dict())
    return EXIT_OK


def _s(t: float) -> str:
    """A time for a table cell: s with 3 decimals, or "forever"."""
    return f"{t:.3f}" if math.isfinite(t) else ("forever" if t > 0 else str(t))


def _seconds(t: float) -> str:
    return f"{t:.3f} s" if math.isfinite(t) else ("held forever" if t > 0 else f"{t} s")


def print_strategy(con: Console, result) -> None:
    """The phases (k, start s, duration s, TL of every fatigue joint), the endurance, the gain and the failing joints."""
    con.result()
    if not result.phases:
        con.result("Switching strategy: no phases (not an answer)")
        con.result(result.message)
        return
    joints = list(result.phases[0]["target_load"])
    trans = result.transitions
    how = f"{result.transition_s:g} s transitions" if trans else "instantaneous switches"
    con.result(f"Switching strategy: {len(result.phases)} phase{'s' if len(result.phases) > 1 else ''}, {how}; target load TL per fatigue joint (fraction of strength)")
    con.result(f"{'k':>3} {'start (s)':>10} {'duration (s)':>13}" + "".join(f" {'TL ' + j:>11}" for j in joints))
    for k, ph in enumerate(result.phases):
        con.result(f"{k + 1:>3} {ph['start_s']:>10.3f} {_s(ph['duration_s']):>13}"
                   + "".join(f" {ph['target_load'][j]:>11.3f}" for j in joints))
        if k < len(trans):
            tr = trans[k]
            con.result(f"{'→':>3} {tr['start_s']:>10.3f} {tr['duration_s']:>13.3f}"
                       + "".join(f" {tr['target_load'][j]:>11.3f}" for j in joints) + "  (transition: largest load on the way)")
    angles = [n for n in result.phases[0]["q"] if not n.startswith("global")]  # the revolute joints (the global ones: pelvis place)
    con.result()
    con.result("postures: joint angles of phase k (deg)")
    con.result(f"{'':>3}" + "".join(f" {n:>9}" for n in angles))
    for k, ph in enumerate(result.phases):
        con.result(f"{'q' + str(k + 1):>3}" + "".join(f" {math.degrees(ph['q'][n]):>9.1f}" for n in angles))
    con.result()
    con.result(f"endurance time T = {_seconds(result.endurance_time_s)} (exact piecewise 3CC),"
               f" {_seconds(result.resimulated_endurance_time_s)} (solve_ivp re-simulation)")
    gain = (f"gain {result.gain_s:+.3f} s ({result.gain_percent:+.2f} %)" if math.isfinite(result.gain_s)
            else f"gain {result.gain_s} s")
    con.result(f"single posture: {_seconds(result.single_posture_endurance_s)}; {gain}")
    inertia = result.inertia or {}
    if inertia:
        verdict = "quasi-static" if inertia["quasi_static"] else "NOT quasi-static (inertial torques >= 1 % of the static ones)"
        con.result(f"transitions of {inertia['transition_s']:g} s: joint speeds up to {inertia['max_joint_speed_rad_s']:.2f} rad/s,"
                   f" largest inertial / static torque {100 * inertia['max_ratio']:.2f} % ({inertia['worst_joint']}): {verdict}")
    together = [j for j in result.co_failing_joints if j != result.failing_joint]
    also = f" (within 0.01 %: {', '.join(together)})" if together else ""
    con.result(f"first to fail: {result.failing_joint or 'none'}{also}")
    s = result.solver
    runs = s.get("runs", [])
    kept = f", kept: {s['kept']}" if s.get("kept") else ""
    con.result(f"solver: {s.get('status')}{kept}; {sum(1 for r in runs if r.get('success'))} of {len(runs)} NLP runs converged")
    con.result(result.message)


def _write_outputs(con: Console, args, result) -> None:
    """``--out DIR``: result.json, the strategy plots and viewer.html (DIR claimed as a solve folder, created)."""
    from ..io import claim_output_dir
    from ..views.strategy_plots import write_strategy_plots
    from ..views.strategy_viewer import write_strategy_html

    out = claim_output_dir(args.out, "solve")
    con.log(f"writing result.json, the plots and viewer.html to {out}/ ...")
    paths = [result.save(out / "result.json")]
    if result.phases:
        paths += write_strategy_plots(result, out, urdf=args.urdf)
        paths.append(write_strategy_html(result, out / "viewer.html", urdf=args.urdf))
    else:
        con.log("no phases to draw: result.json only")
    for p in paths:
        con.log(f"wrote {p}", level=2)
    con.log(f"wrote {len(paths)} files to {out}/")
