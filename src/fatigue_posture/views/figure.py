"""What every figure of a result shares: sizes, colours, saving, the refusal of unconverged results, common pieces.

Matplotlib's ``Figure`` is used directly (no pyplot, no global backend), so figures work headless, in worker processes and in notebooks.
Every plotting function returns its ``Figure`` and, given a path (``.png``, ``.svg``, ``.pdf``; an existing directory), also writes it
atomically (:func:`finish`). A set of figures is written whole or not at all (:func:`write_figures`): each is encoded in memory, then
:func:`fatigue_posture.io.write_files_together` puts them in place together (staged beside their targets, renamed in, rolled back on any
failure)."""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from ..errors import InputError
from ..io import atomic_write, check_output_file, write_files_together
from ..results import SolveResult

__all__ = ["DPI", "FIGURE_SIZES_PX", "STYLE", "RED", "new_figure", "save_figure", "figure_bytes", "check_figure_path",
           "check_plottable", "finish", "figure_dir", "write_figures", "failure_cross", "joint_panels",
           "compartment_curves", "side_legend", "fraction_axes", "status_title", "task_of", "fmt_failure_condition", "FAILURE_ZERO",
           "fmt_seconds", "result_line", "first_to_fail"]

DPI = 100
#: Pixel size (width, height) of each figure kind at :data:`DPI`.
FIGURE_SIZES_PX = {"fatigue": (1200, 1050), "fatigue_joint": (800, 500), "posture": (800, 960), "summary": (1300, 520)}
#: Line styles of the compartments, the residual capacity and the target load.
STYLE = {"MA": dict(color="#1f5fd0", lw=2.0, ls="-", label=r"$M_A$ active"),
         "MR": dict(color="#2a9d3a", lw=1.8, ls="--", label=r"$M_R$ resting"),
         "MF": dict(color="#d62728", lw=1.8, ls="--", label=r"$M_F$ fatigued"),
         "RC": dict(color="#111111", lw=2.4, ls="-", label=r"$RC = M_A + M_R$"),
         "TL": dict(color="#ff8c00", lw=5.0, ls="-", label=r"$TL$ target load")}
RED = "#d62728"
#: the first title line of a result without an answer
NOT_CONVERGED = "NOT CONVERGED: the solver's last iterate, not an optimum"


class _Outcome(Protocol):
    success: bool


def new_figure(kind: str):
    """A constrained-layout ``Figure`` of the pixel size of ``kind`` (:data:`FIGURE_SIZES_PX`)."""
    from matplotlib.figure import Figure

    w, h = FIGURE_SIZES_PX[kind]
    return Figure(figsize=(w / DPI, h / DPI), dpi=DPI, layout="constrained")


def check_figure_path(path) -> None:
    """Refuse a bad figure path (suffix, directory) before any drawing; ``None`` means "do not save"."""
    if path is not None:
        check_output_file(path, "figure", image=True)


