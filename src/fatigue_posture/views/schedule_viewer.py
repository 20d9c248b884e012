"""A work–rest schedule as one self-contained offline Meshcat page, animated along its exact timeline.

Each distinct hold posture is drawn by :func:`~.viewer.draw_scene` (with the ZMP, ground reaction and centre of mass of that hold, with the
box): the first at :data:`~.viewer.ROOT`, any other at ``ROOT + "_hold<k>"`` (k = 2, 3, …), all at the first one's placement, so the ground
stays put. The shown cycles (the body's failure or the schedule's end, at most :data:`~.timeline_plots.CYCLE_CAP` by default) are compressed
into ``playback_s`` s:

* joint spheres: the exact ``M_F`` of :func:`~fatigue_posture.fatigue.timeline.sample_timeline` as the fatigue fraction
  ``f = M_F / (1 − TL)``, ``TL`` the current hold's, during a rest the hold's before it;
* the box (``.visible`` of the wrist link's visual): shown during holds, hidden during rests (put down);
* with several hold postures, each posture's root (``.visible``) is shown from its hold's start through the rest after it, so the body
  switches posture at the phase changes.

A caption gives the model, the schedule and the outcome, a clock the simulated time, cycle and phase."""

from __future__ import annotations

import html as _html
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..results import SolveResult
from ..results.schedule import ScheduleResult
from .offline_page import SceneRecorder, clock_script, joint_name, legend_table, viewer_page, write_page
from .scene import fatigue_fraction, model_and_statics, posture_result
from .strategy_plots import phase_q
from .timeline_plots import joint_phases, model_label, plottable_schedule, schedule_label, shown_cycles
from .viewer import BOX_LINK, FPS, ROOT, SceneInfo, Track, draw_scene, play, require_meshcat, scene_transform, sphere_tracks

__all__ = ["schedule_html", "write_schedule_html", "hold_scene_result", "posture_roots", "BOX_LINK", "FPS"]

#: most animation keyframes (the shown phases share them)
MAX_KEYFRAMES = 1500


def hold_scene_result(result: ScheduleResult, k: int, urdf=None) -> SolveResult:
    """A :func:`~.scene.posture_result` of hold ``k`` for the 3D scene (not an answer to a solve): the hold's posture, box mass and
    ``target_load``, the schedule's failing joints."""
    model, _ = model_and_statics(urdf)
    hold, task = result.holds[k], dict(result.inputs.get("task", {}))
    task.update(box_mass_kg=float(hold["box_mass_kg"]), wrist_z_m=float(hold["wrist"][0]), wrist_y_m=float(hold["wrist"][1]))
    return posture_result(
        phase_q(model, hold["q"]), float(hold["box_mass_kg"]), task, urdf=urdf, formulation="schedule",
        message=f"hold phase {hold['phase']} of a schedule", failing_joint=result.failing_joint or "",
        failing_joints=result.failing_joints, target_load={j: float(hold["target_load"][j]) for j in result.joints},
        joint_endurance_s={j: float(r["endurance_s"]) for j, r in result.joints.items()})


def posture_roots(result: ScheduleResult) -> list[int]:
    """Scene index of each hold: holds with the same posture and box mass share one scene (0, 1, …)."""
    keys = [(tuple(round(float(v), 9) for _, v in sorted(h["q"].items())), float(h["box_mass_kg"])) for h in result.holds]
    distinct = list(dict.fromkeys(keys))
    return [distinct.index(key) for key in keys]


def _root_name(k: int) -> str:
    return ROOT if k == 0 else f"{ROOT}_hold{k + 1}"


def _phase_table(sched, n: int, t_end: float, scene_of_hold: list[int]):
    """(start s, end s, kind, cycle, its hold (a rest: the hold before it), scene) of every phase starting before ``t_end``."""
    holds = list(sched.holds)
    out: list[tuple[float, float, str, int, int, int]] = []
    t = 0.0
    for c in range(n):
        prev = holds[-1]  # a rest before the cycle's first hold follows the previous cycle's last hold
        for i, ph in enumerate(sched.phases):
            if t >= t_end:
                return out
            if ph.kind == "hold":
                prev = i
            out.append((t, min(t + ph.duration_s, t_end), ph.kind, c + 1, prev, scene_of_hold[holds.index(prev)]))
            t += ph.duration_s
    return out


