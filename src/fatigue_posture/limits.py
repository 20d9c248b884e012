"""Every size limit of the tool, in one place (checked up front, before anything is built or written).

A limit exists so that a typo (``--starts 1e20``, ``samples = 1e8``) fails in milliseconds with one line instead of exhausting memory or
time; the values were chosen from measurements on a 2-core machine (docs/reliability.md). :func:`range_problem` and
:func:`box_mass_problem` say what is wrong with a bounded number in one line; :func:`is_finite_number` tests a plain finite number. This
module imports nothing, so the command line can show the limits in ``--help`` without loading the numerical stack (the callers raise the
line as an :class:`~fatigue_posture.errors.InputError`).
"""

from __future__ import annotations

import math
import numbers

from .errors import shown

__all__ = ["MAX_STARTS", "MAX_GRID_POINTS", "MAX_CONTROL_POINTS", "MAX_MASS_KG", "MAX_CASES", "MAX_SAMPLES", "MAX_SEARCH_POINTS",
           "DEFAULT_SEARCH_POINTS", "LOCAL_DEFAULT_STARTS", "MIN_PHASE_S", "MAX_PHASE_S", "MAX_PHASES", "MAX_TRANSITION_S",
           "MAX_LIFT_INTERVALS", "MAX_LIFT_CYCLES", "MAX_FATIGUE_RATE_PER_S", "MAX_REST_MULTIPLIER", "is_finite_number", "range_problem", "box_mass_problem"]

#: starting points of one solve (about 13 ms each for the converged formulation, so 10 000 starts ≈ 2 min)
MAX_STARTS = 10_000
#: the paper formulation's collocation and B-spline control points (401 grid points build in 3.6 s and 190 MB;
#: the build grows about quadratically)
MAX_GRID_POINTS = 1000
MAX_CONTROL_POINTS = 1200
#: box mass, kg (also the max-load NLP's upper bound)
MAX_MASS_KG = 1000.0
#: cases of one sweep (one CSV row each; planning costs about 3 kB and 90 µs per case)
MAX_CASES = 100_000
#: Monte Carlo samples of one uncertainty study
MAX_SAMPLES = 100_000
#: postures of the global search grid (about 2.5 µs each in batched statics)
MAX_SEARCH_POINTS = 2_000_000
#: postures of the global search grid at default settings (not a limit; here so --help needs no numerics)
DEFAULT_SEARCH_POINTS = 4000
#: starting points of a plain multi-start (``search="local"``) when none are given (the default before the global search)
LOCAL_DEFAULT_STARTS = 4
#: one phase of a work–rest timeline, s: below 1 ms the active fraction needs thousands of cycles to settle on its
#: periodic trajectory (the shortcut of the periodic steady state waits for it); above 1e7 s (116 days) sums of
#: phases overflow nothing but mean nothing either
MIN_PHASE_S = 1e-3
MAX_PHASE_S = 1e7
#: postures of a switching strategy (``solve --strategy switching --phases K``)
MAX_PHASES = 12
#: longest transition between two postures of a strategy, s
MAX_TRANSITION_S = 60.0
#: collocation intervals of one phase of a lift (carry or return); 30 build in about a second
MAX_LIFT_INTERVALS = 200
#: cycles of a lift simulated or re-planned at most
MAX_LIFT_CYCLES = 100_000


#: the fastest fatigue (F) and recovery (R) rate a task may have, 1/s. Published 3CC rates are below 0.1 1/s (the paper's Table 3:
#: 0.00075–0.0182 1/s); up to 10 1/s (a time constant of 0.1 s) is solved, a faster one refused (an assumption: the exact
#: simulator's search for the failure crossing is not built for sub-0.1 s dynamics, and 1e308 failed it)
MAX_FATIGUE_RATE_PER_S = 10.0
#: the largest 3CC-r rest multiplier r (published values are 15–30: Looft et al. 2018)
MAX_REST_MULTIPLIER = 1000.0


def is_finite_number(value: object) -> bool:
    """True for a finite real number that is not a boolean (a NumPy scalar too; False for NaN, ±inf, True, a string, and an
    integer too large for a float such as ``10**400``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def range_problem(where: str, value: object, lo: float, hi: float, unit: str, *, lo_open: bool = False) -> str:
    """What is wrong with ``value`` as a number in [lo, hi] ((lo, hi] when ``lo_open``), in one line: "" for a real number (not a
    boolean) in range, else ``"{where} must be a number in [lo, hi] {unit}, got …"`` (NaN and ±inf are out of every range)."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        x = value if isinstance(value, int) else float(value)  # a huge int is compared exactly, not overflowed
        if (lo < x if lo_open else lo <= x) and x <= hi:
            return ""
    return f"{where} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}, got {shown(value)}"


def box_mass_problem(where: str, value: object, *, positive: bool = False) -> str:
    """:func:`range_problem` of a box mass, kg: in [0, :data:`MAX_MASS_KG`] ((0, …] when ``positive``)."""
    return range_problem(where, value, 0.0, MAX_MASS_KG, "kg", lo_open=positive)

#: where a held box's wrist may be, m, from the ankle (z forward, y up), each coordinate: the tallest subject allowed
#: (:data:`~fatigue_posture.subject.STATURE_RANGE_M`, 2.10 m) reaches less than 3 m; farther is refused as a typo, not
#: solved (a wrist at 1e307 m overflowed the seeding and flooded CasADi's NaN warnings). Our assumption.
WRIST_RANGE_M = (-3.0, 3.0)

#: the app's time budget for one request, s: a hold, strategy, schedule or max load on the quick lane (the slowest seen:
#: a switching strategy, 28 s), and a lift or a reach map in its worker process (a lift seen at 128 s). Over it the job
#: is stopped and the request answered 503 "took too long" (our choice: several times the slowest normal request).
APP_QUICK_BUDGET_S = 180.0
APP_LONG_BUDGET_S = 900.0
