"""Every case of the hostile catalogue gives a clean verdict: the expected exit code, one line, nothing lost.

Cases run in this process through ``fatigue_posture.cli.main`` (fast: the
model and NLPs are cached), except the remote-scheduler cases, which run in
a subprocess with a time limit so that a hang fails the test instead of the
suite, and the signal cases (a real SIGINT/SIGTERM to a subprocess). ``scripts/hostile_table.py`` runs the same catalogue in subprocesses
against any checkout (the before/after table of issue 10).
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from .catalogue import CASES, classify, garbage_server, quiet_server, run_interrupted

from fatigue_posture.cli import main


def _in_process(argv, capsys):
    capsys.readouterr()
    try:
        code = main(argv)
    except BaseException as exc:  # noqa: BLE001 - an escaping exception is a traceback for the user
        out, err = capsys.readouterr()
        return 1, out, err + f"\nTraceback (most recent call last):\n{type(exc).__name__}: {exc}"
    out, err = capsys.readouterr()
    return code, out, err


def _subprocess(argv, timeout_s):
    try:
        p = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", *argv], capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        return None, exc.stdout or "", exc.stderr or ""
    return p.returncode, p.stdout, p.stderr


def _is_slow(case) -> bool:
    """Cases that start a subprocess, wait for a server or a signal, or prepare files with real solves."""
    return bool(case.interrupt) or case.category in ("remote", "signal") or case.setup is not None


@pytest.mark.parametrize("case", [pytest.param(c, id=c.name, marks=[pytest.mark.slow] if _is_slow(c) else []) for c in CASES])
def test_hostile_case_is_clean(case, tmp_path, capsys):
    tmp = tmp_path / "case"
    tmp.mkdir()

    def cli(argv):
        code = main(argv)
        capsys.readouterr()
        return code

    if case.setup:
        case.setup(tmp, cli)
    stop, port = None, None
    if case.server:
        port, stop = (quiet_server if case.server == "quiet" else garbage_server)()
    try:
        argv = case.resolved_argv(tmp, port)
        t0 = time.perf_counter()
        if case.interrupt:
            code, out, err = run_interrupted([sys.executable, "-m", "fatigue_posture.cli", *argv], case, tmp)
        elif case.category == "remote":
            code, out, err = _subprocess(argv, case.timeout_s)
        else:
            code, out, err = _in_process(argv, capsys)
        wall = time.perf_counter() - t0
    finally:
        if stop:
            stop()
    verdict, detail = classify(case, code, out, err, tmp)
    assert verdict == "clean", f"{verdict}: {detail}"
    if case.category in ("remote", "signal"):
        assert wall < case.timeout_s, f"took {wall:.1f} s"
