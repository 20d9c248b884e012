"""The lift as an optimal-control problem: direct collocation of a C² motion, inverse dynamics along it.

A cycle has two phases of ``N`` intervals: **carry** (the box moves with the wrist from the pick to the place, ``T_c`` s)
and **return** (empty hands, ``T_r`` s); the hands stop at both ends (q̇ = 0: grasp, release) and the cycle is periodic.
The feet stay flat: q is an explicit function of the free joints ``s`` (:mod:`fatigue_posture.body.feet_fixed`; q3 is
held at 0, it only duplicates the spine and the hip: the q3/q4/q7 redundancy of Section 2). Node variables ``s_k``
(rad), ``ṡ_k``, ``s̈_k``; the acceleration is linear between nodes and the defects are its exact integrals::

    ṡ_{k+1} = ṡ_k + h (s̈_k + s̈_{k+1})/2,
    s_{k+1} = s_k + h ṡ_k + h² (2 s̈_k + s̈_{k+1})/6,

so the motion is a cubic spline defined everywhere (:func:`~fatigue_posture.results.motion.sample_motion`; C² within a phase, C¹ at the pick and the
place), with the torques from the inverse dynamics (:mod:`fatigue_posture.body.inverse_dynamics`) at any time.
Constraints hold at :data:`SAMPLES_PER_INTERVAL` points per interval (torque limits × capacity ``c_i τ_L ≤ τ_i ≤ c_i τ_U``,
Eq. 27, Table 5, c = 1 fresh and ``RC_i`` re-planning; dynamic ZMP, Eq. 29; the effort), :data:`CLEARANCE_SAMPLES`
while carrying (body clear of the level box at the wrist), :data:`LIMIT_SAMPLES` (joint limits, Table 4, of the free,
ankle and MTP joints; not the static hold's Eq. 36–38: a lift bends the knees), and the wrist at the pick and the place.

Objective (dynamic effort): ``J = Σ_phases ∫ Σ_i w_i TL_i(t)² dt`` (trapezoid rule), ``TL_i = τ_i/τ_U,i`` for ``τ ≥ 0``
and ``τ_i/τ_L,i`` below (Eq. 14) over the non-global joints, ``w_i = 1/c_i²``: the predictive-dynamics ∫ Σ (τ/τ_max)² dt
with the fatigue model's strengths. With constraints at the nodes only the optimizer exploited the gaps (10× the effort,
1.4× the ankle's strength between nodes): the sample counts make a converged lift pass the 10× re-check
(:mod:`fatigue_posture.results.motion`).

**Derivatives, built per sample** (:class:`_SampleBlock`, :func:`_derivatives`). Every nonlinear row and the effort are one small
SX function of one sample ``y(z)``, ``z = (s, ṡ, s̈)`` at a fraction ``f`` of an interval, and ``z = B(h, f) ℓ`` is linear in the
interval's local nodes ``ℓ = (s_k, ṡ_k, s̈_k, s̈_{k+1})``. So ``∂y/∂ℓ = (∂y/∂z) B`` and ``∇²_ℓ(μᵀy) = Bᵀ ∇²_z(μᵀy) B`` are built in
SX once for one sample (exact AD in ``z``: 3·5 directions instead of the whole NLP's 480) and mapped over the samples; IPOPT's
Jacobian is their entries put in place (each row belongs to one sample) and its Hessian of the Lagrangian the sum of the samples'
blocks scattered onto the nodes (a constant sparse matrix), upper triangle. The NLP's values (MX of the mapped functions, not
expanded) and these derivatives are the same numbers as differentiating the whole SX graph, as before (the same optimum at the
same iterations up to round-off), but built in about 1 s instead of about 15 s (at 15 intervals; the whole graph's SX Hessian was
the cost) and evaluated about 2.5× faster (the Hessian 24 ms instead of 62 ms a call).

**Clearance rows of a subset of the body points** (``points`` of :func:`build_lift_problem`): the clearance core keeps those rows only, so
the NLP has ``76 × len(points)`` clearance rows at 15 intervals instead of 76 × 112; which points, and why the answer is the full NLP's, is
:mod:`.lift`'s active-set rule (:func:`~.lift.solve_active`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..body.feet_fixed import FeetFixed
from ..body.model import GLOBAL_JOINTS, HumanModel
from ..errors import InputError
from ..limits import MAX_LIFT_INTERVALS
from .nlp import BuiltNLP, Layout, ipopt_options, solver_fields
from ..results.motion import CHECK_FACTOR, PHASES, lift_feet, spline_columns
from .posture import clearance_rows

__all__ = ["LiftProblem", "build_lift_problem", "effort_rate", "smooth_step_guess", "SAMPLES_PER_INTERVAL",
           "LIMIT_SAMPLES"]

#: points of every collocation interval where torques, ZMP and the effort are evaluated (start, 1/3, 2/3)
SAMPLES_PER_INTERVAL = 3
#: points of every interval where the body–box clearance is imposed
CLEARANCE_SAMPLES = 5
#: points of every interval where the joint limits are imposed (rows linear in the motion: cheap; the 10× check's points)
LIMIT_SAMPLES = CHECK_FACTOR
#: IPOPT options: warm-start settings, so that a re-plan from the previous lift and its multipliers takes about 40
#: iterations instead of about 200 (a cold lift from the smooth-step guess then takes about 180 instead of 80)
_IPOPT = {"tol": 1e-8, "constr_viol_tol": 1e-8, "max_iter": 1500, "mu_init": 1e-3, "warm_start_init_point": "yes",
          "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6}


def effort_rate(model: HumanModel, tau, weights):
    """``Σ_i w_i TL_i²`` over the non-global joints (Eq. 14 per direction), dimensionless."""
    lo, hi = model.torque_limits()
    return sum(weights[k] * ca.if_else(tau[k] >= 0, (tau[k] / hi[k]) ** 2, (tau[k] / lo[k]) ** 2)
               for k, name in enumerate(model.joint_names) if name not in GLOBAL_JOINTS)


def _node_core(model: HumanModel, statics, dynamics, feet: FeetFixed, carrying: bool) -> ca.Function:
    """``node(s, sd, sdd, m, capacity) → y``: one sample's :data:`NODE_ROWS` (torque rows, ZMP, effort rate, wrist), stacked."""
    ns, n = len(feet.free), model.nq
    s, sd, sdd = (ca.SX.sym(v, ns) for v in ("s", "sd", "sdd"))
    m, cap = ca.SX.sym("m"), ca.SX.sym("capacity", n)
    q, qd, qdd = feet.configuration(s, sd, sdd)
    tau, _, zmp, _, _ = dynamics.inverse_dynamics(q, qd, qdd, m if carrying else 0.0)
    lo, hi = model.torque_limits()
    actuated = [k for k, name in enumerate(model.joint_names) if name not in GLOBAL_JOINTS]
    torque_rows = ca.vertcat(*[(tau[i] - cap[i] * lo[i]) / (cap[i] * (hi[i] - lo[i])) for i in actuated])
    effort = effort_rate(model, tau, 1.0 / cap**2)
    wrist = statics.frames(q)[:, statics.frame_names.index(model.wrist_frame)]
    return ca.Function("lift_node", [s, sd, sdd, m, cap], [ca.vertcat(torque_rows, zmp, effort, wrist)],
                       ["s", "sd", "sdd", "m", "capacity"], ["y"])


