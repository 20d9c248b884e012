"""Files: atomic writes with ordinary permissions, JSON with infinity, output-path checks, one run per directory.

Every write goes through a temporary file in the target's directory, renamed into place (:func:`atomic_write`,
:func:`write_files_together`); writing through a symlink writes the link's target (the link stays). JSON holds ``±inf`` as
``"inf"``/``"-inf"`` (:func:`encode_json`, :func:`decode_json`). Output locations are checked before any work (:func:`check_output_file`,
:func:`check_output_dir`, :func:`prepare_output_dir`) with one-line :class:`~fatigue_posture.errors.InputError` messages naming the option.
:func:`claim_output_dir` keeps one kind of run per output directory with a marker file ``DIR/.fatigue-posture.json``
(``{"format": 1, "kind": …, "identity": …}``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from collections.abc import Callable, Mapping

from .interrupts import raise_pending
from .errors import InputError, OutputError

__all__ = ["IMAGE_SUFFIXES", "encode_json", "decode_json", "json_text", "write_json", "atomic_write", "atomic_write_text",
           "check_output_file", "check_output_dir", "prepare_output_dir", "file_mode", "write_target", "write_files_together",
           "special_kind", "check_input_file", "MAX_RESULT_BYTES", "MAX_EXPERIMENT_BYTES", "MARKER_NAME", "RUN_KINDS", "KNOWN_OUTPUT_FILES",
           "check_output_claim", "claim_output_dir", "read_marker"]

#: Image formats the plots write (matplotlib's Agg and SVG backends).
IMAGE_SUFFIXES = (".png", ".svg", ".pdf")
_INF = "inf"


def encode_json(obj):
    """A copy of ``obj`` that JSON can hold: ``±inf`` as the strings ``"inf"``/``"-inf"``, NaN (a number a result without
    an answer does not have) as ``null``, tuples as lists."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else _INF if obj > 0 else "-" + _INF
    if isinstance(obj, dict):
        return {k: encode_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [encode_json(v) for v in obj]
    return obj


def decode_json(obj):
    """Inverse of :func:`encode_json` (``"inf"`` → ``math.inf``)."""
    if obj == _INF or obj == "-" + _INF:
        return math.inf if obj == _INF else -math.inf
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
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Permissions of a newly written file: ``0666`` minus the umask (as ``open()`` gives)."""
    return 0o666 & ~_umask()


def write_target(path: Path) -> Path:
    """The file a write to ``path`` must replace: the final target when ``path`` is a symlink."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Write a file through a temporary file in the same directory, then rename it to ``path``. ``write(tmp)`` produces the content at
    ``tmp`` (same suffix as ``path``). A reader never sees a half-written file, and a failed write leaves nothing behind (the temporary file
    is removed). The file gets ordinary permissions (:func:`file_mode`, not the ``0600`` of a temporary file). InputError: ``path`` is a
    directory or its directory does not exist; OutputError: the write failed (disk full, file too large, permissions), naming the file."""
    raise_pending()  # an interrupt CasADi swallowed stops the run before anything more is written
    path = Path(path)
    special = special_kind(path)
    if special is not None:
        return _write_in_place(path, special, write)
    target = write_target(path)
    if target.is_dir():
        raise InputError(f"cannot write {path}: it is a directory")
    if not target.parent.is_dir():
        raise InputError(f"cannot write {path}: directory {target.parent} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        try:
            write(Path(tmp))
            os.chmod(tmp, file_mode())
            Path(tmp).replace(target)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            Path(tmp).unlink(missing_ok=True)  # gone after the replace; left only by a failed write
    return path


def special_kind(path: str | Path) -> str | None:
    """What an existing ``path`` (its symlinks followed) is when it is neither a regular file nor a directory: ``"a character
    device"``, ``"a FIFO"``, ``"a block device"`` or ``"a socket"``; None for a file, a directory or nothing."""
    try:
        return _kind_of(os.stat(path).st_mode)
    except (OSError, ValueError):
        return None


def _kind_of(mode: int) -> str | None:
    kinds = ((stat.S_ISCHR, "a character device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    return next((name for test, name in kinds if test(mode)), None)


#: the largest result file read, bytes (a lift with hundreds of re-planned cycles is a few MB)
MAX_RESULT_BYTES = 64 * 2**20
#: the largest experiment file read, bytes (a sweep's axes and a subject are a few kB)
MAX_EXPERIMENT_BYTES = 4 * 2**20


def check_input_file(path: str | Path, what: str, max_bytes: int) -> None:
    """Refuse, before reading, an input that is not a regular file (a FIFO would wait for a writer, a device such as ``/dev/zero``
    never ends) or is larger than ``max_bytes``: one InputError line naming ``what`` ("result file") and the path."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return  # missing or unreadable: the caller's read says so in its own words
    kind, size = _kind_of(st.st_mode), st.st_size
    if kind is not None:
        raise InputError(f"{what} {path} is {kind}, not a regular file")
    if size > max_bytes:
        raise InputError(f"{what} {path} has {size} bytes, more than the {max_bytes // 2**20} MB read at most; is it one of ours?")


def _write_in_place(path: Path, kind: str, write: Callable[[Path], object]) -> Path:
    """Write a device or a FIFO in place, never replacing it: a character device (``/dev/null``, a terminal; ``/dev/full`` fails with
    OutputError) or a FIFO that has a reader (held open while writing). InputError: a block device, a socket, or a FIFO nobody reads
    (the write would wait forever)."""
    if kind not in ("a character device", "a FIFO"):
        raise InputError(f"cannot write {path}: it is {kind}, not a regular file; give a file name")
    held = None
    if kind == "a FIFO":
        try:
            held = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:
            raise InputError(f"cannot write {path}: it is a FIFO that nobody reads (the write would wait forever)") from None
    try:
        write(path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        if held is not None:
            os.close(held)
    return path


def write_files_together(out_dir: str | Path, contents: Mapping[str, bytes]) -> list[Path]:
    """Write every ``name → bytes`` of ``contents`` into ``out_dir``, all or nothing. Each file is first staged as a temporary file beside
    its target; only when every one is staged are they renamed into place, an existing file kept aside until the end. Any failure (a full
    disk, an interrupt) removes the staged files, puts the previous files back and removes ``out_dir`` if it was created here (and is
    empty): no new file is left. ``out_dir`` is created with its parents. Returns the paths in the order of ``contents``. InputError: a
    target is a directory; OutputError: a file could not be written (names it)."""
    raise_pending()  # as in atomic_write: nothing more is written after an interrupt
    out = Path(out_dir)
    targets = {name: write_target(out / name) for name in contents}
    for name, dest in targets.items():
        if dest.is_dir():
            raise InputError(f"cannot write {out / name}: it is a directory")
        if special_kind(dest) is not None:  # a device or FIFO in an output directory is never replaced
            raise InputError(f"cannot write {out / name}: it is {special_kind(dest)}, not a regular file; remove it or use another --out")
    created = not out.exists()
    staged: dict[str, Path] = {}
    kept: dict[str, Path] = {}
    placed: list[str] = []
    current = out
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, data in contents.items():
            current = out / name
            fd, tmp_name = tempfile.mkstemp(prefix=f".{targets[name].name}.", suffix=".tmp", dir=targets[name].parent)
            staged[name] = Path(tmp_name)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp_name, file_mode())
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
            with contextlib.suppress(OSError):
                out.rmdir()
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(f"cannot write {current}: {exc.strerror or exc}") from None
        raise
    for old in kept.values():
        old.unlink(missing_ok=True)
    return [out / name for name in contents]


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_json(path: str | Path, payload) -> Path:
    """Write ``payload`` as JSON (:func:`json_text`) atomically."""
    return atomic_write_text(path, json_text(payload))


def check_output_file(path: str | Path, option: str = "output", *, image: bool = False) -> Path:
    """Check, before any work and without creating anything, that ``path`` can be written. ``option`` (``"--json"``) is named in the
    message; an ``image`` must have one of :data:`IMAGE_SUFFIXES`. InputError (one line naming ``option``): ``path`` is a directory, its
    directory is missing or not writable, or an image has an unknown suffix."""
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory; give a file name")
    if special_kind(path) in ("a block device", "a socket"):
        raise InputError(f"{option} {path} is {special_kind(path)}, not a regular file; give a file name")
    if image and path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(f"{option} {path}: unknown image type {path.suffix or '(no suffix)'!r}; use one of {', '.join(IMAGE_SUFFIXES)}")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise InputError(f"{option} {path}: the directory {parent} {what} (it is not created)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory {parent} is not writable")
    return path


def _not_a_file(path: str | Path, option: str) -> Path:
    """``path`` as a Path; InputError when it exists and is not a directory."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} exists and is not a directory")
    return path


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Check, without creating anything, that the directory ``path`` exists or can be created (with its parents). InputError: ``path`` or an
    ancestor is not a directory, or the nearest existing ancestor is not writable."""
    path = _not_a_file(path, option)
    probe = path
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{option} {path}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory {probe} is not writable")
    return path


def prepare_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Create the output directory ``path`` (with missing parents) or check an existing one; InputError: ``path`` exists and is not a
    directory, or cannot be created or written."""
    path = _not_a_file(path, option)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the directory is not writable")
    return path


# --------------------------------------------------------------------------- one kind of run per directory
#: marker file of an output directory
MARKER_NAME = ".fatigue-posture.json"
#: kinds of runs that own an output directory
RUN_KINDS = ("experiment", "solve", "plot", "schedule", "lift")
#: files our commands write into an output directory (``fatigue_<joint>.png`` and ``*_endurance.png``/``*_map.png`` too)
KNOWN_OUTPUT_FILES = ("result.json", "summary.json", "experiment.json", "subject.urdf", "subject_parameters.json", "sweep.csv",
                      "sweep.parquet", "uncertainty.csv", "uncertainty.parquet", "uncertainty_summary.json", "uncertainty_histogram.png",
                      "max_load.json", "max_load.png", "viewer.html", "fatigue.png", "fatigue.svg", "posture.png", "posture.svg",
                      "summary.png", "strategy.json", "strategy.png", "strategy.svg", "strategy_postures.png", "lift.json",
                      "lift_sweep.csv", "lift_motion.png", "lift_motion.svg", "lift_cycles.png", "lift_cycles.svg")


def _known_files(path: Path) -> list[str]:
    try:
        names = sorted(p.name for p in path.iterdir())
    except OSError:
        return []
    return [n for n in names if n in KNOWN_OUTPUT_FILES or (n.startswith("fatigue_") and n.endswith(".png")) or n == "sweep_cases"]


def read_marker(path: str | Path) -> dict | None:
    """The marker of the output directory ``path`` ({"kind", "identity", ...}), or None when it has none (InputError: the marker exists
    but is not one of ours)."""
    marker = Path(path) / MARKER_NAME
    try:
        text = marker.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the output-directory marker {marker}: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        data = json.loads(text)
    except ValueError:
        data = None  # refused below
    if not isinstance(data, dict) or data.get("kind") not in RUN_KINDS:
        raise InputError(f"{marker} is not a fatigue-posture marker (a JSON object with kind one of {', '.join(RUN_KINDS)});"
                         " remove it or use another output directory")
    return data


def check_output_claim(path: str | Path, kind: str, identity: str | None = None, *, restart: bool = False,
                       compatible: tuple[str, ...] = (), option: str = "--out") -> dict | None:
    """Check, without writing anything, that the output directory ``path`` may take a run of ``kind``.

    ``path``: the output directory (need not exist); ``kind``: one of :data:`RUN_KINDS`; ``identity``: what the run is (an experiment's
    fingerprint; None: any run of ``kind`` may reuse the directory); ``restart``: a directory of the same kind but another identity is
    accepted (the caller starts it afresh), another kind is refused even then; ``compatible``: other kinds whose directory this run may
    also write into (e.g. ``plot`` into a ``solve`` directory; the marker is kept); ``option``: the option named in messages. Returns the
    existing marker (a dict) or None.

    InputError (one line): ``path`` is not a directory (or cannot be created), holds another kind of run, another identity (without
    ``restart``), or our output files without a marker (an older version or unknown origin). An empty directory or one with other files
    is fine.
    """
    if kind not in RUN_KINDS:
        raise InputError(f"unknown kind of run {kind!r}; valid: {', '.join(RUN_KINDS)}")
    path = check_output_dir(path, option)
    if not path.is_dir():
        return None
    marker = read_marker(path)
    if marker is None:
        found = _known_files(path)
        if found:
            shown = ", ".join(found[:3]) + (", ..." if len(found) > 3 else "")
            raise InputError(f"{option} {path} holds fatigue-posture output files without a {MARKER_NAME} marker ({shown}; an older"
                             " version or unknown origin); use another output directory or move them away")
        return None
    if marker["kind"] != kind and marker["kind"] not in compatible:
        raise InputError(f"{option} {path} holds the output of a {marker['kind']} run, not of a {kind} run; use another output directory")
    if marker["kind"] == kind and not restart and identity is not None and marker.get("identity") not in (None, identity):
        raise InputError(f"{option} {path} holds the output of another {kind} (identity {marker['identity']}, this one {identity});"
                         " use another output directory, or --restart to replace it")
    return marker


def claim_output_dir(path: str | Path, kind: str, identity: str | None = None, *, restart: bool = False,
                     compatible: tuple[str, ...] = (), option: str = "--out") -> Path:
    """:func:`check_output_claim`, then create the directory and write its marker (the run's first write). The marker is written when
    missing or when it names another identity (``restart``); a directory of a ``compatible`` kind keeps its marker. InputError: as
    :func:`check_output_claim`, or the directory cannot be created; OutputError: the marker cannot be written (names it)."""
    marker = check_output_claim(path, kind, identity, restart=restart, compatible=compatible, option=option)
    path = prepare_output_dir(path, option)
    if marker is None or (marker["kind"] == kind and marker.get("identity") != identity):
        atomic_write_text(path / MARKER_NAME, json.dumps({"format": 1, "kind": kind, "identity": identity}, indent=2) + "\n")
    return path
