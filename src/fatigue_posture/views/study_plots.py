"""Plots of the studies (sweeps, maximum load, Monte Carlo) on matplotlib's Agg canvas (no pyplot), as PNG files.

* :func:`plot_endurance_vs_parameter`: endurance against a swept parameter (e.g. box mass), log scale, each point marked by the joints
  failing together; cases without an answer on the bottom axis, held-forever ones on the top.
* :func:`plot_endurance_map`: endurance over a grid of two swept parameters, log colour scale, cells without an answer grey, the failing
  joints' initials in each cell (stacked when they fail together; spelled out under the title).
* :func:`plot_endurance_over_cases`: endurance along the cases of a list sweep (axes varied together), their values as tick labels.
* :func:`plot_max_load_curve`: maximum box mass against required endurance.
* :func:`plot_endurance_histogram`: Monte Carlo endurance with percentile lines and how often each joint co-fails.
* :func:`plot_sweep`: picks the plot for a sweep's axes.

The optimum usually makes several joints fail together (within 0.01 %), its "first" a tie-break, so the plots show the set
(``failing_joints`` of the results table). Every function takes rows (dicts as in the results table), never a CSV path, returns a
``Figure`` and, given a path, writes it atomically into an existing directory."""

from __future__ import annotations

import math
from pathlib import Path
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from ..errors import InputError
from .figure import check_figure_path, finish

__all__ = ["plot_endurance_vs_parameter", "plot_endurance_vs_mass", "plot_endurance_map", "plot_max_load_curve",
           "plot_endurance_over_cases", "plot_endurance_histogram", "plot_sweep", "JOINT_STYLE", "GROUP_COLOURS", "group_style", "mark_points"]

#: colour and marker per fatigue joint (others get grey circles).
JOINT_STYLE = {"spine": ("tab:blue", "s"), "shoulder": ("tab:orange", "D"), "elbow": ("tab:red", "o"), "hip": ("tab:purple", "P"),
               "knee": ("tab:green", "^"), "ankle": ("tab:brown", "v")}
_LABELS = {"task.box_mass_kg": "box mass (kg)", "task.wrist_z_m": "wrist forward z (m)", "task.wrist_y_m": "wrist height y (m)",
           "subject.stature_m": "stature (m)", "subject.body_mass_kg": "body mass (kg)"}


def _finish(fig: Figure, path):
    """The figure laid out tight on an Agg canvas, written to ``path`` (image suffix, existing directory) at 120 dpi if given."""
    fig.tight_layout()
    FigureCanvasAgg(fig)
    return finish(fig, path, dpi=120)


def _co_failing(r: Mapping) -> list[str]:
    """The co-failing joints of a row (``failing_joints``: ``;``-joined text or a list), else its failing joint."""
    v = r.get("failing_joints")
    js = [j for j in v.split(";") if j] if isinstance(v, str) else [str(j) for j in v if j] if isinstance(v, (list, tuple)) else []
    return js or ([r["failing_joint"]] if r.get("failing_joint") else [])


#: colours of the sets of joints failing together (a star each), in order of appearance
GROUP_COLOURS = ("k", "tab:pink", "tab:olive", "tab:cyan", "0.45")


def group_style(js: Sequence[str], groups: dict, overflow: str = "tab:gray") -> tuple[str, str, str]:
    """(colour, marker, legend label) of a set of joints failing together: the joint's style alone, a star for a group. ``groups`` numbers
    the groups seen (updated here); past :data:`GROUP_COLOURS`, every group is one ``overflow`` star."""
    if len(js) == 1:
        color, marker = JOINT_STYLE.get(js[0], ("0.4", "o"))
        return color, marker, f"{js[0]} fails"
    key = " + ".join(sorted(js))
    k = groups.setdefault(key, len(groups))
    return (overflow, "*", "several joints fail together") if k >= len(GROUP_COLOURS) else (GROUP_COLOURS[k], "*", f"{key} fail together")


def mark_points(ax, points: Sequence[tuple[float, float, Sequence[str] | None]], top: float, groups: dict | None = None, *,
                ms: float = 6, forever: tuple[str, float] = ("tab:gray", 7), overflow: str = "tab:gray") -> None:
    """Points ``(x, y, the joints failing together)`` in their :func:`group_style`; without joints (held forever) a triangle at ``top`` of
    colour and size ``forever``. Each legend label once."""
    seen, groups = set(), {} if groups is None else groups
    for x, y, js in points:
        if js is None:
            ax.plot(x, top, "^", color=forever[0], ms=forever[1], clip_on=False, zorder=3, label=None if "" in seen else "held forever")
            seen.add("")
            continue
        color, marker, label = group_style(js, groups, overflow)
        ax.plot(x, y, marker, color=color, ms=9 if marker == "*" else ms, zorder=3, label=None if label in seen else label)
        seen.add(label)


