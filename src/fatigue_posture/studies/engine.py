"""Running many cases: serially, in local processes or on a Dask cluster, into a results table.

:func:`run_cases` runs the cases not yet in a :class:`~.table.ResultsTable`
and appends each row as it finishes; the work function (``execute``, e.g.
:func:`fatigue_posture.studies.sweep.execute_case`) runs wherever the case
runs and must be a picklable module-level function. Executors:

* ``workers=1`` — this process;
* ``workers=N`` — a ``ProcessPoolExecutor`` (spawn) whose workers run the
  ``initializer`` once (building the model and NLP) and reuse it;
* ``scheduler=ADDRESS`` (or a ``distributed.Client``) — a Dask cluster,
  connected to and checked (:func:`connect_scheduler`) before anything runs.

Results do not depend on where a case ran. Progress is a ``tqdm`` bar (a
widget in notebooks, a line on stderr in terminals) or a callback.
"""

from __future__ import annotations

import itertools
import math
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

from ..errors import InfrastructureError, InputError
from .table import ResultsTable, read_table, write_parquet

__all__ = ["SweepOutcome", "run_cases", "connect_scheduler", "default_workers", "progress_bar", "worker_probe"]


def progress_bar(total: int, skipped: int = 0, label: str = "cases"):
    """A ``tqdm`` progress callback ``(done, total, row)``: rate, ETA and failed count; ``.close()`` ends it.

    ``row`` is a table row (a dict with ``success``) or a result with a ``success`` attribute.
    """
    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=skipped, desc=label + (f" (resumed: {skipped} done)" if skipped else ""),
               unit="case", dynamic_ncols=True, mininterval=0.5)
    failed = [0]

    def update(done: int, total_: int, row) -> None:
        ok = row.get("success") if isinstance(row, Mapping) else getattr(row, "success", True)
        if row is not None and not ok:
            failed[0] += 1
            bar.set_postfix(failed=failed[0], refresh=False)
        bar.update(done - bar.n)
        if done >= total_:
            bar.close()

    update.close = bar.close
    return update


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


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)

def _run_serial(pending, execute, save_dir, emit):
    for c in pending:
        emit(execute(c, save_dir))


def _run_processes(pending, workers, execute, save_dir, emit, initializer, initargs, start_method="spawn"):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context(start_method)
    window = max(2 * workers, 4)
    it = iter(pending)
    broken = InfrastructureError(
        "a sweep worker process died (killed, out of memory, or, when the sweep is called from a script, the call is not"
        ' under `if __name__ == "__main__":` - workers are spawned); finished cases are in the table, run again to resume,'
        " or run serially with workers=1"
    )
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=initializer, initargs=initargs) as pool:
        running = set()
        try:
            try:
                for c in itertools.islice(it, window):
                    running.add(pool.submit(execute, c, save_dir))
                while running:
                    finished, running = wait(running, return_when=FIRST_COMPLETED)
                    for f in finished:
                        try:
                            row = f.result()
                        except BrokenProcessPool:
                            raise
                        except Exception as exc:  # noqa: BLE001 - execute never raises for a case: infrastructure
                            text = str(exc).splitlines()[0] if str(exc) else ""
                            raise InfrastructureError(
                                f"a sweep worker failed ({type(exc).__name__}: {text}); finished cases are in the table,"
                                " run again to resume"
                            ) from exc
                        emit(row)
                        nxt = next(it, None)
                        if nxt is not None:
                            running.add(pool.submit(execute, nxt, save_dir))
            except BrokenProcessPool:
                raise broken from None
        except BaseException:
            for f in running:
                f.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


_SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def worker_probe() -> str:
    """Runs on every Dask worker at connection time: unpickling it needs fatigue_posture there."""
    return f"{socket.gethostname()}:{os.getpid()}"


