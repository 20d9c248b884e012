"""A per-user cache of built things, keyed by everything they depend on, never trusted when damaged.

What is kept (each where it is built: the statics' CasADi functions, :func:`fatigue_posture.body.statics.build_statics`; the endurance
tables of the global search, :func:`fatigue_posture.optimize.batch.endurance_tables`; the inverse dynamics; the lift's per-sample
functions) is a *pure function* of its key: the caller's parts (a model's :attr:`~fatigue_posture.body.model.HumanModel.fingerprint`,
the body capsules, fatigue parameters, options, a function's own serialization) and :func:`code_version` (the bytes of every source
and data file of the package, CasADi's, NumPy's and Pinocchio's versions). Any change gives another key, so a stale entry is never
read; it is simply left for :func:`prune` to remove. Entries are CasADi functions read back as code: the directory must be the user's
own and writable by nobody else, or the cache is off.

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
import json
import os
import time
from pathlib import Path
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

__all__ = ["CACHE_ENV", "MAX_ENTRIES", "cache_dir", "code_version", "cached", "entry_path", "prune", "saved_functions",
           "restored_functions"]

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
        st = path.stat()
    except OSError:
        return None
    # only a directory of this user's that nobody else can write: its entries are read back as code (CasADi functions)
    private = st.st_uid == os.getuid() and not st.st_mode & 0o022
    return path if private and os.access(path, os.W_OK | os.X_OK) else None


def code_version() -> str:
    """SHA-256 of the package's source and data files (their paths and bytes) and of CasADi's, NumPy's and Pinocchio's versions (once per
    process)."""
    if not _CODE_VERSION:
        import casadi
        import numpy
        import pinocchio

        versions = f"casadi {getattr(casadi, '__version__', '?')} numpy {numpy.__version__} pinocchio {pinocchio.__version__}\n"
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


def saved_functions(functions: Mapping[str, Any], **values: Any) -> bytes:
    """CasADi functions (``None`` allowed) by role, and JSON-ready ``values``, as one payload: CasADi's serialization of each, as JSON."""
    return json.dumps({"functions": {k: None if f is None else f.serialize() for k, f in functions.items()}, **values}).encode()


def restored_functions(data: bytes, names: Mapping[str, str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(role → function, the other values)`` of :func:`saved_functions`'s bytes; ``names[role]``: the function's own name (a role
    saved as None stays None). Raises on anything else (a cache entry that does not fit: :func:`cached` rebuilds it)."""
    import casadi

    saved = json.loads(data)
    out = {role: None if saved["functions"][role] is None else casadi.Function.deserialize(saved["functions"][role]) for role in names}
    if any(f is not None and f.name() != names[role] for role, f in out.items()):
        raise ValueError("cache entry holds functions of other names")
    return out, {k: v for k, v in saved.items() if k != "functions"}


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
    """Write an entry atomically (:func:`fatigue_posture.io.atomic_write`); a cache that cannot be written is skipped."""
    from .errors import FatiguePostureError
    from .io import atomic_write
    data = _MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
    try:
        atomic_write(path, lambda tmp: tmp.write_bytes(data))
    except FatiguePostureError:
        return
    prune(path.parent)


def prune(directory: Path, keep: int = MAX_ENTRIES) -> int:
    """Remove the least recently written entries beyond ``keep`` and hour-old temporary files (of a killed writer); how many."""
    try:  # a temporary file (io.atomic_write's) starts with a dot
        files = [(p.stat().st_mtime, p) for p in directory.iterdir() if ".tmp" in p.name or p.suffix == ".bin"]
    except OSError:
        return 0
    entries = sorted((t, p) for t, p in files if not p.name.startswith("."))
    stale = [p for t, p in files if p.name.startswith(".") and t < time.time() - 3600.0]
    removed = 0
    for p in stale + [p for _, p in entries[: max(len(entries) - keep, 0)]]:
        with contextlib.suppress(OSError):
            p.unlink()
            removed += 1
    return removed
