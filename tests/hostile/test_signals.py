"""Ctrl-C and SIGTERM stop a run: exit 130 / 143, one line, nothing written as a result.

CasADi catches the ``KeyboardInterrupt`` raised inside IPOPT and returns an
ordinary failed status, so without :func:`fatigue_posture.interrupts.signals_kept`
a multi-start solve would take the interrupt for one bad start, go on and
write the best of the rest (exit 0). These tests interrupt real runs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import casadi as ca
import numpy as np
import pytest

from fatigue_posture.errors import Terminated
from fatigue_posture.interrupts import signals_kept


def _slow_nlp(n: int = 3000):
    x = ca.SX.sym("x", n)
    f = ca.sum1((1 - x[:-1]) ** 2 + 100 * (x[1:] - x[:-1] ** 2) ** 2)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 100000, "ipopt.tol": 1e-30}
    return ca.nlpsol("slow", "ipopt", {"x": x, "f": f}, opts), np.full(n, -1.2)


def _interrupt_in(delay_s: float, sig=signal.SIGINT):
    threading.Timer(delay_s, lambda: os.kill(os.getpid(), sig)).start()


def test_without_the_guard_casadi_swallows_ctrl_c():
    """The fault the guard exists for (if CasADi ever re-raises, the guard is harmless)."""
    solver, x0 = _slow_nlp()
    _interrupt_in(0.05)
    try:
        solver(x0=x0)
    except KeyboardInterrupt:
        pytest.skip("this CasADi re-raises KeyboardInterrupt itself")
    assert solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"


def test_guard_reraises_ctrl_c_after_the_solve(capsys):
    solver, x0 = _slow_nlp()
    _interrupt_in(0.05)
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with signals_kept():
            solver(x0=x0)
    assert time.perf_counter() - t0 < 60.0  # interrupted, not run to its end (a hang bound, not a speed test)
    assert solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"
    assert "CasADi" not in capsys.readouterr().err  # its warning about the interrupt is dropped


def test_guard_reraises_a_handlers_own_exception_and_restores_handlers():
    def handler(signum, frame):
        raise Terminated(signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        solver, x0 = _slow_nlp()
        _interrupt_in(0.05, signal.SIGTERM)
        with pytest.raises(Terminated) as info:
            with signals_kept():
                solver(x0=x0)
        assert info.value.exit_code == 128 + signal.SIGTERM
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, old)


def test_guard_is_transparent_without_a_signal():
    solver, _ = _slow_nlp(20)
    with signals_kept():
        sol = solver(x0=np.full(20, -1.2))
    assert solver.stats()["success"]
    assert np.allclose(np.asarray(sol["x"]).ravel(), 1.0, atol=1e-6)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _run_until(argv, marker: str, sig, tmp_path, timeout_s: float = 60.0):
    """Start the CLI, wait until ``marker`` appears on stderr, send ``sig``; returns (code, stderr)."""
    err_path = tmp_path / "stderr.txt"
    with open(err_path, "w") as err:
        p = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", *argv], stdout=subprocess.DEVNULL, stderr=err)
        t0 = time.time()
        while marker not in err_path.read_text():
            assert p.poll() is None, f"ended before {marker!r}: {err_path.read_text()}"
            assert time.time() - t0 < timeout_s, f"no {marker!r} within {timeout_s} s"
            time.sleep(0.02)
        p.send_signal(sig)
        code = p.wait(timeout=120)
    return code, err_path.read_text()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"])
@pytest.mark.slow
def test_solve_stops_on_a_signal_during_the_starts(tmp_path, sig, code):
    out = tmp_path / "r.json"
    argv = ["solve", "--formulation", "paper", "--starts", "12", "--json", str(out), "-v"]
    got, err = _run_until(argv, "polish 1/13", sig, tmp_path)  # 12 starts and the converged optimum's seed
    lines = err.strip().splitlines()
    assert got == code, err
    assert "Traceback" not in err and "CasADi" not in err, err
    assert lines[-1] in ("fatigue-posture: interrupted", "fatigue-posture: terminated by SIGTERM")
    assert not any("polish 13/13" in ln for ln in lines), "the run went on after the signal"
    assert not out.exists(), "an interrupted solve wrote a result"


@pytest.mark.slow
def test_max_load_stops_on_ctrl_c(tmp_path):
    out = tmp_path / "m.json"
    argv = ["max-load", "--required-endurance-s", *[str(t) for t in range(10, 400, 10)], "--starts", "3", "--json", str(out)]
    got, err = _run_until(argv, "max load", signal.SIGINT, tmp_path)
    assert got == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]  # in a solve, or while an NLP is built (answered at once: issue 26)
    assert last in ("fatigue-posture: interrupted", "fatigue-posture: interrupted while building the max_load problem; nothing was written")
    assert not out.exists()
