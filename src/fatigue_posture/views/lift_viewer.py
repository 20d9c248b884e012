"""A repetitive lift as one self-contained offline Meshcat page, animating its first cycle in real time.

The scene (:func:`~.viewer.build_scene`) at the first sample of the motion; the URDF's box on the wrist link is
hidden and a level box :data:`BOX_NODE` of the task's ``box_size_m`` (depth, height) and the parameter file's width is drawn instead. One
key frame per motion sample, at its own time:

* the body's visuals from Pinocchio's forward kinematics of ``motion["q"]``;
* the box: centred at the wrist during the carry, left where the carry ended (the place) during the return;
* the joint spheres follow their joints, coloured by the sample's target load (green 0 → red 1, the strength);
* the ZMP and the ground reaction follow the dynamic ZMP (``motion["zmp_z_m"]``), the centre of mass the posture.

With ``replanned`` (the default) each re-planned lift with postures (``result.replanned["plans"]``) is appended as one more cycle: its
coarse postures (the free joints ``result.free_joints``, the feet kept fixed by :class:`~fatigue_posture.body.feet_fixed.FeetFixed`) at
their collocation times, the sphere colours and the ZMP from the statics of each posture (no rates are stored). A clock gives the segment,
the time in the cycle and the phase."""

from __future__ import annotations

import html as _html
import json
from pathlib import Path

import numpy as np

from ..results.motion import lift_feet
from ..errors import InputError
from ..fatigue.three_compartment import target_load
from ..results import SolveResult
from ..results.lift import LiftResult
from .lift_plots import carry_end_s, check_lift, fatigue_joints, lift_headline, motion_target_loads
from .offline_page import (SEGMENT_AT_D, PostureTracks, SceneRecorder, clock_script, failure_badge,
                           joint_name, legend_table, recorded_scene, viewer_page, write_page)
from .scene import model_and_statics, posture_result
from .viewer import ROOT, Track, fatigue_fraction_color, play

__all__ = ["lift_html", "write_lift_html", "lift_keyframes", "plan_times", "pick_scene_result", "BOX_NODE"]

#: the level box carried, under the scene's root (URDF coordinates)
BOX_NODE = "lift_box"


def plan_times(n: int, intervals: int, duration_s: float) -> np.ndarray:
    """Times (s from the phase start) of a plan's ``n`` stored postures: every ``stride``-th of ``intervals + 1`` nodes. The re-planning
    keeps each phase's nodes ``0, stride, 2 stride, …``; the stride is recovered from ``n``."""
    if n < 1:
        return np.zeros(0)
    stride = intervals // (n - 1) if n > 1 else 1
    return np.arange(n) * stride * float(duration_s) / int(intervals)


def lift_keyframes(result: LiftResult, *, urdf: str | Path | None = None, replanned: bool = True) -> dict:
    """The animation's plan (module docstring).
    Returns: ``{"segments": [{"label", "cycle", "carry_s", "display_start_s", "display_end_s"}], "keys": [{"display_s", "t_s" (in its
    cycle), "segment", "phase", "q" (configuration order, m and rad), "box_mass_kg", "zmp_z_m" (dynamic, or None for a re-planned posture),
    "tl" ({joint: TL}, or None)}], "display_s"}``."""
    m = check_lift(result)
    model, _ = model_and_statics(urdf)
    names = model.joint_names
    missing = [n for n in names if n not in m["q"]]
    if missing:
        raise InputError(f"the lift's motion has no {', '.join(missing)}: not a motion of this model")
    Q = np.array([m["q"][n] for n in names], float).T
    tl = motion_target_loads(result, urdf)
    t, tc = np.asarray(m["t"], float), carry_end_s(result)
    keys = [{"display_s": float(t[k]), "t_s": float(t[k]), "segment": 0, "phase": m["phase"][k], "q": Q[k],
             "box_mass_kg": float(m["box_mass_kg"][k]), "zmp_z_m": float(m["zmp_z_m"][k]),
             "tl": {j: float(v[k]) for j, v in tl.items()}} for k in range(len(t))]
    segments = [{"label": "first cycle (the motion as sampled)", "cycle": 1, "carry_s": tc,
                 "display_start_s": float(t[0]), "display_end_s": float(t[-1])}]
    plans = [p for p in ((result.replanned or {}).get("plans") or []) if p.get("postures")] if replanned else []
    if plans:
        feet = lift_feet(model)
        if list(feet.free) != list(result.free_joints):
            raise InputError(f"the re-planned postures are of {result.free_joints}, this model frees {list(feet.free)}")
        i = result.inputs
        carry, back = i["carry_fraction"] * i["cycle_s"], i["cycle_s"] - i["carry_fraction"] * i["cycle_s"]
        start = float(t[-1])
        for plan in plans:
            seg = len(segments)
            for ph, t0, d in (("carry", 0.0, carry), ("return", carry, back)):
                S = np.asarray(plan["postures"][ph], float)
                for s, tk in zip(S, t0 + plan_times(len(S), int(i["intervals"]), d)):
                    keys.append({"display_s": start + float(tk), "t_s": float(tk), "segment": seg, "phase": ph,
                                 "q": feet.evaluate(s, 0 * s, 0 * s)[0], "zmp_z_m": None, "tl": None,
                                 "box_mass_kg": float(i["box_mass_kg"]) if ph == "carry" else 0.0})
            segments.append({"label": f"re-planned for cycle {plan['cycle']} (coarse postures)", "cycle": int(plan["cycle"]),
                             "carry_s": carry, "display_start_s": start, "display_end_s": start + carry + back})
            start += carry + back
    return {"segments": segments, "keys": keys, "display_s": keys[-1]["display_s"]}


