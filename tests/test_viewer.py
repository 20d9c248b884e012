"""The 3D viewer in a real browser (headless Chromium): offline page and live meshcat server."""

import base64
import dataclasses
import re
import sys
import urllib.request

import numpy as np
import pytest
import umsgpack

import browser
from fatigue_posture import viewer
from fatigue_posture.viewer import (
    fatigue_fraction_color,
    joint_marker_positions,
    serve,
    static_html,
    write_static_html,
)


@pytest.fixture(scope="module")
def leaning(result):
    """The same result with the trunk leaned 0.6 rad further forward: a visibly different posture."""
    return dataclasses.replace(result, q={**result.q, "spine": result.q["spine"] + 0.6})


@pytest.fixture(scope="module")
def page(result, tmp_path_factory):
    return write_static_html(result, tmp_path_factory.mktemp("viewer") / "scene.html")


@pytest.fixture(scope="module")
def shots(page, leaning, tmp_path_factory):
    """Screenshots of the offline page: early in the animation, at its end, and of another posture."""
    d = tmp_path_factory.mktemp("shots")
    other = write_static_html(leaning, d / "leaning.html")
    return {
        "early": browser.screenshot(page.as_uri(), d / "early.png", budget_ms=300),
        "end": browser.screenshot(page.as_uri(), d / "end.png", budget_ms=12000),
        "leaning": browser.screenshot(other.as_uri(), d / "leaning.png", budget_ms=12000),
        "blank": browser.screenshot("about:blank", d / "blank.png", budget_ms=200),
    }


#: urllib without proxies (the server is on the loopback interface)
_local = urllib.request.build_opener(urllib.request.ProxyHandler({}))


def _commands(html):
    """The msgpack scene commands embedded in an offline page."""
    block = html.split("var fpCommands = [", 1)[1].split("];", 1)[0]
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'"([A-Za-z0-9+/=]+)"', block)]


# ------------------------------------------------------------------ offline page, no browser
def test_static_html_needs_no_network(page):
    html = page.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in html and len(html) > 500_000  # meshcat's viewer script is inlined
    assert not re.search(r"<script[^>]*\bsrc\s*=", html, re.I)
    assert not re.search(r"<link\b", html, re.I)
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", html, re.I)
    assert not re.search(r"""url\(\s*["']?\s*(?:https?:)?//|@import""", html, re.I)
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", html))
    assert urls <= {"http://www.w3.org/1999/xhtml"}, urls  # a namespace string, never fetched


def test_static_html_scene_content(page, result):
    cmds = _commands(page.read_text(encoding="utf-8"))
    paths = {c["path"] for c in cmds if c["type"] == "set_object"}
    root = f"/meshcat/{viewer.ROOT}"
    for name in ("ground", "support", "zmp", "com", "grf/shaft", "grf/head"):
        assert f"{root}/{name}" in paths
    for joint in result.target_load:
        assert f"{root}/markers/{joint}" in paths
    visuals = {p.rsplit("/", 1)[1] for p in paths if "/body/visuals/" in p}
    # Pinocchio names the URDF visuals <link>_<k>: trunk cylinder and head sphere, the box on the wrist link
    assert {"trunk_0", "trunk_1", "upper_arm_0", "forearm_0", "thigh_0", "shank_0", "hind_foot_0", "wrist_0"} <= visuals
    # the animation comes last (its targets exist when it is loaded) and animates every joint's colour
    assert cmds[-1]["type"] == "set_animation"
    tracks = {a["path"]: a["clip"]["tracks"] for a in cmds[-1]["animations"]}
    for joint in result.target_load:
        (color,) = [t for t in tracks[f"{root}/markers/{joint}/<object>"] if t["name"] == ".material.color"]
        first, last = color["keys"][0], color["keys"][-1]
        assert first["time"] == 0 and first["value"] == pytest.approx(fatigue_fraction_color(0.0))
        assert last["time"] == pytest.approx(10.0 * 30)  # 10 s of playback at 30 frames/s
        if joint in result.co_failing_joints:
            assert last["value"] == pytest.approx(fatigue_fraction_color(1.0), abs=1e-3)  # red at failure
        else:
            assert last["value"][1] > 0.5  # still greenish (spine)


def test_fatigue_colours_run_green_to_red():
    g, y, r = (np.array(fatigue_fraction_color(f)) for f in (0.0, 0.5, 1.0))
    assert g[1] > g[0] and r[0] > 0.8 > r[1] and y[0] > 0.9 and y[1] > 0.7
    assert fatigue_fraction_color(2.0) == fatigue_fraction_color(1.0)


