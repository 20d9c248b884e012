"""Inverse dynamics of a moving body with a box in the hands, feet on the ground: named CasADi functions.

For a motion ``q(t)`` with the feet fixed (Eq. 2 with its inertia terms), in Pinocchio's convention,
``τ_free = M(q) q̈ + C(q, q̇) q̇ + g(q) − J_wᵀ f_box``, ``f_box = −m (a_wrist − g)``: the box (m kg) is a point mass moving with the wrist
(its rotational inertia neglected: < 0.4 % of the body's about the ankle for a 0.30 m carton). The ground wrench and ZMP are the statics'
(:func:`~.statics.ground_reaction`); at rest this is the statics exactly. ``τ_free`` is a symbolic recursive Newton–Euler pass in world
coordinates (joint ``i``, parent ``p``, axis ``s_i``, origin ``o_i``, ``r = o_i − o_p``)::

    ω_i = ω_p + s_i q̇_i                          (revolute)
    α_i = α_p + ω_p × s_i q̇_i + s_i q̈_i          (revolute)
    a_i = a_p + α_p × r + ω_p × (ω_p × r)        (+ 2 ω_p × s_i q̇_i + s_i q̈_i, prismatic)

then back: each link's ``f = m (a_c − g)`` and ``I_c α + ω × I_c ω`` about its COM summed with the children's into ``(F_i, N_i)`` about
``o_i``; ``τ_i = s_i · N_i`` (revolute) or ``s_i · F_i`` (prismatic). Tests compare with numeric ``pinocchio.rnea`` (:mod:`.dynamics`), the
paper's Lagrangian (``tests/dh_reference``), the statics.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import InputError
from .model import PLANE_AXES, HumanModel
from .statics import configuration_in_pinocchio_order, frame_placement, ground_reaction, joint_placements, resolve_backend

__all__ = ["InverseDynamics", "build_inverse_dynamics"]


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class _Motion:
    """Forward pass: world angular velocity ``omega``, angular and linear acceleration of every joint origin."""

    def __init__(self, pm, pos, axes, revolute, vel: ca.SX, acc: ca.SX):
        zero = ca.SX.zeros(3)
        self.pos = pos
        omega, alpha, lin_acc = [zero] * pm.njoints, [zero] * pm.njoints, [zero] * pm.njoints
        for i in range(1, pm.njoints):
            p, iv = pm.parents[i], pm.joints[i].idx_v
            r = pos[i] - pos[p]
            s, v_i, a_i = axes[i], vel[iv], acc[iv]
            a_o = lin_acc[p] + _cross(alpha[p], r) + _cross(omega[p], _cross(omega[p], r))
            if revolute[i]:
                omega[i] = omega[p] + s * v_i
                alpha[i] = alpha[p] + _cross(omega[p], s * v_i) + s * a_i
                lin_acc[i] = a_o
            else:
                omega[i], alpha[i] = omega[p], alpha[p]
                lin_acc[i] = a_o + 2 * _cross(omega[p], s * v_i) + s * a_i
        self.omega, self.alpha, self.lin_acc = omega, alpha, lin_acc

    def point_acc(self, j: int, point: ca.SX) -> ca.SX:
        """World acceleration of a point moving with joint ``j``."""
        r = point - self.pos[j]
        return self.lin_acc[j] + _cross(self.alpha[j], r) + _cross(self.omega[j], _cross(self.omega[j], r))


def _free_torques(model: HumanModel, rot, pos, axes, revolute, motion: _Motion, m_box: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Backward pass: ``(tau_free, a_wrist)``, the generalized forces (project order) and the wrist's acceleration."""
    pm = model.pin_model
    g = ca.SX(model.gravity)
    zero = ca.SX.zeros(3)
    force, moment = [zero] * pm.njoints, [zero] * pm.njoints  # about each joint origin
    for i in range(1, pm.njoints):
        inertia = pm.inertias[i]
        if inertia.mass == 0.0:
            continue
        rc = rot[i] @ ca.SX(inertia.lever)
        f = inertia.mass * (motion.point_acc(i, pos[i] + rc) - g)
        i_world = rot[i] @ ca.SX(np.asarray(inertia.inertia)) @ rot[i].T
        n_c = i_world @ motion.alpha[i] + _cross(motion.omega[i], i_world @ motion.omega[i])
        force[i] = f
        moment[i] = n_c + _cross(rc, f)
    jw = pm.frames[model.frame_ids[model.wrist_frame]].parentJoint
    _, p_wrist = frame_placement(pm, rot, pos, model.frame_ids[model.wrist_frame])
    a_wrist = motion.point_acc(jw, p_wrist)
    f_box = m_box * (a_wrist - g)
    force[jw] = force[jw] + f_box
    moment[jw] = moment[jw] + _cross(p_wrist - pos[jw], f_box)
    for i in range(pm.njoints - 1, 0, -1):  # Pinocchio numbers children after their parents
        p = pm.parents[i]
        if p > 0:
            force[p] = force[p] + force[i]
            moment[p] = moment[p] + moment[i] + _cross(pos[i] - pos[p], force[i])
    tau_pin = [ca.dot(axes[i], moment[i] if revolute[i] else force[i]) for i in range(1, pm.njoints)]
    by_q = {pm.joints[i].idx_q: tau_pin[i - 1] for i in range(1, pm.njoints)}
    return ca.vertcat(*[by_q[iq] for iq in model.idx_q]), a_wrist


