"""Figures of a solve result (matplotlib, no GUI): fatigue histories, posture, summary.

Every function takes a :class:`~fatigue_posture.results.SolveResult` (never
solver state) and a path; the format follows the suffix (``.png``,
``.svg``, ``.pdf``). Figures have fixed pixel sizes (:data:`FIGURE_SIZES_PX`
at :data:`DPI`), so scripted checks can rely on them.

* :func:`plot_fatigue`: five panels, one per fatigue joint, of M_R, M_A,
  M_F, RC = M_A + M_R and TL over [0, T] (the paper's Figs. 4–8), from the
  exact 3CC simulator (:func:`fatigue_posture.solve.fatigue_histories`);
  the endurance time T is a dashed line, each joint's own failure
  (RC = TL) within [0, T] a cross, the first to fail has a red title.
  :func:`plot_fatigue_joint` draws one joint.
* :func:`plot_posture`: the sagittal stick figure (the paper's Fig. 3): the
  segments between the named points, the head circle and the box of the
  URDF's visuals (the head sphere on the trunk link; the box on the
  ``wrist`` link, drawn attached to the forearm exactly as the 3D viewer
  shows it; without a readable URDF: a 0.11 m head 0.691 m up the trunk
  and a 0.30 m × 0.25 m box), the ground line, the foot support segment
  [heel, toe], the ground reaction arrow pointing up to the ZMP, the ZMP,
  the combined centre of mass with its plumb line and the wrist target;
  the fatigue joints circled in red and labelled with their TL. Equal
  axes, metres.
* :func:`plot_summary`: endurance (optimizer and re-simulated), failing
  joint(s), solver status, and bars of the failure conditions RC(T) − TL
  per joint (the paper's Table 7, shown next to ours when the task is the
  paper's) and of each joint's endurance.
* :func:`write_plots`: all of them into a directory.
* :func:`plot_compartments`: one constant-load simulation (a
  :class:`~fatigue_posture.fatigue.Trajectory`; ``fatigue-posture simulate --plot``).

An unsuccessful result (``success`` False) is refused with a ValueError
unless ``allow_failure=True``; its figures are then titled
"NOT CONVERGED".
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .results import SolveResult, atomic_write

__all__ = [
    "DPI",
    "FIGURE_SIZES_PX",
    "plot_fatigue",
    "plot_fatigue_joint",
    "plot_compartments",
    "plot_posture",
    "plot_summary",
    "write_plots",
    "check_plottable",
]

DPI = 100
#: Pixel size (width, height) of each figure kind at :data:`DPI`.
FIGURE_SIZES_PX = {
    "fatigue": (1200, 1050),
    "fatigue_joint": (800, 500),
    "posture": (800, 960),
    "summary": (1300, 520),
}

#: Named point at which each fatigue joint sits (the spine joint is at the pelvis).
JOINT_POINT = {"spine": "pelvis", "shoulder": "shoulder", "elbow": "elbow", "hip": "hip", "knee": "knee", "ankle": "ankle", "mtp": "ball"}

#: Segments of the stick figure: (from point, to point).
SEGMENTS = (
    ("pelvis", "shoulder"),
    ("shoulder", "elbow"),
    ("elbow", "wrist"),
    ("hip", "knee"),
    ("knee", "ankle"),
    ("heel", "ankle"),
    ("ankle", "ball"),
    ("ball", "toe"),
)

DEFAULT_HEAD = (0.11, 0.691)  # radius, distance up the trunk from the pelvis, m
DEFAULT_BOX = (0.30, 0.25)  # depth (forward), height, m

_STYLE = {
    "MA": dict(color="#1f5fd0", lw=2.0, ls="-", label=r"$M_A$ active"),
    "MR": dict(color="#2a9d3a", lw=1.8, ls="--", label=r"$M_R$ resting"),
    "MF": dict(color="#d62728", lw=1.8, ls="--", label=r"$M_F$ fatigued"),
    "RC": dict(color="#111111", lw=2.4, ls="-", label=r"$RC = M_A + M_R$"),
    "TL": dict(color="#ff8c00", lw=5.0, ls="-", label=r"$TL$ target load"),
}
_RED = "#d62728"


def _figure(kind: str):
    from matplotlib.figure import Figure

    w, h = FIGURE_SIZES_PX[kind]
    return Figure(figsize=(w / DPI, h / DPI), dpi=DPI, layout="constrained")


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"cannot write {path}: directory {path.parent} does not exist")
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("png", "svg", "pdf"):
        raise ValueError(f"unsupported figure format {path.suffix!r} for {path}; use .png, .svg or .pdf")
    import matplotlib

    # no timestamps and fixed SVG ids: the same result gives the same file; SVG text stays text
    meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "fatigue-posture"}):
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format=fmt, metadata=meta))


def check_plottable(result: SolveResult, allow_failure: bool = False) -> None:
    """Raise ValueError (one line) for an unsuccessful result unless ``allow_failure``."""
    if not isinstance(result, SolveResult):
        raise TypeError(f"expected a SolveResult, got {type(result).__name__}")
    if not result.success and not allow_failure:
        raise ValueError(
            f"refusing to plot an unsuccessful result ({result.message}); "
            "pass allow_failure=True (CLI: --allow-failure) to plot the solver's last iterate, titled NOT CONVERGED"
        )


def _status_title(result: SolveResult, text: str) -> tuple[str, str]:
    if result.success:
        return text, "black"
    return f"NOT CONVERGED: the solver's last iterate, not an optimum\n{text}", _RED


def _task(result: SolveResult) -> dict:
    inputs = result.inputs if isinstance(result.inputs, dict) else {}
    task = inputs.get("task", {})
    return task if isinstance(task, dict) else {}


def _fmt_fc(v: float) -> str:
    """A failure condition with 6 decimals, without a "-0.000000"."""
    return f"{0.0 if abs(v) < 5e-7 else v:.6f}"


def _fmt_s(t: float) -> str:
    return f"{t:.2f} s" if math.isfinite(t) else "∞ (never fails)"


# ------------------------------------------------------------------ fatigue
def _horizon(result: SolveResult) -> float:
    T = float(result.endurance_time_s)
    if math.isfinite(T) and T > 0:
        return T
    finite = [t for t in result.joint_endurance_s.values() if math.isfinite(t) and t > 0]
    return 1.1 * max(finite) if finite else 600.0


def _joint_order(result: SolveResult) -> list[str]:
    """Fatigue joints, first to fail first (the paper's figure order for its result)."""
    joints = list(result.target_load)
    return sorted(joints, key=lambda j: (result.joint_endurance_s.get(j, math.inf), joints.index(j)))


def _histories(result: SolveResult, n: int):
    from .solve import fatigue_histories

    return fatigue_histories(result, n=n, t_end=_horizon(result))


def _curves(ax, tr, tl: float) -> np.ndarray:
    t = np.asarray(tr.t, float)
    # TL under M_A: after the first seconds M_A holds TL exactly, so TL is a wide band beneath
    ax.plot([t[0], t[-1]], [tl, tl], **_STYLE["TL"], alpha=0.55, zorder=1)
    for key in ("MR", "MF", "RC", "MA"):
        ax.plot(t, np.asarray(getattr(tr, key), float), **_STYLE[key], zorder=2)
    ax.set_xlim(0, t[-1])
    ax.set_ylim(0, 1.08)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("fraction of maximum torque")
    ax.grid(alpha=0.3)
    return t


def _fatigue_panel(ax, result: SolveResult, joint: str, tr, tl: float, legend: bool) -> None:
    t = _curves(ax, tr, tl)
    T = float(result.endurance_time_s)
    t_end = t[-1]
    if math.isfinite(T) and T > 0:
        ax.axvline(T, color="0.4", ls=":", lw=1.4)
        ax.annotate(f"T = {T:.2f} s", (T, 1.02), xytext=(-4, 0), textcoords="offset points", ha="right", va="bottom", fontsize=9, color="0.3")
    tj = float(result.joint_endurance_s.get(joint, math.inf))
    if math.isfinite(tj) and tj <= t_end * (1 + 1e-9):
        ax.plot([tj], [tl], marker="X", ms=10, color=_RED, mec="white", mew=1.0, ls="none", zorder=5, clip_on=False, label="RC = TL (failure)")
    first = joint == result.failing_joint
    together = joint in result.co_failing_joints and not first
    fc = result.failure_condition.get(joint, math.nan)
    if first:
        head, color = f"{joint}: fails first at {_fmt_s(tj)}", _RED
    elif together:
        head, color = f"{joint}: fails with {result.failing_joint} at {_fmt_s(tj)}", _RED
    else:
        head, color = f"{joint}: endurance {_fmt_s(tj)}", "black"
    ax.set_title(f"{head}\nTL = {tl:.3f}, RC(T) − TL = {_fmt_fc(fc)}", fontsize=10.5, color=color, loc="left")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)


