"""The global search's grid (optimize/search.py, optimize/batch.py): tables, batched statics, candidates, max-mass scores."""

import math
from dataclasses import replace

import numpy as np
import pytest

from fatigue_posture.fatigue.three_compartment import target_load
from fatigue_posture.optimize.batch import batched, endurance_of, endurance_tables, family_of, required_load
from fatigue_posture.optimize.posture import posture_bounds
from fatigue_posture.optimize.search import (
    FOREVER_SCORE,
    forever_check_needed,
    grid_candidates,
    search_grid,
)
from fatigue_posture.task import Task, recheck_posture, resimulate


@pytest.fixture(scope="module")
def task(params):
    return Task.from_params(params)


@pytest.fixture(scope="module")
def grid(model, statics, task):
    lo, hi = posture_bounds(model, task)
    return search_grid(model, statics, task, task.fatigue_joints, lo, hi)


def test_endurance_tables_follow_the_exact_simulator(task):
    """Ranking values: within 0.5 % of the exact endurance for TL ≤ 0.9, held forever below TL_c."""
    tables = endurance_tables(task, task.fatigue_joints)
    rng = np.random.default_rng(1)
    for j in task.fatigue_joints:
        limit = tables[j]["limit"]
        TL = np.concatenate([rng.uniform(limit * 1.001, 0.9, 40), rng.uniform(0.01, limit * 0.999, 5)])
        T = endurance_of(tables, [j], TL[None])[0]
        exact = np.array([resimulate(task, j, x).endurance_s for x in TL])
        assert np.all(np.isinf(T[-5:])) and np.all(np.isinf(exact[-5:]))
        assert np.max(np.abs(T[:40] / exact[:40] - 1)) < 5e-3, j
        # the inverse: the largest load held for T_req (exact by bisection on the simulator), within 0.002 of TL
        for T_req in (1.0, 60.0, 1000.0):
            a, b = limit, 1.0
            for _ in range(50):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if resimulate(task, j, mid).endurance_s >= T_req else (a, mid)
            assert required_load(tables, j, T_req) == pytest.approx(a, abs=2e-3)


def test_batched_statics_are_the_statics(model, statics):
    rng = np.random.default_rng(2)
    lo, hi = model.limits()
    Q = rng.uniform(np.maximum(lo, -2), np.minimum(hi, 2), size=(700, model.nq)).T  # more than one chunk
    tau, zmp, fy = batched(statics).torques_zmp(Q, 12.5)
    for k in (0, 511, 512, 699):
        st = statics.evaluate(Q[:, k], 12.5)
        assert np.allclose(tau[:, k], [st.torques[n] for n in model.joint_names], atol=1e-9)
        assert zmp[k] == pytest.approx(st.zmp_z_m, abs=1e-9) and fy[k] == pytest.approx(st.ground_reaction["fy"], rel=1e-12)
    clear = batched(statics).clear(Q[:, :70], (0.4, 1.05), (0.3, 0.25))
    ref = [float(np.min(np.asarray(statics.clearance(Q[:, k], [0.4, 1.05], [0.3, 0.25])))) for k in range(70)]
    assert np.allclose(clear, ref, atol=1e-12)


def test_the_grid_covers_the_family_and_its_scores_are_exact_up_to_the_tables(grid, model, statics, task):
    assert grid.method == "family grid" and family_of(statics) is not None
    assert grid.evaluated > 1000 and 2.0 < grid.resolution_deg < 5.0 and len(grid.shape) == 3
    rng = np.random.default_rng(4)
    ok = np.argwhere(np.isfinite(grid.score))
    for b, k in ok[rng.choice(len(ok), 20, replace=False)]:
        check = recheck_posture(model, statics, task, grid.Q[b, :, k])
        assert check.clears_box
        assert grid.score[b, k] == pytest.approx(check.endurance_s, rel=5e-3)