def pick_scene_result(result: LiftResult, urdf: str | Path | None = None, *, first_cycle_loads: bool = False) -> SolveResult:
    """The lift's first sample (at the pick) as a :class:`~fatigue_posture.results.SolveResult`, for the scene (not an answer).
    ``first_cycle_loads`` gives the joints the first cycle's peak target loads and marks the failing joints (default: every load 0, nothing
    failing; the animation colours the joints itself)."""
    m = check_lift(result)
    model, _ = model_and_statics(urdf)
    box_mass_kg, task = float(m["box_mass_kg"][0]), dict(result.inputs["task"])
    (task["wrist_z_m"], task["wrist_y_m"]), task["box_mass_kg"] = result.inputs["pick_m"], box_mass_kg
    if first_cycle_loads:
        loads = {j: float(v) for j, v in result.cycles[0]["peak_TL"].items()} if result.cycles else {}
        first = result.failing_joint or ""
        failing = sorted(set(result.failing_joints or ([first] if first else [])))
    else:
        loads, first, failing = {j: 0.0 for j in fatigue_joints(result)}, "", []
    return posture_result(np.array([float(m["q"][n][0]) for n in model.joint_names]), box_mass_kg, task, urdf=urdf, formulation="lift",
                          message="the first sample of a lift (at the pick)", target_load=loads, failing_joint=first,
                          failing_joints=failing)


def _keys(vis, rec: SceneRecorder, result: LiftResult, plan: dict, urdf) -> list[tuple[float, list[Track]]]:
    """Key frames of the body's visuals, the box, the joint spheres, the ZMP, ground reaction and COM (module docstring)."""
    import meshcat.geometry as mg

    model, statics = model_and_statics(urdf)
    wrist, k0 = model.frame_ids[model.wrist_frame], plan["keys"][0]
    st0 = statics.evaluate(k0["q"], k0["box_mass_kg"])
    tracks = PostureTracks(rec, urdf, fatigue_joints(result), st0, skip=[wrist])
    for o in tracks.geom.geometryObjects:  # the URDF's box: the box node (carried, then left at the place) replaces it
        if o.parentFrame == wrist:
            vis[f"{ROOT}/body/visuals/{o.name}"].set_property("visible", False)
    depth, height = (float(v) for v in result.inputs["task"]["box_size_m"])
    size = [max(model.params.task.box_width, 1e-3), max(height, 1e-3), max(depth, 1e-3)]
    vis[f"{ROOT}/{BOX_NODE}"].set_object(mg.Box(size), mg.MeshLambertMaterial(color=0xA0703C, opacity=0.9))
    start = np.eye(4)
    start[1:3, 3] = st0.frames[model.wrist_frame]["y"], st0.frames[model.wrist_frame]["z"]
    vis[f"{ROOT}/{BOX_NODE}"].set_transform(start)
    limits = {j: (model.params.joint(j).torque_lower, model.params.joint(j).torque_upper) for j in tracks.joints}
    keys, place = [], None
    for key in plan["keys"]:
        st = statics.evaluate(key["q"], key["box_mass_kg"])
        tl = key["tl"] or {j: float(target_load(st.torques[j], *limits[j])) for j in limits}
        if key["phase"] == "carry" or place is None:
            place = [0.0, st.frames[model.wrist_frame]["y"], st.frames[model.wrist_frame]["z"]]
        colors = [(f"{ROOT}/markers/{j}/<object>", "material.color", "color", fatigue_fraction_color(tl[j])) for j in limits]
        box = (f"{ROOT}/{BOX_NODE}", "position", "vector3", list(place))
        keys.append((key["display_s"], [box, *tracks(key["q"], st, key["zmp_z_m"]), *colors]))
    return keys


