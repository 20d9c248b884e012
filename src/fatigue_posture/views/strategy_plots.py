"""Figures of a switching strategy (K postures held in turn), exact 3CC (:mod:`.figure`).

Each fatigue joint's target load is piecewise constant along the strategy (:func:`~fatigue_posture.results.strategy.strategy_loads`: phase,
transition, phase, …, the last phase held until the body fails); every curve is stepped exactly by
:func:`~fatigue_posture.fatigue.phases.step_phase` from the state stored at the start of each element (``result.states``):
:func:`strategy_histories`. Times in s, lengths in m, loads fractions of maximum torque."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..fatigue.phases import step_phase
from ..results import SolveResult
from ..results.strategy import StrategyResult, exact_outcome, strategy_loads
from .figure import (RED, check_figure_path, compartment_curves, failure_cross, figure_dir, finish, first_to_fail, fmt_seconds,
                     new_figure, side_legend, status_title, write_figures)
from .scene import model_and_statics, posture_result, scene_of

__all__ = ["Segment", "strategy_segments", "strategy_horizon", "strategy_histories", "phase_q",
           "phase_scene_result", "plot_strategy", "plot_strategy_postures", "write_strategy_plots", "PHASE_COLORS"]

#: alternating shades of the phases; transitions are hatched
PHASE_COLORS = ("#dce6f5", "#f3e8d2")


@dataclass(frozen=True)
class Segment:
    """One element of the strategy's load sequence: a ``"phase"`` k or the ``"transition"`` after phase k (``index``, 0-based), ``element``
    its index in :func:`~fatigue_posture.results.strategy.strategy_loads` and ``result.states``, from ``start_s`` to ``end_s`` (the last
    phase ends at the failure, :func:`strategy_horizon`)."""

    kind: str
    index: int
    element: int
    start_s: float
    end_s: float

    @property
    def label(self) -> str:
        return f"phase {self.index + 1}" if self.kind == "phase" else f"transition {self.index + 1}→{self.index + 2}"


def strategy_horizon(result: StrategyResult) -> float:
    """The time drawn, s: the endurance; for a strategy held for ever, the last phase as long again as all before (≥ 60 s)."""
    T = float(result.endurance_s)
    if math.isnan(T):  # not an answer: the exact outcome of the stored phases
        T = min(o.endurance_s for o in exact_outcome(result.task, result.phases, result.transitions).values())
    before = float(sum(strategy_loads(result.phases, result.transitions, result.task.fatigue_joints[0])[1]))
    return T if math.isfinite(T) else before + max(before, 60.0)


def strategy_segments(result: StrategyResult) -> list[Segment]:
    """The phases and transitions in time order, up to :func:`strategy_horizon` (zero-length transitions kept)."""
    if not isinstance(result, StrategyResult):
        raise TypeError(f"expected a StrategyResult, got {type(result).__name__}")
    if not result.phases:
        raise InputError(f"the strategy has no phases to draw ({result.message})")
    _, durations = strategy_loads(result.phases, result.transitions, result.task.fatigue_joints[0])
    K, n_tr = len(result.phases), len(result.transitions)
    kinds = [(kind, k) for k in range(K) for kind in ("phase", "transition") if kind == "phase" or k < min(K - 1, n_tr)]
    T, t, out = strategy_horizon(result), 0.0, []
    for e, (kind, k) in enumerate(kinds):
        if e and t >= T:
            break
        d = durations[e] if e < len(durations) else math.inf
        out.append(Segment(kind, k, e, t, min(t + d, T)))
        t += d
    return out


def strategy_histories(result: StrategyResult, n_per_phase: int = 200) -> dict:
    """Each fatigue joint's exact compartments along the strategy, up to the failure. Each element (phase, transition) is sampled at
    ``n_per_phase`` (>= 2) times, its ends included (a boundary appears twice: the ``TL`` step), stepped exactly from the stored state at
    its start.
    Returns: joint → ``{"t": s, "MR", "MA", "MF", "RC": 1 − M_F, "TL": fractions, "element": index of the element}`` arrays."""
    if isinstance(n_per_phase, bool) or not isinstance(n_per_phase, int) or n_per_phase < 2:
        raise InputError(f"n_per_phase must be an integer >= 2, got {n_per_phase!r}")
    segments = strategy_segments(result)
    task, states = result.task, result.states
    if not all(j in states for j in task.fatigue_joints):  # a result without an answer keeps none: derived again
        states = {j: o.states for j, o in exact_outcome(task, result.phases, result.transitions).items()}
    out = {}
    for j in task.fatigue_joints:
        p = task.joint_params(j)
        loads, _ = strategy_loads(result.phases, result.transitions, j)
        rows = []
        for seg in segments:
            _, ma0, mf0 = (float(v) for v in states[j][seg.element])
            tl = loads[seg.element]
            for s in np.linspace(0.0, seg.end_s - seg.start_s, n_per_phase):
                ma, mf = (ma0, mf0) if s == 0.0 else step_phase(ma0, mf0, tl, float(s), p)[:2]
                rows.append((seg.start_s + s, ma, mf, tl, seg.element))
        cols = np.array(rows, float).T
        h = dict(zip(("t", "MA", "MF", "TL"), cols[:4]), element=cols[4].astype(int))
        h["MR"], h["RC"] = 1.0 - h["MA"] - h["MF"], 1.0 - h["MF"]
        out[j] = h
    return out


def _suptitle(fig, result: StrategyResult, extra: str = "") -> None:
    """The strategy's title (K, endurance, single posture, gain; NOT CONVERGED first, red, without an answer)."""
    task = result.inputs.get("task", {})
    where = f"box {task['box_mass_kg']:g} kg at wrist ({task['wrist_z_m']:g}, {task['wrist_y_m']:g}) m, " if "box_mass_kg" in task else ""
    switch = f"{result.transition_s:g} s transitions" if result.transition_s > 0 else "instantaneous switches"
    text = (f"Switching strategy, K = {len(result.phases)} postures ({where}{switch}):\nendurance "
            f"{fmt_seconds(result.endurance_s)}, single posture {fmt_seconds(result.single_posture_endurance_s)}, "
            f"gain {result.gain_s:+.2f} s ({result.gain_percent:+.2f} %)")
    title, color = status_title(result, text + extra)
    fig.suptitle(title, color=color, fontsize=10.5)


