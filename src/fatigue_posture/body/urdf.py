"""Build the paper's planar 10-DOF human model as a URDF (with yourdfpy), from the parameter file.

Tree (Table 1, masses Table 2): ``world`` → ``global_forward`` (prismatic +z) → ``global_up`` (+y) → ``global_rotation`` (revolute +x) →
``pelvis``; ``pelvis`` → spine → ``trunk`` → shoulder → ``upper_arm`` → elbow → ``forearm`` → ``wrist``; ``pelvis`` → hip → ``thigh`` → knee
→ ``shank`` → ankle → ``hind_foot`` (points ``ankle``, ``ball``, ``heel``) → mtp → ``fore_foot`` → ``toe``. Link frames are world-aligned at
q = 0 (x lateral, y up, z forward), origin at the proximal joint; every revolute axis is +x (the paper's positive, clockwise in Fig. 1);
zero pose: trunk up, limbs down, feet forward. Table 2's COM and inertia are in each link's DH frame (origin at the *distal* end, inertia
about it: Eq. 7a); :func:`link_inertial` converts them to URDF's (COM in the link frame, inertia about the COM).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yourdfpy

from ..params import PaperParameters, load_parameters

__all__ = ["build_urdf", "urdf_string", "write_urdf", "dh_zero_pose_frames", "link_inertial", "ROBOT_NAME"]

ROBOT_NAME = "human2d_10dof"

#: URDF link carried by each joint (for the three global joints: virtual links).
_GLOBAL_LINKS = {"global_forward": "forward_slider", "global_up": "up_slider", "global_rotation": "pelvis"}
#: Visual radius (m) by segment. Drawn, and the radius of the segment's capsule in the
#: body–box clearance constraint (:mod:`fatigue_posture.body.clearance`).
_VISUAL_RADIUS = {"spine": 0.12, "humerus": 0.045, "radius_ulna": 0.04, "femur": 0.075, "tibia_fibula": 0.055,
                  "metatarsals": 0.035, "phalanges": 0.03}
_HEAD_RADIUS_M = 0.11  # drawn, and a sphere of the clearance constraint
_DIGITS = 12  # rounding of exported numbers (removes float noise like 0.38699999999999996)


def _rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def dh_zero_pose_frames(params: PaperParameters) -> dict[str, np.ndarray]:
    """Joint name → world pose (4×4) of its DH frame at q = 0, Eq. (1). Frame ``i`` of Table 1 sits at the distal end of link ``i``:
    ``A_i = A_parent · Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)``."""
    frames: dict[str, np.ndarray] = {"world": np.eye(4)}
    for j in params.joints:
        t = _origin(rot=_rz(j.dh_theta) @ _rx(j.dh_alpha))
        t[:3, 3] = [j.dh_a * math.cos(j.dh_theta), j.dh_a * math.sin(j.dh_theta), j.dh_d]
        frames[j.name] = frames[j.dh_parent] @ t
    return frames


def link_inertial(params: PaperParameters, joint_name: str) -> tuple[np.ndarray, float, np.ndarray]:
    """COM (link frame, m), mass (kg) and inertia about the COM (link axes, kg·m²).

    The link frame is world-aligned at q = 0 with its origin at the proximal end (the parent DH frame's origin). With R the rotation of the
    DH frame at q = 0 (DH axes → link axes), c_dh the Table 2 COM and I_O the Table 2 inertia about the DH origin O (the distal end):

        c_link = (O − P) + R c_dh                 (P: proximal end)
        I_com  = R I_O Rᵀ − m (|d|² E − d dᵀ),    d = R c_dh   (parallel axis)
    """
    joint = params.joint(joint_name)
    seg = params.segments[joint.segment]
    frames = dh_zero_pose_frames(params)
    own, parent = frames[joint.name], frames[joint.dh_parent]
    rot = own[:3, :3]
    d = rot @ np.asarray(seg.com_dh)
    com = own[:3, 3] - parent[:3, 3] + d
    i_origin = rot @ np.diag(seg.inertia_dh) @ rot.T
    i_com = i_origin - seg.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return com, seg.mass, i_com


def _round(a) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float), _DIGITS) + 0.0  # + 0.0 drops -0.0


def _origin(xyz=(0.0, 0.0, 0.0), rot: np.ndarray | None = None) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    t[:3, 3] = _round(xyz)
    return t


def _visual(name: str, material: str, origin: np.ndarray, geometry: yourdfpy.Geometry, rgba) -> yourdfpy.Visual:
    return yourdfpy.Visual(name=name, origin=origin, geometry=geometry,
                           material=yourdfpy.Material(name=material, color=yourdfpy.Color(rgba=np.array(rgba, float))))


def _cylinder_visual(name: str, start: np.ndarray, end: np.ndarray, radius: float, rgba) -> yourdfpy.Visual:
    """A cylinder from ``start`` to ``end`` (link frame); URDF cylinders lie along z."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    u = axis / length
    # rotation taking +z to u, for u in the (y, z) plane: a rotation about x
    angle = math.atan2(-u[1], u[2])
    return _visual(name, f"{name}_material", _origin((start + end) / 2, _rx(angle) if abs(angle) > 0 else None),
                   yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=radius, length=round(length, _DIGITS))), rgba)


