"""Study plots: every plot returns a figure and writes a PNG (synthetic rows, no solver), dispatch by sweep axes."""

import math
from types import SimpleNamespace

import pytest
from matplotlib.figure import Figure

from fatigue_posture.errors import InputError
from fatigue_posture.io import check_output_file
from fatigue_posture.views import study_plots as sp

PNG = b"\x89PNG\r\n\x1a\n"


def is_png(path):
    data = path.read_bytes()
    return data.startswith(PNG) and len(data) > 2000


def row(success=True, T=10.0, joint="elbow", **values):
    return {"success": success, "resimulated_endurance_s": T, "failing_joint": joint, **values}


def written(fig, path) -> bool:
    """The plot function returned its figure and wrote the PNG."""
    return isinstance(fig, Figure) and is_png(path)


def legend_labels(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def cell_texts(fig) -> list[str]:
    return [t.get_text() for t in fig.axes[0].texts]


@pytest.mark.slow
def test_endurance_vs_mass(tmp_path):
    rows = [row(T=math.inf, joint="spine", **{"task.box_mass_kg": 1.0})]
    rows += [row(T=300.0 / m, joint="ankle" if m < 25 else "elbow", **{"task.box_mass_kg": float(m)}) for m in range(5, 40, 5)]
    rows[3]["failing_joints"] = "ankle;elbow"  # a group failing together, as in the CSV
    rows[4]["failing_joints"] = ["elbow", "knee", "spine"]
    rows += [row(success=False, T=0.01, **{"task.box_mass_kg": 42.0})]
    fig = sp.plot_endurance_vs_mass(rows, tmp_path / "m.png")
    assert written(fig, tmp_path / "m.png")
    labels = legend_labels(fig)
    for label in ("held forever", "ankle fails", "ankle + elbow fail together", "elbow + knee + spine fail together"):
        assert label in labels, (label, labels)
    assert any(lb.startswith("no answer") for lb in labels)
    with pytest.raises(InputError, match="no column"):
        sp.plot_endurance_vs_parameter(rows, tmp_path / "x.png", "task.wrist_z_m")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.png"]


@pytest.mark.slow
def test_endurance_map(tmp_path):
    rows = []
    for z in (0.2, 0.3, 0.4):
        for y in (0.9, 1.0, 1.1, 1.2):
            ok = not (z == 0.4 and y == 0.9)
            rows.append(row(success=ok, T=100 * y / z, joint="knee", **{"task.wrist_z_m": z, "task.wrist_y_m": y}))
    rows[0]["resimulated_endurance_s"] = math.inf
    rows[1]["failing_joints"] = "knee;elbow"
    rows[2]["failing_joints"] = "knee;elbow;spine;ankle"
    fig = sp.plot_endurance_map(rows, tmp_path / "map.png")
    assert written(fig, tmp_path / "map.png")
    texts = cell_texts(fig)
    assert texts.count("∞") == 1 and texts.count("×") == 1  # held forever; no answer
    assert "el\nkn" in texts and "an\nel\nkn\nsp" in texts and "kn" in texts
    assert "wrist positions" in fig.axes[0].get_title()


def test_map_title_names_its_axes(tmp_path):
    rows = [
        row(**{"subject.stature_m": h, "subject.body_mass_kg": m}, T=10 * h + m)
        for h in (1.6, 1.8)
        for m in (60.0, 80.0)
    ]
    fig = sp.plot_endurance_map(rows, tmp_path / "sm.png", "subject.stature_m", "subject.body_mass_kg")
    assert written(fig, tmp_path / "sm.png")
    title = fig.axes[0].get_title()
    assert "stature (m) × body mass (kg)" in title and "wrist" not in title


def test_co_failing_marks():
    """The co-failing set of a row (text or list), else its failing joint: one legend entry, a star for a group."""
    rows = [
        row(**{"task.box_mass_kg": 1.0, "failing_joints": "elbow;knee"}, joint="elbow"),
        row(**{"task.box_mass_kg": 2.0, "failing_joints": ["knee", "elbow"]}, joint="knee"),  # the same group
        row(**{"task.box_mass_kg": 3.0, "failing_joints": ""}, joint="elbow"),
        row(**{"task.box_mass_kg": 4.0}, joint="ankle"),
    ]
    fig = sp.plot_endurance_vs_parameter(rows)
    ax = fig.axes[0]
    assert legend_labels(fig) == ["elbow + knee fail together", "elbow fails", "ankle fails"]
    marker = {line.get_label(): line.get_marker() for line in ax.get_lines()}
    assert marker["elbow + knee fail together"] == "*" and marker["elbow fails"] == "o" and marker["ankle fails"] == "v"
    cells = [
        row(**{"task.wrist_z_m": 0.3, "task.wrist_y_m": 1.0, "failing_joints": "knee;elbow"}),
        row(**{"task.wrist_z_m": 0.4, "task.wrist_y_m": 1.0, "failing_joints": "spine;shoulder;elbow;knee;ankle"}),
        row(**{"task.wrist_z_m": 0.3, "task.wrist_y_m": 1.1}, joint="ankle"),
        row(**{"task.wrist_z_m": 0.4, "task.wrist_y_m": 1.1, "failing_joints": ""}, joint="elbow"),
    ]
    assert sorted(cell_texts(sp.plot_endurance_map(cells))) == sorted(["el\nkn", "5\njoints", "an", "el"])


@pytest.mark.slow
def test_max_load_curve(tmp_path):
    res = [
        SimpleNamespace(success=True, required_endurance_s=t, box_mass_kg=40 - 5 * math.log(t), limiting="fatigue", limiting_joints=["elbow"], failing_joint="elbow", wrist_z_m=0.4, wrist_y_m=1.05)
        for t in (5.0, 30.0, 120.0)
    ]
    res.append(SimpleNamespace(success=False, required_endurance_s=1e6, box_mass_kg=0.0, limiting="none", limiting_joints=[], failing_joint="spine", wrist_z_m=0.4, wrist_y_m=1.05))
    fig = sp.plot_max_load_curve(res, tmp_path / "ml.png")
    assert written(fig, tmp_path / "ml.png")
    labels = legend_labels(fig)
    assert "fatigue: elbow" in labels and any(lb.startswith("no answer") for lb in labels), labels
    with pytest.raises(InputError):
        sp.plot_max_load_curve(res[-1:], tmp_path / "none.png")
    assert not (tmp_path / "none.png").exists()


@pytest.mark.slow
def test_endurance_histogram(tmp_path):
    mc = SimpleNamespace(
        endurance_s=[40.0 + i % 17 for i in range(100)] + [math.inf],
        summary={"samples": 101, "percentiles_s": {"5": 41.0, "50": 48.0, "95": 56.0}, "nominal_endurance_s": 48.5, "co_failing_fraction": {"elbow": 0.9, "ankle": 0.6}},
    )
    assert written(sp.plot_endurance_histogram(mc, tmp_path / "h.png"), tmp_path / "h.png")
    assert written(sp.plot_endurance_histogram([1.0, 2.0, 2.5, 3.0], tmp_path / "h2.png"), tmp_path / "h2.png")
    with pytest.raises(InputError):
        sp.plot_endurance_histogram([math.inf], tmp_path / "h3.png")
    assert not (tmp_path / "h3.png").exists()


@pytest.mark.slow
def test_plot_sweep_dispatch(tmp_path):
    one = [row(**{"task.box_mass_kg": m}) for m in (5.0, 10.0)]
    files = sp.plot_sweep(one, {"axes": {"task.box_mass_kg": [5.0, 10.0]}}, tmp_path)
    assert files["sweep_plot"].name == "sweep_endurance.png" and is_png(files["sweep_plot"])
    two = [row(**{"task.wrist_y_m": y, "task.wrist_z_m": z}) for z in (0.3, 0.4) for y in (1.0, 1.1)]
    files = sp.plot_sweep(two, {"axes": {"task.wrist_y_m": [1.0, 1.1], "task.wrist_z_m": [0.3, 0.4]}}, tmp_path)
    assert files["sweep_plot"].name == "sweep_map.png" and is_png(files["sweep_plot"])
    three = [row(**{"a": 1.0, "b": 2.0, "c": 3.0})]
    with pytest.raises(InputError, match="no standard plot"):
        sp.plot_sweep(three, {"axes": {"a": [1.0], "b": [2.0], "c": [3.0]}}, tmp_path)


@pytest.mark.slow
def test_plots_from_a_real_sweep(tmp_path):
    from fatigue_posture.studies.load import experiment_from_dict
    from fatigue_posture.studies.sweep import run_sweep
    from fatigue_posture.studies.table import read_table

    exp = experiment_from_dict({"sweep": {"axes": {"task.box_mass_kg": [10.0, 30.0, 45.0]}}})
    res = run_sweep(exp, tmp_path, workers=1, progress=False)
    files = sp.plot_sweep(read_table(res.table), exp.sweep, tmp_path)  # from the rows of the CSV
    assert is_png(files["sweep_plot"])
    # plots take rows, never a path (a path is refused with a one-line pointer to read_table)
    with pytest.raises(InputError, match="not a file path"):
        sp.plot_sweep(res.table, exp.sweep, tmp_path)
    with pytest.raises(InputError, match="not a file path"):
        sp.plot_endurance_vs_mass(str(res.table))


def test_plots_never_create_directories_and_leave_nothing_on_failure(tmp_path, monkeypatch):
    rows = [row(**{"task.box_mass_kg": m}) for m in (5.0, 10.0)]
    missing = tmp_path / "no" / "such"
    with pytest.raises(InputError, match="does not exist"):
        sp.plot_endurance_vs_mass(rows, missing / "m.png")
    assert not (tmp_path / "no").exists()
    with pytest.raises(InputError, match="unknown image type"):
        sp.plot_endurance_vs_mass(rows, tmp_path / "m.nope")
    with pytest.raises(InputError, match="is a directory"):
        check_output_file(tmp_path, "--plot", image=True)
    assert check_output_file(tmp_path / "x.json", "--json") == tmp_path / "x.json"
    for suffix in (".png", ".svg", ".pdf"):
        assert check_output_file(tmp_path / f"x{suffix}", "--plot", image=True) == tmp_path / f"x{suffix}"
    for suffix in (".jpg", ".json", ""):
        with pytest.raises(InputError, match="unknown image type"):
            check_output_file(tmp_path / f"x{suffix}", "--plot", image=True)
    assert list(tmp_path.iterdir()) == []

    from matplotlib.figure import Figure

    def broken_savefig(self, fname, **kw):
        if hasattr(fname, "write"):  # drawn in memory first (views.figure.figure_bytes)
            fname.write(b"partial")
        else:
            with open(fname, "wb") as fh:
                fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    with pytest.raises(OSError, match="disk full"):
        sp.plot_endurance_vs_mass(rows, tmp_path / "m.png")
    assert list(tmp_path.iterdir()) == []  # no m.png, no .m.png.tmp


def _drawn_marks(ax) -> list[tuple[str, str]]:
    """(marker, colour) of every point marker drawn with data on ``ax``."""
    from matplotlib.colors import to_hex

    return [(ln.get_marker(), to_hex(ln.get_color())) for ln in ax.get_lines()
            if ln.get_visible() and len(ln.get_xdata()) and ln.get_marker() not in ("None", "", " ", None)]


def _legend_marks(legend) -> set[tuple[str, str]]:
    from matplotlib.colors import to_hex

    return {(h.get_marker(), to_hex(h.get_color())) for h in legend.legend_handles if hasattr(h, "get_marker")}


def test_every_max_load_marker_has_its_legend_entry():
    """Two different groups of more than three limiting joints (the 300 s and 600 s points of examples/max_load.toml): each its entry."""
    four, other = ["elbow", "shoulder", "ankle", "knee"], ["shoulder", "spine", "ankle", "knee"]
    res = [SimpleNamespace(success=True, required_endurance_s=t, box_mass_kg=40.0 - 5 * math.log(t), limiting="fatigue",
                           limiting_joints=js, failing_joint=js[0], wrist_z_m=0.4, wrist_y_m=1.05)
           for t, js in ((5.0, ["elbow"]), (60.0, four), (300.0, four), (600.0, other))]
    fig = sp.plot_max_load_curve(res)
    ax = fig.axes[0]
    assert set(_drawn_marks(ax)) <= _legend_marks(ax.get_legend()), (_drawn_marks(ax), _legend_marks(ax.get_legend()))
    labels = legend_labels(fig)
    assert "fatigue: elbow" in labels and "fatigue: ankle + knee + shoulder + spine" in labels, labels


def _title_inside(fig) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box, page = fig.axes[0].title.get_window_extent(canvas.get_renderer()), fig.bbox
    assert box.x0 >= page.x0 and box.x1 <= page.x1 and box.y0 >= page.y0 and box.y1 <= page.y1, (box, page)


def test_map_title_lies_inside_the_figure_and_spells_out_the_joints():
    joints = ["ankle", "elbow", "hip", "knee", "shoulder", "spine"]
    cells = [row(**{"subject.stature_m": 1.6 + 0.1 * (k % 3), "subject.body_mass_kg": 60.0 + 10 * (k // 3), "failing_joints": f"{j};knee"})
             for k, j in enumerate(joints)]
    fig = sp.plot_endurance_map(cells, None, "subject.stature_m", "subject.body_mass_kg")  # long axis names; laid out as saved
    _title_inside(fig)
    title = fig.axes[0].get_title()
    for j in joints:  # the reach map's abbreviations (an/kn/sh/el/sp/hi) spelled out
        assert f"{j[:2]} = {j}" in title, title
    assert "no answer" not in title and "held forever" not in title  # only the marks drawn are explained


def test_a_list_sweep_is_drawn_along_its_cases(tmp_path):
    """Zipped axes (mode = "list": a diagonal of wrist positions) make a line over the cases, not a mostly empty map."""
    diag = [(0.25, 0.9), (0.3, 0.95), (0.35, 1.0), (0.4, 1.05), (0.45, 1.1)]
    rows = [row(T=300.0 - 30 * k, case_index=k, **{"task.wrist_z_m": z, "task.wrist_y_m": y}) for k, (z, y) in enumerate(diag)]
    rows[1]["success"] = False
    rows.reverse()  # the table's order is the order the cases finished
    fig = sp.plot_endurance_over_cases(rows)
    ax = fig.axes[0]
    assert not ax.collections  # no heat map
    (curve,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    assert list(curve.get_xdata()) == [0, 2, 3, 4] and list(curve.get_ydata()) == [300.0, 240.0, 210.0, 180.0]
    assert [t.get_text() for t in ax.get_xticklabels()] == [f"{z:g}\n{y:g}" for z, y in diag]
    assert "wrist forward z (m), wrist height y (m)" in ax.get_xlabel()
    axes = {"task.wrist_z_m": [z for z, _ in diag], "task.wrist_y_m": [y for _, y in diag]}
    assert sp.plot_sweep(rows, {"mode": "list", "axes": axes}, tmp_path)["sweep_plot"].name == "sweep_endurance.png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep_endurance.png"]
