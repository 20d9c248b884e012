"""Monte Carlo over F and R: seeded sampling, distributions, one NLP reused, experiment runs."""

import math

import numpy as np
import pytest

from fatigue_posture.optimize.endurance import build_problem
from fatigue_posture.optimize.solve import DEFAULT_STARTS
from fatigue_posture.studies import uncertainty as unc
from fatigue_posture.studies.load import experiment_from_dict
from fatigue_posture.task import Task

NOMINAL = {"elbow": {"F": 0.00912, "R": 0.00094}, "knee": {"F": 0.015, "R": 0.00149}}


def test_sampling_is_seeded_and_prefix_stable():
    a = unc.sample_fatigue(NOMINAL, samples=20, seed=3)
    b = unc.sample_fatigue(NOMINAL, samples=20, seed=3)
    c = unc.sample_fatigue(NOMINAL, samples=50, seed=3)
    d = unc.sample_fatigue(NOMINAL, samples=20, seed=4)
    assert a == b and c[:20] == a and a != d


@pytest.mark.slow
def test_lognormal_default_has_the_stated_median_and_cv():
    s = unc.sample_fatigue(NOMINAL, samples=40000, seed=0)
    for j, fr in NOMINAL.items():
        for k, nominal in fr.items():
            x = np.array([d[j][k] for d in s])
            assert np.median(x) == pytest.approx(nominal, rel=0.01)
            assert x.std() / x.mean() == pytest.approx(0.3, abs=0.01)
    fx = np.array([d["elbow"]["F"] for d in s])
    kx = np.array([d["knee"]["F"] for d in s])
    assert abs(np.corrcoef(np.log(fx), np.log(kx))[0, 1]) < 0.03  # independent joints


def test_uniform_fixed_shared_and_per_joint():
    cfg = {**unc.DEFAULTS, "distribution": "uniform", "cv_F": 0.2, "cv_R": 0.0}
    s = unc.sample_fatigue(NOMINAL, cfg, samples=20000, seed=1)
    F = np.array([d["elbow"]["F"] for d in s])
    assert F.mean() == pytest.approx(0.00912, rel=0.01) and F.std() / F.mean() == pytest.approx(0.2, abs=0.01)
    assert F.min() >= 0.00912 * (1 - 0.2 * math.sqrt(3)) and all(d["elbow"]["R"] == 0.00094 for d in s)
    fixed = unc.sample_fatigue(NOMINAL, {**unc.DEFAULTS, "distribution": "fixed"}, samples=3)
    assert all(d == NOMINAL for d in fixed)
    shared = unc.sample_fatigue(NOMINAL, {**unc.DEFAULTS, "shared_across_joints": True}, samples=10)
    for d in shared:
        assert d["elbow"]["F"] / 0.00912 == pytest.approx(d["knee"]["F"] / 0.015, rel=1e-12)
    per = unc.sample_fatigue(NOMINAL, {**unc.DEFAULTS, "joints": {"knee": {"distribution": "fixed"}}}, samples=5)
    assert all(d["knee"] == NOMINAL["knee"] for d in per) and len({(d["elbow"]["F"], d["elbow"]["R"]) for d in per}) == 5


def test_normalization_errors():
    with pytest.raises(ValueError, match=r"uncertainty.cv_F: must be a number >= 0"):
        experiment_from_dict({"uncertainty": {"cv_F": -0.1}})
    with pytest.raises(ValueError, match="uniform distribution with cv = 0.7"):
        experiment_from_dict({"uncertainty": {"distribution": "uniform", "cv_R": 0.7}})
    with pytest.raises(ValueError, match=r"uncertainty.joints.hip: unknown key; valid keys in \[uncertainty.joints"):
        experiment_from_dict({"uncertainty": {"joints": {"hip": {"cv_F": 0.1}}}})
    with pytest.raises(ValueError, match=r"uncertainty.joints.elbow.sigma: unknown key"):
        experiment_from_dict({"uncertainty": {"joints": {"elbow": {"sigma": 0.1}}}})
    with pytest.raises(ValueError, match=r"uncertainty.percentiles\[0\]: must be a number >= 0 and <= 100"):
        experiment_from_dict({"uncertainty": {"percentiles": [101]}})
    cfg = experiment_from_dict({"uncertainty": {}}).uncertainty
    assert cfg["samples"] == 200 and cfg["distribution"] == "lognormal" and cfg["cv_F"] == cfg["cv_R"] == 0.3