def _result_line(result: SolveResult) -> str:
    task = _task(result)
    box = task.get("box_mass")
    wz, wy = task.get("wrist_z"), task.get("wrist_y")
    parts = []
    if isinstance(box, (int, float)):
        parts.append(f"box {box:g} kg")
    if isinstance(wz, (int, float)) and isinstance(wy, (int, float)):
        parts.append(f"wrist at ({wz:g}, {wy:g}) m")
    parts.append(f"{result.formulation} formulation")
    return ", ".join(parts)


def plot_fatigue(result: SolveResult, path: str | Path, *, n: int = 600, allow_failure: bool = False) -> Path:
    """Five-panel figure of M_R, M_A, M_F, RC and TL over [0, T] (paper Figs. 4–8)."""
    check_plottable(result, allow_failure)
    hist = _histories(result, n)
    joints = _joint_order(result)
    fig = _figure("fatigue")
    cols = 2
    rows = max(1, math.ceil((len(joints) + 1) / cols))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True).ravel()
    for ax, joint in zip(axes, joints):
        _fatigue_panel(ax, result, joint, hist[joint], float(hist[(joint, "TL")]), legend=False)
    for ax in axes[len(joints) + 1 :]:
        ax.set_visible(False)
    key = axes[len(joints)]
    key.axis("off")
    handles = [key.plot([], [], **_STYLE[k])[0] for k in ("MA", "MR", "MF", "RC", "TL")]
    handles.append(key.plot([], [], marker="X", ms=10, color=_RED, ls="none", label="joint failure: RC = TL")[0])
    handles.append(key.plot([], [], color="0.4", ls=":", lw=1.4, label="endurance time T")[0])
    key.legend(handles=handles, loc="upper left", fontsize=10.5, frameon=False)
    co = [j for j in result.co_failing_joints if j != result.failing_joint]
    lines = [
        f"endurance T = {_fmt_s(result.endurance_time_s)} (optimizer)",
        f"re-simulated: {_fmt_s(result.resimulated_endurance_time_s)}",
        f"first to fail: {result.failing_joint}" + (f"\n  together with {', '.join(co)}" if co else ""),
        "exact 3CC solution at the held posture",
    ]
    key.text(0.0, 0.27, "\n".join(lines), transform=key.transAxes, va="top", fontsize=10.5)
    title, color = _status_title(result, f"Joint fatigue over the hold: {_result_line(result)}")
    fig.suptitle(title, color=color, fontsize=13)
    for ax in axes[: len(joints)]:
        ax.xaxis.set_tick_params(labelbottom=True)
    return _save(fig, path)


