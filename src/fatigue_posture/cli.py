"""Command-line interface: ``fatigue-posture SUBCOMMAND ...``.

Exit codes: 0 success; 2 bad input (one line on stderr saying what is wrong
and what is valid); 1 the computation ran but gave no valid answer.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Sequence

__all__ = ["main", "CliError"]

EXIT_OK = 0
EXIT_NO_RESULT = 1
EXIT_BAD_INPUT = 2


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump)."""

    def error(self, message: str):  # noqa: D102
        raise CliError(f"{message} (see '{self.prog} --help')")


def _finite(name: str, values: Sequence[float]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise CliError(f"{name}: every value must be a finite number, got {v}")


def write_json_atomic(path: str | Path, payload: dict) -> Path:
    """Write JSON to ``path`` via a temporary file, so no half-written file is left."""
    from .results import atomic_write_text

    try:
        return atomic_write_text(path, json.dumps(payload, indent=2) + "\n")
    except ValueError as exc:
        raise CliError(str(exc)) from None


def _check_output(option: str, path: Path | None, directory: bool = False) -> None:
    """Fail fast (before computing) on an output path that cannot be written."""
    from .results import check_output_file

    if path is None:
        return
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise CliError(f"{option} {path} exists and is not a directory")
    # a directory that exists must be writable (probe a file in it); a new one needs a writable parent
    target = path / "result.json" if directory and path.is_dir() else path
    try:
        check_output_file(target, option)
    except ValueError as exc:
        raise CliError(str(exc)) from None


# ---------------------------------------------------------------- torques
def _cmd_torques(args) -> int:
    from .model import load_model
    from .statics import build_statics

    _check_output("--json", args.json)
    model = load_model(args.urdf)
    if len(args.q) != model.nq:
        raise CliError(
            f"--q takes {model.nq} values in the order {' '.join(model.joint_names)} (m, rad); got {len(args.q)}"
        )
    _finite("--q", args.q)
    _finite("--box-mass", [args.box_mass])
    if args.box_mass < 0:
        raise CliError(f"--box-mass must be >= 0 kg, got {args.box_mass}")
    result = build_statics(model).evaluate(args.q, args.box_mass)
    lo, hi = model.torque_limits()
    print(f"{'joint':<16} {'q':>10} {'torque':>11}  {'Table 5 range':>18}")
    for k, name in enumerate(model.joint_names):
        prismatic = not model.params.joint(name).revolute
        unit_q, unit_t = ("m", "N") if prismatic else ("rad", "N·m")
        print(
            f"{name:<16} {result.q[name]:>8.4f} {unit_q:<3} {result.torques[name]:>9.2f} {unit_t:<4}"
            f" [{lo[k]:.1f}, {hi[k]:.1f}]"
        )
    grf = result.ground_reaction
    print(f"ground reaction: fz = {grf['fz']:.2f} N, fy = {grf['fy']:.2f} N, moment = {grf['moment']:.2f} N·m (about x at the ankle)")
    print(f"ZMP z = {result.zmp_z_m:.4f} m; combined COM (z, y) = ({result.com['z']:.4f}, {result.com['y']:.4f}) m")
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
        write_json_atomic(args.json, payload)
        print(f"wrote {args.json}")
    return EXIT_OK


# ---------------------------------------------------------------- simulate
def _cmd_simulate(args) -> int:
    from .fatigue import ThreeCompartmentParams, simulate_constant_load
    from .params import load_parameters

    params = load_parameters()
    valid = list(params.fatigue.joints)
    if args.joint not in valid:
        raise CliError(f"--joint {args.joint!r} has no fatigue parameters; valid joints: {', '.join(valid)}")
    tl = args.target_load
    if not (math.isfinite(tl) and 0.0 < tl <= 1.0):
        raise CliError(f"--target-load must be a fraction of strength in (0, 1], got {tl}")
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise CliError(f"--t-end must be a positive number of seconds, got {args.t_end}")
    if args.samples < 2:
        raise CliError(f"--samples must be >= 2, got {args.samples}")
    _check_output("--json", args.json)
    _check_output("--plot", args.plot)
    jp = ThreeCompartmentParams.from_parameters(args.joint, params)
    sim = simulate_constant_load(tl, jp, args.initial, parameters=params)
    if sim.holds_forever:
        print(f"{args.joint}: target load {tl:g} can be held forever (RC stays above TL; threshold analysis in the README)")
    elif sim.failed_at_start:
        print(f"{args.joint}: target load {tl:g} exceeds the residual capacity at t = 0 (endurance 0 s)")
    else:
        print(f"{args.joint}: endurance time {sim.endurance_time_s:.4f} s at target load {tl:g} (initial state: {args.initial})")
    traj = sim.dense(args.samples, args.t_end, continue_past_failure=args.t_end is not None)
    if args.json:
        payload = {
            "joint": args.joint,
            "target_load": tl,
            "initial": args.initial,
            "endurance_time_s": sim.endurance_time_s if math.isfinite(sim.endurance_time_s) else "inf",
            "holds_forever": sim.holds_forever,
            "t": traj.t.tolist(),
            "MR": traj.MR.tolist(),
            "MA": traj.MA.tolist(),
            "MF": traj.MF.tolist(),
            "units": {"t": "s", "MR": "fraction", "MA": "fraction", "MF": "fraction"},
        }
        write_json_atomic(args.json, payload)
        print(f"wrote {args.json}")
    if args.plot:
        from .plots import plot_compartments

        plot_compartments(traj, tl, sim.endurance_time_s, args.joint, args.plot)
        print(f"wrote {args.plot}")
    return EXIT_OK


# ---------------------------------------------------------------- solve
def _log(args, text: str, level: int = 1) -> None:
    """Print ``text`` unless --quiet (level 1) / only with --verbose (level 2)."""
    if getattr(args, "quiet", False):
        return
    if level >= 2 and not getattr(args, "verbose", False):
        return
    print(text, flush=True)


def _task_from_args(args, model):
    from .problem import Task

    overrides = {}
    if args.box_mass is not None:
        _finite("--box-mass", [args.box_mass])
        if args.box_mass < 0:
            raise CliError(f"--box-mass must be >= 0 kg, got {args.box_mass}")
        overrides["box_mass"] = args.box_mass
    if args.wrist is not None:
        _finite("--wrist", args.wrist)
        overrides["wrist_z"], overrides["wrist_y"] = args.wrist
    task = Task.from_params(model.params, **overrides)
    task.validate()
    return task


def _print_tables(result, params) -> None:
    paper = params.paper_results
    angles, torques, fail = paper["angles_rad"], paper["torques_N_m"], paper["failure_condition"]
    print()
    print(f"Table 6 analogue ({result.formulation} formulation)   ours vs paper")
    print(f"{'joint':<10} {'angle (rad)':>12} {'paper':>8} {'torque (N·m)':>13} {'paper':>8} {'TL':>7}")
    for j in result.target_load:
        print(
            f"{j:<10} {result.q[j]:>12.3f} {angles.get(j, float('nan')):>8.3f} {result.torques[j]:>13.1f}"
            f" {torques.get(j, float('nan')):>8.1f} {result.target_load[j]:>7.3f}"
        )
    print()
    print("Table 7 analogue: failure condition RC(T) − TL(T), exact re-simulation at the optimizer's T")
    print(f"{'joint':<10} {'ours':>10} {'paper':>10} {'endurance (s)':>14}")
    for j in sorted(result.failure_condition, key=result.failure_condition.get):
        print(f"{j:<10} {result.failure_condition[j]:>10.6f} {fail.get(j, float('nan')):>10.6f} {result.joint_endurance_s[j]:>14.3f}")
    print()
    print(
        f"endurance time T = {result.endurance_time_s:.3f} s (optimizer), {result.resimulated_endurance_time_s:.3f} s"
        f" (exact re-simulation); paper: {paper['endurance_time_s']} s"
    )
    together = [j for j in result.co_failing_joints if j != result.failing_joint]
    also = f" (within 0.01 %: {', '.join(together)})" if together else ""
    first = result.failing_joint or "none (every fatigue joint holds forever)"
    print(f"first to fail: {first}{also}; ZMP z = {result.zmp_z_m:.4f} m")
    s = result.solver
    print(f"solver: {s['status']}, {s['iterations']} iterations, {s['wall_time_s']:.3f} s wall time")


def _cmd_solve(args) -> int:
    from .model import load_model
    from .problem import build_problem
    from .solve import solve
    from .statics import build_statics

    if args.starts < 1:
        raise CliError(f"--starts must be >= 1, got {args.starts}")
    for opt in ("grid_points", "control_points"):
        v = getattr(args, opt)
        if v is not None and v < 4:
            raise CliError(f"--{opt.replace('_', '-')} must be >= 4, got {v}")
    if args.formulation == "converged" and (args.grid_points is not None or args.control_points is not None):
        raise CliError("--grid-points and --control-points apply to --formulation paper only")
    _check_output("--json", args.json)
    _check_output("--out", args.out, directory=True)
    model = load_model(args.urdf)
    task = _task_from_args(args, model)
    statics = build_statics(model)
    problem = build_problem(
        model, statics, args.formulation, grid_points=args.grid_points, control_points=args.control_points
    )
    _log(args, f"solving the {args.formulation} formulation ({problem.nx} variables) from {args.starts} start(s)")

    def progress(k, n, summary):
        _log(
            args,
            f"  start {k + 1}/{n}: {summary['status']}, T = {summary['T']:.3f} s, {summary['iterations']} iterations",
            level=1 if n > 1 else 2,
        )

    result = solve(problem, model, statics, task, starts=args.starts, seed=args.seed, progress=progress)
    if not result.success:
        print(f"fatigue-posture: {result.message}", file=sys.stderr)
        if not args.allow_failure:
            return EXIT_NO_RESULT
        _log(args, "--allow-failure: the numbers below are the solver's last iterate, NOT an optimum")
    if not args.quiet:
        _print_tables(result, model.params)
    if args.out:
        _write_outputs(args, result)
    if args.json:
        result.save(args.json)
        _log(args, f"wrote {args.json}")
    return EXIT_OK if result.success else (EXIT_OK if args.allow_failure else EXIT_NO_RESULT)


def _write_outputs(args, result) -> None:
    """``--out DIR``: result.json, the plots and the offline viewer page."""
    from .plots import write_plots
    from .viewer import write_static_html

    out = args.out
    out.mkdir(exist_ok=True)
    paths = [result.save(out / "result.json")]
    paths += write_plots(result, out, allow_failure=args.allow_failure)
    paths.append(write_static_html(result, out / "viewer.html"))
    for p in paths:
        _log(args, f"wrote {p}", level=2)
    _log(args, f"wrote {len(paths)} files to {out}/ (result.json, plots, viewer.html)")


# ---------------------------------------------------------------- plot / show
def _load_result_arg(path):
    from .results import load_result

    if path is None:
        return None
    return load_result(path)


def _cmd_plot(args) -> int:
    from .plots import write_plots

    _check_output("--out", args.out, directory=True)
    result = _load_result_arg(args.result)
    try:
        paths = write_plots(result, args.out, allow_failure=args.allow_failure)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    for p in paths:
        print(f"wrote {p}")
    return EXIT_OK


def _solve_default(args):
    """The paper's case, converged formulation (for ``show`` without a result file)."""
    from .model import load_model
    from .problem import Task, build_problem
    from .solve import solve
    from .statics import build_statics

    model = load_model()
    statics = build_statics(model)
    print("no result file given: solving the paper's case (converged formulation) first", flush=True)
    return solve(build_problem(model, statics, "converged"), model, statics, Task.from_params(model.params), starts=4)


def _cmd_show(args) -> int:
    import time

    from .plots import check_plottable
    from .viewer import serve, write_static_html

    if args.no_serve and not args.html:
        raise CliError("--no-serve needs --html PATH (otherwise there is nothing to do)")
    _check_output("--html", args.html)
    result = _load_result_arg(args.result) or _solve_default(args)
    try:
        check_plottable(result, args.allow_failure)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.html:
        write_static_html(result, args.html, urdf=args.urdf)
        print(f"wrote {args.html} (self-contained, opens offline)")
        if args.no_serve:
            return EXIT_OK
    viewer, url = serve(result, open_browser=args.open, urdf=args.urdf)
    print(f"Meshcat viewer: {url}  (Ctrl-C to stop)", flush=True)
    try:
        while viewer.running:
            time.sleep(0.5)
        print("fatigue-posture: the meshcat server stopped", file=sys.stderr)
        return EXIT_NO_RESULT
    except KeyboardInterrupt:
        print("stopped")
        return EXIT_OK
    finally:
        viewer.close()


# ---------------------------------------------------------------- run / max-load
def _cmd_run(args) -> int:
    from .experiments import run_experiment_cli

    return run_experiment_cli(
        args.experiment,
        args.out,
        progress=not args.quiet,
        scheduler=args.scheduler,
        workers=args.workers,
        plots=not args.no_plots,
    )


def _cmd_max_load(args) -> int:
    from .maxload import max_load_cli

    return max_load_cli(
        args.endurance,
        wrist=tuple(args.wrist) if args.wrist else None,
        urdf=args.urdf,
        json_path=args.json,
        plot_path=args.plot,
        bisection_check=args.check,
        starts=args.starts,
        keep_failures=args.keep_failures,
    )


def _build_parser() -> argparse.ArgumentParser:
    from .params import load_parameters

    P = load_parameters()  # defaults shown in --help come from the parameter file
    wrist = f"{P.task.wrist_z:g} {P.task.wrist_y:g}"
    parser = _Parser(
        prog="fatigue-posture",
        description="Optimal box-carrying posture and endurance time (10-DOF planar human model, 3CC fatigue).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    t = sub.add_parser(
        "torques",
        help="joint torques, ground reaction and ZMP of a held posture",
        description="Statics of a held posture: joint torques with the foot–ground balance, frames, ZMP.",
    )
    t.add_argument(
        "--q",
        type=float,
        nargs="+",
        required=True,
        metavar="Q",
        help="10 joint values in the order global_forward global_up (m) global_rotation spine shoulder elbow hip knee ankle mtp (rad)",
    )
    t.add_argument("--box-mass", type=float, default=0.0, metavar="KG", help="box mass held at the wrist, kg (default: 0)")
    t.add_argument("--json", type=Path, metavar="PATH", help="also write the result as JSON (SI units)")
    t.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the human model (default: the bundled paper model)")
    t.set_defaults(func=_cmd_torques)

    f = sub.add_parser(
        "simulate",
        help="endurance time of one joint under a constant target load (exact 3CC simulation)",
        description="Exact three-compartment (3CC) simulation, paper Eq. 8–14, for a constant target load.",
    )
    f.add_argument("--joint", required=True, help="fatigue joint: spine, shoulder, elbow, knee or ankle (Table 3)")
    f.add_argument(
        "--target-load", type=float, required=True, metavar="TL", help="target load, fraction of strength in (0, 1]"
    )
    f.add_argument(
        "--initial",
        choices=("active", "rest"),
        default="active",
        help="initial state: active = M_A(0) = 1 as in the paper (default); rest = M_R(0) = 1",
    )
    f.add_argument("--t-end", type=float, metavar="S", help="simulate until this time, s, past failure if later (default: the endurance time)")
    f.add_argument("--samples", type=int, default=1001, metavar="N", help="uniform samples in the JSON/plot (default: 1001, plus switch times)")
    f.add_argument("--json", type=Path, metavar="PATH", help="write t (s), MR, MA, MF as JSON")
    f.add_argument("--plot", type=Path, metavar="PNG", help="plot the compartments, RC and TL (PNG or SVG)")
    f.set_defaults(func=_cmd_simulate)

    s = sub.add_parser(
        "solve",
        help="optimal posture and endurance time of a box-carrying task (default: the paper's case)",
        description="Maximize the endurance time of holding a box (paper Section 4); prints the Table 6/7 analogues.",
    )
    s.add_argument("--box-mass", type=float, metavar="KG", help=f"box mass, kg (default: the paper's {P.task.box_mass:g})")
    s.add_argument(
        "--wrist", type=float, nargs=2, metavar=("Z", "Y"), help=f"wrist position forward and up, m (default: {wrist})"
    )
    s.add_argument(
        "--formulation",
        choices=("paper", "converged"),
        default="converged",
        help="paper: B-spline collocation as in the paper; converged: exact 3CC reduction (default)",
    )
    s.add_argument("--starts", type=int, default=4, metavar="N", help="deterministic starting points, the first is the paper's guess (default: 4)")
    s.add_argument("--seed", type=int, default=0, help="seed of the extra starting points (default: 0)")
    s.add_argument("--grid-points", type=int, metavar="N", help=f"paper formulation: collocation points (default: {P.discretization.grid_points})")
    s.add_argument("--control-points", type=int, metavar="N", help=f"paper formulation: B-spline control points, >= grid points + 2 (default: {P.discretization.control_points})")
    s.add_argument("--json", type=Path, metavar="PATH", help="write the result JSON here")
    s.add_argument(
        "--out", type=Path, metavar="DIR", help="write result.json, the plots (PNG, SVG) and viewer.html into this directory"
    )
    s.add_argument(
        "--allow-failure", action="store_true", help="exit 0 and write files even if the solve did not converge"
    )
    s.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the human model (default: the bundled paper model)")
    verbosity = s.add_mutually_exclusive_group()
    verbosity.add_argument("--quiet", action="store_true", help="print nothing but errors")
    verbosity.add_argument("--verbose", action="store_true", help="print every start's status")
    s.set_defaults(func=_cmd_solve)

    p = sub.add_parser(
        "plot",
        help="plots of a result: fatigue curves (Figs. 4–8), posture (Fig. 3), summary",
        description="Write fatigue.png/.svg, fatigue_<joint>.png, posture.png/.svg and summary.png for a result JSON.",
    )
    p.add_argument("result", type=Path, metavar="RESULT.json", help="a result written by 'solve --json' or 'solve --out'")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--allow-failure", action="store_true", help="plot an unconverged result (titled NOT CONVERGED)")
    p.set_defaults(func=_cmd_plot)

    v = sub.add_parser(
        "show",
        help="open a result in the Meshcat viewer (browser)",
        description="Serve the posture and the fatigue animation with Meshcat on http://127.0.0.1:7000/static/ "
        "(or the next free port) until interrupted.",
    )
    v.add_argument("result", type=Path, nargs="?", metavar="RESULT.json", help="result JSON (default: solve the paper's case first)")
    v.add_argument("--html", type=Path, metavar="PATH", help="also write a self-contained static page (opens offline)")
    v.add_argument("--no-serve", action="store_true", help="with --html: write the page and exit without serving")
    v.add_argument("--open", action="store_true", help="open the URL in the default web browser")
    v.add_argument("--allow-failure", action="store_true", help="show an unconverged result")
    v.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the result's model if its stored path is not on this machine")
    v.set_defaults(func=_cmd_show)

    r = sub.add_parser(
        "run",
        help="run an experiment file: one task, sweeps, max load, uncertainty (see examples/reference.toml)",
        description="Run the studies of an experiment TOML file; sweeps append to OUT/sweep.csv as cases finish "
        "and resume when run again.",
    )
    r.add_argument("experiment", type=Path, metavar="EXPERIMENT.toml", help="experiment file (see examples/)")
    r.add_argument("--out", type=Path, metavar="DIR", help="output directory (default: results/<file stem>)")
    r.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (default: local processes)")
    r.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: the number of cores)")
    r.add_argument("--no-plots", action="store_true", help="do not write the study plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    m = sub.add_parser(
        "max-load",
        help="largest box mass (kg) that can be held for a required time, and the posture to use",
        description="Maximum acceptable load: maximize the box mass subject to the posture constraints and the exact "
        "3CC failure margins at the required endurance time.",
    )
    m.add_argument("--endurance", type=float, nargs="+", required=True, metavar="S", help="required endurance time(s), s")
    m.add_argument("--wrist", type=float, nargs=2, metavar=("Z", "Y"), help=f"wrist position forward and up, m (default: {wrist})")
    m.add_argument("--starts", type=int, default=1, metavar="N", help="starting points per required time (default: 1)")
    m.add_argument("--check", action="store_true", help="cross-check by bisection on the box mass with the endurance solver")
    m.add_argument("--json", type=Path, metavar="PATH", help="write the answers as JSON (kg, rad, s)")
    m.add_argument("--plot", type=Path, metavar="PNG", help="plot maximum mass against required endurance")
    m.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the human model (default: the bundled paper model)")
    m.add_argument("--keep-failures", action="store_true", help="write --json/--plot even when a required time has no answer")
    m.set_defaults(func=_cmd_max_load)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except CliError as exc:
        print(f"fatigue-posture: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, KeyError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"fatigue-posture: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as exc:  # e.g. the meshcat server or a worker pool failed
        print(f"fatigue-posture: error: {exc}", file=sys.stderr)
        return EXIT_NO_RESULT


if __name__ == "__main__":
    raise SystemExit(main())
