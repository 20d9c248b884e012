"""Ctrl-C and stop signals that CasADi would swallow: remembered, and raised again at the next checkpoint.

CasADi calls back into Python in many places (IPOPT's interrupt check, the SWIG conversions of every symbolic operation) and catches an
exception a signal handler raises there (Ctrl-C's ``KeyboardInterrupt``, the command line's :class:`~fatigue_posture.errors.Terminated`):
IPOPT returns ``NonIpopt_Exception_Thrown`` (a multi-start loop would take it for one bad start and go on), a symbolic operation silently
tries another overload. :func:`signals_kept` wraps the Python handlers of SIGINT, SIGTERM and SIGHUP so that the exception is also recorded;
:func:`raise_pending` raises it again. Checkpoints: the entry and exit of every :func:`signals_kept` block (every IPOPT call, every problem
build, the whole command) and every file write (:mod:`fatigue_posture.io`), so an interrupted run writes nothing more. Only the main thread
receives signals; elsewhere the guard does nothing.

A long call into native code (CasADi building an NLP: the lift's takes tens of seconds) gives Python's handlers no chance to run until it
returns. Inside :func:`native_call` the signal's C handler wakes a watcher thread (:func:`signal.set_wakeup_fd`), which, where the command
line enabled it (:func:`exit_on_signal_in_native_code`), prints one line and ends the process at once (exit 128 + the signal's number):
nothing has been written yet. In a library or a notebook nothing changes (the interrupt arrives when the call returns).
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import threading
import types
from collections.abc import Iterator

__all__ = ["signals_kept", "raise_pending", "acknowledge", "native_call", "exit_on_signal_in_native_code", "GUARDED_SIGNALS", "main_hidden"]

#: the signals whose Python handlers may raise inside CasADi
GUARDED_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

_pending: list[BaseException] = []


def raise_pending() -> None:
    """Raise the first exception a signal handler raised and CasADi swallowed (if any)."""
    if _pending:
        exc = _pending[0]
        _pending.clear()
        raise exc


def acknowledge() -> None:
    """Forget recorded interrupts: call it where a ``KeyboardInterrupt`` is caught on purpose (e.g. to stop a server)."""
    _pending.clear()


def _recording(old):
    def handler(signum, frame):
        try:
            old(signum, frame)
        except BaseException as exc:
            _pending.append(exc)
            raise

    handler.fatigue_posture_recording = True
    return handler


class _QuietAfterSignal:
    """``sys.stderr`` inside a guard: once a signal handler raised, CasADi's warnings about it are dropped (line ends
    still pass: a progress bar closed on the way out ends its line)."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        if (_pending and text.strip("\r\n")) or "KeyboardInterruptException" in text:
            return len(text)
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def signals_kept():
    """A block in which an exception raised by a signal handler cannot be lost (module docstring); raises KeyboardInterrupt (or
    :class:`~fatigue_posture.errors.Terminated`) at entry or exit when a signal arrived and CasADi swallowed it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raise_pending()
    saved = {}
    for sig in GUARDED_SIGNALS:
        old = signal.getsignal(sig)
        if callable(old) and not getattr(old, "fatigue_posture_recording", False):
            saved[sig] = old
            signal.signal(sig, _recording(old))
    stderr = sys.stderr
    quiet = not isinstance(stderr, _QuietAfterSignal)
    if quiet:
        sys.stderr = _QuietAfterSignal(stderr)
    try:
        yield
    except BaseException as exc:
        if any(exc is p for p in _pending):  # it propagated normally: it is not pending any more
            _pending.clear()
            raise
        raise_pending()  # a swallowed interrupt caused this error (or came with it): the interrupt wins
        raise
    finally:
        if quiet:
            sys.stderr = stderr
        for sig, old in saved.items():
            signal.signal(sig, old)
    raise_pending()


_native_exit = [False]


@contextlib.contextmanager
def exit_on_signal_in_native_code():
    """A block (the command line's run) in which a signal that arrives inside :func:`native_call` ends the process at once
    (module docstring); outside it, and after it, nothing changes."""
    before = _native_exit[0]
    _native_exit[0] = True
    try:
        yield
    finally:
        _native_exit[0] = before


def _watch(read_fd: int, what: str, done: threading.Event, lock: threading.Lock) -> None:
    numbers = {int(s) for s in GUARDED_SIGNALS}
    while not done.is_set():
        ready, _, _ = select.select([read_fd], [], [], 0.2)
        got = [b for b in os.read(read_fd, 64) if b in numbers] if ready else []
        with lock:
            if got and not done.is_set():
                how = "interrupted" if got[0] == signal.SIGINT else f"terminated by {signal.Signals(got[0]).name}"  # the CLI's words
                sys.stderr.write(f"\nfatigue-posture: {how} while {what}; nothing was written\n")
                sys.stderr.flush()
                os._exit(128 + got[0])


@contextlib.contextmanager
def native_call(what: str):
    """A block that is one long native call (module docstring): a guarded signal during it ends the process within a second when the
    command line enabled it; elsewhere (a library, a notebook, a thread other than the main one) the block runs as it is."""
    if not _native_exit[0] or threading.current_thread() is not threading.main_thread():
        yield
        return
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    old = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    done, lock = threading.Event(), threading.Lock()
    watcher = threading.Thread(target=_watch, args=(read_fd, what, done, lock), name="native-call-watch", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        with lock:
            done.set()
        signal.set_wakeup_fd(old)
        os.write(write_fd, b"\0")  # wakes the watcher at once (0 is no signal): the block costs no wait on its way out
        watcher.join()
        os.close(read_fd)
        os.close(write_fd)


_MAIN_LOCK = threading.Lock()
_hidden: dict = {"depth": 0, "main": None}  # how many main_hidden blocks are open, and the caller's __main__ (None: it had none)


@contextlib.contextmanager
def main_hidden(on: bool = True) -> Iterator[None]:
    """A bare ``__main__`` while worker processes are spawned: spawn re-runs the caller's main script (its ``__spec__`` or ``__file__``,
    read by ``multiprocessing.spawn.get_preparation_data``) in every worker, which from an unguarded script would start the run again
    there (and fail in multiprocessing's bootstrapping check). The workers need only this package's functions. ``on=False``: as is.
    Blocks may overlap (threads, nesting): the first one in hides the caller's ``__main__``, the last one out puts it back."""
    if not on:
        yield
        return
    with _MAIN_LOCK:
        if _hidden["depth"] == 0:
            _hidden["main"] = sys.modules.get("__main__")
            sys.modules["__main__"] = types.ModuleType("__main__")
        _hidden["depth"] += 1
    try:
        yield
    finally:
        with _MAIN_LOCK:
            _hidden["depth"] -= 1
            if _hidden["depth"] == 0:
                main, _hidden["main"] = _hidden["main"], None
                if main is None:
                    sys.modules.pop("__main__", None)
                else:
                    sys.modules["__main__"] = main
