"""Result records: numbers only, no solver state, with save/load, summaries and tables.

:class:`SolveResult` (the optimal posture and endurance of one task) and :class:`MaxLoadResult` (the heaviest box for a required time) hold
numbers only, so plots, viewers and reports take a result, never a solver. ``success`` is True only for a converged, feasible answer whose
exact re-simulation confirms it. In a notebook a result shows a summary (``repr``) or an HTML table (``_repr_html_``).

A result read from a file is not trusted: :func:`load_result` checks every key's type and range and
the file's consistency (:mod:`.checks`) before anything is drawn, with one InputError line naming the file and key.
"""

from __future__ import annotations

import html
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from ..errors import InputError
from ..io import MAX_RESULT_BYTES, check_input_file
from ..legacy import upgraded
from ..params import load_parameters
from ..task import Task, resimulate
from .base import ResultRecord, relative_difference, seconds_text, task_where
from .checks import CONVERGED_STATUSES, RESIM_REL_TOL, check_max_load, check_solve

__all__ = ["ResultRecord", "SolveResult", "MaxLoadResult", "load_result", "read_result_json", "legacy_result", "fatigue_histories",
           "RESIM_REL_TOL", "CONVERGED_STATUSES"]


@dataclass(repr=False)
class SolveResult(ResultRecord):
    """Optimal posture, torques and endurance of one task (SI units).

    Attributes:
        formulation: ``"paper"`` or ``"converged"``.
        success: the solver converged to a feasible point and the result is an answer. When False, ``message``
            says why and the numbers are the solver's last iterate, not an optimum.
        message: one line: what was found, or which constraint cannot be met.
        endurance_s: T from the optimizer, s.
        resimulated_endurance_s: min over fatigue joints of the exact endurance of the posture (``inf``: held forever), s.
        failing_joint: the fatigue joint that fails first in the re-simulation.
        failing_joints: every fatigue joint whose exact endurance is within 0.01 % of the first failure (a
            max–min optimum often equalizes several joints; the single "first" one is then a matter of 1e-7 s).
        joint_endurance_s: exact endurance of every fatigue joint, s.
        q, segment_angles_rad, torques: joint → value (m, rad), segment → absolute angle (rad), joint → N·m or N.
        target_load: fatigue joint → TL (Eq. 14).
        failure_condition: fatigue joint → RC(T) − TL(T) at the optimizer's T by the exact simulator (Table 7 analogue).
        failure_condition_optimizer: the same from the optimizer's own variables (paper formulation: B-spline values at T).
        zmp_z_m, ground_reaction, frames, com: centre of pressure (m), {"fz": N, "fy": N, "moment": N·m about x at
            the ankle}, point → {"z": m, "y": m}, the combined COM {"z": m, "y": m}.
        solver: {"status", "success", "iterations", "wall_time_s"} of the kept start; starts: the same per start, with "T".
        inputs: everything needed to rerun (task, formulation, discretization).
        spline: paper formulation: control points per joint and compartment.
        alternatives: the other distinct local optima of the global search, best first: ``{"endurance_s",
            "failing_joints", "label", "q", "segment_angles_rad"}`` each (re-simulated exactly, converged).
        search: how the global search covered the postures: ``{"method", "postures_evaluated", "grid_resolution_deg",
            "candidates_polished", "grid_best_endurance_s", ...}`` (empty for a plain multi-start).
    """

    formulation: str
    success: bool
    message: str
    endurance_s: float
    resimulated_endurance_s: float
    failing_joint: str
    failing_joints: list
    joint_endurance_s: dict
    q: dict
    segment_angles_rad: dict
    torques: dict
    target_load: dict
    failure_condition: dict
    failure_condition_optimizer: dict
    zmp_z_m: float
    ground_reaction: dict
    frames: dict
    com: dict
    solver: dict
    starts: list
    inputs: dict
    spline: dict = field(default_factory=dict)
    alternatives: list = field(default_factory=list)
    search: dict = field(default_factory=dict)

    @property
    def relative_resimulation_error(self) -> float:
        """|T − T_resim| / T_resim (inf when either is infinite)."""
        return relative_difference(self.endurance_s, self.resimulated_endurance_s)

    @property
    def task(self) -> Task:
        """The :class:`~fatigue_posture.task.Task` this result answers."""
        return Task.from_dict(self.inputs["task"])

    kind: ClassVar[str] = "hold"

    def to_dataframe(self):
        """One row per joint: angle (rad, deg), torque (N·m), and for fatigue joints TL, endurance, RC(T) − TL (needs pandas: the
        ``pandas`` extra; without it an ImportError names the install command)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError('to_dataframe needs pandas, which the base install does not include: pip install "fatigue-posture[pandas]"'
                              ' (in a source checkout: pip install -e ".[pandas]")', name="pandas") from None
        prismatic = {j.name for j in load_parameters().joints if not j.revolute}
        rows = [{"joint": j, "q": v, "q_deg": math.nan if j in prismatic else math.degrees(v), "torque": self.torques.get(j, math.nan),
                 "target_load": self.target_load.get(j, math.nan), "endurance_s": self.joint_endurance_s.get(j, math.nan),
                 "failure_condition": self.failure_condition.get(j, math.nan), "co_failing": j in self.failing_joints}
                for j, v in self.q.items()]
        return pd.DataFrame(rows).set_index("joint")

    @classmethod
    def from_json_dict(cls, data: dict, *, source: str = "result", formulations=None) -> SolveResult:
        """A result from its JSON object, checked (:func:`load_result`); ``source`` names it in messages."""
        what = f"{source}: not a fatigue-posture result"
        decoded = cls._fields_of(data, f"{what}: the JSON is not an object", f"{what}: missing keys ")
        check_solve(decoded, source, formulations)
        return cls(**decoded)

    def summary(self) -> str:
        """One line: status, endurance, failing joints and the task."""
        where = task_where(self.inputs)
        if not self.success:
            return f"{where}NO ANSWER: {self.message}"
        joints = ", ".join(self.failing_joints) or "none"
        return (f"{where}endurance {seconds_text(self.endurance_s)} (re-simulated {seconds_text(self.resimulated_endurance_s)}),"
                f" failing: {joints} ({self.formulation} formulation, {self.solver.get('status')})")

    def _repr_html_(self) -> str:
        rows = "".join(f"<tr><td>{html.escape(j)}</td><td>{math.degrees(self.q[j]):.1f}</td><td>{self.torques[j]:.1f}</td>"
                       f"<td>{tl:.3f}</td><td>{seconds_text(self.joint_endurance_s[j])}</td></tr>" for j, tl in self.target_load.items())
        return (f"<p><b>fatigue-posture</b>: {html.escape(self.summary())}</p>"
                f"<table><tr><th>joint</th><th>angle (deg)</th><th>torque (N·m)</th><th>TL</th><th>endurance</th></tr>{rows}</table>")


@dataclass(repr=False)
class MaxLoadResult(ResultRecord):
    """The heaviest box for a required endurance time (SI units).

    Attributes:
        required_endurance_s: T_req, s; wrist_z_m, wrist_y_m: the wrist, m.
        box_mass_kg: the maximum box mass, kg (the solver's last iterate when not success).
        success: converged, feasible, and the re-simulated endurance ≥ T_req.
        message: one line: the answer and what limits it, or why there is none.
        resimulated_endurance_s: exact endurance of the posture with box_mass_kg, s; joint_endurance_s: per fatigue joint.
        failing_joint: the joint that fails first in the re-simulation.
        limiting: "fatigue" (the failure margins bind) or "strength" (a torque limit binds); limiting_joints: those active.
        q, torques, target_load: the posture (m, rad), its torques (N·m), TL per fatigue joint.
        solver: {status, success, iterations, wall_time_s}.
        bisection_mass_kg: the bisection cross-check (None unless asked).
        inputs: the task (:meth:`Task.to_dict`).
        search: as :class:`SolveResult`'s, with ``grid_best_mass_kg`` instead of ``grid_best_endurance_s``.
    """

    required_endurance_s: float
    wrist_z_m: float
    wrist_y_m: float
    box_mass_kg: float
    success: bool
    message: str
    resimulated_endurance_s: float
    joint_endurance_s: dict
    failing_joint: str
    limiting: str
    limiting_joints: list
    q: dict
    torques: dict
    target_load: dict
    solver: dict
    bisection_mass_kg: float | None = None
    inputs: dict = field(default_factory=dict)
    search: dict = field(default_factory=dict)

    kind: ClassVar[str] = "max_load"

    @classmethod
    def from_json_dict(cls, data: dict, *, source: str = "result") -> MaxLoadResult:
        """An answer from its JSON object, checked (:func:`load_result`); ``source`` names it in messages."""
        what = f"{source}: not a fatigue-posture max-load result"
        decoded = cls._fields_of(data if isinstance(data, dict) and "required_endurance_s" in data else None, what,
                                 f"{what}: missing keys ")
        check_max_load(decoded, source)
        return cls(**decoded)

    def summary(self) -> str:
        where = f"T = {self.required_endurance_s:g} s, wrist ({self.wrist_z_m:g}, {self.wrist_y_m:g}) m"
        return f"{where}: {self.message}" if self.success else f"{where}: NO ANSWER: {self.message}"

    def _repr_html_(self) -> str:
        return f"<p><b>fatigue-posture</b> max load: {html.escape(self.summary())}</p>"


def read_result_json(path: str | Path) -> object:
    """The JSON value of a result file under today's names (:func:`~fatigue_posture.legacy.upgraded`: files of 0.2.0 and before
    still load), or one InputError line saying why it cannot be read."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"a result file is named by a path (str or Path), got {type(path).__name__}")
    path = Path(path)
    check_input_file(path, "result file", MAX_RESULT_BYTES)
    try:
        return upgraded(json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        raise InputError(f"result file not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"{path} is a directory, not a result file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path} is not a text (JSON) file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not JSON: {exc.msg} at line {exc.lineno}") from None
    except RecursionError:
        raise InputError(f"{path}: the JSON is nested too deeply to be a result") from None
    except OSError as exc:
        raise InputError(f"cannot read the result file {path}: {exc.strerror or exc}") from None


def legacy_result(data: object, source: str, *, formulations: object = None) -> object:
    """A result from a file without ``kind`` (written before the tag), its kind recognized from its keys. A list of objects with
    ``required_endurance_s`` is the :class:`MaxLoadResult` list of ``max-load --json``; an object with ``required_endurance_s`` one
    :class:`MaxLoadResult`; with ``"strategy"`` a :class:`~.strategy.StrategyResult`; anything else is read as a :class:`SolveResult` (and
    checked as one)."""
    if isinstance(data, list) and data and all(isinstance(d, dict) and "required_endurance_s" in d for d in data):
        return [MaxLoadResult.from_json_dict(d, source=f"{source}[{k}]") for k, d in enumerate(data)]
    if isinstance(data, dict) and "required_endurance_s" in data:
        return MaxLoadResult.from_json_dict(data, source=source)
    if isinstance(data, dict) and "strategy" in data:  # a SolveResult has no "strategy"; a bad value is named by the check
        from .strategy import StrategyResult

        return StrategyResult.from_json_dict(data, source=source)
    return SolveResult.from_json_dict(data, source=source, formulations=formulations)  # type: ignore[arg-type]


def load_result(path: str | Path, *, formulations: object = None) -> object:
    """Read a hold, max-load, strategy or lift result JSON, checked (:mod:`.checks`; one InputError line naming the file and key).
    :func:`fatigue_posture.analyses.load_result` dispatches every kind. ``formulations``: the valid formulation names (the CLI passes the
    solver's list); None accepts any name."""
    data = read_result_json(path)
    if isinstance(data, dict) and data.get("kind") == "lift":
        from .lift import LiftResult

        return LiftResult.from_json_dict(data, source=str(path))
    return legacy_result(data, str(path), formulations=formulations)


def fatigue_histories(result: SolveResult, n: int = 600, t_end: float | None = None) -> dict:
    """Exact compartment histories of every fatigue joint of a result (for plots and animations). ``n`` samples on [0, ``t_end``] (switch
    times added; default ``t_end``: the optimizer's T, s). Returns joint → :class:`fatigue_posture.fatigue.exact.Trajectory` (``t``, ``MR``,
    ``MA``, ``MF``, ``RC``), plus the constant target load under key ``(joint, "TL")``."""
    task = result.task
    t_end = result.endurance_s if t_end is None else t_end
    if not (math.isfinite(t_end) and t_end > 0):
        raise InputError(f"cannot sample histories up to t_end = {t_end} s")
    out = {}
    for joint, tl in result.target_load.items():
        out[joint] = resimulate(task, joint, tl).dense(n, t_end, continue_past_failure=True)
        out[(joint, "TL")] = tl
    return out
