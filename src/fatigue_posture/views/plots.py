"""Figures of a solve result (:mod:`.figure`: a ``Figure`` returned, written when given a path).

* :func:`plot_fatigue`: one panel per fatigue joint of M_R, M_A, M_F, RC = M_A + M_R and TL over [0, T] (the paper's Figs. 4–8) from the
  exact 3CC simulator (:func:`fatigue_posture.results.fatigue_histories`); T dashed, every failing joint (the co-failing set, within 0.01 %
  of the first) a cross at its failure and a red title. :func:`plot_fatigue_joint` draws one joint.
* :func:`plot_summary`: endurance (optimizer and re-simulated), failing joint(s), solver status and the whole message, bars of RC(T) − TL
  per joint (the paper's Table 7 beside ours when the task is the paper's) and of each joint's endurance.
* :func:`write_plots`: all of them and the posture figure into a directory, all or nothing.
* :func:`plot_compartments`: one constant-load simulation (``fatigue-posture simulate --plot``).

An unsuccessful result is refused unless ``allow_failure=True``; its figures are then titled "NOT CONVERGED"."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..params import load_parameters
from ..results import SolveResult, fatigue_histories
from ..task import CO_FAILING_REL
from .figure import (RED, check_figure_path, check_plottable, compartment_curves, failure_cross, figure_bytes, figure_dir,
                     finish, first_to_fail, fmt_failure_condition, FAILURE_ZERO, fmt_seconds, fraction_axes, joint_panels, new_figure,
                     result_line, side_legend, status_title, write_figures)
from .posture_plot import posture_figure

__all__ = ["plot_fatigue", "plot_fatigue_joint", "plot_compartments", "plot_summary", "write_plots", "joint_order"]


def _horizon(result: SolveResult) -> float:
    T = float(result.endurance_s)
    if math.isfinite(T) and T > 0:
        return T
    finite = [t for t in result.joint_endurance_s.values() if math.isfinite(t) and t > 0]
    return 1.1 * max(finite) if finite else 600.0


def joint_order(result: SolveResult) -> list[str]:
    """Fatigue joints, first to fail first (the paper's figure order for its result)."""
    return first_to_fail(list(result.target_load), result.joint_endurance_s)


def _curves(ax, tr, tl: float) -> np.ndarray:
    t = np.asarray(tr.t, float)
    # TL under M_A: after the first seconds M_A holds TL exactly, so TL is a wide band beneath
    curves = {"TL": ([t[0], t[-1]], [tl, tl])} | {k: (t, np.asarray(getattr(tr, k), float)) for k in ("MR", "MF", "RC", "MA")}
    compartment_curves(ax, curves, gids=False)
    ax.set_xlim(0, t[-1])
    fraction_axes(ax)
    return t


def _fatigue_panel(ax, result: SolveResult, joint: str, tr, tl: float, legend: bool) -> None:
    t_end = _curves(ax, tr, tl)[-1]
    T = float(result.endurance_s)
    if math.isfinite(T) and T > 0:
        ax.axvline(T, color="0.4", ls=":", lw=1.4)
        ax.annotate(f"T = {T:.2f} s", (T, 1.02), xytext=(-4, 0), textcoords="offset points", ha="right", va="bottom", fontsize=9,
                    color="0.3")
    tj = float(result.joint_endurance_s.get(joint, math.inf))
    fails = joint == result.failing_joint or joint in result.failing_joints
    if math.isfinite(tj) and (fails or tj <= t_end * (1 + 1e-9)):
        failure_cross(ax, min(tj, t_end * (1 + CO_FAILING_REL)), tl)  # a co-failing joint: at the edge of the window
    fc = result.failure_condition.get(joint, math.nan)
    if joint == result.failing_joint:
        head, color = f"{joint}: fails first at {fmt_seconds(tj)}", RED
    elif joint in result.failing_joints:
        head, color = f"{joint}: fails with {result.failing_joint} at {fmt_seconds(tj)}", RED
    else:
        head, color = f"{joint}: endurance {fmt_seconds(tj)}", "black"
    ax.set_title(f"{head}\nTL = {tl:.3f}, RC(T) − TL = {fmt_failure_condition(fc)}", fontsize=10.5, color=color, loc="left")
    if legend:
        side_legend(ax)


def plot_fatigue(result: SolveResult, path: str | Path | None = None, *, n: int = 600, allow_failure: bool = False):
    """Five-panel figure of M_R, M_A, M_F, RC and TL over [0, T] (paper Figs. 4–8)."""
    check_figure_path(path)
    check_plottable(result, allow_failure)
    hist, joints = fatigue_histories(result, n=n, t_end=_horizon(result)), joint_order(result)
    fig = new_figure("fatigue")
    axes, key, handles = joint_panels(fig, len(joints))
    for ax, joint in zip(axes, joints):
        _fatigue_panel(ax, result, joint, hist[joint], float(hist[(joint, "TL")]), legend=False)
    handles.append(key.plot([], [], marker="X", ms=10, color=RED, ls="none", label="joint failure: RC = TL")[0])
    handles.append(key.plot([], [], color="0.4", ls=":", lw=1.4, label="endurance time T")[0])
    key.legend(handles=handles, loc="upper left", fontsize=10.5, frameon=False)
    co = [j for j in result.failing_joints if j != result.failing_joint]
    lines = [f"endurance T = {fmt_seconds(result.endurance_s)} (optimizer)",
             f"re-simulated: {fmt_seconds(result.resimulated_endurance_s)}",
             f"first to fail: {result.failing_joint}" + (f"\n  together with {', '.join(co)}" if co else ""),
             "exact 3CC solution at the held posture"]
    key.text(0.0, 0.27, "\n".join(lines), transform=key.transAxes, va="top", fontsize=10.5)
    title, color = status_title(result, f"Joint fatigue over the hold: {result_line(result)}")
    fig.suptitle(title, color=color, fontsize=13)
    return finish(fig, path)


def plot_fatigue_joint(result: SolveResult, joint: str, path: str | Path | None = None, *, n: int = 600, allow_failure: bool = False):
    """M_R, M_A, M_F, RC and TL of one fatigue joint over [0, T] (one of the paper's Figs. 4–8)."""
    check_figure_path(path)
    check_plottable(result, allow_failure)
    if joint not in result.target_load:
        raise InputError(f"{joint!r} is not a fatigue joint of this result; valid: {', '.join(result.target_load)}")
    hist, fig = fatigue_histories(result, n=n, t_end=_horizon(result)), new_figure("fatigue_joint")
    ax = fig.subplots()
    _fatigue_panel(ax, result, joint, hist[joint], float(hist[(joint, "TL")]), legend=True)
    title, color = status_title(result, f"{joint} fatigue: {result_line(result)}")
    fig.suptitle(title, color=color, fontsize=11.5)
    return finish(fig, path)


def plot_compartments(trajectory, target_load: float, endurance_s: float, joint: str, path: str | Path | None = None):
    """One joint's M_R, M_A, M_F, RC and TL from a :class:`~fatigue_posture.fatigue.Trajectory`. For a single constant-load simulation
    (``fatigue-posture simulate --plot``): the endurance time (RC falls to TL) is marked if it lies in the sampled window."""
    check_figure_path(path)
    t = np.asarray(trajectory.t, float)
    if t.size < 2 or not np.all(np.isfinite(t)):
        raise InputError("the trajectory needs at least two finite sample times")
    fig = new_figure("fatigue_joint")
    ax = fig.subplots()
    _curves(ax, trajectory, float(target_load))
    T = float(endurance_s)
    if math.isfinite(T) and T <= t[-1] * (1 + 1e-9):
        ax.axvline(T, color="0.4", ls=":", lw=1.4, label="endurance time")
        failure_cross(ax, T, target_load)
    side_legend(ax)
    held = "held forever" if math.isinf(T) else f"endurance {T:.2f} s"
    ax.set_title(f"{joint}: constant target load TL = {float(target_load):.3f}, {held}", fontsize=11, loc="left")
    return finish(fig, path)


def _paper_reference(result: SolveResult) -> dict | None:
    """The paper's Table 7 if the result's task is exactly the paper's (and its formulation's), else None."""
    p = load_parameters()
    try:
        same = result.task.is_paper_case(p)
    except (InputError, KeyError, TypeError):
        return None
    ref = p.paper_results.get("failure_condition") if same else None
    return dict(ref) if isinstance(ref, Mapping) and ref else None


def plot_summary(result: SolveResult, path: str | Path | None = None, *, allow_failure: bool = False):
    """Endurance, failing joint(s), solver status, and RC(T) − TL per joint (Table 7 analogue)."""
    check_figure_path(path)
    check_plottable(result, allow_failure)
    fig = new_figure("summary")
    left, right = fig.subfigures(1, 2, width_ratios=[0.36, 0.64])
    ax_fc, ax_e = right.subplots(1, 2, width_ratios=[1.25, 1.0])
    _summary_text(left, result)
    joints = joint_order(result)
    colors = [RED if j == result.failing_joint or j in result.failing_joints else "#4a78b0" for j in joints]
    _failure_condition_bars(ax_fc, result, joints, colors)
    _endurance_bars(ax_e, result, joints, colors)
    title, color = status_title(result, f"Summary: {result_line(result)}")
    fig.suptitle(title, color=color, fontsize=12.5)
    return finish(fig, path)


def _summary_text(fig, result: SolveResult) -> None:
    """The summary's table: result, formulation, task, endurance, re-simulation, failing joints, ZMP, solver; the message."""
    s, co = result.solver, [j for j in result.failing_joints if j != result.failing_joint]
    rel = result.relative_resimulation_error
    lines = [("result", "converged" if result.success else "NOT CONVERGED"), ("formulation", result.formulation),
             ("task", result_line(result).rsplit(",", 1)[0]), ("endurance T", f"{fmt_seconds(result.endurance_s)} (optimizer)"),
             ("re-simulated", f"{fmt_seconds(result.resimulated_endurance_s)} (exact 3CC)"),
             ("difference", f"{rel:.1e} relative" if math.isfinite(rel) else "n/a"), ("first to fail", result.failing_joint),
             ("fails with it", ", ".join(co) if co else "none (within 0.01 %)"), ("ZMP z", f"{result.zmp_z_m:.4f} m"),
             ("solver", str(s.get("status"))),
             ("iterations", f"{s.get('iterations')} in {float(s.get('wall_time_s', math.nan)):.3f} s wall time")]
    y = 0.90
    for k, v in lines:
        strong = k in ("result", "endurance T", "first to fail")
        fig.text(0.03, y, k, fontsize=10.5, va="top", color="0.4")
        fig.text(0.30, y, v, fontsize=10.5, va="top", color=RED if (k == "result" and not result.success) else "black",
                 fontweight="bold" if strong else "normal")
        y -= 0.072
    # the whole message: a failed run's reason is the point of the figure
    fig.text(0.03, y - 0.02, "\n".join(textwrap.wrap(result.message, 70)), fontsize=8.0, va="top", color="0.3")


def _failure_condition_bars(ax, result: SolveResult, joints: list[str], colors: list[str]) -> None:
    """Bars of RC(T) − TL per joint, the paper's Table 7 hatched beside them when the task is the paper's."""
    x = np.arange(len(joints))
    fc = np.array([result.failure_condition.get(j, math.nan) for j in joints], float)
    ref = _paper_reference(result)
    w = 0.38 if ref else 0.7
    off = w / 2 if ref else 0.0
    ax.bar(x - off, fc, w, color=colors, label="this result (exact 3CC at T)")
    for xi, v in zip(x, fc):
        y = max(v, 0.0) if math.isfinite(v) else 0.0
        ax.annotate(_bar_label(v), (xi - off, y), xytext=(0, 3), textcoords="offset points", ha="center", va="bottom", fontsize=8)
    values = list(fc)
    if ref:
        rv = np.array([ref.get(j, math.nan) for j in joints], float)
        values += list(rv)
        ax.bar(x + off, rv, w, fc="none", ec="0.3", hatch="//", label="paper, Table 7")
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(x, joints, rotation=30)
    ax.set_ylabel("RC(T) − TL")
    ax.set_title("Failure condition at T (Table 7 analogue)\n0 = the joint fails at T", fontsize=10.5)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8.5, loc="upper left")
    top = max(float(np.nanmax(values)) if values else 0.0, 1e-3)
    bottom = min(float(np.nanmin(values)) if values else 0.0, 0.0)
    ax.set_ylim(bottom * 1.2 - 0.02 * top, top * 1.45)


