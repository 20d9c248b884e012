"""The three-angle posture family (body/family.py) against the statics' forward kinematics (itself checked against Pinocchio)."""

import numpy as np
import pytest

from fatigue_posture.body.family import FAMILY_COORDINATES, PostureFamily
from fatigue_posture.optimize.posture import posture_bounds
from fatigue_posture.task import Task


@pytest.fixture(scope="module")
def family(model, statics):
    fam = PostureFamily.of(model, statics)
    assert fam is not None
    return fam


@pytest.fixture(scope="module")
def bounds(model, params):
    return posture_bounds(model, Task.from_params(params))


def _frames(statics, q):
    p = np.asarray(statics.frames(q))
    return {n: p[:, k] for k, n in enumerate(statics.frame_names)}


def test_the_affine_link_model_is_the_forward_kinematics(family, statics, model):
    rng = np.random.default_rng(3)
    lo, hi = model.limits()
    Q = rng.uniform(np.maximum(lo, -3), np.minimum(hi, 3), size=(12, model.nq)).T
    mine = family.frame_positions(Q)
    for k in range(Q.shape[1]):
        ref = _frames(statics, Q[:, k])
        for name, pos in mine.items():
            assert np.max(np.abs(pos[:, k] - ref[name])) < 1e-12, name


def test_a_wrong_link_model_is_caught_by_the_forward_kinematics_check(family, statics, model):
    """The check PostureFamily.of runs (affine model vs forward kinematics) fails for a 1 cm longer forearm."""
    from dataclasses import replace

    wrong = PostureFamily(model, {**family.links, "forearm": replace(family.links["forearm"], length=family.links["forearm"].length + 0.01)},
                          family._pelvis0, family._pelvis_a, (family._ankle_target, family._ground_y))
    q = np.zeros(model.nq)
    assert np.max(np.abs(wrong.frame_positions(q[:, None])["wrist"][:, 0] - _frames(statics, q)["wrist"])) > 5e-3


@pytest.mark.parametrize("wrist", [(0.4, 1.05), (0.25, 0.9), (0.6, 1.2)])
def test_family_postures_hold_the_box_with_the_feet_flat(family, statics, model, bounds, wrist):
    """Every valid posture: wrist at the target, ankle at its ground point, ball and toe on the ground, joints in bounds."""
    lo, hi = bounds
    rng = np.random.default_rng(5)
    R = family.ranges(lo, hi)
    U = np.vstack([rng.uniform(*R[c], 400) for c in FAMILY_COORDINATES])
    Q, valid = family.postures(U, wrist, lo, hi)
    assert valid.any()
    foot = model.params.foot
    for b in range(2):
        for k in np.nonzero(valid[b])[0][:60]:
            q = Q[b, :, k]
            p = _frames(statics, q)
            assert np.allclose(p["wrist"], wrist, atol=1e-10)
            assert np.allclose(p["ankle"], (foot.ankle_z, foot.ground_y), atol=1e-10)
            assert abs(p["ball"][1] - foot.ground_y) < 1e-10 and abs(p["toe"][1] - foot.ground_y) < 1e-10
            assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
            assert np.allclose(family.coordinates(q), U[:, k], atol=1e-12)


def test_only_one_elbow_branch_respects_the_elbow_range(family, bounds):
    lo, hi = bounds
    U = np.array([[0.05], [0.0], [0.1]])
    Q, valid = family.postures(U, (0.4, 1.05), lo, hi)
    assert valid[:, 0].sum() == 1
    both, _ = family.postures(U, (0.4, 1.05), np.full_like(lo, -10.0), np.full_like(hi, 10.0))
    assert not np.allclose(both[0, :, 0], both[1, :, 0])  # the other branch exists, outside the elbow's range


def test_an_unreachable_wrist_gives_no_posture(family, bounds):
    lo, hi = bounds
    Q, valid = family.postures(np.zeros((3, 5)), (2.0, 1.0), lo, hi)
    assert not valid.any()


def test_the_redundancy_is_resolved_nearest_q3_zero(family, model, bounds):
    """q3 = 0 whenever the trunk and hip ranges allow it; canonical() moves an optimizer's q3 back, keeping the statics."""
    lo, hi = bounds
    U = np.array([[0.1], [0.0], [0.3]])
    Q, valid = family.postures(U, (0.4, 1.05), lo, hi)
    b = int(np.argmax(valid[:, 0]))
    q = Q[b, :, 0]
    k3, k4, k7 = (model.index(n) for n in ("global_rotation", "spine", "hip"))
    assert q[k3] == 0.0
    shifted = q.copy()
    shifted[k3] += 0.004
    shifted[k4] -= 0.004 * family.links["trunk"].d[k3] / family.links["trunk"].d[k4]
    shifted[k7] -= 0.004 * family.links["foot"].d[k3] / family.links["foot"].d[k7]
    pos_a, pos_b = family.frame_positions(q[:, None]), family.frame_positions(shifted[:, None])
    shift = pos_b["ankle"] - pos_a["ankle"]
    shifted[model.index("global_forward")] -= shift[0, 0]
    shifted[model.index("global_up")] -= shift[1, 0]
    assert np.allclose(family.canonical(shifted, lo, hi), q, atol=1e-9)


def test_a_model_without_the_named_chain_has_no_family(model):
    class Renamed:
        frame_names = ("pelvis", "wrist")

    assert PostureFamily.of(model, Renamed()) is None
