"""One joint under a sequence of constant loads, the last held until failure: exact, and by ``solve_ivp``.

A posture strategy (:mod:`fatigue_posture.optimize.strategy`) holds the box in K postures one after the other,
so each joint's target load is piecewise constant, ``TL(t) = TL_k`` in phase k. :func:`hold_sequence` carries the
exact state across the phases (:func:`~fatigue_posture.fatigue.phases.step_phase`) and holds the last one until
the joint fails (``RC < TL``) or for ever; :func:`resimulate_sequence` is the independent ``solve_ivp`` check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from .phases import step_phase
from .three_compartment import ThreeCompartmentParams, full_state

__all__ = ["SequenceOutcome", "hold_sequence", "resimulate_sequence", "sequence_boundaries", "step_load"]


@dataclass(frozen=True)
class SequenceOutcome:
    """The exact outcome of one joint under a load sequence.

    Attributes:
        endurance_s, failure_phase: time of the failure from ``t = 0``, s, and its phase (``inf``, ``None``: never).
        states: ``(M_R, M_A, M_F)`` at the start of every phase, then at the end of the last phase reached (the
            failure, or the end of a finite last phase).
        margins: per phase reached, the smallest ``RC − TL`` over its developing part (``inf`` if it has none).
    """

    endurance_s: float
    failure_phase: int | None
    states: tuple
    margins: tuple


def sequence_boundaries(durations: Sequence[float]) -> np.ndarray:
    """Start times (s) of the phases after the first: the cumulative durations."""
    return np.cumsum(np.asarray(durations, float))


def hold_sequence(loads: Sequence[float], durations: Sequence[float], p: ThreeCompartmentParams,
                  initial: tuple[float, float, float]) -> SequenceOutcome:
    """Exact state of one joint through the phases: ``loads`` (fractions ``>= 0``) for ``durations`` (s, ``>= 0``;
    one fewer than ``loads`` holds the last phase until failure, or for ever) from ``initial = (M_R, M_A, M_F)``."""
    if not len(loads) - 1 <= len(durations) <= len(loads):
        raise ValueError(f"{len(loads)} loads need {len(loads) - 1} or {len(loads)} durations, got {len(durations)}")
    ma, mf, t = float(initial[1]), float(initial[2]), 0.0
    states, margins = [full_state(ma, mf)], []
    for k, tl in enumerate(loads):
        d = float(durations[k]) if k < len(durations) else math.inf
        step = step_phase(ma, mf, float(tl), d, p)
        ma, mf = step.ma, step.mf
        margins.append(step.margin)
        states.append(full_state(ma, mf))
        if step.failed_at is not None:
            return SequenceOutcome(t + step.failed_at, k, tuple(states), tuple(margins))
        t += d
    return SequenceOutcome(math.inf, None, tuple(states), tuple(margins))


def resimulate_sequence(loads: Sequence[float], durations: Sequence[float], p: ThreeCompartmentParams,
                        initial: tuple[float, float, float], t_end: float):
    """The same load sequence integrated by ``solve_ivp`` up to ``t_end`` s (a :class:`~.ode.TimeVaryingResult`). ``TL`` is right-continuous
    at the phase boundaries, the integrator's breakpoints; after them the last load holds."""
    from .ode import simulate_time_varying  # scipy.integrate: only for this cross-check, not at a solve's start-up
    tl, bounds = step_load(loads, durations)
    breaks = tuple(float(b) for b in bounds if 0.0 < b < t_end)
    return simulate_time_varying(tl, p, tuple(initial), t_end=t_end, breakpoints=breaks)


def step_load(loads: Sequence[float], durations: Sequence[float]):
    """``(TL(t), jumps)``: ``loads`` held for ``durations`` (right-continuous; the last load holds after them) and
    the start times (s) of the loads after the first."""
    tl_of = np.asarray(loads, float)
    bounds = sequence_boundaries(durations)[: len(tl_of) - 1]
    return (lambda t: float(tl_of[int(np.searchsorted(bounds, t, side="right"))])), bounds
