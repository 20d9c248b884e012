"""Where the app's computations run: one worker thread for the quick ones, worker processes for the long ones.

**The quick lane** (:class:`Lane`: a hold, a switching strategy, a work–rest schedule, a max load, a simulation): one
thread runs them, so its sessions (the built NLPs, per thread) stay built and no two solves share CasADi objects. The
queue takes its clients in turn (a page's channel, or the JSON API's clients together): a client with many jobs queued
delays another's by one job at most. Every job has a time budget (:data:`~fatigue_posture.limits.APP_QUICK_BUDGET_S`,
``APP_LONG_BUDGET_S`` in the worker processes): over it, it is stopped and answered :class:`TookTooLong` (503). A newer job on a request's *channel* (the page sends one per lane of each page load) supersedes the
older ones: dropped if still queued, stopped at their next progress check (:class:`~.engine.Cancelled`), answered
:class:`Superseded`. Requests without a channel (the JSON API's clients) never cancel each other.

**The long lanes** (:class:`ProcessLane`: a lift, 10–60 s, and the reach map): each in its own worker process
(``spawn``, started on first use), so a long job neither holds the quick lane's GIL nor waits for it, and cancelling
is certain: a job between steps stops at the next one (the process checks a shared counter), one inside a solver
call has its process terminated (a new one starts for the next job).
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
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

__all__ = ["Lane", "ProcessLane", "Superseded", "TookTooLong", "Job", "error_of"]


#: channels whose newest sequence number is remembered (the least recently used are forgotten)
MAX_CHANNELS = 1024


class Superseded(Exception):
    """A newer request on the same channel replaced this one."""


class TookTooLong(Exception):
    """A job ran over its lane's time budget and was stopped."""

    def __init__(self, budget_s: float):
        super().__init__(f"the request took longer than {budget_s:g} s, the app's limit for one request, and was stopped;"
                         " ask for less (fewer search points, phases or cycles) or use the command line")


def error_of(exc: BaseException) -> dict:
    """A failure as the app answers it: ``{"error": one line, "field" or "superseded", "status"}`` (422 or 413, 409 or 500)."""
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

    def cancel(self) -> None:
        self._cancel.set()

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
            else:
                self._clients.setdefault(job.channel or "", deque()).append(job)
            self._ready.notify()

    def get(self) -> Job | None:
        with self._ready:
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
            return job


class Lane:
    """One worker thread running jobs in order (module docstring)."""

    def __init__(self, name: str = "quick"):
        self.name = name
        self.budget_s = APP_QUICK_BUDGET_S
        self._queue = _TakeTurns()
        self._latest: dict[str, Job] = {}
        self._seqs: OrderedDict[str, int] = OrderedDict()  # the newest sequence number seen per channel
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name=f"fatigue-posture-{name}", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[Callable[[], bool]], Any], channel: str | None = None, seq: int | None = None) -> Job:
        """Queue ``fn(cancelled)``; a job on ``channel`` supersedes the channel's older jobs.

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
        self._queue.put(job)
        return job

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            self._run(job)
            if job.channel is not None:
                with self._lock:
                    if self._latest.get(job.channel) is job:
                        del self._latest[job.channel]

    @staticmethod
    def _run(job: Job) -> None:
        """Run a job, its answer or its failure set on its future (a superseded one: :class:`Superseded`)."""
        if job.cancelled():
            job.future.set_exception(Superseded())
            return
        job.started = time.monotonic()
        try:
            out = job.fn(job.cancelled)
            if job.cancelled():  # superseded (or over budget) after its last progress check: not the answer asked for
                raise Cancelled()
            job.future.set_result(out)
        except Cancelled:
            job.future.set_exception(TookTooLong(job.budget_s) if job.over_budget else Superseded())
        except BaseException as exc:  # handed to the request that asked (it answers 422 or 500)
            job.future.set_exception(exc)

    def close(self) -> None:
        self._queue.put(None)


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
                handler("error", {"error": f"the {self.name} worker process stopped (exit code {proc.exitcode});"
                                           " send the request again", "field": None, "status": 500})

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
