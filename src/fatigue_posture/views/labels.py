"""The 3D scene's labels: text and the fatigue colour scale as small PNG textures (matplotlib's Agg) on flat cards.

Each fatigue joint's sphere gets its name (bold red for a joint that fails) and its target load beside it; the colour scale green → yellow →
red with its meaning sits below the figure. Being textures, they show in the live page (meshcat's own) as well as in the offline one."""

from __future__ import annotations

import numpy as np

from .figure import DPI, figure_bytes
from .scene import fatigue_fraction_color

__all__ = ["draw_labels", "text_png", "scale_png"]


def _figure(width_px: int, height_px: int):
    from matplotlib.figure import Figure

    return Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI, facecolor="white")


def text_png(lines: list[tuple[str, str]], width_px: int, height_px: int, size: float = 15.0) -> bytes:
    """PNG of text lines ``(text, colour)`` on a white card, the first bold."""
    fig, n = _figure(width_px, height_px), len(lines)
    for i, (text, color) in enumerate(lines):
        fig.text(0.04, 1.0 - (i + 0.5) / n, text, color=color, fontsize=size, va="center", ha="left",
                 fontweight="bold" if i == 0 else "normal")
    return figure_bytes(fig, "png")


def scale_png(width_px: int = 520, height_px: int = 110) -> bytes:
    """PNG of the fatigue colour scale with its meaning."""
    fig = _figure(width_px, height_px)
    ax = fig.add_axes((0.09, 0.45, 0.82, 0.25))
    f = np.linspace(0, 1, 256)
    ax.imshow([[fatigue_fraction_color(v) for v in f]], aspect="auto", extent=(0, 1, 0, 1))
    ax.set_yticks([])
    ax.set_xticks([0, 0.5, 1], ["0 fresh", "0.5", "1 failure"], fontsize=13)
    fig.text(0.09, 0.86, "joint spheres: fatigue  M_F / (1 − TL)", fontsize=14, va="center")
    return figure_bytes(fig, "png")


def _card(node, png: bytes, width_m: float, height_m: float, center) -> None:
    """A flat card facing the camera (its −x face, the camera's side) textured with ``png``."""
    import meshcat.geometry as mg

    tex = mg.ImageTexture(image=mg.PngImage(png))
    node.set_object(mg.Box([0.002, height_m, width_m]), mg.MeshBasicMaterial(map=tex, color=0xFFFFFF))
    T = np.eye(4)
    T[:3, 3] = center
    node.set_transform(T)


def draw_labels(root, sc, markers: dict, zs: list) -> None:
    """Joint names (with TL) beside the fatigue spheres, and the colour scale under the figure (URDF coordinates, m)."""
    for j in sc.joints:
        if j.name not in markers:
            continue
        x, y, z = markers[j.name]
        color = "#b00000" if j.fails else "#222222"
        png = text_png([(j.name, color), (f"TL {j.target_load:.2f}", "#444444")], 200, 80, size=19)
        # in front of the sphere (towards the camera), just behind the joint in z; above the ground (its top at y = 0)
        _card(root["labels"][j.name], png, 0.2, 0.08, [x - 0.05, max(y, 0.06), z - 0.17])
    _card(root["labels"]["colour_scale"], scale_png(), 0.55, 0.116, [-0.3, -0.19, 0.5 * (min(zs) + max(zs))])
