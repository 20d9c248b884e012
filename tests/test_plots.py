"""Figures of a result: written, right size, not blank, valid SVG, correct geometry; failures refused."""

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import browser
from fatigue_posture.plots import (
    FIGURE_SIZES_PX,
    _posture_geometry,
    plot_fatigue,
    plot_compartments,
    plot_fatigue_joint,
    plot_posture,
    plot_summary,
    write_plots,
)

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


def test_write_plots_writes_every_figure(plots, result):
    out, paths = plots
    names = [p.name for p in paths]
    expected = ["fatigue.png", "fatigue.svg"] + [f"fatigue_{j}.png" for j in result.target_load] + ["posture.png", "posture.svg", "summary.png"]
    assert sorted(names) == sorted(expected)
    assert names[:2] == ["fatigue.png", "fatigue.svg"] and names[-1] == "summary.png"
    assert all(p.parent == out and p.stat().st_size > 5000 for p in paths)
    assert not list(out.glob(".*")), "temporary files left behind"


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


def test_svg_is_valid_xml_with_paths_and_text(plots, result):
    out, _ = plots
    for name in ("fatigue.svg", "posture.svg"):
        root = ET.parse(out / name).getroot()
        assert root.tag == f"{SVG}svg"
        assert len(root.findall(f".//{SVG}path")) > 50, name
        text = " ".join(t.text or "" for t in root.iter(f"{SVG}text"))
        assert result.failing_joint in text, name
    assert "NOT CONVERGED" not in (out / "fatigue.svg").read_text(encoding="utf-8")


def test_svg_renders_in_a_browser(plots, tmp_path):
    out, _ = plots
    img = browser.screenshot((out / "fatigue.svg").as_uri(), tmp_path / "svg.png", size=(1200, 1050), budget_ms=500)
    assert browser.non_blank(img, min_fraction=0.03)


def test_svg_output_is_deterministic(result, tmp_path):
    a, b = plot_posture(result, tmp_path / "a.svg"), plot_posture(result, tmp_path / "b.svg")
    assert a.read_bytes() == b.read_bytes()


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
        msg = str(exc.value)
        assert "\n" not in msg and "allow_failure" in msg and "Maximum_Iterations_Exceeded" in msg
    assert not list(tmp_path.iterdir())


def test_unsuccessful_results_plot_titled_not_converged_when_allowed(failed, tmp_path):
    paths = write_plots(failed, tmp_path / "figs", allow_failure=True)
    assert len(paths) == 5 + len(failed.target_load)
    for name in ("fatigue.svg", "posture.svg"):
        assert "NOT CONVERGED" in (tmp_path / "figs" / name).read_text(encoding="utf-8")


def test_bad_arguments_are_reported(result, tmp_path):
    with pytest.raises(ValueError, match="not a fatigue joint"):
        plot_fatigue_joint(result, "hip", tmp_path / "h.png")
    with pytest.raises(ValueError, match="unsupported figure format"):
        plot_posture(result, tmp_path / "p.jpeg")
    with pytest.raises(ValueError, match="does not exist"):
        plot_posture(result, tmp_path / "missing" / "p.png")
    with pytest.raises(TypeError):
        plot_posture({"q": {}}, tmp_path / "p.png")


def test_posture_geometry_follows_the_urdf_visuals(result):
    geo = _posture_geometry(result)
    assert geo["visuals"].from_urdf
    box = geo["box"]
    wrist = np.array([result.frames["wrist"]["z"], result.frames["wrist"]["y"]])
    np.testing.assert_allclose(box.mean(axis=0), wrist, atol=1e-12)
    sides = sorted(np.hypot(*(box[k] - box[k - 1])) for k in range(4))
    np.testing.assert_allclose(sides, [0.25, 0.25, 0.30, 0.30], atol=1e-12)  # URDF box 0.3 × 0.25 (× 0.3)
    head, radius = geo["head"]
    pelvis = np.array([result.frames["pelvis"]["z"], result.frames["pelvis"]["y"]])
    shoulder = np.array([result.frames["shoulder"]["z"], result.frames["shoulder"]["y"]])
    assert radius == pytest.approx(0.11)
    assert np.hypot(*(head - pelvis)) == pytest.approx(0.691)
    u, v = shoulder - pelvis, head - pelvis
    assert abs(u[0] * v[1] - u[1] * v[0]) < 1e-12  # on the trunk line


def test_infinite_endurance_is_plotted(result, tmp_path):
    held = dataclasses.replace(
        result,
        endurance_time_s=math.inf,
        resimulated_endurance_time_s=math.inf,
        joint_endurance_s={j: math.inf for j in result.joint_endurance_s},
        co_failing_joints=[],
    )
    for fn, name in ((plot_fatigue, "f.png"), (plot_summary, "s.png"), (plot_posture, "p.png")):
        img = browser.load_rgb(fn(held, tmp_path / name))
        assert browser.non_blank(img, min_fraction=0.03)


def test_plot_compartments_of_one_simulation(tmp_path, params):
    from fatigue_posture.fatigue import ThreeCompartmentParams, simulate_constant_load

    sim = simulate_constant_load(0.5, ThreeCompartmentParams.from_parameters("elbow", params), "active", parameters=params)
    traj = sim.dense(400, None, continue_past_failure=False)
    img = browser.load_rgb(plot_compartments(traj, 0.5, sim.endurance_time_s, "elbow", tmp_path / "sim.png"))
    assert img.shape == (*FIGURE_SIZES_PX["fatigue_joint"][::-1], 3) and browser.non_blank(img, 0.03)
    root = ET.parse(plot_compartments(traj, 0.5, sim.endurance_time_s, "elbow", tmp_path / "sim.svg")).getroot()
    assert "endurance 115.73 s" in " ".join(t.text or "" for t in root.iter(f"{SVG}text"))
