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
:func:`fatigue_posture.results.fatigue_histories` over ``[0, T]``: the
``.material.color`` track of each sphere's mesh and the ``.scale`` track of
its node. ``[0, T]`` is compressed into ``playback_s`` seconds (default
10 s; ``None`` plays in real time); the meshcat control panel
(*Animations → default*) has play / pause / reset, a time scrubber and a
``timeScale`` slider. Without playing, the spheres show the state at
``T`` (the failing joint red). The offline page adds a caption with the
result and a clock of the simulated time.

**Labels.** Each fatigue joint's sphere has its name beside it (and its
target load), and a colour scale green → yellow → red with its meaning sits
below the figure: text rendered into small PNG textures, so the live page
(meshcat's own) shows them as well as the offline one. The offline page adds
an HTML legend of the joints (name, TL, endurance, colour at T).

**Frames.** The URDF is y-up, z-forward, x-lateral; the scene is put
under one node, ``/meshcat/fatigue_posture``, whose transform maps URDF
y (up) to meshcat Z, URDF z (forward) to meshcat X and URDF x (lateral) to
meshcat Y, centred on the figure. The camera (perspective, 22° field of
view, nearly orthographic) looks along the lateral axis x at the sagittal
plane, subject facing right. The fatigue spheres sit 0.14 m in front of the
sagittal plane (towards the camera) so the trunk and limbs cannot hide them.

Two ways to look at it:

* :func:`fatigue_posture.views.offline_page.static_html` / ``write_static_html``: one self-contained HTML
  file (meshcat's JavaScript inlined, the scene as embedded msgpack
  commands, no network access; opens from ``file://``). Building it needs
  no server.
* :func:`fatigue_posture.views.server.serve`: meshcat's local server in a
  subprocess, bound to loopback by default, showing the same scene.

Nothing is downloaded at run time.

**Meshes: only the model's own** (:func:`~.scene.check_meshes`): a mesh
outside the URDF's directory is refused with one line, never embedded.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..results import SolveResult, fatigue_histories
from .scene import result_urdf_path, scene_of

__all__ = [
    "MESHCAT_INSTALL_HINT",
    "SceneInfo",
    "build_scene",
    "fatigue_fraction_color",
    "joint_marker_positions",
    "require_meshcat",
    "ROOT",
    "ANIMATION_NODE",
    "animation_last",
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
#: lateral offset (m, URDF x) of the alternatives' stick figures: behind the body as seen from the side
ALT_OFFSET_M = 0.3
CAMERA_FOV_DEG = 22.0
#: Vertical extent the camera frames, m (the body is about 1.8 m tall).
FRAMED_HEIGHT_M = 2.35
BACKGROUND_RGB = (0.97, 0.97, 0.97)

_GREEN = np.array([0.10, 0.70, 0.20])
_YELLOW = np.array([0.98, 0.80, 0.05])
_RED = np.array([0.85, 0.05, 0.05])


def require_meshcat():
    """Import meshcat and its transport; InputError naming the install step if missing."""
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
        raise InputError(f"the 3D viewer needs meshcat and pyzmq ({exc}); install them with: {MESHCAT_INSTALL_HINT}") from None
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


def _pin_models(urdf_path: Path):
    import pinocchio as pin
    from ..body.model import build_pinocchio_model, captured_native_stderr
    from .scene import check_meshes, mesh_inside_model

    check_meshes(urdf_path)  # before Pinocchio reads any mesh
    model = build_pinocchio_model(urdf_path)
    error = None
    with captured_native_stderr() as lines:
        try:
            visual = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(urdf_path.parent)])
        except (ValueError, RuntimeError, OSError) as exc:
            error = exc
    if error is not None:
        why = next((ln for ln in lines if ln), None) or (str(error).strip().splitlines() or [type(error).__name__])[0]
        raise InputError(f"URDF {urdf_path}: its visual geometry cannot be loaded: {why}")
    for obj in visual.geometryObjects:  # what Pinocchio resolved (package search paths included)
        if not mesh_inside_model(obj.meshPath, urdf_path):
            raise InputError(f"URDF {urdf_path}: the mesh {obj.meshPath} of {obj.name} is not a file under {urdf_path.resolve().parent}")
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
                raise InputError(f"joint {name} has {joint.nq} coordinates; only 1-DOF joints are supported")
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
            raise InputError(f"fatigue joint {joint} is not a joint of the URDF")
        out[joint] = np.array(data.oMi[pin_model.getJointId(joint)].translation)
    return out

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
    labels: bool = True,
) -> SceneInfo:
    """Draw ``result`` into the meshcat visualizer ``vis`` (live or recording).

    Args:
        vis: a ``meshcat.Visualizer``.
        result: the solve result (posture, ZMP, COM, fatigue).
        urdf: override the result's URDF (see :func:`result_urdf_path`).
        animate: add the fatigue animation over ``[0, T]`` (needs a finite T > 0).
        playback_s: wall-clock length of the animation, s; None = real time.
        keyframes: samples of the histories in the animation.
        labels: draw the joint names and the colour scale (module docstring).
    """
    require_meshcat()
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

    sc = scene_of(result)
    s0, s1 = sc.support
    seg = root["support"]
    seg.set_object(mg.Box([0.24, 0.03, s1 - s0]), lambert(color=0x1F5FD0))
    seg.set_transform(_translation([0.0, -0.012, 0.5 * (s0 + s1)]))

    front = -0.25  # in front of the ground slab, the support strip and the joint spheres
    zmp = sc.zmp_z
    root["zmp"].set_object(mg.Sphere(0.03), phong(color=0xD01010))
    root["zmp"].set_transform(_translation([front, 0.0, zmp]))
    L = abs(sc.ground_force_y) * GRF_SCALE_M_PER_N
    if L > 0.02:
        head = min(0.08, 0.4 * L)
        grf_mat = phong(color=0xD01010)
        _y_cylinder(root["grf/shaft"], L - head, 0.01, grf_mat, [front, -L + 0.5 * (L - head), zmp])
        # meshcat's cylinder takes (height, radius, radiusTop, radiusBottom): a cone pointing up
        root["grf/head"].set_object(mg.Cylinder(head, 0.03, radiusTop=0.0, radiusBottom=0.03), grf_mat)
        root["grf/head"].set_transform(_translation([front, -0.5 * head, zmp]))
    com_z, com_y = sc.com
    root["com"].set_object(mg.Sphere(0.035), phong(color=0x111111))
    root["com"].set_transform(_translation([MARKER_OFFSET_M * -1.0, com_y, com_z]))
    _y_cylinder(root["com_line"], com_y, 0.004, phong(color=0x333333), [-MARKER_OFFSET_M, 0.5 * com_y, com_z])

    markers = {}
    for joint in result.target_load:
        if not pin_model.existJointName(joint):
            raise InputError(f"fatigue joint {joint} is not a joint of {urdf_path}")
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
    if labels:
        _draw_labels(root, sc, markers, zs)
    _draw_alternatives(root, result, sc)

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
        vis.window.send(animation_last(anim, play=True, repetitions=1))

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