def _initials(js: Sequence[str]) -> str:
    """Cell text of a co-failing set: the joints' first two letters, one per line (``"el\\nkn"``)."""
    if not js:
        return "?"
    return f"{len(js)}\njoints" if len(js) > 4 else "\n".join(j[:2] for j in sorted(js))  # alphabetical: order in a group is a tie-break


def _rows(rows) -> list[dict]:
    if isinstance(rows, (str, Path)):
        raise InputError("study plots take the rows of a results table (studies.table.read_table), not a file path")
    return list(rows)


def _endurance(r: Mapping) -> float:
    v = r.get("resimulated_endurance_s")
    return float(v) if v is not None else math.nan


def plot_endurance_vs_parameter(rows, path=None, column: str = "task.box_mass_kg", title: str | None = None, *,
                                ticks: Sequence[str] | None = None, xlabel: str | None = None):
    """Endurance (exact re-simulation) against the swept ``column`` of the results-table rows
    (:func:`fatigue_posture.studies.table.read_table`); marker = the co-failing joints. ``ticks``: the labels of x = 0, 1, …"""
    check_figure_path(path)
    rows = _rows(rows)
    if not rows or column not in rows[0]:
        raise InputError(f"no column {column!r} in the results table")
    rows = sorted(rows, key=lambda r: float(r[column]))
    ok = [r for r in rows if r["success"]]
    finite = [_endurance(r) for r in ok if math.isfinite(_endurance(r)) and _endurance(r) > 0]
    y_bottom, y_top = (min(finite) if finite else 1.0) / 3.0, (max(finite) if finite else 10.0) * 3.0
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot()
    xs = [float(r[column]) for r in ok if math.isfinite(_endurance(r))]
    ys = [_endurance(r) for r in ok if math.isfinite(_endurance(r))]
    ax.plot(xs, ys, "-", color="0.6", lw=1, zorder=1)
    points = [(float(r[column]), _endurance(r), _co_failing(r) or ["?"] if math.isfinite(_endurance(r)) else None) for r in ok]
    mark_points(ax, points, y_top)
    bad = [r for r in rows if not r["success"]]
    if bad:
        ax.plot([float(r[column]) for r in bad], [y_bottom] * len(bad), "x", color="k", ms=7, clip_on=False, zorder=3,
                label="no answer (no feasible posture found / not converged)")
    ax.set_yscale("log")
    ax.set_ylim(y_bottom, y_top)
    ax.set(xlabel=xlabel or _LABELS.get(column, column), ylabel="endurance time (s)")
    if ticks is not None:
        step = max(1, math.ceil(len(ticks) / 12))
        ax.set_xticks(range(0, len(ticks), step), list(ticks)[::step], fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title or f"Endurance against {_LABELS.get(column, column)}")
    return _finish(fig, path)


def plot_endurance_vs_mass(rows, path=None, column: str = "task.box_mass_kg"):
    """Endurance against box mass with the failing joint marked."""
    return plot_endurance_vs_parameter(rows, path, column, title="Endurance against box mass")


