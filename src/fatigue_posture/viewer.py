"""3D viewer of a solve result: a Meshcat scene, as an offline HTML page or served live.

The scene shows the body of the result's URDF (Pinocchio's
``MeshcatVisualizer``, the URDF's own visuals, including the box on the
``wrist`` link) in the result's posture, the ground, the foot support
segment ``[heel, toe]`` (blue), the ZMP (red sphere) with the ground
reaction arrow (red, 0.25 m per kN, pointing up to the ZMP from below the
ground), the combined centre of mass (black sphere, with a plumb line down
to the ground) and one sphere per fatigue joint.

**Fatigue colours.** A joint sphere is coloured by its fatigue fraction
``f = M_F / (1 − TL)``: green at ``f = 0`` (fresh), yellow at 0.5, red at
``f = 1``, which is exactly the joint's failure point (``RC = 1 − M_F``
falls to ``TL``). The sphere also grows from 1× to 1.5× with ``f``, so the
progression reads without colour vision.

**Animation.** A meshcat animation (three.js keyframe tracks, played once
on load, then held at the last frame) runs the exact 3CC histories of
:func:`fatigue_posture.solve.fatigue_histories` over ``[0, T]``: the
``.material.color`` track of each sphere's mesh and the ``.scale`` track of
its node. ``[0, T]`` is compressed into ``playback_s`` seconds (default
10 s; ``None`` plays in real time); the meshcat control panel
(*Animations → default*) has play / pause / reset, a time scrubber and a
``timeScale`` slider. Without playing, the spheres show the state at
``T`` (the failing joint red). The offline page adds a caption with the
result and a clock of the simulated time.

**Frames.** The URDF is y-up, z-forward, x-lateral; the scene is put
under one node, ``/meshcat/fatigue_posture``, whose transform maps URDF
y (up) to meshcat Z, URDF z (forward) to meshcat X and URDF x (lateral) to
meshcat Y, centred on the figure. The camera (perspective, 22° field of
view, nearly orthographic) looks along the lateral axis x at the sagittal
plane, subject facing right. The fatigue spheres sit 0.14 m in front of the
sagittal plane (towards the camera) so the trunk and limbs cannot hide them.

Two ways to look at it:

* :func:`static_html` / :func:`write_static_html`: one self-contained HTML
  file (meshcat's JavaScript inlined, the scene as embedded msgpack
  commands, no network access; opens from ``file://``). Building it needs
  no server.
* :func:`serve`: starts meshcat's own local server (a ``python -m
  meshcat.servers.zmqserver`` subprocess: ZeroMQ for commands, HTTP on
  ``http://127.0.0.1:PORT/static/``), sends the scene and returns a
  :class:`LiveViewer` and the URL. Call :meth:`LiveViewer.close` (or use it
  as a context manager) to stop the server; it is also stopped at
  interpreter exit.

Nothing is downloaded at run time.
"""

from __future__ import annotations

import atexit
import base64
import html as _html
import math
import os
import queue
import subprocess
import sys
import threading
import time
import webbrowser
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .results import SolveResult, atomic_write_text

__all__ = [
    "MESHCAT_INSTALL_HINT",
    "SceneInfo",
    "LiveViewer",
    "MeshcatServerError",
    "build_scene",
    "static_html",
    "write_static_html",
    "serve",
    "fatigue_fraction_color",
    "joint_marker_positions",
    "result_urdf_path",
]

MESHCAT_INSTALL_HINT = "pip install meshcat (it brings pyzmq, u-msgpack-python and tornado)"

#: Scene node under which everything is drawn (meshcat paths are "/meshcat/...").
ROOT = "fatigue_posture"
#: URDF (x lateral, y up, z forward) → meshcat world (Z up): columns are the images of x, y, z.
URDF_TO_MESHCAT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Lateral offset of the fatigue spheres towards the camera (URDF −x), m.
MARKER_OFFSET_M = 0.14
MARKER_RADIUS_M = 0.045
#: Ground reaction arrow length per newton, m/N.
GRF_SCALE_M_PER_N = 0.25 / 1000.0
CAMERA_FOV_DEG = 22.0
#: Vertical extent the camera frames, m (the body is about 1.8 m tall).
FRAMED_HEIGHT_M = 2.35
BACKGROUND_RGB = (0.97, 0.97, 0.97)

