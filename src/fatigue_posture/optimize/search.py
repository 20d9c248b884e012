"""Global search over the held postures before any local polish: the candidates and how the search covered them.

The paper's model holds a three-angle family (:mod:`fatigue_posture.body.family`: knee, ankle, trunk flexion; the arm by closed-form inverse
kinematics). :func:`family_grid` lays a uniform grid (the same step in degrees on each axis) over the family's box inside the task's bounds;
:func:`evaluate_grid` scores every posture with batched statics (torque limits Eq. 27, ZMP Eq. 29, joint bounds) and the endurance ``min_i
T_i(TL_i)`` from per-joint tables of the exact simulator (:func:`endurance_tables`). The body–box clearance, the costliest check, is
evaluated lazily, best first, until the best clear posture and every clear one within :data:`ALTERNATIVE_RATIO` of it are known.
:func:`grid_candidates` keeps the distinct local maxima, best first: what the solver polishes. For max-load the score is the largest box
mass (:func:`max_mass_scores`: torques and ZMP are affine in the mass, so the feasible masses are an interval, in closed form). A model
without a family falls back to :func:`sampled_candidates`: random postures projected onto the feet and wrist equalities by damped
Gauss–Newton, scored the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..body.family import FAMILY_COORDINATES, PostureFamily
from ..limits import DEFAULT_SEARCH_POINTS, MAX_MASS_KG
from ..body.statics import feet_on_ground_posture
from ..task import Task, recheck_posture
from .batch import CHUNK, CLEAR_CHUNK, batched, endurance_of, endurance_tables, family_of, required_load
from .posture import feet_rows, joint_target_loads

__all__ = ["DEFAULT_GRID_POINTS", "ALTERNATIVE_RATIO", "Candidate", "SearchGrid", "family_grid", "evaluate_grid", "grid_candidates",
           "max_mass_scores", "sampled_candidates", "search_grid", "forever_check_needed", "grid_best_endurance", "coverage",
           "valid_columns", "FOREVER_SCORE", "neighbour_max"]

#: grid points over the posture family at default settings
DEFAULT_GRID_POINTS = DEFAULT_SEARCH_POINTS
#: candidates (and so alternatives) are grid postures whose score is at least this fraction of the best
ALTERNATIVE_RATIO = 0.85
#: score of a held-forever posture: FOREVER_SCORE − max_i TL_i/TL_c,i (above any endurance)
FOREVER_SCORE = 1e9


@dataclass
class Candidate:
    """One distinct candidate: ``q`` (m, rad), ``score`` (endurance s, ``FOREVER_SCORE − max_i TL_i/TL_c,i`` when held forever,
    the mass in kg for max-load), family ``coordinates`` (knee, ankle, trunk; rad; empty when sampled) and the ``failing``
    joints limiting the score at the grid point, first first.
    """

    q: np.ndarray
    score: float
    coordinates: tuple = ()
    failing: tuple = ()


@dataclass
class SearchGrid:
    """An evaluated search: ``method`` (``"family grid"`` or ``"sampled manifold"``), configurations ``Q`` (branches, nq,
    points), ``score`` (branches, points; −inf where infeasible or not evaluated), grid ``shape`` (knee, ankle, trunk) or
    (points,), ``steps_rad`` per family coordinate, how many postures had their statics and their clearance
    ``evaluated``, and per point the limiting joint's index in ``joints`` (``failing``, −1: none).
    """

    method: str
    Q: np.ndarray
    score: np.ndarray
    shape: tuple
    steps_rad: tuple = ()
    evaluated: int = 0
    clearance_evaluated: int = 0
    failing: np.ndarray | None = None
    joints: tuple = ()
    extras: dict = field(default_factory=dict)

    @property
    def resolution_deg(self) -> float:
        """Largest grid step, degrees (nan for a sampled search)."""
        return max(math.degrees(s) for s in self.steps_rad) if self.steps_rad else math.nan


def family_grid(family: PostureFamily, lo: np.ndarray, hi: np.ndarray, points: int = DEFAULT_GRID_POINTS, ranges=None):
    """A uniform grid over the family's coordinates inside ``lo``, ``hi``: (U of shape (3, N), shape, steps in rad).

    The step is the same on every axis (the largest with about ``points`` points); an axis of zero width gets one point.
    ``ranges``: coordinate → (low, high), rad, instead of the whole family box (a zoomed grid).
    """
    ranges = ranges or family.ranges(lo, hi)
    widths = np.array([ranges[c][1] - ranges[c][0] for c in FAMILY_COORDINATES])

    def count(h):
        return np.where(widths > 0, np.floor(widths / h + 1e-9) + 1, 1).astype(int)

    lo_h, hi_h = 1e-4, max(float(widths.max()), 1e-3)
    for _ in range(60):
        mid = math.sqrt(lo_h * hi_h)
        lo_h, hi_h = (mid, hi_h) if np.prod(count(mid)) > points else (lo_h, mid)
    n = np.maximum(count(hi_h), np.where(widths > 0, 2, 1))
    axes = [np.linspace(ranges[c][0], ranges[c][1], k) for c, k in zip(FAMILY_COORDINATES, n)]
    steps = tuple(float(w / (k - 1)) if k > 1 else 0.0 for w, k in zip(widths, n))
    return np.vstack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")]), tuple(int(k) for k in n), steps


def valid_columns(Q: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (branch-major) of the valid postures of ``Q`` (branches, nq, N), and those postures (nq × M)."""
    nb, nq, n = Q.shape
    flat = np.nonzero(valid.ravel())[0]
    return flat, Q.transpose(1, 0, 2).reshape(nq, nb * n)[:, flat]


