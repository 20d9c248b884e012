"""The base of every result record: a ``kind`` tag, plain data, JSON, save and a one-line summary.

A result type is a dataclass of numbers on this base; its file is ``{"kind": <kind>, <fields>}``. :func:`fatigue_posture.load_result` reads
``kind`` and hands the object to that type's ``from_json_dict``, which re-checks it (nothing in a file is trusted). Files written before the
tag still load (the kind is then recognized from their keys).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any, ClassVar

from ..errors import InputError
from ..io import decode_json, encode_json, write_json

__all__ = ["ResultRecord", "seconds_text", "task_where", "relative_difference"]


def seconds_text(t: float, digits: int = 2, forever: str = "held forever") -> str:
    """A duration for people: ``"52.30 s"``, or ``forever`` when it is infinite (``digits`` decimals)."""
    return f"{t:.{digits}f} s" if math.isfinite(t) else forever


def task_where(inputs) -> str:
    """``"box 5 kg at wrist (0.4, 1.1) m; "`` from a result's ``inputs["task"]``, or ``""`` without one."""
    task = inputs.get("task", {}) if isinstance(inputs, dict) else {}
    if isinstance(task, dict) and "box_mass_kg" in task:
        return f"box {task['box_mass_kg']:g} kg at wrist ({task['wrist_z_m']:g}, {task['wrist_y_m']:g}) m; "
    return ""


def relative_difference(a: float, b: float) -> float:
    """|a − b| / b (inf when either is infinite or b is 0)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.inf
    return abs(a - b) / b


class ResultRecord:
    """A result record: subclasses are dataclasses (``repr=False``) and set ``kind`` and :meth:`summary`.

    Attributes:
        kind: the analysis that wrote it (``"hold"``, ``"max_load"``, ``"strategy"``, ``"schedule"``,
            ``"lift"``, …): the first key of its file and the key of the analysis registry.
    """

    kind: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain data, ``kind`` first (``inf`` kept as a float; :meth:`to_json_dict` encodes it for JSON)."""
        return {"kind": self.kind, **asdict(self)}  # type: ignore[call-overload]

    def to_json_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` with non-finite numbers encoded for JSON (``"inf"``, ``"nan"``)."""
        return encode_json(self.to_dict())

    def save(self, path: str | Path) -> Path:
        """Write the result as JSON, atomically (a temporary file, then rename); returns the path."""
        return write_json(path, self.to_dict())

    def summary(self) -> str:
        """One line: whether it is an answer, and the answer."""
        return type(self).__name__

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.summary()})"

    @classmethod
    def _fields_of(cls, data: object, refuse: str, missing: str, *, sort: bool = False) -> dict[str, Any]:
        """The fields of a JSON object, decoded (``"inf"`` → inf); every field without a default must be there (InputError: ``refuse``
        when ``data`` is not an object; ``missing`` followed by the absent keys)."""
        if not isinstance(data, dict):
            raise InputError(refuse)
        names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
        needed = [f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING]  # type: ignore[arg-type]
        absent = [n for n in needed if n not in data]
        if absent:
            raise InputError(missing + ", ".join(sorted(absent) if sort else absent))
        return {k: decode_json(data[k]) for k in names if k in data}
