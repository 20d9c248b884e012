"""The one 3D viewer: a Meshcat scene of a posture and one key-frame player, as an offline HTML page or served live.

The scene: the body of the result's URDF (Pinocchio's ``MeshcatVisualizer``; the box, the ``wrist`` link's visual, held level at the
wrist as in the side view) in the result's posture, the ground, the foot support ``[heel, toe]`` (blue), the ZMP (red sphere) with the ground
reaction arrow (red, 0.25 m per kN, up to the ZMP from below the ground), the centre of mass (black sphere, a plumb line to the ground), one
sphere per fatigue joint, and their labels and the colour scale (:mod:`.labels`).

**Fatigue colours.** A joint sphere shows its fatigue fraction ``f = M_F / (1 − TL)``: green at 0 (fresh), yellow at 0.5, red at 1, exactly
the joint's failure (``RC = 1 − M_F`` falls to ``TL``); it also grows from 1× to 1.5× with ``f``, so the progression reads without colour
vision.

**Key frames.** Every animation is a list of ``(display time s, tracks)``, a :data:`Track` being
``(node path, three.js property, its type, value)``; :func:`play` turns them into one meshcat animation stored at :data:`ANIMATION_NODE`,
played once on load, then held at the last frame (meshcat's panel, *Animations → default*, has play / pause / reset, a scrubber and
``timeScale``). A hold (:func:`build_scene`) animates the exact 3CC histories of :func:`fatigue_posture.results.fatigue_histories` over
``[0, T]`` compressed into ``playback_s`` s (default 10; ``None``: real time); without playing, the spheres show the state at ``T``.
Strategies, schedules and lifts feed their own key frames (:mod:`.strategy_viewer`, :mod:`.schedule_viewer`, :mod:`.lift_viewer`).

**Frames.** The URDF is y-up, z-forward, x-lateral; the scene sits under ``/meshcat/fatigue_posture``, whose transform maps URDF y → meshcat
Z, z → X, x → Y, centred on the figure. The camera (22° field of view, nearly orthographic) looks along x at the sagittal plane, subject
facing right; the spheres sit 0.14 m in front of that plane (towards the camera) so the body cannot hide them.

Shown as one self-contained offline page (:func:`~.offline_page.static_html`, no network, opens from ``file://``) or live
(:func:`~.server.serve`, meshcat's server on loopback by default); nothing is downloaded at run time. Only the model's own meshes are drawn
(:func:`~.scene.check_meshes`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..results import SolveResult, fatigue_histories
from .labels import draw_labels
from .scene import fatigue_fraction, fatigue_fraction_color, fraction_css, result_urdf_path, scene_of

__all__ = ["MESHCAT_INSTALL_HINT", "SceneInfo", "Track", "build_scene", "draw_scene", "play", "sphere_tracks",
           "scene_transform", "fatigue_fraction_color", "fraction_css", "joint_marker_positions", "require_meshcat",
           "ROOT", "ANIMATION_NODE", "FPS", "animation_last", "BOX_LINK", "is_box"]

MESHCAT_INSTALL_HINT = "pip install meshcat (it brings pyzmq, u-msgpack-python and tornado)"

#: Scene node under which everything is drawn (meshcat paths are "/meshcat/...").
ROOT = "fatigue_posture"
#: Scene-tree node of the animation. meshcat's server replays its tree to a new browser in walk order; at the root
#: (meshcat's own SetAnimation) the animation would arrive before the spheres and bind to placeholders.
ANIMATION_NODE = "/fatigue_posture_animation"
#: frames per second of the animations' key times
FPS = 30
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
#: the URDF link whose visuals are the box: drawn level at the wrist (the side view's box), not turned with the forearm
BOX_LINK = "wrist"
#: scene nodes that follow the statics of the posture shown (under the root)
MOVING_NODES = ("zmp", "grf/shaft", "grf/head", "com", "com_line")

#: one track of a key frame: (node path under /meshcat, three.js property, its type, value)
Track = tuple[str, str, str, Any]


def require_meshcat():
    """Import meshcat and its transport; InputError naming the install step if missing."""
    import importlib
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # meshcat's server imports zmq.eventloop.ioloop (pyzmq 17)
            for name in ("meshcat", "meshcat.animation", "meshcat.geometry", "meshcat.servers.tree", "meshcat.visualizer", "umsgpack",
                         "zmq"):
                importlib.import_module(name)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InputError(f"the 3D viewer needs meshcat and pyzmq ({exc}); install them with: {MESHCAT_INSTALL_HINT}") from None
    import meshcat

    return meshcat


def _rgb_int(rgb) -> int:
    r, g, b = (int(round(255 * float(np.clip(v, 0, 1)))) for v in rgb[:3])
    return (r << 16) | (g << 8) | b


def _pin_models(urdf_path: Path):
    import pinocchio as pin

    from ..body.model import build_pinocchio_model, captured_native_stderr
    from .scene import check_meshes, mesh_inside_model

    check_meshes(urdf_path)  # before Pinocchio reads any mesh
    model, error = build_pinocchio_model(urdf_path), None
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


def _posed(urdf_path: Path, result: SolveResult):
    """(Pinocchio model, visual model, q, data after forward kinematics) of the result's posture (missing joints at 0)."""
    import pinocchio as pin

    pin_model, visual = _pin_models(urdf_path)
    q = pin.neutral(pin_model)
    for jid in range(1, pin_model.njoints):
        name, joint = pin_model.names[jid], pin_model.joints[jid]
        if name in result.q:
            if joint.nq != 1:
                raise InputError(f"joint {name} has {joint.nq} coordinates; only 1-DOF joints are supported")
            q[joint.idx_q] = float(result.q[name])
    data = pin_model.createData()
    pin.forwardKinematics(pin_model, data, q)
    return pin_model, visual, q, data


