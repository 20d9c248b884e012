"""The example scripts and the notebook in examples/ run as users run them."""

import json
import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("script", sorted(p.name for p in EXAMPLES.glob("*.py")))
@pytest.mark.slow
def test_example_script_runs(script, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [script, str(tmp_path / "out")])
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    out = capsys.readouterr().out
    assert out.strip(), "an example prints what it found"
    assert "Traceback" not in out


@pytest.mark.slow
def test_solve_example_writes_its_files(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["solve_paper_case.py", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / "solve_paper_case.py"), run_name="__main__")
    assert {"fatigue.png", "posture.png", "result.json"} <= {p.name for p in tmp_path.iterdir()}
    assert "52.30 s" in capsys.readouterr().out


@pytest.mark.slow
def test_notebook_runs_cell_by_cell(tmp_path, monkeypatch):
    """Executes the code cells in order in one namespace, as a kernel would; the last expression of each is evaluated."""
    import ast

    monkeypatch.chdir(tmp_path)
    nb = json.loads((EXAMPLES / "quickstart.ipynb").read_text(encoding="utf-8"))
    assert nb["nbformat"] == 4
    ns: dict = {}
    shown = []
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        tree = ast.parse("".join(cell["source"]))
        last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
        exec(compile(tree, "<cell>", "exec"), ns)
        if last is not None:
            shown.append(eval(compile(ast.Expression(last.value), "<cell>", "eval"), ns))
    assert ns["r"].success
    kinds = [type(v).__name__ for v in shown]
    assert "SolveResult" in kinds and "DataFrame" in kinds and kinds.count("Figure") == 2
