"""Build the paper's planar 10-DOF human model as a URDF (with yourdfpy).

The kinematic tree follows Table 1 of the paper and the mass data Table 2,
both read from the parameter file:

* ``world`` --prismatic ``global_forward`` (+z)--> ``forward_slider``
  --prismatic ``global_up`` (+y)--> ``up_slider``
  --revolute ``global_rotation`` (+x)--> ``pelvis``;
* spine–arm branch: ``pelvis`` --``spine``--> ``trunk`` --``shoulder``-->
  ``upper_arm`` --``elbow``--> ``forearm`` --fixed--> ``wrist``;
* leg branch: ``pelvis`` --``hip``--> ``thigh`` --``knee``--> ``shank``
  --``ankle``--> ``hind_foot`` --``mtp``--> ``fore_foot`` --fixed--> ``toe``;
  point frames ``ankle``, ``ball`` and ``heel`` are fixed to ``hind_foot``.

URDF link frames are world-aligned at q = 0 (x lateral, y up, z forward) with
their origin at the proximal joint; every revolute axis is +x, so a positive
angle is the paper's positive (clockwise in Fig. 1) direction. The zero pose
is the one Table 1 gives: trunk straight up, arms and legs straight down,
feet pointing forward.

Table 2 gives COM and inertia in the DH frame of each link, whose origin is
the *distal* end of the link, and the inertia is about that origin (the
pseudo-inertia convention of Eq. 7a). URDF wants the COM in the link frame
and the inertia about the COM, so :func:`link_inertial` moves the COM to the
proximal origin, rotates the tensor from DH axes to link axes and applies the
parallel-axis theorem.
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
    """World pose (4×4) of every DH frame at q = 0, Eq. (1).

    Frame ``i`` of Table 1 sits at the distal end of link ``i``:
    ``A_i = A_parent · Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)``.

    Returns:
        joint name → homogeneous transform from DH frame to world.
    """
    frames: dict[str, np.ndarray] = {"world": np.eye(4)}
    for j in params.joints:
        t = np.eye(4)
        t[:3, :3] = _rz(j.dh_theta) @ _rx(j.dh_alpha)
        t[:3, 3] = [j.dh_a * math.cos(j.dh_theta), j.dh_a * math.sin(j.dh_theta), j.dh_d]
        frames[j.name] = frames[j.dh_parent] @ t
    return frames


def link_inertial(params: PaperParameters, joint_name: str) -> tuple[np.ndarray, float, np.ndarray]:
    """COM (link frame, m), mass (kg) and inertia about the COM (link axes, kg·m²).

    The link frame of ``joint_name`` is world-aligned at q = 0 with its origin
    at the proximal end, i.e. at the origin of the parent DH frame. With R the
    rotation of the DH frame at q = 0 (DH axes → link axes), c_dh the Table 2
    COM and I_O the Table 2 inertia about the DH origin O (the distal end):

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
    p_proximal = frames[j.dh_parent][:3, 3]
    p_parent_origin = np.zeros(3)
    if j.dh_parent != "world":
        p_parent_origin = frames[params.joint(j.dh_parent).dh_parent][:3, 3]
    # joint axis = DH z axis of the parent frame, in world = link axes at q = 0
    axis = _round(frames[j.dh_parent][:3, 2])
    return yourdfpy.Joint(
        name=j.name, type=j.type, parent=parent_link, child=link_of[j.name], origin=_origin(p_proximal - p_parent_origin),
        axis=axis,
        limit=yourdfpy.Limit(effort=max(abs(j.torque_lower), abs(j.torque_upper)), velocity=10.0,
                             lower=round(j.lower, _DIGITS), upper=round(j.upper, _DIGITS)),
    )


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
    """Build the human model as a :class:`yourdfpy.URDF` from the parameter file.

    Args:
        params: parameters (default: the paper's).

    Returns:
        The URDF model (no meshes; simple cylinders, a sphere and a box).
    """
    params = params or load_parameters()
    frames = dh_zero_pose_frames(params)
    link_of = {j.name: (_GLOBAL_LINKS.get(j.name) or params.segments[j.segment].link) for j in params.joints}
    links = [yourdfpy.Link(name="world")]
    joints = []
    for j in params.joints:
        joints.append(_joint(params, frames, link_of, j))
        links.append(_link(params, frames, link_of[j.name], j))

    def point(name: str, parent_joint: str, xyz) -> yourdfpy.Link:
        links.append(yourdfpy.Link(name=name))
        joints.append(
            yourdfpy.Joint(name=f"{name}_point", type="fixed", parent=link_of[parent_joint], child=name, origin=_origin(xyz))
        )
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
    """Write the URDF to ``path`` (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(urdf_string(params), encoding="utf-8")
    return path