def _shade(ax, segments, labels: bool) -> None:
    for seg in (s for s in segments if s.end_s > s.start_s):
        if seg.kind == "phase":
            ax.axvspan(seg.start_s, seg.end_s, color=PHASE_COLORS[seg.index % 2], lw=0, zorder=0, gid=f"phase_{seg.index + 1}")
            if labels:
                ax.text(0.5 * (seg.start_s + seg.end_s), 1.1, seg.label, ha="center", va="top", fontsize=9, color="0.25")
        else:
            ax.axvspan(seg.start_s, seg.end_s, fc="white", ec="0.55", hatch="////", lw=0, zorder=0, gid="transition")


def plot_strategy(result: StrategyResult, path: str | Path | None = None, *, n_per_phase: int = 200):
    """Each fatigue joint's M_A, M_F, RC and the TL steps along the strategy (an unsuccessful one titled NOT CONVERGED).
    Returns: The ``Figure``; lines carry gids ``"MA"``, ``"MF"``, ``"RC"``, ``"TL"``, phases ``"phase_<k>"``, transitions ``"transition"``,
    the failure line ``"failure"``; each joint's axes the joint's name."""
    check_figure_path(path)
    hist, segments = strategy_histories(result, n_per_phase), strategy_segments(result)
    T, finite = strategy_horizon(result), math.isfinite(result.endurance_s)
    joints, fig = first_to_fail(list(hist), result.joint_endurance_s), new_figure("fatigue")
    fig.set_size_inches(12.0, 1.2 + 2.0 * len(joints))
    axes = fig.subplots(len(joints), 1, squeeze=False, sharex=True)[:, 0]
    fails = set(result.failing_joints) | ({result.failing_joint} if result.failing_joint else set())
    for row, (ax, j) in enumerate(zip(axes, joints)):
        h = hist[j]
        ax.set_gid(j)
        _shade(ax, segments, labels=row == 0)
        compartment_curves(ax, {k: (h["t"], h[k]) for k in ("TL", "MF", "RC", "MA")})
        if finite:
            ax.axvline(T, color=RED, ls="-.", lw=1.6, zorder=4, gid="failure", label=f"the body fails, t = {T:.2f} s")
        if j in fails and finite:
            failure_cross(ax, T, h["TL"][-1])
        tls = " / ".join(f"{ph['target_load'][j]:.3f}" for ph in result.phases)
        what = f"{'fails' if j in fails else 'would fail'} at {fmt_seconds(result.joint_endurance_s.get(j, math.inf))}"
        ax.set_title(f"{j}: {what}; TL (phases) = {tls}", fontsize=10, loc="left", color=RED if j in fails else "black")
        ax.set(ylim=(0.0, 1.12), xlim=(0.0, T), ylabel="fraction of max.\ntorque")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    from matplotlib.patches import Patch
    handles, _ = axes[0].get_legend_handles_labels()
    handles.append(Patch(color=PHASE_COLORS[0], label="phase (one posture held)"))
    handles += [Patch(fc="white", ec="0.55", hatch="////", label="transition")] * any(s.kind == "transition" for s in segments)
    side_legend(axes[0], handles=handles)
    _suptitle(fig, result, f"\n{result.message}")
    return finish(fig, path)


