"""Independent references for the planner tests: plain numpy, no numba, no shared code with
``planners.collision`` beyond the grid definition."""

from __future__ import annotations

import itertools

import numpy as np

# a piece of segment shorter than this (in segment parameter) is a mere touch
T_EPS = 1e-9


def _slab_hits(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """For boxes (m, 3) lo/hi in voxel units: does segment a-b cross the open box with a
    piece of positive length? (The slab method, Kay & Kajiya 1986.)"""
    d = b - a
    t0 = np.zeros(len(lo))
    t1 = np.ones(len(lo))
    inside_all = np.ones(len(lo), dtype=bool)
    for ax in range(3):
        if d[ax] == 0.0:
            inside_all &= (lo[:, ax] < a[ax]) & (a[ax] < hi[:, ax])
            continue
        ta = (lo[:, ax] - a[ax]) / d[ax]
        tb = (hi[:, ax] - a[ax]) / d[ax]
        t0 = np.maximum(t0, np.minimum(ta, tb))
        t1 = np.minimum(t1, np.maximum(ta, tb))
    return inside_all & (t1 - t0 > T_EPS)


def solid_boxes(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Open boxes whose union is the interior of the union of occupied voxels: every occupied
    voxel, every pair sharing a face and every four sharing an edge (all occupied)."""
    lo_list = []
    hi_list = []
    idx = np.argwhere(occ)
    n = np.asarray(occ.shape)
    for span in itertools.product((1, 2), repeat=3):
        if sum(s == 2 for s in span) > 2:
            continue
        sp = np.asarray(span)
        ok = np.ones(len(idx), dtype=bool)
        ok &= np.all(idx + sp <= n, axis=1)
        base = idx[ok]
        for off in itertools.product(*[range(s) for s in span]):
            cells = base + np.asarray(off)
            good = occ[cells[:, 0], cells[:, 1], cells[:, 2]]
            base = base[good]
        lo_list.append(base.astype(float))
        hi_list.append((base + sp).astype(float))
    return np.concatenate(lo_list), np.concatenate(hi_list)


def segment_blocked_ref(occ: np.ndarray, ua: np.ndarray, ub: np.ndarray) -> bool:
    """Exact reference in voxel units: leaves the closed grid, or crosses the obstacles'
    interior (slab method against ``solid_boxes``)."""
    n = np.asarray(occ.shape, dtype=float)
    for p in (ua, ub):  # outside by more than round-off (1e-9 voxels, as the walk allows)
        if np.any(p < -1e-9) or np.any(p > n + 1e-9):
            return True
    lo, hi = solid_boxes(occ)
    if len(lo) == 0:
        return False
    return bool(_slab_hits(np.asarray(ua, float), np.asarray(ub, float), lo, hi).any())


def sampled_hit(occ: np.ndarray, ua: np.ndarray, ub: np.ndarray, samples: int = 4000) -> bool:
    """Dense sampling: True when some sample lies strictly inside an occupied voxel (at
    least 1e-6 voxels from every voxel boundary). It misses corner clips, so it is only
    evidence *for* a hit."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    p = ua + (ub - ua) * t
    frac = p - np.floor(p)
    strict = np.all((frac > 1e-6) & (frac < 1 - 1e-6), axis=1)
    idx = np.floor(p[strict]).astype(int)
    inside = np.all((idx >= 0) & (idx < np.asarray(occ.shape)), axis=1)
    if not inside.all():
        return True
    return bool(occ[idx[:, 0], idx[:, 1], idx[:, 2]].any())
