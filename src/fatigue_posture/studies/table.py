"""The results table of a sweep or a Monte Carlo study: append-only CSV with resume, and Parquet.

One row per case, written whole (one ``write``) as soon as the case finishes, by the one process that writes the table (an advisory
``fcntl.flock`` stops a second writer); a failed write (disk full, I/O error) truncates the file back to its last whole row and raises
:class:`~fatigue_posture.errors.OutputError` naming the file. Re-opening a table checks its header and that every row has this
``experiment_id`` (a table of another experiment is refused, never appended to), truncates a partial last line (a killed writer) and reads
the case ids done; ``restart=True`` empties it (under the lock) instead. Parquet (typed columns) needs pyarrow.
"""

from __future__ import annotations

import csv
import errno
import io
import math
import os
from pathlib import Path
from collections.abc import Iterable, Mapping, Sequence

from ..errors import InputError, OutputError
from ..interrupts import raise_pending
from ..io import atomic_write
from ..legacy import upgraded_columns

__all__ = ["ResultsTable", "check_table_file", "read_table", "write_parquet", "parquet_available", "format_value", "FLOAT_COLUMNS",
           "TEXT_COLUMNS", "BOOL_COLUMNS", "INT_COLUMNS", "FINGERPRINT_COLUMN", "STRATEGY_COLUMNS"]

#: columns parsed as floats (besides the TL_, T_ and q_ columns); the second line: a switching strategy's
FLOAT_COLUMNS = ("endurance_s", "resimulated_endurance_s", "wall_time_s",
                 "transition_s", "single_posture_endurance_s", "strategy_endurance_s", "gain_s", "gain_percent", "strategy_wall_time_s")
#: column holding the experiment's fingerprint in every row
FINGERPRINT_COLUMN = "experiment_id"
#: columns kept as text (the second line: a switching strategy's)
TEXT_COLUMNS = ("case_id", FINGERPRINT_COLUMN, "message", "failing_joint", "failing_joints", "solver_status", "worker", "inputs",
                "strategy", "strategy_message", "strategy_failing_joint", "strategy_failing_joints", "strategy_durations_s")
#: columns of a switching-strategy case (``[solver] strategy = "switching"``, :mod:`.sweep`), after ``failing_joints``:
#: its kind, K and transition time (s); the single posture's (re-simulated) endurance, the reference of the gain (s);
#: the strategy's exact endurance (s), gain (s, %), success and one-line message; its first failing joint and every
#: joint within 0.01 % of it; its phases' durations (s, ``;``-separated, the last until the failure); its wall time (s)
STRATEGY_COLUMNS = ("strategy", "phases", "transition_s", "single_posture_endurance_s", "strategy_endurance_s", "gain_s",
                    "gain_percent", "strategy_success", "strategy_message", "strategy_failing_joint",
                    "strategy_failing_joints", "strategy_durations_s", "strategy_wall_time_s")
#: columns parsed as booleans
BOOL_COLUMNS = ("success", "strategy_success")
#: columns parsed as integers
INT_COLUMNS = ("case_index", "iterations", "phases")


