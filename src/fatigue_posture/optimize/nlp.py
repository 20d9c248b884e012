"""One record for a built NLP: the solver, named variables and parameters, bounds, constraint groups.

:class:`Layout` names the blocks of a vector (symbols when building, pack and unpack when solving: no slot numbers); :class:`BuiltNLP` holds
the IPOPT solver, layouts, default bounds and named constraint groups (:meth:`BuiltNLP.violations` names the group and entry a solution
misses); :meth:`BuiltNLP.run` returns an :class:`NLPRun`; :func:`ipopt_options` is the one options dict (exact derivatives, MUMPS, no early
"acceptable" stop). Every IPOPT call runs inside :func:`fatigue_posture.interrupts.signals_kept`: CasADi turns a Ctrl-C during the solve
into an ordinary failed return (``NonIpopt_Exception_Thrown``) that a multi-start loop would take for one bad start; the guard raises it
again after. The task's parameter blocks come from :meth:`fatigue_posture.task.Task.nlp_values` (layout: :func:`task_parameter_layout`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from ..errors import InputError
from ..interrupts import native_call, signals_kept
from .posture import posture_bounds

__all__ = ["Layout", "ConstraintGroup", "BuiltNLP", "NLPRun", "ipopt_options", "stack_groups", "solver_fields",
           "task_parameter_layout", "built_once", "DeferredSolver", "check_fatigue_model", "FEASIBILITY_TOL", "BUILD_LOCK"]

#: constraint violation accepted as feasible (in the scaled units of each group)
FEASIBILITY_TOL = 1e-6
#: held while CasADi graphs are built (construction is not thread-safe; :mod:`.session` and the companion NLPs)
BUILD_LOCK = threading.RLock()

_T = TypeVar("_T")

#: ``acceptable_iter`` 0: no early "acceptable level" stop (converge to tol or report failure)
_IPOPT_BASE = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9, "ipopt.constr_viol_tol": 1e-9,
               "ipopt.max_iter": 3000, "ipopt.acceptable_iter": 0, "ipopt.linear_solver": "mumps"}


def built_once(store: dict[Any, Any], key: Hashable, build: Callable[[], _T]) -> _T:
    """``store[key]``, built by ``build()`` on first use while holding :data:`BUILD_LOCK` (a Ctrl-C raised again after)."""
    if key not in store:
        with BUILD_LOCK, signals_kept():
            store[key] = build()
    return store[key]


def check_fatigue_model(built: str, task) -> None:
    """Raise when ``task`` uses another fatigue model than the one an NLP was ``built`` for (its parameters differ)."""
    if task.fatigue_model != built:
        raise InputError(f"the problem was built for the {built} fatigue model, the task uses {task.fatigue_model}")


def ipopt_options(overrides: Mapping[str, object] | None = None, **defaults: object) -> dict[str, object]:
    """The IPOPT options of every NLP here, with ``defaults`` (``tol=1e-10``; None: removed) and user ``overrides``.

    Keys without a ``"ipopt."`` prefix are IPOPT options (``print_time`` is CasADi's).
    """
    opts: dict[str, object] = dict(_IPOPT_BASE)
    for source in (defaults, overrides or {}):
        for k, v in source.items():
            key = k if k.startswith("ipopt.") or k == "print_time" else f"ipopt.{k}"
            if v is None:
                opts.pop(key, None)
            else:
                opts[key] = v
    return opts


@dataclass(frozen=True)
class Layout:
    """Named blocks of a vector, in order: ``Layout.of(("q", 10), ("log_T", 1))``."""

    blocks: tuple[tuple[str, int], ...]

    @classmethod
    def of(cls, *blocks: tuple[str, int]) -> Layout:
        names = [b[0] for b in blocks]
        if len(set(names)) != len(names):
            raise InputError(f"layout block names must be unique, got {names}")
        return cls(tuple((str(n), int(s)) for n, s in blocks))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.blocks)

    @property
    def size(self) -> int:
        return sum(s for _, s in self.blocks)

    def slice(self, name: str) -> slice:
        start = 0
        for n, s in self.blocks:
            if n == name:
                return slice(start, start + s)
            start += s
        raise KeyError(f"no block {name!r} in the layout ({', '.join(self.names)})")

    def symbols(self, prefix: str = "x") -> tuple[ca.SX, dict[str, ca.SX]]:
        """A symbolic vector and its named blocks (each a column of the block's size)."""
        vec = ca.SX.sym(prefix, self.size)
        return vec, {n: vec[self.slice(n)] for n in self.names}

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """The numeric vector from named values (every block given, with its size)."""
        out = np.empty(self.size)
        for n, s in self.blocks:
            if n not in values:
                raise KeyError(f"no value for block {n!r} (blocks: {', '.join(self.names)})")
            v = np.asarray(values[n], dtype=float).reshape(-1)
            if v.size != s:
                raise ValueError(f"block {n!r} needs {s} values, got {v.size}")
            out[self.slice(n)] = v
        return out

    def unpack(self, vec) -> dict[str, np.ndarray]:
        v = np.asarray(vec, dtype=float).reshape(-1)
        return {n: v[self.slice(n)] for n in self.names}


def task_parameter_layout(fatigue_model, n_joints: int, first: Sequence[tuple[str, int]] = (("box_mass_kg", 1), ("wrist", 2))) -> Layout:
    """``first`` blocks, then the fatigue blocks of :meth:`Task.nlp_values`: L_D, L_R, initial state, per-joint parameters."""
    blocks = list(first) + [("L_D", 1), ("L_R", 1), ("initial_state", 3)]
    blocks += [(k, n_joints) for k in fatigue_model.joint_parameters]
    return Layout.of(*blocks)


@dataclass(frozen=True)
class ConstraintGroup:
    """One named group of constraint rows: where it sits in ``g`` and what it means (with the paper's equation)."""

    name: str
    rows: slice
    description: str
    entries: tuple[str, ...] = ()

    def entry(self, k: int) -> str:
        return self.entries[k] if k < len(self.entries) else str(k)


def stack_groups(groups: Sequence[tuple]) -> tuple[ca.SX, np.ndarray, np.ndarray, dict[str, ConstraintGroup]]:
    """``[(name, expr, lower, upper, description[, entries]), …]`` → (g, lbg, ubg, {name: ConstraintGroup})."""
    g, lbg, ubg, index = [], [], [], {}
    start = 0
    for item in groups:
        name, expr, lo, hi, desc = item[:5]
        entries = tuple(item[5]) if len(item) > 5 else ()
        n = expr.shape[0]
        g.append(expr)
        lbg.extend(np.broadcast_to(lo, n).tolist())
        ubg.extend(np.broadcast_to(hi, n).tolist())
        index[name] = ConstraintGroup(name, slice(start, start + n), desc, entries)
        start += n
    return ca.vertcat(*g), np.array(lbg, float), np.array(ubg, float), index


class DeferredSolver:
    """IPOPT on ``min f(x, p) s.t. g(x, p)`` (CasADi ``nlpsol``), built on first use: about half of an NLP's build is the solver's
    derivatives (Jacobian, Hessian of the Lagrangian), and many NLPs are only read (``g``, bounds, groups) or only sometimes solved (the
    clearance NLP of a polish whose answer stays clear of the box). The same expressions, options and numbers as building it at once.
    """

    def __init__(self, name: str, nlp: dict, options: Mapping[str, Any]):
        self.name, self._nlp, self._options = name, nlp, dict(options)
        self._function: ca.Function | None = None

    @property
    def built(self) -> bool:
        return self._function is not None

    def function(self) -> ca.Function:
        """The ``nlpsol`` (built now if it is not yet, holding :data:`BUILD_LOCK`; a Ctrl-C raised again after)."""
        if self._function is None:
            with BUILD_LOCK, signals_kept():
                if self._function is None:
                    with native_call(f"building the {self.name} problem"):
                        self._function = ca.nlpsol(self.name, "ipopt", self._nlp, self._options)
                    self._nlp = {}
        return self._function


def solver_fields(solver_name: str, x, p, f, groups: Sequence[tuple], options: Mapping[str, Any]) -> dict:
    """The :class:`BuiltNLP` fields (solver, lbg, ubg, groups, g_function) of ``min f s.t. groups`` over ``x``, parameters ``p``."""
    g, lbg, ubg, index = stack_groups(groups)
    solver = DeferredSolver(solver_name, {"x": x, "p": p, "f": f, "g": g}, options)
    return {"solver": solver, "lbg": lbg, "ubg": ubg, "groups": index, "g_function": ca.Function("g", [x, p], [g], ["x", "p"], ["g"])}


@dataclass
class NLPRun:
    """One IPOPT call: the solution (numbers only) and IPOPT's verdict."""

    x: np.ndarray
    g: np.ndarray
    f: float
    status: str
    ipopt_success: bool
    iterations: int
    wall_time_s: float
    max_violation: float
    violations: dict
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None

    @property
    def feasible_optimum(self) -> bool:
        """IPOPT converged and every constraint holds within :data:`FEASIBILITY_TOL`."""
        return self.ipopt_success and self.max_violation <= FEASIBILITY_TOL


@dataclass
class BuiltNLP:
    """A built NLP (CasADi ``nlpsol`` with IPOPT) and everything needed to call and read it.

    ``name``: what it solves (``"converged"``, ``"paper"``, ``"forever"``, ``"max_load"``, …); ``x``, ``p``: layouts of
    the variables and parameters; default bounds; ``groups``: name → :class:`ConstraintGroup`; ``fatigue_joints`` in the
    order of the per-joint blocks; ``g_function``: ``g(x, p)`` (re-evaluation of a point).
    """

    name: str
    solver: DeferredSolver
    x: Layout
    p: Layout
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    groups: dict
    fatigue_joints: tuple[str, ...] = ()
    g_function: ca.Function | None = None
    extras: dict = field(default_factory=dict, repr=False)

    @property
    def nx(self) -> int:
        return self.x.size

    def g_values(self, x, p) -> np.ndarray:
        """The constraint rows ``g(x, p)`` (a re-evaluation of a point)."""
        assert self.g_function is not None, f"the {self.name} NLP has no g function"
        return np.asarray(self.g_function(x, p)).ravel()

    def violations(self, g, lbg=None, ubg=None) -> dict[str, tuple[float, int]]:
        """Constraint group → (largest violation, index within the group)."""
        g = np.asarray(g, float).reshape(-1)
        lbg, ubg = (self.lbg if lbg is None else lbg), (self.ubg if ubg is None else ubg)
        viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
        out = {}
        for name, grp in self.groups.items():
            v = viol[grp.rows]
            k = int(np.argmax(v)) if v.size else 0
            out[name] = (float(v[k]) if v.size else 0.0, k)
        return out

    def bounds_for(self, model, task) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` for ``task``: ``q`` within :func:`.posture.posture_bounds`, ``g`` by :meth:`constraint_bounds`."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        rows = self.x.slice("q")
        lbx[rows], ubx[rows] = posture_bounds(model, task)
        lbg, ubg = self.constraint_bounds(task)
        return lbx, ubx, lbg, ubg

    def constraint_bounds(self, task) -> tuple[np.ndarray, np.ndarray]:
        """``lbg, ubg`` for ``task``: the ZMP group gets the task's support, Eq. 39 its tolerance."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        eps = task.coupled_failure_tolerance
        for name, (lo, hi) in (("zmp", task.support), ("coupled_failure", (-eps, eps))):
            if name in self.groups:
                lbg[self.groups[name].rows], ubg[self.groups[name].rows] = lo, hi
        return lbg, ubg

    def run(self, x0, p, lbx=None, ubx=None, lbg=None, ubg=None, *, lam_x0=None, lam_g0=None) -> NLPRun:
        """One IPOPT solve from ``x0`` with parameters ``p`` (bounds default to the built ones; ``lam_x0``, ``lam_g0``: a previous
        run's multipliers to warm-start from, with ``warm_start_init_point``); KeyboardInterrupt on Ctrl-C (or the CLI's
        ``Terminated``) during it.
        """
        lbx, ubx, lbg, ubg = (d if v is None else v for v, d in ((lbx, self.lbx), (ubx, self.ubx), (lbg, self.lbg), (ubg, self.ubg)))
        warm = {} if lam_x0 is None else {"lam_x0": lam_x0, "lam_g0": lam_g0}
        solver = self.solver.function()
        t0 = time.perf_counter()
        with signals_kept():
            sol = solver(x0=np.clip(x0, lbx, ubx), p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **warm)
        wall = time.perf_counter() - t0
        stats = solver.stats()
        g = np.asarray(sol["g"]).ravel()
        viol = self.violations(g, lbg, ubg)
        return NLPRun(x=np.asarray(sol["x"]).ravel(), g=g, f=float(sol["f"]), status=str(stats["return_status"]),
                      ipopt_success=bool(stats["success"]), iterations=int(stats.get("iter_count", 0)), wall_time_s=wall,
                      max_violation=max((v for v, _ in viol.values()), default=0.0), violations=viol,
                      lam_x=np.asarray(sol["lam_x"]).ravel(), lam_g=np.asarray(sol["lam_g"]).ravel())
