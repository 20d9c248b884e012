"""Whole-body work–rest schedules: postures, exact timelines, the intermittent optimum, results and the CLI."""

import json
import math

import numpy as np
import pytest

import fatigue_posture as fp
from fatigue_posture.cli import main
from fatigue_posture.errors import InputError
from fatigue_posture.fatigue.timeline import cycle_pass, simulate_timeline, state_at
from fatigue_posture.results.schedule import ScheduleResult, load_schedule_result
from fatigue_posture.schedules import Schedule, SchedulePhase, work_rest


@pytest.fixture(scope="module")
def paper_r():
    """The paper's box, 20 s hold / 10 s rest until failure, 3CC-r: the continuous optimum and the shared posture."""
    cont = fp.schedule(fp.work_rest(20, 10), fatigue_model="3cc-r")
    shared = fp.schedule(fp.work_rest(20, 10), fatigue_model="3cc-r", posture="shared", duty_cycle=True, recover=0.9)
    return cont, shared


@pytest.mark.slow
def test_a_schedule_is_its_joints_exact_timelines(paper_r):
    cont, _ = paper_r
    task = cont.task
    assert cont.success and cont.holds[0]["posture"] == "optimal"
    solo = fp.solve(task=task)
    # the hold posture is the continuous-hold optimum: same target loads as fp.solve
    for j, tl in cont.holds[0]["target_load"].items():
        assert tl == pytest.approx(solo.target_load[j], rel=1e-9, abs=1e-12)
    sched = work_rest(20, 10)
    for j, rec in cont.joints.items():
        jt = simulate_timeline(sched.load_phases({0: cont.holds[0]["target_load"][j]}), task.joint_params(j), tuple(task.initial_state))
        assert rec["endurance_s"] == jt.endurance_s and rec["failure_cycle"] == jt.failure_cycle
    first = min(cont.joints, key=lambda j: cont.joints[j]["endurance_s"])
    assert cont.failing_joint == first and cont.endurance_s == cont.joints[first]["endurance_s"]
    # the continuous hold inside the first hold phase: the first failure can only come later than fp.solve's T
    assert cont.endurance_s > solo.endurance_s


@pytest.mark.slow
def test_final_states_are_taken_when_the_body_stops(paper_r):
    cont, _ = paper_r
    task, t_end = cont.task, cont.endurance_s
    sched = work_rest(20, 10)
    for j, rec in cont.joints.items():
        phases = sched.load_phases({0: cont.holds[0]["target_load"][j]})
        s = state_at(phases, task.joint_params(j), tuple(task.initial_state), t_end)
        fs = rec["final_state"]
        assert (fs["MR"], fs["MA"], fs["MF"]) == pytest.approx(s, abs=1e-12)
        assert fs["MR"] + fs["MA"] + fs["MF"] == pytest.approx(1.0, abs=1e-12)
        assert rec["cycles_completed"] == cont.cycles_completed
    # state_at against brute-force stepping of every cycle
    p = task.joint_params("knee")
    phases = sched.load_phases({0: 0.3})
    ma, mf = 1.0, 0.0
    for _ in range(40):
        ma, mf = cycle_pass(ma, mf, phases, p, detect=False)[:2]
    assert state_at(phases, p, (0.0, 1.0, 0.0), 40 * 30.0) == pytest.approx((1 - ma - mf, ma, mf), abs=1e-12)


@pytest.mark.slow
def test_the_intermittent_optimum_beats_the_continuous_posture_where_recovery_differs(paper_r):
    cont, shared = paper_r
    assert shared.success and shared.holds[0]["posture"] == "shared"
    c = shared.comparison
    assert c["endurance_s"] == pytest.approx(cont.endurance_s, rel=1e-12)
    # 3CC-r: the joints recover at different rates r·R, so loading the fast recoverers pays
    assert shared.endurance_s > 1.1 * c["endurance_s"]
    assert shared.failure_cycle >= c["failure_cycle"]
    # it is not the continuous-hold optimum: that one holds longer without rests
    assert shared.holds[0]["continuous_endurance_s"] <= cont.holds[0]["continuous_endurance_s"] * (1 + 1e-9)
    assert shared.search["postures_evaluated"] > 1000 and shared.search["candidates_polished"] >= 2


@pytest.mark.parametrize("family", ["3cc", "3cc-r"])
@pytest.mark.parametrize("mass, wrist", [(10.0, (0.40, 1.05)), (20.0, (0.30, 1.10)), (30.0, (0.35, 0.95))])
@pytest.mark.slow
def test_the_intermittent_optimum_never_loses(family, mass, wrist):
    res = fp.schedule(fp.work_rest(15, 15, box_mass_kg=mass, wrist=wrist), fatigue_model=family, posture="shared",
                      search_points=1500)
    assert res.success
    c = res.comparison
    assert c, "the continuous-hold optimum is the reference"
    assert res.endurance_s >= c["endurance_s"] * (1 - 1e-12)
    if res.holds_forever:
        assert c["holds_forever"] in (True, False)
    # the answer is re-simulated: reloading it re-checks every number
    again = ScheduleResult.from_json_dict(json.loads(json.dumps(_encoded(res))))
    assert again.endurance_s == res.endurance_s