def phase_q(model, q: dict) -> np.ndarray:
    """A posture's ``{joint: value}`` (m, rad) as a configuration vector in the model's order (missing joints 0)."""
    return np.array([float(q.get(n, 0.0)) for n in model.joint_names])


def phase_scene_result(result: StrategyResult, k: int, urdf: str | Path | None = None) -> SolveResult:
    """A :class:`~fatigue_posture.results.SolveResult` of phase ``k`` for the pictures (not an answer to a solve). Statics (frames, COM,
    ZMP, ground reaction; m, N) at the phase's posture with the task's box; ``target_load`` is the phase's; the failing joints are the
    strategy's in the last phase, none before."""
    ph, task, last = result.phases[k], dict(result.inputs["task"]), k == len(result.phases) - 1
    return posture_result(
        phase_q(model_and_statics(urdf)[0], ph["q"]), float(task["box_mass_kg"]), task, urdf=urdf, formulation="strategy",
        message=f"phase {k + 1} of a switching strategy", failing_joint=result.failing_joint if last else "",
        failing_joints=result.failing_joints if last else [], joint_endurance_s=result.joint_endurance_s,
        target_load={j: float(v) for j, v in ph["target_load"].items()})


def _stick(ax, sc) -> None:
    """The scene's stick figure on ``ax``: ground, support, body, head, box, fatigue joints, ZMP, COM (m); the marks labelled for the
    legend (:func:`_stick_legend`)."""
    from matplotlib.patches import Circle, Polygon

    bone = "#3a3a4a"
    ax.axhline(0.0, color="0.35", lw=1.5, zorder=1)
    ax.plot(sc.support, [-0.014, -0.014], color="#1f5fd0", lw=6, solid_capstyle="butt", zorder=2, label="foot support [heel, toe]")
    ax.add_patch(Circle(sc.head_center, sc.head_radius, fc="#e8b89a", ec=bone, lw=1.5, zorder=3))
    for a, b in sc.segments:
        (za, ya), (zb, yb) = sc.points[a], sc.points[b]
        ax.plot([za, zb], [ya, yb], color=bone, lw=5, solid_capstyle="round", zorder=4)
    box = f"box {sc.box_mass_kg:g} kg" if sc.box_mass_kg is not None else "box"
    ax.add_patch(Polygon(sc.box_corners, closed=True, fc="#a0703c", ec="#5a3a1a", lw=1.2, alpha=0.9, zorder=6, label=box))
    for jt in sc.joints:
        ax.add_patch(Circle(jt.point, 0.04, fc="none", ec=RED, lw=2.4 if jt.fails else 1.4, zorder=7))
    ax.plot([sc.zmp_z], [0.0], marker="^", ms=10, color=RED, mec="white", ls="none", zorder=8, label="ZMP")
    ax.plot([sc.com[0]], [sc.com[1]], marker="o", ms=10, mfc="white", mec="black", mew=1.4, ls="none", zorder=8,
            label="centre of mass (dotted: its plumb line)")
    ax.plot([sc.com[0], sc.com[0]], [0.0, sc.com[1]], color="0.25", ls=":", lw=1.1, zorder=2)