def format_value(v) -> str:
    """A value as CSV text: booleans lower case, floats by repr (round-trip), newlines removed."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if v is None:
        return ""
    return str(v).replace("\r", " ").replace("\n", " ")


def parquet_available() -> bool:
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _line(values: Iterable[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(list(values))
    return buf.getvalue().encode("utf-8")


def _refuse(path: Path, what: str) -> InputError:
    return InputError(f"{path} holds {what}; use another --out, or --restart to start the table afresh")


def _whole_lines(data: bytes) -> bytes:
    return data[: data.rfind(b"\n") + 1] if data and not data.endswith(b"\n") else data


def _row(path: Path, n: int, line: str, width: int | None) -> list[str]:
    """Line ``n`` (1-based) of a table as one row: one strict CSV record of ``width`` fields (the header's; None: the header)."""
    try:
        records = list(csv.reader([line], strict=True))
    except csv.Error as exc:
        records, why = [], str(exc)
    else:
        why = f"{len(records[0]) if records else 0} fields, the header has {width}"
    if len(records) == 1 and (width is None or len(records[0]) == width):
        return records[0]
    shown = line if len(line) <= 40 else line[:39] + "…"
    raise InputError(f"{path}: line {n} is not a whole row of the table ({why}: {shown!r}); the table is damaged: remove or repair"
                     " that line, or run with --restart to start the table afresh")


def _records(path: Path, data: bytes) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of a table's complete lines. Each line is one whole row (the writer never puts a newline in a value), so a
    line that is not one CSV record as wide as the header is a damaged or edited table: refused, naming the line (nothing is appended
    after it, no row is swallowed by an unterminated quote). UnicodeDecodeError: not UTF-8; StopIteration: no complete line."""
    lines = _whole_lines(data).decode("utf-8").split("\n")[:-1]
    if not lines:
        raise StopIteration
    header = upgraded_columns(_row(path, 1, lines[0], None))  # a table written up to 0.2.0 reads under today's names
    return header, [_row(path, n, line, len(header)) for n, line in enumerate(lines[1:], start=2)]


def _check_content(path: Path, data: bytes, columns: Sequence[str], fingerprint: str | None) -> dict[str, dict]:
    """Rows (id → row) of a table's complete lines, checked against ``columns`` and ``fingerprint``."""
    if not _whole_lines(data):
        return {}
    try:
        header, records = _records(path, data)
    except (UnicodeDecodeError, StopIteration):
        raise _refuse(path, "no results table of ours (not a UTF-8 CSV)") from None
    if header != list(columns):
        raise _refuse(path, "another sweep's results (its columns differ)")
    done: dict[str, dict] = {}
    k = header.index(FINGERPRINT_COLUMN) if fingerprint is not None and FINGERPRINT_COLUMN in header else None
    for values in records:
        if k is not None and values[k] != fingerprint:
            raise _refuse(path, f"the results of another experiment (experiment_id {values[k] or '(none)'}, this one {fingerprint})")
        done.setdefault(values[0], dict(zip(header, values)))
    return done


def _locked_content(fd: int, path: Path) -> bytes:
    """Lock the table (advisory, exclusive; refused when another writer holds it) and read all of it."""
    try:
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except ImportError:  # not POSIX: no lock
        pass
    except OSError:
        raise InputError(f"{path} is being written by another sweep (locked); wait for it or use another output directory") from None
    with os.fdopen(os.dup(fd), "rb") as fh:
        return fh.read()


def check_table_file(path: str | Path, columns: Sequence[str], fingerprint: str | None = None, *, restart: bool = False) -> int:
    """Check, changing nothing, that a results table can be opened: not locked, same columns and fingerprint.

    Returns the number of complete rows (0 when the file does not exist or ``restart``). Raises InputError when the table is locked, or
    (unless ``restart``) holds another table's columns or another experiment's rows, and OutputError when it cannot be read.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a directory, not a results table")
    if not path.exists():
        return 0
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise OutputError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        data = _locked_content(fd, path)
        return 0 if restart else len(_check_content(path, data, columns, fingerprint))
    finally:
        os.close(fd)


class ResultsTable:
    """An append-only CSV results table with resume (module docstring), created with its directory.

    Args:
        fingerprint: the experiment's fingerprint; when given, every row of an existing table must carry it in
            ``experiment_id`` (else refused) and :meth:`append` writes it into every row.
        restart: empty an existing table (under the lock) instead of resuming it.
    """

    def __init__(self, path: str | Path, columns: Sequence[str], fingerprint: str | None = None, *, restart: bool = False):
        self.path = Path(path)
        self.columns = list(columns)
        self.fingerprint = fingerprint
        self.restart = restart
        self.done: dict[str, dict] = {}
        self.dropped_partial = False
        self._fd: int | None = None
        self._size = 0

    def __enter__(self) -> ResultsTable:
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise OutputError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        try:
            data = _locked_content(fd, self.path)
            if not self.restart:
                self.done = _check_content(self.path, data, self.columns, self.fingerprint)
            whole = b"" if self.restart else _whole_lines(data)
            self.dropped_partial = not self.restart and len(whole) != len(data)
            if len(whole) != len(data):
                try:
                    os.ftruncate(fd, len(whole))
                except OSError as exc:
                    raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
            self._size = len(whole)
            self._fd = fd
            if not whole:
                self._write(_line(self.columns))
        except BaseException:
            os.close(fd)
            self._fd = None
            raise

    def _write(self, data: bytes) -> None:
        """Append ``data`` with one ``write``; on any failure cut the file back to its previous size."""
        fd, size = self._fd, self._size
        assert fd is not None, "the table is open"
        try:
            n = os.pwrite(fd, data, size)
            if n != len(data):
                raise OSError(errno.ENOSPC, f"short write ({n} of {len(data)} bytes)")
        except OSError as exc:
            try:
                os.ftruncate(fd, size)
            except OSError:
                pass
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}; the table keeps its whole rows "
                              "(run again to resume)") from None
        self._size = size + n

    def append(self, row: Mapping) -> None:
        """Write one row (missing columns empty; ``experiment_id`` the table's) whole, or not at all."""
        raise_pending()  # an interrupt CasADi swallowed: the case was not finished, write nothing
        if self.fingerprint is not None and FINGERPRINT_COLUMN in self.columns:
            row = {**row, FINGERPRINT_COLUMN: self.fingerprint}
        values = [format_value(row.get(c)) for c in self.columns]
        self._write(_line(values))
        self.done[str(row["case_id"])] = dict(zip(self.columns, values))

    def close(self) -> None:
        if self._fd is not None:
            try:
                os.fsync(self._fd)
            except OSError:
                pass
            os.close(self._fd)
            self._fd = None


def _parse_value(column: str, text: str):
    if column in BOOL_COLUMNS:
        return text == "true"
    if column in INT_COLUMNS:
        return int(text) if text else None
    if column in FLOAT_COLUMNS or column.startswith(("TL_", "T_", "q_")):
        return float(text) if text else math.nan
    if column in TEXT_COLUMNS:
        return text
    try:  # a varied input: numbers as numbers
        return float(text) if text else None
    except ValueError:
        return text


def read_table(path: str | Path) -> list[dict]:
    """Rows of a results table with typed values (complete lines only; the last row per id, in first-seen order).

    A later row of a case supersedes an earlier one (a sweep's neighbour seeding appends the improved answer).
    """
    try:
        header, records = _records(Path(path), Path(path).read_bytes())
    except StopIteration:
        return []
    rows = {values[0]: {c: _parse_value(c, v) for c, v in zip(header, values)} for values in records}
    return list(rows.values())


def write_parquet(csv_path: str | Path, parquet_path: str | Path, ids: Iterable[str] | None = None) -> Path | None:
    """The CSV table as Parquet (typed columns, sorted by case index); None without pyarrow.

    ``ids``: keep only these cases (the current study's; the CSV may also hold cases of the same experiment that
    are no longer in it). With no row to write, an older Parquet file is removed (it would be stale).
    """
    if not parquet_available():
        return None
    import pyarrow as pa
    import pyarrow.parquet as pq

    keep = None if ids is None else set(ids)
    rows = [r for r in read_table(csv_path) if keep is None or r["case_id"] in keep]
    rows.sort(key=lambda r: (r.get("case_index") is None, r.get("case_index")))
    if not rows:
        try:
            Path(parquet_path).unlink(missing_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot remove the stale {parquet_path}: {exc.strerror or exc}") from None
        return None
    columns = {}
    for c in rows[0]:
        vals = [r[c] for r in rows]
        if all(isinstance(v, bool) for v in vals):
            columns[c] = pa.array(vals, pa.bool_())
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) or v is None for v in vals):
            floats = any(isinstance(v, float) for v in vals)
            columns[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64()) if floats else pa.array(vals, pa.int64())
        else:
            columns[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())
    return atomic_write(parquet_path, lambda tmp: pq.write_table(pa.table(columns), tmp))
