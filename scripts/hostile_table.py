"""Run the hostile catalogue (tests/hostile/catalogue.py) against a checkout and print the table of verdicts.

    .venv/bin/python scripts/hostile_table.py                 # this checkout
    .venv/bin/python scripts/hostile_table.py --src OLD/src   # another checkout's sources, same venv

Each case runs ``python -m fatigue_posture.cli ARGS`` in a subprocess (with
``PYTHONPATH=SRC`` when ``--src`` is given) in a fresh scratch directory,
with the case's time limit; the verdict is ``clean``, ``traceback``,
``silent`` (a wrong answer, lost or mixed data, or a wrong exit code) or
``hang``. Prints one line per case and the counts per verdict, and exits 1
when any case is not clean.
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from hostile.catalogue import CASES, classify, garbage_server, quiet_server, run_interrupted  # noqa: E402


def make_cli(src: str | None):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if src:
        env["PYTHONPATH"] = str(Path(src).resolve())

    def run(argv, timeout_s: float = 120.0, cwd=None):
        try:
            p = subprocess.run([sys.executable, "-m", "fatigue_posture.cli", *argv], capture_output=True, text=True,
                               timeout=timeout_s, env=env, cwd=cwd)
        except subprocess.TimeoutExpired as exc:
            return None, exc.stdout or "", exc.stderr or ""
        return p.returncode, p.stdout, p.stderr

    def cli(argv) -> int:
        return run(argv)[0]

    def interrupted(argv, case, tmp):
        return run_interrupted([sys.executable, "-m", "fatigue_posture.cli", *argv], case, tmp, env)

    run.interrupted = interrupted
    return run, cli


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", help="the src/ folder of the checkout to test (default: the installed package)")
    ap.add_argument("-k", help="only cases whose name contains this text")
    args = ap.parse_args(argv)
    run, cli = make_cli(args.src)
    counts: collections.Counter = collections.Counter()
    by_category: dict = collections.defaultdict(collections.Counter)
    with tempfile.TemporaryDirectory() as base:
        for i, case in enumerate(CASES):
            if args.k and args.k not in case.name:
                continue
            tmp = Path(base) / f"case{i:03d}"
            tmp.mkdir()
            stop, port = None, None
            try:
                if case.setup:
                    case.setup(tmp, cli)
                if case.server:
                    port, stop = (quiet_server if case.server == "quiet" else garbage_server)()
                t0 = time.perf_counter()
                argv = case.resolved_argv(tmp, port)
                if case.interrupt:
                    code, out, err = run.interrupted(argv, case, tmp)
                else:
                    code, out, err = run(argv, case.timeout_s, cwd=tmp)
                wall = time.perf_counter() - t0
                verdict, detail = classify(case, code, out, err, tmp)
            except Exception as exc:  # noqa: BLE001 - a setup that fails is reported, not fatal
                verdict, detail, wall = "setup-error", f"{type(exc).__name__}: {exc}", 0.0
            finally:
                if stop:
                    stop()
            counts[verdict] += 1
            by_category[case.category][verdict] += 1
            print(f"{verdict:<11} {wall:6.1f} s  {case.name}: {detail[:150]}", flush=True)
    total = sum(counts.values())
    print(f"\n{total} cases: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    for cat, c in sorted(by_category.items()):
        print(f"  {cat:<8} " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    return 0 if counts["clean"] == total else 1


if __name__ == "__main__":
    raise SystemExit(main())