def _stick_legend(fig, ax) -> None:
    """One legend under the postures: the marks of :func:`_stick` (from ``ax``) and the fatigue joints' circles (thin, thick: fails)."""
    from matplotlib.lines import Line2D

    handles = ax.get_legend_handles_labels()[0] + [
        Line2D([], [], marker="o", ms=9, mfc="none", mec=RED, mew=w, ls="none", label=what)
        for w, what in ((1.4, "fatigue joint"), (2.4, "fatigue joint that fails (last phase)"))]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8.5, frameon=False)


def plot_strategy_postures(result: StrategyResult, path: str | Path | None = None, *, urdf: str | Path | None = None):
    """The K postures side by side, each titled "phase k: start–end s" with each joint's TL (fractions). Failing joints (last phase) circled
    thicker, listed in red; ZMP: red triangle, COM: white circle; a legend of the marks beneath."""
    check_figure_path(path)
    ends, K = {s.index: s for s in strategy_segments(result) if s.kind == "phase"}, len(result.phases)
    scenes = [scene_of(phase_scene_result(result, k, urdf)) for k in range(K)]
    zs = [p[0] for sc in scenes for p in sc.points.values()] + [c[0] for sc in scenes for c in sc.box_corners]
    top = max(sc.head_center[1] + sc.head_radius for sc in scenes) + 0.08
    fig = new_figure("posture")
    fig.set_size_inches(0.6 + 3.6 * K, 5.4)
    axes = fig.subplots(1, K, squeeze=False, sharey=True)[0]
    for k, (ax, sc) in enumerate(zip(axes, scenes)):
        _stick(ax, sc)
        seg = ends.get(k)
        span = f"{seg.start_s:.1f}–{seg.end_s:.1f} s" if seg else "not reached"
        ax.set_title(f"phase {k + 1}: {span}", fontsize=11)
        for i, jt in enumerate(sc.joints):
            ax.text(0.03, 0.97 - 0.045 * i, f"{jt.name:<9s} TL {jt.target_load:.3f}", transform=ax.transAxes, va="top",
                    fontsize=8.5, family="monospace", color=RED if jt.fails else "0.15",
                    fontweight="bold" if jt.fails else "normal")
        ax.set(xlim=(min(zs) - 0.75, max(zs) + 0.15), ylim=(-0.08, top), xlabel="z, forward (m)")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.25)
    axes[0].set_ylabel("y, up (m)")
    _stick_legend(fig, axes[0])
    _suptitle(fig, result)
    return finish(fig, path)


def write_strategy_plots(result: StrategyResult, out_dir: str | Path, *, urdf: str | Path | None = None) -> list[Path]:
    """Write strategy.png, strategy.svg and strategy_postures.png into ``out_dir`` (:func:`~.figure.write_figures`: created if missing, all
    or nothing); the paths in that order."""
    out = figure_dir(out_dir)
    main, postures = plot_strategy(result), plot_strategy_postures(result, urdf=urdf)
    return write_figures(out, [("strategy.png", main), ("strategy.svg", main), ("strategy_postures.png", postures)])
