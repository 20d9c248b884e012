"""The viewer as one self-contained HTML page: meshcat's JavaScript inlined, the scene embedded, no network access.

Every page (a hold's :func:`static_html`, a strategy's, a schedule's, a lift's) draws its scene into a :class:`SceneRecorder` (meshcat's
server's scene tree), plays its key frames (:func:`~.viewer.play`; :class:`PostureTracks` moves the body) and :func:`viewer_page` replays
the commands a browser connected to the server would receive, under a caption with a clock of the simulated time and a legend of the joints
(:func:`legend_table`)."""

from __future__ import annotations

import base64
import html as _html
import math
import string
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import atomic_write_text
from ..results import SolveResult
from .figure import fmt_seconds, task_of
from .scene import model_and_statics
from .viewer import (MARKER_OFFSET_M, MESHCAT_INSTALL_HINT, MOVING_NODES, ROOT, SceneInfo, Track, build_scene, fraction_css, is_box,
                     require_meshcat)

__all__ = ["SceneRecorder", "PostureTracks", "static_html", "write_static_html", "recorded_page", "viewer_page",
           "legend_table", "joint_name", "failure_badge", "recorded_scene", "clock_script", "SEGMENT_AT_D", "write_page",
           "model_and_statics", "PAGE_CSS"]

#: the small print of the captions and the clock
PAGE_CSS = ".fp-small { font-size: 11px; color: #444; }\n#fp-clock { font-weight: bold; }\n"


class SceneRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the scene tree like meshcat's server. ``send`` packs each command with msgpack as the
    ZeroMQ transport does and stores it with the server's semantics (an object replaces the node's object and clears its properties;
    properties accumulate; the last transform and animation win); :meth:`commands` walks the tree in the server's order."""

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command):
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed, kind = umsgpack.packb(data), data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        if kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind in ("set_transform", "set_animation"):
            setattr(node, kind.removeprefix("set_"), packed)
        else:
            raise ValueError(f"meshcat command {kind} cannot be recorded")

    def commands(self) -> list[bytes]:
        from meshcat.servers.tree import walk

        out, animations = [], []
        for node in walk(self.tree):
            out += [c for c in (node.object, *node.properties, node.transform) if c is not None]
            animations += [node.animation] if node.animation is not None else []
        return out + animations  # animations last: their targets must exist

    def translation(self, path: str) -> np.ndarray | None:
        """The recorded translation of the node ``/meshcat/ROOT/<path>`` (URDF x, y, z, m), or None without one."""
        import umsgpack

        node = self.tree
        for name in ("meshcat", ROOT, *path.split("/")):
            if name not in node:
                return None
            node = node[name]
        return None if node.transform is None else np.array(umsgpack.unpackb(node.transform)["matrix"][12:15], float)

    def paths(self) -> list[str]:
        """Every node path of the tree that has an object ("/meshcat/…")."""
        out, stack = [], [(self.tree, "")]
        while stack:
            node, path = stack.pop()
            out += [path] if node.object is not None else []
            stack += [(child, f"{path}/{name}") for name, child in node.items()]  # a meshcat tree node is a dict of its children
        return out

    def get_image(self):  # pragma: no cover - pinocchio only checks the attribute exists
        raise RuntimeError("an offline scene has no browser to capture an image from")


def recorded_scene(result: SolveResult, urdf: str | Path | None = None, **kwargs) -> tuple[SceneRecorder, Any, SceneInfo]:
    """A :class:`SceneRecorder` holding the scene of ``result`` (:func:`~.viewer.build_scene` with ``kwargs``), its ``meshcat.Visualizer``
    and what was drawn."""
    require_meshcat()
    import meshcat.visualizer as mv

    rec = SceneRecorder()
    vis = mv.Visualizer(window=rec)
    return rec, vis, build_scene(vis, result, urdf=urdf, **kwargs)


def _caption(result: SolveResult) -> str:
    co = [j for j in result.failing_joints if j != result.failing_joint]
    together = f" (together with {', '.join(co)})" if co else ""
    status = "" if result.success else " — NOT CONVERGED"
    box = task_of(result).get("box_mass_kg")
    box_txt = f"box {box:g} kg, " if isinstance(box, (int, float)) else ""
    return (f"{box_txt}endurance T = {fmt_seconds(result.endurance_s, 2, '∞')}; {result.failing_joint} fails first{together}{status}. "
            "Joint spheres: fatigue M<sub>F</sub>/(1&minus;TL), green 0 &rarr; red at failure. "
            "Red: ZMP and ground reaction; blue: foot support; black: centre of mass. ")


