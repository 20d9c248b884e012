"""Figures of a repetitive lift (:class:`~fatigue_posture.results.lift.LiftResult`; :mod:`.figure`).

* :func:`plot_lift_cycle`: the first cycle as sampled (``result.motion``) over its time (s): the angles of the non-global joints (deg),
  their torques (N·m) and the fatigue joints' target loads (Eq. 14 of the sampled torques, :func:`motion_target_loads`), the carry shaded
  and its end (the hands at the place location) marked;
* :func:`plot_lift_cycles`: ``RC`` and ``M_F`` of every fatigue joint at the end of each cycle (``result.cycles``;
  ``result.replanned["cycles"]`` dashed), the failing cycle marked; :func:`write_lift_plots`: both, all or nothing.

A result that is not an answer is drawn titled NOT AN ANSWER, in red; its cycles figure says it has no fatigue."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..body.model import GLOBAL_JOINTS
from ..errors import InputError
from ..fatigue.three_compartment import target_load
from ..results.lift import LiftResult, niosh_task
from .figure import RED, check_figure_path, failure_cross, figure_dir, finish, new_figure, side_legend, status_title, write_figures
from .scene import model_and_statics

__all__ = ["LIFT_PLOT_FILES", "CARRY_COLOR", "check_lift", "carry_end_s", "fatigue_joints", "motion_target_loads",
           "joint_colors", "lift_headline", "lift_title", "failure_cycle", "plot_lift_cycle", "plot_lift_cycles",
           "write_lift_plots"]

#: the files :func:`write_lift_plots` writes, in order
LIFT_PLOT_FILES = ("lift_motion.png", "lift_motion.svg", "lift_cycles.png", "lift_cycles.svg")
#: shade of the carry (the box in the hands)
CARRY_COLOR = "#f3e8d2"
_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def check_lift(result: LiftResult) -> dict:
    """The result's motion, after checking there is one to draw (TypeError, InputError)."""
    if not isinstance(result, LiftResult):
        raise TypeError(f"expected a LiftResult, got {type(result).__name__}")
    m = result.motion if isinstance(result.motion, dict) else {}
    if not m.get("t") or "carry" not in m.get("phase", ()):
        raise InputError(f"the lift has no sampled motion to draw ({result.message})")
    return m


def carry_end_s(result: LiftResult) -> float:
    """End of the carry in the first cycle, s: the last sample of the carry (the box reaches the place)."""
    m = check_lift(result)
    return max(float(t) for t, ph in zip(m["t"], m["phase"]) if ph == "carry")


def fatigue_joints(result: LiftResult) -> list[str]:
    """The fatigue joints of the lift, in the task's order."""
    loads = (result.fatigue_loads or {}).get("loads") or {}
    return list(loads) or list(result.inputs["task"]["fatigue"])


def motion_target_loads(result: LiftResult, urdf: str | Path | None = None) -> dict[str, np.ndarray]:
    """Fatigue joint → target load (Eq. 14, fractions) at every motion sample, from its torque and Table 5 limits."""
    m = check_lift(result)
    model, _ = model_and_statics(urdf)
    out = {}
    for j in fatigue_joints(result):
        spec = model.params.joint(j)
        out[j] = np.asarray(target_load(np.asarray(m["tau"][j], float), spec.torque_lower, spec.torque_upper), float)
    return out


def joint_colors(names) -> dict[str, str]:
    """A fixed colour per joint name (the same joint has the same colour in every panel)."""
    return {n: _PALETTE[k % len(_PALETTE)] for k, n in enumerate(names)}


def failure_cycle(records: list, cycles_to_failure) -> int | None:
    """The cycle in which a joint fails (the record ending by failure), ``None`` without a failure."""
    if cycles_to_failure is None:
        return None
    return next((int(r["cycle"]) for r in records if r.get("ended_by_failure")), int(cycles_to_failure) + 1)


def lift_headline(result: LiftResult) -> str:
    """"box 20 kg from (0.35, 0.75) m to (0.35, 1.00) m, 6 s cycles (carry 3 s), no rest; NIOSH lifting index 2.92"."""
    i = result.inputs
    (pz, py), (qz, qy) = i["pick_m"], i["place_m"]
    rest = f"{i['rest_s']:g} s rest" if i["rest_s"] > 0 else "no rest"
    li = niosh_task(result)["lifting_index"]  # the governing point's
    niosh = f"; NIOSH lifting index {li:.2f}" if isinstance(li, (int, float)) else ""
    return (f"box {i['box_mass_kg']:g} kg from ({pz:.2f}, {py:.2f}) m to ({qz:.2f}, {qy:.2f}) m, {i['cycle_s']:g} s cycles "
            f"(carry {i['carry_fraction'] * i['cycle_s']:g} s), {rest}{niosh}")


def lift_title(result: LiftResult, text: str) -> tuple[str, str]:
    """A title and its colour: a result that is not an answer says so first, in red, with its message."""
    import textwrap

    return status_title(result, text, textwrap.fill(f"NOT AN ANSWER: {result.message}", 150))


