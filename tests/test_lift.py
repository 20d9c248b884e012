"""Repetitive lifting (optimize/lift*.py, lifting.py, results/lift.py): the motion, its re-check, fatigue over cycles, re-planning."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from fatigue_posture.body.dynamics import joint_torques
from fatigue_posture.errors import InputError
from fatigue_posture.fatigue.ode import simulate_time_varying
from fatigue_posture.fatigue.repetition import resimulate_cycles
from fatigue_posture.fatigue.three_compartment import target_load
from fatigue_posture.lifting import LiftTask
from fatigue_posture.niosh import niosh_lift
from fatigue_posture.optimize.lift import solve_lift
from fatigue_posture.results.motion import CHECK_FACTOR
from fatigue_posture.optimize.session import session_for
from fatigue_posture.results.lift import LiftResult, fixed_motion_outcome

from conftest import LIFT_INTERVALS as N


@pytest.fixture(scope="module")
def session():
    return session_for()


@pytest.fixture(scope="module")
def lift20(lift_task):
    return lift_task


@pytest.fixture(scope="module")
def result(lift_result):
    return lift_result


def _array(motion, key, model):
    return np.column_stack([motion[key][n] for n in model.joint_names])


def test_the_lift_converges_and_passes_the_10x_recheck(result):
    assert result.success, result.message
    assert result.solver["converged"] and result.solver["status"] == "Solve_Succeeded"
    check = result.fine_check
    assert check["passed"] and check["samples"] == 2 * (N * CHECK_FACTOR + 1)
    assert check["dynamics_residual_N_m"] < 1e-8 and check["feet_error_m"] < 1e-12
    assert result.dynamics_residual_max == check["dynamics_residual_N_m"]


def test_output_torques_are_numeric_pinocchios_of_the_output_trajectory(session, result):
    model = session.model
    q, qd, qdd, tau = (_array(result.motion, k, model) for k in ("q", "qd", "qdd", "tau"))
    box = np.asarray(result.motion["box_mass_kg"])
    for k in range(0, len(q), 7):
        np.testing.assert_allclose(joint_torques(model, q[k], qd[k], qdd[k], box[k]), tau[k], atol=1e-8)


def test_the_wrist_goes_from_the_pick_to_the_place_and_stops_there(session, result, lift20):
    model = session.model
    pm, data = model.pin_model, model.pin_model.createData()
    t = np.asarray(result.motion["t"])
    q, qd = _array(result.motion, "q", model), _array(result.motion, "qd", model)
    carry = lift20.durations[0]
    for time, target in ((0.0, lift20.pick), (carry, lift20.place), (lift20.cycle_s, lift20.pick)):
        k = int(np.argmin(np.abs(t - time)))
        assert t[k] == pytest.approx(time, abs=1e-12)
        pin.framesForwardKinematics(pm, data, model.to_pinocchio(q[k]))
        w = data.oMf[model.frame_ids[model.wrist_frame]].translation
        assert (w[2], w[1]) == pytest.approx(target, abs=1e-7)
        assert np.abs(qd[k]).max() < 1e-9
    assert set(result.motion["phase"]) == {"carry", "return"}
    assert all(m == (20.0 if ph == "carry" else 0.0) for ph, m in zip(result.motion["phase"], result.motion["box_mass_kg"]))


def test_vertical_ground_impulse_is_the_weight_over_each_phase(session, result, lift20):
    """Each phase starts and ends at rest, so ∫ f_y dt = (body + box) g T_phase (Newton; no momentum is left)."""
    model = session.model
    t = np.asarray(result.motion["t"])
    fy = np.asarray(result.motion["ground_reaction"]["fy"])
    phase = np.asarray(result.motion["phase"])
    g = -model.gravity[1]
    for ph, d, m in (("carry", lift20.durations[0], 20.0), ("return", lift20.durations[1], 0.0)):
        sel = phase == ph
        impulse = np.trapezoid(fy[sel], t[sel])
        assert impulse == pytest.approx((model.body_mass + m) * g * d, rel=2e-4)
    assert fy.min() > 0.0
    heel, toe = lift20.task.support
    zmp = np.asarray(result.motion["zmp_z_m"])
    assert heel - 0.005 <= zmp.min() and zmp.max() <= toe + 0.005


def test_the_effort_objective_is_the_integral_of_squared_target_loads(session, result):
    model = session.model
    t = np.asarray(result.motion["t"])
    tau = _array(result.motion, "tau", model)
    lo, hi = model.torque_limits()
    keep = [k for k, n in enumerate(model.joint_names) if not n.startswith("global")]
    rate = (np.where(tau >= 0, tau / hi, tau / lo)[:, keep] ** 2).sum(axis=1)
    phase = np.asarray(result.motion["phase"])
    total = sum(np.trapezoid(rate[phase == ph], t[phase == ph]) for ph in ("carry", "return"))
    assert total == pytest.approx(result.solver["objective"], rel=0.02)  # the NLP integrates at 3 points per interval


@pytest.mark.slow
def test_fatigue_over_cycles_matches_solve_ivp_on_the_same_loads(result, lift20):
    loads = {j: np.asarray(v) for j, v in result.fatigue_loads["loads"].items()}
    durations = np.asarray(result.fatigue_loads["durations_s"])
    params = {j: lift20.task.joint_params(j) for j in loads}
    resim = resimulate_cycles(durations, loads, params, lift20.task.initial_state, cycles=3)
    for j, r in resim.items():
        for c in range(3):
            rec = result.cycles[c]
            assert rec["MF_end"][j] == pytest.approx(r.cycle_end_states[c][2], abs=1e-8)
            assert rec["RC_end"][j] == pytest.approx(r.cycle_end_states[c][0] + r.cycle_end_states[c][1], abs=1e-8)


@pytest.mark.slow
def test_piecewise_constant_loads_converge_to_the_continuous_load(session, result, lift20):
    """One cycle of the first joint to fail: solve_ivp on TL(t) of the spline itself vs the 10x piecewise-constant loads."""
    model = session.model
    problem = session.lift_problem(N)
    joint = result.failing_joint
    spec = model.params.joint(joint)
    nodes = {ph: {k: np.asarray(v) for k, v in result.nodes[ph].items()} for ph in result.nodes}
    carry, back = lift20.durations
    dyn = session.dynamics

    def tl(t):
        ph, t0, d, m = ("carry", 0.0, carry, 20.0) if t < carry else ("return", carry, back, 0.0)
        k = min(int((t - t0) / (d / N)), N - 1)
        tau = dyn.torques(*problem.feet.evaluate(*_spline_at(nodes[ph], d / N, k, t - t0 - k * d / N)), m)
        return float(target_load(tau[model.index(joint)], spec.torque_lower, spec.torque_upper))

    cont = simulate_time_varying(tl, lift20.task.joint_params(joint), lift20.task.initial_state, t_end=lift20.cycle_s,
                                 breakpoints=[carry], rtol=1e-9, atol=1e-11)
    mf_cont = cont.MF[-1]
    mf_pc = result.cycles[0]["MF_end"][joint]
    assert abs(mf_pc - mf_cont) < 2e-4 * max(mf_cont, 1e-3) + 1e-7


def _spline_at(nodes, h, k, s):
    a0, a1 = nodes["sdd"][k], nodes["sdd"][k + 1]
    da = (a1 - a0) / h
    return (nodes["s"][k] + nodes["sd"][k] * s + a0 * s**2 / 2 + da * s**3 / 6,
            nodes["sd"][k] + a0 * s + da * s**2 / 2, a0 + da * s)


def test_cycles_to_failure_and_the_failing_cycle(result, lift20):
    n = result.cycles_to_failure
    assert n is not None and n >= 1 and result.failing_joint in lift20.task.fatigue_joints
    last = result.cycles[-1]
    assert last["ended_by_failure"] and last["cycle"] == n + 1
    assert result.endurance_s == pytest.approx(last["t_end_s"])
    assert n * lift20.cycle_s < result.endurance_s <= (n + 1) * lift20.cycle_s
    before = result.cycles[-2]  # the last whole cycle: every joint still had what the motion needs at its peak?
    assert all(before["RC_end"][j] > 0 for j in before["RC_end"])
    assert last["RC_end"][result.failing_joint] <= last["peak_TL"][result.failing_joint] + 1e-9


def test_a_rest_after_each_cycle_never_shortens_the_work(result, lift20):
    loads = {j: np.asarray(v) for j, v in result.fatigue_loads["loads"].items()}
    durations = np.asarray(result.fatigue_loads["durations_s"])
    base = fixed_motion_outcome(lift20, durations, loads)
    assert base.cycles_to_failure == result.cycles_to_failure
    rested = fixed_motion_outcome(replace(lift20, rest_s=6.0), durations, loads)
    assert rested.cycles_to_failure is None or rested.cycles_to_failure >= base.cycles_to_failure
    heavier = fixed_motion_outcome(lift20, durations, {j: 1.2 * v for j, v in loads.items()})
    assert heavier.cycles_to_failure <= base.cycles_to_failure


def test_replanned_lift_respects_the_residual_capacity(result):
    rp = result.replanned
    assert rp is not None and rp["max_cycles"] == 3 and len(rp["cycles"]) == 3
    plan = rp["plans"][0]
    assert plan["cycle"] == 2 and plan["converged"]
    rc_start = rp["cycles"][0]["RC_end"]
    assert plan["capacity"] == pytest.approx(rc_start)
    for j, peak in rp["cycles"][1]["peak_TL"].items():
        assert peak <= rc_start[j] + 0.02  # bounded at 3 points per interval; the 10x samples may exceed slightly
    assert rp["cycles"][0]["RC_end"] == pytest.approx(result.cycles[0]["RC_end"], abs=1e-12)  # cycle 1 is the fixed motion


def test_niosh_is_evaluated_for_the_same_lift(result, lift20):
    ref = niosh_lift(20.0, h_m=0.35, v_origin_m=0.75, v_destination_m=1.0, frequency_per_min=10.0, duration_h=1.0,
                     coupling="good", h_destination_m=0.35).to_json_dict()
    assert result.niosh["rwl_kg"] == pytest.approx(ref["rwl_kg"])
    assert result.niosh["lifting_index"] == pytest.approx(20.0 / ref["rwl_kg"])
    assert result.niosh["multipliers"]["VM"] == pytest.approx(1.0)  # the pick is at NIOSH's knuckle height, V = 75 cm


@pytest.mark.slow
def test_json_round_trip_and_tampering(tmp_path, result):
    from fatigue_posture.api import load_result

    path = result.save(tmp_path / "lift.json")
    back = load_result(path)
    assert isinstance(back, LiftResult)
    assert back.cycles_to_failure == result.cycles_to_failure and back.failing_joint == result.failing_joint
    assert back.endurance_s == pytest.approx(result.endurance_s)
    data = json.loads(path.read_text())
    for key, value, match in (("cycles_to_failure", result.cycles_to_failure + 5, "disagree"),
                              ("endurance_s", result.endurance_s * 1.01, "disagrees"),
                              ("success", True, None)):
        bad = dict(data)
        bad[key] = value
        if key == "success":
            bad["fine_check"] = {**data["fine_check"], "passed": False}
            match = "do not pass"
        (tmp_path / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(InputError, match=match):
            load_result(tmp_path / "bad.json")
    loads = json.loads(path.read_text())
    joint = result.failing_joint
    loads["fatigue_loads"]["loads"][joint] = [2 * x for x in loads["fatigue_loads"]["loads"][joint]]
    (tmp_path / "bad.json").write_text(json.dumps(loads))
    with pytest.raises(InputError, match="disagree"):
        load_result(tmp_path / "bad.json")


@pytest.mark.slow
def test_a_heavier_box_costs_more_effort_and_fewer_cycles(session, result):
    light = solve_lift(session, LiftTask(box_mass_kg=10.0, intervals=N))
    assert light.success, light.message
    assert light.solver["objective"] < result.solver["objective"]
    assert light.cycles_to_failure is None or light.cycles_to_failure > result.cycles_to_failure


@pytest.mark.parametrize("kwargs, match", [
    ({"box_mass_kg": -1.0}, "box mass must be"),
    ({"box_mass_kg": 0.0}, r"box mass must be a number in \(0, "),
    ({"box_mass_kg": 10.0, "pick": (-0.2, 0.75)}, "pick z must be a number in"),
    ({"box_mass_kg": 10.0, "rest_s": 1e-4}, "rest time must be 0 or at least"),
    ({"box_mass_kg": 10.0, "cycle_s": 0.2}, "is too short for 15 intervals per phase"),
    ({"box_mass_kg": True}, "box mass must be"),
    ({"box_mass_kg": float("nan")}, "box mass must be"),
    ({"box_mass_kg": 10.0, "cycle_s": 0.0}, "cycle time must be"),
    ({"box_mass_kg": 10.0, "rest_s": -1.0}, "rest time must be"),
    ({"box_mass_kg": 10.0, "carry_fraction": 0.9}, "carry fraction must be"),
    ({"box_mass_kg": 10.0, "intervals": 1}, "intervals per phase"),
    ({"box_mass_kg": 10.0, "pick": (0.35,)}, "pick must be two numbers"),
    ({"box_mass_kg": 10.0, "place": (0.35, math.inf)}, "place y must be"),
    ({"box_mass_kg": 10.0, "pick": (0.3, 1.0), "place": (0.3, 1.0)}, "different locations"),
    ({"box_mass_kg": 10.0, "work_hours": 9.0}, "work duration must be"),
    ({"box_mass_kg": 10.0, "coupling": "sticky"}, "coupling must be one of good, fair, poor"),
])
def test_bad_lift_tasks_are_one_line_errors(kwargs, match):
    with pytest.raises(InputError, match=match) as err:
        LiftTask(**kwargs)
    assert "\n" not in str(err.value)


def test_bad_solver_arguments_are_refused_before_solving(session, lift20):
    for kw, match in (({"replan_every": 0}, "replan_every must be"), ({"max_cycles": 0}, "max_cycles must be")):
        with pytest.raises(InputError, match=match):
            solve_lift(session, lift20, **kw)


@pytest.mark.slow
def test_3cc_r_without_rest_is_3cc_on_a_lift(result, lift20):
    """r·R needs TL = 0 (the rest rule): a lift's loads never reach it, so 3CC-r gives 3CC's cycles exactly."""
    loads = {j: np.asarray(v) for j, v in result.fatigue_loads["loads"].items()}
    assert min(v.min() for v in loads.values()) > 0.0
    durations = np.asarray(result.fatigue_loads["durations_s"])
    plain = fixed_motion_outcome(lift20, durations, loads)
    r_lift = replace(lift20, task=lift20.task.with_fatigue_model("3cc-r"))
    assert r_lift.task.joint_params("spine").r > 1.0
    with_r = fixed_motion_outcome(r_lift, durations, loads)
    assert with_r.cycles_to_failure == plain.cycles_to_failure and with_r.failing_joints == plain.failing_joints
    assert with_r.endurance_s == plain.endurance_s
    rested = fixed_motion_outcome(replace(r_lift, rest_s=6.0), durations, loads)
    plain_rested = fixed_motion_outcome(replace(lift20, rest_s=6.0), durations, loads)
    assert rested.cycles_to_failure is None or rested.cycles_to_failure > plain_rested.cycles_to_failure


def test_numpy_inputs_are_numbers():
    t = LiftTask(box_mass_kg=np.float64(12.0), pick=np.array([0.3, 0.8]), place=(np.float32(0.35), 1.0))
    assert t.pick == (0.3, 0.8) and isinstance(t.box_mass_kg, float)


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(success="no"), "success must be true or false"),
    (lambda d: d["fine_check"].update(dynamics_residual_N_m=50.0), "do not pass"),
    (lambda d: d.update(fatigue=[]), None),
    (lambda d: d["fatigue_loads"].update(loads=[1, 2]), "fatigue_loads"),
    (lambda d: d.update(fine_check=[]), "fine_check must be an object"),
    (lambda d: d.update(failing_joints=["knee"]), "failing_joints"),
    (lambda d: d["replanned"].update(cycles_to_failure=9999), "replanned"),
    (lambda d: d["replanned"].update(stopped_because="tired"), "replanned"),
    (lambda d: d["inputs"].update(task="x"), "inputs"),
])
def test_malformed_or_tampered_lift_files_are_one_line_errors(tmp_path, result, edit, match):
    from fatigue_posture.api import load_result

    data = json.loads(result.save(tmp_path / "lift.json").read_text())
    edit(data)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    if match is None:  # the stored fatigue is replaced by the re-derived one, never trusted
        back = load_result(tmp_path / "bad.json")
        assert back.fatigue["cycles_to_failure"] == result.cycles_to_failure
        return
    with pytest.raises(InputError, match=match) as err:
        load_result(tmp_path / "bad.json")
    assert "\n" not in str(err.value)


def test_a_non_finite_motion_fails_the_recheck(session, result, lift20):
    from fatigue_posture.results.motion import FineMotion, check_motion

    model = session.model
    m = result.motion
    arr = lambda key: np.column_stack([m[key][n] for n in model.joint_names])  # noqa: E731
    tau = arr("tau")
    tau[5, 4] = np.nan
    motion = FineMotion(t=np.asarray(m["t"]), phase=tuple(m["phase"]), q=arr("q"), qd=arr("qd"), qdd=arr("qdd"), tau=tau,
                        grf=np.column_stack([m["ground_reaction"][k] for k in ("fz", "fy", "moment")]),
                        zmp_z=np.asarray(m["zmp_z_m"]), box_mass_kg=np.asarray(m["box_mass_kg"]))
    check = check_motion(model, session.statics, lift20, motion)
    assert not check["finite"] and not check["passed"]


@pytest.mark.slow
def test_replanned_3cc_r_without_rest_is_replanned_3cc(session, result, lift20):
    """The re-planning sees the fatigue model only through RC; without TL = 0 the two models give the same RC."""
    r_lift = replace(lift20, task=lift20.task.with_fatigue_model("3cc-r"))
    other = solve_lift(session, r_lift, replan=True, replan_cycles=3)
    a, b = result.replanned, other.replanned
    assert len(a["cycles"]) == len(b["cycles"]) == 3 and len(a["plans"]) == len(b["plans"]) == 2
    for x, y in zip(a["cycles"], b["cycles"]):
        assert x["RC_end"] == pytest.approx(y["RC_end"], abs=1e-12) and x["peak_TL"] == pytest.approx(y["peak_TL"], abs=1e-12)
    for x, y in zip(a["plans"], b["plans"]):
        assert x["capacity"] == pytest.approx(y["capacity"], abs=1e-12)


def test_a_coarse_motion_refines_exactly_onto_a_finer_grid(session, result, lift20):
    """The coarse grid's spline is the fine grid's: refined nodes satisfy the fine defects and give the same motion everywhere."""
    from fatigue_posture.optimize.lift import coarse_intervals, refined_motion
    from fatigue_posture.results.motion import PHASES, sample_motion

    assert (coarse_intervals(15), coarse_intervals(8), coarse_intervals(7), coarse_intervals(4)) == (5, 4, None, None)
    nodes = {ph: {k: np.asarray(v) for k, v in result.nodes[ph].items()} for ph in PHASES}
    fine = refined_motion(nodes, lift20.durations, 3 * N)
    problem = session.lift_problem(3 * N)
    values = problem.x.unpack(problem.pack_motion(fine))
    for ph, d in zip(PHASES, lift20.durations):
        h = d / (3 * N)
        S, SD, SDD = (values[f"{ph}_{v}"].reshape(3 * N + 1, -1).T for v in ("s", "sd", "sdd"))
        dv = SD[:, 1:] - SD[:, :-1] - h * (SDD[:, :-1] + SDD[:, 1:]) / 2
        dq = S[:, 1:] - S[:, :-1] - h * SD[:, :-1] - h**2 * (2 * SDD[:, :-1] + SDD[:, 1:]) / 6
        assert np.abs(dv).max() < 1e-12 and np.abs(dq).max() < 1e-12
        coarse_q, fine_q = sample_motion(nodes[ph], d, 6)[1], sample_motion(fine[ph], d, 2)[1]
        np.testing.assert_allclose(fine_q, coarse_q, atol=1e-12)
    with pytest.raises(InputError, match="does not refine"):
        refined_motion(nodes, lift20.durations, N + 1)


@pytest.mark.slow
def test_a_10_kg_lift_at_15_intervals_converges_from_the_coarse_start(session):
    """Issue 28: from the smooth steps on the fine grid IPOPT ended Infeasible_Problem_Detected (about 1100 iterations) at 10 kg and
    15 intervals; the coarse-to-fine start converges to a lift that passes the 10x re-check (measured: 102 cycles, shoulder)."""
    lift = LiftTask(box_mass_kg=10.0, intervals=15)
    r = solve_lift(session, lift, max_cycles=200)
    assert r.success, r.message
    assert r.solver["status"] == "Solve_Succeeded" and r.fine_check["passed"]
    assert r.cycles_to_failure == 102 and r.failing_joint == "shoulder"
    assert r.solver["objective"] == pytest.approx(0.390829, rel=1e-5)


def _full_rows(monkeypatch):
    """Every clearance point selected (the radius infinite): every solve is the full NLP, as before the active set."""
    import fatigue_posture.optimize.lift as lift_module

    monkeypatch.setattr(lift_module, "ACTIVE_SET_RADIUS_M", math.inf)


def test_the_active_set_lift_is_the_full_rows_lift(session, result, lift20, monkeypatch):
    """The shared lift solved with a subset of the clearance points (each NLP's left-out points >= 2 cm clear) and the same lift with
    every clearance row: the same effort, cycles, failing joint and re-plans."""
    count = len(session.statics.clearance_entries)
    assert all(r["points"] < count for r in result.solver["nlp_solves"])  # the active set did leave points out
    assert result.solver["clearance_min_m"] < 1e-6  # and some clearance is active at the answer
    _full_rows(monkeypatch)
    full = solve_lift(session, lift20, replan=True, replan_cycles=3)
    assert full.success and full.fine_check["passed"], full.message
    assert all(r["points"] == count for r in full.solver["nlp_solves"])
    assert full.solver["objective"] == pytest.approx(result.solver["objective"], rel=1e-8)
    assert (full.cycles_to_failure, full.failing_joint) == (result.cycles_to_failure, result.failing_joint)
    assert full.fine_check["box_penetration_m"] == pytest.approx(result.fine_check["box_penetration_m"], abs=1e-6)
    a, b = full.replanned, result.replanned
    assert len(a["plans"]) == len(b["plans"]) == 2 and all(p["converged"] for p in a["plans"] + b["plans"])
    for x, y in zip(a["plans"], b["plans"]):
        assert x["objective"] == pytest.approx(y["objective"], rel=1e-8)
        assert x["capacity"] == pytest.approx(y["capacity"], rel=1e-6)


def test_a_left_out_point_that_ends_up_too_close_is_added(session, result, lift20, monkeypatch):
    """The shared lift with a deliberately small first subset on its grid: the answer's closest point left out. Without the
    verification (margin -inf) the motion goes into the box there; with it the point is added, the NLP solved again warm, and the answer
    is the lift's."""
    import fatigue_posture.optimize.lift as lift_module
    from fatigue_posture.results.motion import PHASES, carry_clearances, lift_feet

    nodes = {ph: {k: np.asarray(v) for k, v in result.nodes[ph].items()} for ph in PHASES}
    minima = carry_clearances(lift_feet(session.model), session.statics, lift20, nodes, 5).min(axis=0)
    closest = int(np.argmin(minima))
    assert abs(minima[closest]) < 1e-6  # an active clearance of the answer
    original = lift_module.solve_active
    seen: list = []

    def too_small(session_, lift, start, cap, **kw):
        if lift.intervals == N and not seen:  # the first solve on the lift's grid: its selection without the closest point
            feet = lift_feet(session_.model)
            near = carry_clearances(feet, session_.statics, lift, start, 5).min(axis=0) < lift_module.ACTIVE_SET_RADIUS_M
            kw["initial"] = tuple(int(p) for p in np.flatnonzero(near) if p != closest)
            seen.append(kw["initial"])
        return original(session_, lift, start, cap, **kw)

    monkeypatch.setattr(lift_module, "solve_active", too_small)
    checked = solve_lift(session, lift20)
    fine = [r for r in checked.solver["nlp_solves"] if r["intervals"] == N]
    assert len(fine) >= 2 and closest in fine[0]["added"]
    assert checked.success and checked.solver["objective"] == pytest.approx(result.solver["objective"], rel=1e-8)
    assert checked.cycles_to_failure == result.cycles_to_failure
    assert session.lift_problem(N, seen[0]) is session.lift_problem(N, list(reversed(seen[0])))  # one NLP per (grid, subset)

    seen.clear()
    monkeypatch.setattr(lift_module, "ACTIVE_SET_MARGIN_M", -math.inf)  # no verification: the first answer is taken
    unchecked = solve_lift(session, lift20)
    assert [r["added"] for r in unchecked.solver["nlp_solves"]] == [[]] * len(unchecked.solver["nlp_solves"])
    assert unchecked.solver["clearance_min_m"] < -1e-3  # the closest point is inside the box
    assert unchecked.solver["objective"] < result.solver["objective"] * (1 - 1e-6)


def test_a_second_lift_builds_nothing(session, result, lift20):
    """The subset NLPs are kept in the session: the same lift again reuses every one (and gives the same numbers)."""
    solve_lift(session, lift20)
    built = set(session._problems)
    again = solve_lift(session, lift20)
    assert set(session._problems) == built
    assert again.solver["objective"] == pytest.approx(result.solver["objective"], rel=1e-12)
