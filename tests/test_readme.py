"""The README's quick start: exactly two commands, and CI runs the test one verbatim."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", section, flags=re.S)]


def test_quick_start_has_two_commands():
    commands = quick_start_commands()
    assert len(commands) == 2
    assert all("\n" not in c for c in commands)
    assert "fatigue-posture solve" in commands[0]
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert quick_start_commands()[1] in ci


def test_repository_files_users_expect():
    """LICENSE (the pyproject's MIT), CITATION.cff, results/ ignored, example-robot-data only for the tests."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["license"]["text"] == "MIT" and "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert cff.startswith("cff-version:") and "Joint fatigue-based optimal posture prediction" in cff
    assert "/results/" in (ROOT / ".gitignore").read_text(encoding="utf-8").split()
    assert not any(d.startswith("example-robot-data") for d in project["dependencies"])
    assert any(d.startswith("example-robot-data") for d in project["optional-dependencies"]["test"])


def test_ci_installs_the_browser_through_the_readme_command():
    command = quick_start_commands()[1]
    assert command.startswith("./scripts/install_browser.sh && ")
    script = (ROOT / "scripts" / "install_browser.sh").read_text(encoding="utf-8")
    assert "apt-get install" in script and "command -v chromium" in script
