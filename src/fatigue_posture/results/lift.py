"""The result of a repetitive lift (``fatigue-posture lift``), with save and a checked load.

On load the fatigue is re-derived from the stored loads by the exact repetition simulator, and a file whose cycles to failure, failing joint
or endurance time disagree is refused, as is a file that calls an unconverged or unchecked lift a success; the motion, its 10× re-check, the
loads and the NIOSH figures are derived again from the nodes and the inputs (:func:`~.motion.check_lift_file`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import InputError
from ..fatigue.repetition import repeat_cycles
from ..lifting import CHECK_TOLERANCES, LiftTask
from .base import ResultRecord

__all__ = ["LiftResult", "fixed_motion_outcome", "cycle_table", "niosh_task", "LIFT_KIND", "REPLAN_STOPS"]

#: the ``kind`` of a lift result file
LIFT_KIND = "lift"
_REL = 1e-9


def fixed_motion_outcome(lift: LiftTask, durations, loads, max_cycles=None):
    """The exact :class:`~fatigue_posture.fatigue.repetition.RepetitionOutcome` of repeating one motion's loads."""
    params = {j: lift.task.joint_params(j) for j in loads}
    return repeat_cycles(durations, loads, params, lift.task.initial_state, rest_s=lift.rest_s, max_cycles=max_cycles)


#: why a re-planned run stops; only the first two are a cycles-to-failure figure
REPLAN_STOPS = ("joint failure", "no feasible lift", "max_cycles")


def _check_replanned(source: str, rp) -> None:
    """The shape of ``replanned`` and its count against its own cycle records (one InputError line)."""
    if rp is None:
        return
    try:
        records = list(rp["cycles"])
        whole = sum(1 for r in records if not r["ended_by_failure"])
        stop, n = rp["stopped_because"], rp["cycles_to_failure"]
        ok = isinstance(stop, str) and (stop in REPLAN_STOPS or stop.startswith("the re-plan"))
        counted = stop in REPLAN_STOPS[:2]
        ok = ok and (n == whole if counted else n is None) and (stop != "joint failure" or bool(records and records[-1]["ended_by_failure"]))
    except (KeyError, TypeError, AttributeError):
        ok = False
    if not ok:
        raise InputError(f"{source}: replanned: cycles_to_failure, stopped_because and the cycle records disagree")


def niosh_task(r) -> dict:
    """A lift result's governing NIOSH figures ``{"rwl_kg", "lifting_index", "at"}``: the task's, else the origin's."""
    n = r.niosh or {}
    task = n.get("task") or {}
    return {"rwl_kg": task.get("rwl_kg", n.get("rwl_kg")), "lifting_index": task.get("lifting_index", n.get("lifting_index")),
            "at": task.get("at")}


def cycle_table(outcome) -> list[dict]:
    """Per cycle: ``peak_TL`` and ``RC_end`` per joint (fractions) and the time at its end (s)."""
    return [{"cycle": r.cycle, "t_end_s": r.t_end_s, "ended_by_failure": r.ended_by_failure,
             "peak_TL": {j: c.peak_load for j, c in r.joints.items()},
             "RC_end": {j: c.rc for j, c in r.joints.items()},
             "MF_end": {j: c.state[2] for j, c in r.joints.items()}} for r in outcome.records]


