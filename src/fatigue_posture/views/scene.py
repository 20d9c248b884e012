"""One description of what a result's picture contains, shared by the 2D figure and the 3D viewer.

:func:`scene_of` turns a :class:`~fatigue_posture.results.SolveResult` into a :class:`Scene`: the body segments between the named points,
the head and the box of the URDF's visuals (the head sphere on the trunk link, the box on the ``wrist`` link; without a readable URDF a 0.11
m head 0.691 m up the trunk and a 0.30 m × 0.25 m box), the box held level at the wrist (the task's box size if it has one), the foot
support ``[heel, toe]``, the ZMP with the vertical ground reaction, the centre of mass, the wrist target, and the fatigue joints with their
target load and whether they fail (the co-failing set). Sagittal plane (z forward, y up), m.

**Meshes: only the model's own** (:func:`check_meshes`, used by the 3D viewer, which embeds them in the page). A URDF ``<mesh filename=…>``
(relative to the URDF's directory, ``package://`` (Pinocchio resolves it inside that directory), absolute or ``file://``) must resolve,
symlinks and ``..`` followed, to a regular file under the URDF's directory. Anything else (``/etc/…``, ``../elsewhere``, a device) is
refused with one InputError line naming the URDF, the link and the file, before any mesh is read; the meshes Pinocchio resolved are checked
again before they are drawn. Refused, not replaced by a placeholder: a picture with a silently missing part would look like an answer."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..results import SolveResult
from .figure import task_of

__all__ = ["Scene", "SceneJoint", "scene_of", "result_urdf_path", "check_meshes", "mesh_inside_model", "JOINT_POINT", "SEGMENTS",
           "DEFAULT_HEAD", "DEFAULT_BOX", "model_and_statics", "posture_result", "fatigue_fraction", "fatigue_fraction_color",
           "fraction_css"]

#: Named point at which each fatigue joint sits (the spine joint is at the pelvis).
JOINT_POINT = {"spine": "pelvis", "shoulder": "shoulder", "elbow": "elbow", "hip": "hip", "knee": "knee", "ankle": "ankle", "mtp": "ball"}
#: Segments of the stick figure: (from point, to point).
SEGMENTS = (("pelvis", "shoulder"), ("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"),
            ("heel", "ankle"), ("ankle", "ball"), ("ball", "toe"))
DEFAULT_HEAD = (0.11, 0.691)  # radius, distance up the trunk from the pelvis, m
DEFAULT_BOX = (0.30, 0.25)  # depth (forward), height, m
_GREEN = np.array([0.10, 0.70, 0.20])
_YELLOW = np.array([0.98, 0.80, 0.05])
_RED = np.array([0.85, 0.05, 0.05])


def model_and_statics(urdf=None):
    """The human model and its statics for the pictures that re-evaluate postures: the ones the result checks built
    (:func:`~fatigue_posture.results.checks.statics_of`, once per URDF and process)."""
    from ..body.model import load_model
    from ..results.checks import statics_of

    pair = statics_of(str(urdf or ""))
    if pair is None:  # the URDF is not on this machine: load_model says so in one line
        load_model(urdf)
        raise FileNotFoundError(urdf)
    return pair


def posture_result(q, box_mass_kg: float, task: dict, *, urdf=None, formulation: str, message: str, target_load: Mapping[str, float],
                   failing_joint: str = "", failing_joints: Sequence[str] = (), joint_endurance_s: Mapping[str, float] | None = None,
                   ) -> SolveResult:
    """A :class:`~fatigue_posture.results.SolveResult` of a posture for the pictures (not an answer to a solve). Its statics (frames, COM,
    ZMP, ground reaction; m, N) are evaluated at ``q`` (configuration order, m and rad) holding ``box_mass_kg`` (kg); ``endurance_s`` is
    ``inf`` (the scene is drawn fresh; an animation colours it); ``inputs`` are ``task`` and the model's URDF."""
    model, statics = model_and_statics(urdf)
    st = statics.evaluate(q, box_mass_kg)
    return SolveResult(
        formulation=formulation, success=True, message=message, endurance_s=math.inf, resimulated_endurance_s=math.inf,
        failing_joint=failing_joint, failing_joints=list(failing_joints), joint_endurance_s=dict(joint_endurance_s or {}),
        q=st.q, segment_angles_rad=st.segment_angles_rad, torques=st.torques, failure_condition={}, failure_condition_optimizer={},
        target_load=dict(target_load), zmp_z_m=st.zmp_z_m, ground_reaction=st.ground_reaction, frames=st.frames, com=st.com,
        solver={}, starts=[], inputs={"task": task, "urdf": str(model.urdf_path)})


