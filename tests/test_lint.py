"""The linter and the type checker, configured in pyproject.toml, pass on the package (and ruff on the tests)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> list[str]:
    if shutil.which(name, path=str(Path(sys.executable).parent)) is None:
        pytest.fail(f"{name} is not installed: pip install -e '.[test]' installs it")
    return [sys.executable, "-m", name]


def test_ruff_is_clean_on_src_and_tests():
    out = subprocess.run([*_tool("ruff"), "check", "--no-cache", "src", "tests"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
def test_mypy_is_clean_on_the_package(tmp_path):
    out = subprocess.run([*_tool("mypy"), "--cache-dir", str(tmp_path / "cache")], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-5000:] + out.stderr
