"""One joint under a sequence of constant loads, the last held until failure: exact, and by ``solve_ivp``.

A posture strategy (:mod:`fatigue_posture.optimize.strategy`) holds the box
in K postures one after the other; at each joint the target load is then
piecewise constant, ``TL(t) = TL_k`` for ``t`` in phase k. :func:`hold_sequence`
carries the joint's exact state across the phases
(:func:`~fatigue_posture.fatigue.phases.step_phase`: the closed forms of
Eq. 11 and 13, the failure located by the exact root search) and holds the
last phase until the joint fails (``RC < TL``) or for ever.
:func:`resimulate_sequence` is the independent check: the same loads as a
step function integrated by :func:`~fatigue_posture.fatigue.ode.simulate_time_varying`
(``solve_ivp``, restarted at every step of the load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from .ode import simulate_time_varying
from .phases import step_phase
from .three_compartment import ThreeCompartmentParams, full_state

__all__ = ["SequenceOutcome", "hold_sequence", "resimulate_sequence", "sequence_boundaries"]


@dataclass(frozen=True)
class SequenceOutcome:
    """The exact outcome of one joint under a load sequence.

    Attributes:
        endurance_time_s: time of the failure from ``t = 0``, s (``inf``: it never fails).
        failure_phase: index of the phase in which it fails (``None``: never).
        states: ``(M_R, M_A, M_F)`` at the start of every phase, then at the end of the
            last phase reached (the failure, or the end of a finite last phase).
        margins: per phase reached, the smallest ``RC − TL`` over its developing part
            (``inf`` if it has none).
    """

    endurance_time_s: float
    failure_phase: int | None
    states: tuple
    margins: tuple


def sequence_boundaries(durations: Sequence[float]) -> np.ndarray:
    """Start times (s) of the phases after the first: the cumulative durations."""
    return np.cumsum(np.asarray(durations, float))


def hold_sequence(loads: Sequence[float], durations: Sequence[float], p: ThreeCompartmentParams,
                  initial: tuple[float, float, float]) -> SequenceOutcome:
    """Exact state of one joint through the phases (module docstring).

    Args:
        loads: target load of each phase (fractions, ``>= 0``).
        durations: duration of each phase, s (``>= 0``); one fewer than ``loads``
            holds the last phase until failure (or for ever).
        p: the joint's parameters. initial: ``(M_R, M_A, M_F)`` at ``t = 0``.
    """
    if not len(loads) - 1 <= len(durations) <= len(loads):
        raise ValueError(f"{len(loads)} loads need {len(loads) - 1} or {len(loads)} durations, got {len(durations)}")
    ma, mf = float(initial[1]), float(initial[2])
    t = 0.0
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
    """The same load sequence integrated by ``solve_ivp`` up to ``t_end`` s (a :class:`~.ode.TimeVaryingResult`).

    ``TL`` is right-continuous at the phase boundaries, which are the
    integrator's breakpoints; after the given durations the last load holds.
    """
    tl_of = np.asarray(loads, float)
    bounds = sequence_boundaries(durations)[: len(tl_of) - 1]

    def tl(t):
        return float(tl_of[int(np.searchsorted(bounds, t, side="right"))])

    breaks = tuple(float(b) for b in bounds if 0.0 < b < t_end)
    return simulate_time_varying(tl, p, tuple(initial), t_end=t_end, breakpoints=breaks)
