"""Exact, differentiable statics of a held posture, as named CasADi functions.

For a posture held still the joint torques are (Section 3.1, Eq. 2 with the inertia term zero)

    τ(q, m) = ∂V/∂q − J_cᵀ f_c − J_ωᵀ M_c,   V(q, m) = −Σ_i m_i g·c_i(q) − m g·p_wrist(q),

g = (0, −9.81, 0) m/s², c_i the COM of link i, m the box mass (a vertical force at the wrist, Section 4.3.5), (f_c, M_c) the ground reaction
on the hind foot: force (0, f_y, f_z) N at the ankle point, moment M_c (N·m) about x. As in the paper's active–passive foot–ground model it
is the wrench that zeroes the generalized forces of the global joints (q1, q2, q3). The centre of pressure (the ZMP) is where it has no
moment: ``z_zmp = z_c − (M_c + (y_c − y_ground) f_z) / f_y``.

Built symbolically from the Pinocchio ``Model`` (any tree of 1-DOF revolute or prismatic joints). The PyPI ``pin`` wheels have no
``pinocchio.casadi``; when it is importable (``backend="auto"``) its forward kinematics is used instead of ours. Tests compare both with
numeric Pinocchio.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial
from typing import Any
from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..errors import InputError
from .clearance import Capsule, body_capsules, capsule_clearance, rectangle_signed_distance
from .model import GLOBAL_JOINTS, LATERAL_AXIS, PLANE_AXES, SEGMENT_LINKS, HumanModel

__all__ = ["Statics", "StaticsResult", "build_statics", "feet_on_ground_posture", "pinocchio_casadi_available", "joint_placements",
           "frame_placement", "ground_wrench_basis", "ground_reaction", "resolve_backend", "configuration_in_pinocchio_order"]


def pinocchio_casadi_available() -> bool:
    """True when ``pinocchio.casadi`` can be imported (not in the PyPI wheels)."""
    try:
        import pinocchio.casadi  # noqa: F401
    except ImportError:
        return False
    return True


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues: R = I + sin θ K + (1 − cos θ) K², K = [axis]×."""
    k = ca.SX(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _joint_motion(jmodel, q: ca.SX) -> tuple[ca.SX, ca.SX, np.ndarray, bool]:
    """Rotation, translation, local axis and revolute flag of a 1-DOF joint."""
    short = jmodel.shortname()
    kind = short.removeprefix("JointModel")
    if kind in ("RX", "RY", "RZ", "PX", "PY", "PZ"):
        axis = np.eye(3)["XYZ".index(kind[1])]
    elif kind in ("RevoluteUnaligned", "PrismaticUnaligned"):
        axis = np.asarray(jmodel.extract().axis, dtype=float)
    else:
        raise InputError(f"unsupported joint type {short}: only 1-DOF revolute or prismatic joints")
    if kind[0] == "R":  # revolute
        return _rotation(axis, q), ca.SX.zeros(3), axis, True
    return ca.SX.eye(3), ca.SX(axis) * q, axis, False


def joint_placements(model: pin.Model, q_pin: ca.SX, backend: str = "native"):
    """World rotation, translation, joint axis and revolute flag of every joint of ``model`` at ``q_pin`` (Pinocchio order). ``backend``
    ``"native"`` (ours) or ``"pinocchio-casadi"``; both give the same numbers."""
    n = model.njoints
    rot, pos, revolute = [ca.SX.eye(3)] * n, [ca.SX.zeros(3)] * n, [False] * n
    axes: list[Any] = [None] * n
    if backend != "native":
        import pinocchio.casadi as cpin

        cmodel = cpin.Model(model)
        cdata = cmodel.createData()
        cpin.forwardKinematics(cmodel, cdata, q_pin)
        rot, pos = [cdata.oMi[i].rotation for i in range(n)], [cdata.oMi[i].translation for i in range(n)]
    for i in range(1, n):
        jm, parent = model.joints[i], model.parents[i]
        r_j, p_j, axis, revolute[i] = _joint_motion(jm, q_pin[jm.idx_q])
        if backend != "native":  # the joint axis is constant in the joint frame: world axis = R_i · axis
            axes[i] = rot[i] @ ca.SX(axis)
            continue
        r_fixed = rot[parent] @ ca.SX(model.jointPlacements[i].rotation)
        rot[i] = r_fixed @ r_j
        pos[i] = pos[parent] + rot[parent] @ ca.SX(model.jointPlacements[i].translation) + r_fixed @ p_j
        axes[i] = r_fixed @ ca.SX(axis)
    return rot, pos, axes, revolute


_joint_placements_native = partial(joint_placements, backend="native")  # our kinematics alone (a test calls it)


def frame_placement(model: pin.Model, rot, pos, frame_id: int):
    """World rotation and position of frame ``frame_id`` from the joint placements of :func:`joint_placements`."""
    f = model.frames[frame_id]
    j = f.parentJoint
    return rot[j] @ ca.SX(f.placement.rotation), pos[j] + rot[j] @ ca.SX(f.placement.translation)


def configuration_in_pinocchio_order(model: HumanModel, q: ca.SX) -> ca.SX:
    """A project-order configuration (symbolic) rearranged into Pinocchio's order."""
    q_pin = ca.SX.zeros(model.pin_model.nq)
    for k, iq in enumerate(model.idx_q):
        q_pin[iq] = q[k]
    return q_pin


def ground_wrench_basis(model: HumanModel, q: ca.SX, p_c: ca.SX, axes, revolute) -> ca.SX:
    """``B`` (n × 3): generalized forces of a unit ground force (z, y) at ``p_c`` and a unit moment about x. Columns: the contact point's
    linear Jacobian rows z and y and the lateral component of the world axes of the revolute joints that support the contact frame; a ground
    wrench ``w = (f_z, f_y, M_x)`` acts as ``B w``."""
    pm = model.pin_model
    jac_lin = ca.jacobian(p_c, q)  # 3 × n
    jac_ang = ca.SX.zeros(3, model.nq)
    supports = set(pm.supports[pm.frames[model.frame_ids[model.contact_frame]].parentJoint])
    for k, iq in enumerate(model.idx_q):
        jid = next(i for i in range(1, pm.njoints) if pm.joints[i].idx_q == iq)
        if jid in supports and revolute[jid]:
            jac_ang[:, k] = axes[jid]
    z_ax, y_ax = PLANE_AXES
    return ca.horzcat(jac_lin[z_ax, :].T, jac_lin[y_ax, :].T, jac_ang[LATERAL_AXIS, :].T)


def resolve_backend(backend: str) -> str:
    """``backend`` checked; ``"auto"`` is ``"pinocchio-casadi"`` when it is importable, else ``"native"``."""
    if backend not in ("auto", "native", "pinocchio-casadi"):
        raise InputError(f"backend must be auto, native or pinocchio-casadi (got {backend!r})")
    if backend == "auto":
        return "pinocchio-casadi" if pinocchio_casadi_available() else "native"
    return backend


def ground_reaction(model: HumanModel, q: ca.SX, rot, pos, axes, revolute, tau_free: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(tau, wrench, zmp_z)``: the torques with the ground wrench that zeroes the global joints' generalized forces.
    ``wrench = (f_z, f_y, M_x)`` on the contact frame (force at its origin, moment about x), ``tau = tau_free − B wrench``
    (:func:`ground_wrench_basis`) and the centre of pressure ``z_zmp = z_c − (M_x + (y_c − y_ground) f_z)/f_y`` (module docstring)."""
    _, p_c = frame_placement(model.pin_model, rot, pos, model.frame_ids[model.contact_frame])
    basis = ground_wrench_basis(model, q, p_c, axes, revolute)  # n × 3
    glob = [model.index(name) for name in GLOBAL_JOINTS]
    wrench = ca.solve(basis[glob, :], tau_free[glob])
    tau = tau_free - basis @ wrench
    fz, fy, moment = wrench[0], wrench[1], wrench[2]
    z_ax, y_ax = PLANE_AXES
    zmp = p_c[z_ax] - (moment + (p_c[y_ax] - model.params.foot.ground_y) * fz) / fy
    return tau, wrench, zmp


def _potential_forces(model: HumanModel, q: ca.SX, m_box: ca.SX, rot, pos) -> tuple[ca.SX, ca.SX, float]:
    """``(tau_free, com, body_mass)``: ``∂V/∂q`` of the links' and the box's weight, their COM, the links' mass (kg)."""
    pm, g = model.pin_model, ca.SX(model.gravity)
    body_mass, weighted, potential = 0.0, ca.SX.zeros(3), ca.SX(0)
    for i in range(1, pm.njoints):
        inertia = pm.inertias[i]
        if inertia.mass == 0.0:
            continue
        c = pos[i] + rot[i] @ ca.SX(inertia.lever)
        body_mass += inertia.mass
        weighted += inertia.mass * c
        potential -= inertia.mass * ca.dot(g, c)
    _, p_wrist = frame_placement(pm, rot, pos, model.frame_ids[model.wrist_frame])
    potential -= m_box * ca.dot(g, p_wrist)
    return ca.gradient(potential, q), (weighted + m_box * p_wrist) / (body_mass + m_box), body_mass


@dataclass(frozen=True)
class StaticsResult:
    """Numeric statics of one posture (SI units).

    Attributes:
        torques: joint name → torque (N·m) or force (N) with the ground reaction applied (global entries vanish).
        torques_without_ground: same, before the ground reaction.
        frames: point name → {"z": m, "y": m}.
        com: combined body + box centre of mass {"z": m, "y": m}.
        zmp_z_m: centre of pressure on the ground, m.
        ground_reaction: {"fz": N, "fy": N, "moment": N·m about x at the ankle}.
        segment_angles_rad: segment → absolute angle about +x from its zero-pose direction, rad.
    """

    q: dict
    box_mass_kg: float
    torques: dict
    torques_without_ground: dict
    frames: dict
    com: dict
    zmp_z_m: float
    ground_reaction: dict
    segment_angles_rad: dict

    def to_json_dict(self) -> dict:
        return asdict(self)


class Statics:
    """Named CasADi functions of the held-posture statics of a :class:`HumanModel`.

    Functions (q in the project's configuration order, m the box mass in kg), with exact derivatives (CasADi AD):

    * ``statics(q, m) → (tau, grf, zmp_z, com, tau_free)``: torques with the ground reaction (N·m / N), ground wrench ``[fz, fy, moment]``
      (N, N, N·m about x at the contact point), ZMP z (m), combined COM ``[z, y]`` (m), torques without the ground reaction.
    * ``frames(q) → p``: 2 × n point positions ``[z; y]`` (m), columns in :attr:`frame_names` order.
    * ``segment_angles(q) → theta``: absolute segment angles (rad).
    * ``body_points(q) → p``: 2 × N sample points ``[z; y]`` (m) on the body capsules' axes (:mod:`.clearance`),
      labelled by :attr:`clearance_entries`, with radii :attr:`clearance_radii`.
    * ``clearance(q, box_center, box_size) → c``: per sample point, its signed distance to the level box
      rectangle (centre ``[z, y]``, size ``[depth, height]``, m) minus its capsule's radius; ≥ 0 means clear.
    """

    def __init__(self, model: HumanModel, backend: str = "auto"):
        self.backend = backend = resolve_backend(backend)
        self.model = model
        q, m_box = ca.SX.sym("q", model.nq), ca.SX.sym("m")
        rot, pos, axes, revolute = joint_placements(model.pin_model, configuration_in_pinocchio_order(model, q), backend)
        tau_free, com, body_mass = _potential_forces(model, q, m_box, rot, pos)
        tau, wrench, zmp = ground_reaction(model, q, rot, pos, axes, revolute, tau_free)
        z_ax, y_ax = PLANE_AXES
        self.body_mass = float(body_mass)
        self.statics = ca.Function("statics", [q, m_box], [tau, wrench, zmp, ca.vertcat(com[z_ax], com[y_ax]), tau_free],
                                   ["q", "m"], ["tau", "grf", "zmp_z", "com", "tau_free"])
        self._points(model, q, rot, pos)
        self._clearance(model, q, rot, pos)

    def _points(self, model: HumanModel, q: ca.SX, rot, pos) -> None:
        """``frames`` (the named points) and ``segment_angles`` (absolute, about +x)."""
        pm, (z_ax, y_ax) = model.pin_model, PLANE_AXES
        self.frame_names, self.segment_names = tuple(model.frame_ids), tuple(SEGMENT_LINKS)
        pts = [frame_placement(pm, rot, pos, model.frame_ids[name])[1] for name in self.frame_names]
        rots = [frame_placement(pm, rot, pos, model.segment_frame_ids[s])[0] for s in self.segment_names]
        self.frames = ca.Function("frames", [q], [ca.horzcat(*[ca.vertcat(p[z_ax], p[y_ax]) for p in pts])], ["q"], ["p"])
        angles = ca.vertcat(*[ca.atan2(r[2, 1], r[1, 1]) for r in rots])
        self.segment_angles = ca.Function("segment_angles", [q], [angles], ["q"], ["theta"])

    def _clearance(self, model: HumanModel, q: ca.SX, rot, pos) -> None:
        """``body_points`` on the capsule axes and their ``clearance`` from the box (:mod:`.clearance`)."""
        z_ax, y_ax = PLANE_AXES
        self.capsules: tuple[Capsule, ...] = body_capsules(model)
        cols, radii, entries = [], [], []
        for cap in self.capsules:
            fractions = cap.fractions()
            for t in fractions:
                p = pos[cap.joint] + rot[cap.joint] @ ca.SX((1.0 - t) * np.asarray(cap.start) + t * np.asarray(cap.end))
                cols.append(ca.vertcat(p[z_ax], p[y_ax]))
                radii.append(cap.radius)
                entries.append(cap.name if len(fractions) == 1 else f"{cap.name} at {t:.0%} of its axis")
        body_pts = ca.horzcat(*cols) if cols else ca.SX(2, 0)
        box_c, box_s = ca.SX.sym("box_center", 2), ca.SX.sym("box_size", 2)
        clear = ca.SX(0, 1)
        if cols:
            clear = rectangle_signed_distance(body_pts[0, :].T - box_c[0], body_pts[1, :].T - box_c[1], 0.5 * box_s[0],
                                              0.5 * box_s[1]) - ca.SX(np.array(radii))
        self.clearance_entries = tuple(entries)
        self.clearance_radii = np.array(radii)
        self.body_points = ca.Function("body_points", [q], [body_pts], ["q"], ["p"])
        self.clearance = ca.Function("clearance", [q, box_c, box_s], [clear], ["q", "box_center", "box_size"], ["clearance"])

    def evaluate(self, q_in: ArrayLike, box_mass_kg: float) -> StaticsResult:
        """Numeric statics of posture ``q`` (configuration order) with a box of ``box_mass_kg`` kg."""
        q = np.asarray(q_in, dtype=float).reshape(-1)
        if q.shape != (self.model.nq,):
            raise InputError(f"q must have {self.model.nq} values, got {q.size}")
        tau, grf, zmp, com, tau_free = (np.asarray(v).reshape(-1) for v in self.statics(q, box_mass_kg))
        p, theta = np.asarray(self.frames(q)), np.asarray(self.segment_angles(q)).reshape(-1)
        return StaticsResult(
            q=self.model.q_dict(q), box_mass_kg=float(box_mass_kg), torques=self.model.q_dict(tau),
            torques_without_ground=self.model.q_dict(tau_free),
            frames={n: {"z": float(p[0, k]), "y": float(p[1, k])} for k, n in enumerate(self.frame_names)},
            com={"z": float(com[0]), "y": float(com[1])}, zmp_z_m=float(zmp[0]),
            ground_reaction={"fz": float(grf[0]), "fy": float(grf[1]), "moment": float(grf[2])},
            segment_angles_rad={n: float(v) for n, v in zip(self.segment_names, theta)})

    def box_clearance(self, q: ArrayLike, box_center: Sequence[float], box_size: Sequence[float]) -> dict[str, float]:
        """Capsule → exact clearance from the box (m, negative: overlap), by numeric Pinocchio (the re-check)."""
        return capsule_clearance(self.model, self.capsules, np.asarray(q, dtype=float).reshape(-1), box_center, box_size)


def build_statics(model: HumanModel, backend: str = "auto") -> Statics:
    """The named CasADi statics functions of ``model`` (see :class:`Statics`): built, or read from the per-user cache
    (:mod:`fatigue_posture.cache`, keyed by the model's :attr:`~.model.HumanModel.fingerprint`, its body capsules — the URDF's collision
    geometry, which Pinocchio's model does not hold — and the backend: about 5 ms instead of about 35 ms)."""
    from ..cache import cached
    backend = resolve_backend(backend)
    capsules = body_capsules(model)
    return cached("statics", (model.fingerprint, repr(capsules), backend), lambda: Statics(model, backend=backend), _saved_statics,
                  lambda data: _restored_statics(model, backend, capsules, data))


#: the CasADi functions of a :class:`Statics`, as saved in the cache
_STATICS_FUNCTIONS = ("statics", "frames", "segment_angles", "body_points", "clearance")


def _saved_statics(st: Statics) -> bytes:
    """The built parts of ``st`` as bytes (:func:`fatigue_posture.cache.saved_functions`)."""
    from ..cache import saved_functions
    return saved_functions({name: getattr(st, name) for name in _STATICS_FUNCTIONS}, body_mass=st.body_mass, frame_names=st.frame_names,
                           segment_names=st.segment_names, clearance_entries=st.clearance_entries,
                           clearance_radii=st.clearance_radii.tolist())


def _restored_statics(model: HumanModel, backend: str, capsules, data: bytes) -> Statics:
    """A :class:`Statics` of ``model`` from :func:`_saved_statics`'s bytes (raises on anything else: the cache rebuilds it)."""
    from ..cache import restored_functions
    functions, saved = restored_functions(data, {name: name for name in _STATICS_FUNCTIONS})
    st = Statics.__new__(Statics)
    st.backend, st.model, st.body_mass, st.capsules = backend, model, float(saved["body_mass"]), capsules
    st.frame_names, st.segment_names = tuple(saved["frame_names"]), tuple(saved["segment_names"])
    st.clearance_entries, st.clearance_radii = tuple(saved["clearance_entries"]), np.array(saved["clearance_radii"], float)
    for name, function in functions.items():
        setattr(st, name, function)
    radii = [cap.radius for cap in capsules for _ in cap.fractions()]
    if not np.array_equal(st.clearance_radii, radii) or st.statics.size1_in(0) != model.nq:
        raise ValueError("cache entry does not fit the model")
    return st


def feet_on_ground_posture(model: HumanModel, q: Mapping[str, float]) -> np.ndarray:
    """Configuration (project order) of ``q`` (joint name → value, others 0) with q1, q2 putting the ankle point
    at the parameter file's (z, y) = (ankle_z, ground_y)."""
    vec = np.array([float(q.get(n, 0.0)) for n in model.joint_names])
    pm = model.pin_model
    data = pm.createData()
    i_fwd, i_up = model.index(GLOBAL_JOINTS[0]), model.index(GLOBAL_JOINTS[1])
    vec[i_fwd] = vec[i_up] = 0.0
    pin.framesForwardKinematics(pm, data, model.to_pinocchio(vec))
    p = data.oMf[model.frame_ids[model.contact_frame]].translation
    foot = model.params.foot
    vec[i_fwd] = foot.ankle_z - p[PLANE_AXES[0]]
    vec[i_up] = foot.ground_y - p[PLANE_AXES[1]]
    return vec

