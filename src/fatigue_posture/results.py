"""The result of one posture–fatigue solve, with save/load to JSON.

A :class:`SolveResult` holds numbers only (no solver state), so plots,
viewers and reports take a result, never a solver. Every result carries the
solver status; ``success`` is True only for a converged, feasible solve whose
re-simulation confirms it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable

__all__ = ["SolveResult", "load_result", "atomic_write", "atomic_write_text", "check_output_file"]

_INF = "inf"


def _encode(obj):
    """JSON cannot hold inf: write it as the string "inf"."""
    if isinstance(obj, float) and math.isinf(obj):
        return _INF if obj > 0 else "-" + _INF
    if isinstance(obj, dict):
        return {k: _encode(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_encode(v) for v in obj]
    return obj


def _decode(obj):
    if obj == _INF:
        return math.inf
    if obj == "-" + _INF:
        return -math.inf
    if isinstance(obj, dict):
        return {k: _decode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v) for v in obj]
    return obj


def check_output_file(path: str | Path, option: str = "output") -> Path:
    """Check, before any work and without creating anything, that ``path`` can be written.

    Raises:
        ValueError: one line naming ``option``: ``path`` is a directory, or
            its directory is missing or not writable.
    """
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise ValueError(f"{option} {path} is a directory; give a file name")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise ValueError(f"{option} {path}: the directory {parent} {what} (it is not created)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {path}: the directory {parent} is not writable")
    return path


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write a file through a temporary file in the same directory, then rename it to ``path``.

    ``write(tmp)`` produces the content at ``tmp`` (same suffix as ``path``).
    A reader never sees a half-written file, and a failed write leaves
    nothing behind (the temporary file is removed).

    Raises:
        ValueError: ``path`` is a directory or its directory does not exist.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"cannot write {path}: it is a directory")
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {path}: directory {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        Path(tmp).replace(path)
    finally:
        Path(tmp).unlink(missing_ok=True)  # gone after the replace; left only by a failed write
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


@dataclass
class SolveResult:
    """Optimal posture, torques and endurance of one task (SI units).

    Attributes:
        formulation: ``"paper"`` or ``"converged"``.
        success: the solver converged to a feasible point and the result is
            an answer. When False, ``message`` says why and the numbers are the
            solver's last iterate, not an optimum.
        message: one line: what was found, or which constraint cannot be met.
        endurance_time_s: T from the optimizer, s.
        resimulated_endurance_time_s: min over fatigue joints of the exact
            endurance of the returned posture (``inf`` if held forever), s.
        failing_joint: the fatigue joint that fails first in the re-simulation.
        co_failing_joints: every fatigue joint whose exact endurance is within
            0.01 % of the first failure (a max–min optimum often equalizes
            several joints; the single "first" one is then a matter of 1e-7 s).
        joint_endurance_s: exact endurance of every fatigue joint, s.
        q: joint name → value (m, rad).
        segment_angles_rad: absolute segment angles, rad.
        torques: joint name → torque (N·m) or force (N).
        target_load: fatigue joint → TL (Eq. 14).
        failure_condition: fatigue joint → RC(T) − TL(T) at the optimizer's T
            by the exact simulator (Table 7 analogue).
        failure_condition_optimizer: the same from the optimizer's own
            variables (paper formulation: B-spline values at T).
        zmp_z_m: centre of pressure, m.
        ground_reaction: {"fz": N, "fy": N, "moment": N·m about x at the ankle}.
        frames: point → {"z": m, "y": m}.
        com: combined COM {"z": m, "y": m}.
        solver: {"status", "success", "iterations", "wall_time_s"} of the kept start.
        starts: per start: {"start", "status", "success", "iterations", "wall_time_s", "T"}.
        inputs: everything needed to rerun (task, formulation, discretization).
        spline: paper formulation: control points per joint and compartment.
    """

    formulation: str
    success: bool
    message: str
    endurance_time_s: float
    resimulated_endurance_time_s: float
    failing_joint: str
    co_failing_joints: list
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

    @property
    def relative_resimulation_error(self) -> float:
        """|T − T_resim| / T_resim (inf when either is infinite)."""
        a, b = self.endurance_time_s, self.resimulated_endurance_time_s
        if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
            return math.inf
        return abs(a - b) / b

    def to_json_dict(self) -> dict:
        return _encode(asdict(self))

    def save(self, path: str | Path) -> Path:
        """Write the result as JSON (atomically: a temporary file, then rename)."""
        return atomic_write_text(path, json.dumps(self.to_json_dict(), indent=2) + "\n")

    @classmethod
    def from_json_dict(cls, data: dict) -> "SolveResult":
        if not isinstance(data, dict):
            raise ValueError("not a fatigue-posture result: the JSON is not an object")
        names = {f.name for f in fields(cls)}
        missing = names - set(data) - {"spline"}
        if missing:
            raise ValueError(f"not a fatigue-posture result: missing keys {', '.join(sorted(missing))}")
        result = cls(**{k: _decode(v) for k, v in data.items() if k in names})
        try:
            float(result.endurance_time_s), float(result.resimulated_endurance_time_s)
            {str(k): float(v) for k, v in result.q.items()}
            {str(k): float(v) for k, v in result.target_load.items()}
            result.inputs["task"]["box_mass"]
        except (TypeError, ValueError, KeyError, AttributeError) as exc:
            raise ValueError(f"not a valid fatigue-posture result: bad or missing value ({exc!r})") from None
        return result


def load_result(path: str | Path) -> SolveResult:
    """Read a result JSON written by :meth:`SolveResult.save`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"result file not found: {path}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not JSON: {exc.msg} at line {exc.lineno}") from None
    return SolveResult.from_json_dict(data)
