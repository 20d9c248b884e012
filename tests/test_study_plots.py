"""Study plots: every plot writes a PNG (synthetic rows, no solver), dispatch by sweep axes."""

import math
from types import SimpleNamespace

import pytest

from fatigue_posture.views import study_plots as sp

PNG = b"\x89PNG\r\n\x1a\n"


def is_png(path):
    data = path.read_bytes()
    return data.startswith(PNG) and len(data) > 2000


def row(success=True, T=10.0, joint="elbow", **values):
    return {"success": success, "resimulated_endurance_s": T, "failing_joint": joint, **values}


def test_endurance_vs_mass(tmp_path):
    rows = [row(T=math.inf, joint="spine", **{"task.box_mass_kg": 1.0})]
    rows += [row(T=300.0 / m, joint="ankle" if m < 25 else "elbow", **{"task.box_mass_kg": float(m)}) for m in range(5, 40, 5)]
    rows[3]["co_failing_joints"] = "ankle;elbow"  # a group failing together, as in the CSV
    rows[4]["co_failing_joints"] = ["elbow", "knee", "spine"]
    rows += [row(success=False, T=0.01, **{"task.box_mass_kg": 42.0})]
    assert is_png(sp.plot_endurance_vs_mass(rows, tmp_path / "m.png"))
    with pytest.raises(ValueError, match="no column"):
        sp.plot_endurance_vs_parameter(rows, tmp_path / "x.png", "task.wrist_z_m")


def test_endurance_map(tmp_path):
    rows = []
    for z in (0.2, 0.3, 0.4):
        for y in (0.9, 1.0, 1.1, 1.2):
            ok = not (z == 0.4 and y == 0.9)
            rows.append(row(success=ok, T=100 * y / z, joint="knee", **{"task.wrist_z_m": z, "task.wrist_y_m": y}))
    rows[0]["resimulated_endurance_s"] = math.inf
    rows[1]["co_failing_joints"] = "knee;elbow"
    rows[2]["co_failing_joints"] = "knee;elbow;spine;ankle"
    assert is_png(sp.plot_endurance_map(rows, tmp_path / "map.png"))


def test_co_failing_marks():
    assert sp._co_failing({"co_failing_joints": "elbow;knee", "failing_joint": "elbow"}) == ["elbow", "knee"]
    assert sp._co_failing({"co_failing_joints": "", "failing_joint": "elbow"}) == ["elbow"]
    assert sp._co_failing({"failing_joint": "ankle"}) == ["ankle"]
    groups = {}
    assert sp._group_style(["elbow"], groups)[2] == "elbow fails"
    color, marker, label = sp._group_style(["knee", "elbow"], groups)
    assert marker == "*" and label == "elbow + knee fail together"
    assert sp._initials(["knee", "elbow"]) == "el\nkn" and sp._initials(["a", "b", "c", "d", "e"]) == "5\njoints"


def test_max_load_curve(tmp_path):
    res = [
        SimpleNamespace(success=True, required_endurance_s=t, mass_kg=40 - 5 * math.log(t), limiting="fatigue", limiting_joints=["elbow"], failing_joint="elbow", wrist_z_m=0.4, wrist_y_m=1.05)
        for t in (5.0, 30.0, 120.0)
    ]
    res.append(SimpleNamespace(success=False, required_endurance_s=1e6, mass_kg=0.0, limiting="none", limiting_joints=[], failing_joint="spine", wrist_z_m=0.4, wrist_y_m=1.05))
    assert is_png(sp.plot_max_load_curve(res, tmp_path / "ml.png"))
    with pytest.raises(ValueError):
        sp.plot_max_load_curve(res[-1:], tmp_path / "none.png")


def test_endurance_histogram(tmp_path):
    mc = SimpleNamespace(
        endurance_s=[40.0 + i % 17 for i in range(100)] + [math.inf],
        summary={"samples": 101, "percentiles_s": {"5": 41.0, "50": 48.0, "95": 56.0}, "nominal_endurance_s": 48.5, "co_failing_fraction": {"elbow": 0.9, "ankle": 0.6}},
    )
    assert is_png(sp.plot_endurance_histogram(mc, tmp_path / "h.png"))
    assert is_png(sp.plot_endurance_histogram([1.0, 2.0, 2.5, 3.0], tmp_path / "h2.png"))
    with pytest.raises(ValueError):
        sp.plot_endurance_histogram([math.inf], tmp_path / "h3.png")


def test_plot_sweep_dispatch(tmp_path):
    one = [row(**{"task.box_mass_kg": m}) for m in (5.0, 10.0)]
    files = sp.plot_sweep(one, {"axes": {"task.box_mass_kg": [5.0, 10.0]}}, tmp_path)
    assert files["sweep_plot"].name == "sweep_endurance.png" and is_png(files["sweep_plot"])
    two = [row(**{"task.wrist_y_m": y, "task.wrist_z_m": z}) for z in (0.3, 0.4) for y in (1.0, 1.1)]
    files = sp.plot_sweep(two, {"axes": {"task.wrist_y_m": [1.0, 1.1], "task.wrist_z_m": [0.3, 0.4]}}, tmp_path)
    assert files["sweep_plot"].name == "sweep_map.png" and is_png(files["sweep_plot"])
    three = [row(**{"a": 1.0, "b": 2.0, "c": 3.0})]
    with pytest.raises(ValueError, match="no standard plot"):
        sp.plot_sweep(three, {"axes": {"a": [1.0], "b": [2.0], "c": [3.0]}}, tmp_path)


def test_plots_from_a_real_sweep(tmp_path):
    from fatigue_posture import experiments as ex
    from fatigue_posture import sweep as sw

    exp = ex.experiment_from_dict({"sweep": {"axes": {"task.box_mass_kg": [10.0, 30.0, 45.0]}}})
    res = sw.run_sweep(exp, tmp_path, workers=1, progress=False)
    files = sp.plot_sweep(res.table, exp.sweep, tmp_path)  # from the CSV path
    assert is_png(files["sweep_plot"])


def test_plots_never_create_directories_and_leave_nothing_on_failure(tmp_path, monkeypatch):
    rows = [row(**{"task.box_mass_kg": m}) for m in (5.0, 10.0)]
    missing = tmp_path / "no" / "such"
    with pytest.raises(ValueError, match="does not exist"):
        sp.plot_endurance_vs_mass(rows, missing / "m.png")
    assert not (tmp_path / "no").exists()
    with pytest.raises(ValueError, match="unknown image type"):
        sp.plot_endurance_vs_mass(rows, tmp_path / "m.nope")
    with pytest.raises(ValueError, match="is a directory"):
        sp.check_output_path(tmp_path, "--plot", plot=True)
    assert sp.check_output_path(tmp_path / "x.json", "--json") == tmp_path / "x.json"

    from matplotlib.figure import Figure

    def broken_savefig(self, fname, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken_savefig)
    with pytest.raises(OSError, match="disk full"):
        sp.plot_endurance_vs_mass(rows, tmp_path / "m.png")
    assert list(tmp_path.iterdir()) == []  # no m.png, no .m.png.tmp
