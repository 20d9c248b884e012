"""Batched evaluation for the global search: held postures scored by the thousand.

:func:`batched`: chunked CasADi ``map`` of a slim statics function (torques, ZMP, vertical ground force) and of the body–box clearance,
built once per statics (with :func:`family_of`, the model's posture family). :func:`endurance_tables`: per joint, the exact endurance at
table nodes of the target load, interpolated for ranking (:func:`endurance_of`) and inverted for max-load (:func:`required_load`). The
tables only rank postures: every answer is polished by IPOPT and re-simulated exactly.
"""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np

from ..body.family import PostureFamily
from ..cache import cached
from ..interrupts import signals_kept
from ..task import Task, resimulate

__all__ = ["batched", "family_of", "same_posture", "endurance_tables", "endurance_of", "endurance_table", "required_load",
           "CHUNK", "CLEAR_CHUNK"]

#: postures per batched call
CHUNK = 512
#: postures per batched clearance call when few are asked for (the lazy clearance's first call)
CLEAR_CHUNK = 64
_TABLE_NODES = 64
_TABLE_CACHE: dict = {}


def endurance_tables(task: Task, joints) -> dict:
    """Per joint: the endurance limit TL_c and the exact endurance at table nodes above and below it (cached).

    Above TL_c log T is interpolated in log(TL − TL_c) (112 nodes, dense at both ends; on the paper's parameters the worst
    error is 0.5 % for TL ≤ 0.9, 8 % near TL = 1); below it 1/T (0: held forever; 3CC can fail below TL_c for some sets).
    Kept in memory and in the per-user cache (:mod:`fatigue_posture.cache`: about 1 ms to read instead of about 110 ms of exact
    simulations for the paper's five joints).
    """
    key = (task.fatigue_model, tuple((j, tuple(sorted(task.fatigue[j].items()))) for j in joints), task.L_D, task.L_R,
           tuple(task.initial_state))
    hit = _TABLE_CACHE.get(key)
    if hit is not None:
        return hit

    def build() -> dict:
        return {j: endurance_table(float(task.model.endurance_limit(task.joint_params(j))),
                                   lambda tl, j=j: resimulate(task, j, tl).endurance_s) for j in joints}

    out = cached("endurance-tables", key, build, _saved_tables, lambda data: _restored_tables(data, joints))
    if len(_TABLE_CACHE) > 64:
        _TABLE_CACHE.clear()
    _TABLE_CACHE[key] = out
    return out


_TABLE_ARRAYS = ("above", "log_T", "finite", "below", "rate")


def _saved_tables(tables: dict) -> bytes:
    """The tables as JSON (a float's ``repr`` reads back bit for bit; infinities as ``Infinity``)."""
    return json.dumps({j: {"limit": t["limit"], **{k: np.asarray(t[k]).tolist() for k in _TABLE_ARRAYS}} for j, t in tables.items()}).encode()


def _restored_tables(data: bytes, joints) -> dict:
    """The tables from :func:`_saved_tables`'s bytes (raises when a joint or array is missing: the cache rebuilds them)."""
    saved = json.loads(data)
    return {j: {"limit": float(saved[j]["limit"]), **{k: np.array(saved[j][k], bool if k == "finite" else float) for k in _TABLE_ARRAYS}}
            for j in joints}