def failure_badge(label: str) -> str:
    """``label`` (NOT CONVERGED, NOT AN ANSWER) in bold red, as HTML."""
    return f'<b style="color:#b00000">{label}</b>'


def joint_name(joint: str, bold: bool) -> str:
    """A joint's name as HTML, bold for a joint that fails."""
    return f"<b>{_html.escape(joint)}</b>" if bold else _html.escape(joint)


def legend_table(columns: Sequence[str], rows: Iterable[tuple[float, str, Sequence[str]]]) -> str:
    """The HTML legend of the fatigue joints: per row ``(fatigue fraction, name HTML, cells)`` a dot of the fraction's colour, the name and
    the cells, under the headers ``columns`` (after "joint")."""
    head = "".join(f"<th>{c}</th>" for c in ("", "joint", *columns))
    body = "".join(f'<tr><td><span class="fp-dot" style="background:{fraction_css(f)}"></span></td><td>{name}</td>'
                   + "".join(f"<td>{c}</td>" for c in cells) + "</tr>" for f, name, cells in rows)
    return f'<table id="fp-legend"><tr>{head}</tr>{body}</table>'


def static_html(result: SolveResult, *, urdf: str | Path | None = None, animate: bool = True, playback_s: float | None = 10.0,
                caption: bool = True) -> str:
    """A self-contained HTML page of the result's scene (module docstring; opens from file://). ``caption`` adds a one-line summary, a
    legend (colour at T, name, TL, exact endurance) and a clock of the simulated time during the animation."""
    rec, _, info = recorded_scene(result, urdf, animate=animate, playback_s=playback_s)
    T = info.endurance_s
    scale = (T / info.playback_s) if (info.animated and info.playback_s) else 1.0
    body = f"  clk.textContent = 'Simulated time t = ' + (viewer.animator.time * {scale!r}).toFixed(1) + ' s';\n"
    clock = clock_script(body) if caption and info.animated else ""
    legend = legend_table(("TL", "endurance"), (
        (info.final_fraction.get(j, 0.0), joint_name(j, j in result.failing_joints),
         (f"{tl:.2f}", fmt_seconds(result.joint_endurance_s.get(j, math.inf), 1, "&infin;"))) for j, tl in result.target_load.items()))
    title = f"fatigue-posture: {result.formulation} result, T = {T:.2f} s" if math.isfinite(T) else "fatigue-posture result"
    return viewer_page(rec, title, _caption(result) if caption else None, legend, clock, css="")


def recorded_page(rec: SceneRecorder, title: str, overlay: str = "", script: str = "", css: str = "") -> str:
    """The self-contained page of a recorded scene: meshcat's script inlined, the commands replayed in order on load.
    Args: title: the page title (escaped here). overlay: HTML drawn over the scene (caption, legend). script: JavaScript run after the scene
    is built (``viewer`` is the meshcat viewer). css: extra style rules."""
    import meshcat

    js_path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        js = js_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"meshcat's viewer script {js_path} is missing ({exc}); reinstall: {MESHCAT_INSTALL_HINT}") from None
    js = js.replace("</script", "<\\/script")
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in rec.commands())
    page = string.Template((Path(__file__).parent / "templates" / "offline_page.html").read_text(encoding="utf-8"))
    return page.substitute(title=_html.escape(title), css=css, overlay=overlay, js=js, cmds=cmds, script=script)


def viewer_page(rec: SceneRecorder, title: str, caption: str | None, legend: str, script: str = "", css: str = PAGE_CSS) -> str:
    """:func:`recorded_page` with the caption (HTML; None: neither caption nor legend), its clock and the legend over the scene."""
    overlay = "" if caption is None else f'<div id="fp-caption">{caption}<span id="fp-clock"></span></div>{legend}'
    return recorded_page(rec, title, overlay, script, css)


def clock_script(body: str, prelude: str = "") -> str:
    """The caption's clock: after ``prelude`` (declarations), ``body`` (JavaScript statements that set ``clk.textContent`` from
    ``viewer.animator.time``, the display time in s) runs on every frame."""
    tick = f"function fpTick() {{\n{body}  requestAnimationFrame(fpTick);\n}}\nfpTick();\n"
    return f"{prelude}var clk = document.getElementById('fp-clock');\n{tick}"


