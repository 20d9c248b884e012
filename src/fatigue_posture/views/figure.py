"""What every figure of a result shares: sizes, colours, saving, the refusal of unconverged results.

Matplotlib's ``Figure`` is used directly (no pyplot, no global backend), so
figures work headless, in worker processes and in notebooks (a returned
``Figure`` displays itself in Jupyter).

A set of figures is written whole or not at all: :func:`figure_bytes` encodes
each in memory and :func:`fatigue_posture.io.write_files_together` puts them
in place together (staged beside their targets, renamed in, rolled back on
any failure).
"""

from __future__ import annotations

import io
import math
from pathlib import Path

from ..errors import InputError
from ..io import atomic_write, check_output_file
from ..results import SolveResult

__all__ = [
    "DPI",
    "FIGURE_SIZES_PX",
    "STYLE",
    "RED",
    "new_figure",
    "save_figure",
    "figure_bytes",
    "check_figure_path",
    "check_plottable",
    "status_title",
    "task_of",
    "fmt_failure_condition",
    "fmt_seconds",
    "result_line",
]

DPI = 100
#: Pixel size (width, height) of each figure kind at :data:`DPI`.
FIGURE_SIZES_PX = {
    "fatigue": (1200, 1050),
    "fatigue_joint": (800, 500),
    "posture": (800, 960),
    "summary": (1300, 520),
}
#: Line styles of the compartments, the residual capacity and the target load.
STYLE = {
    "MA": dict(color="#1f5fd0", lw=2.0, ls="-", label=r"$M_A$ active"),
    "MR": dict(color="#2a9d3a", lw=1.8, ls="--", label=r"$M_R$ resting"),
    "MF": dict(color="#d62728", lw=1.8, ls="--", label=r"$M_F$ fatigued"),
    "RC": dict(color="#111111", lw=2.4, ls="-", label=r"$RC = M_A + M_R$"),
    "TL": dict(color="#ff8c00", lw=5.0, ls="-", label=r"$TL$ target load"),
}
RED = "#d62728"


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
    """``fig`` encoded as ``fmt`` (``png``, ``svg``, ``pdf``) in memory; reproducible bytes.

    No timestamps and fixed SVG ids: the same result gives the same file; SVG text stays text.
    """
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if fig.canvas is None or type(fig.canvas).__name__ == "FigureCanvasBase":
        FigureCanvasAgg(fig)
    meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "fatigue-posture"}):
        fig.savefig(buf, dpi=dpi, format=fmt, metadata=meta)
    return buf.getvalue()


def save_figure(fig, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` atomically; the format follows the suffix (.png, .svg, .pdf); reproducible bytes."""
    path = check_output_file(path, "figure", image=True)
    data = figure_bytes(fig, path.suffix.lstrip(".").lower(), dpi)
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def check_plottable(result: SolveResult, allow_failure: bool = False) -> None:
    """Raise InputError (one line) for an unsuccessful result unless ``allow_failure``."""
    if not isinstance(result, SolveResult):
        raise TypeError(f"expected a SolveResult, got {type(result).__name__}")
    if not result.success and not allow_failure:
        raise InputError(
            f"refusing to plot an unsuccessful result ({result.message}); "
            "pass allow_failure=True (CLI: --allow-failure) to plot the solver's last iterate, titled NOT CONVERGED"
        )


def status_title(result: SolveResult, text: str) -> tuple[str, str]:
    """A title and its colour: unconverged results say so first, in red."""
    if result.success:
        return text, "black"
    return f"NOT CONVERGED: the solver's last iterate, not an optimum\n{text}", RED


def task_of(result: SolveResult) -> dict:
    """The result's task as stored (a dict; empty if absent)."""
    inputs = result.inputs if isinstance(result.inputs, dict) else {}
    task = inputs.get("task", {})
    return task if isinstance(task, dict) else {}


def fmt_failure_condition(v: float) -> str:
    """A failure condition with 6 decimals, without a "-0.000000"."""
    return f"{0.0 if abs(v) < 5e-7 else v:.6f}"


def fmt_seconds(t: float) -> str:
    return f"{t:.2f} s" if math.isfinite(t) else "∞ (never fails)"


def result_line(result: SolveResult) -> str:
    """"box 25.5 kg, wrist at (0.4, 1.05) m, converged formulation"."""
    task = task_of(result)
    box = task.get("box_mass")
    wz, wy = task.get("wrist_z"), task.get("wrist_y")
    parts = []
    if isinstance(box, (int, float)):
        parts.append(f"box {box:g} kg")
    if isinstance(wz, (int, float)) and isinstance(wy, (int, float)):
        parts.append(f"wrist at ({wz:g}, {wy:g}) m")
    parts.append(f"{result.formulation} formulation")
    return ", ".join(parts)