def test_joint_markers_are_at_the_joints(result):
    pos = joint_marker_positions(result)
    point = {"spine": "pelvis", "shoulder": "shoulder", "elbow": "elbow", "knee": "knee", "ankle": "ankle"}
    for joint, p in pos.items():
        f = result.frames[point[joint]]
        np.testing.assert_allclose([p[0], p[1], p[2]], [0.0, f["y"], f["z"]], atol=1e-9)


def test_missing_meshcat_is_a_runtime_error_naming_the_install(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)
    with pytest.raises(RuntimeError, match="pip install meshcat"):
        static_html(result)
    with pytest.raises(RuntimeError, match="pip install meshcat"):
        serve(result)


def test_missing_urdf_is_reported(result):
    moved = dataclasses.replace(result, inputs={**result.inputs, "urdf": "/nowhere/other_model.urdf"})
    with pytest.raises(ValueError, match="does not exist"):
        static_html(moved)
    bundled = dataclasses.replace(result, inputs={**result.inputs, "urdf": "/elsewhere/human2d_10dof.urdf"})
    assert "MeshCat.Viewer" in static_html(bundled, animate=False)


# ------------------------------------------------------------------ offline page in Chromium
def test_the_figure_check_rejects_a_blank_page(shots):
    assert shots["blank"].shape == (720, 640, 3)
    assert browser.body_fraction(shots["blank"]) == 0.0
    assert not browser.shows_figure(shots["blank"])
    grey = np.full((720, 640, 3), 247, np.uint8)
    assert not browser.shows_figure(grey)


def test_static_page_shows_the_figure(shots):
    for name in ("early", "end", "leaning"):
        img = shots[name]
        assert img.shape == (720, 640, 3)
        assert browser.shows_figure(img, min_fraction=0.05), (name, browser.body_fraction(img))


def test_a_different_posture_gives_a_different_picture(shots):
    # same posture at another animation time: only the joint spheres (which grow with fatigue) differ
    same = browser.mask_difference(shots["early"], shots["end"])
    other = browser.mask_difference(shots["end"], shots["leaning"])
    assert same < 0.12, same
    assert other > 0.3, other


def _green_pixels(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((g > 120) & (r < 110) & (b < 110)).sum())


def _red_pixels(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((r > 150) & (g < 60) & (b < 60)).sum())


def test_the_animation_turns_the_failing_joints_red(shots):
    early, end = shots["early"], shots["end"]
    # at the start every joint sphere is green; at T only the spine (not failing) is still green
    assert _green_pixels(early) > 3 * _green_pixels(end) > 0
    # at T the four failing joints are red (the ZMP and the ground reaction arrow are red throughout)
    assert _red_pixels(end) > _red_pixels(early) + 2000


# ------------------------------------------------------------------ live server in Chromium
def test_live_viewer_serves_the_figure(result, leaning, shots, tmp_path):
    live, url = serve(result)
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/static/", url) and live.url == url and live.running
        with _local.open(url, timeout=5) as resp:
            assert resp.status == 200 and b"main.min.js" in resp.read()
        first = browser.screenshot(url, tmp_path / "live.png", budget_ms=12000)
        assert browser.shows_figure(first, min_fraction=0.05), browser.body_fraction(first)
        assert browser.mask_difference(first, shots["end"]) < 0.05  # the same picture as the offline page
        live.show(leaning)
        second = browser.screenshot(url, tmp_path / "live_leaning.png", budget_ms=12000)
        assert browser.mask_difference(first, second) > 0.3
        assert browser.mask_difference(second, shots["leaning"]) < 0.05
    finally:
        live.close()
    assert not live.running
    with pytest.raises(OSError):
        _local.open(url, timeout=2)


def test_server_that_exits_is_reported(result, monkeypatch):
    monkeypatch.setattr(viewer, "_server_command", lambda: [sys.executable, "-c", "import sys; sys.exit('port trouble')"])
    with pytest.raises(RuntimeError, match="exited with code 1: port trouble"):
        serve(result)


def test_server_that_hangs_is_stopped(result, monkeypatch):
    started = []

    def command():
        return [sys.executable, "-c", "import time; time.sleep(60)"]

    real_popen = viewer.subprocess.Popen

    def popen(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        started.append(proc)
        return proc

    monkeypatch.setattr(viewer, "_server_command", command)
    monkeypatch.setattr(viewer.subprocess, "Popen", popen)
    with pytest.raises(RuntimeError, match="did not report its URLs within 1 s"):
        serve(result, timeout_s=1.0)
    assert started and started[0].poll() is not None


def test_missing_chromium_fails_naming_the_install(monkeypatch):
    monkeypatch.delenv("FATIGUE_POSTURE_CHROMIUM", raising=False)
    monkeypatch.setattr(browser, "CANDIDATES", ("/nonexistent/chromium", "no-such-chromium-binary"))
    with pytest.raises(pytest.fail.Exception, match="apt-get install chromium"):
        browser.chromium()