def plot_lift_cycle(result: LiftResult, path: str | Path | None = None, *, urdf: str | Path | None = None):
    """The first cycle: joint angles (deg), joint torques (N·m) and target loads (``urdf``'s Table 5 limits) over time.
    Returns: The ``Figure``; its three axes have gids ``"angles"``, ``"torques"``, ``"target_loads"``, each line the joint's name, the
    carry's shade ``"carry"`` and its end ``"carry_end"``."""
    check_figure_path(path)
    m = check_lift(result)
    t, joints = np.asarray(m["t"], float), [n for n in m["q"] if n not in GLOBAL_JOINTS]
    tc, colors = carry_end_s(result), joint_colors(list(m["q"]))
    panels = (("angles", "joint angle (deg)", {j: np.degrees(np.asarray(m["q"][j], float)) for j in joints}),
              ("torques", "joint torque (N·m)", {j: np.asarray(m["tau"][j], float) for j in joints}),
              ("target_loads", "target load TL\n(fraction of strength)", motion_target_loads(result, urdf)))
    fig = new_figure("fatigue")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (gid, ylabel, data) in zip(axes, panels):
        ax.set_gid(gid)
        ax.axvspan(float(t[0]), tc, color=CARRY_COLOR, lw=0, zorder=0, gid="carry")
        ax.axvline(tc, color="0.3", ls="--", lw=1.3, zorder=1, gid="carry_end")
        for j, y in data.items():
            ax.plot(t, y, color=colors[j], lw=1.8, label=j, gid=j, zorder=2)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        side_legend(ax)
    for x, text in ((0.5 * (t[0] + tc), "carry (box in the hands)"), (0.5 * (tc + t[-1]), "return (box left at the place)")):
        axes[0].text(x, 1.02, text, transform=axes[0].get_xaxis_transform(), ha="center", va="bottom", fontsize=9, color="0.25")
    peaks = ", ".join(f"{j} {float(np.max(v)):.2f}" for j, v in panels[2][2].items())
    axes[2].set_title(f"peak TL: {peaks}", fontsize=9, loc="left")
    axes[-1].set(xlim=(float(t[0]), float(t[-1])), xlabel="time in the first cycle t (s)")
    title, color = lift_title(result, f"Lift, first cycle: {lift_headline(result)}")
    fig.suptitle(title, color=color, fontsize=10.5)
    return finish(fig, path)


#: the marks of each series (up to 40 cycles) and its layer: the re-planned one hollow and on top, so both show where they are equal
_MARKS: dict[str, dict[str, Any]] = {"fixed": {"marker": "o", "ms": 3.5}, "replanned": {"marker": "s", "ms": 7.0, "mfc": "none", "mew": 1.4}}
_ZORDER = {"fixed": 2, "replanned": 3}


def _marks(kind: str, recs: list) -> dict[str, Any]:
    """The marks of a series of ``recs`` cycles (none beyond 40: lines only), the same for its lines and its legend key."""
    return _MARKS[kind] if len(recs) <= 40 else {}


def _series(result: LiftResult) -> list[tuple[str, list, str, str]]:
    rp = result.replanned or {}
    again = [("replanned", list(rp["cycles"]), "--", "re-planned")] if rp.get("cycles") else []
    return [("fixed", list(result.cycles or []), "-", "fixed motion"), *again]


def _outcome_text(result: LiftResult) -> str:
    if not result.success and not result.cycles:
        return "no fatigue over cycles"
    c, later = result.cycles_to_failure, (result.fatigue or {}).get("failure_cycle")
    later = f" (the {result.failing_joint} would fail in cycle {later})" if later and result.failing_joint else ""
    forever = bool((result.fatigue or {}).get("holds_forever"))
    fixed = (f"fixed motion: {c} whole cycles before the {result.failing_joint} fails" if c is not None
             else "fixed motion: no joint ever fails" if forever
             else f"fixed motion: no failure within the {len(result.cycles)} cycles simulated{later}")
    rp = result.replanned
    if not rp:
        return fixed
    c2, why = rp.get("cycles_to_failure"), rp.get("stopped_because", "")
    re = (f"re-planned: {c2} whole cycles ({why}{', ' + rp['failing_joint'] if rp.get('failing_joint') else ''})"
          if c2 is not None else f"re-planned: no failure within {len(rp.get('cycles', []))} cycles" if why == "max_cycles"
          else f"re-planned: no figure ({why})")
    return f"{fixed}; {re}"


