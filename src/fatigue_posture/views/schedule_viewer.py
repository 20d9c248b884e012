"""A work–rest schedule as one self-contained offline Meshcat page, animated along its exact timeline.

Each distinct hold posture is drawn by the solve viewer's
:func:`~fatigue_posture.views.viewer.build_scene` (body, box on the wrist
link, ground, foot support, ZMP with the ground reaction and the centre of
mass of that hold, one sphere per fatigue joint, labels), recorded by
:class:`~fatigue_posture.views.offline_page.SceneRecorder`. The first
posture sits at the viewer's usual root node (:data:`~.viewer.ROOT`), any
other at ``ROOT + "_hold<k>"`` (k = 2, 3, …), all at the first one's
scene placement, so the ground stays put.

**Animation** (three.js keyframe tracks, played once on load, then held at
the last frame; meshcat's *Animations* panel has play, pause, a scrubber
and the time scale). The shown cycles (the body's failure or the
schedule's end, at most :data:`~.timeline_plots.CYCLE_CAP` by default) are
compressed into ``playback_s`` seconds:

* joint spheres (``.material.color`` of ``markers/<joint>/<object>``,
  ``.scale`` of ``markers/<joint>``): the exact ``M_F`` of
  :func:`~fatigue_posture.fatigue.timeline.sample_timeline` as the fatigue
  fraction ``f = M_F / (1 − TL)`` (green 0 → red 1, the failure, as in the
  solve viewer), ``TL`` the current hold's, during a rest the hold's before it;
* the box (``.visible`` of the wrist link's visual, ``body/visuals/wrist_*``):
  shown during holds, hidden during rests (put down);
* with several hold postures, each posture's root (``.visible``): shown
  from its hold's start through the rest after it, so the body switches
  posture at the phase changes.

The ZMP, ground reaction and centre of mass drawn are the hold's (with the
box). The caption gives the model, the schedule and the outcome, and a clock
of the simulated time, cycle and phase. meshcat's JavaScript is inlined and
the scene embedded; nothing is downloaded, the page opens from ``file://``.
"""

from __future__ import annotations

import html as _html
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import atomic_write_text
from ..results import SolveResult
from ..results.schedule import ScheduleResult
from .offline_page import SceneRecorder, model_and_statics, recorded_page
from .timeline_plots import joint_phases, model_label, plottable_schedule, schedule_label, shown_cycles
from .viewer import (
    ROOT,
    animation_last,
    URDF_TO_MESHCAT,
    build_scene,
    fatigue_fraction_color,
    require_meshcat,
)

__all__ = ["schedule_html", "write_schedule_html", "hold_scene_result", "posture_roots", "BOX_LINK", "FPS"]

#: the URDF link whose visual is the box
BOX_LINK = "wrist"
FPS = 30
#: most animation keyframes (the shown phases share them)
MAX_KEYFRAMES = 1500


def hold_scene_result(result: ScheduleResult, k: int, urdf=None) -> SolveResult:
    """A :class:`~fatigue_posture.results.SolveResult` of hold ``k`` for the 3D scene (not an answer to a solve).

    Its statics (frames, COM, ZMP, ground reaction; m, N) are evaluated at the
    hold's posture and box mass; ``target_load`` is the hold's;
    ``endurance_time_s`` is ``inf`` (the scene is drawn fresh, the schedule's
    animation colours it); the failing joints are the schedule's.
    """
    model, statics = model_and_statics(urdf)
    hold = result.holds[k]
    q = np.array([float(hold["q"].get(n, 0.0)) for n in model.joint_names])
    st = statics.evaluate(q, float(hold["box_mass_kg"]))
    task = dict(result.inputs.get("task", {}))
    task.update(box_mass=float(hold["box_mass_kg"]), wrist_z=float(hold["wrist"][0]), wrist_y=float(hold["wrist"][1]))
    return SolveResult(
        formulation="schedule", success=True, message=f"hold phase {hold['phase']} of a schedule",
        endurance_time_s=math.inf, resimulated_endurance_time_s=math.inf, failing_joint=result.failing_joint or "",
        co_failing_joints=list(result.co_failing_joints),
        joint_endurance_s={j: float(r["endurance_time_s"]) for j, r in result.joints.items()},
        q=st.q, segment_angles_rad=st.segment_angles_rad, torques=st.torques,
        target_load={j: float(hold["target_load"][j]) for j in result.joints}, failure_condition={},
        failure_condition_optimizer={}, zmp_z_m=st.zmp_z_m, ground_reaction=st.ground_reaction, frames=st.frames,
        com=st.com, solver={}, starts=[], inputs={"task": task, "urdf": str(model.urdf_path)},
    )


def posture_roots(result: ScheduleResult) -> list[int]:
    """Scene index of each hold: holds with the same posture and box mass share one scene (0, 1, …)."""
    keys, out = [], []
    for h in result.holds:
        key = (tuple(round(float(v), 9) for _, v in sorted(h["q"].items())), float(h["box_mass_kg"]))
        if key not in keys:
            keys.append(key)
        out.append(keys.index(key))
    return out