def fatigue_fraction(MF, TL):
    """The fatigue fraction ``f = M_F / (1 − TL)`` (0 fresh, 1 at the joint's failure; arrays or numbers)."""
    return MF / np.maximum(1.0 - TL, 1e-12)


def fatigue_fraction_color(f: float) -> list[float]:
    """RGB in [0, 1] of a fatigue fraction ``f = M_F/(1 − TL)``: green 0, yellow 0.5, red ≥ 1."""
    f = float(np.clip(f, 0.0, 1.0))
    c = _GREEN + (_YELLOW - _GREEN) * (2 * f) if f <= 0.5 else _YELLOW + (_RED - _YELLOW) * (2 * f - 1)
    return [float(v) for v in c]


def fraction_css(f: float) -> str:
    """The CSS colour ``rgb(r,g,b)`` of a fatigue fraction (:func:`fatigue_fraction_color`)."""
    return "rgb({},{},{})".format(*(int(round(255 * c)) for c in fatigue_fraction_color(f)))


def result_urdf_path(result: SolveResult, urdf: str | Path | None = None) -> Path:
    """The URDF of a result: ``urdf`` if given, else ``result.inputs["urdf"]``. A result written on another machine names a path that may
    not exist here; if its file name is the bundled model's, the bundled model is used. InputError if ``urdf`` does not exist, or the
    result's URDF is not here."""
    from ..body.model import default_urdf_path

    if urdf is not None:
        path = Path(urdf)
        if not path.is_file():
            raise InputError(f"URDF not found: {path}")
        return path
    stored = result.inputs.get("urdf") if isinstance(result.inputs, dict) else None
    if stored and Path(stored).is_file():
        return Path(stored)
    bundled = default_urdf_path()
    if not stored or Path(stored).name == bundled.name:
        return bundled
    raise InputError(f"the result's URDF {stored} does not exist; pass the model with urdf=PATH (CLI: --urdf PATH)")


@dataclass(frozen=True)
class SceneJoint:
    """A fatigue joint in the picture: where it is, its target load, whether it fails (co-failing set)."""

    name: str
    point: np.ndarray
    target_load: float
    fails: bool


@dataclass(frozen=True)
class Scene:
    """Everything drawn for a result, in (z, y), m (see the module docstring)."""

    points: dict
    segments: tuple
    head_center: np.ndarray
    head_radius: float
    box_corners: np.ndarray
    support: tuple[float, float]
    zmp_z: float
    ground_force_y: float
    com: np.ndarray
    wrist_target: tuple[float, float] | None
    box_mass_kg: float | None
    joints: tuple[SceneJoint, ...] = field(default_factory=tuple)
    visuals_from_urdf: bool = False


def _urdf_visuals(path: Path | None) -> tuple[tuple[float, float], tuple[float, float], bool]:
    """(head radius, offset), (box depth, height) of the URDF's visuals, or the defaults."""
    head, box, found = DEFAULT_HEAD, DEFAULT_BOX, False
    if path is None:
        return head, box, found
    try:
        root = ET.parse(str(path)).getroot()
        for link in root.iter("link"):
            for vis in link.iter("visual"):
                geom, origin = vis.find("geometry"), vis.find("origin")
                xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
                sphere, cuboid = (geom.find("sphere"), geom.find("box")) if geom is not None else (None, None)
                if link.get("name") == "trunk" and sphere is not None:
                    head, found = (float(sphere.get("radius", "")), xyz[1]), True
                if link.get("name") == "wrist" and cuboid is not None:
                    _, sy, sz = (float(v) for v in cuboid.get("size", "").split())
                    box, found = (sz, sy), True
    except (OSError, ET.ParseError, TypeError, ValueError, AttributeError):
        pass
    return head, box, found