def _joint_origins(pin_model, data, joints: Iterable[str], where: str) -> dict[str, np.ndarray]:
    """Fatigue joint → its origin in URDF coordinates (x, y, z), m; InputError for a joint not in the URDF."""
    for joint in joints:
        if not pin_model.existJointName(joint):
            raise InputError(f"fatigue joint {joint} is not a joint of {where}")
    return {j: np.array(data.oMi[pin_model.getJointId(j)].translation) for j in joints}


def joint_marker_positions(result: SolveResult, urdf: str | Path | None = None) -> dict[str, np.ndarray]:
    """Fatigue joint → its origin in URDF coordinates (x, y, z), m, at the result's posture."""
    pin_model, _, _, data = _posed(result_urdf_path(result, urdf), result)
    return _joint_origins(pin_model, data, result.target_load, "the URDF")


@dataclass
class SceneInfo:
    """What :func:`build_scene` drew (URDF coordinates x, y, z in m unless noted)."""

    urdf: Path
    markers: dict[str, list[float]]
    center: list[float]
    endurance_s: float
    animated: bool
    playback_s: float | None
    final_fraction: dict[str, float] = field(default_factory=dict)


def scene_transform(center) -> np.ndarray:
    """The root node's transform: URDF axes to meshcat's, ``center`` (URDF, m) at the origin."""
    T = _translation(-URDF_TO_MESHCAT @ np.asarray(center, float))
    T[:3, :3] = URDF_TO_MESHCAT
    return T


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _place(node, geometry, material, center) -> None:
    """``geometry`` in ``material`` at ``center`` (URDF, m); a cylinder is along URDF y (meshcat's cylinder axis is its local y)."""
    node.set_object(geometry, material)
    node.set_transform(_translation(center))