_GREEN = np.array([0.10, 0.70, 0.20])
_YELLOW = np.array([0.98, 0.80, 0.05])
_RED = np.array([0.85, 0.05, 0.05])


def _require_meshcat():
    """Import meshcat and its transport; RuntimeError naming the install step if missing."""
    import warnings

    try:
        with warnings.catch_warnings():
            # meshcat's server module imports zmq.eventloop.ioloop, deprecated since pyzmq 17
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # noqa: F401
            import meshcat.animation  # noqa: F401
            import meshcat.geometry  # noqa: F401
            import meshcat.servers.tree  # noqa: F401
            import meshcat.visualizer  # noqa: F401
            import umsgpack  # noqa: F401
            import zmq  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError(f"the 3D viewer needs meshcat and pyzmq ({exc}); install them with: {MESHCAT_INSTALL_HINT}") from None
    import meshcat

    return meshcat


def fatigue_fraction_color(f: float) -> list[float]:
    """RGB in [0, 1] of a fatigue fraction ``f = M_F/(1 − TL)``: green 0, yellow 0.5, red ≥ 1."""
    f = float(np.clip(f, 0.0, 1.0))
    c = _GREEN + (_YELLOW - _GREEN) * (2 * f) if f <= 0.5 else _YELLOW + (_RED - _YELLOW) * (2 * f - 1)
    return [float(v) for v in c]


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * float(np.clip(v, 0, 1)))) for v in rgb[:3])
    return (r << 16) | (g << 8) | b


def result_urdf_path(result: SolveResult, urdf: str | Path | None = None) -> Path:
    """The URDF of a result: ``urdf`` if given, else ``result.inputs["urdf"]``.

    A result written on another machine names a path that may not exist
    here; if its file name is the bundled model's, the bundled model is used.
    """
    from .model import default_urdf_path

    if urdf is not None:
        path = Path(urdf)
        if not path.is_file():
            raise ValueError(f"URDF not found: {path}")
        return path
    stored = result.inputs.get("urdf") if isinstance(result.inputs, dict) else None
    if stored and Path(stored).is_file():
        return Path(stored)
    bundled = default_urdf_path()
    if not stored or Path(stored).name == bundled.name:
        return bundled
    raise ValueError(f"the result's URDF {stored} does not exist; pass the model with urdf=PATH (CLI: --urdf PATH)")


def _pin_models(urdf_path: Path):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf_path))
    visual = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(urdf_path.parent)])
    return model, visual


def _pin_configuration(pin_model, result: SolveResult) -> np.ndarray:
    """Pinocchio ``q`` from the result's joint-name → value map (missing joints at 0)."""
    import pinocchio as pin

    q = pin.neutral(pin_model)
    for jid in range(1, pin_model.njoints):
        name = pin_model.names[jid]
        joint = pin_model.joints[jid]
        if name in result.q:
            if joint.nq != 1:
                raise ValueError(f"joint {name} has {joint.nq} coordinates; only 1-DOF joints are supported")
            q[joint.idx_q] = float(result.q[name])
    return q


def joint_marker_positions(result: SolveResult, urdf: str | Path | None = None) -> dict[str, np.ndarray]:
    """Fatigue joint → its origin in URDF coordinates (x, y, z), m, at the result's posture."""
    import pinocchio as pin

    pin_model, _ = _pin_models(result_urdf_path(result, urdf))
    data = pin_model.createData()
    pin.forwardKinematics(pin_model, data, _pin_configuration(pin_model, result))
    out = {}
    for joint in result.target_load:
        if not pin_model.existJointName(joint):
            raise ValueError(f"fatigue joint {joint} is not a joint of the URDF")
        out[joint] = np.array(data.oMi[pin_model.getJointId(joint)].translation)
    return out


