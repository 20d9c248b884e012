"""Running many cases into a results table: in this process, in local processes or on a Dask cluster.

:func:`run_cases` runs the cases not yet in a :class:`~.table.ResultsTable` and appends each row as it finishes; ``execute`` (e.g.
:func:`fatigue_posture.studies.sweep.execute_case`) must be a picklable module-level function. ``workers=N`` runs a spawned
``ProcessPoolExecutor`` whose workers build the model and NLP once (``initializer``); ``scheduler`` a Dask cluster, checked
(:func:`~.cluster.connect_scheduler`) before anything runs. Results do not depend on where a case ran.

An environment error of a case raises :class:`~fatigue_posture.errors.InfrastructureError` and stops the run (finished rows stay; a resume
retries the case); ``KeyboardInterrupt`` is never written as a row. Worker processes ignore SIGINT (the parent terminates them and
re-raises), are spawned with SIGINT blocked (no traceback from a Ctrl-C during their start-up), and die with the parent even on SIGKILL
(``prctl(PR_SET_PDEATHSIG)`` on Linux, and everywhere a thread watching the parent process). The workers never import the caller's
``__main__`` (:func:`~fatigue_posture.interrupts.main_hidden`), so a plain script that runs a sweep at its top level, without an ``if __name__ == "__main__":``
guard, works and its top level runs once (an ``execute`` or ``initializer`` defined in ``__main__`` needs it: then it is imported, guarded).
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable, Iterator, Mapping, Sequence

from ..interrupts import main_hidden
from ..errors import InfrastructureError, InputError, OutputError
from .cluster import connect_scheduler, one_line, run_dask, worker_probe
from .schema import MAX_WORKERS
from .table import ResultsTable, check_table_file, read_table, write_parquet

__all__ = ["SweepOutcome", "TablePlan", "run_cases", "connect_scheduler", "default_workers", "progress_bar", "worker_probe",
           "worker_start", "MAX_WORKERS"]


class _ProgressBar:
    """A ``tqdm`` bar as a progress callback ``(done, total, row)``, with the count of failed cases."""

    def __init__(self, bar):
        self.bar, self.failed = bar, 0

    def __call__(self, done: int, total_: int, row) -> None:
        ok = row.get("success") if isinstance(row, Mapping) else getattr(row, "success", True)
        if row is not None and not ok:
            self.failed += 1
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(done - self.bar.n)
        if done >= total_:
            self.bar.close()

    def close(self) -> None:
        self.bar.close()


def progress_bar(total: int, skipped: int = 0, label: str = "cases") -> _ProgressBar:
    """A ``tqdm`` progress callback ``(done, total, row)`` (``row``: a dict or a result, with ``success``); ``.close()`` ends it."""
    from tqdm.auto import tqdm

    return _ProgressBar(tqdm(total=total, initial=skipped, desc=label + (f" (resumed: {skipped} done)" if skipped else ""),
                             unit="case", dynamic_ncols=True, mininterval=0.5))


@dataclass
class SweepOutcome:
    """A finished (or interrupted) run of cases.

    Attributes:
        total: cases in the sweep; computed: run now; skipped: already in the table.
        succeeded, failed: over all rows of the table (typed, in case order: ``rows``).
        wall_time_s: of this run; cases_per_s: computed / wall time.
        reseeded: cases solved again with a neighbour's answer as seed (among ``computed``).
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
    reseeded: int = 0

    @property
    def cases_per_s(self) -> float:
        return self.computed / self.wall_time_s if self.wall_time_s > 0 else math.inf

    def summary(self) -> dict:
        """The numbers of the run (``summary.json``), paths as text."""
        out = {k: getattr(self, k) for k in ("table", "parquet", "total", "computed", "skipped", "succeeded", "failed", "wall_time_s",
                                             "cases_per_s", "executor", "reseeded")}
        out["table"], out["parquet"] = str(self.table), str(self.parquet) if self.parquet else None
        return out


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """End this worker process when ``parent_pid`` is no longer its parent (Linux prctl, and a polling thread)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the thread below does it
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="fatigue-posture-parent-watch", daemon=True).start()


def worker_start(parent_pid: int, initializer: Callable | None, initargs: tuple) -> None:
    """Process-pool initializer: ignore SIGINT, die with the parent, then run ``initializer(*initargs)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the parent while spawning
    _die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


@contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread while worker processes are spawned (they inherit the mask); a pending Ctrl-C arrives after."""
    on = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if on:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if on:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _stop_pool(pool, running) -> None:
    """Cancel what is queued and end the worker processes now (terminate, then kill)."""
    for f in running:
        f.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except (OSError, ValueError, AttributeError):
            pass
    deadline = time.monotonic() + 5.0
    for p in procs:
        try:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)
        except (OSError, ValueError, AttributeError, AssertionError):
            pass
    pool.shutdown(wait=False, cancel_futures=True)


def _run_processes(pending, workers, execute, save_dir, emit, initializer, initargs):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    window = max(2 * workers, 4)
    it = iter(pending)
    hide = all(getattr(getattr(f, "func", f), "__module__", None) != "__main__" for f in (execute, initializer))  # else: they need it
    why = "killed or out of memory" if hide else 'killed, out of memory, or the calling script lacks `if __name__ == "__main__":`'
    broken = InfrastructureError(f"a sweep worker process died ({why}); finished cases are in the table, run again to resume, or run"
                                 " serially with workers=1")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=worker_start,
                               initargs=(os.getpid(), initializer, tuple(initargs)))
    running: set = set()

    def submit(case):
        with main_hidden(hide):  # a submit may spawn a worker process
            return pool.submit(execute, case, save_dir)

    try:
        with _sigint_blocked():  # the workers are spawned by the first submits
            for c in itertools.islice(it, window):
                running.add(submit(c))
        while running:
            finished, running = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                try:
                    row = f.result()
                except BrokenProcessPool:
                    raise broken from None
                except InfrastructureError:
                    raise  # an environment error of a case, named by the worker
                except Exception as exc:  # noqa: BLE001 - execute never raises for a case: infrastructure
                    raise InfrastructureError(f"a sweep worker failed ({one_line(exc)}); finished cases are in the table, "
                                              "run again to resume") from None
                emit(row)
                nxt = next(it, None)
                if nxt is not None:
                    running.add(submit(nxt))
    except BaseException:
        _stop_pool(pool, running)
        raise
    pool.shutdown(wait=True)


class TablePlan:
    """The cases, columns, table path and fingerprint of one study, planned before anything is written."""

    def __init__(self, cases: list, columns: list, table: Path, fingerprint: str | None):
        self.cases, self.columns, self.table, self.fingerprint = cases, columns, Path(table), fingerprint

    def check(self, restart: bool = False) -> int:
        """Read-only check of the table (lock, columns, fingerprint; InputError if it cannot take the rows) → its complete rows."""
        return check_table_file(self.table, self.columns, self.fingerprint, restart=restart)


def run_cases(cases: Sequence[Mapping], table_path: str | Path, columns: Sequence[str], execute: Callable[[Mapping, str | None], dict],
              *, initializer: Callable | None = None, initargs: tuple = (), workers: int | None = None, scheduler=None,
              progress: bool | Callable | None = None, save_dir: str | Path | None = None, parquet: bool = True, label: str = "sweep",
              fingerprint: str | None = None, restart: bool = False, rerun: bool = False) -> SweepOutcome:
    """Run the cases not yet in ``table_path``, appending each row as it finishes.

    Args:
        cases: dicts with ``id`` and ``index`` (:func:`fatigue_posture.studies.sweep.plan_cases`).
        columns: the table's columns (must match an existing table).
        execute: ``execute(case, save_dir) -> row``; a row for every answer or no-answer; raises InfrastructureError for an
            environment error (the run stops, the case gets no row and a resume retries it).
        initializer, initargs: run once in each local worker process.
        workers: local processes (default: all cores; 1 = serial in this process).
        scheduler: Dask scheduler address or ``distributed.Client`` (overrides workers).
        progress: True for a stderr progress line, a callable ``(done, total, row)``, or None.
        save_dir: also save every case's full result JSON there; parquet: also ``<table>.parquet`` (with pyarrow).
        fingerprint: the experiment's fingerprint, written into every row as ``experiment_id``; an existing table whose
            rows carry another is refused.
        restart: start the table afresh (emptied under its lock, the old Parquet file removed) instead of resuming it.
        rerun: run every given case even when the table has its row (the new row supersedes the old:
            :func:`~fatigue_posture.studies.table.read_table` keeps the last row per case).

    KeyboardInterrupt stops the run (worker processes are ended); every row written until then stays in the table.

    Raises:
        InputError: another sweep's or experiment's table, a locked table, too many workers, an unreachable or
            unusable Dask scheduler (checked before any case runs).
        InfrastructureError: a worker process died, the Dask cluster was lost or a case met an environment error.
        OutputError: the table could not be written (disk full); it keeps its whole rows.
    """
    table_path = Path(table_path)
    if workers is not None and not 1 <= int(workers) <= MAX_WORKERS:
        raise InputError(f"workers must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
    t0 = time.perf_counter()
    with ResultsTable(table_path, columns, fingerprint, restart=restart) as table:
        save = _prepare_outputs(table_path, save_dir, restart)
        ids = {c["id"] for c in cases}
        skipped = 0 if rerun else sum(1 for i in table.done if i in ids)
        pending = list(cases) if rerun else [c for c in cases if c["id"] not in table.done]
        n = 0 if scheduler is not None else min(default_workers() if workers is None else int(workers), len(pending))
        executor = "dask" if scheduler is not None else "processes" if n > 1 else "serial"
        emit = _Emitter(table, progress_bar(len(cases), skipped, label=label) if progress is True else progress or None,
                        len(cases), skipped)
        if pending:
            try:
                _dispatch(executor, n, scheduler, pending, execute, save, emit, initializer, initargs)
            finally:
                emit.close()
        elif emit.progress:
            emit.progress(emit.done, len(cases), None)
        dropped = table.dropped_partial
    return _outcome(table_path, cases, parquet, emit.computed, skipped, time.perf_counter() - t0, dropped, executor)


def _prepare_outputs(table_path: Path, save_dir: str | Path | None, restart: bool) -> str | None:
    """Remove a restarted table's old Parquet file and create ``save_dir``; ``save_dir`` as text (None: results not saved)."""
    if restart:
        try:
            table_path.with_suffix(".parquet").unlink(missing_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot remove {table_path.with_suffix('.parquet')}: {exc.strerror or exc}") from None
    if save_dir is None:
        return None
    try:
        Path(save_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create {save_dir}: {exc.strerror or exc}") from None
    return str(save_dir)


def _dispatch(executor: str, n: int, scheduler, pending: list, execute: Callable, save: str | None, emit: Callable,
              initializer: Callable | None, initargs: tuple) -> None:
    """Run the pending cases on the chosen executor, ``emit(row)`` each result in this process."""
    if executor == "dask":
        run_dask(pending, scheduler, execute, save, emit)
    elif executor == "processes":
        _run_processes(pending, n, execute, save, emit, initializer, initargs)
    else:
        for c in pending:
            emit(execute(c, save))


class _Emitter:
    """Appends each finished row to the table, counts it and reports the progress."""

    def __init__(self, table: ResultsTable, progress: Callable | None, total: int, skipped: int):
        self.table, self.progress, self.total = table, progress, total
        self.done, self.computed = skipped, 0

    def __call__(self, row: dict) -> None:
        self.table.append(row)
        self.done += 1
        self.computed += 1
        if self.progress:
            self.progress(self.done, self.total, row)

    def close(self) -> None:
        close = getattr(self.progress, "close", None)
        if close is not None:
            close()


def _outcome(table_path: Path, cases: Sequence[Mapping], parquet: bool, computed: int, skipped: int, wall: float, dropped: bool,
             executor: str) -> SweepOutcome:
    """The :class:`SweepOutcome` of a run: the table's rows of ``cases`` (in case order), and its Parquet file."""
    order = {c["id"]: c["index"] for c in cases}
    pq_path = write_parquet(table_path, table_path.with_suffix(".parquet"), ids=order) if parquet else None
    rows = sorted((r for r in read_table(table_path) if r["case_id"] in order), key=lambda r: order[r["case_id"]])
    ok = sum(1 for r in rows if r["success"])
    return SweepOutcome(table=table_path, parquet=pq_path, total=len(cases), computed=computed, skipped=skipped, succeeded=ok,
                        failed=len(rows) - ok, wall_time_s=wall, rows=rows,
                        files={"table": table_path, **({"parquet": pq_path} if pq_path else {})}, dropped_partial_line=dropped,
                        executor=executor)
