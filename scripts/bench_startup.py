"""Benchmark: whole-process start-up of the command line (median of repeated runs).

Times, as a user sees them, ``fatigue-posture --help``, ``import fatigue_posture``
and ``fatigue-posture solve --json FILE`` (the paper's case: imports, model,
statics, NLP build, the global search and its polish, the exact re-check,
the JSON) with the per-user cache filled (every run after a user's first),
empty (a first run: each run gets a new cache directory) and off; and the
floor: a process that only imports NumPy and CasADi (and Pinocchio).
Usage: python scripts/bench_startup.py [--repeats N]
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import machine  # noqa: E402


def _median_run(cmd: list[str], repeats: int, env) -> float:
    """Median wall time of ``cmd``; ``env(k)`` is the environment of run ``k`` (run -1 warms the file cache and writes the bytecode)."""
    subprocess.run(cmd, check=True, capture_output=True, env=env(-1))
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env(k))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="runs per command (default 15)")
    args = parser.parse_args(argv)
    # Python's default: compiled modules are cached (some environments set PYTHONDONTWRITEBYTECODE=1,
    # which recompiles the package on every start; a user's install caches it)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    exe = shutil.which("fatigue-posture", path=str(Path(sys.executable).parent)) or "fatigue-posture"
    with tempfile.TemporaryDirectory() as tmp:
        def cache(setting):
            return lambda k: dict(env, FATIGUE_POSTURE_CACHE_DIR=setting(k))

        warm, cold, off = cache(lambda k: f"{tmp}/cache"), cache(lambda k: f"{tmp}/cold-{k}"), cache(lambda k: "off")
        solve = [exe, "solve", "--json", str(Path(tmp) / "r.json"), "--quiet"]
        rows = [
            ("python -c pass (the interpreter alone)", [sys.executable, "-c", "pass"], warm),
            ("python -c 'import numpy, casadi' (the floor)", [sys.executable, "-c", "import numpy, casadi"], warm),
            ("python -c 'import numpy, casadi, pinocchio'", [sys.executable, "-c", "import numpy, casadi, pinocchio"], warm),
            ("fatigue-posture --help", [exe, "--help"], warm),
            ("python -c 'import fatigue_posture'", [sys.executable, "-c", "import fatigue_posture"], warm),
            ("fatigue-posture solve --json FILE --quiet (cache filled)", solve, warm),
            ("the same, cache empty (a user's first run)", solve, cold),
            ("the same, cache off (FATIGUE_POSTURE_CACHE_DIR=off)", solve, off),
        ]
        print(f"Machine: {machine()}; median of {args.repeats} runs")
        print("| command | median wall time |")
        print("|---|---|")
        for label, cmd, run_env in rows:
            print(f"| `{label}` | {_median_run(cmd, args.repeats, run_env):.3f} s |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
