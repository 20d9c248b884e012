"""The switching strategy: postures held in turn, each for its own time, the last until failure (``solve --strategy switching``).

Request: :class:`StrategyRequest` (the hold's fields and ``phases``, ``transition_s``); run: :func:`run`; result:
:class:`~fatigue_posture.results.strategy.StrategyResult` (kind ``"strategy"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..fields import Num
from ..limits import MAX_PHASES, MAX_TRANSITION_S
from .base import Analysis, Progress, declare, register
from .hold import HoldRequest, solve

__all__ = ["StrategyRequest", "run", "ANALYSIS"]


@dataclass(frozen=True)
class StrategyRequest(HoldRequest):
    """``phases`` postures held in turn (converged formulation, global search)."""

    phases: int = declare(Num("", ge=1, le=MAX_PHASES, integer=True), 2, "postures held in turn")
    transition_s: float = declare(Num("s", ge=0.0, le=MAX_TRANSITION_S), 0.0, "duration of every switch, s (0: instantaneous)")


def run(request: StrategyRequest, session: Any = None, progress: Progress | None = None) -> Any:
    """The switching strategy of ``request`` (its single-posture optimum first: the reference and the start)."""
    return solve(**request.solve_kwargs(), strategy="switching", progress=progress)


ANALYSIS = register(Analysis("strategy", StrategyRequest, run, "fatigue_posture.results.strategy:StrategyResult",
                             "postures held in turn: longer than one (solve --strategy switching)",
                             command="solve", cli_handler="hold:cmd_solve", api_name="solve", route="solve"))

