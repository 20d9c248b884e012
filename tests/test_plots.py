"""Figures of a result: written, right size, not blank, valid SVG, correct geometry; failures refused."""

import dataclasses
import math
import stat
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import browser
from fatigue_posture.errors import InputError
from fatigue_posture.io import file_mode
from fatigue_posture.views.figure import FIGURE_SIZES_PX
from fatigue_posture.views.plots import (
    plot_compartments,
    plot_fatigue,
    plot_fatigue_joint,
    plot_summary,
    write_plots,
)
from fatigue_posture.views.posture_plot import plot_posture, posture_figure
from fatigue_posture.views.scene import scene_of

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def failed(result):
    return dataclasses.replace(result, success=False, message="not converged: IPOPT returned Maximum_Iterations_Exceeded")


@pytest.fixture(scope="module")
def plots(result, tmp_path_factory):
    out = tmp_path_factory.mktemp("plots") / "figs"
    return out, write_plots(result, out)


def _kind(name):
    if name.startswith("fatigue_"):
        return "fatigue_joint"
    return name.split(".")[0]


@pytest.mark.slow
def test_write_plots_writes_every_figure(plots, result):
    out, paths = plots
    names = [p.name for p in paths]
    expected = ["fatigue.png", "fatigue.svg"] + [f"fatigue_{j}.png" for j in result.target_load] + ["posture.png", "posture.svg", "summary.png"]
    assert sorted(names) == sorted(expected)
    assert names[:2] == ["fatigue.png", "fatigue.svg"] and names[-1] == "summary.png"
    assert all(p.parent == out and p.stat().st_size > 5000 for p in paths)
    assert not list(out.glob(".*")), "temporary files left behind"
    assert {stat.S_IMODE(p.stat().st_mode) for p in paths} == {file_mode()}  # 0666 minus the umask, not 0600


@pytest.mark.slow
def test_pngs_have_the_documented_size_and_are_not_blank(plots):
    _, paths = plots
    for p in paths:
        if p.suffix != ".png":
            continue
        img = browser.load_rgb(p)
        w, h = FIGURE_SIZES_PX[_kind(p.name)]
        assert img.shape == (h, w, 3), p.name
        ink = browser.foreground(img).mean()
        packed = (img[..., 0].astype(np.int32) << 16) | (img[..., 1].astype(np.int32) << 8) | img[..., 2]
        colours = len(np.unique(packed))
        assert ink > 0.03 and colours > 50, (p.name, ink, colours)


def test_the_blank_check_rejects_a_blank_image():
    white = np.full((500, 800, 3), 255, np.uint8)
    assert not browser.non_blank(white)
    speck = white.copy()
    speck[10:14, 10:14] = 0
    assert not browser.non_blank(speck)


@pytest.mark.slow
def test_svg_is_valid_xml_with_paths_and_text(plots, result):
    out, _ = plots
    for name in ("fatigue.svg", "posture.svg"):
        root = ET.parse(out / name).getroot()
        assert root.tag == f"{SVG}svg"
        assert len(root.findall(f".//{SVG}path")) > 50, name
        text = " ".join(t.text or "" for t in root.iter(f"{SVG}text"))
        assert result.failing_joint in text, name
    assert "NOT CONVERGED" not in (out / "fatigue.svg").read_text(encoding="utf-8")


@pytest.mark.slow
def test_svg_renders_in_a_browser(plots, tmp_path):
    out, _ = plots
    img = browser.screenshot((out / "fatigue.svg").as_uri(), tmp_path / "svg.png", size=(1200, 1050), budget_ms=500)
    assert browser.non_blank(img, min_fraction=0.03)