# ------------------------------------------------------------------ scene recording
class _SceneRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the scene tree like meshcat's server.

    ``send`` packs each command with msgpack exactly as the ZeroMQ transport
    does and stores it in a tree with the server's semantics (an object
    replaces the node's object and clears its properties; properties
    accumulate; the last transform and animation win). :meth:`commands`
    walks the tree in the server's order, so the offline page replays what
    a browser connected to the server would receive.
    """

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command):
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise ValueError(f"meshcat command {kind} cannot be recorded")

    def commands(self) -> list[bytes]:
        from meshcat.servers.tree import walk

        out = []
        animations = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations  # animations last: their targets must exist

    def get_image(self):  # pragma: no cover - pinocchio only checks the attribute exists
        raise RuntimeError("an offline scene has no browser to capture an image from")


@dataclass
class SceneInfo:
    """What :func:`build_scene` drew (URDF coordinates x, y, z in m unless noted)."""

    urdf: Path
    markers: dict[str, list[float]]
    center: list[float]
    endurance_time_s: float
    animated: bool
    playback_s: float | None
    final_fraction: dict[str, float] = field(default_factory=dict)


def _scene_transform(center: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = URDF_TO_MESHCAT
    T[:3, 3] = -URDF_TO_MESHCAT @ center
    return T


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _y_cylinder(node, length, radius, material, center):
    """A cylinder along URDF y (meshcat's cylinder axis is its local y, which is URDF y here)."""
    import meshcat.geometry as mg

    node.set_object(mg.Cylinder(length, radius), material)
    node.set_transform(_translation(center))


def _fractions(result: SolveResult, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Sample times on [0, T] and each fatigue joint's fraction M_F/(1 − TL) there."""
    from .solve import fatigue_histories

    T = float(result.endurance_time_s)
    hist = fatigue_histories(result, n=max(n, 2))
    t = np.linspace(0.0, T, n)
    out = {}
    for joint, tl in result.target_load.items():
        tr = hist[joint]
        mf = np.interp(t, np.asarray(tr.t, float), np.asarray(tr.MF, float))
        out[joint] = mf / max(1.0 - float(tl), 1e-12)
    return t, out


def build_scene(
    vis,
    result: SolveResult,
    *,
    urdf: str | Path | None = None,
    animate: bool = True,
    playback_s: float | None = 10.0,
    keyframes: int = 121,
) -> SceneInfo:
    """Draw ``result`` into the meshcat visualizer ``vis`` (live or recording).

    Args:
        vis: a ``meshcat.Visualizer``.
        result: the solve result (posture, ZMP, COM, fatigue).
        urdf: override the result's URDF (see :func:`result_urdf_path`).
        animate: add the fatigue animation over ``[0, T]`` (needs a finite T > 0).
        playback_s: wall-clock length of the animation, s; None = real time.
        keyframes: samples of the histories in the animation.
    """
    _require_meshcat()
    import meshcat.animation as ma
    import meshcat.geometry as mg
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    urdf_path = result_urdf_path(result, urdf)
    pin_model, visual_model = _pin_models(urdf_path)
    q = _pin_configuration(pin_model, result)
    data = pin_model.createData()
    pin.forwardKinematics(pin_model, data, q)

    fr = result.frames
    ys = [p["y"] for p in fr.values()] + [0.0]
    zs = [p["z"] for p in fr.values()]
    head_top = max(ys) + 0.3  # the head sphere sits above the shoulder point
    center = np.array([0.0, 0.5 * (min(ys) + head_top) - 0.08, 0.5 * (min(zs) + max(zs))])

    # meshcat defaults that do not belong in a sagittal picture
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", list(BACKGROUND_RGB))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND_RGB))
    distance = 0.5 * FRAMED_HEIGHT_M / math.tan(math.radians(CAMERA_FOV_DEG / 2))
    cam = vis["/Cameras/default/rotated/<object>"]
    cam.set_property("fov", CAMERA_FOV_DEG)
    cam.set_property("near", 0.1)
    cam.set_property("far", 50.0)
    # the camera node is rotated (three.js y up → meshcat Z up): (0, 0, d) there is meshcat −Y, i.e.
    # URDF −x; it looks along +x at the scene centre, which the root transform puts at the origin
    cam.set_property("position", [0.0, 0.0, distance])

    root = vis[ROOT]
    root.set_transform(_scene_transform(center))

    viz = MeshcatVisualizer(pin_model, None, visual_model)
    with _quiet_warnings():
        viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=f"{ROOT}/body")
    viz.display(q)

    phong = mg.MeshPhongMaterial
    lambert = mg.MeshLambertMaterial
    # ground: a thin grey slab with its top at y = 0
    zmin, zmax = min(zs) - 0.45, max(zs) + 0.45
    ground = root["ground"]
    ground.set_object(mg.Box([0.2, 0.02, zmax - zmin]), lambert(color=0x9A9A9A))
    ground.set_transform(_translation([0.0, -0.01, 0.5 * (zmin + zmax)]))

    task = result.inputs.get("task", {}) if isinstance(result.inputs, dict) else {}
    support = task.get("support") or [fr["heel"]["z"], fr["toe"]["z"]]
    s0, s1 = float(support[0]), float(support[1])
    seg = root["support"]
    seg.set_object(mg.Box([0.24, 0.03, s1 - s0]), lambert(color=0x1F5FD0))
    seg.set_transform(_translation([0.0, -0.012, 0.5 * (s0 + s1)]))

    front = -0.25  # in front of the ground slab, the support strip and the joint spheres
    zmp = float(result.zmp_z_m)
    root["zmp"].set_object(mg.Sphere(0.03), phong(color=0xD01010))
    root["zmp"].set_transform(_translation([front, 0.0, zmp]))
    fy = float(result.ground_reaction.get("fy", 0.0))
    L = abs(fy) * GRF_SCALE_M_PER_N
    if L > 0.02:
        head = min(0.08, 0.4 * L)
        grf_mat = phong(color=0xD01010)
        _y_cylinder(root["grf/shaft"], L - head, 0.01, grf_mat, [front, -L + 0.5 * (L - head), zmp])
        # meshcat's cylinder takes (height, radius, radiusTop, radiusBottom): a cone pointing up
        root["grf/head"].set_object(mg.Cylinder(head, 0.03, radiusTop=0.0, radiusBottom=0.03), grf_mat)
        root["grf/head"].set_transform(_translation([front, -0.5 * head, zmp]))
    com = result.com
    root["com"].set_object(mg.Sphere(0.035), phong(color=0x111111))
    root["com"].set_transform(_translation([MARKER_OFFSET_M * -1.0, com["y"], com["z"]]))
    _y_cylinder(root["com_line"], com["y"], 0.004, phong(color=0x333333), [-MARKER_OFFSET_M, 0.5 * com["y"], com["z"]])

    markers = {}
    for joint in result.target_load:
        if not pin_model.existJointName(joint):
            raise ValueError(f"fatigue joint {joint} is not a joint of {urdf_path}")
        p = np.array(data.oMi[pin_model.getJointId(joint)].translation)
        p[0] -= MARKER_OFFSET_M
        markers[joint] = p.tolist()

    T = float(result.endurance_time_s)
    finite_T = math.isfinite(T) and T > 0
    can_animate = animate and finite_T
    if finite_T:
        t, frac = _fractions(result, max(int(keyframes), 2) if can_animate else 2)
        fractions = {j: float(v[-1]) for j, v in frac.items()}
    else:  # held forever: nothing to animate, every joint shown fresh
        fractions = {j: 0.0 for j in markers}
    for joint, p in markers.items():
        f_end = fractions[joint]
        # meshcat puts the mesh at <node>/<object>: colour tracks bind there, scale tracks on <node>
        node = root["markers"][joint]
        node.set_object(mg.Sphere(MARKER_RADIUS_M), phong(color=_rgb_int(fatigue_fraction_color(f_end))))
        s = 1.0 + 0.5 * min(f_end, 1.0)
        node.set_transform(_translation(p) @ np.diag([s, s, s, 1.0]))

    if can_animate:
        fps = 30
        span = T if playback_s is None else float(playback_s)
        anim = ma.Animation(default_framerate=fps)
        for k, tk in enumerate(t):
            frame = tk / T * span * fps
            with anim.at_frame(vis, frame) as f:
                for joint in markers:
                    fk = float(frac[joint][k])
                    node = f[ROOT]["markers"][joint]
                    node["<object>"].set_property("material.color", "color", fatigue_fraction_color(fk))
                    s = 1.0 + 0.5 * min(fk, 1.0)
                    node.set_property("scale", "vector3", [s, s, s])
        vis.window.send(_SetAnimationLast(anim, play=True, repetitions=1))

    return SceneInfo(
        urdf=urdf_path,
        markers=markers,
        center=center.tolist(),
        endurance_time_s=T,
        animated=can_animate,
        playback_s=playback_s,
        final_fraction=fractions,
    )


#: Scene-tree node where the animation is stored. meshcat's server keeps a set_animation at the
#: tree node named by the command's path and replays the tree to a newly connected browser in
#: walk order; meshcat's own SetAnimation uses the root, so the animation would arrive before
#: the spheres exist and bind to placeholders. A top-level node created after the scene is
#: walked last.
ANIMATION_NODE = "/fatigue_posture_animation"


def _SetAnimationLast(animation, play=True, repetitions=1):
    from meshcat.commands import SetAnimation

    class _Cmd(SetAnimation):
        def lower(self):
            data = super().lower()
            data["path"] = ANIMATION_NODE
            return data

    return _Cmd(animation, play=play, repetitions=repetitions)


class _quiet_warnings:
    """Pinocchio warns when a meshcat window lacks get_image (the offline recorder)."""

    def __enter__(self):
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", UserWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


# ------------------------------------------------------------------ offline page
def _caption(result: SolveResult, info: SceneInfo) -> str:
    co = [j for j in result.co_failing_joints if j != result.failing_joint]
    together = f" (together with {', '.join(co)})" if co else ""
    status = "" if result.success else " — NOT CONVERGED"
    T = result.endurance_time_s
    T_txt = f"{T:.2f} s" if math.isfinite(T) else "∞"
    box = result.inputs.get("task", {}).get("box_mass") if isinstance(result.inputs, dict) else None
    box_txt = f"box {box:g} kg, " if isinstance(box, (int, float)) else ""
    return (
        f"{box_txt}endurance T = {T_txt}; {result.failing_joint} fails first{together}{status}. "
        "Joint spheres: fatigue M<sub>F</sub>/(1&minus;TL), green 0 &rarr; red at failure. "
        "Red: ZMP and ground reaction; blue: foot support; black: centre of mass."
    )


def static_html(
    result: SolveResult,
    *,
    urdf: str | Path | None = None,
    animate: bool = True,
    playback_s: float | None = 10.0,
    caption: bool = True,
) -> str:
    """A self-contained HTML page of the result's scene (no network needed; opens from file://).

    meshcat's viewer JavaScript is inlined and the scene is embedded as the
    msgpack commands a live server would send, decoded synchronously in
    order. ``caption`` adds a one-line summary and a clock of the simulated
    time during the animation.
    """
    _require_meshcat()
    import meshcat
    import meshcat.visualizer as mv

    rec = _SceneRecorder()
    vis = mv.Visualizer(window=rec)
    info = build_scene(vis, result, urdf=urdf, animate=animate, playback_s=playback_s)
    js_path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        js = js_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RuntimeError(f"meshcat's viewer script {js_path} is missing ({exc}); reinstall: {MESHCAT_INSTALL_HINT}") from None
    js = js.replace("</script", "<\\/script")
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in rec.commands())
    T = info.endurance_time_s
    scale = (T / info.playback_s) if (info.animated and info.playback_s) else 1.0
    cap = ""
    clock = ""
    if caption:
        cap = f'<div id="fp-caption">{_caption(result, info)} <span id="fp-clock"></span></div>'
        if info.animated:
            clock = (
                "var clk = document.getElementById('fp-clock');\n"
                "function fpTick() {\n"
                f"  clk.textContent = 'Simulated time t = ' + (viewer.animator.time * {scale!r}).toFixed(1) + ' s';\n"
                "  requestAnimationFrame(fpTick);\n"
                "}\n"
                "fpTick();\n"
            )
    title = _html.escape(f"fatigue-posture: {result.formulation} result, T = {T:.2f} s" if math.isfinite(T) else "fatigue-posture result")
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#fp-caption {{ position: absolute; left: 8px; top: 8px; right: 260px; font-size: 13px; color: #222;
  background: rgba(255,255,255,0.8); padding: 4px 8px; border-radius: 4px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{cap}
