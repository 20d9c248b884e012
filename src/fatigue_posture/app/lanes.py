"""Where the app's computations run: a pool of worker processes for the quick ones, worker processes of their own for the long ones.

**The quick pool** (:class:`Pool`: a hold, a switching strategy, a work–rest schedule, a max load, a simulation): one
worker process per core (:func:`pool_size`; ``spawn``, started with the app), each running one job at a time on its main thread, so its
sessions (the built NLPs) stay built and no two solves share CasADi objects, and the solves of different clients run
side by side instead of behind one GIL. A job is a picklable ``fn(cancelled)`` (:func:`quick_job`). The queue takes its
clients in turn (a page's channel, or the JSON API's clients together): a client with many jobs queued delays another's
by one job at most. Every job has a time budget (:data:`~fatigue_posture.limits.APP_QUICK_BUDGET_S`,
``APP_LONG_BUDGET_S`` in the long lanes): over it, it is stopped at its next progress check and answered
:class:`TookTooLong` (503); a pool job still running :attr:`Pool.kill_after_s` later has its process terminated (a new
one starts). A newer job on a request's *channel* (the page sends one per lane of each page load) supersedes the older
ones: answered at once and dropped if still queued (only the newest of a drag's positions is solved), stopped at their
next progress check if running (:class:`~.engine.Cancelled`; the process is told through shared memory), answered
:class:`Superseded` (409). Requests without a channel (the JSON API's clients) never cancel each other.
:class:`Lane` is the same queue on threads of this process (the page's drawings, 3D scenes and exports).

**The long lanes** (:class:`ProcessLane`: a lift, 10–60 s, and the reach map): each in its own worker process
(``spawn``, started on first use), so a long job neither holds the quick pool nor waits for it, and cancelling
is certain: a job between steps stops at the next one (the process checks a shared counter), one inside a solver
call has its process terminated (a new one starts for the next job).
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import pickle
import queue
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from concurrent.futures import Future
from multiprocessing.process import BaseProcess
from typing import Any

from ..errors import InputError
from ..interrupts import main_hidden
from ..limits import APP_LONG_BUDGET_S, APP_QUICK_BUDGET_S
from .engine import Cancelled

__all__ = ["Lane", "Pool", "ProcessLane", "Superseded", "TookTooLong", "WorkerError", "Job", "error_of", "quick_job", "pool_size"]


#: channels whose newest sequence number is remembered (the least recently used are forgotten)
MAX_CHANNELS = 1024


class Superseded(Exception):
    """A newer request on the same channel replaced this one."""


class TookTooLong(Exception):
    """A job ran over its lane's time budget and was stopped."""

    def __init__(self, budget_s: float):
        super().__init__(f"the request took longer than {budget_s:g} s, the app's limit for one request, and was stopped;"
                         " ask for less (fewer search points, phases or cycles) or use the command line")


class WorkerError(Exception):
    """A failure in a worker process, as :func:`error_of` answered it there (or the process stopped): answered the same here."""

    def __init__(self, answer: dict):
        super().__init__(answer.get("error", ""))
        self.answer = answer


def error_of(exc: BaseException) -> dict:
    """A failure as the app answers it: ``{"error": one line, "field" or "superseded", "status"}`` (422 or 413, 409 or 500)."""
    if isinstance(exc, WorkerError):
        return dict(exc.answer)
    if isinstance(exc, Superseded):
        return {"error": "superseded by a newer request", "superseded": True, "status": 409}
    if isinstance(exc, TookTooLong):
        return {"error": str(exc), "field": None, "status": 503}
    if isinstance(exc, InputError):
        return {"error": str(exc).splitlines()[0], "field": getattr(exc, "field", None), "status": getattr(exc, "status", 422)}
    return {"error": f"{type(exc).__name__}: {exc}".splitlines()[0], "field": None, "status": 500}


