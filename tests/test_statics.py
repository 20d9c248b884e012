"""Symbolic statics against numeric Pinocchio, physical identities, derivatives and redundancy."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from fatigue_posture.body.model import GLOBAL_JOINTS
from fatigue_posture.body.statics import build_statics, feet_on_ground_posture, pinocchio_casadi_available
from conftest import random_postures, ur5_urdf_path

N_POSTURES = 25
BOX_MASSES = (0.0, 25.5)


def pinocchio_reference(model, q, m_box):
    """Numeric Pinocchio: rnea with the box force, frame Jacobian, 3×3 balance solve."""
    pm = model.pin_model
    data = pm.createData()
    qp = model.to_pinocchio(q)
    zero = np.zeros(pm.nv)
    pin.framesForwardKinematics(pm, data, qp)
    fext = pin.StdVec_Force()
    for _ in range(pm.njoints):
        fext.append(pin.Force.Zero())
    wrist = pm.frames[model.frame_ids["wrist"]]
    f_world = m_box * pm.gravity.linear  # box weight, N
    o_mi = data.oMi[wrist.parentJoint]
    p_local = wrist.placement.translation
    f_local = o_mi.rotation.T @ f_world
    fext[wrist.parentJoint] = pin.Force(f_local, np.cross(p_local, f_local))
    tau_free_pin = pin.rnea(pm, data, qp, zero, zero, fext)
    tau_free = model.from_pinocchio(tau_free_pin)
    cid = model.frame_ids["ankle"]
    jac = pin.computeFrameJacobian(pm, data, qp, cid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    jac = jac[:, list(model.idx_q)]  # columns in project order
    basis = np.column_stack([jac[2], jac[1], jac[3]])  # fz, fy (linear z, y), moment about x
    glob = [model.index(n) for n in GLOBAL_JOINTS]
    wrench = np.linalg.solve(basis[glob], tau_free[glob])
    tau = tau_free - basis @ wrench
    com_body = pin.centerOfMass(pm, data, qp)
    return tau, tau_free, wrench, com_body, data


@pytest.mark.parametrize("m_box", BOX_MASSES)
def test_torques_and_ground_reaction_match_pinocchio(model, statics, m_box):
    for q in random_postures(model, N_POSTURES, seed=1):
        tau_ref, tau_free_ref, wrench_ref, _, _ = pinocchio_reference(model, q, m_box)
        tau, grf, _, _, tau_free = (np.asarray(v).ravel() for v in statics.statics(q, m_box))
        np.testing.assert_allclose(tau_free, tau_free_ref, atol=1e-9)
        np.testing.assert_allclose(grf, wrench_ref, atol=1e-9)
        np.testing.assert_allclose(tau, tau_ref, atol=1e-9)


def test_frames_and_com_match_pinocchio(model, statics):
    pm = model.pin_model
    for q in random_postures(model, N_POSTURES, seed=2):
        _, _, _, com_body, data = pinocchio_reference(model, q, 0.0)
        p = np.asarray(statics.frames(q))
        for k, name in enumerate(statics.frame_names):
            ref = data.oMf[model.frame_ids[name]].translation
            np.testing.assert_allclose(p[:, k], [ref[2], ref[1]], atol=1e-12)
        com = np.asarray(statics.statics(q, 0.0)[3]).ravel()
        np.testing.assert_allclose(com, [com_body[2], com_body[1]], atol=1e-12)
        # with a box: body COM and the box point mass at the wrist
        m_box = 10.0
        wrist = data.oMf[model.frame_ids["wrist"]].translation
        mb = model.body_mass
        expected = (mb * com_body + m_box * wrist) / (mb + m_box)
        com = np.asarray(statics.statics(q, m_box)[3]).ravel()
        np.testing.assert_allclose(com, [expected[2], expected[1]], atol=1e-12)
        theta = np.asarray(statics.segment_angles(q)).ravel()
        for k, seg in enumerate(statics.segment_names):
            r = data.oMf[model.segment_frame_ids[seg]].rotation
            np.testing.assert_allclose(r, pin.utils.rotate("x", theta[k]), atol=1e-12)
    assert pm.nq == 10


@pytest.mark.parametrize("m_box", BOX_MASSES)
def test_physical_identities(model, statics, m_box):
    weight = (model.body_mass + m_box) * -model.gravity[1]
    for q in random_postures(model, N_POSTURES, seed=3):
        r = statics.evaluate(q, m_box)
        # vertical ground reaction carries body and box; no horizontal load exists
        assert r.ground_reaction["fy"] == pytest.approx(weight, rel=1e-12)
        assert r.ground_reaction["fz"] == pytest.approx(0.0, abs=1e-9)
        # after balance the three global generalized forces vanish
        for name in GLOBAL_JOINTS:
            assert r.torques[name] == pytest.approx(0.0, abs=1e-9)
        # before balance q2 carries the whole weight
        assert r.torques_without_ground["global_up"] == pytest.approx(weight, rel=1e-12)
        # centre of pressure of a held posture = forward position of the combined COM
        assert r.zmp_z_m == pytest.approx(r.com["z"], abs=1e-9)


def test_body_mass_is_table_2(model, params):
    assert model.body_mass == pytest.approx(params.segment_mass_total, abs=1e-12)


def _fd_jacobian(fun, x, h=1e-6):
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.column_stack(cols)


def test_first_and_second_derivatives_match_finite_differences(model, statics):
    jac = statics.statics.jacobian()
    q_sym = ca.SX.sym("q", model.nq)
    m_sym = ca.SX.sym("m")
    tau_sym, _, zmp_sym, _, _ = statics.statics(q_sym, m_sym)
    hess_zmp = ca.Function("h", [q_sym, m_sym], [ca.hessian(zmp_sym, q_sym)[0]])
    grad_zmp = ca.Function("g", [q_sym, m_sym], [ca.gradient(zmp_sym, q_sym)])
    for q in random_postures(model, 5, seed=4):
        m = 12.0

        def tau_of(x):
            return np.asarray(statics.statics(x, m)[0]).ravel()

        out = jac(q, m, *statics.statics(q, m))
        dtau_dq = np.asarray(out[0])
        np.testing.assert_allclose(dtau_dq, _fd_jacobian(tau_of, q), atol=1e-6)
        dtau_dm = np.asarray(out[1]).ravel()
        fd_m = (tau_of_m := lambda mm: np.asarray(statics.statics(q, mm)[0]).ravel())(m + 1e-5) - tau_of_m(m - 1e-5)
        np.testing.assert_allclose(dtau_dm, fd_m / 2e-5, atol=1e-6)
        h = np.asarray(hess_zmp(q, m))
        fd_h = _fd_jacobian(lambda x: np.asarray(grad_zmp(x, m)).ravel(), q)
        np.testing.assert_allclose(h, fd_h, atol=1e-5)


def test_redundancy_q3_q4_q7_leaves_posture_unchanged(model, statics):
    i3, i4, i7 = (model.index(n) for n in ("global_rotation", "spine", "hip"))
    for q in random_postures(model, 10, seed=5):
        delta = 0.2
        q2 = q.copy()
        q2[i3] -= delta
        q2[i4] += delta
        q2[i7] += delta
        a, b = statics.evaluate(q, 20.0), statics.evaluate(q2, 20.0)
        np.testing.assert_allclose(np.asarray(statics.frames(q)), np.asarray(statics.frames(q2)), atol=1e-12)
        assert a.segment_angles_rad == pytest.approx(b.segment_angles_rad, abs=1e-12)
        assert a.torques == pytest.approx(b.torques, abs=1e-9)


def test_feet_on_ground_posture_places_the_ankle(model, statics, params):
    q = feet_on_ground_posture(model, {"spine": 0.4, "knee": 0.3, "ankle": 0.1, "hip": -0.2})
    f = statics.evaluate(q, 0.0).frames
    assert f["ankle"]["z"] == pytest.approx(params.foot.ankle_z, abs=1e-12)
    assert f["ankle"]["y"] == pytest.approx(params.foot.ground_y, abs=1e-12)


def test_symbolic_kinematics_of_another_robot_matches_pinocchio():
    """The symbolic forward kinematics is generic: UR5 (RY/RZ joints, rotated placements) from example-robot-data."""
    import casadi as ca
    from fatigue_posture.body.statics import _joint_placements_native

    path = ur5_urdf_path()
    pm = pin.buildModelFromUrdf(str(path))
    q = ca.SX.sym("q", pm.nq)
    rot, pos, axes, _ = _joint_placements_native(pm, q)
    fk = ca.Function("fk", [q], [ca.horzcat(*pos[1:]), ca.vertcat(*[ca.vec(r) for r in rot[1:]])])
    data = pm.createData()
    rng = np.random.default_rng(8)
    for _ in range(20):
        qn = rng.uniform(-np.pi, np.pi, pm.nq)
        pin.forwardKinematics(pm, data, qn)
        p, r = (np.asarray(v) for v in fk(qn))
        for i in range(1, pm.njoints):
            np.testing.assert_allclose(p[:, i - 1], data.oMi[i].translation, atol=1e-12)
            np.testing.assert_allclose(r[9 * (i - 1): 9 * i].reshape(3, 3, order="F"), data.oMi[i].rotation, atol=1e-12)


@pytest.mark.skipif(not pinocchio_casadi_available(), reason="pinocchio.casadi is not in the PyPI pin wheels")
def test_pinocchio_casadi_backend_agrees(model, statics):
    other = build_statics(model, backend="pinocchio-casadi")
    for q in random_postures(model, 5, seed=7):
        np.testing.assert_allclose(np.asarray(other.statics(q, 3.0)[0]), np.asarray(statics.statics(q, 3.0)[0]), atol=1e-9)


def test_bad_backend_is_rejected(model):
    with pytest.raises(ValueError, match="backend must be"):
        build_statics(model, backend="fast")


def test_body_capsules_come_from_the_urdf_geometry(model, statics, params):
    """Every non-arm link is a capsule with its URDF radius; the arm and the box are excluded."""
    caps = {c.name: c for c in statics.capsules}
    assert set(caps) == {"trunk", "head", "thigh", "shank", "hind_foot", "fore_foot"}
    assert {c.source for c in caps.values()} == {"visual"}  # the bundled URDF has no collision geometry
    assert caps["trunk"].radius == 0.12 and caps["head"].radius == 0.11 and caps["thigh"].radius == 0.075
    assert caps["trunk"].length == pytest.approx(params.segments["spine"].length)
    assert caps["head"].length == 0.0 and len(caps["head"].fractions()) == 1
    assert len(statics.clearance_entries) == statics.body_points.size_out(0)[1] == len(statics.clearance_radii)


def test_body_points_lie_on_the_segments(model, statics):
    """The trunk's first and last sample points are the pelvis and shoulder points (both CasADi functions)."""
    q = np.linspace(-0.2, 0.3, model.nq)
    pts = np.asarray(statics.body_points(q))
    frames = np.asarray(statics.frames(q))
    col = {n: k for k, n in enumerate(statics.frame_names)}
    rows = [k for k, e in enumerate(statics.clearance_entries) if e.startswith("trunk at")]
    np.testing.assert_allclose(pts[:, rows[0]], frames[:, col["pelvis"]], atol=1e-12)
    np.testing.assert_allclose(pts[:, rows[-1]], frames[:, col["shoulder"]], atol=1e-12)
