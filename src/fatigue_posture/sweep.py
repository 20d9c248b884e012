"""Sweeps: many cases of one experiment, serial, in local processes or on Dask.

A sweep is declared in the experiment file::

    [sweep]
    mode = "grid"        # "grid": cartesian product of the axes (first axis slowest)
                         # "list": the i-th case takes the i-th value of every axis
    workers = 2          # local worker processes (default: all cores; 1 = serial)
    save_results = false # also write every case's full result JSON into sweep_cases/
    [sweep.axes]
    task.box_mass_kg = { start = 5.0, stop = 40.0, step = 2.5 }   # inclusive stop
    # task.wrist_z_m = [0.3, 0.4, 0.5]                            # or explicit values
    # subject.stature_m = { start = 1.6, stop = 1.9, num = 4 }    # or num points
    [[sweep.cases]]      # explicit cases (any mode), appended after the axes' cases
    task.wrist_z_m = 0.3
    task.wrist_y_m = 1.2

Any leaf of :data:`fatigue_posture.experiments.SWEEPABLE` can be an axis:
task, subject, fatigue (``fatigue.joints.elbow.F_per_s``) and solver options.

Each case is solved with the experiment's ``[solver] starts`` (default 4)
deterministic starting points and keeps the best converged one: a case's
answer is the best of N *local* solves, not a certified global optimum, and
a case recorded as failed ("no feasible posture found …") means that no start
found a feasible posture, not that none exists.

Results-table columns include ``failing_joint`` and ``co_failing_joints``:
the optimum usually makes several joints fail together (a max–min optimum),
and ``co_failing_joints`` (``;``-separated) lists every joint whose exact
endurance is within 0.01 % of the first failure. Within such a group the
order is a tie-break at the ~1e-7 s level, so ``failing_joint`` (the first of
the group) should be read as "one of ``co_failing_joints``"; the plots mark
the group (or "several").

Every case is identified by :func:`fatigue_posture.experiments.case_id`, a
hash of its fully resolved inputs. Its result is appended to the results
table (CSV, one flushed line per case) as soon as it finishes, by the one
process that writes the table; an interrupted sweep re-reads the table,
drops a partial last line, and computes only the cases whose id is not in it
(failed and infeasible cases are results too and are not recomputed). At the
end the table is also written as Parquet when pyarrow is installed.

Execution: ``workers=1`` runs in this process; otherwise a
``ProcessPoolExecutor`` (spawn) whose workers build the model, statics and
NLP once (initializer) and reuse them for every case with the same model
(NLPs are cached per process and thread, keyed by URDF/subject, formulation
and fatigue joints); with ``scheduler=ADDRESS`` (or a ``distributed.Client``)
the cases run on a Dask cluster, each worker thread with the same cache.
Results do not depend on where a case ran.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from . import experiments as ex
from .results import atomic_write

__all__ = [
    "normalize_sweep",
    "plan_cases",
    "table_columns",
    "execute_case",
    "run_cases",
    "run_sweep",
    "read_table",
    "ResultsTable",
    "SweepOutcome",
    "Progress",
    "parquet_available",
    "connect_scheduler",
]

_SWEEP_KEYS = ("mode", "axes", "cases", "workers", "save_results", "scheduler")
_RANGE_KEYS = ("start", "stop", "step", "num")
_MAX_CASES = 1_000_000
_STATUS_COLUMNS = (
    "success",
    "message",
    "endurance_s",
    "resimulated_endurance_s",
    "failing_joint",
    "co_failing_joints",
)
_TAIL_COLUMNS = ("solver_status", "iterations", "wall_time_s", "worker", "inputs")
_FLOAT_COLUMNS = ("endurance_s", "resimulated_endurance_s", "wall_time_s")


# --------------------------------------------------------------------------- declaration
def _is_range(v) -> bool:
    return isinstance(v, dict) and bool(v) and set(v) <= set(_RANGE_KEYS)


def _expand_axis(where: str, v) -> list:
    """Values of one axis: an array, a {start, stop, step} or {start, stop, num} table, or a scalar."""
    if isinstance(v, list):
        if not v:
            ex._fail(where, "must not be an empty array")
        return list(v)
    if isinstance(v, dict):
        keys = set(v)
        if not keys <= set(_RANGE_KEYS):
            bad = sorted(keys - set(_RANGE_KEYS))[0]
            ex._fail(f"{where}.{bad}", f"unknown key; a range has keys {', '.join(_RANGE_KEYS)} (step or num)")
        if not ({"start", "stop"} <= keys and len(keys & {"step", "num"}) == 1):
            ex._fail(where, "a range needs start, stop and one of step, num")
        num = ex._Num()
        start, stop = num.check(f"{where}.start", v["start"]), num.check(f"{where}.stop", v["stop"])
        if "num" in v:
            n = ex._Num(ge=1, integer=True).check(f"{where}.num", v["num"])
            if n == 1:
                return [start]
            return [float(f"{start + (stop - start) * i / (n - 1):.12g}") for i in range(n)]
        step = ex._Num(gt=0.0).check(f"{where}.step", v["step"])
        if stop < start:
            ex._fail(where, f"stop ({stop:g}) must be >= start ({start:g})")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > _MAX_CASES:
            ex._fail(where, f"{n} values is too many (at most {_MAX_CASES})")
        return [float(f"{start + i * step:.12g}") for i in range(n)]
    return [v]


def normalize_sweep(raw, exp: "ex.Experiment") -> dict:
    """Validate a ``[sweep]`` table → {"mode", "axes": {path: [values]}, "cases": [{path: value}], ...}."""
    ex._check_table("sweep", raw, _SWEEP_KEYS)
    mode = ex._Choice(("grid", "list")).check("sweep.mode", raw.get("mode", "grid"))
    axes_raw = raw.get("axes", {})
    if not isinstance(axes_raw, dict):
        ex._fail("sweep.axes", f"must be a table of parameter = values, got {ex._type_name(axes_raw)}")
    axes = {}
    for path, v in ex.flatten(axes_raw, is_leaf=_is_range).items():
        where = f"sweep.axes.{path}"
        if ex._leaf_spec(path) is None:
            ex._fail(where, f"not a parameter that can be swept; valid: {', '.join(ex.SWEEPABLE)} (* = joint name)")
        values = _expand_axis(where, v)
        for i, x in enumerate(values):
            exp.case_spec({path: x}, where=f"{where}[{i}]")
        axes[path] = values
    cases = []
    cases_raw = raw.get("cases", [])
    if not isinstance(cases_raw, list) or not all(isinstance(c, dict) for c in cases_raw):
        ex._fail("sweep.cases", "must be an array of tables ([[sweep.cases]]) of parameter = value")
    for i, c in enumerate(cases_raw):
        flat = ex.flatten(c)
        exp.case_spec(flat, where=f"sweep.cases[{i}]")
        cases.append(flat)
    if mode == "list" and axes:
        lengths = {p: len(v) for p, v in axes.items()}
        if len(set(lengths.values())) > 1:
            ex._fail("sweep.axes", "mode = \"list\" needs axes of equal length, got " + ", ".join(f"{p}: {n}" for p, n in lengths.items()))
    if not axes and not cases:
        ex._fail("sweep", "give [sweep.axes] and/or [[sweep.cases]]")
    n = (math.prod(len(v) for v in axes.values()) if mode == "grid" else len(next(iter(axes.values())))) if axes else 0
    if n + len(cases) > _MAX_CASES:
        ex._fail("sweep", f"{n + len(cases)} cases is too many (at most {_MAX_CASES})")
    workers = raw.get("workers")
    if workers is not None:
        workers = ex._Num(ge=1, integer=True).check("sweep.workers", workers)
    scheduler = raw.get("scheduler")
    if scheduler is not None:
        scheduler = ex._Str("a Dask scheduler address (string)").check("sweep.scheduler", scheduler)
    return {
        "mode": mode,
        "axes": axes,
        "cases": cases,
        "workers": workers,
        "save_results": ex._Bool().check("sweep.save_results", raw.get("save_results", False)),
        "scheduler": scheduler,
    }


def _override_sets(sweep: Mapping) -> list[dict]:
    axes = sweep["axes"]
    out = []
    if axes:
        paths = list(axes)
        rows = itertools.product(*axes.values()) if sweep["mode"] == "grid" else zip(*axes.values())
        out = [dict(zip(paths, r)) for r in rows]
    return out + [dict(c) for c in sweep["cases"]]


def plan_cases(
    exp: "ex.Experiment", override_sets: Sequence[Mapping] | None = None, tag: str = "sweep", id_salt: str | None = None
) -> list[dict]:
    """The cases of a sweep (or of explicit override sets), in declaration order.

    Args:
        exp: the experiment (its ``base`` and, by default, its ``sweep``).
        override_sets: dotted path → value per case (default: the sweep's).
        tag: name of the cases in error messages.
        id_salt: when given, case i's id also hashes ``f"{id_salt}:{i}"`` (so
            identical inputs at different positions are distinct cases).

    Returns:
        dicts ``{"id", "index", "values", "spec"}``: ``values`` maps each varied
        path to its value, ``spec`` is the resolved case (plain, picklable).
        Duplicate cases (same id) are kept once.
    """
    import hashlib

    sets = _override_sets(exp.sweep) if override_sets is None else list(override_sets)
    cases, seen = [], set()
    for i, ov in enumerate(sets):
        spec = exp.case_spec(ov, where=f"{tag}[{i}]")
        cid = ex.case_id(spec)
        if id_salt is not None:
            cid = hashlib.sha256(f"{cid}|{id_salt}:{i}".encode()).hexdigest()[: len(cid)]
        if cid in seen:
            continue
        seen.add(cid)
        cases.append({"id": cid, "index": len(cases), "values": dict(ov), "spec": spec})
    return cases


def table_columns(cases: Sequence[Mapping], exp: "ex.Experiment") -> list[str]:
    """Columns of the results table of ``cases``."""
    varied: list[str] = []
    for c in cases:
        for p in c["values"]:
            if p not in varied:
                varied.append(p)
    joints: list[str] = []
    for c in cases:
        for j in c["spec"]["fatigue"]["joints"]:
            if j not in joints:
                joints.append(j)
    params = ex.parameters_for(exp.base)
    q_names = list(params.joint_names)
    return (
        ["case_id", "case_index"]
        + varied
        + list(_STATUS_COLUMNS)
        + [f"TL_{j}" for j in joints]
        + [f"T_{j}" for j in joints]
        + [f"q_{n}" for n in q_names]
        + list(_TAIL_COLUMNS)
    )


# --------------------------------------------------------------------------- worker side
_LOCAL = threading.local()
_MAX_CACHED_MODELS = 8  # models (with their NLPs) kept per worker thread
_BUILD_LOCK = threading.Lock()  # CasADi graph construction is not thread-safe: build one at a time


@dataclass
class _Context:
    model: Any
    statics: Any
    params: Any
    problems: dict = field(default_factory=dict)


def _context(spec: Mapping) -> tuple[_Context, Any]:
    """(model context, built problem) for a case, from this thread's cache (built on first use)."""
    from .problem import build_problem
    from .statics import build_statics

    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = OrderedDict()
    key = ex.model_key(spec)
    if key in cache:
        cache.move_to_end(key)
    joints = tuple(spec["fatigue"]["joints"])
    pkey = (spec["solver"]["formulation"], joints)
    ctx = cache.get(key)
    if ctx is None or pkey not in ctx.problems:
        with _BUILD_LOCK:
            if ctx is None:
                model = ex.model_for(spec)
                ctx = cache[key] = _Context(model=model, statics=build_statics(model), params=model.params)
                while len(cache) > _MAX_CACHED_MODELS:  # e.g. a sweep over subjects: keep the recent ones
                    cache.popitem(last=False)
            ctx.problems[pkey] = build_problem(ctx.model, ctx.statics, spec["solver"]["formulation"], fatigue_joints=joints)
    return ctx, ctx.problems[pkey]


