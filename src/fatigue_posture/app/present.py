"""What the page draws of an answer: the side view, the fatigue curves, the headline, the 3D scene.

:func:`view_of` turns a :class:`~.engine.Computed` into plain JSON: the 2D scene of the posture shown
(:func:`fatigue_posture.views.scene.scene_of`, as the posture figure and the 3D viewer draw it; the hold's optimum, a strategy's first
phase, a schedule's first hold, a lift's pick), the exact fatigue curves (a lift's: RC at the end of every cycle), the endurance, the
failing joints, the search's alternatives, the cycles to failure and the NIOSH index. An answer without ``success`` gets no scene and no
curves: the page shows its message, never its numbers. Coordinates are the sagittal plane (z forward, y up), m.
"""

from __future__ import annotations

import base64
import importlib
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..results.lift import niosh_task
from .engine import Computed

if TYPE_CHECKING:
    from ..results import SolveResult
    from ..views.scene import Scene

__all__ = ["view_of", "drawn", "scene_result_of", "meshcat_commands", "headline", "scene_dict", "failing_of", "Presenter",
           "PRESENTERS"]

#: samples of a curve (per phase for strategies and schedules)
CURVE_SAMPLES = 120
PHASE_SAMPLES = 10
#: cycles of a work–rest timeline drawn at most
CURVE_CYCLES = 40


def _num(v: Any) -> Any:
    """A finite number as is, infinity as ``"inf"``, anything else None."""
    return v if isinstance(v, (int, float)) and math.isfinite(v) else ("inf" if v == math.inf else None)


def _pair(p: Any) -> list[float]:
    return [float(p[0]), float(p[1])]


def _rounded(xs: Any) -> list[float]:
    """A curve's values, 6 decimals."""
    return [round(float(x), 6) for x in xs]


def scene_dict(scene: Scene) -> dict:
    """A :class:`~fatigue_posture.views.scene.Scene` as JSON (m)."""
    return {"points": {k: _pair(v) for k, v in scene.points.items()}, "segments": [list(s) for s in scene.segments],
            "head": {"center": _pair(scene.head_center), "radius": float(scene.head_radius)}, "box": [_pair(c) for c in scene.box_corners],
            "support": _pair(scene.support), "zmp_z": float(scene.zmp_z), "com": _pair(scene.com),
            "wrist_target": _pair(scene.wrist_target) if scene.wrist_target is not None else None, "box_mass_kg": scene.box_mass_kg,
            "joints": [{"name": j.name, "point": _pair(j.point), "target_load": float(j.target_load), "fails": bool(j.fails)}
                       for j in scene.joints]}


# ------------------------------------------------------------------ per kind: the posture shown
def _viewed(module: str, name: str, *args: Any, **kw: Any) -> Callable[[Computed], SolveResult]:
    """The posture shown: ``fatigue_posture.views.<module>.<name>(result, *args, urdf, **kw)`` (imported when drawn)."""
    def scene(c: Computed) -> SolveResult:
        return getattr(importlib.import_module(f"..views.{module}", __package__), name)(c.result, *args, c.urdf, **kw)
    return scene


# ------------------------------------------------------------------ per kind: the fatigue curves
def _horizon(result: Any) -> float:
    T = float(result.endurance_s)
    if math.isfinite(T) and T > 0:
        return T
    finite = [t for t in result.joint_endurance_s.values() if math.isfinite(t) and t > 0]
    return 1.1 * max(finite) if finite else 600.0


def _series(t: Any, h: Any, tl: Any) -> dict:
    return {"t": _rounded(t), "RC": _rounded(h["RC"]), "MF": _rounded(h["MF"]), "MA": _rounded(h["MA"]), "TL": tl}


def _hold_curves(r: Any) -> dict:
    from ..results import fatigue_histories

    T = _horizon(r)
    hist = fatigue_histories(r, n=CURVE_SAMPLES, t_end=T)
    joints = {j: _series(hist[j].t, {"RC": hist[j].RC, "MF": hist[j].MF, "MA": hist[j].MA}, float(r.target_load[j])) for j in r.target_load}
    return {"x": "t", "t_end_s": T, "joints": joints}


def _switching_curves(r: Any) -> dict:
    from ..views.strategy_plots import strategy_histories

    hist = strategy_histories(r, n_per_phase=PHASE_SAMPLES)
    joints = {j: _series(h["t"], h, _rounded(h["TL"])) for j, h in hist.items()}
    return {"x": "t", "t_end_s": float(r.endurance_s), "joints": joints}


def _workrest_curves(r: Any) -> dict:
    from ..fatigue.timeline import sample_timeline
    from ..schedules import Schedule
    from ..views.timeline_plots import joint_phases, shown_cycles

    n = min(shown_cycles(r)[0], CURVE_CYCLES)
    task = r.task
    joints = {}
    for j in r.joints:
        t, MR, MA, MF, TL, _ = sample_timeline(joint_phases(r, j), task.joint_params(j), tuple(task.initial_state), n, PHASE_SAMPLES)
        joints[j] = _series(t, {"RC": 1.0 - np.asarray(MF), "MF": MF, "MA": MA}, _rounded(TL))
    return {"x": "t", "t_end_s": n * Schedule.from_dict(r.schedule).cycle_s, "joints": joints}


def _lift_curves(r: Any) -> dict:
    """RC at the end of every cycle."""
    cycles = r.cycles
    names = list(cycles[0]["RC_end"]) if cycles else []
    joints = {j: {"cycle": [int(k["cycle"]) for k in cycles], "RC": _rounded(k["RC_end"][j] for k in cycles),
                  "TL": _rounded(k["peak_TL"][j] for k in cycles)} for j in names}
    return {"x": "cycle", "cycles": len(cycles), "joints": joints}