_PRIMITIVES = ("BOX", "SPHERE", "CYLINDER", "CAPSULE", "CONE", "ELLIPSOID", "")  # Pinocchio's meshPath of a shape


def _inside(path: str | Path, home: Path) -> bool:
    """``path`` resolves (symlinks, ``..``) to a regular file under the directory ``home``."""
    real = Path(os.path.realpath(path))
    return real.is_file() and real.is_relative_to(Path(os.path.realpath(home)))


def mesh_inside_model(mesh_path: str, urdf_path: Path) -> bool:
    """A geometry's ``meshPath`` as Pinocchio resolved it: a primitive shape, or a file under the URDF's directory."""
    return mesh_path in _PRIMITIVES or _inside(mesh_path, Path(urdf_path).resolve().parent)


def check_meshes(urdf_path: Path, root=None) -> list[Path]:
    """The mesh files of a URDF, each a regular file under its directory (module docstring); InputError otherwise."""
    from ..body.model import read_urdf

    root, home = read_urdf(urdf_path) if root is None else root, urdf_path.resolve().parent
    out = []
    for mesh in root.iter("mesh"):
        name = mesh.get("filename") or ""
        link = next((a.get("name") for a in mesh.iterancestors("link")), "?")
        rest = name.split("://", 1)[1] if "://" in name else name
        if name.startswith("package://"):
            path = home / rest
        elif name.startswith("file://") or "://" not in name:
            path = Path(rest) if Path(rest).is_absolute() else home / rest
        else:
            raise InputError(f"URDF {urdf_path}: link {link} has a mesh {name!r} that is not a file; "
                             "only the model's own mesh files are drawn")
        if not _inside(path, home):
            raise InputError(f"URDF {urdf_path}: link {link} has a mesh {name!r} that is not a regular file under the model's "
                             f"directory {home}; only the model's own mesh files are drawn (and embedded in the page)")
        out.append(path)
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(*v))
    return v / n if n > 0 else np.array([0.0, 1.0])


def scene_of(result: SolveResult) -> Scene:
    """The :class:`Scene` of a result (module docstring)."""
    try:
        urdf = result_urdf_path(result)
    except InputError:
        urdf = None
    (head_r, head_off), (box_d, box_h), found = _urdf_visuals(urdf)
    pts = {n: np.array([float(p["z"]), float(p["y"])]) for n, p in result.frames.items()}
    pelvis, shoulder = pts["pelvis"], pts["shoulder"]
    head_c = pelvis + head_off * _unit(shoulder - pelvis)
    wrist, task = pts["wrist"], task_of(result)
    size = task.get("box_size_m")
    if isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, (int, float)) for v in size):
        box_d, box_h = float(size[0]), float(size[1])  # the box the clearance constraint keeps out of the body
    # held level, centred at the wrist (as in the 3D viewer): the task's size, else (an older result) the URDF's visual
    hz, hy = 0.5 * box_d, 0.5 * box_h
    box = np.array([wrist + (sz * hz, sy * hy) for sz, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    support = task.get("support") or [pts["heel"][0], pts["toe"][0]]
    target = None
    if isinstance(task.get("wrist_z_m"), (int, float)) and isinstance(task.get("wrist_y_m"), (int, float)):
        target = (float(task["wrist_z_m"]), float(task["wrist_y_m"]))
    failing = set(result.failing_joints) | ({result.failing_joint} if result.failing_joint else set())
    joints = tuple(SceneJoint(j, pts[JOINT_POINT.get(j, j)], float(tl), j in failing)
                   for j, tl in result.target_load.items() if JOINT_POINT.get(j, j) in pts)
    box_mass_kg = task.get("box_mass_kg")
    return Scene(points=pts, segments=tuple((a, b) for a, b in SEGMENTS if a in pts and b in pts), head_center=head_c,
                 head_radius=head_r, box_corners=box, support=(float(support[0]), float(support[1])), zmp_z=float(result.zmp_z_m),
                 ground_force_y=float(result.ground_reaction.get("fy", 0.0)), com=np.array([float(result.com[k]) for k in "zy"]),
                 wrist_target=target, box_mass_kg=float(box_mass_kg) if isinstance(box_mass_kg, (int, float)) else None, joints=joints,
                 visuals_from_urdf=found)