class Job:
    """A submitted computation: its :class:`~concurrent.futures.Future` and its cancel flag."""

    def __init__(self, fn: Callable, channel: str | None, budget_s: float):
        self.fn = fn
        self.channel = channel
        self.future: Future = Future()
        self.budget_s = budget_s
        self.started: float | None = None  # time.monotonic() when it began to run
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._claimed = False

    def cancel(self) -> None:
        self._cancel.set()

    def claim(self) -> bool:
        """Take the job to run it: False if it was dropped (answered) while queued."""
        with self._lock:
            if self.future.done():
                return False
            self._claimed = True
            return True

    def drop(self) -> None:
        """Answer a queued job :class:`Superseded` now (nothing happens if a worker has taken it): it is never run."""
        with self._lock:
            if not self._claimed and not self.future.done():
                self.future.set_exception(Superseded())

    @property
    def over_budget(self) -> bool:
        return self.started is not None and time.monotonic() - self.started > self.budget_s

    def cancelled(self) -> bool:
        """Superseded or over its budget: the engine stops at its next progress check."""
        return self._cancel.is_set() or self.over_budget


class _TakeTurns:
    """A queue that takes its clients in turn (each client's jobs in order; ``None`` closes it)."""

    def __init__(self) -> None:
        self._clients: OrderedDict[str, deque] = OrderedDict()
        self._ready = threading.Condition()
        self._closed = False

    def put(self, job: Job | None) -> None:
        with self._ready:
            if job is None:
                self._closed = True
                self._ready.notify_all()
            else:
                self._clients.setdefault(job.channel or "", deque()).append(job)
                self._ready.notify()

    def get(self) -> Job | None:
        """The next job to run, in turn (``None``: closed); jobs already answered (dropped) take no turn."""
        with self._ready:
            while True:
                while not self._clients and not self._closed:
                    self._ready.wait()
                if not self._clients:
                    return None
                client, jobs = next(iter(self._clients.items()))
                job = jobs.popleft()
                if jobs:  # the client goes to the back of the line
                    self._clients.move_to_end(client)
                else:
                    del self._clients[client]
                if not job.future.done():
                    return job


class Lane:
    """Worker threads (one by default) running jobs in turn (module docstring)."""

    def __init__(self, name: str = "quick", workers: int = 1):
        self.name = name
        self.budget_s = APP_QUICK_BUDGET_S
        self._queue = _TakeTurns()
        self._latest: dict[str, Job] = {}
        self._seqs: OrderedDict[str, int] = OrderedDict()  # the newest sequence number seen per channel
        self._lock = threading.Lock()
        self._threads = [threading.Thread(target=self._loop, args=(k,), name=f"fatigue-posture-{name}-{k}", daemon=True)
                         for k in range(workers)]
        for t in self._threads:
            t.start()

    def submit(self, fn: Callable[[Callable[[], bool]], Any], channel: str | None = None, seq: int | None = None) -> Job:
        """Queue ``fn(cancelled)``; a job on ``channel`` supersedes the channel's older jobs (a queued one is answered at once).

        ``seq`` (the page's request number) orders the channel by when the page sent its requests, not by
        when they arrived: a job older than one already seen on the channel is superseded at once.
        """
        job = Job(fn, channel, self.budget_s)
        if channel is not None:
            with self._lock:
                if seq is not None:
                    newest = self._seqs.get(channel)
                    if newest is not None and seq < newest:
                        job.future.set_exception(Superseded())
                        return job
                    self._seqs[channel] = seq
                    self._seqs.move_to_end(channel)
                    while len(self._seqs) > MAX_CHANNELS:
                        self._seqs.popitem(last=False)
                old = self._latest.get(channel)
                self._latest[channel] = job
            if old is not None:
                old.cancel()
                old.drop()
        self._queue.put(job)
        return job

    def _loop(self, worker: int) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if job.claim():
                if job.cancelled():
                    job.future.set_exception(Superseded())
                else:
                    job.started = time.monotonic()
                    try:
                        self._execute(job, worker)
                    except BaseException as exc:  # noqa: BLE001 - the worker thread goes on; the request gets one line
                        if not job.future.done():
                            job.future.set_exception(exc)
            if job.channel is not None:
                with self._lock:
                    if self._latest.get(job.channel) is job:
                        del self._latest[job.channel]

    def _execute(self, job: Job, worker: int) -> None:
        """Run a job here, its answer or its failure set on its future (a superseded one: :class:`Superseded`)."""
        try:
            out = job.fn(job.cancelled)
            if job.cancelled():  # superseded (or over budget) after its last progress check: not the answer asked for
                raise Cancelled()
            job.future.set_result(out)
        except Cancelled:
            job.future.set_exception(TookTooLong(job.budget_s) if job.over_budget else Superseded())
        except BaseException as exc:  # handed to the request that asked (it answers 422 or 500)
            job.future.set_exception(exc)

    def start(self) -> None:
        """Nothing to start ahead: the threads run from the start (:meth:`Pool.start` starts its processes)."""

    def close(self) -> None:
        self._queue.put(None)


