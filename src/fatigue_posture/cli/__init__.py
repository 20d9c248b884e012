"""Command-line interface: ``fatigue-posture SUBCOMMAND ...`` — every subcommand's printing and exit codes.

Exit codes (:mod:`fatigue_posture.errors`): 0 success; 1 the computation ran but gave no valid answer (the reason is one line on stderr); 2
bad input (one line on stderr saying what is wrong and what is valid); 3 a file could not be written; 130 interrupted (Ctrl-C); 128 + N
stopped by signal N (SIGTERM 143, SIGHUP 129: turned into :class:`~fatigue_posture.errors.Terminated` so that every clean-up runs). Results
go to stdout, progress and logs to stderr. This module imports only the standard library and the parameter file at start-up, so ``--help``
is fast; each subcommand imports what it needs.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from collections.abc import Sequence
from typing import Any

from ..errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OUTPUT, FatiguePostureError, InputError, Terminated

__all__ = ["main", "build_parser"]

#: a negative number as an option value, exponent included (argparse's own pattern misses "-1.4e-09")
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and negative numbers in scientific notation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str):  # noqa: D102
        raise InputError(f"{message} (see '{self.prog} --help')")


def _json_option(p, what: str) -> None:
    p.add_argument("--json", metavar="PATH", help=f"write {what} as JSON (SI units); '-' writes it to stdout")


#: the help of every --urdf option
URDF_HELP = "URDF of the human model (default: the bundled paper model)"
#: the hand-written subcommands, in --help order (each registered analysis without one gets its own: :mod:`.analysis`)
_SUBCOMMANDS = ("torques", "simulate", "schedule", "solve", "plot", "show", "run", "max_load")


def _held_box_options(p: Any, P: Any) -> None:
    """``--wrist``, ``--box-size``, ``--search`` (from the hold request's field) and ``--urdf``: solve and max-load."""
    from ..analyses.hold import HoldRequest
    from .analysis import add_field_options

    p.add_argument("--wrist", type=float, nargs=2, metavar=("Z", "Y"),
                   help=f"wrist position forward and up, m (default: {P.task.wrist_z_m:g} {P.task.wrist_y_m:g})")
    p.add_argument("--box-size", type=float, nargs=2, metavar=("DEPTH", "HEIGHT"),
                   help="box depth (forward) and height, m, kept clear of the body; the hands hold it by its sides at"
                   f" mid-height; 0 0 = a point (default: {P.task.box_depth:g} {P.task.box_height:g})")
    add_field_options(p, HoldRequest, "search")
    p.add_argument("--urdf", type=Path, metavar="PATH", help=URDF_HELP)


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of every subcommand (defaults shown in ``--help`` come from the parameter file)."""
    from .. import __version__
    from ..analyses import analyses
    from ..params import load_parameters
    from .analysis import add_analysis_parser
    from .app import add_app_parser
    from .lift import add_lift_parser

    P = load_parameters()
    common = _Parser(add_help=False)  # the options of every subcommand
    group = common.add_mutually_exclusive_group()
    group.add_argument("--quiet", "-q", action="store_true", help="print results and errors only (no progress, no logs)")
    group.add_argument("--verbose", "-v", action="store_true", help="print more detail (every start, every file)")
    parser = _Parser(
        prog="fatigue-posture",
        description="Optimal box-carrying posture and endurance time (10-DOF planar human model, 3CC fatigue).")
    parser.add_argument("--version", action="version", version=f"fatigue-posture {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in _SUBCOMMANDS:
        globals()[f"_add_{name}"](sub, common, P)
    add_lift_parser(sub, common, URDF_HELP)
    add_app_parser(sub, common)
    for analysis in analyses().values():
        if analysis.cli_handler is None:  # a registered analysis without a hand-written subcommand: options from its fields
            add_analysis_parser(sub, common, analysis)
    return parser


def _add_torques(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    t = sub.add_parser("torques", parents=[common], help="joint torques, ground reaction and ZMP of a held posture",
                       description="Statics of a held posture: joint torques with the foot–ground balance, frames, ZMP.")
    joints = " ".join(j.name for j in P.joints)
    t.add_argument("--q", type=float, nargs="+", required=True, metavar="Q",
                   help=f"{len(P.joints)} joint values in the order {joints}: global_forward, global_up in (m), the others in rad;"
                   " each within its joint limits (Table 4)")
    t.add_argument("--box-mass-kg", "--box-mass", type=float, default=0.0, metavar="KG", help="box mass held at the wrist, kg (default: 0)")
    _json_option(t, "the statics")
    t.add_argument("--urdf", type=Path, metavar="PATH", help=URDF_HELP)
    t.set_defaults(func="hold:cmd_torques")


def _add_simulate(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    from .workrest import add_fatigue_model_options

    f = sub.add_parser("simulate", parents=[common],
                       help="one joint under a constant target load, or through hold–rest cycles (exact 3CC / 3CC-r)",
                       description="Exact three-compartment (3CC) simulation, paper Eq. 8–14, for a constant target load; with"
                       " --work-s (and --rest-s, --cycles) through repeated hold–rest cycles, exact across the phases.")
    f.add_argument("--joint", required=True, help=f"fatigue joint: {', '.join(P.fatigue.joints)} (Table 3)")
    f.add_argument("--target-load", type=float, required=True, metavar="TL", help="target load, fraction of strength in (0, 1]")
    f.add_argument("--initial", choices=("active", "rest"), default="active",
                   help="initial state: active = M_A(0) = 1 as in the paper (default); rest = M_R(0) = 1")
    f.add_argument("--t-end-s", "--t-end", type=float, metavar="S", help="simulate until this time, s, past failure if later (default: the endurance time)")
    f.add_argument("--samples", type=int, default=1001, metavar="N", help="uniform samples in the JSON/plot (default: 1001, plus switch times)")
    add_fatigue_model_options(f)
    f.add_argument("--work-s", type=float, metavar="S", help="hold phase of a work–rest cycle at --target-load, s (> 0)")
    f.add_argument("--rest-s", type=float, metavar="S", help="rest phase of the cycle (TL = 0), s (>= 0; default 0)")
    f.add_argument("--cycles", type=int, metavar="N", help="cycles of the shift, 1 … 10000000 (default: until failure)")
    f.add_argument("--duty-cycle", action="store_true",
                   help="also the largest work fraction that is held forever at the period work + rest (s)")
    f.add_argument("--recover", type=float, metavar="FRACTION",
                   help="also the rest (s) after the simulation until RC >= FRACTION of full strength, in (0, 1)")
    _json_option(f, "t (s), MR, MA, MF (with --work-s: cycles_completed, endurance_s, final_state, …)")
    f.add_argument("--plot", type=Path, metavar="PNG", help="plot the compartments, RC and TL (.png, .svg or .pdf)")
    f.set_defaults(func="hold:cmd_simulate")


def _add_schedule(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    from ..analyses.schedule import ScheduleRequest
    from .analysis import add_field_options
    from .workrest import add_fatigue_model_options

    w = sub.add_parser("schedule", parents=[common],
                       help="a work–rest schedule on the whole body: cycles to failure, failing joint, fatigue at the end (exact)",
                       description="Run the [timeline] of an experiment file (hold and rest phases, repeated): each hold's posture"
                       " (its continuous-hold optimum, a given one, or one shared posture optimized for the schedule), every"
                       " fatigue joint exact across the phases.")
    w.add_argument("experiment", type=Path, metavar="EXPERIMENT.toml", help="experiment file with a [timeline] table (see examples/work_rest.toml)")
    add_field_options(w, ScheduleRequest, "posture", "duty_cycle")
    add_fatigue_model_options(w)
    w.add_argument("--recover", type=float, metavar="FRACTION",
                   help="also the rest (s) after the schedule until every joint's RC >= FRACTION, in (0, 1)")
    w.add_argument("--box-mass-curve-kg", "--box-mass-curve", type=float, nargs="+", metavar="KG", help="also run the schedule at these box masses, kg")
    w.add_argument("--search-points", type=int, metavar="N", help="postures of the global search grids (default: [solver] search_points)")
    _json_option(w, "the result (s, kg, m, rad, fractions)")
    w.add_argument("--out", type=Path, metavar="DIR", help="write schedule.json, the plots and viewer.html into DIR (created)")
    w.set_defaults(func="workrest:cmd_schedule")


def _add_solve(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    from ..analyses.hold import HoldRequest
    from ..limits import MAX_CONTROL_POINTS, MAX_GRID_POINTS, MAX_MASS_KG, MAX_PHASES, MAX_STARTS, MAX_TRANSITION_S
    from .analysis import add_field_options
    from .strategy import DEFAULT_PHASES, STRATEGY_CHOICES
    from .workrest import add_fatigue_model_options

    s = sub.add_parser("solve", parents=[common], help="optimal posture and endurance time of a box-carrying task (default: the paper's case)",
                       description="Maximize the endurance time of holding a box (paper Section 4); prints the Table 6/7 analogues.")
    s.add_argument("--box-mass-kg", "--box-mass", type=float, metavar="KG", help=f"box mass, kg, 0 … {MAX_MASS_KG:g} (default: the paper's {P.task.box_mass_kg:g})")
    _held_box_options(s, P)
    add_field_options(s, HoldRequest, "formulation", "search_points", "seed")
    s.add_argument("--strategy", choices=STRATEGY_CHOICES, default="single",
                   help="single: one posture held until failure (default); switching: --phases postures held in turn,"
                   " each for its own time (s), the last until failure (converged formulation, global search)")
    s.add_argument("--phases", type=int, metavar="K",
                   help=f"with --strategy switching: postures held in turn, 1 … {MAX_PHASES} (default: {DEFAULT_PHASES})")
    s.add_argument("--transition-s", type=float, metavar="S",
                   help=f"with --strategy switching: duration of every switch between two postures, s, 0 … {MAX_TRANSITION_S:g}"
                   " (default: 0, instantaneous; the joints carry their largest load on the way)")
    s.add_argument("--starts", type=int, metavar="N",
                   help=f"extra deterministic starting points (the first is the paper's guess), 0 … {MAX_STARTS};"
                   " with --search local 1 … (default: 0; 4 with --search local)")
    s.add_argument("--grid-points", type=int, metavar="N", help=f"paper formulation: collocation points, 4 … {MAX_GRID_POINTS} (default: {P.discretization.grid_points})")
    s.add_argument("--control-points", type=int, metavar="N",
                   help=f"paper formulation: B-spline control points, grid points + 2 … {MAX_CONTROL_POINTS} (default: {P.discretization.control_points})")
    _json_option(s, "the result (with --strategy switching: the phases, their postures, loads and durations)")
    s.add_argument("--out", type=Path, metavar="DIR", help="write result.json, the plots (PNG, SVG) and viewer.html into DIR (created)")
    s.add_argument("--allow-failure", action="store_true", help="exit 0 and write files even if the solve did not converge")
    add_fatigue_model_options(s)
    s.set_defaults(func="hold:cmd_solve")


def _add_plot(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    p = sub.add_parser("plot", parents=[common], help="plots of a result: fatigue curves (Figs. 4–8), posture (Fig. 3), summary",
                       description="Write fatigue.png/.svg, fatigue_<joint>.png, posture.png/.svg and summary.png for a result JSON.")
    p.add_argument("result", type=Path, metavar="RESULT.json", help="a result written by 'solve --json' or 'solve --out'")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--allow-failure", action="store_true", help="plot an unconverged result (titled NOT CONVERGED)")
    p.set_defaults(func="hold:cmd_plot")


def _add_show(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    v = sub.add_parser("show", parents=[common], help="open a result in the Meshcat viewer (browser)",
                       description="Serve the posture and the fatigue animation with Meshcat on http://127.0.0.1:7000/static/ "
                       "(or the next free port) until interrupted.")
    v.add_argument("result", type=Path, nargs="?", metavar="RESULT.json", help="result JSON (default: solve the paper's case first)")
    v.add_argument("--html", type=Path, metavar="PATH", help="also write a self-contained static page (opens offline)")
    v.add_argument("--no-serve", action="store_true", help="with --html: write the page and exit without serving")
    v.add_argument("--host", default="127.0.0.1", help="address to serve the page on (default: 127.0.0.1, this machine only)")
    v.add_argument("--port", type=int, metavar="N", help="web port (default: the first free port from 7000)")
    v.add_argument("--open", action="store_true", help="open the URL in the default web browser")
    v.add_argument("--allow-failure", action="store_true", help="show an unconverged result")
    v.add_argument("--urdf", type=Path, metavar="PATH", help="URDF of the result's model if its stored path is not on this machine")
    v.set_defaults(func="hold:cmd_show")


def _add_run(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    r = sub.add_parser("run", parents=[common], help="run an experiment file: one task, sweeps, max load, uncertainty (see examples/reference.toml)",
                       description="Run the studies of an experiment TOML file; sweeps append to OUT/sweep.csv as cases finish "
                       "and resume when run again.")
    r.add_argument("experiment", type=Path, metavar="EXPERIMENT.toml", help="experiment file (see examples/)")
    r.add_argument("--out", type=Path, metavar="DIR", help="output directory (created; default: results/<file stem>)")
    r.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (default: local processes)")
    r.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: the number of cores)")
    r.add_argument("--no-plots", action="store_true", help="do not write the study plots")
    r.add_argument("--restart", action="store_true",
                   help="start the tables afresh (replacing those of an edited or another experiment in --out) instead of resuming them")
    r.set_defaults(func="studies:cmd_run")


def _add_max_load(sub: Any, common: argparse.ArgumentParser, P: Any) -> None:
    from .workrest import add_fatigue_model_options

    m = sub.add_parser("max-load", parents=[common], help="largest box mass (kg) that can be held for a required time, and the posture",
                       description="Maximum acceptable load: maximize the box mass subject to the posture constraints and the exact "
                       "3CC failure margins at the required endurance time.")
    m.add_argument("--required-endurance-s", "--endurance", type=float, nargs="+", required=True, metavar="S", help="required endurance time(s), s")
    _held_box_options(m, P)
    m.add_argument("--starts", type=int, metavar="N",
                   help="extra starting points per required time, 0 … (default: 0; 1 with --search local)")
    m.add_argument("--check", action="store_true",
                   help="cross-check by bisection on the box mass (kg) with the global endurance solver (independent of the max-load NLP)")
    _json_option(m, "the answers (kg, rad, s)")
    m.add_argument("--plot", type=Path, metavar="PNG", help="plot maximum mass (kg) against required endurance (s)")
    m.add_argument("--keep-failures", action="store_true", help="write --json/--plot even when a required time has no answer")
    add_fatigue_model_options(m)
    m.set_defaults(func="studies:cmd_max_load")


def _error(text: str) -> None:
    print(f"fatigue-posture: error: {text}", file=sys.stderr, flush=True)


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def _stop_signals():
    """SIGTERM and SIGHUP raise :class:`Terminated` (main thread only); returns the handlers to restore."""
    import signal
    import threading

    saved = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):
            sig = getattr(signal, name, None)
            if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, None):
                saved[sig] = signal.signal(sig, _raise_terminated)
    return saved


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    import importlib
    import signal

    saved = _stop_signals()
    try:
        from ..interrupts import exit_on_signal_in_native_code, signals_kept

        with exit_on_signal_in_native_code(), signals_kept():  # a Ctrl-C that CasADi swallows is raised again at the next checkpoint
            args = build_parser().parse_args(argv)
            module, func = args.func.split(":")
            return getattr(importlib.import_module(f"{__name__}.{module}"), func)(args)
    except Terminated as exc:
        print(f"fatigue-posture: {exc}", file=sys.stderr, flush=True)
        return exc.exit_code
    except FatiguePostureError as exc:
        _error(str(exc))
        return exc.exit_code
    except KeyboardInterrupt:
        print("fatigue-posture: interrupted", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        _error(f"cannot access{where}: {exc.strerror or exc}")
        return EXIT_OUTPUT
    except ValueError as exc:  # a bad value caught below the command layer
        text = str(exc).strip().splitlines()
        _error(text[0] if text else type(exc).__name__)
        return EXIT_BAD_INPUT
    finally:
        for sig, old in saved.items():
            signal.signal(sig, old)