def plot_endurance_map(rows, path=None, x: str = "task.wrist_z_m", y: str = "task.wrist_y_m", title: str | None = None):
    """Endurance over a grid of two swept parameters (default: wrist z, y); log colour scale."""
    check_figure_path(path)
    rows = _rows(rows)
    if not rows or x not in rows[0] or y not in rows[0]:
        raise InputError(f"the results table needs columns {x!r} and {y!r}")
    xs, ys = sorted({float(r[x]) for r in rows}), sorted({float(r[y]) for r in rows})
    grid = np.full((len(ys), len(xs)), np.nan)
    failed = np.zeros((len(ys), len(xs)), bool)  # infeasible or not converged (grey); no case: white
    joint: dict[tuple[int, int], list[str] | str | None] = {}
    for r in rows:
        i, k = ys.index(float(r[y])), xs.index(float(r[x]))
        if r["success"]:
            t = _endurance(r)
            grid[i, k] = t if math.isfinite(t) else np.nan
            joint[(i, k)] = _co_failing(r) if math.isfinite(t) else "∞"
        else:
            failed[i, k] = True
            joint[(i, k)] = None

    def edges(v):
        v = np.asarray(v, float)
        if v.size == 1:
            return np.array([v[0] - 0.05, v[0] + 0.05])
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])

    fig = Figure(figsize=(7.0, 5.5))
    ax = fig.add_subplot()
    ex_, ey_ = edges(xs), edges(ys)
    if failed.any():
        ax.pcolormesh(ex_, ey_, np.ma.masked_where(~failed, np.ones_like(grid)), cmap="Greys", vmin=0, vmax=4, shading="flat")
    finite = grid[np.isfinite(grid) & (grid > 0)]
    if finite.size:
        norm = LogNorm(vmin=float(finite.min()), vmax=float(max(finite.max(), finite.min() * 1.01)))
        mesh = ax.pcolormesh(ex_, ey_, np.ma.masked_invalid(grid), cmap="viridis", norm=norm, shading="flat")
        fig.colorbar(mesh, ax=ax, label="endurance time (s)")
    for (i, k), j in joint.items():
        text = "×" if j is None else ("∞" if j == "∞" else _initials(j))
        size = 7 if j in (None, "∞") or len(j) <= 2 else 5.5
        ax.text(xs[k], ys[i], text, ha="center", va="center", fontsize=size, linespacing=0.95, color="w" if j not in (None, "∞") else "k")
    ax.set(xlabel=_LABELS.get(x, x), ylabel=_LABELS.get(y, y))
    what = "wrist positions" if {x, y} == {"task.wrist_z_m", "task.wrist_y_m"} else f"{_LABELS.get(x, x)} × {_LABELS.get(y, y)}"
    ax.set_title(f"{title or f'Endurance over {what}'}\n{_cell_key(list(joint.values()))}", fontsize=9.5)
    return _finish(fig, path)


def _cell_key(cells: list) -> str:
    """The caption of a map's cell texts: what they are, × and ∞ when drawn; on a line of its own the joints' abbreviations spelled out."""
    used = sorted({j for c in cells if isinstance(c, list) for j in c if j != "?"})
    marks = [m for m, v in (("×: no answer", None), ("∞: held forever", "∞")) if v in cells]
    key = "; ".join(["text: the joints failing together", *marks])
    return f"{key}\n" + ", ".join(f"{j[:2]} = {j}" for j in used) if used else key


def plot_max_load_curve(results: Sequence, path=None):
    """Maximum box mass against required endurance (``MaxLoadResult`` list)."""
    check_figure_path(path)
    ok = sorted((r for r in results if r.success), key=lambda r: r.required_endurance_s)
    if not ok:
        raise InputError("no successful maximum-load result to plot")
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot()
    ax.plot([r.required_endurance_s for r in ok], [r.box_mass_kg for r in ok], "-", color="0.5", lw=1)
    seen = set()
    groups: dict = {}
    for r in ok:
        js = list(r.limiting_joints) or ([r.failing_joint] if r.failing_joint else [])
        color, marker, group = group_style(js or ["?"], groups)  # one label per style: every marker has its legend entry
        label = f"{r.limiting}: {group.removesuffix(' fails').removesuffix(' fail together')}"
        ax.plot(r.required_endurance_s, r.box_mass_kg, marker, color=color, ms=9 if marker == "*" else 6,
                label=None if label in seen else label)
        seen.add(label)
    bad = [r for r in results if not r.success]
    for k, r in enumerate(bad):
        ax.axvline(r.required_endurance_s, color="k", ls=":", lw=0.8, label=None if k else "no answer (required time)")
    ax.set_xscale("log")
    ax.set(xlabel="required endurance time (s)", ylabel="maximum box mass (kg)")
    r0 = ok[0]
    ax.set_title(f"Maximum acceptable load, wrist ({r0.wrist_z_m:g}, {r0.wrist_y_m:g}) m")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, title="limited by (marker: the limiting joints)", title_fontsize=8)
    return _finish(fig, path)


