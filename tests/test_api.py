"""The Python API a notebook user types: fp.solve, fp.max_load, fp.simulate, results, fp.show."""

import json
import math
import sys

import pytest

import fatigue_posture as fp
from fatigue_posture.errors import FatiguePostureError, InputError

PAPER_T = 52.29651315504585  # the paper's case (25.5 kg), converged formulation (README reproduction)


@pytest.fixture(scope="module")
def paper():
    return fp.solve()


def test_solve_defaults_are_the_cli_defaults(paper):
    assert paper.success and paper.formulation == "converged"
    assert paper.endurance_s == pytest.approx(PAPER_T, rel=1e-6)
    assert paper.inputs["starts"] == 0 and paper.inputs["search"]["method"] == "global"
    assert paper.search["method"] == "family grid" and paper.search["candidates_polished"] >= 1
    assert paper.inputs["task"]["box_mass_kg"] == 25.5


def test_solve_with_keyword_arguments_changes_the_task():
    r = fp.solve(box_mass_kg=20, wrist=(0.4, 1.0))
    assert r.success and r.inputs["task"]["box_mass_kg"] == 20 and r.inputs["task"]["wrist_y_m"] == 1.0
    assert r.frames["wrist"]["z"] == pytest.approx(0.4, abs=1e-7) and r.frames["wrist"]["y"] == pytest.approx(1.0, abs=1e-7)
    assert r.endurance_s > PAPER_T  # a lighter box is held longer


def test_bad_input_is_a_one_line_input_error():
    with pytest.raises(InputError, match=r"box mass must be in \[0, 1000\] kg"):
        fp.solve(box_mass_kg=-1)
    with pytest.raises(ValueError, match="wrist must be"):  # InputError is a ValueError
        fp.solve(wrist=(0.4,))
    with pytest.raises(FatiguePostureError):
        fp.simulate("elbow", 1.5)


def test_result_summary_repr_html_and_dict(paper):
    text = repr(paper)
    assert text.startswith("SolveResult(") and "52.30 s" in text and "elbow" in text
    html = paper._repr_html_()
    assert "<table>" in html and "elbow" in html
    d = paper.to_dict()
    assert d["endurance_s"] == paper.endurance_s and isinstance(d["q"], dict)
    json.dumps(paper.to_json_dict())  # JSON-able as is


def test_result_to_dataframe_has_a_row_per_joint_with_degrees(paper):
    df = paper.to_dataframe()
    assert list(df.index) == list(paper.q)
    assert df.loc["elbow", "q_deg"] == pytest.approx(math.degrees(paper.q["elbow"]))
    assert math.isnan(df.loc["global_up", "q_deg"])  # a translation, in m
    assert df.loc["elbow", "co_failing"] and not df.loc["spine", "co_failing"]


def test_to_dataframe_without_pandas_names_the_install_command(paper, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` fails, as after the quick start's `pip install -e .`
    with pytest.raises(ImportError) as err:  # still an ImportError: `except ImportError` works
        paper.to_dataframe()
    text = str(err.value)
    assert 'pip install "fatigue-posture[pandas]"' in text and "\n" not in text and err.value.name == "pandas"


def test_unsuccessful_results_say_so():
    r = fp.solve(box_mass_kg=60, starts=1)
    assert not r.success
    assert "NO ANSWER" in repr(r) and "too heavy" in r.summary()


@pytest.mark.slow
def test_max_load_and_simulate():
    m = fp.max_load(60.0)
    assert m.success and 24.2 < m.box_mass_kg < 24.3 and "max load" in repr(m)
    curve = fp.max_load([30.0, 120.0])
    assert [c.required_endurance_s for c in curve] == [30.0, 120.0] and curve[0].box_mass_kg > curve[1].box_mass_kg
    sim = fp.simulate("elbow", 0.8)
    assert sim.endurance_s == pytest.approx(27.772208702563642, rel=1e-9)  # README: 27.77 s


@pytest.mark.slow
def test_plots_return_figures_and_save_when_asked(paper, tmp_path):
    fig = fp.plot_fatigue(paper)
    assert type(fig).__name__ == "Figure" and len(fig.axes) >= 5
    assert not list(tmp_path.iterdir())
    fp.plot_posture(paper, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_show_inline_is_a_self_contained_iframe(paper):
    shown = fp.show(paper)
    html = shown.data if hasattr(shown, "data") else shown
    assert "<iframe srcdoc=" in html and "MeshCat" in html and "http" not in html.split("srcdoc=")[0]
    with pytest.raises(InputError):
        fp.show("not a result")


def test_saved_results_load_back(paper, tmp_path):
    path = paper.save(tmp_path / "r.json")
    again = fp.load_result(path)
    assert again.endurance_s == paper.endurance_s and again.task == paper.task


def test_results_of_the_previous_release_still_load(paper, tmp_path):
    """0.1 stored the task's fatigue as (F, R) pairs and had no fatigue_model: such files still load and plot."""
    data = paper.to_json_dict()
    task = data["inputs"]["task"]
    task["fatigue"] = {j: [v["F"], v["R"]] for j, v in task["fatigue"].items()}
    del task["fatigue_model"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    old = fp.load_result(path)
    assert old.task == paper.task
    assert type(fp.plot_fatigue(old)).__name__ == "Figure"
