"""What the page draws of an answer: the side view, the fatigue curves, the headline, the 3D scene.

:func:`view_of` turns a :class:`~.engine.Computed` into plain JSON for the
page: the 2D scene of the posture shown (:func:`fatigue_posture.views.scene.scene_of`:
the same description the posture figure and the 3D viewer draw), the fatigue
curves (exact: the hold's compartments, a switching strategy's phases, a
work–rest timeline, or a lift's RC at the end of every cycle), the endurance,
the failing joints, the global search's alternatives, the cycles to failure
and the NIOSH index. An answer without ``success`` gets no scene and no
curves: the page shows its message, never its numbers.

The posture shown: the hold's optimum; a strategy's first phase; a
schedule's first hold; a lift's first sample (at the pick). Coordinates are
the sagittal plane (z forward, y up), m.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from .engine import Computed

__all__ = ["view_of", "scene_result_of", "meshcat_commands", "headline", "scene_dict"]

#: samples of a curve (per phase for strategies and schedules)
CURVE_SAMPLES = 120
PHASE_SAMPLES = 10
#: cycles of a work–rest timeline drawn at most
CURVE_CYCLES = 40


def _num(v):
    return v if isinstance(v, (int, float)) and math.isfinite(v) else ("inf" if v == math.inf else None)


def _pair(p) -> list[float]:
    return [float(p[0]), float(p[1])]


def scene_dict(scene) -> dict:
    """A :class:`~fatigue_posture.views.scene.Scene` as JSON (m)."""
    return {
        "points": {k: _pair(v) for k, v in scene.points.items()},
        "segments": [list(s) for s in scene.segments],
        "head": {"center": _pair(scene.head_center), "radius": float(scene.head_radius)},
        "box": [_pair(c) for c in scene.box_corners],
        "support": [float(scene.support[0]), float(scene.support[1])],
        "zmp_z": float(scene.zmp_z),
        "com": _pair(scene.com),
        "wrist_target": _pair(scene.wrist_target) if scene.wrist_target is not None else None,
        "box_mass_kg": scene.box_mass,
        "joints": [{"name": j.name, "point": _pair(j.point), "target_load": float(j.target_load), "fails": bool(j.fails)}
                   for j in scene.joints],
    }


def scene_result_of(c: Computed):
    """The posture shown, as a :class:`~fatigue_posture.results.SolveResult` (None without an answer or posture)."""
    if not c.success or c.kind in ("max_load", "simulate"):
        return None
    if c.kind == "hold":
        return c.result
    if c.kind == "switching":
        from ..views.strategy_plots import phase_scene_result

        return phase_scene_result(c.result, 0, c.urdf)
    if c.kind == "workrest":
        from ..views.schedule_viewer import hold_scene_result

        return hold_scene_result(c.result, 0, c.urdf)
    from ..views.lift_viewer import pick_scene_result

    return pick_scene_result(c.result, c.urdf, first_cycle_loads=True)


def _horizon(result) -> float:
    T = float(result.endurance_time_s)
    if math.isfinite(T) and T > 0:
        return T
    finite = [t for t in result.joint_endurance_s.values() if math.isfinite(t) and t > 0]
    return 1.1 * max(finite) if finite else 600.0


def _series(t, h, tl) -> dict:
    return {"t": [round(float(x), 6) for x in t], "RC": [round(float(x), 6) for x in h["RC"]],
            "MF": [round(float(x), 6) for x in h["MF"]], "MA": [round(float(x), 6) for x in h["MA"]], "TL": tl}


def curves_of(c: Computed) -> dict | None:
    """The fatigue curves of an answer (module docstring); None without one."""
    if not c.success or c.kind in ("max_load", "simulate"):
        return None
    r = c.result
    if c.kind == "hold":
        from ..results import fatigue_histories

        T = _horizon(r)
        hist = fatigue_histories(r, n=CURVE_SAMPLES, t_end=T)
        joints = {j: _series(hist[j].t, {"RC": hist[j].RC, "MF": hist[j].MF, "MA": hist[j].MA}, float(r.target_load[j]))
                  for j in r.target_load}
        return {"x": "t", "t_end_s": T, "joints": joints}
    if c.kind == "switching":
        from ..views.strategy_plots import strategy_histories

        hist = strategy_histories(r, n_per_phase=PHASE_SAMPLES)
        joints = {j: _series(h["t"], h, [round(float(x), 6) for x in h["TL"]]) for j, h in hist.items()}
        return {"x": "t", "t_end_s": float(r.endurance_time_s), "joints": joints}
    if c.kind == "workrest":
        from ..fatigue.timeline import sample_timeline
        from ..schedules import Schedule
        from ..views.timeline_plots import joint_phases, shown_cycles

        n = min(shown_cycles(r)[0], CURVE_CYCLES)
        task = r.task
        joints = {}
        for j in r.joints:
            t, MR, MA, MF, TL, _ = sample_timeline(joint_phases(r, j), task.joint_params(j), tuple(task.initial_state), n, PHASE_SAMPLES)
            joints[j] = _series(t, {"RC": 1.0 - np.asarray(MF), "MF": MF, "MA": MA}, [round(float(x), 6) for x in TL])
        return {"x": "t", "t_end_s": n * Schedule.from_dict(r.schedule).cycle_s, "joints": joints}
    # lift: RC at the end of every cycle
    cycles = r.cycles
    names = list(cycles[0]["RC_end"]) if cycles else []
    joints = {j: {"cycle": [int(k["cycle"]) for k in cycles], "RC": [round(float(k["RC_end"][j]), 6) for k in cycles],
                  "TL": [round(float(k["peak_TL"][j]), 6) for k in cycles]} for j in names}
    return {"x": "cycle", "cycles": len(cycles), "joints": joints}


def _failing(r) -> list[str]:
    co = list(getattr(r, "co_failing_joints", None) or getattr(r, "failing_joints", None) or [])
    first = getattr(r, "failing_joint", None)
    return ([first] if first else []) + [j for j in co if j != first]


def headline(c: Computed) -> str:
    """One line: the answer's endurance and failing joints (or the reason there is none)."""
    r = c.result
    if c.kind == "simulate":
        T = r["endurance_time_s"]
        return f"{r['joint']}: endurance {T:.2f} s at TL {r['target_load']:g}" if math.isfinite(T) else f"{r['joint']}: held forever"
    if not c.success:
        return f"no answer: {r.message}"
    if c.kind == "max_load":
        return r.message
    T = float(r.endurance_time_s)
    T_txt = f"{T:.2f} s" if math.isfinite(T) else ("never fails" if T == math.inf else "no failure within the cycles simulated")
    fail = ", ".join(_failing(r)) or "none"
    if c.kind in ("workrest", "lift"):
        n = getattr(r, "cycles_to_failure", None) if c.kind == "lift" else r.cycles_completed
        cyc = "" if n is None else f"{n} cycles, "
        return f"{cyc}endurance {T_txt}, failing: {fail}"
    return f"endurance {T_txt}, failing: {fail}"