def _strength(model, task: Task, joints, tau, zmp, tables):
    """Feasibility (torque limits, ZMP), its violation and per-joint endurance (joints × N) of torques ``tau`` (nq × N)."""
    lo_t, hi_t = model.torque_limits()
    norm = (tau - lo_t[:, None]) / (hi_t - lo_t)[:, None]
    heel, toe = task.support
    violation = np.maximum(np.max(np.maximum(norm - 1, -norm), axis=0), np.maximum(heel - zmp, zmp - toe) / (toe - heel))
    TL = np.array(joint_target_loads(model, tau, joints)).reshape(len(joints), tau.shape[1])
    return violation <= 0, TL, endurance_of(tables, joints, TL), violation


def evaluate_grid(model, statics, task: Task, Q: np.ndarray, valid: np.ndarray, joints, shape, steps, method="family grid",
                  tables: dict | None = None) -> SearchGrid:
    """Score postures ``Q`` (branches, nq, N) for the endurance problem (module docstring).

    ``tables``: per-joint endurance against target load (default :func:`~fatigue_posture.optimize.batch.endurance_tables`;
    a work–rest schedule passes its own, :mod:`fatigue_posture.optimize.intermittent`).
    """
    tables = endurance_tables(task, joints) if tables is None else tables
    nb, nq, n = Q.shape
    score, failing = np.full((nb, n), -np.inf), np.full((nb, n), -1)
    rho = np.full((nb, n), np.inf)  # max_i TL_i / TL_c,i where strength-feasible
    viol = np.full((nb, n), np.inf)  # how far the torque limits and the ZMP are violated (0: feasible)
    flat, Qv = valid_columns(Q, valid)
    evaluated = Qv.shape[1]
    if evaluated:
        b = batched(statics)
        tau, zmp, _ = b.torques_zmp(Qv, task.box_mass_kg)
        feasible, TL, T, violation = _strength(model, task, joints, tau, zmp, tables)
        viol.ravel()[flat] = violation
        limits = np.array([tables[j]["limit"] for j in joints])[:, None]
        Tmin = T.min(axis=0)
        forever = np.isinf(Tmin)
        ratio = np.max(TL / limits, axis=0)
        score.ravel()[flat] = np.where(feasible, np.where(forever, FOREVER_SCORE - ratio, Tmin), -np.inf)
        failing.ravel()[flat] = np.where(forever, -1, np.argmin(T, axis=0))
        rho.ravel()[flat] = np.where(feasible, ratio, np.inf)
    return _lazy_clearance(statics, task, SearchGrid(method, Q, score, shape, steps, evaluated, 0, failing, tuple(joints),
                                                     {"rho": rho, "violation": viol}))