def _init_worker(spec: Mapping | None) -> None:
    """Process-pool initializer: build the base case's model and NLP once."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if spec is not None:
        try:
            _context(spec)
        except Exception:  # reported per case instead
            pass


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if v is None:
        return ""
    return str(v).replace("\r", " ").replace("\n", " ")


def execute_case(case: Mapping, save_dir: str | None = None) -> dict:
    """Solve one case (in whatever process runs it) → the table row as a dict of values.

    Never raises for a bad case: an exception becomes a failed row whose
    message names it.
    """
    from .solve import solve

    t0 = time.perf_counter()
    spec = case["spec"]
    row: dict = {"case_id": case["id"], "case_index": case["index"]}
    for p, v in case["values"].items():
        row[p] = ex.get_path(spec, p)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["inputs"] = json.dumps(spec, sort_keys=True, separators=(",", ":"))
    try:
        ctx, problem = _context(spec)
        task = ex.task_from_spec(spec, ctx.params)
        res = solve(problem, ctx.model, ctx.statics, task, starts=spec["solver"]["starts"], seed=spec["solver"]["seed"])
    except Exception as exc:  # noqa: BLE001 - a case must never stop the sweep
        msg = str(exc).splitlines()[0] if str(exc) else ""
        row.update(
            success=False,
            message=f"invalid case: {type(exc).__name__}: {msg}",
            endurance_s=math.nan,
            resimulated_endurance_s=math.nan,
            failing_joint="",
            co_failing_joints="",
            solver_status="error",
            iterations=0,
            wall_time_s=time.perf_counter() - t0,
        )
        return row
    row.update(
        success=bool(res.success),
        message=res.message,
        endurance_s=float(res.endurance_time_s),
        resimulated_endurance_s=float(res.resimulated_endurance_time_s),
        failing_joint=res.failing_joint if res.success else "",  # a non-answer has no failing joints
        co_failing_joints=";".join(res.co_failing_joints) if res.success else "",
        solver_status=res.solver["status"],
        iterations=int(res.solver["iterations"]),
    )
    for j, v in res.target_load.items():
        row[f"TL_{j}"] = float(v)
    for j, v in res.joint_endurance_s.items():
        row[f"T_{j}"] = float(v)
    for n, v in res.q.items():
        row[f"q_{n}"] = float(v)
    if save_dir:
        res.save(Path(save_dir) / f"{case['id']}.json")
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _execute_many(cases: Sequence[Mapping], save_dir: str | None = None) -> list[dict]:
    return [execute_case(c, save_dir) for c in cases]


# --------------------------------------------------------------------------- the table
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
                raise ValueError(f"{self.path} is being written by another sweep (locked); wait for it or use another output directory") from None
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
                raise ValueError(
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
        line = self._line(_fmt(row.get(c)) for c in self.columns)
        self._fh.write(line)
        self._fh.flush()
        self.done[str(row["case_id"])] = {c: _fmt(row.get(c)) for c in self.columns}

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
    if column in _FLOAT_COLUMNS or column.startswith(("TL_", "T_", "q_")):
        return float(text) if text else math.nan
    if column in ("case_id", "message", "failing_joint", "co_failing_joints", "solver_status", "worker", "inputs"):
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


# --------------------------------------------------------------------------- progress
class Progress:
    """A progress line with rate and ETA on stderr (``\\r``-updated on a terminal)."""

    def __init__(self, total: int, skipped: int = 0, label: str = "sweep", stream=None, min_interval_s: float = 0.2):
        self.total, self.skipped, self.label = total, skipped, label
        self.stream = stream or sys.stderr
        self.done = skipped
        self.failed = 0
        self.t0 = time.perf_counter()
        self.last = -math.inf
        self.min_interval = min_interval_s
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        if skipped:
            print(f"{label}: resuming, {skipped} of {total} cases already in the table", file=self.stream, flush=True)

    def __call__(self, done: int, total: int, row: Mapping | None) -> None:
        self.done = done
        if row is not None and not row.get("success"):
            self.failed += 1
        now = time.perf_counter()
        final = done >= total
        if not final and now - self.last < (self.min_interval if self.tty else max(2.0, self.min_interval)):
            return
        self.last = now
        ran = done - self.skipped
        elapsed = now - self.t0
        rate = ran / elapsed if elapsed > 0 and ran > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else math.inf
        eta_s = "--" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        width = 24
        filled = int(width * done / total) if total else width
        bar = "#" * filled + "." * (width - filled)
        text = f"{self.label} [{bar}] {done}/{total} ({self.failed} failed) {rate:.1f} cases/s ETA {eta_s}"
        if self.tty:
            print("\r" + text, end="\n" if final else "", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)


# --------------------------------------------------------------------------- running
@dataclass
class SweepOutcome:
    """A finished (or interrupted) run of cases.

    Attributes:
        table: CSV path. parquet: Parquet path or None.
        total: cases in the sweep; computed: run now; skipped: already in the table.
        succeeded, failed: over all rows of the table.
        wall_time_s: of this run; cases_per_s: computed / wall time.
        rows: every row of the table (typed), in case order.
        files: name → path.
        dropped_partial_line: the table had a partial last line (killed writer), dropped.
        executor: "serial", "processes" or "dask".
    """

    table: Path
    parquet: Path | None
    total: int
    computed: int
    skipped: int
    succeeded: int
    failed: int
    wall_time_s: float
    rows: list
    files: dict
    dropped_partial_line: bool = False
    executor: str = "serial"

    @property
    def cases_per_s(self) -> float:
        return self.computed / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def summary(self) -> dict:
        return {
            "table": str(self.table),
            "parquet": str(self.parquet) if self.parquet else None,
            "total": self.total,
            "computed": self.computed,
            "skipped": self.skipped,
            "succeeded": self.succeeded,
            "failed": self.failed,
            "wall_time_s": self.wall_time_s,
            "cases_per_s": self.cases_per_s,
            "executor": self.executor,
        }


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _run_serial(pending, save_dir, emit):
    for c in pending:
        emit(execute_case(c, save_dir))


def _run_processes(pending, workers, save_dir, emit, init_spec, start_method="spawn"):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context(start_method)
    window = max(2 * workers, 4)
    it = iter(pending)
    broken = RuntimeError(
        "a sweep worker process died (killed, out of memory, or, when the sweep is called from a script, the call is not"
        ' under `if __name__ == "__main__":` - workers are spawned); finished cases are in the table, run again to resume,'
        " or run serially with workers=1"
    )
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(init_spec,)) as pool:
        running = set()
        try:
            try:
                for c in itertools.islice(it, window):
                    running.add(pool.submit(execute_case, c, save_dir))
                while running:
                    finished, running = wait(running, return_when=FIRST_COMPLETED)
                    for f in finished:
                        try:
                            row = f.result()
                        except BrokenProcessPool:
                            raise
                        except Exception as exc:  # noqa: BLE001 - execute_case never raises for a case: infrastructure
                            text = str(exc).splitlines()[0] if str(exc) else ""
                            raise RuntimeError(
                                f"a sweep worker failed ({type(exc).__name__}: {text}); finished cases are in the table,"
                                " run again to resume"
                            ) from exc
                        emit(row)
                        nxt = next(it, None)
                        if nxt is not None:
                            running.add(pool.submit(execute_case, nxt, save_dir))
            except BrokenProcessPool:
                raise broken from None
        except BaseException:
            for f in running:
                f.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def _worker_probe() -> str:
    """Runs on every Dask worker at connection time: unpickling it needs fatigue_posture there."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _probe_address(address: str, timeout_s: float) -> None:
    """Parse a scheduler address and, for tcp/tls, open a plain TCP connection (fails in ms when refused)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
    except Exception as exc:  # noqa: BLE001 - any parse error is a bad address
        raise ValueError(f"not a Dask scheduler address: {address!r} ({exc})") from None
    if scheme not in _SCHEMES:
        raise ValueError(f"not a Dask scheduler address: {address!r} (unknown protocol {scheme!r}; e.g. tcp://HOST:8786)")
    if scheme in ("tcp", "tls"):
        try:
            host, port = parse_host_port(location)
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"not a Dask scheduler address: {address!r} ({exc}; e.g. tcp://HOST:8786)") from None
        try:
            with socket.create_connection((host, int(port)), timeout=timeout_s):
                pass
        except OSError as exc:
            reason = exc.strerror or str(exc) or type(exc).__name__
            raise ValueError(f"cannot connect to the Dask scheduler {address}: {reason}") from None


def connect_scheduler(scheduler, timeout_s: float = 20.0):
    """Connect to a Dask scheduler and check it can run cases, before anything is computed.

    Args:
        scheduler: an address (``tcp://HOST:PORT``) or a ``distributed.Client``.
        timeout_s: for the connection and for waiting for a first worker.

    Returns:
        ``(client, owned)``; close the client when ``owned``.

    Raises:
        ValueError: one line: dask.distributed missing, a malformed or
            unreachable address, no worker within ``timeout_s``, or workers
            that cannot import fatigue_posture.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ValueError('a Dask scheduler needs dask.distributed: pip install "fatigue-posture[dask]"') from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ValueError(f"a Dask scheduler address must be a string like tcp://HOST:8786, got {scheduler!r}")
    address = scheduler.strip()
    _probe_address(address, min(timeout_s, 5.0))
    try:
        client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, AssertionError (protocol), ...
        raise ValueError(f"cannot connect to the Dask scheduler {address}: {str(exc) or type(exc).__name__}") from None
    try:
        if not client.nthreads():
            try:
                client.wait_for_workers(1, timeout=timeout_s)
            except Exception:  # noqa: BLE001 - TimeoutError
                raise ValueError(f"the Dask scheduler {address} has no workers (waited {timeout_s:g} s)") from None
        try:
            client.run(_worker_probe)
        except Exception as exc:  # noqa: BLE001
            raise ValueError(
                f"the Dask workers of {address} cannot run fatigue-posture ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''});"
                " install it on every worker"
            ) from None
    except BaseException:
        client.close()
        raise
    return client, True


def _infrastructure_error(exc: BaseException) -> RuntimeError:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return RuntimeError(
        f"the Dask cluster failed while running cases ({type(exc).__name__}: {text}); finished cases are in the table,"
        " run again to resume"
    )


def _run_dask(pending, scheduler, save_dir, emit):
    client, own = connect_scheduler(scheduler)
    from distributed import as_completed

    try:
        try:
            nthreads = sum(client.nthreads().values()) or 1
            window = max(4 * nthreads, 8)
            it = iter(pending)
            first = [client.submit(execute_case, c, save_dir, pure=False) for c in itertools.islice(it, window)]
            queue = as_completed(first, loop=client.loop)
        except Exception as exc:  # noqa: BLE001 - lost scheduler etc.
            raise _infrastructure_error(exc) from exc
        for fut in queue:
            try:
                row = fut.result()
            except Exception as exc:  # noqa: BLE001 - infrastructure, not a case result: stop, do not record it as done
                raise _infrastructure_error(exc) from exc
            emit(row)
            fut.release()
            nxt = next(it, None)
            if nxt is not None:
                try:
                    queue.add(client.submit(execute_case, nxt, save_dir, pure=False))
                except Exception as exc:  # noqa: BLE001
                    raise _infrastructure_error(exc) from exc
    finally:
        if own:
            client.close()


def run_cases(
    cases: Sequence[Mapping],
    table_path: str | Path,
    columns: Sequence[str],
    *,
    workers: int | None = None,
    scheduler=None,
    progress: bool | Callable | None = None,
    save_dir: str | Path | None = None,
    parquet: bool = True,
    label: str = "sweep",
) -> SweepOutcome:
    """Run the cases not yet in ``table_path``, appending each row as it finishes.

    Args:
        cases: from :func:`plan_cases`.
        table_path: CSV results table (created, or resumed).
        columns: from :func:`table_columns` (must match an existing table).
        workers: local processes (default: all cores; 1 = serial in this process).
        scheduler: Dask scheduler address or ``distributed.Client`` (overrides workers).
        progress: True for a stderr progress line, a callable ``(done, total, row)``, or None.
        save_dir: also save every case's full result JSON there.
        parquet: write ``<table>.parquet`` at the end when pyarrow is installed.
        label: name in the progress line.

    Returns:
        A :class:`SweepOutcome`. KeyboardInterrupt stops the run; every row
        written until then stays in the table.

    Raises:
        ValueError: bad input: another sweep's table, a locked table, an
            unreachable or unusable Dask scheduler (checked before any case runs).
        RuntimeError: the infrastructure failed mid-run (a worker process
            died, the Dask cluster was lost); finished rows stay in the table.
    """
    table_path = Path(table_path)
    if save_dir is not None:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
        save_dir = str(save_dir)
    t0 = time.perf_counter()
    total = len(cases)
    with ResultsTable(table_path, columns) as table:
        ids = {c["id"] for c in cases}
        skipped = sum(1 for i in table.done if i in ids)
        pending = [c for c in cases if c["id"] not in table.done]
        if progress is True:
            progress = Progress(total, skipped, label=label)
        elif progress is False:
            progress = None
        done = [skipped]
        computed = [0]

        def emit(row):
            table.append(row)
            done[0] += 1
            computed[0] += 1
            if progress:
                progress(done[0], total, row)

        if scheduler is not None:
            executor = "dask"
        else:
            n = _default_workers() if workers is None else int(workers)
            n = min(n, len(pending))
            executor = "processes" if n > 1 else "serial"
        if pending:
            if executor == "dask":
                _run_dask(pending, scheduler, save_dir, emit)
            elif executor == "processes":
                _run_processes(pending, n, save_dir, emit, pending[0]["spec"])
            else:
                _run_serial(pending, save_dir, emit)
        elif progress:
            progress(done[0], total, None)
        dropped = table.dropped_partial
    wall = time.perf_counter() - t0
    files = {"table": table_path}
    pq_path = write_parquet(table_path, table_path.with_suffix(".parquet")) if parquet else None
    if pq_path:
        files["parquet"] = pq_path
    order = {c["id"]: c["index"] for c in cases}
    rows = [r for r in read_table(table_path) if r["case_id"] in order]
    rows.sort(key=lambda r: order[r["case_id"]])
    ok = sum(1 for r in rows if r["success"])
    return SweepOutcome(
        table=table_path,
        parquet=pq_path,
        total=total,
        computed=computed[0],
        skipped=skipped,
        succeeded=ok,
        failed=len(rows) - ok,
        wall_time_s=wall,
        rows=rows,
        files=files,
        dropped_partial_line=dropped,
        executor=executor,
    )


def run_sweep(
    exp: "ex.Experiment",
    out_dir: str | Path,
    *,
    scheduler=None,
    workers: int | None = None,
    progress: bool | Callable | None = True,
    parquet: bool = True,
) -> SweepOutcome:
    """Run the ``[sweep]`` of an experiment into ``out_dir/sweep.csv`` (resumes).

    ``scheduler`` and ``workers`` override the file's ``sweep.scheduler`` /
    ``sweep.workers``.
    """
    if exp.sweep is None:
        raise ValueError(f"experiment {exp.name} has no [sweep] table")
    out = Path(out_dir)
    cases = plan_cases(exp)
    columns = table_columns(cases, exp)
    save_dir = out / "sweep_cases" if exp.sweep["save_results"] else None
    return run_cases(
        cases,
        out / "sweep.csv",
        columns,
        workers=workers if workers is not None else exp.sweep["workers"],
        scheduler=scheduler if scheduler is not None else exp.sweep["scheduler"],
        progress=progress,
        save_dir=save_dir,
        parquet=parquet,
    )
