"""The parameter file: completeness, units and the paper's totals."""

import math

import pytest

from fatigue_posture.errors import InputError
from fatigue_posture.params import load_parameters


def test_joint_order_is_table_1(params):
    assert params.joint_names == (
        "global_forward", "global_up", "global_rotation", "spine", "shoulder",
        "elbow", "hip", "knee", "ankle", "mtp",
    )
    assert [j.paper_symbol for j in params.joints] == [f"q{i}" for i in range(1, 11)]


def test_limits_are_ordered_and_converted(params):
    for j in params.joints:
        assert j.lower < j.upper, j.name
        assert j.torque_lower < j.torque_upper, j.name
    # Table 4 is in degrees for revolute joints, metres for translations
    assert params.joint("spine").upper == pytest.approx(math.radians(120.0))
    assert params.joint("global_forward").upper == pytest.approx(5.0)


def test_dh_links_are_table_2_lengths(params):
    for j in params.joints:
        if j.segment:
            assert j.dh_a == params.segments[j.segment].length
        else:
            assert j.dh_a == 0.0
        assert j.dh_parent == "world" or j.dh_parent in params.joint_names


def test_segment_masses_sum_to_the_subject(params):
    # Table 2 sums to 83.727 kg; the text says 83.737 kg (a 10 g discrepancy we keep visible)
    assert params.segment_mass_total == pytest.approx(83.727, abs=1e-9)
    assert abs(params.segment_mass_total - params.body_mass_stated) < 0.011


def test_gravity_points_down(params):
    assert params.gravity == pytest.approx((0.0, -9.81, 0.0))


def test_parameters_are_frozen(params):
    with pytest.raises(AttributeError):  # dataclasses.FrozenInstanceError
        params.joints[0].lower = 0.0  # type: ignore[misc]


def test_unknown_joint_names_valid_ones(params):
    with pytest.raises(InputError, match="valid: global_forward"):
        params.joint("neck")


def test_custom_parameter_file(tmp_path):
    text = (load_parameters().source_file and open(load_parameters().source_file, encoding="utf-8").read())
    path = tmp_path / "p.toml"
    path.write_text(text.replace("mass_kg = 45.447", "mass_kg = 40.0"), encoding="utf-8")
    assert load_parameters(path).segments["spine"].mass == 40.0