@pytest.mark.slow
def test_svg_output_is_deterministic(result, tmp_path):
    a, b = tmp_path / "a.svg", tmp_path / "b.svg"
    plot_posture(result, a)
    plot_posture(result, b)
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.slow
def test_plot_functions_return_figures_and_write_only_when_given_a_path(result, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    monkeypatch.chdir(tmp_path)
    figs = [
        plot_fatigue(result),
        plot_fatigue_joint(result, result.failing_joint),
        plot_posture(result),
        plot_summary(result),
    ]
    assert all(isinstance(f, Figure) for f in figs)
    assert not list(tmp_path.iterdir())  # no path: nothing written
    fig = plot_summary(result, tmp_path / "s.png")
    assert isinstance(fig, Figure) and (tmp_path / "s.png").is_file()
    w, h = FIGURE_SIZES_PX["summary"]
    assert browser.load_rgb(tmp_path / "s.png").shape == (h, w, 3)


def _failure_markers(ax) -> int:
    return sum(1 for line in ax.get_lines() if line.get_marker() == "X" and len(line.get_xdata()) == 1)


def test_every_co_failing_joint_gets_the_failure_marker(result):
    co = set(result.failing_joints)
    assert len(co) >= 2 and result.failing_joint in co  # the paper's case: a group failing together
    from matplotlib.colors import to_hex
    from matplotlib.text import Text

    for joint in result.target_load:
        (ax,) = plot_fatigue_joint(result, joint).axes
        title = ax.get_title(loc="left")
        (title_text,) = [t for t in ax.findobj(Text) if t.get_text() == title]
        if joint in co:  # the cross at its failure and a red title, like the first joint
            assert _failure_markers(ax) == 1, joint
            assert to_hex(title_text.get_color()) == "#d62728", joint
        else:
            assert _failure_markers(ax) == 0, joint
            assert to_hex(title_text.get_color()) == "#000000", joint
    fig = plot_fatigue(result)
    marked = [ax.get_title(loc="left").split(":")[0] for ax in fig.axes if ax.get_visible() and _failure_markers(ax)]
    assert set(marked) == co


def test_summary_failure_condition_labels_are_short_and_level(result):
    """RC(T) − TL over the bars: "0" for the joints failing at T, 3 significant digits otherwise, never a rotated "0.000000"."""
    fig = plot_summary(result)
    (ax,) = [ax for ax in fig.axes if ax.get_title().startswith("Failure condition")]
    labels = {t.get_text(): t.get_rotation() for t in ax.texts}
    assert labels and set(labels.values()) == {0.0}, labels
    fc = [result.failure_condition[j] for j in result.target_load]
    assert sorted(labels) == sorted({"0" if abs(v) < 5e-7 else f"{v:.3g}" for v in fc}), labels
    assert "0" in labels and all(len(t) <= 7 for t in labels), labels  # the co-failing joints: 0 (paper's case)


def test_posture_labels_clear_the_ground_band(result):
    """No joint label (the ankle's at y = 0 above all) overlaps the ground line and the band beneath it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Annotation

    fig = posture_figure(result)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    (ax,) = [ax for ax in fig.axes if ax.get_ylabel()]
    ground_top = ax.transData.transform((0.0, 0.0))[1]
    labels = [t for t in ax.texts if isinstance(t, Annotation)]
    assert {t.get_text().split()[0] for t in labels} == set(result.target_load)
    for t in labels:
        box = t.get_bbox_patch().get_window_extent(canvas.get_renderer())
        assert box.y0 > ground_top, (t.get_text(), box.y0, ground_top)


def test_summary_shows_the_whole_message(failed):
    from matplotlib.text import Text

    long = dataclasses.replace(
        failed,
        message="not converged: IPOPT returned Maximum_Iterations_Exceeded after 3000 iterations; the closest point found"
        " misses: cannot meet wrist at the box position (Eq. 30) (z off by 0.154 m); violation 0.154 (the end)",
    )
    fig = plot_summary(long, allow_failure=True)
    shown = " ".join(" ".join(t.get_text().split()) for t in fig.findobj(Text))
    assert long.message in shown


def test_unsuccessful_results_are_refused(failed, tmp_path):
    for call in (
        lambda: write_plots(failed, tmp_path / "x"),
        lambda: plot_fatigue(failed, tmp_path / "f.png"),
        lambda: plot_fatigue_joint(failed, "elbow", tmp_path / "e.png"),
        lambda: plot_posture(failed, tmp_path / "p.png"),
        lambda: plot_summary(failed, tmp_path / "s.png"),
    ):
        with pytest.raises(ValueError) as exc:
            call()
        assert isinstance(exc.value, InputError)
        msg = str(exc.value)
        assert "\n" not in msg and "allow_failure" in msg and "Maximum_Iterations_Exceeded" in msg
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_unsuccessful_results_plot_titled_not_converged_when_allowed(failed, tmp_path):
    paths = write_plots(failed, tmp_path / "figs", allow_failure=True)
    assert len(paths) == 5 + len(failed.target_load)
    for name in ("fatigue.svg", "posture.svg"):
        assert "NOT CONVERGED" in (tmp_path / "figs" / name).read_text(encoding="utf-8")


def test_bad_arguments_are_reported(result, tmp_path):
    with pytest.raises(InputError, match="not a fatigue joint"):
        plot_fatigue_joint(result, "hip", tmp_path / "h.png")
    with pytest.raises(InputError, match=r"unknown image type '\.jpeg'; use one of \.png, \.svg, \.pdf"):
        plot_posture(result, tmp_path / "p.jpeg")
    with pytest.raises(InputError, match="does not exist"):
        plot_posture(result, tmp_path / "missing" / "p.png")
    with pytest.raises(TypeError):
        plot_posture({"q": {}}, tmp_path / "p.png")
    assert not list(tmp_path.iterdir())  # nothing written, no directory created


@pytest.mark.slow
def test_write_plots_is_all_or_nothing(result, tmp_path, monkeypatch):
    """A figure that fails to encode: no new figure in the directory, the old ones untouched, no temporary files."""
    from matplotlib.figure import Figure

    out = tmp_path / "figs"
    out.mkdir()
    (out / "fatigue.png").write_bytes(b"old figure")
    real = Figure.savefig

    def failing_svg(self, fname, *a, **k):  # fatigue.png is encoded, fatigue.svg fails
        if k.get("format") == "svg" or str(fname).endswith(".svg"):
            raise OSError("disk full")
        return real(self, fname, *a, **k)

    monkeypatch.setattr(Figure, "savefig", failing_svg)
    with pytest.raises(OSError, match="disk full"):
        write_plots(result, out)
    assert [p.name for p in out.iterdir()] == ["fatigue.png"] and (out / "fatigue.png").read_bytes() == b"old figure"


@pytest.mark.slow
def test_a_plot_failing_mid_set_writes_nothing(result, tmp_path, monkeypatch):
    """The summary (the last figure) fails to draw: the directory is not even created."""
    from fatigue_posture.views import plots

    def broken(*a, **k):
        raise RuntimeError("matplotlib broke")

    monkeypatch.setattr(plots, "plot_summary", broken)
    with pytest.raises(RuntimeError, match="matplotlib broke"):
        write_plots(result, tmp_path / "figs")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fail_at", [1, 5, 10])
@pytest.mark.slow
def test_a_rename_failing_mid_set_rolls_back(result, tmp_path, monkeypatch, fail_at):
    """The disk fails while the files are moved into place (after 0, 4 or 9 of 10): the directory is as before."""
    import errno
    import os
    from pathlib import Path

    out = tmp_path / "figs"
    out.mkdir()
    before = {"fatigue.png": b"old fatigue", "summary.png": b"old summary", "notes.txt": b"mine"}
    for name, data in before.items():
        (out / name).write_bytes(data)
    real, calls = os.replace, []

    def replace(src, dst, *a, **k):
        into_place = Path(dst).parent == out and not Path(dst).name.startswith(".")
        if into_place:
            calls.append(dst)
            if len(calls) == fail_at:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    from fatigue_posture.views import plots

    # the figures' encoding is not what is tested here (test_write_plots_writes_every_figure does it): skip it
    monkeypatch.setattr(plots, "figure_bytes", lambda fig, fmt: f"figure as {fmt}".encode())
    with pytest.raises(OSError, match="No space left") as exc:
        write_plots(result, out)
    monkeypatch.undo()
    assert type(exc.value).__name__ == "OutputError" and "figs" in str(exc.value)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no new file, no temporary, old contents back


@pytest.mark.slow
def test_cli_plot_is_whole_or_nothing(result, tmp_path, monkeypatch, capsys):
    """``fatigue-posture plot``: a failure mid-set exits with one line and leaves no file."""
    from fatigue_posture.cli import main
    from fatigue_posture.views import plots

    path = result.save(tmp_path / "result.json")
    out = tmp_path / "figs"
    real = plots.plot_fatigue_joint
    drawn = []

    def third_fails(res, joint, *a, **k):
        drawn.append(joint)
        if len(drawn) == 3:
            raise OSError(28, "No space left on device")
        return real(res, joint, *a, **k)

    monkeypatch.setattr(plots, "plot_fatigue_joint", third_fails)
    assert main(["plot", str(path), "--out", str(out)]) == 3
    errors = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("fatigue-posture:")]
    assert len(errors) == 1 and "No space left on device" in errors[0]
    assert not out.exists()
    monkeypatch.undo()
    assert main(["plot", str(path), "--out", str(out), "--quiet"]) == 0
    assert len([p for p in out.iterdir() if not p.name.startswith(".")]) == 5 + len(result.target_load)
    assert (out / ".fatigue-posture.json").is_file()


def test_posture_geometry_follows_the_urdf_visuals(result):
    sc = scene_of(result)
    assert sc.visuals_from_urdf
    box = sc.box_corners
    wrist = np.array([result.frames["wrist"]["z"], result.frames["wrist"]["y"]])
    np.testing.assert_allclose(box.mean(axis=0), wrist, atol=1e-12)
    sides = sorted(np.hypot(*(box[k] - box[k - 1])) for k in range(4))
    np.testing.assert_allclose(sides, [0.25, 0.25, 0.30, 0.30], atol=1e-12)  # URDF box 0.3 × 0.25 (× 0.3)
    head, radius = sc.head_center, sc.head_radius
    pelvis = np.array([result.frames["pelvis"]["z"], result.frames["pelvis"]["y"]])
    shoulder = np.array([result.frames["shoulder"]["z"], result.frames["shoulder"]["y"]])
    assert radius == pytest.approx(0.11)
    assert np.hypot(*(head - pelvis)) == pytest.approx(0.691)
    u, v = shoulder - pelvis, head - pelvis
    assert abs(u[0] * v[1] - u[1] * v[0]) < 1e-12  # on the trunk line


@pytest.mark.slow
def test_infinite_endurance_is_plotted(result, tmp_path):
    held = dataclasses.replace(
        result,
        endurance_s=math.inf,
        resimulated_endurance_s=math.inf,
        joint_endurance_s={j: math.inf for j in result.joint_endurance_s},
        failing_joints=[],
    )
    for fn, name in ((plot_fatigue, "f.png"), (plot_summary, "s.png"), (plot_posture, "p.png")):
        fn(held, tmp_path / name)
        img = browser.load_rgb(tmp_path / name)
        assert browser.non_blank(img, min_fraction=0.03)


@pytest.mark.slow
def test_plot_compartments_of_one_simulation(tmp_path, params):
    from fatigue_posture.fatigue import ThreeCompartmentParams
    from fatigue_posture.fatigue.exact import simulate_constant_load

    sim = simulate_constant_load(0.5, ThreeCompartmentParams.from_parameters("elbow", params), "active", parameters=params)
    traj = sim.dense(400, None, continue_past_failure=False)
    plot_compartments(traj, 0.5, sim.endurance_s, "elbow", tmp_path / "sim.png")
    img = browser.load_rgb(tmp_path / "sim.png")
    assert img.shape == (*FIGURE_SIZES_PX["fatigue_joint"][::-1], 3) and browser.non_blank(img, 0.03)
    plot_compartments(traj, 0.5, sim.endurance_s, "elbow", tmp_path / "sim.svg")
    root = ET.parse(tmp_path / "sim.svg").getroot()
    assert "endurance 115.73 s" in " ".join(t.text or "" for t in root.iter(f"{SVG}text"))
