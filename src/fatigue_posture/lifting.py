"""A repetitive lifting task: the box from a pick to a place location and back, cycle after cycle.

:class:`LiftTask` holds what a lift needs besides the body; its :class:`~fatigue_posture.task.Task` carries the fatigue model, its
parameters, the initial state, the foot support and the box size (its wrist and lower-body ranges are not used by a lift).
Choices (docs/assumptions.md): the carry takes :attr:`LiftTask.carry_fraction` of the cycle (default half), the return the rest, the hands stopping
at the pick and at the place; the rest after a cycle is full rest (every joint's target load 0), as in the work–rest timelines; locations
are the **wrist's** (the hands hold the box by its sides at mid-height), z forward from the ankle and y up from the ground, m, and the NIOSH
equation takes the same points as the hands' position.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from collections.abc import Mapping

from .errors import InputError
from .limits import MAX_LIFT_INTERVALS, MIN_PHASE_S, box_mass_problem, range_problem
from .task import Task

__all__ = ["LiftTask", "DEFAULT_PICK", "DEFAULT_PLACE", "DEFAULT_CYCLE_S", "DEFAULT_INTERVALS", "COUPLINGS",
           "MAX_CYCLE_S", "FATIGUE_SUBSTEPS", "CHECK_TOLERANCES"]

#: the issue's example lift: wrist at knuckle height (NIOSH's V = 75 cm), 0.35 m in front of the ankles …
DEFAULT_PICK = (0.35, 0.75)
#: … to a 1.0 m shelf, 0.35 m in front
DEFAULT_PLACE = (0.35, 1.0)
#: cycle period, s (10 lifts a minute)
DEFAULT_CYCLE_S = 6.0
#: collocation intervals per phase (carry, return)
DEFAULT_INTERVALS = 15
#: NIOSH coupling classes (Table 7 of the Applications Manual)
COUPLINGS = ("good", "fair", "poor")
#: longest lift cycle, s
MAX_CYCLE_S = 600.0
#: piecewise-constant fatigue loads per collocation interval (the 10× re-check's samples)
FATIGUE_SUBSTEPS = 10
#: what the 10× re-check of a lift accepts between the NLP's samples (results/motion.py, when solved and on load)
CHECK_TOLERANCES = {
    "dynamics_residual_N_m": 1e-6,
    "feet_error_m": 1e-9,
    "torque_limit_excess": 0.02,  # fraction of the (capacity-scaled) strength
    "zmp_excess_m": 0.005,
    "joint_limit_excess_rad": 1e-6,  # imposed at these very samples (the rows are affine in the motion)
    "box_penetration_m": 0.002,
}


def _number(name: str, value, lo: float, hi: float, unit: str, lo_open: bool = False) -> float:
    """``value`` as a float in [lo, hi] ((lo, hi] when ``lo_open``); the one-line InputError of :func:`range_problem` otherwise."""
    if problem := range_problem(name, value, lo, hi, unit, lo_open=lo_open):
        raise InputError(problem)
    return float(value)


@dataclass(frozen=True)
class LiftTask:
    """One repetitive lift (SI units).

    Attributes:
        box_mass_kg: kg. pick, place: wrist (z forward, y up) at the pick and at the place, m.
        cycle_s: period of one lift cycle (carry + return), s. rest_s: full rest after each cycle, s.
        carry_fraction: share of the cycle spent carrying the box (0.2 … 0.8). intervals: collocation intervals per phase.
        work_hours: duration of the lifting job for the NIOSH frequency multiplier, h (≤ 8).
        coupling: NIOSH hand–box coupling, one of :data:`COUPLINGS`.
        task: fatigue model and parameters, initial state, support, box size.
    """

    box_mass_kg: float
    pick: tuple[float, float] = DEFAULT_PICK
    place: tuple[float, float] = DEFAULT_PLACE
    cycle_s: float = DEFAULT_CYCLE_S
    rest_s: float = 0.0
    carry_fraction: float = 0.5
    intervals: int = DEFAULT_INTERVALS
    work_hours: float = 1.0
    coupling: str = "good"
    task: Task = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if problem := box_mass_problem("box mass", self.box_mass_kg, positive=True):
            raise InputError(problem)
        object.__setattr__(self, "box_mass_kg", float(self.box_mass_kg))
        for name in ("pick", "place"):
            v = getattr(self, name)
            if isinstance(v, (str, bytes)) or not (hasattr(v, "__len__") and len(v) == 2):
                raise InputError(f"{name} must be two numbers (z forward, y up) in m, got {v!r}")
            object.__setattr__(self, name, tuple(_number(f"{name} {a}", x, 0.0, 3.0, "m (forward of the ankles, above the ground)")
                                                 for a, x in zip("zy", v)))
        self._check_timing()
        if self.coupling not in COUPLINGS:
            raise InputError(f"coupling must be one of {', '.join(COUPLINGS)}, got {self.coupling!r}")
        if self.pick == self.place:
            raise InputError("pick and place must be different locations")
        if self.task is None:
            from .params import load_parameters

            object.__setattr__(self, "task", Task.from_params(load_parameters()))
        if not isinstance(self.task, Task):
            raise InputError(f"task must be a Task, got {type(self.task).__name__}")
        object.__setattr__(self, "task", replace(self.task, box_mass_kg=self.box_mass_kg))

    def _check_timing(self) -> None:
        """The cycle, rest, carry fraction, intervals and work duration, each in its range (one-line InputError)."""
        _number("cycle time", self.cycle_s, 0.0, MAX_CYCLE_S, "s", lo_open=True)
        rest = _number("rest time", self.rest_s, 0.0, 1e6, "s")
        if 0.0 < rest < MIN_PHASE_S:
            raise InputError(f"rest time must be 0 or at least {MIN_PHASE_S:g} s, got {rest!r}")
        _number("carry fraction", self.carry_fraction, 0.2, 0.8, "of the cycle")
        if not (isinstance(self.intervals, int) and not isinstance(self.intervals, bool) and 2 <= self.intervals <= MAX_LIFT_INTERVALS):
            raise InputError(f"intervals per phase must be an integer in 2 … {MAX_LIFT_INTERVALS}, got {self.intervals!r}")
        shortest = self.cycle_s * min(self.carry_fraction, 1.0 - self.carry_fraction) / (self.intervals * FATIGUE_SUBSTEPS)
        if shortest < MIN_PHASE_S:
            need = MIN_PHASE_S * self.intervals * FATIGUE_SUBSTEPS / min(self.carry_fraction, 1.0 - self.carry_fraction)
            raise InputError(f"cycle time {self.cycle_s:g} s is too short for {self.intervals} intervals per phase: the fatigue's"
                             f" sub-intervals would last under {MIN_PHASE_S:g} s (at least {need:g} s, or fewer intervals)")
        _number("work duration", self.work_hours, 0.0, 8.0, "h", lo_open=True)

    @property
    def durations(self) -> tuple[float, float]:
        """(carry, return) durations, s."""
        carry = self.carry_fraction * self.cycle_s
        return carry, self.cycle_s - carry

    @property
    def lifts_per_minute(self) -> float:
        """Lifting frequency, lifts/min (one lift per cycle and rest)."""
        return 60.0 / (self.cycle_s + self.rest_s)

    def to_dict(self) -> dict:
        return {"box_mass_kg": self.box_mass_kg, "pick_m": list(self.pick), "place_m": list(self.place),
                "cycle_s": self.cycle_s, "rest_s": self.rest_s, "carry_fraction": self.carry_fraction,
                "intervals": self.intervals, "work_hours": self.work_hours, "coupling": self.coupling,
                "fatigue_model": self.task.fatigue_model, "task": self.task.to_dict()}

    @classmethod
    def from_dict(cls, d: Mapping) -> LiftTask:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(box_mass_kg=d["box_mass_kg"], pick=tuple(d["pick_m"]), place=tuple(d["place_m"]), cycle_s=d["cycle_s"],
                       rest_s=d["rest_s"], carry_fraction=d["carry_fraction"], intervals=d["intervals"],
                       work_hours=d["work_hours"], coupling=d["coupling"], task=Task.from_dict(d["task"]))
        except InputError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InputError(f"not a lift task: missing or bad {exc}") from None