@dataclass(repr=False)
class LiftResult(ResultRecord):
    """One lift predicted by optimal control and its fatigue over repetitions (SI units).

    Attributes:
        success: the motion converged, passed the 10× re-check, and its fatigue was simulated.
        message: one line (what failed, or the headline).
        inputs: the :class:`~fatigue_posture.lifting.LiftTask` as a dict.
        solver: ``status``, ``converged``, ``iterations``, ``wall_time_s``, ``objective`` (∫ Σ TL² dt, s).
        motion: the first cycle at 10 samples per interval: ``t`` (s), ``phase``, ``q``/``qd``/``qdd``/``tau`` (joint → list; m, rad, N·m
            …), ``ground_reaction`` (``fz``, ``fy`` N, ``moment`` N·m), ``zmp_z_m``, ``box_mass_kg``.
        fine_check: the independent re-check (:func:`fatigue_posture.results.motion.check_motion`).
        dynamics_residual_max: its largest torque difference against numeric Pinocchio, N·m.
        fatigue_loads: ``durations_s`` and ``loads`` (joint → TL per sub-interval) of one cycle.
        cycles_to_failure: whole cycles completed before the first joint fails (``None``: never).
        failing_joint, failing_joints: the first to fail (and ties).
        endurance_s: time of that failure from the start, rests counted (inf: never fails; NaN: none within
            the cycles simulated, or no answer).
        cycles: per cycle ``peak_TL``, ``RC_end``, ``MF_end`` per joint (up to the failure).
        fatigue: the whole exact outcome (per joint timelines, periodic states).
        replanned: the fatigue-aware re-planned lifts (``None`` unless asked).
        niosh: the revised NIOSH equation for the same lift (``rwl_kg``, ``lifting_index``, ``multipliers``).
        nodes: the collocation nodes (phase → ``s``, ``sd``, ``sdd``) of the free joints ``free_joints``.
    """

    success: bool
    message: str
    inputs: dict
    solver: dict
    motion: dict
    fine_check: dict
    dynamics_residual_max: float
    fatigue_loads: dict
    cycles_to_failure: int | None
    failing_joint: str | None
    failing_joints: list
    endurance_s: float
    cycles: list
    fatigue: dict
    replanned: dict | None
    niosh: dict
    nodes: dict
    free_joints: list
    kind: ClassVar[str] = LIFT_KIND

    @property
    def lift(self) -> LiftTask:
        return LiftTask.from_dict(self.inputs)

    def summary(self) -> str:
        forever = self.fatigue.get("holds_forever") if isinstance(self.fatigue, dict) else None
        c = f"{self.cycles_to_failure} cycles" if self.cycles_to_failure is not None else ("never" if forever else "none")
        return (f"success={self.success}, box={self.inputs.get('box_mass_kg')} kg, cycles_to_failure={c}, "
                f"failing_joint={self.failing_joint}, NIOSH LI={self.niosh.get('lifting_index', float('nan')):.2f}")

    @classmethod
    def from_json_dict(cls, data: dict, *, source: str = "result") -> LiftResult:
        """A result from its JSON dict, its fatigue re-derived from the stored loads (module docstring); InputError: one line naming
        ``source`` and what is wrong."""
        ok = isinstance(data, dict) and data.get("kind") == LIFT_KIND
        data = cls._fields_of(data if ok else None, f"{source}: not a lift result (kind must be {LIFT_KIND!r})",
                              f"{source}: a lift result needs ", sort=True)
        try:
            lift = LiftTask.from_dict(data["inputs"])
        except InputError as exc:
            raise InputError(f"{source}: inputs: {exc}") from None
        for key in ("solver", "fine_check", "fatigue_loads", "motion", "niosh", "nodes"):
            if not isinstance(data[key], dict):
                raise InputError(f"{source}: {key} must be an object")
        if not isinstance(data["success"], bool):
            raise InputError(f"{source}: success must be true or false, got {data['success']!r}")
        if not data["success"]:
            if (data["cycles_to_failure"] is not None or data["failing_joint"] is not None or data["cycles"] or data["failing_joints"]
                    or data["replanned"] is not None):
                raise InputError(f"{source}: a failed lift (success false) carries no cycles to failure and no re-planned lifts")
            return cls(**data)
        solver, check = data["solver"], data["fine_check"]
        within = all(isinstance(check.get(k), (int, float)) and check[k] <= tol for k, tol in CHECK_TOLERANCES.items())
        if solver.get("converged") is not True or check.get("passed") is not True or not within:
            raise InputError(f"{source}: success is true but the solver did not converge or the 10x re-check's numbers do not pass")
        loads = data["fatigue_loads"]
        try:
            durations = np.asarray(loads["durations_s"], float)
            per_joint = {j: np.asarray(v, float) for j, v in loads["loads"].items()}
            max_cycles = data["fatigue"].get("max_cycles") if isinstance(data["fatigue"], dict) else None
            outcome = fixed_motion_outcome(lift, durations, per_joint, max_cycles=max_cycles)
        except (KeyError, TypeError, ValueError, AttributeError, InputError) as exc:
            raise InputError(f"{source}: fatigue_loads: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        if not math.isclose(float(np.sum(durations)), sum(lift.durations), rel_tol=1e-9):
            raise InputError(f"{source}: fatigue_loads: the sub-intervals do not add up to the cycle ({lift.cycle_s:g} s)")
        joint = outcome.failing_joint if outcome.failed else None
        if outcome.cycles_to_failure != data["cycles_to_failure"] or joint != data["failing_joint"]:
            raise InputError(f"{source}: cycles_to_failure/failing_joint ({data['cycles_to_failure']}, {data['failing_joint']}) "
                             f"disagree with the stored loads ({outcome.cycles_to_failure}, {joint})")
        want = outcome.endurance_s if outcome.failed else (math.inf if outcome.holds_forever else math.nan)
        T = math.nan if data["endurance_s"] is None else data["endurance_s"]
        same = isinstance(T, (int, float)) and (math.isnan(T) and math.isnan(want) or math.isinf(T) and math.isinf(want)
                                                or math.isclose(T, want, rel_tol=_REL))
        if not same:
            raise InputError(f"{source}: endurance_s {T!r} disagrees with the stored loads ({want:.9g} s)")
        if list(data["failing_joints"]) != (list(outcome.failing_joints) if outcome.failed else []):
            raise InputError(f"{source}: failing_joints {data['failing_joints']!r} disagree with the stored loads")
        _check_replanned(source, data["replanned"])
        from .motion import check_lift_file  # pinocchio and the dynamics: only when a lift is loaded

        check_lift_file(source, data, lift)
        return cls(**{**data, "cycles": cycle_table(outcome), "fatigue": outcome.to_json_dict()})  # re-derived, never trusted
