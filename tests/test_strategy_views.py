"""Figures and the 3D page of switching strategies: the drawn data is the exact piecewise 3CC of the stored phases."""

import base64
import dataclasses
import json
import re

import browser
import numpy as np
import pytest
import umsgpack

import fatigue_posture as fp
from fatigue_posture.errors import InputError
from fatigue_posture.fatigue.piecewise import hold_sequence
from fatigue_posture.optimize.session import session_for
from fatigue_posture.optimize.strategy import solve_strategy
from fatigue_posture.results.strategy import strategy_loads
from fatigue_posture.views.schedule_viewer import FPS
from fatigue_posture.views.strategy_plots import (
    phase_scene_result,
    plot_strategy,
    plot_strategy_postures,
    strategy_histories,
    strategy_segments,
    write_strategy_plots,
)
from fatigue_posture.views.strategy_viewer import (
    SWITCH_DISPLAY_S,
    strategy_html,
    strategy_keyframes,
    write_strategy_html,
)
from fatigue_posture.views.viewer import ANIMATION_NODE, MARKER_OFFSET_M, ROOT

N = 50  # samples per element in the history tests


@pytest.fixture(scope="module")
def instant():
    """Two postures, switched instantaneously."""
    r = solve_strategy(session_for(), fp.paper_task(), 2)
    assert r.success and len(r.phases) == 2 and not r.transitions, r.message
    return r


@pytest.fixture(scope="module")
def timed():
    """Two postures with a 1 s transition between them."""
    r = solve_strategy(session_for(), fp.paper_task(), 2, transition_s=1.0)
    assert r.success and len(r.phases) == 2 and len(r.transitions) == 1, r.message
    return r


@pytest.fixture(params=["instant", "timed"])
def res(request):
    return request.getfixturevalue(request.param)


@pytest.fixture(scope="module")
def hist_of(instant, timed):
    cache = {}

    def get(r):
        if id(r) not in cache:
            cache[id(r)] = strategy_histories(r, N)
        return cache[id(r)]

    return get


def _first(h, element):
    return int(np.flatnonzero(h["element"] == element)[0])


# ------------------------------------------------------------------ histories
@pytest.mark.slow
def test_segments_follow_the_stored_phases(res):
    segs = strategy_segments(res)
    phases = [s for s in segs if s.kind == "phase"]
    assert [s.index for s in phases] == list(range(len(res.phases)))
    for s in phases:
        assert s.start_s == pytest.approx(res.phases[s.index]["start_s"], abs=1e-9)
    assert segs[-1].end_s == pytest.approx(res.endurance_s, rel=1e-12)
    assert [s.kind for s in segs] == (["phase", "transition", "phase"] if res.transitions else ["phase", "phase"])


@pytest.mark.slow
def test_histories_are_exact_at_every_element_start(res, hist_of):
    h_all = hist_of(res)
    for j, h in h_all.items():
        for seg in strategy_segments(res):
            i = _first(h, seg.element)
            assert h["t"][i] == pytest.approx(seg.start_s, abs=1e-12)
            got = (h["MR"][i], h["MA"][i], h["MF"][i])
            assert got == pytest.approx(tuple(res.states[j][seg.element]), abs=1e-12), (j, seg)


@pytest.mark.slow
def test_histories_end_each_element_in_the_next_stored_state(res, hist_of):
    for j, h in hist_of(res).items():
        for seg in strategy_segments(res)[:-1]:
            i = int(np.flatnonzero(h["element"] == seg.element)[-1])
            assert h["t"][i] == pytest.approx(seg.end_s, abs=1e-9)
            assert (h["MR"][i], h["MA"][i], h["MF"][i]) == pytest.approx(tuple(res.states[j][seg.element + 1]), abs=1e-9)


