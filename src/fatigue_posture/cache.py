"""A per-user cache of built things, keyed by everything they depend on, never trusted when damaged.

What is kept (each where it is built: the statics' CasADi functions, :func:`fatigue_posture.body.statics.build_statics`; the endurance
tables of the global search, :func:`fatigue_posture.optimize.batch.endurance_tables`) is a *pure function* of its key: the caller's
parts (a model's :attr:`~fatigue_posture.body.model.HumanModel.fingerprint`, fatigue parameters, options) and :func:`code_version`
(the bytes of every source and data file of the package, CasADi's and NumPy's versions). Any change gives another key, so a stale
entry is never read; it is simply left for :func:`prune` to remove.

Files: ``<dir>/<kind>-<sha256 of the key>.bin``, written to a temporary file in the same directory and renamed into place (two
processes writing the same entry at once each rename a whole file; the last one wins, and both are the same). Each file holds a
magic line, the SHA-256 of its payload and the payload: a file whose digest does not match, that does not load, or whose loaded
value the caller's check refuses is rebuilt and replaced; nothing read from a damaged file is used.

The directory: ``$FATIGUE_POSTURE_CACHE_DIR``, else ``$XDG_CACHE_HOME/fatigue-posture``, else ``~/.cache/fatigue-posture``;
``FATIGUE_POSTURE_CACHE_DIR=off`` turns the cache off (everything is built in memory, as when the directory cannot be written).
The cache holds at most :data:`MAX_ENTRIES` files (the least recently written are removed first).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
import time
from pathlib import Path
from collections.abc import Callable
from typing import TypeVar

__all__ = ["CACHE_ENV", "MAX_ENTRIES", "cache_dir", "code_version", "cached", "entry_path", "prune"]

#: environment variable naming the cache directory ("off": no cache)
CACHE_ENV = "FATIGUE_POSTURE_CACHE_DIR"
#: most files kept (a Monte Carlo study over fatigue parameters adds one table file per sample)
MAX_ENTRIES = 2000
_MAGIC = b"fatigue-posture cache 1\n"
_DIGEST_BYTES = 64
_T = TypeVar("_T")
_CODE_VERSION: list[str] = []


def cache_dir() -> Path | None:
    """The cache directory (created, private to the user), or None when the cache is off or cannot be created."""
    setting = os.environ.get(CACHE_ENV, "").strip()
    if setting.lower() == "off":
        return None
    if setting:
        path = Path(setting).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME", "").strip()
        path = (Path(base) if base else Path.home() / ".cache") / "fatigue-posture"
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK | os.X_OK) else None


def code_version() -> str:
    """SHA-256 of the package's source and data files (their paths and bytes) and of CasADi's and NumPy's versions (once per process)."""
    if not _CODE_VERSION:
        import casadi
        import numpy

        versions = f"casadi {getattr(casadi, '__version__', '?')} numpy {numpy.__version__}\n"
        h = hashlib.sha256(versions.encode())
        root = os.path.dirname(os.path.abspath(__file__))
        files = []
        for folder, subfolders, names in os.walk(root):
            subfolders[:] = [d for d in subfolders if d != "__pycache__"]
            files += [os.path.join(folder, n) for n in names if n.endswith((".py", ".toml", ".urdf"))]
        for path in sorted(files):
            with open(path, "rb") as f:
                h.update(os.path.relpath(path, root).encode() + b"\0" + f.read() + b"\0")
        _CODE_VERSION.append(h.hexdigest())
    return _CODE_VERSION[0]


def entry_path(kind: str, key: object, directory: Path) -> Path:
    """The file of the entry ``kind`` with ``key`` (its ``repr``, with :func:`code_version`) in ``directory``."""
    digest = hashlib.sha256(f"{kind}\n{key!r}\n{code_version()}".encode()).hexdigest()
    return directory / f"{kind}-{digest}.bin"


def cached(kind: str, key: object, build: Callable[[], _T], dump: Callable[[_T], bytes], load: Callable[[bytes], _T]) -> _T:
    """The value of ``build()`` for ``key``: read from the cache when a sound entry is there, else built and written.

    Args:
        kind: what is kept (a file-name prefix, e.g. ``"statics"``).
        key: everything the value depends on besides the code (its ``repr`` is hashed: numbers, strings, tuples).
        build: builds the value.
        dump: the value as bytes.
        load: the value from ``dump``'s bytes; raising any exception marks the entry damaged (it is rebuilt).
    """
    directory = cache_dir()
    if directory is None:
        return build()
    path = entry_path(kind, key, directory)
    payload = _read(path)
    if payload is not None:
        try:
            return load(payload)
        except Exception:  # noqa: BLE001 - a damaged or foreign entry: rebuilt below, never used
            pass
    value = build()
    _write(path, dump(value))
    return value


def _read(path: Path) -> bytes | None:
    """The payload of an entry whose digest matches, else None (missing, short, foreign or damaged)."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    head = len(_MAGIC) + _DIGEST_BYTES + 1
    if not data.startswith(_MAGIC) or len(data) < head:
        return None
    digest, payload = data[len(_MAGIC):head - 1], data[head:]
    return payload if hashlib.sha256(payload).hexdigest().encode() == digest else None


def _write(path: Path, payload: bytes) -> None:
    """Write an entry atomically (a temporary file renamed into place); a cache that cannot be written is skipped."""
    data = _MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        return
    prune(path.parent)


def prune(directory: Path, keep: int = MAX_ENTRIES) -> int:
    """Remove the least recently written entries beyond ``keep``, and temporary files over an hour old (a writer killed mid-write);
    the number of files removed."""
    try:
        files = [(p.stat().st_mtime, p) for p in directory.iterdir() if p.suffix in (".bin", ".tmp")]
    except OSError:
        return 0
    entries = sorted((t, p) for t, p in files if p.suffix == ".bin")
    stale = [p for t, p in files if p.suffix == ".tmp" and t < time.time() - 3600.0]
    removed = 0
    for p in stale + [p for _, p in entries[: max(len(entries) - keep, 0)]]:
        with contextlib.suppress(OSError):
            p.unlink()
            removed += 1
    return removed
