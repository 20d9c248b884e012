"""The results table of a sweep or a Monte Carlo study: append-only CSV with resume, and Parquet.

One row per case, written whole and flushed as soon as the case finishes, by
the one process that writes the table (an advisory ``fcntl.flock`` lock
stops a second writer). Re-opening an existing table checks its header,
truncates a partial last line (a killed writer) and reads the case ids done,
so an interrupted run resumes without recomputing them. At the end the table
can be written as Parquet (typed columns) when pyarrow is installed.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from ..errors import InputError
from ..io import atomic_write

__all__ = ["ResultsTable", "read_table", "write_parquet", "parquet_available", "format_value", "FLOAT_COLUMNS", "TEXT_COLUMNS"]

#: columns parsed as floats (besides the TL_, T_ and q_ columns)
FLOAT_COLUMNS = ("endurance_s", "resimulated_endurance_s", "wall_time_s")
#: columns kept as text
TEXT_COLUMNS = ("case_id", "message", "failing_joint", "co_failing_joints", "solver_status", "worker", "inputs")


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


class ResultsTable:
    """An append-only CSV results table with resume.

    Opening an existing table checks its header, truncates a partial last
    line (a killed writer), and reads the ids already done. Rows are written
    whole and flushed one by one. An advisory lock (``fcntl.flock``, released
    when the process dies) stops two sweeps writing the same table.
    """

    def __init__(self, path: str | Path, columns: Sequence[str]):
        self.path = Path(path)
        self.columns = list(columns)
        self.done: dict[str, dict] = {}
        self.dropped_partial = False
        self._fh = None

    def __enter__(self) -> "ResultsTable":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(self.path, "a+b")
        try:
            import fcntl

            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise InputError(f"{self.path} is being written by another sweep (locked); wait for it or use another output directory") from None
        except ImportError:  # not POSIX: no lock
            pass
        fh.seek(0)
        data = fh.read()
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            fh.truncate(cut)
            data = data[:cut]
            self.dropped_partial = True
        if not data:
            fh.truncate(0)
            fh.write(self._line(self.columns))
            fh.flush()
        else:
            text = data.decode("utf-8")
            reader = csv.reader(io.StringIO(text))
            header = next(reader)
            if header != self.columns:
                fh.close()
                raise InputError(
                    f"{self.path} holds another sweep's results (its columns differ); use another output directory or remove it"
                )
            for values in reader:
                if len(values) != len(header):
                    continue
                row = dict(zip(header, values))
                self.done.setdefault(row["case_id"], row)
        self._fh = fh

    @staticmethod
    def _line(values: Iterable[str]) -> bytes:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(list(values))
        return buf.getvalue().encode("utf-8")

    def append(self, row: Mapping) -> None:
        """Write one row (missing columns empty) and flush it to the OS."""
        line = self._line(format_value(row.get(c)) for c in self.columns)
        self._fh.write(line)
        self._fh.flush()
        self.done[str(row["case_id"])] = {c: format_value(row.get(c)) for c in self.columns}

    def close(self) -> None:
        if self._fh is not None:
            try:
                os.fsync(self._fh.fileno())
            except OSError:
                pass
            self._fh.close()
            self._fh = None


def _parse_value(column: str, text: str):
    if column in ("success",):
        return text == "true"
    if column in ("case_index", "iterations"):
        return int(text) if text else None
    if column in FLOAT_COLUMNS or column.startswith(("TL_", "T_", "q_")):
        return float(text) if text else math.nan
    if column in TEXT_COLUMNS:
        return text
    try:  # a varied input: numbers as numbers
        return float(text) if text not in ("",) else None
    except ValueError:
        return text


def read_table(path: str | Path) -> list[dict]:
    """Rows of a results table with typed values (complete lines only; the first row per id)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        return []
    rows, seen = [], set()
    for values in reader:
        if len(values) != len(header) or values[0] in seen:
            continue
        seen.add(values[0])
        rows.append({c: _parse_value(c, v) for c, v in zip(header, values)})
    return rows


def write_parquet(csv_path: str | Path, parquet_path: str | Path) -> Path | None:
    """The CSV table as Parquet (typed columns, sorted by case index); None without pyarrow."""
    if not parquet_available():
        return None
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sorted(read_table(csv_path), key=lambda r: (r.get("case_index") is None, r.get("case_index")))
    if not rows:
        return None
    columns = {}
    for c in rows[0]:
        vals = [r[c] for r in rows]
        if all(isinstance(v, bool) for v in vals):
            columns[c] = pa.array(vals, pa.bool_())
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) or v is None for v in vals):
            columns[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64()) if any(isinstance(v, float) for v in vals) else pa.array(vals, pa.int64())
        else:
            columns[c] = pa.array([None if v is None else str(v) for v in vals], pa.string())
    return atomic_write(parquet_path, lambda tmp: pq.write_table(pa.table(columns), tmp))