def plot_fatigue_joint(result: SolveResult, joint: str, path: str | Path, *, n: int = 600, allow_failure: bool = False) -> Path:
    """M_R, M_A, M_F, RC and TL of one fatigue joint over [0, T] (one of the paper's Figs. 4–8)."""
    check_plottable(result, allow_failure)
    if joint not in result.target_load:
        raise ValueError(f"{joint!r} is not a fatigue joint of this result; valid: {', '.join(result.target_load)}")
    hist = _histories(result, n)
    fig = _figure("fatigue_joint")
    ax = fig.subplots()
    _fatigue_panel(ax, result, joint, hist[joint], float(hist[(joint, "TL")]), legend=True)
    title, color = _status_title(result, f"{joint} fatigue: {_result_line(result)}")
    fig.suptitle(title, color=color, fontsize=11.5)
    return _save(fig, path)


def plot_compartments(trajectory, target_load: float, endurance_time_s: float, joint: str, path: str | Path) -> Path:
    """One joint's M_R, M_A, M_F, RC and TL from a :class:`~fatigue_posture.fatigue.Trajectory`.

    For a single constant-load simulation (``fatigue-posture simulate --plot``):
    the endurance time (RC falls to TL) is marked if it lies in the sampled window.
    """
    t = np.asarray(trajectory.t, float)
    if t.size < 2 or not np.all(np.isfinite(t)):
        raise ValueError("the trajectory needs at least two finite sample times")
    fig = _figure("fatigue_joint")
    ax = fig.subplots()
    _curves(ax, trajectory, float(target_load))
    T = float(endurance_time_s)
    if math.isfinite(T) and T <= t[-1] * (1 + 1e-9):
        ax.axvline(T, color="0.4", ls=":", lw=1.4, label="endurance time")
        ax.plot([T], [target_load], marker="X", ms=10, color=_RED, mec="white", mew=1.0, ls="none", zorder=5, clip_on=False,
                label="RC = TL (failure)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)
    held = "held forever" if math.isinf(T) else f"endurance {T:.2f} s"
    ax.set_title(f"{joint}: constant target load TL = {float(target_load):.3f}, {held}", fontsize=11, loc="left")
    return _save(fig, path)


# ------------------------------------------------------------------ posture
@dataclass(frozen=True)
class _Visuals:
    head_radius: float
    head_offset: float
    box_depth: float
    box_height: float
    from_urdf: bool


def _urdf_visuals(result: SolveResult) -> _Visuals:
    """Head sphere (trunk link) and box (wrist link) of the result's URDF, or the documented defaults."""
    inputs = result.inputs if isinstance(result.inputs, dict) else {}
    path = inputs.get("urdf")
    head, box, found = DEFAULT_HEAD, DEFAULT_BOX, False
    try:
        if not path or not Path(path).is_file():
            from .model import default_urdf_path

            if path and Path(path).name != default_urdf_path().name:
                raise FileNotFoundError(path)
            path = default_urdf_path()
        root = ET.parse(str(path)).getroot()
        for link in root.iter("link"):
            for vis in link.iter("visual"):
                geom = vis.find("geometry")
                origin = vis.find("origin")
                xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
                if link.get("name") == "trunk" and geom is not None and geom.find("sphere") is not None:
                    head = (float(geom.find("sphere").get("radius")), xyz[1])
                    found = True
                if link.get("name") == "wrist" and geom is not None and geom.find("box") is not None:
                    sx, sy, sz = (float(v) for v in geom.find("box").get("size").split())
                    box = (sz, sy)
                    found = True
    except (OSError, ET.ParseError, TypeError, ValueError, AttributeError):
        pass
    return _Visuals(head[0], head[1], box[0], box[1], found)


def _pt(result: SolveResult, name: str) -> np.ndarray:
    p = result.frames[name]
    return np.array([float(p["z"]), float(p["y"])])


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(*v))
    return v / n if n > 0 else np.array([0.0, 1.0])


