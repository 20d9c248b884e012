"""A model with its statics and built NLPs, built once and reused (build separate from solve).

A :class:`Session` keeps every NLP asked for so far (keyed by formulation, fatigue model, joints and discretization),
built on first use. The API, the command line and the study workers share sessions through :func:`session_for`, a
small per-thread cache (CasADi graph construction is not thread-safe, so building is serialized).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path
from collections.abc import Sequence

from ..body.model import HumanModel, load_model
from ..body.statics import build_statics
from ..interrupts import signals_kept
from ..params import PaperParameters
from .endurance import EnduranceProblem, build_problem
from .maxload import build_max_load_problem
from .nlp import BUILD_LOCK, BuiltNLP, built_once
from .posture import fatigue_joints_of

__all__ = ["Session", "session_for", "BUILD_LOCK"]

_LOCAL = threading.local()
_MAX_SESSIONS = 8  # models (with their NLPs) kept per thread, e.g. a sweep over subjects
_MAX_LIFT_PROBLEMS = 8  # lift NLPs (grids × clearance subsets) kept per session: the first of a 15-interval grid about 65 MB


class Session:
    """One model (``model``), its statics (``statics``) and its built NLPs."""

    def __init__(self, model: HumanModel):
        self.model = model
        with BUILD_LOCK, signals_kept():
            self.statics = build_statics(model)
        self._problems: dict = {}

    @property
    def dynamics(self):
        """The model's :class:`~fatigue_posture.body.inverse_dynamics.InverseDynamics` (built on first use)."""
        from ..body.inverse_dynamics import build_inverse_dynamics
        return built_once(self._problems, "dynamics", lambda: build_inverse_dynamics(self.model))

    def lift_problem(self, intervals: int, points: Sequence[int] | None = None):
        """The lift NLP with ``intervals`` collocation intervals per phase (built on first use, about a second), with the clearance rows
        of the body ``points`` only (indices of ``statics.clearance_entries``; None or every point: all rows), one NLP per subset."""
        from .lift_nlp import build_lift_problem
        chosen = None if points is None else tuple(sorted({int(i) for i in points}))
        if chosen is not None and len(chosen) == len(self.statics.clearance_entries):
            chosen = None  # every point: the full NLP, shared
        dynamics = self.dynamics
        key = ("lift", int(intervals)) if chosen is None else ("lift", int(intervals), chosen)
        lifts = [k for k in self._problems if isinstance(k, tuple) and k[0] == "lift"]
        if key not in self._problems and len(lifts) >= _MAX_LIFT_PROBLEMS:  # a long-running app: the oldest subsets go
            del self._problems[lifts[0]]
        return built_once(self._problems, key,
                          lambda: build_lift_problem(self.model, self.statics, dynamics, intervals, points=chosen))

    @property
    def params(self) -> PaperParameters:
        return self.model.params

    def endurance_problem(self, formulation: str = "converged", fatigue_joints: Sequence[str] | None = None, fatigue_model: str = "3cc",
                          grid_points: int | None = None, control_points: int | None = None) -> EnduranceProblem:
        """The endurance NLP (built on first use)."""
        joints = fatigue_joints_of(self.model, fatigue_joints)
        key = ("endurance", formulation, fatigue_model, joints, grid_points, control_points)
        return built_once(self._problems, key, lambda: build_problem(
            self.model, self.statics, formulation, fatigue_joints=joints, grid_points=grid_points,
            control_points=control_points, fatigue_model=fatigue_model))

    def switching_problem(self, fatigue_joints: Sequence[str], fatigue_model: str, phases: int, transitions: bool):
        """The switching-strategy NLP of K phases, with or without transition postures (built on first use)."""
        from .strategy_nlp import build_switching_problem
        key = ("switching", fatigue_model, tuple(fatigue_joints), int(phases), bool(transitions) and phases > 1)
        return built_once(self._problems, key, lambda: build_switching_problem(
            self.model, self.statics, fatigue_joints, fatigue_model, phases, transitions))

    def max_load_problem(self, fatigue_joints: Sequence[str] | None = None, fatigue_model: str = "3cc") -> BuiltNLP:
        """The max-load NLP (built on first use)."""
        joints = fatigue_joints_of(self.model, fatigue_joints)
        return built_once(self._problems, ("max_load", fatigue_model, joints),
                          lambda: build_max_load_problem(self.model, self.statics, joints, fatigue_model=fatigue_model))


def session_for(urdf: str | Path | None = None, params: PaperParameters | None = None, key: str | None = None) -> Session:
    """The calling thread's session for a URDF (default: the bundled model) and parameter set (default: the paper's).

    ``key``: cache key (default: the URDF path and the parameter file); calls with the same key share the session.
    """
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = OrderedDict()
    if key is None:
        key = repr((str(urdf) if urdf else None, params.source_file if params else None))
    session = cache.get(key)
    if session is None:
        with BUILD_LOCK, signals_kept():
            model = load_model(urdf, params)
        session = cache[key] = Session(model)
        while len(cache) > _MAX_SESSIONS:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return session