def endurance_table(limit: float, endurance) -> dict:
    """One joint's table: ``endurance(TL)`` (s, exact) at nodes above and below the endurance ``limit``.

    Nodes dense at both ends above the limit (T grows like −log(TL − TL_c) near it and falls to 0 at TL = 1).
    """
    span = max(1.0 - limit, 1e-6)
    above = np.unique(np.concatenate([limit + np.geomspace(1e-7, 0.05 * span, _TABLE_NODES // 2),
                                      np.linspace(limit + 0.05 * span, 1.0 - 0.02 * span, _TABLE_NODES),
                                      1.0 - np.geomspace(1e-7, 0.02 * span, _TABLE_NODES // 4)]))
    above = above[(above > limit) & (above <= 1.0)]
    below = np.geomspace(1e-4, limit, 16)[:-1] if limit > 1e-4 else np.zeros(0)
    T_above, r_below = np.array([endurance(float(tl)) for tl in above]), np.array([1.0 / max(endurance(float(tl)), 1e-9) for tl in below])
    return {"limit": limit, "above": above, "log_T": np.log(np.maximum(T_above, 1e-12)), "finite": np.isfinite(T_above),
            "below": below, "rate": r_below}


def endurance_of(tables: dict, joints, TL: np.ndarray) -> np.ndarray:
    """Endurance (s) per joint (rows) from target loads ``TL`` (joints × N) by the tables (a ranking value)."""
    T = np.empty_like(TL)
    for i, j in enumerate(joints):
        t = tables[j]
        x = np.log(np.maximum(TL[i] - t["limit"], 1e-300))
        lt = np.interp(x, np.log(t["above"] - t["limit"]), np.where(t["finite"], t["log_T"], 50.0))
        up = np.where(lt >= 50.0, np.inf, np.exp(lt))
        if t["below"].size:
            r = np.interp(TL[i], t["below"], t["rate"], left=t["rate"][0], right=t["rate"][-1])
            with np.errstate(divide="ignore"):
                down = np.where(r > 0, 1.0 / np.maximum(r, 1e-300), np.inf)
        else:
            down = np.full(TL.shape[1], np.inf)
        T[i] = np.where(TL[i] > t["limit"], up, down)
    return T


def required_load(tables: dict, joint: str, T_req: float) -> float:
    """The largest constant target load of ``joint`` held for ``T_req`` s (by the table; a ranking value)."""
    t = tables[joint]
    lt, ok = t["log_T"], t["finite"]
    if not ok.any() or math.log(T_req) > lt[ok][0]:
        return t["limit"]
    if math.log(T_req) <= lt[ok][-1]:
        return float(t["above"][ok][-1])
    x = np.log(t["above"][ok] - t["limit"])
    return float(t["limit"] + math.exp(np.interp(math.log(T_req), lt[ok][::-1], x[::-1])))


class _Batched:
    """Chunked ``map`` of a slim statics function (torques, ZMP, vertical ground force) and of the clearance."""

    def __init__(self, statics):
        q, m = ca.SX.sym("q", statics.model.nq), ca.SX.sym("m")
        tau, grf, zmp, _, _ = statics.statics(q, m)
        self.tz = ca.Function("torques_zmp", [q, m], [tau, zmp, grf[1]], ["q", "m"], ["tau", "zmp_z", "fy"]).map(CHUNK)
        self.clearance = {n: statics.clearance.map(n) for n in (CLEAR_CHUNK, CHUNK)}

    @staticmethod
    def _run(f, Q, chunk, *args):
        parts = []
        for s in range(0, Q.shape[1], chunk):
            block = Q[:, s : s + chunk]
            pad = chunk - block.shape[1]
            if pad:
                block = np.hstack([block, np.repeat(block[:, -1:], pad, axis=1)])
            with signals_kept():  # CasADi would swallow a Ctrl-C raised inside the call
                res = f(block, *args)
            res = res if isinstance(res, tuple) else (res,)
            parts.append([r.full()[:, : chunk - pad] for r in res])
        return [np.hstack(p) for p in zip(*parts)]

    def torques_zmp(self, Q, m):
        """Torques (nq × N, N·m), ZMP z (N, m) and vertical ground force (N, N) of postures ``Q`` (nq × N)."""
        tau, zmp, fy = self._run(self.tz, Q, CHUNK, m)
        return tau, zmp[0], fy[0]

    def clear(self, Q, center, size):
        """Smallest signed clearance (m) of each posture's body from the box."""
        chunk = CLEAR_CHUNK if Q.shape[1] <= CLEAR_CHUNK else CHUNK
        return np.min(self._run(self.clearance[chunk], Q, chunk, center, size)[0], axis=0)


_BATCHED: dict = {}


def batched(statics) -> _Batched:
    """The chunked batched functions of ``statics`` (built on first use)."""
    b = _BATCHED.get(id(statics))
    if b is None or b[0] is not statics:
        b = _BATCHED[id(statics)] = (statics, _Batched(statics), PostureFamily.of(statics.model, statics))
    return b[1]


def family_of(statics) -> PostureFamily | None:
    """The posture family of the statics' model (None: no family; measured on first use)."""
    batched(statics)
    return _BATCHED[id(statics)][2]


def same_posture(family: PostureFamily | None, a: np.ndarray, b: np.ndarray) -> bool:
    """Two postures are one optimum: within 2e-3 (rad, m) in the family coordinates, or in q without a family."""
    d = family.coordinates(a) - family.coordinates(b) if family is not None else a - b
    return float(np.max(np.abs(d))) < 2e-3