def _angles_core(model: HumanModel, feet: FeetFixed) -> ca.Function:
    """``angles(s, sd, sdd) → y``: the ankle, MTP and free joints' values (affine in ``s`` for the bundled model)."""
    s, sd, sdd = (ca.SX.sym(v, len(feet.free)) for v in ("s", "sd", "sdd"))
    zero = ca.SX.zeros(len(feet.free))
    q = feet.configuration(s, zero, zero)[0]
    return ca.Function("lift_angles", [s, sd, sdd], [ca.vertcat(*[q[model.index(j)] for j in feet.dependent[2:]], s)],
                       ["s", "sd", "sdd"], ["y"])


def _clearance_core(model: HumanModel, statics, feet: FeetFixed, points: tuple[int, ...] | None = None) -> ca.Function:
    """``clear(s, sd, sdd, box_size) → y``: the clearance rows of the box at the wrist (every body capsule outside it; only
    ``points``, indices of ``statics.clearance_entries``, when given)."""
    s, sd, sdd = (ca.SX.sym(v, len(feet.free)) for v in ("s", "sd", "sdd"))
    size = ca.SX.sym("box_size", 2)
    zero = ca.SX.zeros(len(feet.free))
    q = feet.configuration(s, zero, zero)[0]
    wrist = statics.frames(q)[:, statics.frame_names.index(model.wrist_frame)]
    rows = clearance_rows(statics.clearance(q, wrist, size))
    if points is not None:
        rows = rows[list(points)]
    return ca.Function("lift_clearance", [s, sd, sdd, size], [rows],
                       ["s", "sd", "sdd", "box_size"], ["y"])