def figure_bytes(fig, fmt: str, dpi: int = DPI) -> bytes:
    """``fig`` encoded as ``fmt`` (``png``, ``svg``, ``pdf``) in memory; reproducible bytes (no timestamps, fixed SVG ids: the same result
    gives the same file); SVG text stays text."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.canvas is None or type(fig.canvas).__name__ == "FigureCanvasBase":
        FigureCanvasAgg(fig)
    meta, buf = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt), io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "fatigue-posture"}):
        fig.savefig(buf, dpi=dpi, format=fmt, metadata=meta)
    return buf.getvalue()


def save_figure(fig, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` atomically; the format follows the suffix (.png, .svg, .pdf); reproducible bytes."""
    path = check_output_file(path, "figure", image=True)
    data = figure_bytes(fig, path.suffix.lstrip(".").lower(), dpi)
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def finish(fig, path: str | Path | None, dpi: int = DPI):
    """Return the figure, written to ``path`` (an image suffix, existing directory) when one is given."""
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def figure_dir(out_dir: str | Path) -> Path:
    """The directory a set of figures goes into; InputError if it is something else (checked before any drawing)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"cannot write plots into {out}: it is not a directory")
    return out


def write_figures(out_dir: str | Path, figures: Sequence[tuple[str, Any]],
                  encode: Callable[[Any, str], bytes] = figure_bytes) -> list[Path]:
    """Write the figures ``(file name, Figure)`` into ``out_dir`` (created if missing), each encoded as its suffix says (``encode``), all or
    nothing (module docstring); the paths in order."""
    return write_files_together(figure_dir(out_dir), {name: encode(fig, name.rsplit(".", 1)[1]) for name, fig in figures})


def joint_panels(fig, n: int):
    """Two columns of ``n`` joint panels (a shared time axis, each labelled) and the key panel after them; returns (the panels, the key
    panel (no axes), its handles: the compartment curves' styles)."""
    axes = fig.subplots(max(1, math.ceil((n + 1) / 2)), 2, squeeze=False, sharex=True).ravel()
    for ax in axes[:n]:
        ax.xaxis.set_tick_params(labelbottom=True)
    for ax in axes[n + 1:]:
        ax.set_visible(False)
    key = axes[n]
    key.axis("off")
    return list(axes[:n]), key, [key.plot([], [], **STYLE[k])[0] for k in ("MA", "MR", "MF", "RC", "TL")]


def failure_cross(ax, x: float, y: float, **kw):
    """The red cross of a joint's failure (RC = TL) at ``(x, y)``; ``kw`` override the style."""
    style = dict(marker="X", ms=10, color=RED, mec="white", mew=1.0, ls="none", zorder=5, clip_on=False, label="RC = TL (failure)")
    return ax.plot([x], [y], **(style | kw))


def compartment_curves(ax, curves: Mapping[str, tuple[Any, Any]], gids: bool = True) -> None:
    """The curves ``{key of STYLE: (x, y)}`` in their styles (TL a wide pale band beneath), each line's gid its key."""
    for key, (x, y) in curves.items():
        extra = dict(alpha=0.55, zorder=1) if key == "TL" else dict(zorder=2)
        ax.plot(x, y, **STYLE[key], **extra, gid=key if gids else None)


def fraction_axes(ax) -> None:
    """The axes of compartment curves: time (s) against the fraction of maximum torque (0 … 1.08), a light grid."""
    ax.set_ylim(0.0, 1.08)
    ax.set(xlabel="time (s)", ylabel="fraction of maximum torque")
    ax.grid(alpha=0.3)


def side_legend(ax, **kw):
    """The legend to the right of the axes, without a frame."""
    return ax.legend(**(dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False) | kw))


def check_plottable(result: SolveResult, allow_failure: bool = False) -> None:
    """Raise InputError (one line) for an unsuccessful result unless ``allow_failure``."""
    if not isinstance(result, SolveResult):
        raise TypeError(f"expected a SolveResult, got {type(result).__name__}")
    if not result.success and not allow_failure:
        raise InputError(f"refusing to plot an unsuccessful result ({result.message}); pass allow_failure=True (CLI: --allow-failure) "
                         "to plot the solver's last iterate, titled NOT CONVERGED")


def status_title(result: _Outcome, text: str, failure: str = NOT_CONVERGED) -> tuple[str, str]:
    """A title and its colour: a result without an answer says so first (``failure``), in red."""
    return (text, "black") if result.success else (f"{failure}\n{text}", RED)


def task_of(result: Any) -> dict:
    """A result's task as stored (a dict; empty if absent): any result with ``inputs["task"]``."""
    inputs = result.inputs if isinstance(result.inputs, dict) else {}
    task = inputs.get("task", {})
    return task if isinstance(task, dict) else {}


def first_to_fail(joints: Sequence[str], endurance_s: Mapping[str, float]) -> list[str]:
    """The joints, first to fail first (``endurance_s``, s; a missing one never fails), ties in their given order."""
    joints = list(joints)
    return sorted(joints, key=lambda j: (endurance_s.get(j, math.inf), joints.index(j)))


#: a failure condition RC − TL shown as 0 below this (it is 0 at the failing joints, to the solver's last digits)
FAILURE_ZERO = 5e-7


def fmt_failure_condition(v: float) -> str:
    """A failure condition with 6 decimals, without a "-0.000000"."""
    return f"{0.0 if abs(v) < FAILURE_ZERO else v:.6f}"


def fmt_seconds(t: float, digits: int = 2, forever: str = "∞ (never fails)") -> str:
    """A time in seconds with ``digits`` decimals, ``forever`` if it is infinite."""
    return f"{t:.{digits}f} s" if math.isfinite(t) else forever


def result_line(result: SolveResult) -> str:
    """"box 25.5 kg, wrist at (0.4, 1.05) m, converged formulation"."""
    task = task_of(result)
    box = task.get("box_mass_kg")
    wz, wy = task.get("wrist_z_m"), task.get("wrist_y_m")
    parts = [f"box {box:g} kg"] if isinstance(box, (int, float)) else []
    if isinstance(wz, (int, float)) and isinstance(wy, (int, float)):
        parts.append(f"wrist at ({wz:g}, {wy:g}) m")
    parts.append(f"{result.formulation} formulation")
    return ", ".join(parts)