def _encoded(res):
    from fatigue_posture.io import encode_json

    return encode_json(res.to_dict())


@pytest.mark.slow
def test_answers_duty_cycle_and_rest(paper_r):
    _, shared = paper_r
    dc = shared.answers["sustainable_duty_cycle"]
    task = shared.task
    D = dc["duty_cycle"]
    assert 0 < D < 1 and dc["period_s"] == 30.0
    for factor, forever in ((1 - 1e-6, True), (1 + 1e-6, False)):
        res = fp.schedule(Schedule((SchedulePhase("hold", D * factor * 30, posture=_given(shared)),
                                    SchedulePhase("rest", (1 - D * factor) * 30))), task=task)
        assert res.holds_forever is forever
    rest = shared.answers["minimum_rest"]
    assert rest["limiting_joint"] in rest["joints"]
    assert rest["rest_s"] == max(rest["joints"].values())
    assert rest["rest_s"] > 0


def _given(res) -> dict:
    """The result's hold posture as a given posture (angles of the anatomical joints, rad)."""
    return {k: v for k, v in res.holds[0]["q"].items() if not k.startswith("global_")}


@pytest.mark.slow
def test_a_given_posture_is_used_as_given(paper_r):
    cont, _ = paper_r
    res = fp.schedule(Schedule((SchedulePhase("hold", 20, posture=_given(cont)), SchedulePhase("rest", 10))), task=cont.task)
    assert res.success and res.holds[0]["posture"] == "given"
    assert res.endurance_s == pytest.approx(cont.endurance_s, rel=1e-9)
    with pytest.raises(InputError, match="wrist"):
        fp.schedule(Schedule((SchedulePhase("hold", 20, wrist=(0.2, 1.3), posture=_given(cont)),)), task=cont.task)
    with pytest.raises(InputError, match="unknown joint"):
        fp.schedule(Schedule((SchedulePhase("hold", 20, posture={"elbw": -1.0}),)))


def test_schedule_validation():
    with pytest.raises(InputError, match="work_s"):
        work_rest(0, 10)
    with pytest.raises(InputError, match="rest_s"):
        work_rest(10, -1)
    with pytest.raises(InputError, match="hold phase"):
        Schedule((SchedulePhase("rest", 10),)).validate()
    with pytest.raises(InputError, match="cycles"):
        Schedule((SchedulePhase("hold", 10),), cycles=0).validate()
    with pytest.raises(InputError, match="posture"):
        Schedule((SchedulePhase("hold", 10, posture="best"),)).validate()
    with pytest.raises(InputError, match="same box mass"):
        fp.schedule(Schedule((SchedulePhase("hold", 10, box_mass_kg=10, posture="shared"), SchedulePhase("rest", 5),
                              SchedulePhase("hold", 10, box_mass_kg=20, posture="shared"))))


@pytest.mark.slow
def test_a_tampered_result_is_refused(paper_r, tmp_path):
    cont, shared = paper_r
    for res in (cont, shared):
        path = res.save(tmp_path / "s.json")
        assert load_schedule_result(path).endurance_s == res.endurance_s
    data = json.loads((tmp_path / "s.json").read_text())  # the shared one: answers and comparison too
    for edit, key in (
        (lambda d: d["joints"]["elbow"].update(failure_cycle=99), "failure_cycle"),
        (lambda d: d["joints"]["knee"].update(endurance_s=1.0), "endurance_s"),
        (lambda d: d["holds"][0]["target_load"].update(elbow=0.1), r"target_load.elbow is not what its torque gives"),
        (lambda d: d["joints"]["spine"]["final_state"].update(MF=0.9), "final_state"),
        (lambda d: d["joints"]["elbow"].update(r=1.0), "joints.elbow.r"),
        (lambda d: d["joints"]["elbow"].update(failed_within_cycles=False), "failed_within_cycles"),
        (lambda d: d.update(cycles_completed=999), "cycles_completed"),
        (lambda d: d.update(holds_forever=True), "holds_forever"),
        (lambda d: d.update(model="3cc"), "model"),
        (lambda d: d["answers"]["sustainable_duty_cycle"].update(duty_cycle=0.9), "sustainable_duty_cycle"),
        (lambda d: d["answers"]["minimum_rest"].update(rest_s=1.0), "minimum_rest"),
        (lambda d: d["comparison"].update(endurance_s=1e6), "comparison.endurance_s"),
    ):
        bad = json.loads(json.dumps(data))
        edit(bad)
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(InputError, match=key):
            load_schedule_result(tmp_path / "bad.json")