class _SampleBlock:
    """One per-sample function evaluated at many points of a phase's spline, with its exact derivatives built per sample.

    A sample at fraction ``f`` of interval ``k`` depends on the *local* vector ``ℓ = (s_k, ṡ_k, s̈_k, s̈_{k+1})`` only (the spline
    formula, :func:`~fatigue_posture.results.motion.spline_columns`); the phase's last node is the sample ``(k = N, f = 0)``, where
    the spline is the node exactly and ``s̈_{k+1}`` enters with a zero coefficient (its entries are dropped). ``value(ℓ, h, f, *params)``
    is ``core`` of the spline there (SX), ``jac`` its Jacobian ``∂y/∂ℓ`` and ``hess`` the Hessian ``∇²_ℓ (μᵀ y)`` (SX, built once
    for one sample: small graphs), mapped over the samples. The NLP's Jacobian rows are entries of the mapped ``jac`` (each row
    belongs to one sample) and its Hessian is the sum of the samples' ``hess`` blocks scattered into the node variables
    (:func:`_derivatives`): the same exact derivatives as differentiating the whole graph, without building its SX Hessian.
    """

    def __init__(self, core: ca.Function, ns: int, intervals: int, fractions, offsets: dict[str, int], params: list):
        self.value, self.jac, self.hess = _block_functions(core, ns)
        self.n, self.ns = self.value.size1_out(0), ns
        frac = [float(v) for v in fractions]
        self.samples = [(k, fr) for k in range(intervals) for fr in frac] + [(intervals, 0.0)]
        self.count = len(self.samples)
        s0, sd0, sdd0 = offsets["s"], offsets["sd"], offsets["sdd"]
        idx = np.empty((self.count, 4 * ns), dtype=np.int64)
        for j, (k, _) in enumerate(self.samples):
            nxt = min(k + 1, intervals)
            idx[j] = np.concatenate([s0 + k * ns + np.arange(ns), sd0 + k * ns + np.arange(ns), sdd0 + k * ns + np.arange(ns),
                                     sdd0 + nxt * ns + np.arange(ns)])
        self.index = idx  # global variable of every local entry
        self.dropped = np.zeros_like(idx, dtype=bool)
        self.dropped[-1, 3 * ns:] = True  # the last node's s̈_{k+1} (coefficient zero)
        self.fractions = ca.DM([fr for _, fr in self.samples]).T
        self.params = params
        self._args: list = []

    def evaluate(self, x, h):
        """``Y`` (outputs × samples) of the mapped value at the solution vector ``x`` (MX), interval length ``h``."""
        L = ca.reshape(x[self.index.ravel().tolist()], 4 * self.ns, self.count)
        self._args = [L, h, self.fractions, *self.params]
        return self.value.map(self.count)(*self._args)

    def jacobian_nonzeros(self):
        """The mapped ``jac``'s nonzeros (a column; sample-major, each sample's in column-major order) and one sample's pattern."""
        J = self.jac.map(self.count)(*self._args)
        return ca.sparsity_cast(J, ca.Sparsity.dense(J.nnz(), 1)), self.jac.sparsity_out(0)

    def hessian_nonzeros(self, mu):
        """The mapped ``hess`` with multipliers ``mu`` (outputs × samples): nonzeros as a column and one sample's pattern."""
        assert self.hess is not None
        H = self.hess.map(self.count)(*self._args, mu)
        return ca.sparsity_cast(H, ca.Sparsity.dense(H.nnz(), 1)), self.hess.sparsity_out(0)


