"""fatigue-posture: the posture to hold a box for as long as possible, and how long that is.

A planar 10-degree-of-freedom human model (URDF, Pinocchio), the three-compartment controller (3CC) muscle fatigue model and a CasADi/IPOPT
optimizer that maximizes endurance time (the paper: "Joint fatigue-based optimal posture prediction for maximizing endurance time in box
carrying task"). SI units everywhere (m, kg, N, N·m, rad, s).

Workflow::

    import fatigue_posture as fp

    r = fp.solve(box_mass_kg=20, wrist=(0.4, 1.0))   # optimal posture and endurance (SolveResult)
    r                                                # summary; r.success says whether it is an answer
    r.to_dataframe()                                 # one row per joint (pandas)
    fp.plot_fatigue(r); fp.plot_posture(r)           # matplotlib Figures (pass a path to save)
    fp.show(r)                                       # the 3D viewer inline in a notebook
    r.save("result.json"); fp.load_result("result.json")

    fp.max_load(60)                                  # heaviest box held for 60 s (MaxLoadResult)
    fp.simulate("elbow", 0.8)                        # one joint under a constant load, exact 3CC
    fp.simulate_timeline("elbow", 0.5, 20, 10, fatigue_model="3cc-r")   # hold 20 s / rest 10 s until failure
    fp.schedule(fp.work_rest(20, 10), posture="shared")   # the whole body, posture optimized for the schedule
    fp.solve(strategy="switching", phases=4)          # postures held in turn (StrategyResult): longer than one
    fp.lift(15, pick=(0.35, 0.75), place=(0.35, 1.0), cycle_s=6)   # a repeated lift: cycles to failure, NIOSH
    fp.run_experiment("examples/box_mass_sweep.toml", out="results/sweep")   # cases in worker processes (workers=1: serial)

``run_experiment`` works from a plain script at its top level, without an ``if __name__ == "__main__":`` guard: its worker processes
never import the caller's script (``__main__``), so the script's top level runs once. ``r.to_dataframe()`` needs pandas, not in the base
install: ``pip install "fatigue-posture[pandas]"``. In Jupyter, a returned ``Figure`` shows inline as a PNG (no backend is switched).

Errors: bad input raises :class:`InputError` (a ``ValueError``) with a one-line message; every error is a
:class:`FatiguePostureError`. Layers (each imports only from those above it): ``params``/``io``/``errors`` → ``body``, ``fatigue``,
``subject``, ``reference`` → ``task``, ``results`` → ``optimize`` → ``views``, ``studies`` → ``api``, ``cli``.
"""

from __future__ import annotations

import importlib
import sys as _sys
from typing import TYPE_CHECKING, Any

__version__ = "0.3.0"

if TYPE_CHECKING:  # what type checkers see; at run time the names are imported on first use (__getattr__)
    from .analyses import Analysis, Request, declare, register, run
    from .api import (lift, load_experiment, load_result, max_load, paper_task, run_experiment, schedule, show, simulate,
                      simulate_timeline, solve, work_rest)
    from .body.model import load_model
    from .body.statics import StaticsResult
    from .errors import FatiguePostureError, InputError
    from .fatigue.exact import ConstantLoadResult
    from .fatigue.timeline import JointTimeline
    from .fields import FieldError
    from .lifting import LiftTask
    from .niosh import NioshResult
    from .params import load_parameters
    from .results import MaxLoadResult, SolveResult
    from .results.base import ResultRecord
    from .results.lift import LiftResult
    from .results.schedule import ScheduleResult
    from .results.strategy import StrategyResult
    from .schedules import Schedule
    from .studies.run import ExperimentOutcome
    from .studies.uncertainty import UncertaintyResult
    from .task import Task
    from .views.plots import plot_fatigue, plot_summary
    from .views.posture_plot import plot_posture

#: module → its public names; each imported on first use so ``import fatigue_posture`` stays fast
_LAZY_MODULES = {
    "api": "solve max_load simulate simulate_timeline schedule lift work_rest run_experiment load_experiment show paper_task load_result",
    "analyses": "run register Analysis Request declare",
    "fields": "FieldError",
    "results.base": "ResultRecord",
    "results": "SolveResult MaxLoadResult",
    "results.strategy": "StrategyResult",
    "results.schedule": "ScheduleResult",
    "results.lift": "LiftResult",
    "fatigue.exact": "ConstantLoadResult",
    "fatigue.timeline": "JointTimeline",
    "body.statics": "StaticsResult",
    "niosh": "NioshResult",
    "studies.run": "ExperimentOutcome",
    "studies.uncertainty": "UncertaintyResult",
    "schedules": "Schedule",
    "lifting": "LiftTask",
    "task": "Task",
    "views.plots": "plot_fatigue plot_summary",
    "views.posture_plot": "plot_posture",
    "body.model": "load_model",
    "params": "load_parameters",
    "errors": "FatiguePostureError InputError",
}
#: public name → (module, attribute)
_LAZY = {name: (f"fatigue_posture.{module}", name) for module, names in _LAZY_MODULES.items() for name in names.split()}

__all__ = [*sorted(_LAZY), "__version__"]  # noqa: PLE0604


def __getattr__(name: str) -> Any:
    """A public name, imported on first use; an analysis registered without a hand-written API function gets one."""
    if name not in _LAZY:
        return _analysis_function(name)  # not cached: the registry may change (plug-ins, tests)
    module, attr = _LAZY[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def _analysis_function(name: str) -> Any:
    if name.startswith("_"):
        raise AttributeError(f"module 'fatigue_posture' has no attribute {name!r}")
    from .analyses import analyses, api_function

    for analysis in analyses().values():
        if analysis.api_function_name == name:
            return api_function(analysis)
    raise AttributeError(f"module 'fatigue_posture' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def _show_figures_inline() -> None:
    """In IPython (Jupyter), a matplotlib ``Figure`` that a cell returns shows as a PNG. The plotting functions build their figures
    without pyplot and switch no backend, and IPython registers a display of figures only when ``%matplotlib inline`` runs: without
    this, a cell showed ``<Figure size 1200x1050 with 6 Axes>``. Nothing changes outside IPython or when figures already have a display;
    a later ``%matplotlib inline`` replaces this with its own (``InlineBackend.figure_formats``)."""
    shell = getattr(_sys.modules.get("IPython"), "get_ipython", lambda: None)()
    formatters = getattr(getattr(shell, "display_formatter", None), "formatters", {})
    if "image/png" in formatters and not any("matplotlib.figure.Figure" in f for f in formatters.values()):
        formatters["image/png"].for_type_by_name("matplotlib.figure", "Figure", _figure_png)


def _figure_png(fig) -> str | None:
    """A Figure as base64 PNG for IPython's display (IPython 7 and 8: ``print_figure`` gives bytes without its ``base64`` argument)."""
    import base64

    from IPython.core.pylabtools import print_figure

    data = print_figure(fig, "png")
    return None if data is None else base64.b64encode(data).decode("ascii")


_show_figures_inline()