@pytest.mark.slow
def test_histories_agree_with_the_sequence_simulated_from_zero(res, hist_of):
    """Mid-element samples against hold_sequence run from t = 0 up to that time (not from the stored states)."""
    task = res.task
    for j, h in hist_of(res).items():
        loads, durations = strategy_loads(res.phases, res.transitions, j)
        for seg in strategy_segments(res):
            idx = np.flatnonzero(h["element"] == seg.element)
            i = int(idx[len(idx) // 2])
            e = seg.element
            out = hold_sequence(loads[: e + 1], list(durations[:e]) + [h["t"][i] - seg.start_s], task.joint_params(j),
                                tuple(task.initial_state))
            assert (h["MR"][i], h["MA"][i], h["MF"][i]) == pytest.approx(tuple(out.states[-1]), abs=1e-9), (j, e)


@pytest.mark.slow
def test_compartments_sum_to_one(res, hist_of):
    for h in hist_of(res).values():
        assert np.allclose(h["MR"] + h["MA"] + h["MF"], 1.0, atol=1e-12)
        assert np.allclose(h["RC"], h["MA"] + h["MR"], atol=1e-12)
        assert h["MF"].min() >= -1e-12 and h["MA"].min() >= -1e-12 and h["MR"].min() >= -1e-12
        assert np.all(np.diff(h["t"]) >= 0.0)


@pytest.mark.slow
def test_tl_steps_are_the_stored_target_loads(res, hist_of):
    for j, h in hist_of(res).items():
        for seg in strategy_segments(res):
            sel = h["element"] == seg.element
            src = res.phases[seg.index] if seg.kind == "phase" else res.transitions[seg.index]
            assert np.all(h["TL"][sel] == src["target_load"][j]), (j, seg)
            assert np.all((h["t"][sel] >= seg.start_s - 1e-12) & (h["t"][sel] <= seg.end_s + 1e-12))
        # the loads really step: phase 1 and phase 2 differ somewhere
    assert any(res.phases[0]["target_load"][j] != res.phases[1]["target_load"][j] for j in hist_of(res))


@pytest.mark.slow
def test_rc_stays_above_tl_until_the_failing_joint_meets_it(res, hist_of):
    h_all = hist_of(res)
    T = res.endurance_s
    for j, h in h_all.items():
        assert h["t"][-1] == pytest.approx(T, rel=1e-12)
        assert np.all(h["RC"][:-1] - h["TL"][:-1] >= -1e-9), j
    h = h_all[res.failing_joint]
    assert abs(h["RC"][-1] - h["TL"][-1]) <= 1e-6
    others = [j for j in h_all if j not in res.failing_joints]
    assert others and all(h_all[j]["RC"][-1] - h_all[j]["TL"][-1] > 1e-4 for j in others)


@pytest.mark.slow
def test_bad_inputs_are_refused(instant):
    with pytest.raises(InputError, match="n_per_phase"):
        strategy_histories(instant, 1)
    with pytest.raises(TypeError, match="StrategyResult"):
        strategy_histories(object())
    empty = dataclasses.replace(instant, success=False, phases=[], transitions=[], states={}, message="no answer")
    with pytest.raises(InputError, match="no phases"):
        plot_strategy(empty)


# ------------------------------------------------------------------ figures
@pytest.mark.slow
def test_write_strategy_plots_writes_png_and_svg(res, tmp_path):
    paths = write_strategy_plots(res, tmp_path / "out")
    assert [p.name for p in paths] == ["strategy.png", "strategy.svg", "strategy_postures.png"]
    for p in paths:
        data = p.read_bytes()
        assert len(data) > 10_000, p
        assert data.startswith(b"\x89PNG") if p.suffix == ".png" else b"<svg" in data[:2000]
    svg = paths[1].read_text(encoding="utf-8")
    for text in ("phase 1", "phase 2", f"K = {len(res.phases)}", "gain", 'id="failure', "time t (s)"):
        assert text in svg, text
    assert ('id="transition' in svg) == bool(res.transitions)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(p.name for p in paths)


@pytest.mark.slow
def test_plot_strategy_draws_each_joint_and_the_failure(timed, tmp_path):
    fig = plot_strategy(timed, tmp_path / "s.pdf")
    assert (tmp_path / "s.pdf").read_bytes().startswith(b"%PDF")
    axes = [ax for ax in fig.axes if ax.get_gid()]
    assert sorted(ax.get_gid() for ax in axes) == sorted(timed.task.fatigue_joints)
    assert axes[0].get_gid() == timed.failing_joint  # first to fail on top
    title = fig.get_suptitle()
    assert f"{timed.endurance_s:.2f} s" in title and f"{timed.single_posture_endurance_s:.2f} s" in title
    assert f"{timed.gain_percent:+.2f} %" in title and "NOT CONVERGED" not in title
    for ax in axes:
        lines = {ln.get_gid(): ln for ln in ax.get_lines()}
        assert {"MA", "MF", "RC", "TL", "failure"} <= set(lines)
        assert lines["failure"].get_xdata()[0] == pytest.approx(timed.endurance_s)
        tl = np.asarray(lines["TL"].get_ydata())
        assert set(np.round(tl, 12)) == {round(timed.phases[0]["target_load"][ax.get_gid()], 12),
                                        round(timed.transitions[0]["target_load"][ax.get_gid()], 12),
                                        round(timed.phases[1]["target_load"][ax.get_gid()], 12)}


@pytest.mark.slow
def test_unconverged_strategy_is_titled_so(instant):
    bad = dataclasses.replace(instant, success=False, message="not an answer: test")
    assert "NOT CONVERGED" in plot_strategy(bad).get_suptitle()
    assert "NOT CONVERGED" in plot_strategy_postures(bad).get_suptitle()


@pytest.mark.slow
def test_postures_figure_has_one_axes_per_phase(res):
    fig = plot_strategy_postures(res)
    assert len(fig.axes) == len(res.phases)
    segs = [s for s in strategy_segments(res) if s.kind == "phase"]
    for ax, seg in zip(fig.axes, segs):
        assert ax.get_title() == f"phase {seg.index + 1}: {seg.start_s:.1f}–{seg.end_s:.1f} s"
        texts = " ".join(t.get_text() for t in ax.texts)
        for j, tl in res.phases[seg.index]["target_load"].items():
            assert f"TL {tl:.3f}" in texts and j in texts
    # the phases' postures differ: the wrist-holding arm is drawn elsewhere
    elbows = [phase_scene_result(res, k).frames["elbow"] for k in range(len(res.phases))]
    assert max(abs(elbows[0]["z"] - e["z"]) + abs(elbows[0]["y"] - e["y"]) for e in elbows[1:]) > 1e-3


@pytest.mark.slow
def test_postures_figure_has_a_legend_of_its_marks(instant):
    """Every mark drawn on the postures (ZMP, centre of mass, fatigue-joint circles, support, box) is in the figure's legend."""
    from matplotlib.colors import to_hex
    from matplotlib.patches import Circle, Polygon

    def style(a):
        return a.get_marker(), to_hex(a.get_markerfacecolor()), to_hex(a.get_markeredgecolor())

    fig = plot_strategy_postures(instant)
    (legend,) = fig.legends
    keys = {style(h) for h in legend.legend_handles if getattr(h, "get_marker", lambda: None)() not in ("None", "", None)}
    labels = [t.get_text() for t in legend.get_texts()]
    for ax in fig.axes:
        for ln in ax.get_lines():
            if len(ln.get_xdata()) and ln.get_marker() not in ("None", "", None):
                assert style(ln) in keys, (style(ln), keys)
        assert any(isinstance(p, Circle) and p.get_facecolor()[3] == 0 for p in ax.patches)  # the fatigue joints' circles
        assert any(isinstance(p, Polygon) for p in ax.patches)
    for what in ("ZMP", "centre of mass", "fatigue joint", "fatigue joint that fails (last phase)", "foot support [heel, toe]", "box 25.5 kg"):
        assert any(lb.startswith(what) for lb in labels), (what, labels)


@pytest.mark.slow
def test_bad_figure_path_is_refused_before_drawing(instant, tmp_path):
    with pytest.raises(InputError):
        plot_strategy(instant, tmp_path / "x.txt")


# ------------------------------------------------------------------ 3D page
def _commands(page: str) -> list[dict]:
    body = re.search(r"var fpCommands = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(c.strip().strip('"'))) for c in body.split(",") if c.strip()]


def _tracks(page: str) -> dict:
    anim = [c for c in _commands(page) if c["type"] == "set_animation"]
    assert len(anim) == 1 and anim[0]["path"] == ANIMATION_NODE
    return {(a["path"], t["name"]): t["keys"] for a in anim[0]["animations"] for t in a["clip"]["tracks"]}


@pytest.fixture(scope="module")
def pages(instant, timed):
    return {id(r): strategy_html(r) for r in (instant, timed)}


@pytest.mark.slow
def test_keyframe_plan_has_every_phase_and_a_watchable_length(res):
    plan = strategy_keyframes(res)
    phases = [s for s in plan["segments"] if s["kind"] == "phase"]
    assert [s["phase"] for s in phases] == list(range(len(res.phases)))
    assert 10.0 <= plan["display_s"] <= 20.0
    d = [k["display_s"] for k in plan["postures"]]
    assert all(b > a for a, b in zip(d, d[1:]))
    for s in phases:  # held: the same posture at the phase's first and last key
        inside = [k for k in plan["postures"] if s["display_start_s"] - 1e-9 <= k["display_s"] <= s["display_end_s"] + 1e-9
                  and s["start_s"] - 1e-9 <= k["t_s"] <= s["end_s"] + 1e-9 and k["q"] == {n: float(v) for n, v in sorted(
                      res.phases[s["phase"]]["q"].items())}]
        assert len(inside) >= 1
    switch = [s for s in plan["segments"] if s["kind"] in ("switch", "transition")]
    assert len(switch) == len(res.phases) - 1
    for s in switch:
        assert s["display_end_s"] - s["display_start_s"] >= SWITCH_DISPLAY_S - 1e-9
        assert (s["end_s"] == s["start_s"]) == (s["kind"] == "switch")


@pytest.mark.slow
def test_transition_postures_are_interpolated_through_the_intermediate_ones(timed):
    plan = strategy_keyframes(timed)
    tr = next(s for s in plan["segments"] if s["kind"] == "transition")
    keys = [k for k in plan["postures"] if tr["start_s"] < k["t_s"] < tr["end_s"]]
    mid = min(keys, key=lambda k: abs(k["t_s"] - 0.5 * (tr["start_s"] + tr["end_s"])))
    assert mid["t_s"] == pytest.approx(0.5 * (tr["start_s"] + tr["end_s"]))
    p = timed.transitions[0]["postures"]
    assert len(p) == 4  # at fractions 1/8, 3/8, 5/8, 7/8: the middle is halfway between the 2nd and 3rd
    for n, v in mid["q"].items():
        assert v == pytest.approx(0.5 * (p[1]["q"][n] + p[2]["q"][n]), abs=1e-12)


@pytest.mark.slow
def test_page_is_self_contained_and_animates_the_k_postures(res, pages):
    page = pages[id(res)]
    assert page.startswith("<!DOCTYPE html>") and "<script src" not in page and "<link" not in page
    segments = json.loads(re.search(r"var fpSegments = (.*);", page).group(1))
    assert [s["label"] for s in segments if s["kind"] == "phase"] == [f"phase {k + 1}" for k in range(len(res.phases))]
    tracks = _tracks(page)
    # the elbow sphere sits on the elbow of each phase's posture during that phase
    pos = tracks[(f"/meshcat/{ROOT}/markers/elbow", ".position")]
    times = np.array([k["time"] for k in pos]) / FPS
    for s in (s for s in segments if s["kind"] == "phase"):
        fr = phase_scene_result(res, s["phase"]).frames["elbow"]
        at = [k["value"] for k, t in zip(pos, times) if s["display_start_s"] + 1e-6 < t < s["display_end_s"] - 1e-6
              or abs(t - s["display_end_s"]) < 1e-6]
        assert at, s
        for v in at:
            assert v == pytest.approx([-MARKER_OFFSET_M, fr["y"], fr["z"]], abs=1e-9)
    # every body visual moves with the posture; the failing joint's sphere ends red (fraction 1)
    body = [p for (p, name) in tracks if p.startswith(f"/meshcat/{ROOT}/body/visuals/") and name == ".quaternion"]
    assert len(body) >= 5
    color = tracks[(f"/meshcat/{ROOT}/markers/{res.failing_joint}/<object>", ".material.color")]
    assert color[-1]["value"] == pytest.approx([0.85, 0.05, 0.05], abs=1e-6)
    assert max(k["time"] for keys in tracks.values() for k in keys) / FPS == pytest.approx(strategy_keyframes(res)["display_s"])


@pytest.mark.slow
def test_write_strategy_html_is_atomic(instant, tmp_path, monkeypatch):
    out = tmp_path / "strategy.html"
    out.write_text("old", encoding="utf-8")
    with pytest.raises(InputError, match="playback_s"):
        write_strategy_html(instant, out, playback_s=-1.0)
    assert out.read_text(encoding="utf-8") == "old" and [p.name for p in tmp_path.iterdir()] == ["strategy.html"]
    assert write_strategy_html(instant, out) == out
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in tmp_path.iterdir()] == ["strategy.html"]
    with pytest.raises(InputError, match="does not exist"):
        write_strategy_html(instant, tmp_path / "missing" / "s.html")


@pytest.mark.slow
def test_page_shows_the_postures_in_turn(instant, tmp_path):
    # an hour-long playback is still at its first posture however slow the machine; a 2 s one holds its last
    slow = write_strategy_html(instant, tmp_path / "slow.html", playback_s=3600.0)
    fast = write_strategy_html(instant, tmp_path / "fast.html", playback_s=2.0)
    first = browser.screenshot(slow.as_uri(), tmp_path / "first.png", budget_ms=1000)
    last = browser.screenshot(fast.as_uri(), tmp_path / "last.png", budget_ms=8000)
    for img in (first, last):
        assert browser.shows_figure(img, min_fraction=0.03), browser.body_fraction(img)
    assert browser.mask_difference(first, last) > 0.35  # a static body: ~0.13