def _fractions(result: SolveResult, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Sample times on [0, T] and each fatigue joint's fraction M_F/(1 − TL) there."""
    T, hist = float(result.endurance_s), fatigue_histories(result, n=max(n, 2))
    t = np.linspace(0.0, T, n)
    return t, {j: fatigue_fraction(np.interp(t, np.asarray(hist[j].t, float), np.asarray(hist[j].MF, float)), float(tl))
               for j, tl in result.target_load.items()}


def build_scene(vis, result: SolveResult, *, urdf: str | Path | None = None, animate: bool = True, playback_s: float | None = 10.0,
                keyframes: int = 121, labels: bool = True) -> SceneInfo:
    """Draw ``result`` into the ``meshcat.Visualizer`` ``vis`` (live or recording), with a hold's fatigue animation.
    Args: urdf: override the result's URDF (:func:`~.scene.result_urdf_path`). animate: add the fatigue animation over ``[0, T]`` (needs a
    finite T > 0). playback_s: wall-clock length of the animation, s; None = real time. keyframes: samples of the histories in the
    animation. labels: the joint names and the colour scale."""
    require_meshcat()
    T = float(result.endurance_s)
    finite_T = math.isfinite(T) and T > 0
    animated = animate and finite_T
    if finite_T:
        t, frac = _fractions(result, max(int(keyframes), 2) if animated else 2)
        final = {j: float(v[-1]) for j, v in frac.items()}
    else:  # held forever: nothing to animate, every joint shown fresh
        final = {j: 0.0 for j in result.target_load}
    info = draw_scene(vis, result, urdf=urdf, labels=labels, fractions=final)
    if animated:
        span = T if playback_s is None else float(playback_s)
        play(vis, [(tk / T * span, sphere_tracks(ROOT, {j: float(v[k]) for j, v in frac.items()})) for k, tk in enumerate(t)])
    return dataclasses.replace(info, animated=animated, playback_s=playback_s)


def draw_scene(vis, result: SolveResult, *, urdf: str | Path | None = None, labels: bool = True,
               fractions: Mapping[str, float] | None = None, root: str = ROOT) -> SceneInfo:
    """Draw the scene of ``result`` (module docstring) under the node ``root``, the spheres at ``fractions`` (default 0). Returns its
    :class:`SceneInfo`, not animated (:func:`build_scene` adds a hold's animation)."""
    require_meshcat()
    urdf_path = result_urdf_path(result, urdf)
    pin_model, visual_model, q, data = _posed(urdf_path, result)
    ys, zs = [p["y"] for p in result.frames.values()] + [0.0], [p["z"] for p in result.frames.values()]
    head_top = max(ys) + 0.3  # the head sphere sits above the shoulder point
    center = np.array([0.0, 0.5 * (min(ys) + head_top) - 0.08, 0.5 * (min(zs) + max(zs))])
    _frame_camera(vis)
    node = vis[root]
    node.set_transform(scene_transform(center))
    _draw_body(vis, root, pin_model, visual_model, q)
    sc = scene_of(result)
    _draw_ground_and_forces(node, sc, zs)
    markers = {j: (p - [MARKER_OFFSET_M, 0.0, 0.0]).tolist()
               for j, p in _joint_origins(pin_model, data, result.target_load, str(urdf_path)).items()}
    final = {j: float((fractions or {}).get(j, 0.0)) for j in markers}
    _draw_markers(node, markers, final)
    if labels:
        draw_labels(node, sc, markers, zs)
    _draw_alternatives(node, result, sc)
    return SceneInfo(urdf=urdf_path, markers=markers, center=center.tolist(), endurance_s=float(result.endurance_s),
                     animated=False, playback_s=None, final_fraction=final)


def _frame_camera(vis) -> None:
    """meshcat's grid and axes hidden, a light background, the camera looking at the sagittal plane (module docstring)."""
    cam = "/Cameras/default/rotated/<object>"
    settings = (("/Grid", "visible", False), ("/Axes", "visible", False), ("/Background", "top_color", list(BACKGROUND_RGB)),
                ("/Background", "bottom_color", list(BACKGROUND_RGB)), (cam, "fov", CAMERA_FOV_DEG), (cam, "near", 0.1), (cam, "far", 50.0))
    for path, prop, value in settings:
        vis[path].set_property(prop, value)
    distance = 0.5 * FRAMED_HEIGHT_M / math.tan(math.radians(CAMERA_FOV_DEG / 2))
    # the camera node is rotated (three.js y up → meshcat Z up): (0, 0, d) there is meshcat −Y, i.e.
    # URDF −x; it looks along +x at the scene centre, which the root transform puts at the origin
    vis[cam].set_property("position", [0.0, 0.0, distance])


def _draw_body(vis, root: str, pin_model, visual_model, q) -> None:
    """The URDF's visuals at ``q`` under ``<root>/body`` (Pinocchio's MeshcatVisualizer)."""
    import warnings

    from pinocchio import GeometryType
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(pin_model, None, visual_model)
    with warnings.catch_warnings():  # Pinocchio warns when a meshcat window lacks get_image (the offline recorder)
        warnings.simplefilter("ignore", UserWarning)
        viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=f"{root}/body")
    viz.display(q)
    for i, obj in enumerate(visual_model.geometryObjects):  # the box: at its placement, without the forearm's rotation (held level)
        if is_box(pin_model, obj):
            level = _translation(viz.visual_data.oMg[i].translation) @ np.diag([*obj.meshScale, 1.0])
            vis[viz.getViewerNodeName(obj, GeometryType.VISUAL)].set_transform(level)


def is_box(pin_model, obj) -> bool:
    """A geometry object is (part of) the box: a visual of the :data:`BOX_LINK`."""
    return pin_model.frames[obj.parentFrame].name == BOX_LINK