def _draw_alternatives(root, result: SolveResult, sc) -> None:
    """The other local optima of the global search: stick figures (their segments as lines) beside the body."""
    import meshcat.geometry as mg

    from .posture_plot import ALT_COLORS

    for k, alt in enumerate(getattr(result, "alternatives", None) or []):
        frames = alt.get("frames") if isinstance(alt, dict) else None
        if not isinstance(frames, dict):
            continue
        pts = [[ALT_OFFSET_M, float(frames[n]["y"]), float(frames[n]["z"])] for a, b in sc.segments for n in (a, b) if n in frames]
        if len(pts) < 2:
            continue
        color = int(ALT_COLORS[k % len(ALT_COLORS)][1:], 16)
        root["alternatives"][str(k + 1)].set_object(
            mg.LineSegments(mg.PointsGeometry(np.array(pts, float).T), mg.LineBasicMaterial(color=color, linewidth=3)))


def animation_last(animation, play=True, repetitions=1):
    """meshcat's SetAnimation stored at :data:`ANIMATION_NODE`, walked last, so a replay finds its targets."""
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



def _text_png(lines: list[tuple[str, str]], width_px: int, height_px: int, size: float = 15.0) -> bytes:
    """PNG of text lines ``(text, colour)`` on a white rounded card (matplotlib Agg, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / 100, height_px / 100), dpi=100)
    FigureCanvasAgg(fig)
    fig.patch.set_facecolor("white")
    n = len(lines)
    for i, (text, color) in enumerate(lines):
        fig.text(0.04, 1.0 - (i + 0.5) / n, text, color=color, fontsize=size, va="center", ha="left", fontweight="bold" if i == 0 else "normal")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, facecolor="white")
    return buf.getvalue()


def _scale_png(width_px: int = 520, height_px: int = 110) -> bytes:
    """PNG of the fatigue colour scale with its meaning."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / 100, height_px / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.09, 0.45, 0.82, 0.25])
    f = np.linspace(0, 1, 256)
    ax.imshow([[fatigue_fraction_color(v) for v in f]], aspect="auto", extent=(0, 1, 0, 1))
    ax.set_yticks([])
    ax.set_xticks([0, 0.5, 1], ["0 fresh", "0.5", "1 failure"], fontsize=13)
    fig.text(0.09, 0.86, "joint spheres: fatigue  M_F / (1 − TL)", fontsize=14, va="center")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, facecolor="white")
    return buf.getvalue()


def _card(node, png: bytes, width_m: float, height_m: float, center) -> None:
    """A flat card facing the camera (its −x face, the camera's side) textured with ``png``."""
    import meshcat.geometry as mg

    tex = mg.ImageTexture(image=mg.PngImage(png))
    node.set_object(mg.Box([0.002, height_m, width_m]), mg.MeshBasicMaterial(map=tex, color=0xFFFFFF))
    node.set_transform(_translation(center))


def _draw_labels(root, sc, markers: dict, zs: list) -> None:
    """Joint names (with TL) beside the fatigue spheres, and the colour scale under the figure."""
    for j in sc.joints:
        if j.name not in markers:
            continue
        x, y, z = markers[j.name]
        color = "#b00000" if j.fails else "#222222"
        png = _text_png([(j.name, color), (f"TL {j.target_load:.2f}", "#444444")], 200, 80, size=19)
        # in front of the sphere (towards the camera), just behind the joint in z
        _card(root["labels"][j.name], png, 0.2, 0.08, [x - 0.05, y, z - 0.17])
    _card(root["labels"]["colour_scale"], _scale_png(), 0.55, 0.116, [-0.3, -0.19, 0.5 * (min(zs) + max(zs))])
