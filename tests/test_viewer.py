"""The 3D viewer in a real browser (headless Chromium): offline page and live meshcat server."""

import base64
import dataclasses
import io
import re
import socket
import stat
import subprocess
import sys
import urllib.parse
import urllib.request

import numpy as np
import pytest
import umsgpack

import browser
from fatigue_posture.errors import InputError
from fatigue_posture.io import file_mode
from fatigue_posture.views import server
from fatigue_posture.views.offline_page import static_html, write_static_html
from fatigue_posture.views.server import LOOPBACK_HOSTS, serve
from fatigue_posture.views.viewer import ROOT, fatigue_fraction_color, joint_marker_positions


@pytest.fixture(scope="module")
def leaning(result):
    """The same result with the trunk leaned 0.6 rad further forward: a visibly different posture."""
    return dataclasses.replace(result, q={**result.q, "spine": result.q["spine"] + 0.6})


@pytest.fixture(scope="module")
def page(result, tmp_path_factory):
    return write_static_html(result, tmp_path_factory.mktemp("viewer") / "scene.html")


@pytest.fixture(scope="module")
def shots(result, leaning, tmp_path_factory):
    """Screenshots of the offline page: early in the animation, at its end, and of another posture."""
    d = tmp_path_factory.mktemp("shots")
    # the animation's clock can run ahead of Chromium's virtual-time budget on a busy machine: "early" is shot
    # in a page playing [0, T] in an hour (still at the start however slow the machine), "end" in one playing
    # it in 1 s and then holding its end
    early = write_static_html(result, d / "early.html", playback_s=3600.0)
    end = write_static_html(result, d / "end.html", playback_s=1.0)
    other = write_static_html(leaning, d / "leaning.html", playback_s=1.0)
    return {
        "early": browser.screenshot(early.as_uri(), d / "early.png", budget_ms=1000),
        "end": browser.screenshot(end.as_uri(), d / "end.png", budget_ms=4000),
        "leaning": browser.screenshot(other.as_uri(), d / "leaning.png", budget_ms=4000),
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
    assert stat.S_IMODE(page.stat().st_mode) == file_mode()  # ordinary permissions, not a temporary file's 0600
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
    root = f"/meshcat/{ROOT}"
    for name in ("ground", "support", "zmp", "com", "grf/shaft", "grf/head"):
        assert f"{root}/{name}" in paths
    assert result.alternatives and f"{root}/alternatives/1" in paths  # the forward-lean optimum beside the body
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
        if joint in result.failing_joints:
            assert last["value"] == pytest.approx(fatigue_fraction_color(1.0), abs=1e-3)  # red at failure
        else:
            assert last["value"][1] > 0.5  # still greenish (spine)


def _png_of(cmd) -> bytes:
    """The PNG texture of a set_object command (a label card)."""
    (image,) = cmd["object"]["images"]
    prefix = "data:image/png;base64,"
    assert image["url"].startswith(prefix)
    return base64.b64decode(image["url"][len(prefix) :])


def test_static_html_labels_and_colour_scale(page, result):
    """Joint-name cards beside the spheres and a colour-scale card: PNG textures, so the live page shows them too."""
    cmds = {c["path"]: c for c in _commands(page.read_text(encoding="utf-8")) if c["type"] == "set_object"}
    root = f"/meshcat/{ROOT}"
    for name in [*result.target_load, "colour_scale"]:
        png = _png_of(cmds[f"{root}/labels/{name}"])
        img = browser.load_rgb(io.BytesIO(png))
        dark = (img.max(axis=-1) < 120).mean()
        assert png.startswith(b"\x89PNG\r\n\x1a\n") and 0.005 < dark < 0.5, (name, dark)  # text on a light card
    scale = browser.load_rgb(io.BytesIO(_png_of(cmds[f"{root}/labels/colour_scale"])))
    r, g, b = (scale[..., k].astype(int) for k in range(3))
    assert ((g > 120) & (r < 110) & (b < 110)).any() and ((r > 150) & (g < 60) & (b < 60)).any()  # green … red


def test_static_html_has_a_legend_of_the_joints(page, result):
    html = page.read_text(encoding="utf-8")
    (table,) = re.findall(r'<table id="fp-legend">.*?</table>', html, re.S)
    rows = re.findall(r"<tr>(.*?)</tr>", table, re.S)[1:]  # after the header
    assert len(rows) == len(result.target_load)
    for row, (joint, tl) in zip(rows, result.target_load.items()):
        assert joint in row and f"{tl:.2f}" in row and "fp-dot" in row
        assert (f"<b>{joint}</b>" in row) == (joint in result.failing_joints)


def _transforms(page) -> dict:
    """Node path → its 4 × 4 transform as the page sets it (meshcat's matrices are column-major)."""
    return {c["path"]: np.array(c["matrix"], float).reshape(4, 4).T
            for c in _commands(page.read_text(encoding="utf-8")) if c["type"] == "set_transform"}


def test_the_box_is_held_level_in_3d(page, result):
    """The box (the wrist link's visual) sits at the wrist without the forearm's rotation, as in the side view and the docs."""
    elbow, wrist = (np.array([result.frames[n]["z"], result.frames[n]["y"]]) for n in ("elbow", "wrist"))
    assert abs(wrist[1] - elbow[1]) > 0.05  # the forearm is not horizontal
    T = _transforms(page)
    body = f"/meshcat/{ROOT}/body/visuals"
    np.testing.assert_allclose(T[f"{body}/wrist_0"][:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T[f"{body}/wrist_0"][:3, 3], [0.0, wrist[1], wrist[0]], atol=1e-9)
    assert not np.allclose(T[f"{body}/forearm_0"][:3, :3], np.eye(3), atol=1e-3)  # the forearm itself turns
    card = T[f"/meshcat/{ROOT}/labels/ankle"][1, 3]
    assert card - 0.04 >= 0.0  # the ankle's label card (0.08 m high) above the ground's top (y = 0)


def test_animated_postures_keep_the_box_level(result):
    """The key frames of another posture (strategies, lifts: PostureTracks) turn the forearm, never the box."""
    from fatigue_posture.views.offline_page import PostureTracks, SceneRecorder, model_and_statics

    model, statics = model_and_statics(None)
    q = np.array([float(result.q.get(n, 0.0)) for n in model.joint_names])
    q[model.joint_names.index("elbow")] += 0.5
    st = statics.evaluate(q, 25.5)
    tracks = {(path, prop): v for path, prop, _, v in PostureTracks(SceneRecorder(), None, result.target_load, st)(q, st)}
    body = f"{ROOT}/body/visuals"
    assert tracks[(f"{body}/wrist_0", "quaternion")] == pytest.approx([0.0, 0.0, 0.0, 1.0])
    assert tracks[(f"{body}/wrist_0", "position")] == pytest.approx([0.0, st.frames["wrist"]["y"], st.frames["wrist"]["z"]])
    assert tracks[(f"{body}/forearm_0", "quaternion")] != pytest.approx([0.0, 0.0, 0.0, 1.0], abs=1e-3)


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


def test_missing_meshcat_is_an_error_naming_the_install(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)
    for call in (lambda: static_html(result), lambda: serve(result)):
        with pytest.raises(InputError, match="pip install meshcat") as exc:
            call()
        assert "\n" not in str(exc.value)


def test_missing_urdf_is_reported(result):
    moved = dataclasses.replace(result, inputs={**result.inputs, "urdf": "/nowhere/other_model.urdf"})
    with pytest.raises(InputError, match="does not exist"):
        static_html(moved)
    bundled = dataclasses.replace(result, inputs={**result.inputs, "urdf": "/elsewhere/human2d_10dof.urdf"})
    assert "MeshCat.Viewer" in static_html(bundled, animate=False)


# ------------------------------------------------------------------ offline page in Chromium
@pytest.mark.slow
def test_the_figure_check_rejects_a_blank_page(shots):
    assert shots["blank"].shape == (720, 640, 3)
    assert browser.body_fraction(shots["blank"]) == 0.0
    assert not browser.shows_figure(shots["blank"])
    grey = np.full((720, 640, 3), 247, np.uint8)
    assert not browser.shows_figure(grey)


@pytest.mark.slow
def test_static_page_shows_the_figure(shots):
    for name in ("early", "end", "leaning"):
        img = shots[name]
        assert img.shape == (720, 640, 3)
        assert browser.shows_figure(img, min_fraction=0.05), (name, browser.body_fraction(img))


@pytest.mark.slow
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


@pytest.mark.slow
def test_the_animation_turns_the_failing_joints_red(shots):
    early, end = shots["early"], shots["end"]
    # at the start every joint sphere is green; at T only the spine (not failing) is still green
    assert _green_pixels(early) > 3 * _green_pixels(end) > 0
    # at T the four failing joints are red (the ZMP and the ground reaction arrow are red throughout)
    assert _red_pixels(end) > _red_pixels(early) + 2000


# ------------------------------------------------------------------ live server in Chromium
@pytest.mark.slow
def test_live_viewer_serves_the_figure(result, leaning, shots, tmp_path):
    live, url = serve(result)
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/static/", url) and live.url == url and live.running
        with _local.open(url, timeout=120) as resp:
            assert resp.status == 200 and b"main.min.js" in resp.read()
        # a live page waits on its WebSocket: slow under load (the suite runs a pip install meanwhile)
        first = browser.screenshot(url, tmp_path / "live.png", budget_ms=12000, timeout_s=90, attempts=3)
        assert browser.shows_figure(first, min_fraction=0.05), browser.body_fraction(first)
        assert browser.mask_difference(first, shots["end"]) < 0.05  # the same picture as the offline page
        live.show(leaning)
        second = browser.screenshot(url, tmp_path / "live_leaning.png", budget_ms=12000, timeout_s=90, attempts=3)
        assert browser.mask_difference(first, second) > 0.3
        assert browser.mask_difference(second, shots["leaning"]) < 0.05
    finally:
        live.close()
    assert not live.running
    with pytest.raises(OSError):
        _local.open(url, timeout=2)


def _non_loopback_ipv4() -> str | None:
    """An IPv4 address of this machine other than loopback (``hostname -I``, else the default route's)."""
    candidates = []
    try:
        out = subprocess.run(["hostname", "-I"], capture_output=True, text=True, timeout=5).stdout
        candidates += out.split()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # no packet is sent: only picks the outgoing interface
            candidates.append(s.getsockname()[0])
    except OSError:
        pass
    for a in candidates:
        try:
            socket.inet_aton(a)
        except OSError:
            continue
        if a.count(".") == 3 and not a.startswith("127.") and a != "0.0.0.0":
            return a
    return None


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=2):
            return True
    except OSError:
        return False


@pytest.mark.slow
def test_live_server_is_not_reachable_from_the_network(result):
    """Default host: the page (and the ZeroMQ socket) listen on loopback only, not on this machine's other address."""
    ip = _non_loopback_ipv4()
    if ip is None:
        pytest.skip("this machine has no non-loopback IPv4 address")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as control:  # the address is reachable from here at all
        control.bind(("0.0.0.0", 0))
        control.listen(1)
        if not _accepts(ip, control.getsockname()[1]):
            pytest.skip(f"{ip} does not accept connections even to a socket bound to every interface")
    assert "127.0.0.1" in LOOPBACK_HOSTS
    live, url = serve(result, animate=False)
    try:
        web_port = urllib.parse.urlsplit(url).port
        zmq_port = urllib.parse.urlsplit(live.visualizer.window.zmq_url).port
        assert _accepts("127.0.0.1", web_port) and _accepts("127.0.0.1", zmq_port)
        assert not _accepts(ip, web_port), f"the viewer page is served on {ip}:{web_port}"
        assert not _accepts(ip, zmq_port), f"the ZeroMQ socket listens on {ip}:{zmq_port}"
    finally:
        live.close()


def test_server_that_exits_is_reported(result, monkeypatch):
    monkeypatch.setattr(server, "_server_command", lambda *a: [sys.executable, "-c", "import sys; sys.exit('port trouble')"])
    with pytest.raises(RuntimeError, match="exited with code 1: port trouble"):
        serve(result)


@pytest.mark.slow
def test_server_that_hangs_is_stopped(result, monkeypatch):
    started = []

    def command(*args):
        return [sys.executable, "-c", "import time; time.sleep(60)"]

    real_popen = server.subprocess.Popen

    def popen(*args, **kwargs):
        proc = real_popen(*args, **kwargs)
        started.append(proc)
        return proc

    monkeypatch.setattr(server, "_server_command", command)
    monkeypatch.setattr(server.subprocess, "Popen", popen)
    with pytest.raises(RuntimeError, match="did not report its URLs within 1 s"):
        serve(result, timeout_s=1.0)
    assert started and started[0].poll() is not None


def test_missing_chromium_fails_naming_the_install(monkeypatch):
    monkeypatch.delenv("FATIGUE_POSTURE_CHROMIUM", raising=False)
    monkeypatch.setattr(browser, "CANDIDATES", ("/nonexistent/chromium", "no-such-chromium-binary"))
    with pytest.raises(pytest.fail.Exception, match="apt-get install chromium"):
        browser.chromium()


# ------------------------------------------------------------------ meshes: only the model's own
_TRIANGLE_STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.05 0 0
vertex 0 0.05 0
endloop
endfacet
endsolid t
"""


def _urdf_with_mesh(tmp_path, filename: str):
    """The bundled URDF copied into tmp_path/model/, with a mesh visual ``filename`` added to the trunk."""
    from fatigue_posture.body.model import default_urdf_path

    model = tmp_path / "model"
    (model / "meshes").mkdir(parents=True, exist_ok=True)
    (model / "meshes" / "tri.stl").write_text(_TRIANGLE_STL)
    (tmp_path / "secret.stl").write_text(_TRIANGLE_STL.replace("solid t", "solid secret"))
    visual = f'<visual name="extra"><geometry><mesh filename="{filename}"/></geometry></visual>'
    urdf = model / "human.urdf"
    urdf.write_text(default_urdf_path().read_text().replace('<link name="trunk">', '<link name="trunk">' + visual, 1))
    return urdf


@pytest.mark.parametrize("filename", ["meshes/tri.stl", "package://meshes/tri.stl", "{model}/meshes/tri.stl"])
def test_the_models_own_meshes_are_embedded(result, tmp_path, filename):
    urdf = _urdf_with_mesh(tmp_path, filename.format(model=tmp_path / "model"))
    html = static_html(result, urdf=urdf, animate=False)
    (mesh,) = [c["object"]["geometries"][0] for c in _commands(html)
               if c["type"] == "set_object" and c["path"].endswith("/visuals/trunk_0")]  # the added visual comes first
    assert mesh["type"] == "_meshfile" and mesh["format"] == "stl" and b"solid t" in mesh["data"].data


@pytest.mark.parametrize("filename", ["{tmp}/secret.stl", "file://{tmp}/secret.stl", "../secret.stl", "meshes/../../secret.stl",
                                      "/dev/zero", "http://example.com/x.stl", "meshes/missing.stl", "meshes/link.stl"])
@pytest.mark.slow
def test_a_mesh_outside_the_model_is_refused(result, tmp_path, filename):
    urdf = _urdf_with_mesh(tmp_path, filename.format(tmp=tmp_path))
    (tmp_path / "model" / "meshes" / "link.stl").symlink_to(tmp_path / "secret.stl")  # inside by name, outside in fact
    for call in (lambda: static_html(result, urdf=urdf, animate=False), lambda: serve(result, urdf=urdf, animate=False)):
        with pytest.raises(InputError) as exc:
            call()
        text = str(exc.value)
        assert "\n" not in text and str(urdf) in text and "link trunk" in text and "only the model's own mesh files" in text, text


# ------------------------------------------------------------------ the server dies with `show`
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _children(pid: int) -> list[int]:
    import glob

    out = []
    for f in glob.glob(f"/proc/{pid}/task/*/children"):
        with open(f) as fh:
            out += [int(p) for p in fh.read().split()]
    return out


def _alive(pid: int) -> bool:
    """Running (a zombie, exited but not yet reaped, is not alive)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture(scope="module")
def result_file(result, tmp_path_factory):
    return result.save(tmp_path_factory.mktemp("show") / "result.json")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 0), ("SIGKILL", -9)])
