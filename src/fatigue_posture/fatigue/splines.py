"""Clamped uniform B-splines for the compartments (Section 4.2, Eq. 17–24) and the fatigue constraints of the optimisation (Section 4.3, Eq.
31–35, 39–42); everything symbolic is CasADi (``SX`` or ``MX``).

Spline (Eq. 17–19): ``M(t) = Σ_j B_j(t) P_j``, ``j = 1..m``, of degree ``p`` (cubic) on ``[0, T]``, with a clamped uniform knot vector:
``p + 1`` knots at 0 and at ``T`` and ``m - p - 1`` equally spaced interior ones (``m + p + 1`` knots, ``m - p`` intervals). With the
paper's ``m = 13`` that is 17 knots, 10 intervals of ``T/10`` and 11 distinct knots — the paper's "11 uniform grid points with a time step
of T/10" (Eq. 23–24). The paper's own ``nknot = nctrl + deg - 1 = 15`` is inconsistent with the standard ``m + p + 1`` (15 knots with 4-fold
ends leave 8 intervals); we follow the standard definition and the 11-point grid.

The basis at fixed fractions ``tau = t/T`` is a constant matrix: a spline at the grid is ``B(tau) @ P``, and
``d^r/dt^r = T^{-r} d^r/dtau^r``. By the partition of unity ``P_R + P_A + P_F = 1`` on the control points gives Eq. 34 at *every* time; the
three ODE residuals (Eq. 31–33) then sum to ``d/dt(M_R + M_A + M_F) = 0``, so impose unity on the control points plus *two* residuals (all
three would be linearly dependent: LICQ fails).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..params import PaperParameters, load_parameters
from .backend import is_casadi
from .three_compartment import ThreeCompartmentParams, activation_drive, initial_state

__all__ = ["clamped_uniform_knots", "basis_matrix", "grid_fractions", "values", "time_derivative", "fit_control_points",
           "fatigue_constraint_function", "joint_constraint_expressions", "multi_joint_constraint_function",
           "coupled_failure_product", "coupled_failure_constraint"]


def clamped_uniform_knots(n_control: int, degree: int = 3) -> np.ndarray:
    """Clamped uniform knot vector on ``[0, 1]`` (fractions of ``T``) for ``m >= p + 1`` control points of degree
    ``p >= 0``: ``p + 1`` zeros, ``m - p - 1`` uniform interior knots ``k/(m - p)``, ``p + 1`` ones."""
    if degree < 0:
        raise InputError(f"degree must be >= 0, got {degree}")
    if n_control < degree + 1:
        raise InputError(f"a degree-{degree} B-spline needs at least {degree + 1} control points, got {n_control}")
    n_int = n_control - degree
    interior = np.arange(1, n_int) / n_int
    return np.concatenate([np.zeros(degree + 1), interior, np.ones(degree + 1)])


def _cox_de_boor(x: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """All ``len(knots) - degree - 1`` basis functions of ``degree`` at ``x`` (Cox–de Boor). ``N_{i,0} = 1`` on ``[t_i, t_{i+1})`` (the last
    non-empty interval closed at the right),
    ``N_{i,q} = (x - t_i)/(t_{i+q} - t_i) N_{i,q-1} + (t_{i+q+1} - x)/(t_{i+q+1} - t_{i+1}) N_{i+1,q-1}``, with ``0/0 = 0``."""
    n0 = len(knots) - 1
    N = np.zeros((x.size, n0))
    last = np.max(np.nonzero(knots[1:] > knots[:-1])[0])
    for i in range(n0):
        if knots[i + 1] > knots[i]:
            upper = (x <= knots[i + 1]) if i == last else (x < knots[i + 1])
            N[:, i] = ((x >= knots[i]) & upper).astype(float)
    for q in range(1, degree + 1):
        M = np.zeros((x.size, n0 - q))
        for i in range(n0 - q):
            d1 = knots[i + q] - knots[i]
            d2 = knots[i + q + 1] - knots[i + 1]
            if d1 > 0.0:
                M[:, i] += (x - knots[i]) / d1 * N[:, i]
            if d2 > 0.0:
                M[:, i] += (knots[i + q + 1] - x) / d2 * N[:, i + 1]
        N = M
    return N


def basis_matrix(fractions, n_control: int, degree: int = 3, derivative: int = 0) -> np.ndarray:
    """Basis matrix ``B[k, j] = d^r B_j / dtau^r (tau_k)`` of the clamped uniform spline.

    ``fractions`` are ``tau = t/T`` in ``[0, 1]``, ``derivative`` is ``r >= 0`` (with respect to ``tau``; divide by ``T^r`` for time); the
    result is ``(len(fractions), m)``. Derivatives use the coefficient form ``d/dtau Σ P_j N_{j,p} = Σ Q_j N_{j,p-1}`` on the knots without
    their end entries, ``Q_j = p (P_{j+1} - P_j)/(t_{j+p+1} - t_{j+1})``, applied ``r`` times as difference matrices.

    Our own Cox–de Boor recursion rather than ``scipy.interpolate.BSpline``: the two agree to 2e-16 (tested), but the last-bit differences
    steer IPOPT differently, and over 24 paper-formulation solves (11, 21, 41 grid points × 8 starts, same T) ours needed 8 807 iterations
    against 11 106 with SciPy's basis (measured; docs/model.md).
    """
    x = np.atleast_1d(np.asarray(fractions, dtype=float))
    if x.size and (x.min() < 0.0 or x.max() > 1.0):
        raise InputError("fractions must lie in [0, 1]")
    if derivative < 0:
        raise InputError("derivative order must be >= 0")
    knots = clamped_uniform_knots(n_control, degree)
    if derivative > degree:
        return np.zeros((x.size, n_control))
    D = np.eye(n_control)
    kn, p = knots, degree
    for _ in range(derivative):
        m = D.shape[0]
        step = np.zeros((m - 1, m))
        for j in range(m - 1):
            den = kn[j + p + 1] - kn[j + 1]
            if den > 0.0:
                step[j, j], step[j, j + 1] = -p / den, p / den
        D = step @ D
        kn, p = kn[1:-1], p - 1
    return _cox_de_boor(x, kn, p) @ D


def grid_fractions(n_points: int | None = None, parameters: PaperParameters | None = None) -> np.ndarray:
    """Uniform grid fractions ``k/(n-1)``; default ``n`` = ``p.discretization.grid_points`` (11)."""
    if n_points is None:
        n_points = (parameters or load_parameters()).discretization.grid_points
    if n_points < 2:
        raise InputError("need at least 2 grid points")
    return np.linspace(0.0, 1.0, n_points)


def _matmul(B: np.ndarray, P):
    if is_casadi(P):
        import casadi as ca

        return ca.mtimes(ca.DM(B), P)
    return B @ np.asarray(P, dtype=float)


def values(P, fractions, degree: int = 3):
    """Spline values ``M(tau_k) = Σ_j B_j(tau_k) P_j`` (Eq. 17–19), ``(len(fractions), k)`` of the type family of
    ``P``, ``(m, k)`` control points (CasADi ``SX``/``MX``/``DM`` or numpy), one column per curve."""
    return _matmul(basis_matrix(fractions, P.shape[0], degree), P)


def time_derivative(P, T, fractions, order: int = 1, degree: int = 3):
    """Time derivative ``d^r M/dt^r = T^{-r} (d^r B/dtau^r) P`` at the fractions (1/s^r; ``T`` in s, a number or
    CasADi, ``order = r >= 1``)."""
    return _matmul(basis_matrix(fractions, P.shape[0], degree, order), P) / T**order


def fit_control_points(t, samples, T: float, n_control: int, degree: int = 3, *, clamp_ends: bool = True) -> np.ndarray:
    """Least-squares ``(m,)`` or ``(m, k)`` control points of a spline on ``[0, T]`` (s) through ``(len(t),)`` or ``(len(t), k)`` samples at
    ``t`` (collocation checks, optimiser starts from the exact simulator).

    With ``clamp_ends`` the first/last control points equal the first/last samples (``M(0) = P_1``, ``M(T) = P_m``), which must then be at
    ``t = 0`` and ``t = T``. The fit is linear, so compartments summing to one give control points summing to one (partition of unity).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(samples, dtype=float)
    one_d = y.ndim == 1
    Y = y[:, None] if one_d else y
    B = basis_matrix(np.clip(t / T, 0.0, 1.0), n_control, degree)
    if clamp_ends:
        if not (np.isclose(t[0], 0.0) and np.isclose(t[-1], T)):
            raise InputError("clamp_ends needs samples at t = 0 and t = T")
        P = np.empty((n_control, Y.shape[1]))
        P[0], P[-1] = Y[0], Y[-1]
        rhs = Y - np.outer(B[:, 0], P[0]) - np.outer(B[:, -1], P[-1])
        P[1:-1] = np.linalg.lstsq(B[:, 1:-1], rhs, rcond=None)[0]
    else:
        P = np.linalg.lstsq(B, Y, rcond=None)[0]
    return P[:, 0] if one_d else P