def view_of(c: Computed) -> dict:
    """The page's JSON of an answer (module docstring)."""
    r = c.result
    view = {"scene": None, "curves": None, "endurance_s": None, "failing_joints": [], "alternatives": [],
            "cycles_to_failure": None, "niosh": None}
    if not c.success or c.kind in ("max_load", "simulate"):
        return view
    sr = scene_result_of(c)
    if sr is not None:
        from ..views.scene import scene_of

        view["scene"] = scene_dict(scene_of(sr))
    view["curves"] = curves_of(c)
    view["endurance_s"] = _num(float(r.endurance_time_s))
    view["failing_joints"] = _failing(r)
    view["alternatives"] = [
        {"label": a.get("label") or a.get("from") or f"alternative {k + 1}", "endurance_time_s": _num(float(a["endurance_time_s"])),
         "failing_joints": list(a.get("failing_joints", []))}
        for k, a in enumerate(getattr(r, "alternatives", None) or [])]
    if c.kind == "workrest":
        view["cycles_to_failure"] = r.cycles_completed if r.failure_cycle is not None else ("inf" if r.holds_forever else None)
    if c.kind == "lift":
        view["cycles_to_failure"] = r.cycles_to_failure if r.cycles_to_failure is not None else "inf"
        n = r.niosh or {}
        task = n.get("task") or {}
        view["niosh"] = {"rwl_kg": _num(task.get("rwl_kg", n.get("rwl_kg"))), "lifting_index": _num(task.get("lifting_index", n.get("lifting_index"))),
                         "at": task.get("at")}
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