def _keyframe_times(table, t_end: float) -> np.ndarray:
    per = max(2, min(12, MAX_KEYFRAMES // max(len(table), 1)))
    ts = [np.linspace(a, b, per) for a, b, *_ in table if b > a]
    return np.unique(np.concatenate(ts + [np.array([0.0, t_end])]))


def _fractions(result, table, times, n) -> dict:
    """Joint → fatigue fraction ``M_F / (1 − TL_ref)`` at ``times`` (exact timeline, TL_ref in the module docstring)."""
    from ..fatigue.timeline import sample_timeline

    task, out = result.task, {}
    for j in result.joints:
        phases = joint_phases(result, j)
        t, _, _, MF, _, _ = sample_timeline(phases, task.joint_params(j), tuple(task.initial_state), n, 40)
        ref = np.empty_like(times)
        for a, b, _, _, hold, _ in table:
            ref[(times >= a) & (times <= b)] = phases[hold].target_load
        out[j] = fatigue_fraction(np.interp(times, t, MF), ref)
    return out


def _caption(result, note, single_posture, playback_s) -> str:
    posture = ("one posture for every hold" if single_posture
               else "the body takes each hold's posture at its start and keeps it through the rest after it")
    how = ", ".join(sorted({str(h.get("posture")) for h in result.holds}))
    shown = f" ({_html.escape(note)})" if note else ""
    return (
        f"<b>{_html.escape(model_label(result))}</b>: {_html.escape(schedule_label(result))}; "
        f"<b>{_html.escape(result.message)}</b>.<br><span class=\"fp-small\">The exact timeline{shown} in {playback_s:g} s. "
        "Joint spheres: fatigue M<sub>F</sub>/(1&minus;TL), green 0 &rarr; red at failure. "
        f"The box is hidden during rests (put down); {posture} ({_html.escape(how)}). "
        "Red: ZMP and ground reaction, black: centre of mass, of the hold.</span><br>"
    )


def _legend(result, final: dict) -> str:
    shift = result.schedule.get("cycles")

    def cells(j: str, rec: dict) -> tuple[str, str]:
        out = "&infin;" if rec["holds_forever"] else f"cycle {rec['failure_cycle']}, {rec['endurance_s']:.1f} s"
        if shift is not None and rec["failure_cycle"] is not None and rec["failure_cycle"] > shift:
            out += " if repeated"
        return " / ".join(f"{h['target_load'][j]:.2f}" for h in result.holds), out

    return legend_table(("TL (holds)", "fails"), ((final.get(j, 0.0), joint_name(j, j in result.failing_joints), cells(j, rec))
                                                  for j, rec in result.joints.items()))


def schedule_html(result: ScheduleResult, *, playback_s: float = 12.0, cycles: int | None = None, urdf=None) -> str:
    """A self-contained HTML page animating a successful schedule's exact timeline (module docstring).
    Args: playback_s: wall-clock length of the animation, s (> 0). cycles: cycles to animate (default as
    :func:`~.timeline_plots.plot_timeline`). urdf: the model (default: the result's ``inputs["urdf"]``, else the bundled one)."""
    sched = plottable_schedule(result)
    if urdf is None and result.inputs.get("urdf"):
        urdf = Path(result.inputs["urdf"])
        if not urdf.is_file():
            raise InputError(f"the result's model {urdf} is not on this machine; pass urdf= (the URDF it was computed with)")
    if isinstance(playback_s, bool) or not isinstance(playback_s, (int, float)) or not (math.isfinite(playback_s) and playback_s > 0):
        raise InputError(f"playback_s must be a finite number of seconds > 0, got {playback_s!r}")
    require_meshcat()
    n, note = shown_cycles(result, cycles)
    T = float(result.endurance_s)
    t_end = min(T, n * sched.cycle_s) if math.isfinite(T) else n * sched.cycle_s
    if not t_end > 0.0:
        raise InputError("the body fails at once (t = 0 s): there is no timeline to animate")
    scene_of_hold, rec = posture_roots(result), SceneRecorder()
    vis, infos = _draw_holds(rec, result, scene_of_hold, urdf)
    table = _phase_table(sched, n, t_end, scene_of_hold)
    times = _keyframe_times(table, t_end)
    frac = _fractions(result, table, times, n)
    play(vis, _keys(rec, result, list(infos), table, times, frac, lambda t: float(t) / t_end * playback_s))
    final = {j: float(v[-1]) for j, v in frac.items()}
    phases = [[ph.duration_s, ph.kind] for ph in sched.phases]
    script = clock_script(_CLOCK.format(scale=repr(t_end / playback_s)),
                          f"var fpPhases = {phases}, fpCycle = {sched.cycle_s!r}, fpEnd = {t_end!r};\n")
    caption = _caption(result, note, len(infos) == 1, playback_s)
    return viewer_page(rec, f"fatigue-posture schedule: {result.message}", caption, _legend(result, final), script)


def _draw_holds(rec: SceneRecorder, result: ScheduleResult, scene_of_hold: list[int], urdf):
    """Each distinct hold posture drawn under its root, the others placed as the first and hidden; (visualizer, infos)."""
    import meshcat.visualizer as mv

    vis = mv.Visualizer(window=rec)
    infos: dict[int, SceneInfo] = {}
    for h, k in enumerate(scene_of_hold):
        if k not in infos:
            infos[k] = draw_scene(vis, hold_scene_result(result, h, urdf), urdf=urdf, root=_root_name(k))
    for k in infos:
        if k:
            vis[_root_name(k)].set_transform(scene_transform(infos[0].center))
            vis[_root_name(k)].set_property("visible", False)
    return vis, infos


def _keys(rec: SceneRecorder, result: ScheduleResult, scenes: list[int], table, times, frac, display: Callable[[float], float]) -> list:
    """Key frames (at ``display(simulated s)``): the spheres' fatigue, the box shown during holds, the posture of the phase."""
    keys: list[tuple[float, list[Track]]] = []
    for i, tk in enumerate(times):
        fractions = {j: float(frac[j][i]) for j in result.joints}
        keys.append((display(tk), [tr for k in scenes for tr in sphere_tracks(_root_name(k), fractions)]))
    box_nodes = {k: sorted({p.removeprefix("/meshcat/") for p in rec.paths()
                            if p.startswith(f"/meshcat/{_root_name(k)}/body/visuals/{BOX_LINK}_") and p.count("/") == 5}) for k in scenes}
    for a, _, kind, _, _, k_now in table:
        tracks: list[Track] = []
        for k in scenes:
            tracks += [(p, "visible", "boolean", kind == "hold") for p in box_nodes[k]]
            if len(scenes) > 1:
                tracks.append((_root_name(k), "visible", "boolean", k == k_now))
        keys.append((display(a), tracks))
    return keys


def write_schedule_html(result: ScheduleResult, path: str | Path, **kwargs) -> Path:
    """Write :func:`schedule_html` to ``path`` (atomically; its directory must exist) and return the path."""
    return write_page(path, lambda: schedule_html(result, **kwargs))


_CLOCK = """  var t = Math.min(viewer.animator.time * {scale}, fpEnd);
  var c = Math.min(Math.floor(t / fpCycle), Math.ceil(fpEnd / fpCycle) - 1), r = t - c * fpCycle, k = 0;
  while (k < fpPhases.length - 1 && r >= fpPhases[k][0]) {{ r -= fpPhases[k][0]; k++; }}
  clk.textContent = 'Simulated time t = ' + t.toFixed(1) + ' s, cycle ' + (c + 1) + ', ' + fpPhases[k][1];
"""