@pytest.mark.slow
def test_show_stops_its_server_when_it_is_stopped(result_file, sig, code):
    """``fatigue-posture show`` killed by a signal (even kill -9): its meshcat server is gone, by PID and by port."""
    import os
    import signal
    import time

    port = _free_port()
    cli = subprocess.Popen([sys.executable, "-m", "fatigue_posture.cli", "show", str(result_file), "--port", str(port)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bridge = []
    try:
        deadline = time.monotonic() + 90
        line = ""
        while "Meshcat viewer:" not in line and time.monotonic() < deadline and cli.poll() is None:
            line = cli.stdout.readline()
        assert f":{port}/static/" in line, (line, cli.poll())
        bridge = _children(cli.pid)
        assert len(bridge) == 1 and _alive(bridge[0]) and _accepts("127.0.0.1", port)
        os.kill(cli.pid, getattr(signal, sig))
        assert cli.wait(timeout=120) == code
        deadline = time.monotonic() + 10
        # a dying multi-threaded process shows its leader as a zombie before the kernel has closed every socket
        while (_alive(bridge[0]) or _accepts("127.0.0.1", port)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(bridge[0]), f"the meshcat server {bridge[0]} outlived `show` ({sig})"
        assert not _accepts("127.0.0.1", port)
        if sig != "SIGKILL":
            err = [ln for ln in cli.stderr.read().splitlines() if ln.startswith("fatigue-posture:")]
            assert len(err) <= 1, err
    finally:
        for pid in [cli.pid, *bridge]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        cli.wait(timeout=120)


@pytest.mark.slow
def test_the_bridge_exits_when_its_parent_pipe_closes(tmp_path):
    """meshcat_bridge --watch-stdin: end-of-file on stdin (the parent gone) ends it at once."""
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-u", "-m", "fatigue_posture.views.meshcat_bridge", "--watch-stdin", "--port", str(port)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout.readline().startswith("zmq_url=") and _accepts("127.0.0.1", port)
        proc.stdin.close()
        assert proc.wait(timeout=120) == 0
        assert not _accepts("127.0.0.1", port)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=120)