def _posture_geometry(result: SolveResult) -> dict:
    """Head centre, box corners and the other derived shapes in (z, y), m."""
    vis = _urdf_visuals(result)
    pelvis, shoulder = _pt(result, "pelvis"), _pt(result, "shoulder")
    head_c = pelvis + vis.head_offset * _unit(shoulder - pelvis)
    wrist, elbow = _pt(result, "wrist"), _pt(result, "elbow")
    ey = -_unit(wrist - elbow)  # the wrist link's y axis points back up the forearm
    ez = np.array([ey[1], -ey[0]])  # its z axis (forward at zero rotation)
    hz, hy = 0.5 * vis.box_depth, 0.5 * vis.box_height
    box = np.array([wrist + sz * hz * ez + sy * hy * ey for sz, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return {"head": (head_c, vis.head_radius), "box": box, "visuals": vis}


def _spread(values: list[float], gap: float) -> list[float]:
    """Move sorted label heights apart by at least ``gap`` (keeps their order)."""
    order = np.argsort(values)
    out = np.array(values, float)
    for a, b in zip(order[:-1], order[1:]):
        if out[b] - out[a] < gap:
            out[b] = out[a] + gap
    return out.tolist()


def plot_posture(result: SolveResult, path: str | Path, *, allow_failure: bool = False) -> Path:
    """Sagittal stick figure with ground, support, ZMP, ground reaction and COM (paper Fig. 3)."""
    from matplotlib.patches import Circle, FancyArrowPatch, Polygon

    check_plottable(result, allow_failure)
    geo = _posture_geometry(result)
    fig = _figure("posture")
    ax = fig.subplots()
    skin, bone = "#e8b89a", "#3a3a4a"

    # ground and support
    zs = [p["z"] for p in result.frames.values()] + list(geo["box"][:, 0])
    zlo, zhi = min(zs) - 0.55, max(zs) + 0.3
    ax.plot([zlo, zhi], [0, 0], color="0.35", lw=1.5, zorder=1)
    ax.fill_between([zlo, zhi], [0, 0], [-0.035, -0.035], color="0.85", hatch="///", edgecolor="0.6", lw=0, zorder=0)
    support = _task(result).get("support") or [result.frames["heel"]["z"], result.frames["toe"]["z"]]
    # just under the ground line, so the foot segments do not hide it
    ax.plot(support, [-0.014, -0.014], color="#1f5fd0", lw=7, solid_capstyle="butt", zorder=2,
            label=f"foot support [heel, toe] = [{support[0]:.2f}, {support[1]:.2f}] m")

    # body
    head_c, head_r = geo["head"]
    ax.add_patch(Circle(head_c, head_r, fc=skin, ec=bone, lw=2, zorder=3))
    for a, b in SEGMENTS:
        pa, pb = _pt(result, a), _pt(result, b)
        ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color=bone, lw=6, solid_capstyle="round", zorder=4)
    pts = np.array([_pt(result, n) for n in result.frames])
    ax.plot(pts[:, 0], pts[:, 1], "o", ms=5, mfc="white", mec=bone, mew=1.2, ls="none", zorder=5)
    ax.add_patch(Polygon(geo["box"], closed=True, fc="#a0703c", ec="#5a3a1a", lw=1.5, alpha=0.9, zorder=6,
                         label=f"box {_task(result).get('box_mass', float('nan')):g} kg"))

    # fatigue joints, circled in red (as in the paper's Fig. 3), labelled on the left
    joints = [j for j in result.target_load if JOINT_POINT.get(j, j) in result.frames]
    label_z = float(pts[:, 0].min()) - 0.2
    heights = _spread([_pt(result, JOINT_POINT.get(j, j))[1] for j in joints], 0.075)
    for j, hy in zip(joints, heights):
        p = _pt(result, JOINT_POINT.get(j, j))
        ax.add_patch(Circle(p, 0.045, fc="none", ec=_RED, lw=2.2, zorder=7))
        bold = j in result.co_failing_joints or j == result.failing_joint
        ax.annotate(f"{j}  TL {result.target_load[j]:.2f}", xy=(p[0] - 0.045, p[1]), xytext=(label_z, hy),
                    ha="right", va="center", fontsize=9.5, color=_RED if bold else "0.2",
                    fontweight="bold" if bold else "normal", bbox=dict(fc="white", ec="none", pad=1.0, alpha=0.85),
                    arrowprops=dict(arrowstyle="-", color="0.6", lw=0.8, shrinkA=2, shrinkB=0), zorder=8)

    # ground reaction at the ZMP, COM
    zmp = float(result.zmp_z_m)
    fy = float(result.ground_reaction.get("fy", 0.0))
    L = max(0.1, abs(fy) * 0.25 / 1000.0)
    ax.add_patch(FancyArrowPatch((zmp, -L - 0.04), (zmp, -0.005), arrowstyle="-|>", mutation_scale=22, color=_RED, lw=2.5, zorder=9))
    ax.text(zmp + 0.03, -0.5 * L - 0.04, f"ground reaction\n{fy:.0f} N", color=_RED, fontsize=9.5, va="center")
    ax.plot([zmp], [0], marker="^", ms=11, color=_RED, mec="white", mew=1, ls="none", zorder=10, label=f"ZMP z = {zmp:.3f} m")
    com = np.array([float(result.com["z"]), float(result.com["y"])])
    ax.plot([com[0], com[0]], [0, com[1]], color="0.25", ls=":", lw=1.3, zorder=2)
    ax.plot([com[0]], [com[1]], marker="o", ms=13, mfc="white", mec="black", mew=1.6, ls="none", zorder=10,
            label=f"centre of mass ({com[0]:.3f}, {com[1]:.3f}) m")
    ax.plot([com[0]], [com[1]], marker="+", ms=13, color="black", mew=1.6, ls="none", zorder=11)
    task = _task(result)
    if isinstance(task.get("wrist_z"), (int, float)) and isinstance(task.get("wrist_y"), (int, float)):
        ax.plot([task["wrist_z"]], [task["wrist_y"]], marker="x", ms=9, color="#7b1fa2", mew=2, ls="none", zorder=12,
                label=f"wrist target ({task['wrist_z']:g}, {task['wrist_y']:g}) m")
    ax.plot([], [], marker="o", ms=9, mfc="none", mec=_RED, mew=2, ls="none", label="fatigue joint (TL = target load)")

    ytop = max(float(pts[:, 1].max()), head_c[1] + head_r) + 0.12
    ax.set_xlim(label_z - 0.4, zhi)
    ax.set_ylim(-L - 0.1, ytop)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("z, forward (m)")
    ax.set_ylabel("y, up (m)")
    ax.grid(alpha=0.25)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=9, frameon=False)
    T = result.endurance_time_s
    title, color = _status_title(result, f"Optimal posture: {_result_line(result)}\nendurance T = {_fmt_s(T)}, {result.failing_joint} fails first")
    ax.set_title(title, color=color, fontsize=11)
    return _save(fig, path)