def joint_constraint_expressions(P_R, P_A, P_F, T, TL, fp, m, deg, fr, init, smoothing=0.0):
    """CasADi expressions of one joint's constraints, a dict keyed like :func:`fatigue_constraint_function`'s outputs. ``fp`` has ``F``,
    ``R``, ``L_D``, ``L_R``: numbers (a :class:`ThreeCompartmentParams`) or CasADi symbols (the optimizer's NLP parameters); ``TL`` is 1×1
    or n×1; ``init`` is ``(M_R0, M_A0, M_F0)``."""
    import casadi as ca

    B = ca.DM(basis_matrix(fr, m, deg))
    dB = ca.DM(basis_matrix(fr, m, deg, 1))
    MR, MA, MF = B @ P_R, B @ P_A, B @ P_F
    dMR, dMA, dMF = dB @ P_R / T, dB @ P_A / T, dB @ P_F / T
    TLv = ca.repmat(TL, fr.size, 1) if TL.numel() == 1 else TL
    C = activation_drive(MR, MA, TLv, fp, smoothing)  # Eq. 11-13, elementwise
    return {
        "ode_R": dMR + C - fp.R * MF,  # Eq. 31
        "ode_A": dMA - C + fp.F * MA,  # Eq. 32
        "ode_F": dMF - fp.F * MA + fp.R * MF,  # Eq. 33
        "unity": P_R + P_A + P_F - 1.0,  # Eq. 34 on control points (all t by partition of unity)
        "rc": MR + MA - TLv,  # Eq. 35, >= 0
        # Eq. 40-42: M(0) = P_1 for a clamped spline
        "initial": ca.vertcat(P_R[0] - init[0], P_A[0] - init[1], P_F[0] - init[2]),
        # RC(T) - TL(T): M(T) = P_m for a clamped spline, TL(T) = last TL entry
        "failure": P_R[m - 1] + P_A[m - 1] - TLv[fr.size - 1]}


