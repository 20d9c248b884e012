"""The sagittal stick figure of a result (the paper's Fig. 3), drawn from its :class:`~.scene.Scene`.

The segments between the named points, the head, the box (held level at the wrist: the task's size the clearance constraint keeps out of
the body; results without a box size: the URDF visual's size), the other local optima of the global search as dashed stick
figures, the ground line, the foot support segment [heel, toe], the ground reaction arrow pointing up to the ZMP, the ZMP, the combined
centre of mass with its plumb line and the wrist target; the fatigue joints circled in red and labelled with their TL (bold red: the joints
that fail). Equal axes, metres."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..results import SolveResult
from .figure import RED, check_figure_path, check_plottable, finish, fmt_seconds, new_figure, result_line, status_title
from .scene import Scene, scene_of

__all__ = ["posture_figure", "plot_posture", "ALT_COLORS"]

#: colours of the alternatives' dashed stick figures
ALT_COLORS = ("#2e7d32", "#ef6c00", "#6a1b9a", "#00838f")
#: lowest height of a joint label's centre, m: clear of the ground line (y = 0) and the band beneath it
LABEL_FLOOR_M = 0.07


def _spread(values: list[float], gap: float) -> list[float]:
    """Move sorted label heights apart by at least ``gap`` (keeps their order)."""
    order, out = np.argsort(values), np.array(values, float)
    for a, b in zip(order[:-1], order[1:]):
        if out[b] - out[a] < gap:
            out[b] = out[a] + gap
    return out.tolist()


def posture_figure(result: SolveResult, *, allow_failure: bool = False):
    """The stick figure as a matplotlib ``Figure`` (module docstring)."""
    check_plottable(result, allow_failure)
    sc, fig = scene_of(result), new_figure("posture")
    ax = fig.subplots()
    zhi = _draw_ground(ax, sc)
    _draw_alternatives(ax, result, sc)
    pts = _draw_body(ax, sc)
    # fatigue joints, circled in red (as in the paper's Fig. 3), labelled on the left
    label_z = float(pts[:, 0].min()) - 0.2
    _draw_joints(ax, sc, label_z)
    L = _draw_forces(ax, sc)
    ytop = max(float(pts[:, 1].max()), sc.head_center[1] + sc.head_radius) + 0.12
    ax.set_xlim(label_z - 0.4, zhi)
    ax.set_ylim(-L - 0.1, ytop)
    ax.set_aspect("equal", adjustable="box")
    ax.set(xlabel="z, forward (m)", ylabel="y, up (m)")
    ax.grid(alpha=0.25)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=9, frameon=False)
    failing = ", ".join(result.failing_joints) or result.failing_joint or "none"
    T = fmt_seconds(result.endurance_s)
    title, color = status_title(result, f"Optimal posture: {result_line(result)}\nendurance T = {T}, failing: {failing}")
    ax.set_title(title, color=color, fontsize=11)
    return fig


def _draw_ground(ax, sc: Scene) -> float:
    """The ground line (hatched below) and the foot support; returns the right end of the ground (m)."""
    zs = [p[0] for p in sc.points.values()] + list(sc.box_corners[:, 0])
    zlo, zhi = min(zs) - 0.55, max(zs) + 0.3
    ax.plot([zlo, zhi], [0, 0], color="0.35", lw=1.5, zorder=1)
    ax.fill_between([zlo, zhi], [0, 0], [-0.035, -0.035], color="0.85", hatch="///", edgecolor="0.6", lw=0, zorder=0)
    # just under the ground line, so the foot segments do not hide it
    ax.plot(sc.support, [-0.014, -0.014], color="#1f5fd0", lw=7, solid_capstyle="butt", zorder=2,
            label=f"foot support [heel, toe] = [{sc.support[0]:.2f}, {sc.support[1]:.2f}] m")
    return zhi


def _draw_alternatives(ax, result: SolveResult, sc: Scene) -> None:
    """The other local optima of the global search, thin and dashed behind the answer."""
    for k, alt in enumerate(getattr(result, "alternatives", None) or []):
        frames = alt.get("frames") if isinstance(alt, dict) else None
        if not isinstance(frames, dict):
            continue
        ap = {n: (float(p["z"]), float(p["y"])) for n, p in frames.items() if isinstance(p, dict)}
        label = f"alternative {k + 1}: {fmt_seconds(alt.get('endurance_s', float('nan')))} ({'/'.join(alt.get('failing_joints', []))})"
        for n_seg, (a, b) in enumerate(sc.segments):
            if a in ap and b in ap:
                ax.plot([ap[a][0], ap[b][0]], [ap[a][1], ap[b][1]], color=ALT_COLORS[k % len(ALT_COLORS)], lw=2, ls="--",
                        alpha=0.8, zorder=2, label=label if n_seg == 0 else None)


def _draw_body(ax, sc: Scene) -> np.ndarray:
    """Head, segments, named points and the box; returns the points (z, y), m."""
    from matplotlib.patches import Circle, Polygon

    skin, bone = "#e8b89a", "#3a3a4a"
    ax.add_patch(Circle(tuple(sc.head_center), sc.head_radius, fc=skin, ec=bone, lw=2, zorder=3))
    for a, b in sc.segments:
        pa, pb = sc.points[a], sc.points[b]
        ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color=bone, lw=6, solid_capstyle="round", zorder=4)
    pts = np.array(list(sc.points.values()))
    ax.plot(pts[:, 0], pts[:, 1], "o", ms=5, mfc="white", mec=bone, mew=1.2, ls="none", zorder=5)
    box_label = f"box {sc.box_mass_kg:g} kg" if sc.box_mass_kg is not None else "box"
    ax.add_patch(Polygon(sc.box_corners, closed=True, fc="#a0703c", ec="#5a3a1a", lw=1.5, alpha=0.9, zorder=6, label=box_label))
    return pts


def _draw_joints(ax, sc: Scene, label_z: float) -> None:
    """The fatigue joints circled in red, their names and TL at ``label_z`` (bold red: the joints that fail)."""
    from matplotlib.patches import Circle

    heights = _spread([max(j.point[1], LABEL_FLOOR_M) for j in sc.joints], 0.075)  # an ankle's label above the ground band
    for j, hy in zip(sc.joints, heights):
        p = j.point
        ax.add_patch(Circle(tuple(p), 0.045, fc="none", ec=RED, lw=2.2, zorder=7))
        ax.annotate(f"{j.name}  TL {j.target_load:.2f}", xy=(p[0] - 0.045, p[1]), xytext=(label_z, hy),
                    ha="right", va="center", fontsize=9.5, color=RED if j.fails else "0.2",
                    fontweight="bold" if j.fails else "normal", bbox=dict(fc="white", ec="none", pad=1.0, alpha=0.85),
                    arrowprops=dict(arrowstyle="-", color="0.6", lw=0.8, shrinkA=2, shrinkB=0), zorder=8)


def _draw_forces(ax, sc: Scene) -> float:
    """The ground reaction arrow up to the ZMP, the ZMP, the COM with its plumb line, the wrist target; returns the arrow's length."""
    from matplotlib.patches import FancyArrowPatch

    zmp, fy = sc.zmp_z, sc.ground_force_y
    L = max(0.1, abs(fy) * 0.25 / 1000.0)
    ax.add_patch(FancyArrowPatch((zmp, -L - 0.04), (zmp, -0.005), arrowstyle="-|>", mutation_scale=22, color=RED, lw=2.5, zorder=9))
    ax.text(zmp + 0.03, -0.5 * L - 0.04, f"ground reaction\n{fy:.0f} N", color=RED, fontsize=9.5, va="center")
    ax.plot([zmp], [0], marker="^", ms=11, color=RED, mec="white", mew=1, ls="none", zorder=10, label=f"ZMP z = {zmp:.3f} m")
    com = sc.com
    ax.plot([com[0], com[0]], [0, com[1]], color="0.25", ls=":", lw=1.3, zorder=2)
    ax.plot([com[0]], [com[1]], marker="o", ms=13, mfc="white", mec="black", mew=1.6, ls="none", zorder=10,
            label=f"centre of mass ({com[0]:.3f}, {com[1]:.3f}) m")
    ax.plot([com[0]], [com[1]], marker="+", ms=13, color="black", mew=1.6, ls="none", zorder=11)
    if sc.wrist_target is not None:
        wz, wy = sc.wrist_target
        ax.plot([wz], [wy], marker="x", ms=9, color="#7b1fa2", mew=2, ls="none", zorder=12, label=f"wrist target ({wz:g}, {wy:g}) m")
    ax.plot([], [], marker="o", ms=9, mfc="none", mec=RED, mew=2, ls="none", label="fatigue joint (TL = target load)")
    return L


def plot_posture(result: SolveResult, path: str | Path | None = None, *, allow_failure: bool = False):
    """The stick figure; written to ``path`` (PNG, SVG, PDF) when given. Returns the ``Figure``."""
    check_figure_path(path)
    return finish(posture_figure(result, allow_failure=allow_failure), path)