def _lazy_clearance(statics, task: Task, grid: SearchGrid) -> SearchGrid:
    """Mark postures overlapping the box as infeasible, best first, until the best clear one and its near rivals are known."""
    nb, nq, n = grid.Q.shape
    sc = grid.score.ravel()
    order = np.argsort(-sc, kind="stable")
    order = order[np.isfinite(sc[order])]
    center, size = (task.wrist_z_m, task.wrist_y_m), task.box_size_m
    if not order.size or max(size) <= 0:
        grid.clearance_evaluated = 0
        return grid
    b = batched(statics)
    Qall = grid.Q.transpose(1, 0, 2).reshape(nq, nb * n)
    done, best = 0, None
    while done < order.size:
        idx = order[done : done + (CLEAR_CHUNK if done < 4 * CLEAR_CHUNK else CHUNK)]
        if best is not None and sc[idx[0]] < (FOREVER_SCORE - 1.0 if best >= FOREVER_SCORE - 1.0 else ALTERNATIVE_RATIO * best):
            break  # below the alternatives' threshold (held forever: every held-forever posture)
        clear = b.clear(Qall[:, idx], center, size) >= 0.0
        sc[idx[~clear]] = -np.inf
        if best is None and clear.any():
            best = float(sc[idx[np.argmax(clear)]])
        done += idx.size
    sc[order[done:]] = -np.inf  # not evaluated: below the alternatives' threshold
    grid.score = sc.reshape(nb, n)
    grid.clearance_evaluated = done
    return grid


def search_grid(model, statics, task: Task, joints, lo, hi, points: int = DEFAULT_GRID_POINTS, *, seed: int = 0,
                required_endurance_s: float | None = None, tables: dict | None = None) -> SearchGrid:
    """The evaluated global search of ``task`` inside the posture bounds ``lo``, ``hi``.

    The family grid of about ``points`` postures (else ``min(points, 256)`` sampled ones), scored by the largest box mass
    with ``required_endurance_s`` (max-load), otherwise by the endurance.
    """
    family, wrist = family_of(statics), (task.wrist_z_m, task.wrist_y_m)

    def evaluate(Q, valid, shape, steps, method):
        if required_endurance_s is None:
            return evaluate_grid(model, statics, task, Q, valid, joints, shape, steps, method, tables)
        return max_mass_scores(model, statics, task, Q, valid, joints, required_endurance_s, shape, steps, method)

    def lay(ranges=None):
        U, shape, steps = family_grid(family, lo, hi, points, ranges=ranges)
        grid = evaluate(*family.postures(U, wrist, lo, hi), shape, steps, "family grid")
        grid.extras["U"] = U
        return grid

    if family is not None:
        grid = lay()
        grid = _zoomed(family, grid, lo, hi, lay) or grid
        Q = grid.Q
    else:
        n = min(points, 256)
        Q, valid = sampled_candidates(model, statics, task, lo, hi, n, seed=seed)
        grid = evaluate(Q, valid, (n,), (), "sampled manifold")
    rho = grid.extras.get("rho")
    if rho is not None and np.isfinite(rho).any():
        b, k = np.unravel_index(int(np.argmin(rho)), rho.shape)
        grid.extras["forever_q"] = Q[b, :, k].copy()
    return grid


#: fewer feasible grid postures than this: the grid is laid again over the box around them
ZOOM_BELOW = 60


def _feasible_mask(grid: SearchGrid) -> np.ndarray:
    viol = grid.extras.get("violation")
    return (viol <= 0) if viol is not None else np.isfinite(grid.score)


def _zoomed(family, grid: SearchGrid, lo, hi, lay) -> SearchGrid | None:
    """A grid of the same size over the box of the feasible postures (± one step), when they are few (< ZOOM_BELOW).

    Near the edge of reach or strength the feasible region is a handful of grid points (the wrist at (0.70, 1.39) m: 2 of
    1641, whose polish stopped at 1.19 s where 1.51 s holds). None when there is nothing to zoom into or no gain.
    """
    feasible = _feasible_mask(grid)
    count = int(feasible.sum())
    if not 0 < count < ZOOM_BELOW:
        return None
    U = grid.extras["U"]
    cols = np.nonzero(feasible.any(axis=0))[0]
    full = family.ranges(lo, hi)
    ranges = {c: (max(float(U[i, cols].min()) - h, full[c][0]), min(float(U[i, cols].max()) + h, full[c][1]))
              for i, (c, h) in enumerate(zip(FAMILY_COORDINATES, grid.steps_rad))}
    zoom = lay(ranges)
    if int(_feasible_mask(zoom).sum()) <= count:
        return None
    zoom.evaluated += grid.evaluated
    zoom.extras["zoomed_from_deg"] = grid.resolution_deg
    return zoom


def neighbour_max(a: np.ndarray) -> np.ndarray:
    """The largest value of each grid point's 3×3×3 neighbourhood over the last three axes (each box's family grid); at the grid's
    edges, of the neighbours that exist (the same as repeating the edge value, or padding with −∞). NaN counts as −∞.

    Separable (a running maximum of 3 along each axis in turn), so equal to the full window's maximum bit for bit.
    """
    out = np.where(np.isnan(a), -np.inf, a)
    for axis in range(out.ndim - 3, out.ndim):
        o, src = np.moveaxis(out, axis, 0), np.moveaxis(out.copy(), axis, 0)
        np.maximum(o[1:], src[:-1], out=o[1:])
        np.maximum(o[:-1], src[1:], out=o[:-1])
    return out