def test_candidates_are_distinct_grid_peaks_and_ridge_points(grid):
    cands = grid_candidates(grid, 6)
    assert 2 <= len(cands) <= 6
    scores = [c.score for c in cands]
    assert scores[0] == pytest.approx(np.max(grid.score))  # the best grid posture is always polished
    U = np.array([c.coordinates for c in cands])
    steps = np.array(grid.steps_rad)
    for i in range(len(cands)):
        for j in range(i):
            assert np.max(np.abs(U[i] - U[j]) / steps) > 2 - 1e-9  # more than two grid steps apart


def test_no_feasible_grid_posture_gives_the_least_violating_ones(model, statics, task):
    heavy = replace(task, box_mass_kg=60.0)
    lo, hi = posture_bounds(model, heavy)
    g = search_grid(model, statics, heavy, heavy.fatigue_joints, lo, hi)
    assert not np.isfinite(g.score).any()
    cands = grid_candidates(g, 3)
    viol = g.extras["violation"]
    assert cands and all(c.score == 0.0 for c in cands)
    b, k = np.unravel_index(int(np.argmin(viol)), viol.shape)
    assert np.allclose(cands[0].q, g.Q[b, :, k])  # the least violating grid posture comes first
    assert np.min(viol) > 0


def test_the_held_forever_check_is_skipped_only_far_from_it(model, statics, task):
    lo, hi = posture_bounds(model, task)
    assert not forever_check_needed(search_grid(model, statics, task, task.fatigue_joints, lo, hi))  # 25.5 kg: far from it
    light = replace(task, box_mass_kg=0.0)
    g = search_grid(model, statics, light, light.fatigue_joints, lo, hi)
    assert forever_check_needed(g) and np.max(g.score) > FOREVER_SCORE - 1  # some grid posture holds an empty hand forever


def test_max_mass_scores_are_the_largest_mass_at_each_posture(model, statics, task):
    """At the scored mass the posture holds T_req with every constraint (by the tables); 1 % heavier it does not."""
    lo, hi = posture_bounds(model, task)
    T_req = 60.0
    g = search_grid(model, statics, task, task.fatigue_joints, lo, hi, required_endurance_s=T_req)
    tables = endurance_tables(task, task.fatigue_joints)
    tlo, thi = model.torque_limits()
    rng = np.random.default_rng(6)
    ok = np.argwhere(np.isfinite(g.score) & (g.score > 1.0))
    for b, k in ok[rng.choice(len(ok), 15, replace=False)]:
        q, m = g.Q[b, :, k], g.score[b, k]

        def holds(mass):
            st = statics.evaluate(q, mass)
            tau = np.array([st.torques[n] for n in model.joint_names])
            if np.any(tau < tlo - 1e-9) or np.any(tau > thi + 1e-9) or not task.support[0] - 1e-9 <= st.zmp_z_m <= task.support[1] + 1e-9:
                return False
            return all(target_load(tau[model.index(j)], tlo[model.index(j)], thi[model.index(j)])
                       <= required_load(tables, j, T_req) + 1e-9 for j in task.fatigue_joints)

        assert holds(m * (1 - 1e-9)) and not holds(m * 1.01)
    assert math.isfinite(np.max(g.score))


@pytest.mark.parametrize("shape", [(1, 7, 11, 51), (3, 2, 1, 5), (2, 1, 1, 1), (1, 4, 4, 4)])
def test_neighbour_max_is_scipys_maximum_filter(shape):
    """The grid's 3×3×3 running maximum equals scipy.ndimage.maximum_filter (what it replaced, to keep scipy.ndimage out of a solve's
    start-up) bit for bit, under both edge rules the search used (the same for a maximum), with ±inf in the grid."""
    from scipy.ndimage import maximum_filter
    from fatigue_posture.optimize.search import neighbour_max
    rng = np.random.default_rng(7)
    a = rng.normal(size=shape)
    a[rng.random(shape) < 0.2] = -np.inf
    a[rng.random(shape) < 0.05] = np.inf
    got = neighbour_max(a)
    assert np.array_equal(got, maximum_filter(a, size=(1, 3, 3, 3), mode="nearest"))
    assert np.array_equal(got, maximum_filter(a, size=(1, 3, 3, 3), mode="constant", cval=-np.inf))