_BODY_RGBA = (0.85, 0.65, 0.5, 1.0)
_BOX_RGBA = (0.6, 0.4, 0.2, 1.0)


def _joint(params: PaperParameters, frames: dict[str, np.ndarray], link_of: dict[str, str], j) -> yourdfpy.Joint:
    """The URDF joint of parameter-file joint ``j``, at the proximal end of its link."""
    parent_link = "world" if j.dh_parent == "world" else link_of[j.dh_parent]
    # origin of this joint = proximal end of its link = origin of the parent DH frame,
    # expressed in the parent link frame (world-aligned, at the parent's proximal end)
    p_parent_origin = np.zeros(3) if j.dh_parent == "world" else frames[params.joint(j.dh_parent).dh_parent][:3, 3]
    return yourdfpy.Joint(
        name=j.name, type=j.type, parent=parent_link, child=link_of[j.name], origin=_origin(frames[j.dh_parent][:3, 3] - p_parent_origin),
        axis=_round(frames[j.dh_parent][:3, 2]),  # the parent DH frame's z axis, in world = link axes at q = 0
        limit=yourdfpy.Limit(effort=max(abs(j.torque_lower), abs(j.torque_upper)), velocity=10.0,
                             lower=round(j.lower, _DIGITS), upper=round(j.upper, _DIGITS)))


def _link(params: PaperParameters, frames: dict[str, np.ndarray], name: str, j) -> yourdfpy.Link:
    """The URDF link moved by ``j``: Table 2's inertial (:func:`link_inertial`), a cylinder, and the head on the spine."""
    link = yourdfpy.Link(name=name)
    if not j.segment:
        return link
    seg = params.segments[j.segment]
    com, mass, inertia = link_inertial(params, j.name)
    link.inertial = yourdfpy.Inertial(origin=_origin(com), mass=mass, inertia=_round(inertia))
    tip = frames[j.name][:3, 3] - frames[j.dh_parent][:3, 3]
    link.visuals.append(_cylinder_visual(f"{link.name}_visual", np.zeros(3), tip, _VISUAL_RADIUS[seg.name], _BODY_RGBA))
    if seg.name == "spine":
        head = tip + np.array([0.0, _HEAD_RADIUS_M * 1.1, 0.0])
        sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=_HEAD_RADIUS_M))
        link.visuals.append(_visual("head_visual", "head_material", _origin(head), sphere, _BODY_RGBA))
    return link


def build_urdf(params: PaperParameters | None = None) -> yourdfpy.URDF:
    """The human model as a :class:`yourdfpy.URDF` (no meshes: cylinders, a sphere and a box); default the paper's parameters."""
    params = params or load_parameters()
    frames = dh_zero_pose_frames(params)
    link_of = {j.name: (_GLOBAL_LINKS.get(j.name) or params.segments[j.segment].link) for j in params.joints}
    links = [yourdfpy.Link(name="world"), *(_link(params, frames, link_of[j.name], j) for j in params.joints)]
    joints = [_joint(params, frames, link_of, j) for j in params.joints]

    def point(name: str, parent_joint: str, xyz) -> yourdfpy.Link:
        links.append(yourdfpy.Link(name=name))
        joints.append(yourdfpy.Joint(name=f"{name}_point", type="fixed", parent=link_of[parent_joint], child=name, origin=_origin(xyz)))
        return links[-1]

    def tip_of(joint_name: str) -> np.ndarray:
        j = params.joint(joint_name)
        return frames[j.name][:3, 3] - frames[j.dh_parent][:3, 3]

    wrist = point("wrist", "elbow", tip_of("elbow"))
    point("toe", "mtp", tip_of("mtp"))
    foot = params.foot
    point("ankle", "ankle", (0.0, 0.0, 0.0))
    point("ball", "ankle", tip_of("ankle"))
    point("heel", "ankle", (0.0, 0.0, foot.heel_z - foot.ankle_z))
    # the box size of the parameter file's task (x lateral, y up, z forward); the mass is a task input
    box_size = (params.task.box_width, params.task.box_height, params.task.box_depth)
    box = yourdfpy.Geometry(box=yourdfpy.Box(size=_round(box_size)))
    wrist.visuals.append(_visual("box_visual", "box_material", _origin(), box, _BOX_RGBA))
    robot = yourdfpy.Robot(name=ROBOT_NAME, links=links, joints=joints)
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


def urdf_string(params: PaperParameters | None = None) -> str:
    """The exported URDF as text (what :func:`write_urdf` writes)."""
    from lxml import etree

    tree = build_urdf(params).write_xml()
    return etree.tostring(tree, xml_declaration=True, pretty_print=True, encoding="utf-8").decode("utf-8")


def write_urdf(path: str | Path, params: PaperParameters | None = None) -> Path:
    """Write the URDF to ``path`` (parents created; atomically: :func:`~fatigue_posture.io.atomic_write_text`)."""
    from ..io import atomic_write_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, urdf_string(params))
