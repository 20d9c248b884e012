"""Figures and the 3D page of a repetitive lift: what is drawn is the stored motion and the stored fatigue per cycle."""

import base64
import dataclasses
import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from fatigue_posture.body.feet_fixed import FeetFixed
from fatigue_posture.body.model import GLOBAL_JOINTS
from fatigue_posture.errors import InputError
from fatigue_posture.fatigue.three_compartment import target_load
from fatigue_posture.results.lift import cycle_table, fixed_motion_outcome
from fatigue_posture.views.lift_plots import LIFT_PLOT_FILES, plot_lift_cycle, plot_lift_cycles, write_lift_plots
from fatigue_posture.views.lift_viewer import BOX_NODE, lift_html, lift_keyframes, plan_times, write_lift_html
from fatigue_posture.views.offline_page import model_and_statics
from fatigue_posture.views.schedule_viewer import FPS
from fatigue_posture.views.viewer import ANIMATION_NODE, MARKER_OFFSET_M, ROOT


@pytest.fixture(scope="module")
def raw(lift_result):
    """The one real lift of these tests (conftest: 20 kg, 3 re-planned cycles)."""
    return lift_result


def _table(r, max_cycles, scale=1.0):
    fl = r.fatigue_loads
    out = fixed_motion_outcome(r.lift, np.asarray(fl["durations_s"], float),
                               {j: scale * np.asarray(v, float) for j, v in fl["loads"].items()}, max_cycles=max_cycles)
    return out, cycle_table(out)