def plot_endurance_histogram(mc, path=None, bins: int | None = None):
    """Histogram of Monte Carlo endurance times with percentile lines; ``mc``: an
    :class:`fatigue_posture.studies.uncertainty.UncertaintyResult` or a sequence of endurance times (s)."""
    check_figure_path(path)
    if hasattr(mc, "endurance_s"):
        values, summary = list(mc.endurance_s), mc.summary
    else:
        values, summary = list(mc), {}
    finite = np.array([v for v in values if math.isfinite(v)], float)
    if finite.size == 0:
        raise InputError("no finite endurance time to plot")
    pct = summary.get("percentiles_s") or {f"{q:g}": float(np.percentile(finite, q)) for q in (5, 25, 50, 75, 95)}
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot()
    ax.hist(finite, bins=bins or max(10, min(60, int(np.sqrt(finite.size)) * 2)), color="tab:blue", alpha=0.75, edgecolor="white")
    for q, v in pct.items():
        if math.isfinite(v):
            ax.axvline(v, color="k", ls="--" if q != "50" else "-", lw=1)
    nominal = summary.get("nominal_endurance_s")
    if nominal is not None and math.isfinite(nominal):
        ax.axvline(nominal, color="tab:red", lw=1.5, label=f"nominal {nominal:.1f} s")
    frac = summary.get("co_failing_fraction", {})
    if frac:
        ax.plot([], [], " ", label="co-failing in (share of samples): " + ", ".join(f"{j} {100 * f:.0f}%" for j, f in frac.items()))
    ax.set(xlabel="endurance time (s)", ylabel="samples")
    n = summary.get("samples", len(values))
    ax.set_title(f"Monte Carlo over F, R: {finite.size} of {n} samples")
    ax.set_ylim(0, ax.get_ylim()[1] * 1.35)  # room for the percentile labels and the legend
    for q, v in pct.items():
        if math.isfinite(v):
            ax.text(v, ax.get_ylim()[1] * 0.99, f"P{q}\n{v:.1f}", ha="center", va="top", fontsize=7,
                    bbox={"fc": "w", "ec": "none", "alpha": 0.8})
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False, ncol=1)
    return _finish(fig, path)


def plot_endurance_over_cases(rows, path=None, columns: Sequence[str] = ("task.wrist_z_m", "task.wrist_y_m"), title: str | None = None):
    """Endurance along the cases of a list sweep (its axes zipped): x the case's rank in ``case_index`` order (the rows' order where it is
    missing), each tick the case's values of ``columns``, one per line; markers as in :func:`plot_endurance_vs_parameter`."""
    rows = _rows(rows)
    if not rows or any(c not in rows[0] for c in columns):
        raise InputError(f"the results table needs columns {', '.join(map(repr, columns))}")
    rows = sorted(rows, key=lambda r: (r.get("case_index") is None, float(r.get("case_index") or 0)))  # stable without case_index
    ticks = ["\n".join(f"{float(r[c]):g}" for c in columns) for r in rows]
    names = [_LABELS.get(c, c) for c in columns]
    return plot_endurance_vs_parameter([{**r, "_case": k} for k, r in enumerate(rows)], path, "_case",
                                       title or f"Endurance along the {len(rows)} cases (the axes varied together)", ticks=ticks,
                                       xlabel="case (tick labels, top to bottom: " + ", ".join(names) + ")")


def plot_sweep(rows, sweep: Mapping, out_dir, stem: str = "sweep") -> dict:
    """The standard plot of a sweep (one axis: against it; two on a grid: a map; several zipped (``mode = "list"``): along the cases);
    ``{name: path}`` of the files written. InputError if no standard plot fits."""
    rows = _rows(rows)
    axes = list(sweep.get("axes", {})) or list(dict.fromkeys(p for c in sweep.get("cases", []) for p in c))
    numeric = [a for a in axes if rows and isinstance(rows[0].get(a), (int, float))]
    out = Path(out_dir)
    if len(numeric) > 1 and sweep.get("mode") == "list":
        plot_endurance_over_cases(rows, out / f"{stem}_endurance.png", numeric)
        return {f"{stem}_plot": out / f"{stem}_endurance.png"}
    if len(numeric) == 1:
        plot_endurance_vs_parameter(rows, out / f"{stem}_endurance.png", numeric[0])
        return {f"{stem}_plot": out / f"{stem}_endurance.png"}
    if len(numeric) == 2:
        x, y = ("task.wrist_z_m", "task.wrist_y_m") if set(numeric) == {"task.wrist_z_m", "task.wrist_y_m"} else numeric
        plot_endurance_map(rows, out / f"{stem}_map.png", x, y)
        return {f"{stem}_plot": out / f"{stem}_map.png"}
    raise InputError(f"no standard plot for {len(numeric)} numeric swept parameters")