# ------------------------------------------------------------------ summary
def _paper_reference(result: SolveResult) -> dict | None:
    """The paper's Table 7 if the result's task is the paper's (box and wrist), else None."""
    try:
        from .params import load_parameters

        p = load_parameters()
    except Exception:  # noqa: BLE001 - the reference is optional
        return None
    task = _task(result)
    same = all(
        isinstance(task.get(k), (int, float)) and abs(task[k] - getattr(p.task, k)) < 1e-9 for k in ("box_mass", "wrist_z", "wrist_y")
    )
    ref = p.paper_results.get("failure_condition") if same else None
    return dict(ref) if ref else None


def plot_summary(result: SolveResult, path: str | Path, *, allow_failure: bool = False) -> Path:
    """Endurance, failing joint(s), solver status, and RC(T) − TL per joint (Table 7 analogue)."""
    check_plottable(result, allow_failure)
    fig = _figure("summary")
    left, right = fig.subfigures(1, 2, width_ratios=[0.36, 0.64])
    ax_fc, ax_e = right.subplots(1, 2, width_ratios=[1.25, 1.0])
    s = result.solver
    co = [j for j in result.co_failing_joints if j != result.failing_joint]
    rel = result.relative_resimulation_error
    task = _result_line(result).rsplit(",", 1)[0]
    lines = [
        ("result", "converged" if result.success else "NOT CONVERGED"),
        ("formulation", result.formulation),
        ("task", task),
        ("endurance T", f"{_fmt_s(result.endurance_time_s)} (optimizer)"),
        ("re-simulated", f"{_fmt_s(result.resimulated_endurance_time_s)} (exact 3CC)"),
        ("difference", f"{rel:.1e} relative" if math.isfinite(rel) else "n/a"),
        ("first to fail", result.failing_joint),
        ("fails with it", ", ".join(co) if co else "none (within 0.01 %)"),
        ("ZMP z", f"{result.zmp_z_m:.4f} m"),
        ("solver", str(s.get("status"))),
        ("iterations", f"{s.get('iterations')} in {float(s.get('wall_time_s', math.nan)):.3f} s wall time"),
    ]
    y = 0.90
    for k, v in lines:
        strong = k in ("result", "endurance T", "first to fail")
        left.text(0.03, y, k, fontsize=10.5, va="top", color="0.4")
        left.text(0.30, y, v, fontsize=10.5, va="top", color=_RED if (k == "result" and not result.success) else "black",
                  fontweight="bold" if strong else "normal")
        y -= 0.072
    msg = result.message if len(result.message) <= 150 else result.message[:147] + "..."
    words, row, rows = msg.split(), "", []
    for w_ in words:
        if len(row) + len(w_) > 62:
            rows.append(row)
            row = ""
        row = f"{row} {w_}".strip()
    rows.append(row)
    left.text(0.03, y - 0.02, "\n".join(rows), fontsize=8.5, va="top", color="0.3")

    joints = _joint_order(result)
    x = np.arange(len(joints))
    fc = np.array([result.failure_condition.get(j, math.nan) for j in joints], float)
    failing = [j == result.failing_joint or j in result.co_failing_joints for j in joints]
    colors = [_RED if f else "#4a78b0" for f in failing]
    ref = _paper_reference(result)
    w = 0.38 if ref else 0.7
    off = w / 2 if ref else 0.0
    ax_fc.bar(x - off, fc, w, color=colors, label="this result (exact 3CC at T)")
    for xi, v in zip(x, fc):
        ax_fc.annotate(_fmt_fc(v), (xi - off, max(v, 0.0)), xytext=(0, 3), textcoords="offset points",
                       ha="center", va="bottom", fontsize=8, rotation=90)
    values = list(fc)
    if ref:
        rv = np.array([ref.get(j, math.nan) for j in joints], float)
        values += list(rv)
        ax_fc.bar(x + off, rv, w, fc="none", ec="0.3", hatch="//", label="paper, Table 7")
    ax_fc.axhline(0, color="black", lw=0.8)
    ax_fc.set_xticks(x, joints, rotation=30)
    ax_fc.set_ylabel("RC(T) − TL")
    ax_fc.set_title("Failure condition at T (Table 7 analogue)\n0 = the joint fails at T", fontsize=10.5)
    ax_fc.grid(axis="y", alpha=0.3)
    ax_fc.legend(fontsize=8.5, loc="upper left")
    top = max(float(np.nanmax(values)) if values else 0.0, 1e-3)
    bottom = min(float(np.nanmin(values)) if values else 0.0, 0.0)
    ax_fc.set_ylim(bottom * 1.2 - 0.02 * top, top * 1.45)

    te = np.array([result.joint_endurance_s.get(j, math.inf) for j in joints], float)
    T = float(result.endurance_time_s)
    finite = te[np.isfinite(te)]
    cap = 1.25 * max(float(finite.max()) if finite.size else 0.0, T if math.isfinite(T) else 0.0, 1.0)
    ax_e.bar(x, np.where(np.isfinite(te), te, cap), 0.7, color=colors)
    for xi, v in zip(x, te):
        ax_e.annotate(f"{v:.1f}" if math.isfinite(v) else "∞", (xi, min(v, cap)), xytext=(0, 3), textcoords="offset points",
                      ha="center", fontsize=8.5)
    if math.isfinite(T):
        ax_e.axhline(T, color="0.3", ls=":", lw=1.3, label=f"T = {T:.2f} s")
        ax_e.legend(fontsize=8.5, loc="upper left")
    ax_e.set_xticks(x, joints, rotation=30)
    ax_e.set_ylabel("endurance (s)")
    ax_e.set_ylim(0, cap * 1.12)
    ax_e.set_title("Exact endurance of each joint\nat the held posture (s)", fontsize=10.5)
    ax_e.grid(axis="y", alpha=0.3)
    title, color = _status_title(result, f"Summary: {_result_line(result)}")
    fig.suptitle(title, color=color, fontsize=12.5)
    return _save(fig, path)