class InverseDynamics:
    """Named CasADi function of the inverse dynamics of a :class:`HumanModel` carrying a box.

    ``inverse_dynamics(q, qd, qdd, m) → (tau, grf, zmp_z, tau_free, wrist_acc)`` (configuration order, m in kg):
    as :class:`~.statics.Statics` ``statics`` (global torque entries vanish), and the wrist's acceleration
    ``[z, y]`` (m/s²). Exact derivatives by CasADi AD.
    """

    def __init__(self, model: HumanModel, backend: str = "auto"):
        self.model, self.backend, pm = model, resolve_backend(backend), model.pin_model
        if pm.nq != pm.nv:
            raise InputError("inverse dynamics needs 1-DOF joints only (nq = nv)")
        q, qd, qdd = (ca.SX.sym(name, model.nq) for name in ("q", "qd", "qdd"))
        m_box = ca.SX.sym("m")
        rot, pos, axes, revolute = joint_placements(pm, configuration_in_pinocchio_order(model, q), self.backend)
        motion = _Motion(pm, pos, axes, revolute, *(configuration_in_pinocchio_order(model, x) for x in (qd, qdd)))
        tau_free, a_wrist = _free_torques(model, rot, pos, axes, revolute, motion, m_box)
        tau, wrench, zmp = ground_reaction(model, q, rot, pos, axes, revolute, tau_free)
        z_ax, y_ax = PLANE_AXES
        self.inverse_dynamics = ca.Function(
            "inverse_dynamics", [q, qd, qdd, m_box], [tau, wrench, zmp, tau_free, ca.vertcat(a_wrist[z_ax], a_wrist[y_ax])],
            ["q", "qd", "qdd", "m"], ["tau", "grf", "zmp_z", "tau_free", "wrist_acc"])

    def torques(self, q, qd, qdd, box_mass_kg: float) -> np.ndarray:
        """Numeric joint torques with the ground reaction (N·m / N, configuration order)."""
        return np.asarray(self.inverse_dynamics(q, qd, qdd, box_mass_kg)[0]).ravel()


def build_inverse_dynamics(model: HumanModel, backend: str = "auto") -> InverseDynamics:
    """The named CasADi inverse-dynamics function of ``model`` (see :class:`InverseDynamics`): built, or read from the per-user cache
    (:mod:`fatigue_posture.cache`, keyed by the model's fingerprint and the backend: a few ms instead of about 75 ms)."""
    from ..cache import cached, saved_functions
    backend = resolve_backend(backend)
    return cached("inverse-dynamics", (model.fingerprint, backend), lambda: InverseDynamics(model, backend=backend),
                  lambda d: saved_functions({"inverse_dynamics": d.inverse_dynamics}), lambda data: _restored(model, backend, data))


def _restored(model: HumanModel, backend: str, data: bytes) -> InverseDynamics:
    """An :class:`InverseDynamics` of ``model`` from its saved function (raises on anything else: the cache rebuilds it)."""
    from ..cache import restored_functions
    function = restored_functions(data, {"inverse_dynamics": "inverse_dynamics"})[0]["inverse_dynamics"]
    if function.n_in() != 4 or function.size1_in(0) != model.nq:
        raise ValueError("cache entry does not fit the model")
    out = InverseDynamics.__new__(InverseDynamics)
    out.model, out.backend, out.inverse_dynamics = model, backend, function
    return out