#: JavaScript: ``d`` the display time, ``s`` the segment of ``fpSegments`` shown then (the first ending later, else the last)
SEGMENT_AT_D = """  var d = viewer.animator.time, s = fpSegments[fpSegments.length - 1];
  for (var i = 0; i < fpSegments.length; i++) { if (d < fpSegments[i].display_end_s) { s = fpSegments[i]; break; } }
"""


def write_page(path: str | Path, page: Callable[[], str]) -> Path:
    """Write the page that ``page()`` builds to ``path`` (atomically; the directory must exist, checked before the slow build) and return
    the path."""
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: directory {path.parent} does not exist")
    return atomic_write_text(path, page())


def write_static_html(result: SolveResult, path: str | Path, **kwargs) -> Path:
    """Write :func:`static_html` to ``path`` (atomically) and return the path."""
    return write_page(path, lambda: static_html(result, **kwargs))


class PostureTracks:
    """Tracks that put the scene drawn (at the statics ``st0``) into another posture: the body's visuals (the box level at the wrist), the
    joint spheres, the ZMP and ground reaction, the centre of mass and its plumb line.
    Args: rec: the :class:`SceneRecorder` holding the scene (the moving nodes' drawn translations). urdf: the model (default: the bundled
    one). skip: the visuals of these Pinocchio frames are not moved."""

    def __init__(self, rec, urdf, joints: Iterable[str], st0, skip: Iterable[int] = ()):
        import pinocchio as pin

        self.model, self.statics = model_and_statics(urdf)
        pm, path = self.model.pin_model, self.model.urdf_path
        self.geom = pin.buildGeomFromUrdf(pm, str(path), pin.GeometryType.VISUAL, package_dirs=[str(path.parent)])
        self.data, self.gdata = pm.createData(), pin.GeometryData(self.geom)
        self.shown = [(i, o.name) for i, o in enumerate(self.geom.geometryObjects) if o.parentFrame not in set(skip)]
        self.level = {i for i, o in enumerate(self.geom.geometryObjects) if is_box(pm, o)}  # the box: held level at the wrist
        self.joints, self.st0 = list(joints), st0
        self.moving = {p: rec.translation(p) for p in MOVING_NODES}

    def __call__(self, q: np.ndarray, st, zmp_z_m: float | None = None) -> list[Track]:
        """The tracks of the posture ``q`` (configuration order) with its statics ``st`` (ZMP: ``zmp_z_m`` if given)."""
        import pinocchio as pin
        from meshcat.animation import js_position, js_quaternion

        pm, st0 = self.model.pin_model, self.st0
        pin.forwardKinematics(pm, self.data, self.model.to_pinocchio(q))
        pin.updateGeometryPlacements(pm, self.data, self.geom, self.gdata)
        out: list[Track] = []
        for i, name in self.shown:
            M = self.gdata.oMg[i].homogeneous
            out += [(f"{ROOT}/body/visuals/{name}", "position", "vector3", js_position(M)),
                    (f"{ROOT}/body/visuals/{name}", "quaternion", "quaternion", js_quaternion(np.eye(4) if i in self.level else M))]
        for j in self.joints:
            p = np.array(self.data.oMi[pm.getJointId(j)].translation) - [MARKER_OFFSET_M, 0.0, 0.0]
            out.append((f"{ROOT}/markers/{j}", "position", "vector3", p.tolist()))
        dz = (st.zmp_z_m if zmp_z_m is None else zmp_z_m) - st0.zmp_z_m
        dy, dcz = st.com["y"] - st0.com["y"], st.com["z"] - st0.com["z"]
        shift = {"zmp": (0, dz), "grf/shaft": (0, dz), "grf/head": (0, dz), "com": (dy, dcz), "com_line": (0.5 * dy, dcz)}
        out += [(f"{ROOT}/{path}", "position", "vector3", (p0 + [0.0, *shift[path]]).tolist())
                for path, p0 in self.moving.items() if p0 is not None]
        return out + [(f"{ROOT}/com_line", "scale", "vector3", [1.0, st.com["y"] / st0.com["y"], 1.0])]