#: the per-sample functions built so far in this process (the carry and return nodes of every grid share theirs)
_BLOCKS: dict = {}


def _block_functions(core: ca.Function, ns: int) -> tuple[ca.Function, ca.Function, ca.Function | None]:
    """``(value, jac, hess)`` of :class:`_SampleBlock` for ``core`` (``hess`` None when ``core`` is linear): built once per process
    and kept in the per-user cache (:mod:`fatigue_posture.cache`), keyed by CasADi's serialization of ``core`` itself (so by
    the model, the box and the clearance points it was built from): about 0.1 s to read instead of about 0.7 s to build."""
    import hashlib

    from ..cache import cached, restored_functions, saved_functions
    key, names = (hashlib.sha256(core.serialize().encode()).hexdigest(), int(ns)), {r: f"{core.name()}_{r}" for r in ("value", "jac", "hess")}

    def restored(data: bytes):
        f = restored_functions(data, names)[0]
        if f["value"] is None or f["jac"] is None:
            raise ValueError("not a lift sample block")
        return f["value"], f["jac"], f["hess"]

    if key not in _BLOCKS:
        if len(_BLOCKS) >= 32:  # a study over many subjects: keep the memory bounded
            _BLOCKS.clear()
        _BLOCKS[key] = cached("lift-sample-block", key, lambda: _built_block(core, ns), lambda fs: saved_functions(dict(zip(names, fs))),
                              restored)
    return _BLOCKS[key]


def _built_block(core: ca.Function, ns: int) -> tuple[ca.Function, ca.Function, ca.Function | None]:
    """Build :func:`_block_functions` (the maths: :class:`_SampleBlock`)."""
    local, h, f = ca.SX.sym("local", 4 * ns), ca.SX.sym("h"), ca.SX.sym("f")
    extra = [ca.SX.sym(core.name_in(i), core.sparsity_in(i)) for i in range(3, core.n_in())]
    names = ["local", "h", "f", *(core.name_in(i) for i in range(3, core.n_in()))]
    zero = ca.SX.zeros(ns)
    z = ca.vertcat(*[c[0] for c in spline_columns(ca.horzcat(local[:ns], zero), ca.horzcat(local[ns:2 * ns], zero),
                                                 ca.horzcat(local[2 * ns:3 * ns], local[3 * ns:]), h, [f], last=False)])
    B = ca.jacobian(z, local)  # the spline is linear in ℓ: z = B(h, f) ℓ
    zs = ca.SX.sym("z", 3 * ns)
    y_z = core(zs[:ns], zs[ns:2 * ns], zs[2 * ns:], *extra)
    mu = ca.SX.sym("mu", y_z.shape[0])
    # derivatives in z (the core's own inputs: fewer directions than ℓ), then the chain rule through the linear spline
    jz = ca.Function("jz", [zs, *extra], [ca.jacobian(y_z, zs)])
    hz = ca.Function("hz", [zs, *extra, mu], [ca.hessian(ca.dot(mu, y_z), zs)[0]])
    y = core(z[:ns], z[ns:2 * ns], z[2 * ns:], *extra)
    jac = ca.mtimes(jz(z, *extra), B)
    hess = ca.mtimes(B.T, ca.mtimes(hz(z, *extra, mu), B))
    inputs = [local, h, f, *extra]
    opts = {"cse": True}
    return (ca.Function(f"{core.name()}_value", inputs, [y], names, ["y"], opts),
            ca.Function(f"{core.name()}_jac", inputs, [jac], names, ["jac"], opts),
            ca.Function(f"{core.name()}_hess", [*inputs, mu], [hess], [*names, "mu"], ["hess"], opts) if hess.nnz() else None)