# ------------------------------------------------------------------ the quick pool
#: the quick pool's processes at most (each holds its own built NLPs: about 140 MB once warm)
MAX_POOL_PROCESSES = 8


def pool_size() -> int:
    """The quick pool's worker processes: the cores this process may run on (at most :data:`MAX_POOL_PROCESSES`)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, MAX_POOL_PROCESSES))


def quick_job(kind: str, body: Any, page: bool, cancelled: Callable[[], bool]) -> tuple[Any, dict | None]:
    """A quick job as a pool worker runs it: the :class:`~.engine.Computed` of ``kind`` and, for the page, what it draws of it
    (``{"headline", "view"}``, :func:`.present.drawn`), made where the answer is (``functools.partial(quick_job, kind, body, page)``)."""
    from . import engine

    c = engine.run(kind, body, cancelled)
    if not page:
        return c, None
    from .present import drawn

    return c, drawn(c)


def _pool_worker(conn: Any, cancel: Any) -> None:
    """A pool process's loop: ``(job_id, budget_s, pickled fn)`` in; ``("done" | "cancelled" | "error", job_id, payload)`` out.

    ``cancel`` (shared memory) holds the id of the job the server cancelled. Ctrl-C in the terminal reaches the whole
    process group: the worker ignores it (the server stops it).
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from . import engine, present  # noqa: F401 - imported before the first job
    from ..optimize import solve  # noqa: F401

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        job_id, budget_s, data = msg
        t0 = time.monotonic()

        def cancelled(job_id: int = job_id, t0: float = t0, budget_s: float = budget_s) -> bool:
            return cancel.value == job_id or time.monotonic() - t0 > budget_s

        try:
            out = pickle.loads(data)(cancelled)
            conn.send(("done", job_id, out))  # (pickled whole before anything is written: a failure here is answered below)
        except engine.Cancelled:
            conn.send(("cancelled", job_id, None))
        except Exception as exc:  # noqa: BLE001 - answered as one line
            conn.send(("error", job_id, error_of(exc)))


def worker_stopped(lane: str, proc: BaseProcess) -> dict:
    """The answer to a job whose worker process stopped without being told to (killed, out of memory): one line, 500."""
    return {"error": f"the {lane} worker process stopped (exit code {proc.exitcode}); send the request again", "field": None,
            "status": 500}


#: the answer to a job the app did not finish because it is stopping
_STOPPING = {"error": "the app is stopping: this request was not finished", "field": None, "status": 503}
#: how often a pool's dispatcher looks at its running job's cancel flag and process, s (its answer is read as it comes)
POLL_S = 0.05