def _root_name(k: int) -> str:
    return ROOT if k == 0 else f"{ROOT}_hold{k + 1}"


class _Moved:
    """A meshcat command with its path moved from ``/meshcat/ROOT`` to ``/meshcat/<root>``."""

    def __init__(self, command, root: str):
        self.command, self.root = command, root

    def lower(self):
        data = self.command.lower()
        old = f"/meshcat/{ROOT}"
        path = data.get("path", "")
        if path == old or path.startswith(old + "/"):
            data["path"] = f"/meshcat/{self.root}" + path[len(old):]
        return data


class _MovingWindow:
    """Stands in for meshcat's window: records into ``recorder`` with the root moved to ``root``."""

    def __init__(self, recorder: SceneRecorder, root: str):
        self.recorder, self.root = recorder, root

    def send(self, command):
        self.recorder.send(command if self.root == ROOT else _Moved(command, self.root))

    def __getattr__(self, name):  # get_image and whatever else the visualizers look for
        return getattr(self.recorder, name)


def _placement(center) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = URDF_TO_MESHCAT
    T[:3, 3] = -URDF_TO_MESHCAT @ np.asarray(center, float)
    return T


def _phase_table(sched, n: int, t_end: float, scene_of_hold: list[int]):
    """(start s, end s, kind, cycle, phase index, scene) of every phase starting before ``t_end``."""
    holds = list(sched.holds)
    last_hold = holds[-1]  # a rest before the cycle's first hold follows the previous cycle's last hold
    out, t = [], 0.0
    for c in range(n):
        prev = last_hold
        for i, ph in enumerate(sched.phases):
            if t >= t_end:
                return out
            if ph.kind == "hold":
                prev = i
            out.append((t, min(t + ph.duration_s, t_end), ph.kind, c + 1, i, scene_of_hold[holds.index(prev)]))
            t += ph.duration_s
    return out


