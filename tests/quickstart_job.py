"""The README's first quick-start command on a fresh copy, run in the background while the other tests run.

It spends most of its minute in ``python3 -m venv`` and ``pip install``, so
``conftest.py`` starts it as soon as the selected tests are known to include
``test_end_to_end`` and the test only waits for it. The job lives in a
directory of its own (the copy, its stdout, stderr and exit code as files), so
the process that starts it need not be the one that waits: in a serial run
both are the pytest process; under pytest-xdist the controller starts it and
the worker that draws ``test_end_to_end`` waits for its ``rc`` file.

It runs at the lowest CPU priority (``nice 19``): it takes only the CPU time
the tests leave idle and never slows them down.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from test_readme import ROOT, quick_start_commands

_JOB: dict = {}


def start(base: Path | None = None) -> Path:
    """Copy the tracked files into ``base``/repo and start the command there; returns ``base``."""
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    base = Path(base) if base is not None else Path(tempfile.mkdtemp(prefix="fatigue-posture-quickstart-"))
    work = base / "repo"
    for name in files:
        src, dst = ROOT / name, work / name
        if src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_bytes(src.read_bytes())
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "VIRTUAL_ENV"))}
    # the exit code is written last, atomically: its file's presence means "finished"
    script = f"( {quick_start_commands()[0]} ); code=$?; echo $code > {shlex.quote(str(base / 'rc.tmp'))}; " \
             f"mv {shlex.quote(str(base / 'rc.tmp'))} {shlex.quote(str(base / 'rc'))}"
    with open(base / "stdout", "w") as out, open(base / "stderr", "w") as err:
        proc = subprocess.Popen(["bash", "-c", script], cwd=work, stdout=out, stderr=err, env=env,
                                start_new_session=True, preexec_fn=lambda: os.nice(19))
    (base / "pgid").write_text(str(proc.pid))
    _JOB.update(base=base, proc=proc, owner=True)
    return base


def attach(base: Path) -> None:
    """Wait for a job another process started in ``base`` (the xdist controller)."""
    _JOB.update(base=Path(base), proc=None, owner=False)


def wait(timeout_s: float = 1800.0) -> tuple[int, str, str, Path]:
    """(exit code, stdout, stderr, the copy's directory) of the command, started on first call if needed.

    Waits for the job's ``rc`` file, not for a time: the deadline is only
    there so that a hung ``pip`` fails the test (a normal run takes 1–3 min).
    """
    if not _JOB:
        start()
    base = _JOB["base"]
    t0 = time.monotonic()
    while not (base / "rc").is_file():
        if not _JOB["owner"] and not (base / "pgid").is_file() and time.monotonic() - t0 > 300:
            raise RuntimeError(f"the pytest-xdist controller did not start the quick-start command in {base}")
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(f"the quick-start command did not finish within {timeout_s:g} s (output in {base})")
        time.sleep(0.5)
    code = int((base / "rc").read_text())
    return code, (base / "stdout").read_text(), (base / "stderr").read_text(), base / "repo"


def cleanup() -> None:
    """Stop the job if it still runs and remove its directory (only by the process that started it)."""
    if not _JOB:
        return
    if _JOB["owner"]:
        proc = _JOB["proc"]
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # bash, pip and whatever pip started
            except ProcessLookupError:
                pass
        proc.wait()
        shutil.rmtree(_JOB["base"], ignore_errors=True)
    _JOB.clear()
