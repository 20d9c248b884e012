"""What every figure of a result shares: sizes, colours, saving, the refusal of unconverged results.

Matplotlib's ``Figure`` is used directly (no pyplot, no global backend), so
figures work headless, in worker processes and in notebooks (a returned
``Figure`` displays itself in Jupyter).

A set of figures is written whole or not at all: :func:`figure_bytes` encodes
each in memory and :func:`write_files_together` puts them in place together
(staged beside their targets, renamed in, rolled back on any failure).
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from pathlib import Path
from typing import Mapping

from ..errors import InputError, OutputError
from ..io import atomic_write, check_output_file, file_mode
from ..results import SolveResult

__all__ = [
    "DPI",
    "FIGURE_SIZES_PX",
    "STYLE",
    "RED",
    "new_figure",
    "save_figure",
    "figure_bytes",
    "write_files_together",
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


def _destination(path: Path) -> Path:
    """Where a write to ``path`` lands: a symlink's target (the link stays a link, as in :mod:`fatigue_posture.io`)."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def write_files_together(out_dir: str | Path, contents: Mapping[str, bytes]) -> list[Path]:
    """Write every ``name → bytes`` of ``contents`` into ``out_dir``, all or nothing.

    Each file is first staged as a temporary file beside its target; only when
    every one is staged are they renamed into place, an existing file kept
    aside until the end. Any failure (a full disk, an interrupt) removes the
    staged files, puts the previous files back and removes ``out_dir`` if it
    was created here (and is empty): no new file is left. ``out_dir`` is created
    with its parents. Returns the paths in the order of ``contents``.

    Raises:
        InputError: a target is a directory.
        OutputError: a file could not be written (names it).
    """
    out = Path(out_dir)
    targets = {name: _destination(out / name) for name in contents}
    for name, dest in targets.items():
        if dest.is_dir():
            raise InputError(f"cannot write {out / name}: it is a directory")
    created = not out.exists()
    staged: dict[str, Path] = {}
    kept: dict[str, Path] = {}
    placed: list[str] = []
    current = out
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, data in contents.items():
            current = out / name
            fd, tmp = tempfile.mkstemp(prefix=f".{targets[name].name}.", suffix=".tmp", dir=targets[name].parent)
            staged[name] = Path(tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, file_mode())
        for name, tmp in staged.items():
            current, dest = out / name, targets[name]
            if dest.exists():
                kept[name] = tmp.with_name(tmp.name + ".old")
                os.replace(dest, kept[name])
            os.replace(tmp, dest)
            placed.append(name)
    except BaseException as exc:
        for name in placed:
            targets[name].unlink(missing_ok=True)
        for name, old in kept.items():
            os.replace(old, targets[name])
        for tmp in staged.values():
            tmp.unlink(missing_ok=True)
        if created:
            try:
                out.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(f"cannot write {current}: {exc.strerror or exc}") from None
        raise
    for old in kept.values():
        old.unlink(missing_ok=True)
    return [out / name for name in contents]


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
