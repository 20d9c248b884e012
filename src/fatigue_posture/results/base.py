"""The base of every result record: a ``kind`` tag, plain data, JSON, save and a one-line summary.

Every result type (:class:`~fatigue_posture.results.SolveResult`, ``MaxLoadResult``,
``StrategyResult``, ``ScheduleResult``, ``LiftResult`` and those of new analyses)
is a dataclass of numbers on this base. Its file is ``{"kind": <kind>, <fields>}``;
:func:`fatigue_posture.load_result` reads ``kind`` and hands the object to that
type's :meth:`ResultRecord.from_json_dict`, which re-checks it (nothing in a file is
trusted). Files written before the tag existed still load (the kind is then
recognized from their keys).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any, ClassVar

from ..io import encode_json, write_json

__all__ = ["ResultRecord", "seconds_text"]


def seconds_text(t: float, digits: int = 2, forever: str = "held forever") -> str:
    """A duration for people: ``"52.30 s"``, or ``forever`` when it is infinite (``digits`` decimals)."""
    return f"{t:.{digits}f} s" if math.isfinite(t) else forever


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
