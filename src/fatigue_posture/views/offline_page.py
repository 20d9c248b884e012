"""The viewer as one self-contained HTML page: meshcat's JavaScript inlined, the scene embedded.

:func:`static_html` records the scene of :func:`~.viewer.build_scene` with a
:class:`SceneRecorder` (it stands in for meshcat's server and keeps its
scene tree), and writes a page that replays the commands a browser connected
to the server would receive, decoded synchronously in order. No network
access; it opens from ``file://``. A caption (the result and a clock of the
simulated time) and an HTML legend of the fatigue joints are added.
"""

from __future__ import annotations

import base64
import html as _html
import math
from pathlib import Path

from ..errors import InputError
from ..io import atomic_write_text
from ..results import SolveResult
from .viewer import MESHCAT_INSTALL_HINT, SceneInfo, build_scene, fatigue_fraction_color, require_meshcat

__all__ = ["SceneRecorder", "static_html", "write_static_html", "recorded_page", "model_and_statics"]

_MODELS: dict = {}


def model_and_statics(urdf=None):
    """The human model and its statics for the pages that re-evaluate postures (built once per URDF and process)."""
    from ..body.model import load_model
    from ..body.statics import build_statics

    key = str(urdf) if urdf is not None else None
    if key not in _MODELS:
        model = load_model(urdf)
        _MODELS[key] = (model, build_statics(model))
    return _MODELS[key]


class SceneRecorder:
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


def _legend(result: SolveResult, info: SceneInfo) -> str:
    """HTML table of the fatigue joints: colour at T, name, TL, exact endurance."""
    rows = []
    for j, tl in result.target_load.items():
        rgb = fatigue_fraction_color(info.final_fraction.get(j, 0.0))
        css = "rgb({},{},{})".format(*(int(round(255 * c)) for c in rgb))
        te = result.joint_endurance_s.get(j, math.inf)
        fails = j in result.co_failing_joints
        rows.append(
            f'<tr><td><span class="fp-dot" style="background:{css}"></span></td><td>{"<b>" if fails else ""}{_html.escape(j)}'
            f'{"</b>" if fails else ""}</td><td>{tl:.2f}</td><td>{f"{te:.1f} s" if math.isfinite(te) else "&infin;"}</td></tr>'
        )
    return (
        '<table id="fp-legend"><tr><th></th><th>joint</th><th>TL</th><th>endurance</th></tr>'
        + "".join(rows)
        + '</table>'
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
    require_meshcat()
    import meshcat.visualizer as mv

    rec = SceneRecorder()
    vis = mv.Visualizer(window=rec)
    info = build_scene(vis, result, urdf=urdf, animate=animate, playback_s=playback_s)
    T = info.endurance_time_s
    scale = (T / info.playback_s) if (info.animated and info.playback_s) else 1.0
    overlay = ""
    clock = ""
    if caption:
        overlay = f'<div id="fp-caption">{_caption(result, info)} <span id="fp-clock"></span></div>{_legend(result, info)}'
        if info.animated:
            clock = (
                "var clk = document.getElementById('fp-clock');\n"
                "function fpTick() {\n"
                f"  clk.textContent = 'Simulated time t = ' + (viewer.animator.time * {scale!r}).toFixed(1) + ' s';\n"
                "  requestAnimationFrame(fpTick);\n"
                "}\n"
                "fpTick();\n"
            )
    title = f"fatigue-posture: {result.formulation} result, T = {T:.2f} s" if math.isfinite(T) else "fatigue-posture result"
    return recorded_page(rec, title, overlay, clock)


def recorded_page(rec: SceneRecorder, title: str, overlay: str = "", script: str = "", css: str = "") -> str:
    """The self-contained page of a recorded scene: meshcat's script inlined, the commands embedded.

    Args:
        rec: the recorder holding the scene's commands (replayed in order on load).
        title: the page title (escaped here). overlay: HTML drawn over the scene (caption, legend).
        script: JavaScript run after the scene is built (``viewer`` is the meshcat viewer).
        css: extra style rules.
    """
    import meshcat

    js_path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    try:
        js = js_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"meshcat's viewer script {js_path} is missing ({exc}); reinstall: {MESHCAT_INSTALL_HINT}") from None
    js = js.replace("</script", "<\\/script")
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in rec.commands())
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{_html.escape(title)}</title>
<style>
body {{ margin: 0; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#fp-legend {{ position: absolute; left: 8px; bottom: 8px; font-size: 12px; color: #222; border-collapse: collapse;
  background: rgba(255,255,255,0.85); border-radius: 4px; }}
#fp-legend td, #fp-legend th {{ padding: 1px 6px; text-align: left; }}
.fp-dot {{ display: inline-block; width: 11px; height: 11px; border-radius: 6px; }}
#fp-caption {{ position: absolute; left: 8px; top: 8px; right: 260px; font-size: 13px; color: #222;
  background: rgba(255,255,255,0.8); padding: 4px 8px; border-radius: 4px; }}
{css}</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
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
{script}</script>
</body>
</html>
"""


def write_static_html(result: SolveResult, path: str | Path, **kwargs) -> Path:
    """Write :func:`static_html` to ``path`` (atomically) and return the path."""
    path = Path(path)
    if not path.parent.is_dir():  # checked before the (slow) page is built
        raise InputError(f"cannot write {path}: directory {path.parent} does not exist")
    return atomic_write_text(path, static_html(result, **kwargs))