def _pattern(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a sparsity pattern's nonzeros in CasADi's (column-major) order."""
    r, c = sp.get_triplet()
    return np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)


def _derivatives(x, p, g, groups: list[tuple], sources: dict, blocks: list[_SampleBlock], objective: list) -> dict:
    """``jac_g`` and ``hess_lag`` for ``nlpsol`` from the sample blocks (:class:`_SampleBlock`); linear groups by CasADi AD.

    ``sources[group] = (block, [(sample, output row), …])`` in the group's row order; ``objective = [(block, output row, weights, h)]``:
    ``f = Σ h Σ_j w_j y_j``. The Hessian of ``λ_f f + λ_gᵀ g`` is ``Σ_blocks Σ_j P_jᵀ ∇²_ℓ(μ_jᵀ y_j) P_j`` with ``μ_j`` the rows' multipliers
    (and ``λ_f h w_j`` on the effort row), ``P_j`` the sample's local-to-global map; only its upper triangle is kept (IPOPT's ``triu``).
    """
    jac_g, mus = _jacobian(x, p, g, groups, sources, blocks)
    return {"jac_g": jac_g, "hess_lag": _hessian(x, p, g.shape[0], blocks, mus, objective)}


def _jacobian(x, p, g, groups: list[tuple], sources: dict, blocks: list[_SampleBlock]):
    """``(nlp_jac_g, mus)`` of :func:`_derivatives`: the Jacobian (block rows placed by their samples) and, per block, the multipliers'
    places ``[output rows, samples, g rows]``."""
    nx = x.shape[0]
    jac_nz = {id(b): b.jacobian_nonzeros() for b in blocks}
    rows_of, start = {}, 0
    for item in groups:
        rows_of[item[0]] = start
        start += item[1].shape[0]
    jac_parts: list = []
    mus: dict[int, list[list[int]]] = {id(b): [[], [], []] for b in blocks}  # μ entries: (output row, sample, g row)
    for item in groups:
        name, expr = item[0], item[1]
        if name not in sources:
            rows = ca.jacobian(expr, x)
            # a group without sample blocks (the defects, the cycle's ends) adds nothing to the Hessian: it must be linear in x
            assert not ca.depends_on(rows, x), f"the lift's {name} rows are not linear: give them a sample block"
            jac_parts.append(rows)
            continue
        block, entries = sources[name]
        nz, sp = jac_nz[id(block)]
        r_loc, c_loc = _pattern(sp)
        per = len(r_loc)
        rows, cols, take = [], [], []
        for i, (j, r) in enumerate(entries):
            sel = np.flatnonzero(r_loc == r)
            sel = sel[~block.dropped[j, c_loc[sel]]]
            rows.append(np.full(sel.size, i))
            cols.append(block.index[j, c_loc[sel]])
            take.append(j * per + sel)
            mus[id(block)][0].append(r)
            mus[id(block)][1].append(j)
            mus[id(block)][2].append(rows_of[name] + i)
        rows_a, cols_a, take_a = (np.concatenate(v) for v in (rows, cols, take))
        order = np.lexsort((rows_a, cols_a))
        sp_group = ca.Sparsity.triplet(len(entries), nx, rows_a[order].tolist(), cols_a[order].tolist())
        assert sp_group.nnz() == order.size, "a Jacobian entry belongs to one sample"
        jac_parts.append(ca.sparsity_cast(nz[take_a[order].tolist()], sp_group))
    J = ca.vertcat(*jac_parts)
    return ca.Function("nlp_jac_g", [x, p], [g, J], ["x", "p"], ["g", "jac_g_x"]), mus


def _hessian(x, p, ng: int, blocks: list[_SampleBlock], mus: dict, objective: list) -> ca.Function:
    """``nlp_hess_l`` of :func:`_derivatives`: the samples' Hessian blocks scattered onto the nodes (upper triangle)."""
    nx = x.shape[0]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
    h_rows, h_cols, h_src, pieces, offset = [], [], [], [], 0
    for b in blocks:
        if b.hess is None:
            continue
        out_r, smp, grow = (np.asarray(v, dtype=np.int64) for v in mus[id(b)])
        select = ca.DM.triplet((smp * b.n + out_r).tolist(), grow.tolist(), ca.DM.ones(len(grow)), b.n * b.count, ng)
        mu = ca.mtimes(select, lam_g)
        for blk, row, weights, h in objective:
            if blk is b:
                put = ca.DM.triplet((np.arange(b.count) * b.n + row).tolist(), [0] * b.count, ca.DM(weights), b.n * b.count, 1)
                mu = mu + lam_f * h * put
        nz, sp = b.hessian_nonzeros(ca.reshape(mu, b.n, b.count))
        r_loc, c_loc = _pattern(sp)
        per = len(r_loc)
        for j in range(b.count):
            keep = ~(b.dropped[j, r_loc] | b.dropped[j, c_loc])
            gi, gj = b.index[j, r_loc[keep]], b.index[j, c_loc[keep]]
            upper = gi <= gj
            h_rows.append(gi[upper])
            h_cols.append(gj[upper])
            h_src.append(offset + j * per + np.flatnonzero(keep)[upper])
        pieces.append(nz)
        offset += nz.shape[0]
    hr, hc, hs = (np.concatenate(v) for v in (h_rows, h_cols, h_src))
    sp_h = ca.Sparsity.triplet(nx, nx, hr.tolist(), hc.tolist())
    _, slot = np.unique(hc * nx + hr, return_inverse=True)  # nonzero of (hr, hc) in column-major order
    scatter = ca.DM.triplet(slot.ravel().tolist(), hs.tolist(), ca.DM.ones(hs.size), sp_h.nnz(), offset)
    H = ca.sparsity_cast(ca.mtimes(scatter, ca.vertcat(*pieces)), sp_h)
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