def test_summary_percentiles_and_fractions():
    first = ["elbow", "knee", "elbow", "ankle", "ankle"]  # the first of each group: a tie-break
    co = [["elbow", "knee"], ["knee", "elbow"], ["elbow", "knee"], ["ankle", "elbow"], ["ankle"]]
    s = unc.summarize([10.0, 20.0, 30.0, 40.0, 50.0], first, co, 6, [5, 50, 95], nominal=30.0)
    assert s["samples"] == 6 and s["succeeded"] == 5 and s["failed"] == 1 and s["failing_samples"] == 5
    assert s["percentiles_s"] == {"5": 12.0, "50": 30.0, "95": 48.0}
    assert s["co_failing_fraction"] == {"elbow": 0.8, "knee": 0.6, "ankle": 0.4}
    assert list(s["co_failing_fraction"]) == ["elbow", "knee", "ankle"]  # most frequent first
    assert s["co_failing_group_fraction"] == {"elbow+knee": 0.6, "ankle": 0.2, "ankle+elbow": 0.2}
    assert s["first_failing_fraction_tie_broken"] == {"ankle": 0.4, "elbow": 0.4, "knee": 0.2}
    assert "failing_joint_fraction" not in s  # no unlabelled "fails first" numbers
    # held forever: no failing joint; the joint fractions are over the samples that fail
    inf = unc.summarize([10.0, math.inf], ["elbow", ""], [["elbow"], []], 2, [50, 95])
    assert inf["held_forever"] == 1 and math.isfinite(inf["percentiles_s"]["50"])
    assert inf["failing_samples"] == 1 and inf["co_failing_fraction"] == {"elbow": 1.0}
    assert unc.summarize([], [], [], 3)["co_failing_fraction"] == {}


N_MC = 15


@pytest.fixture(scope="module")
def problem(model, statics):
    return build_problem(model, statics, "converged")


@pytest.fixture(scope="module")
def in_process(model, statics, params, problem):
    return unc.endurance_distribution(problem, model, statics, Task.from_params(params), samples=N_MC, seed=0)


@pytest.fixture(scope="module")
def one_start(model, statics, params, problem):
    return unc.endurance_distribution(problem, model, statics, Task.from_params(params), samples=N_MC, seed=0, starts=1,
                                    search="local")


@pytest.mark.slow
def test_in_process_monte_carlo(in_process):
    r = in_process
    assert len(r.samples) == N_MC and all(r.success) and len(r.endurance_s) == N_MC
    s = r.summary
    assert s["starts"] == DEFAULT_STARTS == 0 and s["search"] == "global"
    p = [s["percentiles_s"][k] for k in ("5", "25", "50", "75", "95")]
    assert p == sorted(p) and s["min_s"] <= p[0] and p[-1] <= s["max_s"]
    assert s["nominal_endurance_s"] == pytest.approx(52.2965, rel=1e-4)
    assert len(set(r.endurance_s)) == N_MC  # F, R really change the answer
    # every sample's first failing joint is one of its co-failing joints; the fractions count the groups
    assert all(f in co for f, co in zip(r.failing_joint, r.co_failing))
    assert sum(s["first_failing_fraction_tie_broken"].values()) == pytest.approx(1.0)
    for j, f in s["co_failing_fraction"].items():
        assert f == pytest.approx(sum(j in co for co in r.co_failing) / N_MC)
    assert sum(s["co_failing_group_fraction"].values()) == pytest.approx(1.0)


@pytest.mark.slow
def test_the_global_search_never_loses_against_one_local_start(in_process, one_start):
    """The default (global search) is never below a single local start, sample by sample."""
    assert one_start.summary["starts"] == 1 and one_start.summary["search"] == "local" and one_start.samples == in_process.samples
    best, one = in_process.endurance_s, one_start.endurance_s
    assert all(a >= b * (1 - 1e-6) for a, b in zip(best, one))  # 1e-6: two IPOPT runs at tol 1e-9 reach one optimum to ~1e-8


@pytest.mark.slow
def test_experiment_monte_carlo_uses_the_solver_starts_and_resumes(in_process, one_start, tmp_path):
    exp = experiment_from_dict({"uncertainty": {"samples": N_MC, "seed": 0, "workers": 1}})
    assert exp.base["solver"]["starts"] == 0 and exp.base["solver"]["search"] == "global"
    r = unc.run_uncertainty(exp, tmp_path, progress=False)
    assert r.summary["starts"] == 0 and r.summary["search"] == "global"
    assert r.samples == in_process.samples
    assert r.endurance_s == pytest.approx(in_process.endurance_s, rel=1e-9)
    assert r.co_failing == in_process.co_failing
    assert r.summary["co_failing_fraction"] == pytest.approx(in_process.summary["co_failing_fraction"])
    assert (tmp_path / "uncertainty.csv").is_file() and (tmp_path / "uncertainty_summary.json").is_file()
    again = unc.run_uncertainty(exp, tmp_path, progress=False)
    assert again.summary["computed"] == 0 and again.summary["skipped"] == N_MC
    assert again.summary["percentiles_s"] == r.summary["percentiles_s"]
    # [solver] search = "local", starts = 1 is followed too (and reproduces the single-start local optima)
    exp1 = experiment_from_dict({"solver": {"search": "local", "starts": 1}, "uncertainty": {"samples": N_MC, "seed": 0, "workers": 1}})
    r1 = unc.run_uncertainty(exp1, tmp_path / "one", progress=False)
    assert r1.summary["starts"] == 1
    assert r1.endurance_s == pytest.approx(one_start.endurance_s, rel=1e-9)


@pytest.mark.slow
def test_fixed_samples_are_all_run(tmp_path):
    exp = experiment_from_dict({"task": {"box_mass_kg": 30.0}, "uncertainty": {"samples": 3, "distribution": "fixed", "workers": 1}})
    r = unc.run_uncertainty(exp, tmp_path, progress=False)
    assert r.summary["samples"] == 3 and len(set(r.endurance_s)) == 1