class _Slot:
    """One worker process of a :class:`Pool` and the dispatcher's end of its pipe."""

    def __init__(self, pool: Pool, index: int):
        self.pool, self.index = pool, index
        self.proc: BaseProcess | None = None
        self.conn: Any = None
        self.cancel = pool._ctx.RawValue("q", 0)
        self.lock = threading.Lock()
        self.ids = itertools.count(1)

    def ensure(self) -> tuple[Any, BaseProcess]:
        """The running worker process (started if there is none) and its pipe."""
        with self.lock:
            if self.pool._closed:
                raise WorkerError(_STOPPING)
            if self.proc is None or not self.proc.is_alive():
                if self.conn is not None:
                    self.conn.close()
                parent, child = self.pool._ctx.Pipe()
                proc = self.pool._ctx.Process(target=_pool_worker, args=(child, self.cancel), daemon=True,
                                              name=f"fatigue-posture-{self.pool.name}-{self.index}")
                with main_hidden():  # the worker never re-runs the caller's script (an app started from an unguarded script)
                    proc.start()
                child.close()
                self.proc, self.conn = proc, parent
            return self.conn, self.proc

    def stop(self) -> BaseProcess | None:
        """Tell the worker to exit; the process to wait for (None: there was none)."""
        with self.lock:
            proc, conn, self.proc, self.conn = self.proc, self.conn, None, None
        if conn is not None:
            try:
                conn.send(None)
            except OSError:
                pass
            conn.close()
        return proc

    def _lost(self, proc: BaseProcess) -> WorkerError:
        """The worker stopped without being told to (killed, out of memory): the job fails with one line."""
        proc.join(1)
        with self.lock:
            if self.proc is proc:
                self.proc = None
        return WorkerError(worker_stopped(self.pool.name, proc))

    def run(self, job: Job) -> None:
        """Run a claimed job in the worker process: its answer, or its failure, set on its future."""
        try:
            data = pickle.dumps(job.fn)
            conn, proc = self.ensure()
        except BaseException as exc:  # noqa: BLE001 - handed to the request that asked
            job.future.set_exception(exc)
            return
        job_id = next(self.ids)
        try:
            conn.send((job_id, job.budget_s, data))
            while True:
                if conn.poll(POLL_S):
                    kind, answered, payload = conn.recv()
                    if answered == job_id:
                        break
                    continue  # (an earlier job's, none expected: one job at a time)
                if not proc.is_alive():
                    raise EOFError
                if job.cancelled():
                    self.cancel.value = job_id  # the worker stops at its next progress check
                assert job.started is not None  # set by the dispatcher before it runs the job
                if time.monotonic() - job.started > job.budget_s + self.pool.kill_after_s:  # inside a solver call: no check comes
                    with self.lock:
                        stuck = self.proc if self.proc is proc else None
                        if stuck is not None:
                            self.proc = None
                    _stop(stuck)
                    job.future.set_exception(TookTooLong(job.budget_s) if job.over_budget or not job.cancelled() else Superseded())
                    return
        except (EOFError, OSError):  # the process died, or the pool closed its pipe while the job ran
            job.future.set_exception(WorkerError(_STOPPING) if self.pool._closed else self._lost(proc))
            return
        except Exception as exc:  # noqa: BLE001 - an answer this process cannot read: one line
            job.future.set_exception(exc)
            return
        if kind == "done" and not job.cancelled():
            job.future.set_result(payload)
        elif kind in ("done", "cancelled"):  # superseded (or over budget), also after its last progress check
            job.future.set_exception(TookTooLong(job.budget_s) if job.over_budget else Superseded())
        else:
            job.future.set_exception(WorkerError(payload))


class Pool(Lane):
    """Quick jobs in worker processes, one at a time per process, taken in turn from one queue (module docstring).

    ``fn`` of :meth:`~Lane.submit` is sent to a process: a module-level function or a :func:`functools.partial` of one
    (:func:`quick_job`); its answer and its failures come back pickled.
    """

    #: a job still running this long after its budget (inside a solver call) has its process terminated, s
    kill_after_s = 10.0

    def __init__(self, name: str = "quick", processes: int | None = None):
        self._ctx = mp.get_context("spawn")
        self._closed = False
        self.processes = processes or pool_size()
        self._slots = [_Slot(self, k) for k in range(self.processes)]
        super().__init__(name, workers=self.processes)

    def start(self) -> None:
        """Start every worker process now (they import the engine), not at the first job."""
        for slot in self._slots:
            try:
                slot.ensure()
            except WorkerError:  # closed meanwhile
                return

    def pids(self) -> list[int]:
        """The worker processes' ids (those running)."""
        return [s.proc.pid for s in self._slots if s.proc is not None and s.proc.pid is not None and s.proc.is_alive()]

    def _execute(self, job: Job, worker: int) -> None:
        self._slots[worker].run(job)

    def close(self) -> None:
        self._closed = True
        super().close()
        procs = [p for p in (s.stop() for s in self._slots) if p is not None]
        for p in procs:
            p.join(1)
        for p in procs:
            _stop(p)