def _keyframe_times(table, t_end: float) -> np.ndarray:
    per = max(2, min(12, MAX_KEYFRAMES // max(len(table), 1)))
    ts = [np.linspace(a, b, per) for a, b, *_ in table if b > a]
    return np.unique(np.concatenate(ts + [np.array([0.0, t_end])]))


def _fractions(result, sched, table, times, n) -> dict:
    """Joint → fatigue fraction ``M_F / (1 − TL_ref)`` at ``times`` (exact timeline, TL_ref in the module docstring)."""
    from ..fatigue.timeline import sample_timeline

    task = result.task
    holds = list(sched.holds)
    out = {}
    for j in result.joints:
        phases = joint_phases(result, j)
        t, _, _, MF, _, _ = sample_timeline(phases, task.joint_params(j), tuple(task.initial_state), n, 40)
        mf = np.interp(times, t, MF)
        ref = np.empty_like(times)
        for a, b, kind, _, i, _ in table:
            hold = i if kind == "hold" else max([h for h in holds if h < i], default=holds[-1])
            sel = (times >= a) & (times <= b)
            ref[sel] = phases[hold].target_load
        out[j] = mf / np.maximum(1.0 - ref, 1e-12)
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
    rows, shift = [], result.schedule.get("cycles")
    for j, rec in result.joints.items():
        rgb = fatigue_fraction_color(final.get(j, 0.0))
        css = "rgb({},{},{})".format(*(int(round(255 * c)) for c in rgb))
        tls = " / ".join(f"{h['target_load'][j]:.2f}" for h in result.holds)
        out = "&infin;" if rec["holds_forever"] else f"cycle {rec['failure_cycle']}, {rec['endurance_time_s']:.1f} s"
        if shift is not None and rec["failure_cycle"] is not None and rec["failure_cycle"] > shift:
            out += " if repeated"
        bold = j in result.co_failing_joints
        name = f"<b>{_html.escape(j)}</b>" if bold else _html.escape(j)
        rows.append(f'<tr><td><span class="fp-dot" style="background:{css}"></span></td><td>{name}</td>'
                    f"<td>{tls}</td><td>{out}</td></tr>")
    return ('<table id="fp-legend"><tr><th></th><th>joint</th><th>TL (holds)</th><th>fails</th></tr>'
            + "".join(rows) + "</table>")


def schedule_html(result: ScheduleResult, *, playback_s: float = 12.0, cycles: int | None = None, urdf=None) -> str:
    """A self-contained HTML page animating the schedule's exact timeline (module docstring).

    Args:
        result: a successful :class:`~fatigue_posture.results.schedule.ScheduleResult`.
        playback_s: wall-clock length of the animation, s (> 0).
        cycles: cycles to animate (default as :func:`~fatigue_posture.views.timeline_plots.plot_timeline`).
        urdf: the model (default: the result's ``inputs["urdf"]``, else the bundled one).
    """
    sched = plottable_schedule(result)
    if urdf is None and result.inputs.get("urdf"):
        from pathlib import Path

        urdf = Path(result.inputs["urdf"])
        if not urdf.is_file():
            raise InputError(f"the result's model {urdf} is not on this machine; pass urdf= (the URDF it was computed with)")
    if isinstance(playback_s, bool) or not isinstance(playback_s, (int, float)) or not (math.isfinite(playback_s) and playback_s > 0):
        raise InputError(f"playback_s must be a finite number of seconds > 0, got {playback_s!r}")
    require_meshcat()
    import meshcat.animation as ma
    import meshcat.visualizer as mv

    n, note = shown_cycles(result, cycles)
    T = float(result.endurance_time_s)
    t_end = min(T, n * sched.cycle_s) if math.isfinite(T) else n * sched.cycle_s
    if not t_end > 0.0:
        raise InputError("the body fails at once (t = 0 s): there is no timeline to animate")
    scene_of_hold = posture_roots(result)
    rec = SceneRecorder()
    infos = {}
    for h, k in enumerate(scene_of_hold):
        if k not in infos:
            vis = mv.Visualizer(window=_MovingWindow(rec, _root_name(k)))
            infos[k] = build_scene(vis, hold_scene_result(result, h, urdf), urdf=urdf, animate=False)
    vis = mv.Visualizer(window=rec)
    for k in infos:
        if k:
            vis[_root_name(k)].set_transform(_placement(infos[0].center))
            vis[_root_name(k)].set_property("visible", False)
    box_nodes = {k: sorted({p for p in _tree_paths(rec) if p.startswith(f"/meshcat/{_root_name(k)}/body/visuals/{BOX_LINK}_")
                            and p.count("/") == 5}) for k in infos}
    table = _phase_table(sched, n, t_end, scene_of_hold)
    times = _keyframe_times(table, t_end)
    frac = _fractions(result, sched, table, times, n)
    anim = ma.Animation(default_framerate=FPS)
    frame = lambda t: float(t) / t_end * playback_s * FPS
    for i, tk in enumerate(times):
        with anim.at_frame(vis, frame(tk)) as f:
            for k in infos:
                for j in result.joints:
                    fk = float(frac[j][i])
                    node = f[_root_name(k)]["markers"][j]
                    node["<object>"].set_property("material.color", "color", fatigue_fraction_color(fk))
                    s = 1.0 + 0.5 * min(max(fk, 0.0), 1.0)
                    node.set_property("scale", "vector3", [s, s, s])
    for a, _, kind, _, _, k_now in table:
        with anim.at_frame(vis, frame(a)) as f:
            for k in infos:
                for p in box_nodes[k]:
                    f[p.removeprefix("/meshcat/")].set_property("visible", "boolean", kind == "hold")
                if len(infos) > 1:
                    f[_root_name(k)].set_property("visible", "boolean", k == k_now)
    vis.window.send(animation_last(anim))

    final = {j: float(v[-1]) for j, v in frac.items()}
    phases = [[ph.duration_s, ph.kind] for ph in sched.phases]
    overlay = f'<div id="fp-caption">{_caption(result, note, len(infos) == 1, playback_s)}<span id="fp-clock"></span></div>'
    script = _CLOCK.format(phases=phases, cycle_s=repr(sched.cycle_s), t_end=repr(t_end), scale=repr(t_end / playback_s))
    return recorded_page(rec, f"fatigue-posture schedule: {result.message}", overlay + _legend(result, final), script,
                         css=".fp-small { font-size: 11px; color: #444; }\n#fp-clock { font-weight: bold; }\n")


def _tree_paths(rec: SceneRecorder) -> list[str]:
    """Every node path of the recorder's tree that has an object ("/meshcat/…")."""
    out = []

    def walk(node, path):
        if node.object is not None:
            out.append(path)
        for name, child in node.items():  # a meshcat tree node is a dict of its children
            walk(child, f"{path}/{name}")

    walk(rec.tree, "")
    return out


def write_schedule_html(result: ScheduleResult, path: str | Path, **kwargs) -> Path:
    """Write :func:`schedule_html` to ``path`` (atomically; its directory must exist) and return the path."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: directory {path.parent} does not exist")
    return atomic_write_text(path, schedule_html(result, **kwargs))


_CLOCK = """var fpPhases = {phases}, fpCycle = {cycle_s}, fpEnd = {t_end};
var clk = document.getElementById('fp-clock');
function fpTick() {{
  var t = Math.min(viewer.animator.time * {scale}, fpEnd);
  var c = Math.min(Math.floor(t / fpCycle), Math.ceil(fpEnd / fpCycle) - 1), r = t - c * fpCycle, k = 0;
  while (k < fpPhases.length - 1 && r >= fpPhases[k][0]) {{ r -= fpPhases[k][0]; k++; }}
  clk.textContent = 'Simulated time t = ' + t.toFixed(1) + ' s, cycle ' + (c + 1) + ', ' + fpPhases[k][1];
  requestAnimationFrame(fpTick);
}}
fpTick();
"""