_OUTPUTS = ("ode_R", "ode_A", "ode_F", "unity", "rc", "initial", "failure")
_INPUTS = ("PR", "PA", "PF", "T", "TL")


def _function(joints, name: str, coupled: bool, n_control, degree, fractions, tl_per_point: bool, initial, parameters,
              smoothing: float, symbolic: str):
    """The ``casadi.Function`` of :func:`multi_joint_constraint_function` (``coupled``) or, for one joint, of
    :func:`fatigue_constraint_function`: the checked discretization, the symbols and one column per joint."""
    import casadi as ca

    p = parameters or load_parameters()
    m = p.discretization.control_points if n_control is None else int(n_control)
    deg = p.discretization.spline_degree if degree is None else int(degree)
    fr = grid_fractions(None, p) if fractions is None else np.atleast_1d(np.asarray(fractions, dtype=float))
    if tl_per_point and not np.isclose(fr[-1], 1.0):
        raise InputError("with tl_per_point the last fraction must be 1.0 so that TL(T) is defined")
    init = initial_state(initial, p)
    S, J = getattr(ca, symbolic), len(joints)
    sym = [S.sym("PR", m, J), S.sym("PA", m, J), S.sym("PF", m, J), S.sym("T"), S.sym("TL", fr.size if tl_per_point else 1, J)]
    PR, PA, PF, T, TL = sym
    cols: dict[str, list] = {k: [] for k in _OUTPUTS}
    for j, fp in enumerate(joints):
        o = joint_constraint_expressions(PR[:, j], PA[:, j], PF[:, j], T, TL[:, j], fp, m, deg, fr, init, smoothing)
        for k in _OUTPUTS:
            cols[k].append(o[k])
    outs = [ca.horzcat(*cols[k]) for k in _OUTPUTS] + ([coupled_failure_product(cols["failure"])] if coupled else [])
    return ca.Function(name, sym, outs, list(_INPUTS), list(_OUTPUTS) + (["coupled"] if coupled else []))


