"""Start-up: a command imports only what it uses (the import budget of issue 28); the heavy optional parts load on their paths."""

import json
import subprocess
import sys

import pytest

#: never imported by a hold solve from the command line: each costs 0.1–0.6 s or belongs to another path
HEAVY = ("scipy", "matplotlib", "meshcat", "starlette", "uvicorn", "httpx", "dask", "distributed", "pandas", "yourdfpy", "selenium",
         "IPython")

_PROBE = """
import json, sys
from fatigue_posture.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:  # --help
    code = exc.code
print(json.dumps({"code": code, "modules": sorted({m.split('.')[0] for m in sys.modules})}), file=sys.stderr)
"""


def _modules(tmp_path, *argv) -> set[str]:
    proc = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    report = json.loads(proc.stderr.strip().splitlines()[-1])
    assert report["code"] in (0, None), proc.stderr
    return set(report["modules"])


@pytest.mark.parametrize("argv", [("solve",), ("max-load", "--required-endurance-s", "60"),
                                  ("simulate", "--joint", "elbow", "--target-load", "0.8"),
                                  pytest.param(("lift", "--box-mass-kg", "15", "--intervals", "4"), marks=pytest.mark.slow)])
def test_a_computation_imports_no_heavy_module(tmp_path, argv):
    loaded = _modules(tmp_path, *argv, "--json", str(tmp_path / "r.json"), "--quiet")
    assert (tmp_path / "r.json").is_file() and "numpy" in loaded  # the probe saw the command's own imports
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


@pytest.mark.parametrize("argv", [("--help",), ("solve", "--help")])
def test_help_imports_no_solver(tmp_path, argv):
    loaded = _modules(tmp_path, *argv)
    assert not loaded & {"casadi", "pinocchio", *HEAVY}, sorted(loaded & {"casadi", "pinocchio", *HEAVY})
