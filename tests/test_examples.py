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
def test_solve_example_runs_without_pandas(tmp_path, monkeypatch, capsys):
    """The quick start (`pip install -e .`) has no pandas: the example prints its table as text and says how to get pandas."""
    monkeypatch.setitem(sys.modules, "pandas", None)
    monkeypatch.setattr(sys, "argv", ["solve_paper_case.py", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / "solve_paper_case.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert 'pip install "fatigue-posture[pandas]"' in out and "52.30 s" in out
    assert any(line.split()[:1] == ["elbow"] and len(line.split()) == 5 for line in out.splitlines()), out
    assert {"fatigue.png", "posture.png", "result.json"} <= {p.name for p in tmp_path.iterdir()}


def _kernel_of_this_python(jupyter_dir: Path) -> str:
    """A kernel spec running this interpreter, in a Jupyter path of its own (a user's ``python3`` spec may name another Python)."""
    spec = jupyter_dir / "kernels" / "fatigue-posture-tests"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(json.dumps({"argv": argv, "display_name": "fatigue-posture tests", "language": "python"}))
    return spec.name


@pytest.mark.slow
def test_notebook_runs_in_a_kernel_and_shows_its_figures(tmp_path, monkeypatch):
    """Executed by a Jupyter kernel (nbclient, ipykernel), as Jupyter runs it: every plot cell shows a PNG, not only the text
    ``<Figure size ...>`` (the figures are built without pyplot, so the inline backend never displayed them)."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(EXAMPLES / "quickstart.ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.outputs and c.execution_count is None for c in code), "the notebook is stored without outputs"
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("JUPYTER_RUNTIME_DIR", str(tmp_path / "runtime"))  # the kernel's connection file
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))  # no user profile or startup files
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel picks its inline backend, as in Jupyter
    kernel = _kernel_of_this_python(tmp_path / "jupyter")
    NotebookClient(nb, timeout=600, kernel_name=kernel, resources={"metadata": {"path": str(tmp_path)}}).execute()
    shown = [[o for o in c.outputs if o.output_type in ("execute_result", "display_data")] for c in code]
    assert all(len(s) == 1 for s in shown), [c.outputs for c in code]  # each cell shows its value
    assert not [o for c in code for o in c.outputs if o.output_type in ("stream", "error")], [c.outputs for c in code]  # nothing else
    data = [s[0].data for s in shown]
    assert data[0]["text/plain"].startswith("SolveResult(") and "NO ANSWER" not in data[0]["text/plain"]
    assert "<table" in data[1]["text/html"]  # r.to_dataframe()
    plots = [d for c, d in zip(code, data) if "fp.plot_" in c.source]
    assert len(plots) == 2 and all(d.get("image/png") for d in plots), [sorted(d) for d in plots]
    text_only = [d["text/plain"] for d in data if d.get("text/plain", "").startswith("<Figure size") and "image/png" not in d]
    assert not text_only, text_only