@pytest.mark.slow
def test_simulate_cli_writes_the_timeline_keys(tmp_path, capsys):
    out = tmp_path / "s.json"
    code = main(["simulate", "--joint", "elbow", "--target-load", "0.5", "--work-s", "20", "--rest-s", "10", "--cycles", "50",
                 "--fatigue-model", "3cc-r", "--json", str(out), "-q"])
    assert code == 0
    d = json.loads(out.read_text())
    for key in ("cycles_completed", "endurance_s", "failing_joint", "final_state", "model", "r"):
        assert key in d
    assert d["model"] == "3cc-r" and d["r"] == 15.0 and d["failing_joint"] == "elbow"
    p = fp.paper_task().with_fatigue_model("3cc-r").joint_params("elbow")
    jt = simulate_timeline(work_rest(20, 10).load_phases({0: 0.5}), p, (0.0, 1.0, 0.0), 50)
    assert d["endurance_s"] == jt.endurance_s and d["cycles_completed"] == jt.cycles_completed
    assert set(d["final_state"]) == {"MR", "MA", "MF"}
    # plain 3CC at a load it holds forever: holds_forever, no failing joint
    code = main(["simulate", "--joint", "ankle", "--target-load", "0.05", "--work-s", "20", "--rest-s", "10", "--cycles", "960",
                 "--fatigue-model", "3cc", "--json", str(out), "-q"])
    d = json.loads(out.read_text())
    assert code == 0 and d["holds_forever"] is True and d["failing_joint"] is None and d["cycles_completed"] == 960
    assert d["r"] == 1.0 and d["model"] == "3cc"


@pytest.mark.parametrize("argv, text", [
    (["--work-s", "0"], "--work-s"),
    (["--work-s", "10", "--rest-s", "-1"], "--rest-s"),
    (["--work-s", "10", "--cycles", "0"], "--cycles"),
    (["--rest-s", "10"], "needs --work-s"),
    (["--work-s", "10", "--r", "0"], "--r must"),
    (["--work-s", "10", "--fatigue-model", "3cc", "--r", "5"], "needs --fatigue-model 3cc-r"),
    (["--work-s", "10", "--fatigue-preset", "nope"], "unknown fatigue preset"),
    (["--work-s", "10", "--duty-cycle"], "needs a rest"),
    (["--work-s", "10", "--rest-s", "5", "--recover", "1.5"], "--recover"),
])
def test_simulate_cli_bad_input(argv, text, capsys, tmp_path):
    out = tmp_path / "x.json"
    code = main(["simulate", "--joint", "elbow", "--target-load", "0.5", "--json", str(out), *argv])
    err = capsys.readouterr().err
    assert code == 2 and text in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_schedule_cli(tmp_path, capsys):
    exp = tmp_path / "w.toml"
    exp.write_text('[fatigue]\nmodel = "3cc-r"\n[timeline]\nrepeat = 960\n[[timeline.phase]]\nkind = "hold"\nduration_s = 20\n'
                   'box_mass_kg = 10\n[[timeline.phase]]\nkind = "rest"\nduration_s = 10\n')
    out = tmp_path / "r.json"
    assert main(["schedule", str(exp), "--json", str(out), "-q"]) == 0
    d = json.loads(out.read_text())
    assert d["holds_forever"] is True and d["cycles_completed"] == 960 and d["model"] == "3cc-r"
    for rec in d["joints"].values():
        assert rec["holds_forever"] and set(rec["final_state"]) == {"MR", "MA", "MF"} and rec["r"] == 15.0
    bad = tmp_path / "b.toml"
    bad.write_text('[timeline]\n[[timeline.phase]]\nkind = "rest"\nduration_s = 10\n')
    assert main(["schedule", str(bad)]) == 2
    assert "at least one hold" in capsys.readouterr().err
    bad.write_text('[fatigue]\nr = 3\nmodel = "3cc"\n[timeline]\n[[timeline.phase]]\nduration_s = 10\n')
    assert main(["schedule", str(bad)]) == 2
    assert "3cc-r" in capsys.readouterr().err
    bad.write_text('[task]\nbox_mass_kg = 10\n')
    assert main(["schedule", str(bad)]) == 2
    assert "no [timeline]" in capsys.readouterr().err