def _bar_label(v: float) -> str:
    """A failure condition over its bar, short and level: "0" at the failure (below 5e-7), 3 significant digits, scientific below 1e-3."""
    if not math.isfinite(v):
        return "n/a"
    return "0" if abs(v) < FAILURE_ZERO else f"{v:.1e}" if abs(v) < 1e-3 else f"{v:.3g}"


def _endurance_bars(ax, result: SolveResult, joints: list[str], colors: list[str]) -> None:
    """Bars of each joint's exact endurance (∞ capped above the others), T dotted."""
    x = np.arange(len(joints))
    te = np.array([result.joint_endurance_s.get(j, math.inf) for j in joints], float)
    T, finite = float(result.endurance_s), te[np.isfinite(te)]
    cap = 1.25 * max(float(finite.max()) if finite.size else 0.0, T if math.isfinite(T) else 0.0, 1.0)
    ax.bar(x, np.where(np.isfinite(te), te, cap), 0.7, color=colors)
    for xi, v in zip(x, te):
        ax.annotate(f"{v:.1f}" if math.isfinite(v) else "∞", (xi, min(v, cap)), xytext=(0, 3), textcoords="offset points",
                    ha="center", fontsize=8.5)
    if math.isfinite(T):
        ax.axhline(T, color="0.3", ls=":", lw=1.3, label=f"T = {T:.2f} s")
        ax.legend(fontsize=8.5, loc="upper left")
    ax.set_xticks(x, joints, rotation=30)
    ax.set_ylabel("endurance (s)")
    ax.set_ylim(0, cap * 1.12)
    ax.set_title("Exact endurance of each joint\nat the held posture (s)", fontsize=10.5)
    ax.grid(axis="y", alpha=0.3)


def write_plots(result: SolveResult, out_dir: str | Path, *, allow_failure: bool = False, n: int = 600) -> list[Path]:
    """Write fatigue.png/.svg, fatigue_<joint>.png, posture.png/.svg and summary.png into ``out_dir``; the paths in order. All or nothing
    (:func:`~.figure.write_figures`): a failure at any point leaves no new file and the previous files as they were. ``out_dir`` is created
    if missing. InputError for an unsuccessful result unless ``allow_failure`` (the figures are then titled NOT CONVERGED)."""
    check_plottable(result, allow_failure)
    out, kw = figure_dir(out_dir), {"allow_failure": allow_failure}
    fatigue, posture = plot_fatigue(result, None, n=n, **kw), posture_figure(result, **kw)
    joints = [(f"fatigue_{j}.png", plot_fatigue_joint(result, j, None, n=n, **kw)) for j in joint_order(result)]
    return write_figures(out, [("fatigue.png", fatigue), ("fatigue.svg", fatigue), *joints, ("posture.png", posture),
                               ("posture.svg", posture), ("summary.png", plot_summary(result, None, **kw))], encode=figure_bytes)