def forever_check_needed(grid: SearchGrid) -> bool:
    """False only when no grid posture comes within its change to its grid neighbours of holding forever.

    With ρ = max_i TL_i/TL_c,i (< 1: every joint below its endurance limit), skipped when ρ − Δ > 1 at every strength-feasible grid point, Δ
    the largest change of ρ to a neighbour (a Lipschitz bound measured on the grid). Sampled searches always run the check.
    """
    rho = grid.extras.get("rho")
    if grid.method != "family grid" or rho is None:
        return True
    R = rho.reshape((rho.shape[0], *grid.shape))
    fin = np.isfinite(R)
    if not fin.any():
        return True
    hi = neighbour_max(np.where(fin, R, -np.inf))
    lo = -neighbour_max(np.where(fin, -R, -np.inf))
    with np.errstate(invalid="ignore"):
        delta = np.maximum(hi - R, R - lo)
        return bool(np.any((R - delta <= 1.0) & fin))


def coverage(grid: SearchGrid, candidates_polished: int, grid_time_s: float, total_time_s: float, **extra) -> dict:
    """The result's ``search`` record: how the search covered the postures (and ``extra`` fields)."""
    # grid_zoomed_from_deg: the first grid's step when few postures were feasible
    return {"method": grid.method, "postures_evaluated": int(grid.evaluated), "clearance_evaluated": int(grid.clearance_evaluated),
            "grid_resolution_deg": round(grid.resolution_deg, 4) if math.isfinite(grid.resolution_deg) else None,
            "grid_shape": list(grid.shape), "grid_zoomed_from_deg": grid.extras.get("zoomed_from_deg"),
            "candidates_polished": int(candidates_polished), **extra, "grid_time_s": grid_time_s, "total_time_s": total_time_s}


def grid_best_endurance(grid: SearchGrid, model, statics, task: Task, joints) -> float | None:
    """Exact endurance (s) of the grid's best posture (None when no grid posture is feasible)."""
    if not np.isfinite(grid.score).any():
        return None
    b, k = np.unravel_index(int(np.argmax(grid.score)), grid.score.shape)
    return float(recheck_posture(model, statics, task, grid.Q[b, :, k], joints=joints, clearance=False).endurance_s)


def grid_candidates(grid: SearchGrid, max_candidates: int = 3, separation: int = 2) -> list[Candidate]:
    """The distinct candidates of the grid, best first, among the postures scoring at least :data:`ALTERNATIVE_RATIO` of the best.

    First the local maxima (26-neighbourhood, each elbow branch apart), dropping any within ``separation`` steps of a
    better one; then, while fewer than ``max_candidates``, the best postures ``separation + 1`` steps from every kept one
    (an optimum on a ridge of the max–min endurance is often no peak: an uncertainty-study case lost 0.9 % with peaks only).
    Candidates far below the best only found worse optima (40 % of the solve time on a reach map, the same answers on 100
    cases). With no feasible grid posture: the one violating torque limits and ZMP least (score 0), whose polish finds the
    feasible postures between grid points (40 kg: held 0.074 s) or names what cannot be met.
    """
    nb = grid.score.shape[0]
    S = grid.score.reshape((nb, *grid.shape))
    least_violating = not np.isfinite(S).any() and "violation" in grid.extras
    if least_violating:
        S = -grid.extras["violation"].reshape((nb, *grid.shape))
        max_candidates = 1
    finite = np.isfinite(S)
    family = grid.method == "family grid"
    peak = (S == neighbour_max(S)) & finite if family else finite
    kept: list = []

    def near(i) -> bool:
        return family and any(i[0] == j[0] and np.max(np.abs(i[1:] - j[1:])) <= separation for j in kept)

    best = float(np.max(S[finite])) if finite.any() else -np.inf
    floor = ALTERNATIVE_RATIO * best if (not least_violating and 0 < best < FOREVER_SCORE - 1.0) else -np.inf
    for mask in (peak, finite & ~peak):
        idx = np.argwhere(mask & (S >= floor))
        for k in np.argsort(-S[tuple(idx.T)], kind="stable"):
            if len(kept) >= max_candidates:
                break
            if not near(idx[k]):
                kept.append(idx[k])
    U = grid.extras.get("U")
    out = []
    for i in kept:
        b, flat = int(i[0]), int(np.ravel_multi_index(tuple(i[1:]), grid.shape))
        f = int(grid.failing[b, flat]) if grid.failing is not None else -1
        out.append(Candidate(q=grid.Q[b, :, flat].copy(), score=0.0 if least_violating else float(S[tuple(i)]),
                             coordinates=tuple(U[:, flat]) if U is not None else (),
                             failing=(grid.joints[f],) if f >= 0 and grid.joints else ()))
    return out