@dataclass
class LiftProblem(BuiltNLP):
    """The built lift NLP (:func:`build_lift_problem`): ``intervals`` per phase, motion in the free joints of ``feet``."""

    intervals: int = 0
    clearance: bool = True
    feet: FeetFixed | None = None
    #: the body points whose clearance rows are imposed (indices of ``statics.clearance_entries``, increasing; every point by default)
    points: tuple[int, ...] = ()

    def node_values(self, x) -> dict[str, dict[str, np.ndarray]]:
        """phase → {"s", "sd", "sdd": (N+1) × n_free arrays} of a solution vector."""
        values = self.x.unpack(x)
        assert self.feet is not None
        ns = len(self.feet.free)
        return {ph: {v: values[f"{ph}_{v}"].reshape(self.intervals + 1, ns) for v in ("s", "sd", "sdd")} for ph in PHASES}

    def pack_motion(self, motion: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
        """Inverse of :meth:`node_values`."""
        return self.x.pack({f"{ph}_{v}": np.asarray(motion[ph][v], float).reshape(-1) for ph in PHASES for v in ("s", "sd", "sdd")})


def build_lift_problem(model: HumanModel, statics, dynamics, intervals: int, clearance: bool = True,
                       points: tuple[int, ...] | None = None) -> LiftProblem:
    """Build the lift NLP with ``intervals`` collocation intervals per phase (module docstring).

    Parameters: ``box_mass_kg`` (kg), ``pick``, ``place`` (wrist z, y, m), ``durations`` (carry, return, s), ``capacity`` (per
    joint, fraction of strength), ``box_size`` (depth, height, m). ``points``: the body points (indices of
    ``statics.clearance_entries``) whose clearance rows are imposed (None: all of them; ``()``: none). A subset is the same NLP near a
    solution where every other point is at least ``CLEARANCE_RANGE_M`` clear of the box (its row is constant there, its multiplier
    zero): :func:`~.lift.solve_active` solves with the points that can matter and verifies that (about half the time per iteration
    with the 37 points of the default lift that come within 0.1 m of the box).
    """
    if not (isinstance(intervals, int) and not isinstance(intervals, bool) and 2 <= intervals <= MAX_LIFT_INTERVALS):
        raise InputError(f"intervals per phase must be an integer in 2 … {MAX_LIFT_INTERVALS}, got {intervals!r}")
    n_points = len(statics.clearance_entries)
    if points is not None:
        points = tuple(sorted({int(i) for i in points}))
        if points and not 0 <= points[0] <= points[-1] < n_points:
            raise InputError(f"clearance points must be indices in 0 … {n_points - 1}, got {points!r}")
    imposed = tuple(range(n_points)) if points is None else points
    clearance = clearance and bool(imposed)  # no point: no clearance rows
    feet = lift_feet(model)
    ns, N = len(feet.free), intervals
    xl = Layout.of(*[(f"{ph}_{v}", ns * (N + 1)) for ph in PHASES for v in ("s", "sd", "sdd")])
    pl = Layout.of(("box_mass_kg", 1), ("pick", 2), ("place", 2), ("durations", 2), ("capacity", model.nq), ("box_size", 2))
    x, p = ca.MX.sym("x", xl.size), ca.MX.sym("p", pl.size)
    xv, pv = {name: x[xl.slice(name)] for name in xl.names}, {name: p[pl.slice(name)] for name in pl.names}
    cores = {"carry": _node_core(model, statics, dynamics, feet, True), "return": _node_core(model, statics, dynamics, feet, False),
             "angles": _angles_core(model, feet), "clearance": _clearance_core(model, statics, feet, points)}
    groups: list[tuple] = []
    sources: dict = {}
    blocks: list[_SampleBlock] = []
    objective_terms: list = []
    objective = 0
    for j, ph in enumerate(PHASES):
        h = pv["durations"][j] / N
        effort, phase_groups = _phase(model, feet, cores, ph, x, xl, xv, h, pv, N, clearance, sources, blocks, objective_terms)
        objective += effort
        groups += phase_groups
    c = {ph: ca.reshape(xv[f"{ph}_s"], ns, N + 1) for ph in PHASES}
    link = ca.vertcat(c["carry"][:, 0] - c["return"][:, N], c["carry"][:, N] - c["return"][:, 0])
    groups.append(("cycle", link, 0.0, 0.0, "periodic cycle: the phases share the pick and place postures"))
    g = ca.vertcat(*[item[1] for item in groups])
    derivatives = _derivatives(x, p, g, groups, sources, blocks, objective_terms)
    fields = solver_fields("lift", x, p, objective, groups, {**ipopt_options(_IPOPT), **derivatives})
    lbx, ubx = _motion_bounds(model, feet, xl, N)
    return LiftProblem(name="lift", x=xl, p=pl, lbx=lbx, ubx=ubx, intervals=N, clearance=clearance, feet=feet,
                       points=imposed if clearance else (), **fields)


def _phase(model: HumanModel, feet: FeetFixed, cores: dict, ph: str, x, xl: Layout, xv: dict, h, pv: dict, N: int, clearance: bool,
           sources: dict, blocks: list, objective_terms: list):
    """One phase's effort (``h ∫`` on the samples, trapezoid rule) and constraint groups (module docstring)."""
    ns = len(feet.free)
    qlo, qhi = model.limits()
    limited = list(feet.dependent[2:]) + list(feet.free)
    dep_lo, dep_hi = (np.array([v[model.index(j)] for j in limited]) for v in (qlo, qhi))
    M = SAMPLES_PER_INTERVAL
    weights = np.full(N * M + 1, 1.0 / M)  # trapezoid rule on the samples, in units of h
    weights[[0, N * M]] = 0.5 / M
    S, SD, SDD = (ca.reshape(xv[f"{ph}_{v}"], ns, N + 1) for v in ("s", "sd", "sdd"))
    dv = SD[:, 1:] - SD[:, :-1] - h * (SDD[:, :-1] + SDD[:, 1:]) / 2
    dq = S[:, 1:] - S[:, :-1] - h * SD[:, :-1] - h**2 * (2 * SDD[:, :-1] + SDD[:, 1:]) / 6
    groups: list[tuple] = [
        (f"{ph}_defects", ca.vertcat(ca.vec(dq), ca.vec(dv)), 0.0, 0.0, f"{ph}: exact integration of the linear acceleration")]
    offsets = {v: xl.slice(f"{ph}_{v}").start for v in ("s", "sd", "sdd")}
    node = _SampleBlock(cores[ph], ns, N, np.arange(M) / M, offsets, [pv["box_mass_kg"], pv["capacity"]])
    Y = node.evaluate(x, h)
    n_torque = node.n - 4  # torque rows, then ZMP, effort, wrist z and y (_node_core)
    L = LIMIT_SAMPLES
    angles = _SampleBlock(cores["angles"], ns, N, np.arange(L) / L, offsets, [])
    A = angles.evaluate(x, h)
    blocks += [node, angles]
    objective_terms.append((node, n_torque + 1, weights, h))
    groups += [
        (f"{ph}_torque_limits", ca.vec(Y[:n_torque, :]), 0.0, 1.0, f"{ph}: torque limits × capacity (Eq. 27, Table 5)"),
        (f"{ph}_zmp", Y[n_torque, :].T, 0.0, 0.0, f"{ph}: dynamic ZMP inside the support (Eq. 29)"),
        (f"{ph}_joint_limits", ca.vec(A), np.tile(dep_lo, N * L + 1), np.tile(dep_hi, N * L + 1),
         f"{ph}: joint limits (Table 4) at {L} points of every interval (the ankle and MTP joints keep the feet flat)",
         tuple(limited) * (N * L + 1))]
    sources[f"{ph}_torque_limits"] = (node, [(j, r) for j in range(node.count) for r in range(n_torque)])
    sources[f"{ph}_zmp"] = (node, [(j, n_torque) for j in range(node.count)])
    sources[f"{ph}_joint_limits"] = (angles, [(j, r) for j in range(angles.count) for r in range(angles.n)])
    if ph == "carry" and clearance:
        C = CLEARANCE_SAMPLES
        clear = _SampleBlock(cores["clearance"], ns, N, np.arange(C) / C, offsets, [pv["box_size"]])
        blocks.append(clear)
        groups.append(("clearance", ca.vec(clear.evaluate(x, h)), 0.0, np.inf, "carry: body clear of the box at the wrist"))
        sources["clearance"] = (clear, [(j, r) for j in range(clear.count) for r in range(clear.n)])
    if ph == "carry":  # the return's ends are the carry's (the cycle rows): no duplicate equalities
        wz, last = n_torque + 2, node.count - 1
        groups.append(("wrist", ca.vertcat(Y[wz:wz + 2, 0] - pv["pick"], Y[wz:wz + 2, last] - pv["place"]), 0.0, 0.0,
                       "wrist at the pick at the start, at the place at the end of the carry"))
        sources["wrist"] = (node, [(0, wz), (0, wz + 1), (last, wz), (last, wz + 1)])
    return h * ca.dot(ca.DM(weights), Y[n_torque + 1, :].T), groups


def _motion_bounds(model: HumanModel, feet: FeetFixed, xl: Layout, N: int) -> tuple[np.ndarray, np.ndarray]:
    """``lbx, ubx``: the free joints within their limits at the nodes, the rates free but 0 at the pick and the place."""
    ns = len(feet.free)
    qlo, qhi = model.limits()
    lbx, ubx = np.full(xl.size, -np.inf), np.full(xl.size, np.inf)
    free_lo, free_hi = (np.array([v[model.index(n)] for n in feet.free]) for v in (qlo, qhi))
    for ph in PHASES:
        lbx[xl.slice(f"{ph}_s")], ubx[xl.slice(f"{ph}_s")] = np.tile(free_lo, N + 1), np.tile(free_hi, N + 1)
        for k in (0, N):  # the hands stop at the pick and the place
            rows = slice(xl.slice(f"{ph}_sd").start + k * ns, xl.slice(f"{ph}_sd").start + (k + 1) * ns)
            lbx[rows] = ubx[rows] = 0.0
    return lbx, ubx


def smooth_step_guess(q_start: np.ndarray, q_end: np.ndarray, duration: float, intervals: int) -> dict[str, np.ndarray]:
    """Nodes of ``q_start → q_end`` along the quintic smooth step ``10s³ − 15s⁴ + 6s⁵`` (rest at both ends)."""
    s, d = np.linspace(0.0, 1.0, intervals + 1)[:, None], (np.asarray(q_end, float) - np.asarray(q_start, float))[None, :]
    return {"s": q_start + d * (10 * s**3 - 15 * s**4 + 6 * s**5), "sd": d * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
            "sdd": d * (60 * s - 180 * s**2 + 120 * s**3) / duration**2}