def _draw_ground_and_forces(root, sc, zs: list) -> None:
    """The ground slab, the foot support, the ZMP with the ground reaction arrow and the COM with its plumb line."""
    import meshcat.geometry as mg

    phong, lambert = mg.MeshPhongMaterial, mg.MeshLambertMaterial
    zmin, zmax = min(zs) - 0.45, max(zs) + 0.45  # the ground: a thin grey slab, its top at y = 0
    _place(root["ground"], mg.Box([0.2, 0.02, zmax - zmin]), lambert(color=0x9A9A9A), [0.0, -0.01, 0.5 * (zmin + zmax)])
    s0, s1 = sc.support
    _place(root["support"], mg.Box([0.24, 0.03, s1 - s0]), lambert(color=0x1F5FD0), [0.0, -0.012, 0.5 * (s0 + s1)])
    front, zmp = -0.25, sc.zmp_z  # in front of the ground slab, the support strip and the joint spheres
    _place(root["zmp"], mg.Sphere(0.03), phong(color=0xD01010), [front, 0.0, zmp])
    L = abs(sc.ground_force_y) * GRF_SCALE_M_PER_N
    if L > 0.02:
        head, grf_mat = min(0.08, 0.4 * L), phong(color=0xD01010)
        _place(root["grf/shaft"], mg.Cylinder(L - head, 0.01), grf_mat, [front, -L + 0.5 * (L - head), zmp])
        # meshcat's cylinder takes (height, radius, radiusTop, radiusBottom): a cone pointing up
        _place(root["grf/head"], mg.Cylinder(head, 0.03, radiusTop=0.0, radiusBottom=0.03), grf_mat, [front, -0.5 * head, zmp])
    com_z, com_y = sc.com
    _place(root["com"], mg.Sphere(0.035), phong(color=0x111111), [-MARKER_OFFSET_M, com_y, com_z])
    _place(root["com_line"], mg.Cylinder(com_y, 0.004), phong(color=0x333333), [-MARKER_OFFSET_M, 0.5 * com_y, com_z])


def _draw_markers(root, markers: Mapping[str, list[float]], fractions: Mapping[str, float]) -> None:
    """One sphere per fatigue joint, coloured and grown by its fatigue fraction."""
    import meshcat.geometry as mg

    for joint, p in markers.items():  # meshcat puts the mesh at <node>/<object>: colour tracks bind there, scale on <node>
        f_end = fractions[joint]
        root["markers"][joint].set_object(mg.Sphere(MARKER_RADIUS_M), mg.MeshPhongMaterial(color=_rgb_int(fatigue_fraction_color(f_end))))
        root["markers"][joint].set_transform(_translation(p) @ np.diag([*[_sphere_scale(f_end)] * 3, 1.0]))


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


# ------------------------------------------------------------------ the key-frame player
def animation_last(animation, play=True, repetitions=1):
    """meshcat's SetAnimation stored at :data:`ANIMATION_NODE`, walked last, so a replay finds its targets."""
    from meshcat.commands import SetAnimation

    class _Cmd(SetAnimation):
        def lower(self):
            data = super().lower()
            data["path"] = ANIMATION_NODE
            return data

    return _Cmd(animation, play=play, repetitions=repetitions)


def play(vis, keys: Iterable[tuple[float, Iterable[Track]]]) -> None:
    """The one key-frame player: each key ``(display time s, tracks)`` at frame ``display_s · FPS``, sent to ``vis``."""
    import meshcat.animation as ma

    anim = ma.Animation(default_framerate=FPS)
    for display_s, tracks in keys:
        with anim.at_frame(vis, display_s * FPS) as f:
            for path, prop, jstype, value in tracks:
                f[path].set_property(prop, jstype, value)
    vis.window.send(animation_last(anim, play=True, repetitions=1))


def sphere_tracks(root: str, fractions: Mapping[str, float], scale: bool = True) -> list[Track]:
    """Each joint sphere's colour (and size) at its fatigue fraction (module docstring), under the node ``root``."""
    out: list[Track] = []
    for j, f in fractions.items():
        out.append((f"{root}/markers/{j}/<object>", "material.color", "color", fatigue_fraction_color(f)))
        out += [(f"{root}/markers/{j}", "scale", "vector3", [_sphere_scale(f)] * 3)] if scale else []
    return out


def _sphere_scale(f: float) -> float:
    """A sphere's size at the fatigue fraction ``f``: 1× fresh, 1.5× at the failure."""
    return 1.0 + 0.5 * min(max(f, 0.0), 1.0)