def max_mass_scores(model, statics, task: Task, Q: np.ndarray, valid: np.ndarray, joints, T_req: float, shape, steps,
                    method="family grid") -> SearchGrid:
    """Score postures by their largest box mass (kg) held for ``T_req`` s (torques and ZMP affine in the mass)."""
    tables = endurance_tables(task, joints)
    nb, nq, n = Q.shape
    score = np.full((nb, n), -np.inf)
    flat, Qv = valid_columns(Q, valid)
    if Qv.shape[1]:
        b = batched(statics)
        (tau0, zmp0, fy0), (tau1, zmp1, fy1) = b.torques_zmp(Qv, 0.0), b.torques_zmp(Qv, 1.0)
        dtau = tau1 - tau0
        lo_m, hi_m = np.zeros(Qv.shape[1]), np.full(Qv.shape[1], float(MAX_MASS_KG))

        def within(a, d, lo_v, hi_v):  # lo_v <= a + m d <= hi_v
            nonlocal lo_m, hi_m
            with np.errstate(divide="ignore", invalid="ignore"):
                e1, e2 = (lo_v - a) / d, (hi_v - a) / d
            flat_ok = (a >= lo_v) & (a <= hi_v)
            mn = np.where(d == 0, np.where(flat_ok, -np.inf, np.inf), np.minimum(e1, e2))
            mx = np.where(d == 0, np.where(flat_ok, np.inf, -np.inf), np.maximum(e1, e2))
            lo_m, hi_m = np.maximum(lo_m, mn), np.minimum(hi_m, mx)

        lo_t, hi_t = model.torque_limits()
        for k in range(model.nq):
            within(tau0[k], dtau[k], lo_t[k], hi_t[k])
        for j in joints:
            k, tl = model.index(j), required_load(tables, j, T_req)
            within(tau0[k], dtau[k], -tl * abs(lo_t[k]), tl * hi_t[k])
        # ZMP·fy is affine in m (fy > 0: the total weight)
        w0, w1, dfy = zmp0 * fy0, zmp1 * fy1 - zmp0 * fy0, fy1 - fy0
        for bound, sign in ((task.support[0], 1.0), (task.support[1], -1.0)):
            within(sign * (w0 - bound * fy0), sign * (w1 - bound * dfy), 0.0, np.inf)  # sign·(w − bound·fy) ≥ 0
        score.ravel()[flat] = np.where(hi_m >= lo_m, hi_m, -np.inf)
    return _lazy_clearance(statics, task, SearchGrid(method, Q, score, shape, steps, Qv.shape[1], 0, None, tuple(joints)))


def sampled_candidates(model, statics, task: Task, lo, hi, samples: int, seed: int = 0):
    """Random postures projected onto the feet and wrist equalities (damped Gauss–Newton): (Q (1, nq, N), valid)."""
    q = ca.SX.sym("q", model.nq)
    p = statics.frames(q)
    wrist = p[:, statics.frame_names.index(model.wrist_frame)]
    r = ca.vertcat(feet_rows(model, statics.frame_names, p)[0], wrist[0] - task.wrist_z_m, wrist[1] - task.wrist_y_m)
    fn = ca.Function("residual", [q], [r, ca.jacobian(r, q)])
    rng, Q = np.random.default_rng(seed), np.empty((model.nq, samples))
    valid = np.zeros(samples, bool)
    for s in range(samples):
        x = feet_on_ground_posture(model, model.q_dict(rng.uniform(lo, hi)))
        for _ in range(30):
            res, J = (np.asarray(v) for v in fn(x))
            if np.max(np.abs(res)) < 1e-10:
                break
            x = np.clip(x + np.linalg.lstsq(J, -res.ravel(), rcond=None)[0], lo, hi)
        Q[:, s] = x
        valid[s] = np.max(np.abs(np.asarray(fn(x)[0]).ravel())) < 1e-8
    return Q[None], valid[None]