def _failure_marks(result: LiftResult) -> list[tuple[str, int | None, list, list, str, str]]:
    """(gid, cycle, records, failing joints, line style, what) of the fixed motion's failure and the re-planning's stop."""
    out: list[tuple[str, int | None, list, list, str, str]] = []
    c = failure_cycle(result.cycles or [], result.cycles_to_failure)
    if c is not None:
        out.append(("failure", c, result.cycles, result.failing_joints, "-", f"fixed motion: the {result.failing_joint} fails"))
    rp = result.replanned or {}
    if rp.get("cycles_to_failure") is not None:
        why = rp.get("stopped_because", "")
        if why == "joint failure" or not rp.get("plans"):
            c = failure_cycle(rp.get("cycles", []), rp["cycles_to_failure"])
        else:  # no lift could be planned (or checked) for this cycle
            c = int(rp["plans"][-1]["cycle"])
        what = (f"re-planned: the {rp['failing_joint']} fails" if why == "joint failure" and rp.get("failing_joint")
                else f"re-planned: {why}")
        out.append(("replanned_failure", c, rp.get("cycles", []), rp.get("failing_joints", []), "--", what))
    return out


def plot_lift_cycles(result: LiftResult, path: str | Path | None = None):
    """RC and M_F of each fatigue joint at the end of every cycle (module docstring).
    Returns: The ``Figure``; its two axes have gids ``"RC"`` and ``"MF"``; the lines ``"fixed:<joint>"`` (solid) and ``"replanned:<joint>"``
    (dashed), x the cycle numbers and y the stored ``RC_end`` / ``MF_end``; the failing cycle ``"failure"`` (fixed motion) and
    ``"replanned_failure"``; without cycles a note ``"no_cycles"``."""
    check_figure_path(path)
    colors, joints = joint_colors(list(check_lift(result)["q"])), fatigue_joints(result)
    fig = new_figure("fatigue")
    fig.set_size_inches(12.0, 8.0)
    ax_rc, ax_mf = fig.subplots(2, 1, sharex=True)
    for ax, gid in ((ax_rc, "RC"), (ax_mf, "MF")):
        ax.set_gid(gid)
        ax.grid(alpha=0.3)
    series = [s for s in _series(result) if s[1]]
    for kind, recs, ls, what in series:
        x, marks = [int(r["cycle"]) for r in recs], _marks(kind, recs)
        for j in joints:
            for ax, key in ((ax_rc, "RC_end"), (ax_mf, "MF_end")):
                ax.plot(x, [float(r[key][j]) for r in recs], ls=ls, color=colors[j], lw=1.8, zorder=_ZORDER[kind], **marks,
                        label=f"{j} ({what})", gid=f"{kind}:{j}")
    for gid, c, recs, failing, ls, what in _failure_marks(result):
        for ax in (ax_rc, ax_mf):
            ax.axvline(c, color=RED, ls=ls, lw=1.6, zorder=4, gid=gid, label=f"{what} in cycle {c}")
        rec = next((r for r in recs if int(r["cycle"]) == c), None)
        if rec is not None and c is not None:
            for j in failing:
                failure_cross(ax_rc, c, rec["RC_end"][j], clip_on=True, label=None)
    if result.cycles and result.failing_joint in joints and result.cycles_to_failure is not None:
        j = result.failing_joint
        ax_rc.plot([r["cycle"] for r in result.cycles], [r["peak_TL"][j] for r in result.cycles], ls=":", color=colors[j],
                   lw=1.2, gid="peak_TL", label=f"{j}: peak TL of the cycle (fixed)")
    if not series:
        for ax in (ax_rc, ax_mf):
            ax.text(0.5, 0.5, "not an answer: no fatigue over cycles is simulated for this motion", transform=ax.transAxes,
                    ha="center", va="center", color=RED, fontsize=11, gid="no_cycles")
    from matplotlib.ticker import MaxNLocator

    ax_mf.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_rc.set_ylabel("residual capacity RC\nat the cycle's end (fraction)")
    ax_mf.set_ylabel("fatigued $M_F$\nat the cycle's end (fraction)")
    ax_mf.set_xlabel("cycle")
    if series:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=colors[j], lw=2.5, label=j) for j in joints]
        handles += [Line2D([], [], color="0.3", ls=ls, lw=1.8, **_marks(kind, recs), label=what) for kind, recs, ls, what in series]
        handles += [h for h in ax_rc.get_legend_handles_labels()[0] if h.get_gid() in ("failure", "replanned_failure", "peak_TL")]
        side_legend(ax_rc, handles=handles)
    title, color = lift_title(result, f"Lift repeated: {lift_headline(result)}\n{_outcome_text(result)}")
    fig.suptitle(title, color=color, fontsize=10.5)
    return finish(fig, path)


def write_lift_plots(result: LiftResult, out_dir: str | Path, *, urdf: str | Path | None = None) -> list[Path]:
    """Write :data:`LIFT_PLOT_FILES` into ``out_dir`` (:func:`~.figure.write_figures`: created if missing, all or nothing); the paths in
    that order."""
    out = figure_dir(out_dir)
    motion, cycles = plot_lift_cycle(result, urdf=urdf), plot_lift_cycles(result)
    return write_figures(out, list(zip(LIFT_PLOT_FILES, (motion, motion, cycles, cycles))))
