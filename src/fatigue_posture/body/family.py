"""The held postures of the planar human model as a three-angle family (closed-form inverse kinematics).

With the feet flat (Eq. 28), the wrist at its target (Eq. 30) and the q3/q4/q7 redundancy removed, three degrees of freedom are left:
``u = (knee q8, ankle q9, trunk flexion t)`` (rad), t the pelvis→shoulder angle from upright, counted like q4 (t = q3 + q4). In closed form
and vectorized: (1) q7 levels the ankle→ball vector and q10 (mtp) the ball→toe one; (2) q3 is the value nearest 0 keeping q4 and q7 (affine
in q3) inside their bounds; (3) q1, q2 put the ankle on its ground point; (4) two-link inverse kinematics of the arm gives both elbow
branches, each flagged whether q5, q6 are inside their bounds (the paper's elbow range allows one).

The kinematics is read from the model: in a planar chain turning about the lateral axis every link vector has a fixed length and an angle
``α = c + d·q``. :meth:`PostureFamily.of` measures c, d and the lengths and checks the affine form at random postures (1e-9 m); a model that
fails has no family (``None``), and the optimizer falls back to sampling the constraint manifold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import GLOBAL_JOINTS, HumanModel

__all__ = ["PostureFamily", "FAMILY_COORDINATES"]

#: the family's coordinates, in order
FAMILY_COORDINATES = ("knee", "ankle", "trunk")

# link vectors (from frame, to frame) of the chain, all read from the model
_LINKS = {
    "pelvis_hip": ("pelvis", "hip"), "thigh": ("hip", "knee"), "shank": ("knee", "ankle"), "foot": ("ankle", "ball"),
    "toes": ("ball", "toe"), "trunk": ("pelvis", "shoulder"), "upper_arm": ("shoulder", "elbow"),
    "forearm": ("elbow", "wrist"),
}
_JOINTS = ("spine", "shoulder", "elbow", "hip", "knee", "ankle", "mtp")
_CHECK_TOL_M = 1e-9
_STEP = 0.1  # rad, finite step of the (exactly affine) angle measurement


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class _Link:
    length: float
    c: float
    d: np.ndarray  # (nq,) d·q is the angle change, rad


class PostureFamily:
    """Closed-form held postures of a planar model (module docstring); build with :meth:`of`."""

    def __init__(self, model: HumanModel, links: dict[str, _Link], pelvis0: np.ndarray, pelvis_a: np.ndarray, ground):
        self.model = model
        self.links = links
        self._pelvis0 = pelvis0  # pelvis (z, y) at q1 = q2 = 0
        self._pelvis_a = pelvis_a  # d pelvis / d (q1, q2)
        self._ankle_target, self._ground_y = ground
        self.index = {n: model.index(n) for n in (*GLOBAL_JOINTS, *_JOINTS)}

    # ---------------------------------------------------------------- building
    @classmethod
    def of(cls, model: HumanModel, statics) -> PostureFamily | None:
        """The family of ``model`` (``statics`` gives its forward kinematics), or None when it has none."""
        if not set(GLOBAL_JOINTS + _JOINTS) <= set(model.joint_names) or not {f for ab in _LINKS.values() for f in ab} <= set(statics.frame_names):
            return None
        col = {n: k for k, n in enumerate(statics.frame_names)}

        def points(q):
            p = np.asarray(statics.frames(q))
            return {n: p[:, col[n]] for n in col}

        def angle(p, link):
            a, b = _LINKS[link]
            v = p[b] - p[a]
            return math.atan2(v[1], v[0]), float(np.hypot(v[0], v[1]))

        unit = np.eye(model.nq)
        p0 = points(np.zeros(model.nq))
        stepped = [points(_STEP * e) for e in unit]
        links = {}
        for link in _LINKS:
            c, length = angle(p0, link)
            d = np.array([float(_wrap(angle(p, link)[0] - c)) / _STEP for p in stepped])
            d[np.abs(d) < 1e-12] = 0.0
            links[link] = _Link(length, c, d)
        a = np.column_stack([points(unit[model.index(j)])["pelvis"] - p0["pelvis"] for j in GLOBAL_JOINTS[:2]])
        if abs(np.linalg.det(a)) < 1e-9:
            return None
        foot = model.params.foot
        fam = cls(model, links, p0["pelvis"], a, ((foot.ankle_z, foot.ground_y), foot.ground_y))
        # the affine model must reproduce the forward kinematics
        rng = np.random.default_rng(12345)
        lo, hi = model.limits()
        lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
        for _ in range(8):
            q = rng.uniform(lo, hi)
            p, mine = points(q), fam.frame_positions(q[:, None])
            if any(np.max(np.abs(mine[n][:, 0] - p[n])) > _CHECK_TOL_M for n in mine):
                return None
        moved = (("foot", "hip"), ("toes", "mtp"), ("trunk", "spine"), ("upper_arm", "shoulder"), ("forearm", "elbow"))
        if any(fam._coef(link, j) == 0 for link, j in moved) or fam._coef("upper_arm", "elbow") != 0:
            return None
        return fam

    def _coef(self, link: str, joint: str) -> float:
        return float(self.links[link].d[self.index[joint]])

    # ---------------------------------------------------------------- kinematics
    def _vector(self, link: str, Q: np.ndarray) -> np.ndarray:
        """Link vector (2, N) of configurations ``Q`` (nq, N)."""
        L = self.links[link]
        a = L.c + L.d @ Q
        return L.length * np.vstack([np.cos(a), np.sin(a)])

    def frame_positions(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        """Frame name → (2, N) positions ``[z; y]`` (m) of configurations ``Q`` (nq, N), by the affine link model."""
        i1, i2 = self.index[GLOBAL_JOINTS[0]], self.index[GLOBAL_JOINTS[1]]
        pelvis = self._pelvis0[:, None] + self._pelvis_a @ Q[[i1, i2], :]
        out = {"pelvis": pelvis}
        for link, (a, b) in _LINKS.items():
            out[b] = out[a] + self._vector(link, Q)
        return out

    def ranges(self, lo: np.ndarray, hi: np.ndarray) -> dict[str, tuple[float, float]]:
        """Range of each family coordinate (rad) inside the posture bounds ``lo``, ``hi`` (configuration order)."""
        k8, k9, k3, k4 = (self.index[n] for n in ("knee", "ankle", GLOBAL_JOINTS[2], "spine"))
        L = self.links["trunk"]
        corners = [b + L.d[k3] / L.d[k4] * a for a in (lo[k3], hi[k3]) for b in (lo[k4], hi[k4])]
        return {"knee": (lo[k8], hi[k8]), "ankle": (lo[k9], hi[k9]), "trunk": (min(corners), max(corners))}

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """Family coordinates (knee, ankle, trunk flexion), rad, of configuration ``q`` (configuration order)."""
        q, L = np.asarray(q, float), self.links["trunk"]
        return np.array([q[self.index["knee"]], q[self.index["ankle"]], (L.d @ q) / L.d[self.index["spine"]]])

    def canonical(self, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The same held posture with the redundancy resolved as :meth:`postures` does (q3 nearest 0), or ``q`` itself. Same segment angles,
        so the same statics; an optimizer's q3 is only fixed by its 1e-6 regularization and wanders by ~0.2° between runs."""
        q = np.asarray(q, float)
        wrist = self.frame_positions(q[:, None])["wrist"][:, 0]
        Q, valid = self.postures(self.coordinates(q)[:, None], wrist, lo, hi)
        best = None
        for b in range(2):
            if valid[b, 0]:
                d = float(np.max(np.abs(_wrap(self._arm_angles(Q[b, :, 0]) - self._arm_angles(q)))))
                if d < 1e-7 and (best is None or d < best[0]):
                    best = (d, Q[b, :, 0])
        return q if best is None else best[1]

    def _arm_angles(self, q: np.ndarray) -> np.ndarray:
        return np.array([self.links[k].c + self.links[k].d @ q for k in ("upper_arm", "forearm")])

    def postures(self, U: np.ndarray, wrist, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Held postures of family coordinates ``U`` (3, N) with the wrist at ``wrist`` = (z, y), m: ``(Q, valid)``, configurations of
        shape (2, nq, N) — one per elbow branch — and (2, N) flags: the wrist is reachable and every joint is inside ``lo``, ``hi``
        (configuration order, the task's posture bounds)."""
        U = np.atleast_2d(np.asarray(U, float))
        ix = self.index
        q = np.zeros((self.model.nq, U.shape[1]))
        q[ix["knee"]], q[ix["ankle"]] = U[0], U[1]
        ok = self._resolve_redundancy(q, U[2], lo, hi)
        Lm = self.links["toes"]
        toe_flat = 0.0 if abs(_wrap(Lm.c)) < np.pi / 2 else np.pi
        q[ix["mtp"]] = _wrap(toe_flat - Lm.c - Lm.d @ q) / Lm.d[ix["mtp"]]
        # pelvis from the ankle point: pelvis = ankle − (pelvis→hip + thigh + shank)
        legs = self._vector("pelvis_hip", q) + self._vector("thigh", q) + self._vector("shank", q)
        pelvis = np.asarray(self._ankle_target, float)[:, None] - legs
        i1, i2 = ix[GLOBAL_JOINTS[0]], ix[GLOBAL_JOINTS[1]]
        q[[i1, i2], :] = np.linalg.solve(self._pelvis_a, pelvis - self._pelvis0[:, None])
        return self._arm(q, pelvis + self._vector("trunk", q), wrist, lo, hi, ok)

    def _resolve_redundancy(self, q: np.ndarray, trunk: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Set q3 (nearest 0), q4 and q7 in ``q`` (which holds the knee and ankle): trunk flexion ``trunk``, hind foot level.

        Returns the (N,) flags: q4 and q7 can be inside their bounds.
        """
        ix, n = self.index, q.shape[1]
        ok = np.ones(n, bool)
        k3 = ix[GLOBAL_JOINTS[2]]
        # q4(q3), q7(q3) affine: q4 = a4 + b4 q3, q7 = a7 + b7 q3
        Lt, Lf = self.links["trunk"], self.links["foot"]
        a4 = (Lt.d[ix["spine"]] * trunk - Lt.d @ q) / Lt.d[ix["spine"]]  # q holds only the knee and ankle here
        b4 = -Lt.d[k3] / Lt.d[ix["spine"]]
        flat = 0.0 if abs(_wrap(Lf.c)) < np.pi / 2 else np.pi
        a7 = _wrap(flat - Lf.c - Lf.d @ q) / Lf.d[ix["hip"]]
        b7 = -Lf.d[k3] / Lf.d[ix["hip"]]
        q3_lo, q3_hi = np.full(n, lo[k3]), np.full(n, hi[k3])
        for a, b, k in ((a4, b4, ix["spine"]), (a7, b7, ix["hip"])):
            if b == 0.0:
                ok &= (a >= lo[k]) & (a <= hi[k])
                continue
            e1, e2 = (lo[k] - a) / b, (hi[k] - a) / b
            q3_lo, q3_hi = np.maximum(q3_lo, np.minimum(e1, e2)), np.minimum(q3_hi, np.maximum(e1, e2))
        ok &= q3_lo <= q3_hi
        q[k3] = q3 = np.clip(0.0, q3_lo, q3_hi)
        q[ix["spine"]], q[ix["hip"]] = a4 + b4 * q3, a7 + b7 * q3
        return ok

    def _arm(self, q: np.ndarray, shoulder: np.ndarray, wrist, lo: np.ndarray, hi: np.ndarray,
             ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The two elbow branches of the two-link inverse kinematics from ``shoulder`` to the wrist: ``(Q, valid)``."""
        D = np.asarray(wrist, float).reshape(2, 1) - shoulder
        Lu, Lr = self.links["upper_arm"], self.links["forearm"]
        L1, L2 = Lu.length, Lr.length
        cos_g = (np.hypot(D[0], D[1])**2 - L1**2 - L2**2) / (2 * L1 * L2)
        reach = np.abs(cos_g) <= 1.0
        gamma0 = np.arccos(np.clip(cos_g, -1.0, 1.0))
        Qb = np.repeat(q[None], 2, axis=0)
        valid = np.zeros((2, q.shape[1]), bool)
        ku, ke = self.index["shoulder"], self.index["elbow"]
        for b, gamma in enumerate((gamma0, -gamma0)):
            Qk = Qb[b]
            a1 = np.arctan2(D[1], D[0]) - np.arctan2(L2 * np.sin(gamma), L1 + L2 * np.cos(gamma))
            Qk[[ku, ke]] = 0.0
            Qk[ku] = self._in_range(_wrap(a1 - Lu.c - Lu.d @ Qk) / Lu.d[ku], lo[ku], hi[ku], Lu.d[ku])
            rel = _wrap((a1 + gamma) - Lr.c - Lr.d @ Qk)  # q6 = 0 in Qk here
            Qk[ke] = self._in_range(rel / Lr.d[ke], lo[ke], hi[ke], Lr.d[ke])
            inside = np.all((Qk >= lo[:, None] - 1e-12) & (Qk <= hi[:, None] + 1e-12), axis=0)
            valid[b] = ok & reach & inside
        return Qb, valid

    @staticmethod
    def _in_range(x, lo, hi, d):
        """The representative of angle ``x`` (mod 2π/|d|) inside [lo, hi] when one exists, else ``x``."""
        period = 2 * np.pi / abs(d)
        y = x + np.ceil((lo - x) / period) * period
        return np.where(y <= hi, y, x)
