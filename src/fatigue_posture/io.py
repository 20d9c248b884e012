"""Files: atomic writes with ordinary permissions, JSON with infinity, output-path checks.

* :func:`atomic_write` writes through a temporary file in the target's
  directory and renames it, so a reader never sees a half-written file and a
  failed write leaves nothing behind. The file gets the permissions an
  ordinary ``open()`` would give (``0666`` minus the umask), not the
  ``0600`` of a temporary file.
* JSON cannot hold infinity: :func:`encode_json` writes ``inf`` as the string
  ``"inf"`` (and ``-inf`` as ``"-inf"``), :func:`decode_json` reads it back.
* :func:`check_output_file`, :func:`check_output_dir` and
  :func:`prepare_output_dir` check (and, for directories, create) output locations before any work is done, with
  one-line :class:`~fatigue_posture.errors.InputError` messages naming the
  option.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Callable

from .errors import InputError, OutputError

__all__ = [
    "IMAGE_SUFFIXES",
    "encode_json",
    "decode_json",
    "json_text",
    "write_json",
    "atomic_write",
    "atomic_write_text",
    "check_output_file",
    "check_output_dir",
    "prepare_output_dir",
    "file_mode",
]

#: Image formats the plots write (matplotlib's Agg and SVG backends).
IMAGE_SUFFIXES = (".png", ".svg", ".pdf")
_INF = "inf"


def encode_json(obj):
    """A copy of ``obj`` that JSON can hold: ``±inf`` as the strings ``"inf"``/``"-inf"``, tuples as lists."""
    if isinstance(obj, float) and math.isinf(obj):
        return _INF if obj > 0 else "-" + _INF
    if isinstance(obj, dict):
        return {k: encode_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [encode_json(v) for v in obj]
    return obj


def decode_json(obj):
    """Inverse of :func:`encode_json` (``"inf"`` → ``math.inf``)."""
    if obj == _INF:
        return math.inf
    if obj == "-" + _INF:
        return -math.inf
    if isinstance(obj, dict):
        return {k: decode_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [decode_json(v) for v in obj]
    return obj


def json_text(payload) -> str:
    """``payload`` as indented JSON text with a final newline (infinity encoded)."""
    return json.dumps(encode_json(payload), indent=2) + "\n"


def _umask() -> int:
    """The process umask, read without changing it (Linux ``/proc``; else the classic swap)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Permissions of a newly written file: ``0666`` minus the umask (as ``open()`` gives)."""
    return 0o666 & ~_umask()


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write a file through a temporary file in the same directory, then rename it to ``path``.

    ``write(tmp)`` produces the content at ``tmp`` (same suffix as ``path``).
    A reader never sees a half-written file, and a failed write leaves
    nothing behind (the temporary file is removed). The file gets ordinary
    permissions (:func:`file_mode`).

    Raises:
        InputError: ``path`` is a directory or its directory does not exist.
        OutputError: the write failed (disk full, permissions); names the file.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a directory")
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: directory {path.parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        try:
            write(Path(tmp))
            os.chmod(tmp, file_mode())
            Path(tmp).replace(path)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)  # gone after the replace; left only by a failed write
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json(path: str | Path, payload) -> Path:
    """Write ``payload`` as JSON (:func:`json_text`) atomically."""
    return atomic_write_text(path, json_text(payload))


def check_output_file(path: str | Path, option: str = "output", *, image: bool = False) -> Path:
    """Check, before any work and without creating anything, that ``path`` can be written.

    Args:
        path: the file to be written.
        option: the option or key named in the message (``"--json"``).
        image: the file is a figure: its suffix must be one of :data:`IMAGE_SUFFIXES`.

    Raises:
        InputError: one line naming ``option``: ``path`` is a directory, its
            directory is missing or not writable, or an image has an unknown suffix.
    """
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory; give a file name")
    if image and path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(
            f"{option} {path}: unknown image type {path.suffix or '(no suffix)'!r}; use one of {', '.join(IMAGE_SUFFIXES)}"
        )
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise InputError(f"{option} {path}: the directory {parent} {what} (it is not created)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory {parent} is not writable")
    return path


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Check, without creating anything, that the directory ``path`` exists or can be created (with its parents).

    Raises:
        InputError: ``path`` or an ancestor is not a directory, or the nearest
            existing ancestor is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} exists and is not a directory")
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{option} {path}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory {probe} is not writable")
    return path


def prepare_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Create the output directory ``path`` (with missing parents) or check an existing one.

    Raises:
        InputError: ``path`` exists and is not a directory, or cannot be
            created or written.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory is not writable")
    return path