<script>
{js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var fpCommands = [
{cmds}
];
fpCommands.forEach(function (b64) {{
  var s = atob(b64), a = new Uint8Array(s.length);
  for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
  viewer.handle_command_bytearray(a);
}});
{clock}</script>
</body>
</html>
"""


def write_static_html(result: SolveResult, path: str | Path, **kwargs) -> Path:
    """Write :func:`static_html` to ``path`` (atomically) and return the path."""
    path = Path(path)
    if not path.parent.is_dir():  # checked before the (slow) page is built
        raise ValueError(f"cannot write {path}: directory {path.parent} does not exist")
    return atomic_write_text(path, static_html(result, **kwargs))


# ------------------------------------------------------------------ live server
class MeshcatServerError(RuntimeError):
    """The meshcat server could not be started or stopped answering."""


def _server_command() -> list[str]:
    """meshcat's server, in this interpreter (``-u``: unbuffered, so its URLs arrive at once)."""
    return [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"]


def _start_server(timeout_s: float) -> tuple[subprocess.Popen, str, str]:
    """Start ``python -m meshcat.servers.zmqserver``; return (process, zmq_url, web_url).

    Unlike meshcat's own helper this waits at most ``timeout_s``, keeps
    draining the server's stdout/stderr (a full pipe would block the
    server) and reports the server's output if it exits early.
    """
    import meshcat

    env = dict(os.environ)
    pkg_parent = str(Path(meshcat.__file__).resolve().parents[1])
    env["PYTHONPATH"] = pkg_parent + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(
        _server_command(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
    )
    lines: queue.Queue = queue.Queue()
    err_tail: list[str] = []

    def pump(stream, sink):
        for raw in iter(stream.readline, b""):
            sink(raw.decode("utf-8", "replace").rstrip())
        stream.close()

    def keep_tail(line):
        err_tail.append(line)
        del err_tail[:-20]

    threading.Thread(target=pump, args=(proc.stdout, lines.put), daemon=True).start()
    threading.Thread(target=pump, args=(proc.stderr, keep_tail), daemon=True).start()
    zmq_url = web_url = None
    deadline = time.monotonic() + timeout_s
    while (zmq_url is None or web_url is None) and time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.1)
        except queue.Empty:
            if proc.poll() is not None:
                time.sleep(0.2)  # let the stderr pump catch up
                _stop_process(proc)
                raise MeshcatServerError(
                    f"the meshcat server exited with code {proc.returncode}: " + " | ".join(err_tail[-5:])
                ) from None
            continue
        if line.startswith("zmq_url="):
            zmq_url = line.split("=", 1)[1]
        elif line.startswith("web_url="):
            web_url = line.split("=", 1)[1]
    if zmq_url is None or web_url is None:
        _stop_process(proc)
        raise MeshcatServerError(f"the meshcat server did not report its URLs within {timeout_s:g} s: " + " | ".join(err_tail[-5:]))
    _LIVE_SERVERS.add(proc)
    return proc, zmq_url, web_url


_LIVE_SERVERS: set = set()


@atexit.register
def _stop_live_servers() -> None:
    for proc in list(_LIVE_SERVERS):
        _stop_process(proc)


def _stop_process(proc: subprocess.Popen) -> None:
    _LIVE_SERVERS.discard(proc)
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _window_class():
    import meshcat.visualizer as mv
    import zmq

    class _Window(mv.ViewerWindow):
        """meshcat's ViewerWindow on a running server, with send/receive timeouts."""

        def __init__(self, zmq_url, web_url, proc, timeout_ms):
            self.server_proc = proc
            self.zmq_url = zmq_url
            self.web_url = web_url
            self.timeout_ms = timeout_ms
            self.connect_zmq()

        def connect_zmq(self):
            self.zmq_socket = self.context.socket(zmq.REQ)
            self.zmq_socket.setsockopt(zmq.LINGER, 0)
            self.zmq_socket.setsockopt(zmq.RCVTIMEO, self.timeout_ms)
            self.zmq_socket.setsockopt(zmq.SNDTIMEO, self.timeout_ms)
            self.zmq_socket.connect(self.zmq_url)

        def send(self, command):
            try:
                return super().send(command)
            except zmq.error.Again:
                raise MeshcatServerError(
                    f"the meshcat server at {self.zmq_url} did not answer within {self.timeout_ms / 1000:g} s"
                ) from None

        def close(self):
            self.zmq_socket.close(0)

    return _Window


class LiveViewer:
    """A running meshcat server showing a result. ``close()`` stops the server.

    Attributes:
        url: the page to open, ``http://127.0.0.1:PORT/static/``.
        visualizer: the ``meshcat.Visualizer`` connected to the server (draw more with it).
        info: what was drawn (:class:`SceneInfo`).
        process: the server subprocess.
    """

    def __init__(self, visualizer, process: subprocess.Popen, url: str, info: SceneInfo):
        self.visualizer = visualizer
        self.process = process
        self.url = url
        self.info = info

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def show(self, result: SolveResult, **kwargs) -> SceneInfo:
        """Replace the scene with another result."""
        self.visualizer[ANIMATION_NODE].delete()
        self.visualizer[ROOT].delete()
        self.info = build_scene(self.visualizer, result, **kwargs)
        return self.info

    def close(self) -> None:
        try:
            self.visualizer.window.close()
        except Exception:  # noqa: BLE001 - closing is best effort
            pass
        _stop_process(self.process)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<LiveViewer {self.url} {'running' if self.running else 'stopped'}>"


def serve(
    result: SolveResult,
    open_browser: bool = False,
    *,
    urdf: str | Path | None = None,
    animate: bool = True,
    playback_s: float | None = 10.0,
    timeout_s: float = 20.0,
) -> tuple[LiveViewer, str]:
    """Start meshcat's local server, draw ``result`` and return ``(viewer, url)``.

    The server runs until ``viewer.close()`` (or interpreter exit). The URL
    is ``http://127.0.0.1:PORT/static/`` (meshcat picks the first free port
    from 7000). ``open_browser`` opens it with :mod:`webbrowser`.

    Raises:
        RuntimeError: meshcat/pyzmq missing (names the install step), or the
            server did not start within ``timeout_s`` (:class:`MeshcatServerError`).
    """
    _require_meshcat()
    import meshcat.visualizer as mv

    proc, zmq_url, web_url = _start_server(timeout_s)
    try:
        window = _window_class()(zmq_url, web_url, proc, int(timeout_s * 1000))
        vis = mv.Visualizer(window=window)
        info = build_scene(vis, result, urdf=urdf, animate=animate, playback_s=playback_s)
    except BaseException:
        _stop_process(proc)
        raise
    viewer = LiveViewer(vis, proc, web_url, info)
    if open_browser:
        webbrowser.open(web_url, new=2)
    return viewer, web_url
