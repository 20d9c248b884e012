"""The documentation: the site builds strictly, its generated pages are complete, the README is short, and every shown block runs."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from docs_blocks import ROOT, RUNNABLE, all_blocks, blocks_of, console_steps, output_matches, pages, runnable_blocks

HOOKS = ROOT / "docs" / "_hooks" / "generate.py"
#: a hang bound, not a speed check: the slowest block takes about 90 s on 2 cores
HANG_S = 1800


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_generate", HOOKS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_output_matching():
    assert output_matches("a\n...\nc", "a\nb\nb2\nc")
    assert output_matches("a\n...\nc", "a\nc")
    assert output_matches("x = ... s", "x = 52.3 s")
    assert output_matches("...", "")
    assert not output_matches("a\nc", "a\nb\nc")
    assert not output_matches("x = 52.3 s", "x = 52.4 s")
    assert not output_matches("a", "a\nb")
    assert output_matches("a\n...", "a\nb")
    assert output_matches("\n".join(["x"] * 2000), "\n".join(["x"] * 2000))  # no recursion limit
    assert not output_matches("a\n...\nc\nd", "a\nc\nx\nd")


def test_every_block_says_whether_it_runs():
    """Each console and python block states its runtime (it runs here) or why it does not run; no fence the runner would not see."""
    import re

    for page in pages():
        hidden = re.findall(r"^[ \t]+(?:```|~~~)|^~~~|^````", page.read_text(encoding="utf-8"), flags=re.M)
        assert not hidden, f"{page.name}: indented, tilde or four-backtick fences are not run by this test; use ``` at column 0"
    for block in all_blocks():
        if block.lang in RUNNABLE:
            assert block.mark in ("runtime", "not run") and block.note, f"{block.id}: no <!-- runtime: ... --> or <!-- not run: ... -->"
        if block.mark == "not run":
            assert block.lang in RUNNABLE + ("bash",), f"{block.id}: only commands and programs are marked"
    assert len(runnable_blocks()) >= 15


def test_readme_is_short_and_links_inside_the_repository():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    import re

    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith(("http://", "https://")):
            assert (ROOT / target).exists(), f"README links {target}, which is not in the repository"


def test_generated_reference_is_complete():
    hooks = _hooks()
    cli = hooks.cli_page()
    from fatigue_posture.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    for name, sub in commands.items():
        assert f"\n## {name}\n" in cli and name in hooks.RUNTIMES, name
        for action in sub._actions:
            for option in action.option_strings:
                assert option in cli, f"{name} {option} missing from the CLI reference"
    keys = hooks.experiment_keys_page()
    for table, entries in hooks.experiment_tables():
        assert entries, table
        for key, _ in entries:
            assert f"| `{key}` |" in keys
    assert "| `box_mass_kg` | a number >= 0 and <= 1000 (kg) |" in keys
    assert "| `percentiles` | an array; each a number >= 0 and <= 100 (%) |" in keys  # an array's rule is its elements'
    assert "| `modelled` | an array of joint names: spine, shoulder, elbow, hip, knee, ankle, mtp |" in keys
    import fatigue_posture

    listed = " ".join(hooks.API_SECTIONS.values()).split()
    assert sorted(listed) == sorted(n for n in fatigue_posture.__all__ if n != "__version__")


@pytest.mark.slow
def test_site_builds_strictly(tmp_path):
    """``mkdocs build --strict``: a broken link, anchor, reference or docstring fails (the docs extra: pip install -e ".[docs]")."""
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                            capture_output=True, text=True, timeout=HANG_S, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "site" / "reference" / "api" / "index.html").exists()


def _scratch(tmp_path: Path) -> tuple[Path, dict]:
    for name in ("examples", "scripts", "models"):
        (tmp_path / name).symlink_to(ROOT / name)
    (tmp_path / "docs").mkdir()  # where the reproduction script writes its page
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}", "MPLBACKEND": "Agg",
           "PYTHONPATH": str(ROOT / "src")}
    return tmp_path, env


def _run(args, cwd: Path, env: dict, what: str) -> str:
    result = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=HANG_S)
    assert result.returncode == 0, f"{what} exited {result.returncode}:\n{result.stderr[-3000:]}"
    return result.stdout


@pytest.mark.slow
@pytest.mark.alone
@pytest.mark.parametrize("page", sorted({b.page for b in runnable_blocks()}))
def test_shown_blocks_run(page, tmp_path):
    """Every runnable block of the page, in order, in one scratch folder: it exits 0 and prints what the page shows."""
    cwd, env = _scratch(tmp_path)
    for block in blocks_of(ROOT / page):
        if block.lang not in RUNNABLE or block.mark != "runtime":
            continue
        if block.lang == "python":
            out = _run([sys.executable, "-c", block.code], cwd, env, block.id)
            if block.expected is not None:
                assert output_matches(block.expected, out), f"{block.id} printed:\n{out}\nthe page shows:\n{block.expected}"
            continue
        for command, shown in console_steps(block.code):
            out = _run(["bash", "-c", command], cwd, env, f"{block.id}: {command}")
            assert output_matches(shown, out), f"{block.id}: {command} printed:\n{out}\nthe page shows:\n{shown}"