def _caption(result: LiftResult, plan: dict) -> str:
    status = "" if result.success else f"{failure_badge('NOT AN ANSWER')}: {_html.escape(result.message)}<br>"
    c = result.cycles_to_failure
    outcome = (f"{c} whole cycles before the {_html.escape(str(result.failing_joint))} fails (motion held fixed)" if c is not None
               else _html.escape(result.message) if result.success else "no fatigue over cycles")
    more = len(plan["segments"]) - 1
    re = f", then {more} re-planned lift{'s' if more > 1 else ''} (coarse postures, statics)" if more else ""
    return (f"{status}<b>Lift</b>: {_html.escape(lift_headline(result))}; {outcome}.<br>"
            f"<span class=\"fp-small\">The first cycle in real time ({plan['segments'][0]['display_end_s']:.1f} s){re}. "
            "The box is carried at the wrist and left at the place for the return. Spheres: target load TL of the "
            "sample, green 0 &rarr; red 1 (the strength). Red: ZMP and ground reaction, black: centre of mass.</span><br>")


def _legend(result: LiftResult, plan: dict) -> str:
    first = [k for k in plan["keys"] if k["segment"] == 0]
    last = result.cycles[-1]["RC_end"] if result.cycles else {}
    rows = []
    for j in fatigue_joints(result):
        peak = max(k["tl"][j] for k in first)
        fails = result.cycles_to_failure is not None and j in (result.failing_joints or [])
        rows.append((peak, joint_name(j, fails), (f"{peak:.2f}", f"{last[j]:.3f}" if j in last else "&ndash;")))
    n = result.cycles[-1]["cycle"] if result.cycles else 0
    return legend_table(("peak TL", f"RC after cycle {n}"), rows)


def lift_html(result: LiftResult, *, urdf: str | Path | None = None, replanned: bool = True) -> str:
    """A self-contained HTML page animating a lift with a motion (module docstring); one that is not an answer is captioned NOT AN ANSWER.
    ``replanned``: append the re-planned lifts' postures."""
    plan = lift_keyframes(result, urdf=urdf, replanned=replanned)
    rec, vis, _ = recorded_scene(pick_scene_result(result, urdf), urdf, animate=False, labels=False)
    play(vis, _keys(vis, rec, result, plan, urdf))
    segments = [{k: s[k] for k in ("label", "carry_s", "display_start_s", "display_end_s")} for s in plan["segments"]]
    title = f"fatigue-posture lift: box {result.inputs['box_mass_kg']:g} kg" + ("" if result.success else " (NOT AN ANSWER)")
    script = clock_script(SEGMENT_AT_D + _CLOCK, f"var fpSegments = {json.dumps(segments)};\n")
    return viewer_page(rec, title, _caption(result, plan), _legend(result, plan), script)


def write_lift_html(result: LiftResult, path: str | Path, *, urdf: str | Path | None = None, **kwargs) -> Path:
    """Write :func:`lift_html` to ``path`` (atomically; its directory must exist) and return the path."""
    return write_page(path, lambda: lift_html(result, urdf=urdf, **kwargs))


_CLOCK = """  var t = Math.min(Math.max(d - s.display_start_s, 0), s.display_end_s - s.display_start_s);
  clk.textContent = s.label + ': t = ' + t.toFixed(2) + ' s, ' + (t < s.carry_s ? 'carry' : 'return');
"""
