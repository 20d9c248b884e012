"""The README's first quick-start command on a fresh copy, run in the background while the other tests run.

It spends most of its minute in ``python3 -m venv`` and ``pip install`` (waiting on
the package index and the disk), so ``conftest.py`` starts it as soon as the test
session has collected ``test_end_to_end`` and the test only waits for it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from test_readme import ROOT, quick_start_commands

_JOB: dict = {}


def start() -> None:
    """Copy the tracked files into a temporary directory and start the command there."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    base = Path(tempfile.mkdtemp(prefix="fatigue-posture-quickstart-"))
    work = base / "repo"
    for name in files:
        src, dst = ROOT / name, work / name
        if src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(src.read_bytes())
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "VIRTUAL_ENV"))}
    out, err = open(base / "stdout", "w+"), open(base / "stderr", "w+")
    # lowest CPU priority: it uses the core the (mostly single-threaded) tests leave idle
    proc = subprocess.Popen(["bash", "-c", quick_start_commands()[0]], cwd=work, stdout=out, stderr=err, env=env,
                            preexec_fn=lambda: os.nice(19))
    _JOB.update(base=base, work=work, proc=proc, out=out, err=err, t0=time.monotonic())

    def watch():  # when it ended, for the test report
        proc.wait()
        _JOB["duration_s"] = time.monotonic() - _JOB["t0"]

    threading.Thread(target=watch, daemon=True).start()


def wait(timeout_s: float = 900.0) -> tuple[int, str, str, Path]:
    """(exit code, stdout, stderr, the copy's directory) of the command, started on first call if needed."""
    if not _JOB:
        start()
    proc = _JOB["proc"]
    code = proc.wait(timeout=timeout_s)
    texts = []
    for fh in (_JOB["out"], _JOB["err"]):
        fh.seek(0)
        texts.append(fh.read())
    return code, texts[0], texts[1], _JOB["work"]


def duration_s() -> float | None:
    """How long the command ran (None while it runs)."""
    return _JOB.get("duration_s")


def cleanup() -> None:
    if not _JOB:
        return
    proc = _JOB["proc"]
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    _JOB["out"].close()
    _JOB["err"].close()
    shutil.rmtree(_JOB["base"], ignore_errors=True)
    _JOB.clear()
