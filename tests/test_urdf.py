"""The exported URDF: up to date, consistent with Table 1/2, and read alike by yourdfpy and Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from fatigue_posture.body.model import default_urdf_path
from fatigue_posture.body.urdf import dh_zero_pose_frames, urdf_string

from conftest import random_postures


def test_committed_urdf_equals_fresh_export():
    committed = default_urdf_path().read_text(encoding="utf-8")
    assert committed == urdf_string(), "run: python scripts/export_urdf.py"


def test_zero_pose_follows_table_1(model, statics):
    """At q = 0 the trunk points up, arms and legs hang down, feet point forward."""
    r = statics.evaluate(np.zeros(model.nq), 0.0).frames
    p = model.params
    seg = p.segments
    assert r["shoulder"]["y"] - r["pelvis"]["y"] == pytest.approx(seg["spine"].length)
    assert r["shoulder"]["z"] == pytest.approx(r["pelvis"]["z"])
    assert r["shoulder"]["y"] - r["wrist"]["y"] == pytest.approx(seg["humerus"].length + seg["radius_ulna"].length)
    assert r["wrist"]["z"] == pytest.approx(0.0)
    assert r["pelvis"]["y"] - r["ankle"]["y"] == pytest.approx(seg["femur"].length + seg["tibia_fibula"].length)
    assert r["ball"]["z"] - r["ankle"]["z"] == pytest.approx(seg["metatarsals"].length)
    assert r["toe"]["z"] - r["ball"]["z"] == pytest.approx(seg["phalanges"].length)
    assert r["heel"]["z"] - r["ankle"]["z"] == pytest.approx(p.foot.heel_z - p.foot.ankle_z)
    assert r["ball"]["y"] == r["toe"]["y"] == r["heel"]["y"] == pytest.approx(r["ankle"]["y"])


def test_positive_angles_are_clockwise(model, statics):
    """A positive spine angle leans the trunk forward (+z); a positive knee angle swings the shank back."""
    q = np.zeros(model.nq)
    q[model.index("spine")] = 0.3
    q[model.index("knee")] = 0.3
    f = statics.evaluate(q, 0.0).frames
    assert f["shoulder"]["z"] > 0.1
    assert f["ankle"]["z"] < -0.1


def test_inertia_about_distal_end_is_table_2(model, params):
    """Moving the URDF inertia back to the distal end (DH origin) recovers Table 2 exactly."""
    frames = dh_zero_pose_frames(params)
    pm = model.pin_model
    for j in params.joints:
        if not j.segment:
            continue
        seg = params.segments[j.segment]
        inertia = pm.inertias[pm.getJointId(j.name)]
        assert inertia.mass == pytest.approx(seg.mass)
        distal = frames[j.name][:3, 3] - frames[j.dh_parent][:3, 3]
        d = inertia.lever - distal
        i_distal = inertia.inertia + inertia.mass * (d @ d * np.eye(3) - np.outer(d, d))
        rot = frames[j.name][:3, :3]  # DH axes -> link axes
        np.testing.assert_allclose(rot.T @ i_distal @ rot, np.diag(seg.inertia_dh), atol=1e-9)
        np.testing.assert_allclose(rot.T @ d, seg.com_dh, atol=1e-12)


def test_yourdfpy_forward_kinematics_equals_pinocchio(model):
    robot = yourdfpy.URDF.load(str(model.urdf_path), build_scene_graph=True, load_meshes=False)
    pm = model.pin_model
    data = pm.createData()
    points = ["wrist", "toe", "ankle", "ball", "heel", "trunk", "forearm", "shank"]
    for q in random_postures(model, 20, seed=11):
        robot.update_cfg(model.q_dict(q))
        pin.framesForwardKinematics(pm, data, model.to_pinocchio(q))
        for name in points:
            t_ydf = robot.get_transform(name, "world")
            fid = pm.getFrameId(name, pin.FrameType.BODY)
            np.testing.assert_allclose(t_ydf[:3, 3], data.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(t_ydf[:3, :3], data.oMf[fid].rotation, atol=1e-12)


def test_model_rejects_a_urdf_without_the_task_frames(tmp_path):
    from fatigue_posture.body.model import load_model

    bad = tmp_path / "bad.urdf"
    bad.write_text(urdf_string().replace('"heel"', '"heel2"'), encoding="utf-8")
    with pytest.raises(ValueError, match="heel"):
        load_model(bad)