def test_experiment_files_take_the_fatigue_model():
    from fatigue_posture.studies.load import experiment_from_dict

    exp = experiment_from_dict({"fatigue": {"preset": "rakshit2021-male", "joints": {"spine": {"r": 20}}}})
    task = exp.task()
    assert task.fatigue_model == "3cc-r"
    assert task.fatigue["elbow"] == {"F": 0.01302, "R": 0.00188, "r": 8.99}
    assert task.fatigue["spine"]["r"] == 20.0 and task.fatigue["shoulder"]["r"] == 15.0
    # a sweep may vary r
    t2 = exp.task({"fatigue.joints.elbow.r": 30.0})
    assert t2.fatigue["elbow"]["r"] == 30.0
    with pytest.raises(InputError, match="fatigue.r_rule"):
        experiment_from_dict({"fatigue": {"model": "3cc-r", "r_rule": "sometimes"}})
    plain = experiment_from_dict({})
    assert "model" not in plain.base["fatigue"]  # the plain 3CC's spec (and experiment ids) are unchanged


@pytest.mark.slow
def test_rest_rule_keeps_the_continuous_hold_and_relaxing_changes_it():
    base = fp.paper_task()
    a = fp.solve(task=base)
    b = fp.solve(task=base.with_fatigue_model("3cc-r"))
    c = fp.solve(task=base.with_fatigue_model("3cc-r", rule="relaxing"))
    assert b.endurance_s == a.endurance_s  # r applies at TL = 0 only: a hold is the plain 3CC exactly
    assert c.success and c.endurance_s > a.endurance_s  # r·R during the first 0.1 s of relaxation from M_A = 1
    assert c.endurance_s == pytest.approx(c.resimulated_endurance_s, rel=1e-6)
    assert np.isfinite(c.endurance_s) and math.isclose(c.endurance_s, a.endurance_s, rel_tol=1e-3)


def test_phase_limits_and_an_unsettled_active_fraction_are_refused():
    from fatigue_posture.fatigue.three_compartment import ThreeCompartmentParams
    from fatigue_posture.fatigue.timeline import LoadPhase

    for d in (1e-5, 1e308, float("nan")):
        with pytest.raises(InputError, match="phase duration"):
            LoadPhase(d, 0.5)
    # slow development and relaxation with millisecond phases: M_A does not settle, so no shortcut answers
    slow = ThreeCompartmentParams(F=0.00912, R=0.00094, L_D=0.01, L_R=0.01)
    with pytest.raises(InputError, match="does not settle"):
        simulate_timeline([LoadPhase(1e-3, 0.5), LoadPhase(1e-3, 0.0, "rest")], slow, (0.0, 1.0, 0.0))


def test_shift_outcomes_name_only_what_happens_within_it():
    # completes 5 cycles, would fail in cycle 34: no failing joint, but the later failure is stated
    res = fp.schedule(fp.work_rest(20, 10, 5, box_mass_kg=10.0))
    assert res.success and res.failing_joint is None and res.failing_joints == []
    assert res.cycles_completed == 5 and res.failure_cycle > 5 and "would fail" in res.message
    # until failure and held forever: no end state, the rest answer after a cycle at the periodic state
    res = fp.schedule(fp.work_rest(20, 10, box_mass_kg=5.0), fatigue_model="3cc-r", recover=0.99)
    assert res.holds_forever and res.cycles_completed is None
    assert all(r["final_state"] is None and r["periodic_state"] is not None for r in res.joints.values())
    assert "periodic steady state" in res.answers["minimum_rest"]["after"]


@pytest.mark.slow
def test_bad_schedules_are_refused_before_any_optimization(paper_r, tmp_path):
    cont, _ = paper_r
    bent = {**_given(cont), "spine": math.radians(-30.0)}
    with pytest.raises(InputError, match="hold phase 1: given posture: spine"):
        fp.schedule(Schedule((SchedulePhase("hold", 20, posture=bent),)), task=cont.task)
    two = Schedule((SchedulePhase("hold", 10), SchedulePhase("rest", 5), SchedulePhase("hold", 10)))
    with pytest.raises(InputError, match="one hold and at most one rest"):
        fp.schedule(two, duty_cycle=True)
    from fatigue_posture.studies.load import experiment_from_dict

    with pytest.raises(InputError, match="timeline.duty_cycle"):
        experiment_from_dict({"timeline": {"duty_cycle": True, "phase": [{"duration_s": 5}, {"duration_s": 5}]}})


def test_a_failed_mass_of_the_curve_keeps_its_mass():
    """A box mass whose schedule has no answer (no hold, so no hold mass) is still its row's mass (was None: a traceback)."""
    from types import SimpleNamespace

    from fatigue_posture.studies.schedule_study import curve_rows

    failed = SimpleNamespace(holds=[], success=False, failure_cycle=None, endurance_s=float("nan"),
                             failing_joint="", holds_forever=False, message="no feasible posture")
    rows = curve_rows([failed], [500])
    assert rows[0]["box_mass_kg"] == 500.0 and rows[0]["success"] is False and rows[0]["endurance_s"] is None