# ------------------------------------------------------------------ per kind: the counts and the lift's NIOSH
def _workrest_view(r: Any) -> dict:
    """The cycles to failure when the body fails within the schedule; ``"inf"`` when it holds forever; else None with the cycles
    held and the cycle it would fail in were the schedule repeated (a fixed number of cycles, all held: no failure to count)."""
    failed = bool(r.failing_joint)
    return {"cycles_to_failure": r.cycles_completed if failed else ("inf" if r.holds_forever else None), "cycles_completed": r.cycles_completed,
            "would_fail_in_cycle": None if failed or r.holds_forever else r.failure_cycle}


def _lift_view(r: Any) -> dict:
    niosh = niosh_task(r)
    return {"cycles_to_failure": r.cycles_to_failure if r.cycles_to_failure is not None else "inf",
            "niosh": {**niosh, "rwl_kg": _num(niosh["rwl_kg"]), "lifting_index": _num(niosh["lifting_index"])}}


def _simulate_headline(c: Computed) -> str:
    r = c.result
    T = r["endurance_s"]
    return f"{r['joint']}: endurance {T:.2f} s at TL {r['target_load']:g}" if math.isfinite(T) else f"{r['joint']}: held forever"


class Presenter(NamedTuple):
    """How the page draws an answer of one kind; a kind without a ``scene`` is not drawn (its headline: its message)."""

    scene: Callable[[Computed], SolveResult] | None = None  # the posture shown
    curves: Callable[[Any], dict] | None = None  # the fatigue curves of the result
    cycles: Callable[[Any], int | None] | None = None  # the headline's count of cycles
    view: Callable[[Any], dict] | None = None  # the view's keys of its own
    headline: Callable[[Computed], str] | None = None  # the headline, answer or not


#: kind of :class:`~.engine.Computed` → how it is drawn
PRESENTERS: dict[str, Presenter] = {
    "hold": Presenter(lambda c: c.result, _hold_curves),
    "switching": Presenter(_viewed("strategy_plots", "phase_scene_result", 0), _switching_curves),
    "workrest": Presenter(_viewed("schedule_viewer", "hold_scene_result", 0), _workrest_curves, lambda r: r.cycles_completed,
                          _workrest_view),
    "lift": Presenter(_viewed("lift_viewer", "pick_scene_result", first_cycle_loads=True), _lift_curves,
                      lambda r: getattr(r, "cycles_to_failure", None), _lift_view),
    "max_load": Presenter(),
    "simulate": Presenter(headline=_simulate_headline),
}


def scene_result_of(c: Computed) -> SolveResult | None:
    """The posture shown, as a :class:`~fatigue_posture.results.SolveResult` (None without an answer or posture)."""
    scene = PRESENTERS[c.kind].scene
    return scene(c) if c.success and scene is not None else None


def failing_of(r: Any) -> list[str]:
    """The joints failing together at the endurance time, the first first (alone when none is recorded with it)."""
    co = list(getattr(r, "failing_joints", None) or [])
    first = getattr(r, "failing_joint", None)
    return ([first] if first else []) + [j for j in co if j != first]


def drawn(c: Computed) -> dict:
    """What the page draws of an answer: ``{"headline": one line, "view": :func:`view_of`}`` (made in the quick pool's worker)."""
    return {"headline": headline(c), "view": view_of(c)}


def headline(c: Computed) -> str:
    """One line: the answer's endurance and failing joints (or the reason there is none)."""
    r, p = c.result, PRESENTERS[c.kind]
    if p.headline is not None:
        return p.headline(c)
    if not c.success:
        return f"no answer: {r.message}"
    if p.scene is None:
        return r.message
    T = float(r.endurance_s)
    T_txt = f"{T:.2f} s" if math.isfinite(T) else ("never fails" if T == math.inf else "no failure within the cycles simulated")
    n = p.cycles(r) if p.cycles is not None else None
    cyc = "" if n is None else f"{n} cycles, "
    return f"{cyc}endurance {T_txt}, failing: {', '.join(failing_of(r)) or 'none'}"


def view_of(c: Computed) -> dict:
    """The page's JSON of an answer (module docstring)."""
    view: dict[str, Any] = {"scene": None, "curves": None, "endurance_s": None, "failing_joints": [], "alternatives": [],
                            "cycles_to_failure": None, "niosh": None}
    shown = scene_result_of(c)
    if shown is None:
        return view
    from ..views.scene import scene_of

    r, p = c.result, PRESENTERS[c.kind]
    view["scene"] = scene_dict(scene_of(shown))
    view["curves"] = p.curves(r) if p.curves is not None else None
    view["endurance_s"] = _num(float(r.endurance_s))
    view["failing_joints"] = failing_of(r)
    view["alternatives"] = [
        {"label": a.get("label") or a.get("from") or f"alternative {k + 1}", "endurance_s": _num(float(a["endurance_s"])),
         "failing_joints": list(a.get("failing_joints", []))}
        for k, a in enumerate(getattr(r, "alternatives", None) or [])]
    if p.view is not None:
        view.update(p.view(r))
    return view


def meshcat_commands(c: Computed) -> list[str]:
    """The meshcat commands (base64 msgpack, in order) of the posture shown, without animation; [] without one."""
    sr = scene_result_of(c)
    if sr is None:
        return []
    import meshcat.visualizer as mv

    from ..views.offline_page import SceneRecorder
    from ..views.viewer import build_scene

    rec = SceneRecorder()
    build_scene(mv.Visualizer(window=rec), sr, urdf=c.urdf, animate=False)
    return [base64.b64encode(b).decode("ascii") for b in rec.commands()]