# ------------------------------------------------------------------ all
def write_plots(result: SolveResult, out_dir: str | Path, *, allow_failure: bool = False, n: int = 600) -> list[Path]:
    """Write fatigue.png/.svg, fatigue_<joint>.png, posture.png/.svg and summary.png into ``out_dir``.

    ``out_dir`` is created if missing (its parent must exist). Returns the
    written paths in that order. Raises ValueError for an unsuccessful
    result unless ``allow_failure`` (the figures are then titled NOT CONVERGED).
    """
    check_plottable(result, allow_failure)
    out = Path(out_dir)
    if not out.is_dir():
        if not out.parent.is_dir():
            raise ValueError(f"cannot create {out}: directory {out.parent} does not exist")
        out.mkdir()
    kw = {"allow_failure": allow_failure}
    paths = [
        plot_fatigue(result, out / "fatigue.png", n=n, **kw),
        plot_fatigue(result, out / "fatigue.svg", n=n, **kw),
    ]
    for joint in _joint_order(result):
        paths.append(plot_fatigue_joint(result, joint, out / f"fatigue_{joint}.png", n=n, **kw))
    paths.append(plot_posture(result, out / "posture.png", **kw))
    paths.append(plot_posture(result, out / "posture.svg", **kw))
    paths.append(plot_summary(result, out / "summary.png", **kw))
    return paths