def _probe_address(address: str, timeout_s: float) -> None:
    """Parse a scheduler address and, for tcp/tls, open a plain TCP connection (fails in ms when refused)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
    except Exception as exc:  # noqa: BLE001 - any parse error is a bad address
        raise InputError(f"not a Dask scheduler address: {address!r} ({exc})") from None
    if scheme not in _SCHEMES:
        raise InputError(f"not a Dask scheduler address: {address!r} (unknown protocol {scheme!r}; e.g. tcp://HOST:8786)")
    if scheme in ("tcp", "tls"):
        try:
            host, port = parse_host_port(location)
        except Exception as exc:  # noqa: BLE001
            raise InputError(f"not a Dask scheduler address: {address!r} ({exc}; e.g. tcp://HOST:8786)") from None
        try:
            with socket.create_connection((host, int(port)), timeout=timeout_s):
                pass
        except OSError as exc:
            reason = exc.strerror or str(exc) or type(exc).__name__
            raise InputError(f"cannot connect to the Dask scheduler {address}: {reason}") from None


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
        raise InputError('a Dask scheduler needs dask.distributed: pip install "fatigue-posture[dask]"') from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InputError(f"a Dask scheduler address must be a string like tcp://HOST:8786, got {scheduler!r}")
    address = scheduler.strip()
    _probe_address(address, min(timeout_s, 5.0))
    try:
        client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, AssertionError (protocol), ...
        raise InputError(f"cannot connect to the Dask scheduler {address}: {str(exc) or type(exc).__name__}") from None
    try:
        if not client.nthreads():
            try:
                client.wait_for_workers(1, timeout=timeout_s)
            except Exception:  # noqa: BLE001 - TimeoutError
                raise InputError(f"the Dask scheduler {address} has no workers (waited {timeout_s:g} s)") from None
        try:
            client.run(worker_probe)
        except Exception as exc:  # noqa: BLE001
            raise InputError(
                f"the Dask workers of {address} cannot run fatigue-posture ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''});"
                " install it on every worker"
            ) from None
    except BaseException:
        client.close()
        raise
    return client, True


def _infrastructure_error(exc: BaseException) -> InfrastructureError:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return InfrastructureError(
        f"the Dask cluster failed while running cases ({type(exc).__name__}: {text}); finished cases are in the table,"
        " run again to resume"
    )


def _run_dask(pending, scheduler, execute, save_dir, emit):
    client, own = connect_scheduler(scheduler)
    from distributed import as_completed

    try:
        try:
            nthreads = sum(client.nthreads().values()) or 1
            window = max(4 * nthreads, 8)
            it = iter(pending)
            first = [client.submit(execute, c, save_dir, pure=False) for c in itertools.islice(it, window)]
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
                    queue.add(client.submit(execute, nxt, save_dir, pure=False))
                except Exception as exc:  # noqa: BLE001
                    raise _infrastructure_error(exc) from exc
    finally:
        if own:
            client.close()


def run_cases(
    cases: Sequence[Mapping],
    table_path: str | Path,
    columns: Sequence[str],
    execute: Callable[[Mapping, str | None], dict],
    *,
    initializer: Callable | None = None,
    initargs: tuple = (),
    workers: int | None = None,
    scheduler=None,
    progress: bool | Callable | None = None,
    save_dir: str | Path | None = None,
    parquet: bool = True,
    label: str = "sweep",
) -> SweepOutcome:
    """Run the cases not yet in ``table_path``, appending each row as it finishes.

    Args:
        cases: dicts with ``id`` and ``index`` (:func:`fatigue_posture.studies.sweep.plan_cases`).
        table_path: CSV results table (created, or resumed).
        columns: the table's columns (must match an existing table).
        execute: ``execute(case, save_dir) -> row``, never raising for a case.
        initializer, initargs: run once in each local worker process.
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
        InputError: bad input: another sweep's table, a locked table, an
            unreachable or unusable Dask scheduler (checked before any case runs).
        InfrastructureError: the infrastructure failed mid-run (a worker process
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
            progress = progress_bar(total, skipped, label=label)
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
            n = default_workers() if workers is None else int(workers)
            n = min(n, len(pending))
            executor = "processes" if n > 1 else "serial"
        if pending:
            try:
                if executor == "dask":
                    _run_dask(pending, scheduler, execute, save_dir, emit)
                elif executor == "processes":
                    _run_processes(pending, n, execute, save_dir, emit, initializer, initargs)
                else:
                    _run_serial(pending, execute, save_dir, emit)
            finally:
                if progress is not None and hasattr(progress, "close"):
                    progress.close()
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