@pytest.fixture(scope="module")
def answer(raw):
    """The lift as an answer with re-planned lifts: the solve itself when it is one.

    Otherwise (at 4 intervals the motion can miss the 10x re-check: no fatigue, no re-planning is stored) the same
    motion with what ``solve_lift`` stores for an answer, derived the way it derives it: the cycles from the stored
    loads (:func:`fixed_motion_outcome`), and two re-plans whose postures are the stored nodes (every node at 4
    intervals) and whose cycles are those of 0.9 times the loads.
    """
    if raw.success and raw.replanned and any(p.get("postures") for p in raw.replanned["plans"]):
        return raw
    out, cycles = _table(raw, 3)
    _, re = _table(raw, 3, 0.9)
    stride = max(1, raw.inputs["intervals"] // 5)
    plans = [{"cycle": c, "converged": True, "capacity": dict(re[c - 2]["RC_end"]),
              "postures": {ph: raw.nodes[ph]["s"][::stride] for ph in ("carry", "return")}} for c in (2, 3)]
    return dataclasses.replace(
        raw, success=True, message="no failure within 3 cycles", cycles=cycles, cycles_to_failure=None,
        failing_joint=out.failing_joint, failing_joints=list(out.failing_joints), fatigue=out.to_json_dict(),
        replanned={"cycles_to_failure": None, "stopped_because": "max_cycles", "failing_joint": None, "failing_joints": [],
                   "cycles": re, "plans": plans})


@pytest.fixture(scope="module")
def not_answer(raw):
    """The lift as a result that is not an answer (the solve itself when it is not one)."""
    if not raw.success:
        return raw
    return dataclasses.replace(raw, success=False, message="no lift found: test", cycles=[], replanned=None,
                               cycles_to_failure=None, failing_joint=None, failing_joints=[], fatigue={})


@pytest.fixture(scope="module")
def failing(answer):
    """The answer repeated until a joint fails, the re-planning stopped by an infeasible lift at cycle 3."""
    out, cycles = _table(answer, None)
    assert out.failed and cycles[-1]["ended_by_failure"]
    rp = dict(answer.replanned, cycles=answer.replanned["cycles"][:2], cycles_to_failure=2, stopped_because="no feasible lift",
              plans=[*answer.replanned["plans"][:1], {"cycle": 3, "converged": False, "capacity": {}}])
    return dataclasses.replace(answer, cycles=cycles, cycles_to_failure=out.cycles_to_failure, failing_joint=out.failing_joint,
                               failing_joints=list(out.failing_joints), replanned=rp)


def _lines(ax) -> dict:
    return {ln.get_gid(): ln for ln in ax.get_lines()}


def _axes(fig) -> dict:
    return {ax.get_gid(): ax for ax in fig.axes if ax.get_gid()}


# ------------------------------------------------------------------ the first cycle
def test_cycle_figure_draws_angles_torques_and_target_loads_of_the_motion(answer):
    m, model = answer.motion, model_and_statics()[0]
    fig = plot_lift_cycle(answer)
    axes = _axes(fig)
    assert list(axes) == ["angles", "torques", "target_loads"]
    joints = [n for n in model.joint_names if n not in GLOBAL_JOINTS]
    fatigue = list(answer.lift.task.fatigue_joints)
    expect = {
        "angles": ({j: np.degrees(m["q"][j]) for j in joints}, "(deg)"),
        "torques": ({j: np.asarray(m["tau"][j]) for j in joints}, "(N·m)"),
        "target_loads": ({j: target_load(np.asarray(m["tau"][j]), model.params.joint(j).torque_lower,
                                         model.params.joint(j).torque_upper) for j in fatigue}, "TL"),
    }
    for gid, (data, unit) in expect.items():
        ax = axes[gid]
        lines = {k: v for k, v in _lines(ax).items() if k not in ("carry_end",)}
        assert sorted(lines) == sorted(data), gid
        for j, y in data.items():
            assert lines[j].get_xdata() == pytest.approx(m["t"]) and lines[j].get_ydata() == pytest.approx(y, abs=1e-12)
        assert unit in ax.get_ylabel()
    assert axes["target_loads"].get_xlabel() == "time in the first cycle t (s)"
    assert "NOT AN ANSWER" not in fig.get_suptitle() and "box 20 kg" in fig.get_suptitle()


def test_cycle_figure_marks_the_end_of_the_carry(answer):
    i = answer.inputs
    carry = i["carry_fraction"] * i["cycle_s"]
    last_carry = max(t for t, ph in zip(answer.motion["t"], answer.motion["phase"]) if ph == "carry")
    assert last_carry == pytest.approx(carry)
    for ax in plot_lift_cycle(answer).axes:
        end = _lines(ax)["carry_end"]
        assert list(end.get_xdata()) == pytest.approx([carry, carry])
        shade = [p for p in ax.patches if p.get_gid() == "carry"]
        assert len(shade) == 1 and shade[0].get_x() == pytest.approx(0.0) and shade[0].get_width() == pytest.approx(carry)


def test_drawn_target_loads_agree_with_the_stored_fatigue_loads(answer):
    """The stored loads are Eq. 14 at sub-interval midpoints (half-way between two samples): the drawn curve passes near them."""
    ax = _axes(plot_lift_cycle(answer))["target_loads"]
    fl = answer.fatigue_loads
    mid = np.cumsum(fl["durations_s"]) - 0.5 * np.asarray(fl["durations_s"])
    for j, stored in fl["loads"].items():
        ln = _lines(ax)[j]
        t, y = np.asarray(ln.get_xdata()), np.asarray(ln.get_ydata())
        carry = np.asarray(answer.motion["phase"]) == "carry"
        drawn = np.where(mid < t[carry][-1], np.interp(mid, t[carry], y[carry]), np.interp(mid, t[~carry], y[~carry]))
        assert drawn == pytest.approx(stored, abs=0.05), j  # linear between samples: off where a torque changes sign


# ------------------------------------------------------------------ the cycles
def test_cycles_figure_draws_the_stored_rc_and_mf_per_cycle(answer):
    fig = plot_lift_cycles(answer)
    axes = _axes(fig)
    assert list(axes) == ["RC", "MF"]
    assert "RC" in axes["RC"].get_ylabel() and "M_F" in axes["MF"].get_ylabel() and axes["MF"].get_xlabel() == "cycle"
    joints = list(answer.lift.task.fatigue_joints)
    for kind, recs, style in (("fixed", answer.cycles, "-"), ("replanned", answer.replanned["cycles"], "--")):
        for gid, key in (("RC", "RC_end"), ("MF", "MF_end")):
            lines = _lines(axes[gid])
            for j in joints:
                ln = lines[f"{kind}:{j}"]
                assert list(ln.get_xdata()) == [r["cycle"] for r in recs]
                assert list(ln.get_ydata()) == pytest.approx([r[key][j] for r in recs], abs=0.0)
                assert ln.get_linestyle() == style
    assert len([g for g in _lines(axes["RC"]) if g and g.startswith(("fixed:", "replanned:"))]) == 2 * len(joints)
    marked = set(_lines(axes["RC"]))
    assert ("failure" in marked) == (answer.cycles_to_failure is not None)  # the fixed motion's failing cycle
    assert ("replanned_failure" in marked) == (answer.replanned["cycles_to_failure"] is not None)


def test_cycles_figure_marks_the_failing_cycle(failing):
    axes = _axes(plot_lift_cycles(failing))
    c = failing.cycles_to_failure + 1
    assert failing.cycles[-1]["cycle"] == c and c > 3
    for ax in axes.values():
        lines = _lines(ax)
        assert list(lines["failure"].get_xdata()) == [c, c]
        assert list(lines["replanned_failure"].get_xdata()) == [3, 3]  # no lift could be planned for cycle 3
        assert list(lines[f"fixed:{failing.failing_joint}"].get_xdata()) == list(range(1, c + 1))
    marks = [ln for ln in axes["RC"].get_lines() if ln.get_marker() == "X"]
    assert [(float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for ln in marks][0] == pytest.approx(
        (c, failing.cycles[-1]["RC_end"][failing.failing_joint]))


@pytest.mark.slow
def test_write_lift_plots_writes_valid_png_and_svg(answer, tmp_path):
    paths = write_lift_plots(answer, tmp_path / "out")
    assert [p.name for p in paths] == list(LIFT_PLOT_FILES) == ["lift_motion.png", "lift_motion.svg", "lift_cycles.png", "lift_cycles.svg"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(LIFT_PLOT_FILES)
    for p in paths:
        data = p.read_bytes()
        assert len(data) > 10_000, p
        if p.suffix == ".png":
            assert data.startswith(b"\x89PNG\r\n\x1a\n")
        else:
            assert ET.fromstring(data).tag.endswith("svg")
    motion, cycles = paths[1].read_text(encoding="utf-8"), paths[3].read_text(encoding="utf-8")
    for text in ('id="carry_end', 'id="angles', "time in the first cycle t (s)", "joint torque (N·m)"):
        assert text in motion, text
    for text in ('id="fixed:spine', 'id="replanned:spine', ">cycle<"):
        assert text in cycles, text
    with pytest.raises(InputError, match="not a directory"):
        write_lift_plots(answer, paths[0])


# ------------------------------------------------------------------ not an answer, bad inputs
@pytest.mark.slow
def test_a_result_that_is_not_an_answer_is_drawn_titled_so(not_answer, tmp_path):
    assert not not_answer.success and not not_answer.cycles
    motion, cycles = plot_lift_cycle(not_answer), plot_lift_cycles(not_answer)
    for fig in (motion, cycles):
        assert fig.get_suptitle().startswith("NOT AN ANSWER") and not_answer.message[:40] in fig.get_suptitle()
    assert len(_lines(_axes(motion)["angles"])) == 8  # the motion is the solver's last iterate, drawn as such
    rc = _axes(cycles)["RC"]
    assert not rc.get_lines() and [t.get_gid() for t in rc.texts] == ["no_cycles"]
    assert [p.name for p in write_lift_plots(not_answer, tmp_path)] == list(LIFT_PLOT_FILES)
    page = lift_html(not_answer)
    assert "NOT AN ANSWER" in page and "(NOT AN ANSWER)</title>" in page


def test_bad_inputs_are_refused(answer, tmp_path):
    with pytest.raises(TypeError, match="LiftResult"):
        plot_lift_cycle(object())
    empty = dataclasses.replace(answer, motion={}, message="nothing")
    for draw in (plot_lift_cycle, plot_lift_cycles, lift_html):
        with pytest.raises(InputError, match="no sampled motion"):
            draw(empty)
    with pytest.raises(InputError):
        plot_lift_cycle(answer, tmp_path / "x.txt")


# ------------------------------------------------------------------ 3D page
def _commands(page: str) -> list[dict]:
    body = re.search(r"var fpCommands = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(c.strip().strip('"'))) for c in body.split(",") if c.strip()]


def _tracks(commands) -> dict:
    anim = [c for c in commands if c["type"] == "set_animation"]
    assert len(anim) == 1 and anim[0]["path"] == ANIMATION_NODE
    return {(a["path"], t["name"]): t["keys"] for a in anim[0]["animations"] for t in a["clip"]["tracks"]}


@pytest.fixture(scope="module")
def page(answer):
    return lift_html(answer)


def test_plan_times_are_the_stored_nodes():
    for intervals in (4, 8, 11, 15, 29):
        stride = max(1, intervals // 5)
        nodes = np.arange(0, intervals + 1, stride)
        assert plan_times(len(nodes), intervals, 3.0) == pytest.approx(nodes * 3.0 / intervals)


def test_page_animates_every_sample_in_real_time_then_the_replanned_postures(answer, page):
    assert page.startswith("<!DOCTYPE html>") and "<script src" not in page and "<link" not in page
    t = np.asarray(answer.motion["t"])
    plans = answer.replanned["plans"]
    n_plan = [len(p["postures"]["carry"]) + len(p["postures"]["return"]) for p in plans]
    tracks = _tracks(_commands(page))
    body = {p: keys for (p, name), keys in tracks.items() if p.startswith(f"/meshcat/{ROOT}/body/visuals/") and name == ".position"}
    assert len(body) >= 5
    for keys in body.values():
        assert len(keys) == len(t) + sum(n_plan)
        times = np.array([k["time"] for k in keys]) / FPS
        assert times[: len(t)] == pytest.approx(t, abs=1e-9)  # real time
        assert times[len(t)] == pytest.approx(t[-1]) and times[-1] == pytest.approx(t[-1] + len(plans) * answer.inputs["cycle_s"])
    segments = json.loads(re.search(r"var fpSegments = (.*);", page).group(1))
    assert [s["label"] for s in segments] == ["first cycle (the motion as sampled)"] + [
        f"re-planned for cycle {p['cycle']} (coarse postures)" for p in plans]
    assert len(lift_keyframes(answer, replanned=False)["keys"]) == len(t)


def test_the_joint_spheres_follow_the_motion_and_the_replanned_postures(answer, page):
    model = model_and_statics()[0]
    pm, data = model.pin_model, model.pin_model.createData()
    keys = _tracks(_commands(page))[(f"/meshcat/{ROOT}/markers/elbow", ".position")]
    feet = FeetFixed(model, held={"global_rotation": 0.0})
    m = answer.motion
    qs = [np.array([m["q"][n][k] for n in model.joint_names]) for k in range(len(m["t"]))]
    for p in answer.replanned["plans"]:
        qs += [feet.evaluate(np.asarray(s), 0 * np.asarray(s), 0 * np.asarray(s))[0]
               for ph in ("carry", "return") for s in p["postures"][ph]]
    assert len(keys) == len(qs)
    for key, q in zip(keys, qs):
        pin.forwardKinematics(pm, data, model.to_pinocchio(q))
        expect = np.array(data.oMi[pm.getJointId("elbow")].translation) - [MARKER_OFFSET_M, 0, 0]
        assert key["value"] == pytest.approx(expect.tolist(), abs=1e-9)


def test_the_box_is_carried_at_the_wrist_then_left_at_the_place(answer, page):
    model, statics = model_and_statics()
    commands = _commands(page)
    box = [c for c in commands if c["type"] == "set_object" and c["path"] == f"/meshcat/{ROOT}/{BOX_NODE}"]
    assert len(box) == 1
    geom = box[0]["object"]["geometries"][0]
    depth, height = answer.inputs["task"]["box_size_m"]
    assert geom["type"] == "BoxGeometry" and [geom["width"], geom["height"], geom["depth"]] == pytest.approx(
        [model.params.task.box_width, height, depth])
    hidden = [c for c in commands if c["type"] == "set_property" and c["path"].startswith(f"/meshcat/{ROOT}/body/visuals/wrist")]
    assert hidden and all(c["property"] == "visible" and c["value"] is False for c in hidden)
    keys = _tracks(commands)[(f"/meshcat/{ROOT}/{BOX_NODE}", ".position")]
    m = answer.motion
    n = len(m["t"])
    assert len(keys) == len(lift_keyframes(answer)["keys"])
    place = None
    for k in range(n):
        q = np.array([m["q"][name][k] for name in model.joint_names])
        w = statics.evaluate(q, m["box_mass_kg"][k]).frames["wrist"]
        if m["phase"][k] == "carry":
            place = [0.0, w["y"], w["z"]]
            assert keys[k]["value"] == pytest.approx(place, abs=1e-9)
        else:
            assert keys[k]["value"] == pytest.approx(place, abs=1e-12)
    assert place == pytest.approx([0.0, answer.inputs["place_m"][1], answer.inputs["place_m"][0]], abs=0.01)


def test_write_lift_html_is_atomic(answer, tmp_path):
    out = tmp_path / "lift.html"
    out.write_text("old", encoding="utf-8")
    with pytest.raises(InputError, match="does not exist"):
        write_lift_html(answer, tmp_path / "missing" / "lift.html")
    assert write_lift_html(answer, out, replanned=False) == out
    text = out.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "re-planned for cycle" not in text
    assert [p.name for p in tmp_path.iterdir()] == ["lift.html"]


def test_the_headline_gives_the_governing_niosh_index(answer):
    from fatigue_posture.views.lift_plots import lift_headline

    li = answer.niosh["task"]["lifting_index"]
    assert answer.niosh["task"]["at"] == "destination" and li != answer.niosh["lifting_index"]
    assert f"NIOSH lifting index {li:.2f}" in lift_headline(answer)


def _synthetic_lift(n_cycles: int = 3):
    """A lift result for the cycles figure only (no solve): ``n_cycles`` cycles of 3 joints, re-planned cycles equal to the fixed motion's
    (as the first re-planned cycles can be)."""
    from fatigue_posture.results.lift import LiftResult

    joints = ["spine", "shoulder", "elbow"]
    cycles = [{"cycle": c, "t_end_s": 6.0 * c, "ended_by_failure": False, "peak_TL": {j: 0.3 for j in joints},
               "RC_end": {j: 1.0 - 0.001 * c * (k + 1) for k, j in enumerate(joints)},
               "MF_end": {j: 0.001 * c * (k + 1) for k, j in enumerate(joints)}} for c in range(1, n_cycles + 1)]
    inputs = {"pick_m": [0.35, 0.75], "place_m": [0.35, 1.0], "rest_s": 0.0, "cycle_s": 6.0, "carry_fraction": 0.5, "box_mass_kg": 10.0}
    motion = {"t": [0.0, 3.0, 6.0], "phase": ["carry", "carry", "return"], "q": {j: [0.0, 0.0, 0.0] for j in joints}}
    replanned = {"cycles_to_failure": None, "stopped_because": "max_cycles", "failing_joint": None, "failing_joints": [],
                 "cycles": [dict(r) for r in cycles], "plans": []}
    return LiftResult(success=True, message="test", inputs=inputs, solver={}, motion=motion, fine_check={}, dynamics_residual_max=0.0,
                      fatigue_loads={"loads": {j: [0.3] for j in joints}}, cycles_to_failure=None, failing_joint=None, failing_joints=[],
                      endurance_s=float("nan"), cycles=cycles, fatigue={}, replanned=replanned, niosh={}, nodes={}, free_joints=[])


@pytest.mark.parametrize("n_cycles", [3, 50])  # marks on the lines up to 40 cycles, lines only beyond: the legend keys follow
def test_every_cycles_legend_entry_is_a_visible_drawn_line(n_cycles):
    """Each legend entry of lift_cycles.png matches a visible line with data (a joint: its colour; a series: its line style and marks);
    re-planned cycles equal to the fixed motion's are drawn above them in hollow marks of their own, not hidden behind them."""
    from matplotlib.colors import to_hex

    ax = _axes(plot_lift_cycles(_synthetic_lift(n_cycles)))["RC"]
    drawn = [ln for ln in ax.get_lines() if ln.get_visible() and len(ln.get_xdata()) and ":" in (ln.get_gid() or "")]
    entries = ax.get_legend().legend_handles
    assert [h.get_label() for h in entries] == ["spine", "shoulder", "elbow", "fixed motion", "re-planned"]
    for h in entries:
        if h.get_label() in ("fixed motion", "re-planned"):
            match = [ln for ln in drawn if (ln.get_linestyle(), ln.get_marker()) == (h.get_linestyle(), h.get_marker())]
        else:
            match = [ln for ln in drawn if to_hex(ln.get_color()) == to_hex(h.get_color())]
        assert match, h.get_label()
    fixed, again = (_lines(ax)[f"{kind}:spine"] for kind in ("fixed", "replanned"))
    assert list(fixed.get_ydata()) == list(again.get_ydata())  # the same data: only the marks tell them apart
    assert again.get_zorder() > fixed.get_zorder()
    if n_cycles <= 40:
        assert again.get_marker() != fixed.get_marker() and again.get_markerfacecolor() == "none"