# ------------------------------------------------------------------ worker processes
#: cancelled job ids the worker process can see (a ring of the latest)
CANCEL_RING = 256


def _worker(inbox: Any, outbox: Any, cancelled_ids: Any) -> None:
    """The worker process's loop: ``(job_id, kind, body)`` in; ``("cell" | "done" | "error", job_id, ...)`` out.

    Ctrl-C in the terminal reaches the whole process group: the worker ignores it (the server stops it).
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from . import engine

    while True:
        msg = inbox.get()
        if msg is None:
            return
        job_id, kind, body = msg

        def cancelled(job_id: int = job_id) -> bool:
            return job_id in cancelled_ids[:]

        def on_cell(cell: dict, job_id: int = job_id) -> None:
            outbox.put(("cell", job_id, cell))

        try:
            if kind == "reach_map":
                engine.reach_cells(body, cancelled, on_cell=on_cell)
                outbox.put(("done", job_id, None))
            else:
                c = engine.run(kind, body, cancelled)
                outbox.put(("done", job_id, {"payload": c.payload, "urdf": c.urdf, "request": c.request}))
        except engine.Cancelled:
            outbox.put(("cancelled", job_id, None))
        except Exception as exc:  # noqa: BLE001 - reported to the page as one line
            outbox.put(("error", job_id, error_of(exc)))


def _stop(proc: BaseProcess | None) -> None:
    """Stop a worker process: SIGTERM, then SIGKILL (inside CasADi a SIGTERM may be recorded and not acted on)."""
    if proc is None or proc.pid is None:
        return
    proc.terminate()
    proc.join(2)
    if proc.is_alive():
        proc.kill()
        proc.join(5)


class ProcessLane:
    """A worker process running one long job at a time (module docstring).

    :meth:`submit` returns a job id; ``on_message(kind, payload)`` is called on a reader thread for every ``"cell"``,
    then once with ``"done"``, ``"error"`` or ``"cancelled"``.
    """

    def __init__(self, name: str):
        self.name = name
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._proc: BaseProcess | None = None
        self._handlers: dict[int, Callable[[str, Any], None]] = {}
        self._queued: list[int] = []
        self._channels: dict[str, int] = {}
        self._requests: dict[int, tuple[str, Any]] = {}
        self._ids = itertools.count(1)
        self._cancels = 0
        self._cancelled = self._ctx.Array("q", CANCEL_RING)
        self.budget_s = APP_LONG_BUDGET_S
        self._head_since = time.monotonic()  # when the job at the head of the queue began to run

    def _check_budget(self) -> None:
        """Stop the running job once it is over :attr:`budget_s` (answered :class:`TookTooLong`); the reader calls it."""
        with self._lock:
            head = self._queued[0] if self._queued else None
            over = head is not None and time.monotonic() - self._head_since > self.budget_s
        if over and head is not None:
            self.cancel(head, error_of(TookTooLong(self.budget_s)))

    def _start(self) -> None:
        self._inbox = self._ctx.Queue()
        self._outbox = self._ctx.Queue()
        self._proc = self._ctx.Process(target=_worker, args=(self._inbox, self._outbox, self._cancelled),
                                       name=f"fatigue-posture-{self.name}", daemon=True)
        with main_hidden():  # the worker never re-runs the caller's script (an app started from an unguarded script)
            self._proc.start()
        threading.Thread(target=self._read, args=(self._proc, self._outbox), daemon=True).start()

    def _read(self, proc: BaseProcess, outbox: Any) -> None:
        while True:
            self._check_budget()
            try:
                kind, job_id, payload = outbox.get(timeout=0.5)
            except queue.Empty:
                if not proc.is_alive():
                    self._died(proc)
                    return
                continue
            with self._lock:
                handler = self._handlers.get(job_id)
                if kind != "cell":
                    self._forget(job_id)
            if handler is not None:
                handler(kind, payload)

    def _forget(self, job_id: int) -> None:
        """Drop a finished job's bookkeeping (lock held)."""
        self._handlers.pop(job_id, None)
        self._requests.pop(job_id, None)
        if job_id in self._queued:
            if self._queued[0] == job_id:
                self._head_since = time.monotonic()  # the next job begins
            self._queued.remove(job_id)
        for ch in [c for c, j in self._channels.items() if j == job_id]:
            del self._channels[ch]

    def _died(self, proc: BaseProcess) -> None:
        """The worker stopped without being told to (killed, out of memory): its jobs fail with one line."""
        with self._lock:
            if self._proc is not proc:  # terminated on purpose by :meth:`_restart`
                return
            self._proc = None
            lost = [(j, self._handlers.get(j)) for j in list(self._queued)]
            for j, _ in lost:
                self._forget(j)
        for _, handler in lost:
            if handler is not None:
                handler("error", worker_stopped(self.name, proc))

    def submit(self, kind: str, body: Any, on_message: Callable[[str, Any], None], channel: str | None = None) -> int:
        """Queue a job (``kind`` of :data:`~.engine.RUNNERS` or ``"reach_map"``); the channel's older job is cancelled."""
        with self._lock:
            job_id = next(self._ids)
            old = self._channels.get(channel) if channel is not None else None
            if channel is not None:
                self._channels[channel] = job_id
        if old is not None:
            self.cancel(old)
        with self._lock:
            if self._proc is None or not self._proc.is_alive():
                self._start()
            self._handlers[job_id] = on_message
            self._requests[job_id] = (kind, body)
            if not self._queued:
                self._head_since = time.monotonic()
            self._queued.append(job_id)
            self._inbox.put((job_id, kind, body))
        return job_id

    def cancel(self, job_id: int, error: dict | None = None) -> None:
        """Cancel a job: queued or between steps it stops at once; a lift inside its solver has its process terminated
        (on a thread of its own: the caller, often the server's event loop, does not wait for it). ``error``: the job is
        answered with it (``"error"``) instead of ``"cancelled"`` (over its budget)."""
        with self._lock:
            handler = self._handlers.get(job_id)
            if handler is None:
                return
            running = bool(self._queued) and self._queued[0] == job_id
            self._forget(job_id)
            self._cancelled[self._cancels % CANCEL_RING] = job_id
            self._cancels += 1
        handler("cancelled", None) if error is None else handler("error", error)
        if running and (self.name == "lift" or error is not None):
            threading.Thread(target=self._restart, name=f"fatigue-posture-{self.name}-restart", daemon=True).start()

    def cancel_channel(self, channel: str | None) -> None:
        """Cancel the channel's job, if it has one still running or queued."""
        if channel is None:
            return
        with self._lock:
            job_id = self._channels.pop(channel, None)
        if job_id is not None:
            self.cancel(job_id)

    def _restart(self) -> None:
        """Terminate the worker (its job is inside a solver call) and start a fresh one with the jobs still queued."""
        with self._lock:
            proc = self._proc
            self._proc = None
            pending = [j for j in self._queued if j in self._requests]  # sent to the process being terminated
        _stop(proc)
        with self._lock:
            pending = [j for j in pending if j in self._requests]
            if pending:
                if self._proc is None or not self._proc.is_alive():  # (a submit meanwhile may have started one)
                    self._start()
                for j in pending:
                    kind, body = self._requests[j]
                    self._inbox.put((j, kind, body))

    def close(self) -> None:
        with self._lock:
            proc = self._proc
            self._proc = None
        _stop(proc)