def fatigue_constraint_function(params: ThreeCompartmentParams, *, n_control: int | None = None,
                                degree: int | None = None, fractions=None, tl_per_point: bool = False, initial="active",
                                parameters: PaperParameters | None = None, smoothing: float = 0.0, symbolic: str = "SX",
                                name: str | None = None):
    """The fatigue constraints of one joint as a named ``casadi.Function`` (default name ``fatigue_<joint>``).

    Inputs: ``PR``, ``PA``, ``PF`` (``m×1`` control points, Eq. 20–22), ``T`` (1×1, s) and ``TL`` (1×1 constant
    target load, or ``n×1`` one per fraction if ``tl_per_point``). Outputs (``n`` fractions; ODE residuals in 1/s):

    * ``ode_R``, ``ode_A``, ``ode_F`` (``n×1``): Eq. 31–33, e.g. ``dM_A/dt - C + F M_A`` = 0, with ``dM/dt = B'(tau)
      P / T`` and ``C`` of Eq. 11–13 by ``casadi.if_else`` (``smoothing``: :func:`activation_drive`); impose two.
    * ``unity`` (``m×1``): ``P_R + P_A + P_F - 1`` = 0 (Eq. 34 at all t).
    * ``rc`` (``n×1``): ``M_R + M_A - TL`` >= 0 (Eq. 35).
    * ``initial`` (3×1): ``(M_R(0) - M_R0, M_A(0) - M_A0, M_F(0) - M_F0)`` = 0 (Eq. 40–42, ``p.task.initial_*`` for ``"active"``).
    * ``failure`` (1×1): ``RC(T) - TL(T)``, the joint's factor of Eq. 39.

    ``n_control``, ``degree``: ``m`` and the spline degree (default ``p.discretization.control_points``, ``spline_degree``); ``fractions``:
    evaluation fractions ``t/T`` (default the 11-point grid; the last must be 1 with ``tl_per_point``); ``initial``: initial state spec of
    :func:`fatigue_posture.fatigue.initial_state`; ``symbolic``: ``"SX"`` or ``"MX"``.
    """
    return _function([params], name or f"fatigue_{params.joint or 'joint'}", False, n_control, degree, fractions,
                     tl_per_point, initial, parameters, smoothing, symbolic)


def multi_joint_constraint_function(joint_params: Sequence[ThreeCompartmentParams], *, n_control: int | None = None,
                                    degree: int | None = None, fractions=None, tl_per_point: bool = False, initial="active",
                                    parameters: PaperParameters | None = None, smoothing: float = 0.0, symbolic: str = "SX",
                                    name: str = "fatigue_constraints"):
    """The fatigue constraints of ``J`` joints at once, plus the coupled failure of Eq. 39. Inputs: ``PR``, ``PA``, ``PF`` (``m×J``, one
    column per joint in the order of ``joint_params``), ``T`` (1×1) and ``TL`` (``1×J``, or ``n×J`` with ``tl_per_point``). Outputs:
    ``ode_R``, ``ode_A``, ``ode_F``, ``rc`` (``n×J``), ``unity`` (``m×J``), ``initial`` (``3×J``), ``failure`` (``1×J``, ``RC(T) - TL(T)``
    per joint) and ``coupled`` (1×1, their product, to be kept within ``±p.task.coupled_failure_tolerance``). See
    :func:`fatigue_constraint_function`."""
    return _function(joint_params, name, True, n_control, degree, fractions, tl_per_point, initial, parameters, smoothing, symbolic)


def coupled_failure_product(failure_values):
    """Eq. 39: ``Π_i [M_Ri(T) + M_Ai(T) - TL_i(T)]`` over the joints (floats or CasADi)."""
    vals = list(failure_values)
    if not vals:
        raise InputError("need at least one joint failure value")
    return functools.reduce(lambda a, b: a * b, vals)


def coupled_failure_constraint(failure_values, parameters: PaperParameters | None = None):
    """Eq. 39 as ``(expression, lower, upper)``: ``-eps < Π_i (RC_i(T) - TL_i(T)) < eps``. ``eps = p.task.coupled_failure_tolerance`` (the
    paper's 1e-5)."""
    eps = (parameters or load_parameters()).task.coupled_failure_tolerance
    return coupled_failure_product(failure_values), -eps, eps
