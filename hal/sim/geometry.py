"""Exact geometry of the world's obstacle boxes for the simulator's own physics checks: the UAV
sphere against the boxes, and how deep the tether polyline reaches into them.

Compiled (numba, cached) because it runs every physics step; small scenes
(``SMALL_SCENE_BOXES``) take numpy forms that give the kernels' answers bit for bit, so a fresh
process flying one never imports numba. The tests check the simulator with an implementation
of their own (``tests/truth.py``), not with this one.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planners.grid import Box
from planners.jit import kernel, numba_imported

FloatArray = npt.NDArray[np.float64]

# Scenes of at most this many boxes may take the numpy forms: those cost tens of microseconds
# a call whatever the size, a kernel ~1 us, but loading numba costs a fresh process ~0.8 s, and
# small scenes (the bundled studio has one box) are what a fresh ``missiond fly`` meets.
SMALL_SCENE_BOXES = 64


def small_scene(n_boxes: int, *, before: bool | None = None) -> bool:
    """True when a scene of ``n_boxes`` boxes takes the numpy forms: it is small
    (``SMALL_SCENE_BOXES``) and numba is not loaded in this process yet (where it is, the
    three kernels load from the cache in ~11 ms and save tens of microseconds a step: a process
    flying many flights, the tests). A scene replacing one (``before``: its choice) keeps
    that choice while it stays small: a world never switches to the kernels in mid-run, where
    loading them would stall the loop that steps it."""
    if n_boxes > SMALL_SCENE_BOXES:
        return False
    if before is not None:
        return before
    return not numba_imported()


def boxes_array(boxes: tuple[Box, ...] | list[Box]) -> tuple[FloatArray, FloatArray]:
    """(n, 3) lower and upper corners."""
    if not boxes:
        return np.zeros((0, 3)), np.zeros((0, 3))
    lo = np.asarray([b.min_m for b in boxes], dtype=np.float64)
    hi = np.asarray([b.max_m for b in boxes], dtype=np.float64)
    return lo, hi


@kernel(nogil=True)
def sphere_hit(p: FloatArray, radius_m: float, lo: FloatArray, hi: FloatArray) -> int:
    """Index of the first box the closed ball (p, radius) reaches into, or -1 (touching at
    exactly the radius is not a hit)."""
    r2 = radius_m * radius_m
    for i in range(lo.shape[0]):
        d2 = 0.0
        for a in range(3):
            if p[a] < lo[i, a]:
                g = lo[i, a] - p[a]
                d2 += g * g
            elif p[a] > hi[i, a]:
                g = p[a] - hi[i, a]
                d2 += g * g
        if d2 < r2 - 1e-12:
            return i
    return -1


@kernel(nogil=True)
def _depth(q: FloatArray, lo: FloatArray, hi: FloatArray, i: int) -> float:
    d = 1e300
    for a in range(3):
        d = min(d, q[a] - lo[i, a], hi[i, a] - q[a])
    return d


@kernel(nogil=True)
def polyline_penetration_m(pts: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """Deepest any point of the polyline lies inside a box (distance to the box surface; 0
    when it only touches or misses). Per segment and box: slab-clip, then a ternary search
    of the depth, which is concave along a segment (a minimum of affine functions)."""
    best = 0.0
    q = np.empty(3)
    for s in range(pts.shape[0] - 1):
        a = pts[s]
        b = pts[s + 1]
        for i in range(lo.shape[0]):
            t0, t1 = 0.0, 1.0
            ok = True
            for ax in range(3):
                d = b[ax] - a[ax]
                if abs(d) < 1e-15:
                    if a[ax] <= lo[i, ax] or a[ax] >= hi[i, ax]:
                        ok = False
                        break
                else:
                    u0 = (lo[i, ax] - a[ax]) / d
                    u1 = (hi[i, ax] - a[ax]) / d
                    if u0 > u1:
                        u0, u1 = u1, u0
                    t0 = max(t0, u0)
                    t1 = min(t1, u1)
            if not ok or t1 <= t0:
                continue
            x0, x1 = t0, t1
            for _ in range(60):
                m1 = x0 + (x1 - x0) / 3.0
                m2 = x1 - (x1 - x0) / 3.0
                for ax in range(3):
                    q[ax] = a[ax] + m1 * (b[ax] - a[ax])
                f1 = _depth(q, lo, hi, i)
                for ax in range(3):
                    q[ax] = a[ax] + m2 * (b[ax] - a[ax])
                f2 = _depth(q, lo, hi, i)
                if f1 < f2:
                    x0 = m1
                else:
                    x1 = m2
            for ax in range(3):
                q[ax] = a[ax] + 0.5 * (x0 + x1) * (b[ax] - a[ax])
            best = max(best, _depth(q, lo, hi, i))
    return best


# ---------------------------------------------------------------- numpy forms (small scenes)
#
# The kernels' arithmetic, element-wise over boxes (and segment-box pairs), in the kernels'
# order: each value is the same IEEE operation on the same operands, so the answers are the
# same bits. ``min``/``max`` as the kernels (Python's) take them: a later value only replaces
# the running one when strictly smaller/greater (``np.where`` on that comparison).


def sphere_hit_numpy(p: FloatArray, radius_m: float, lo: FloatArray, hi: FloatArray) -> int:
    """``sphere_hit`` without numba (small scenes): every box at once, the first hit wins."""
    if lo.shape[0] == 0:
        return -1
    g = np.where(p < lo, lo - p, np.where(p > hi, p - hi, 0.0))
    sq = g * g
    # the kernel adds nothing on an axis p is within; adding +0.0 to a sum >= +0 is exact
    d2 = sq[:, 0] + sq[:, 1] + sq[:, 2]
    hits = np.flatnonzero(d2 < radius_m * radius_m - 1e-12)
    return int(hits[0]) if hits.size else -1


def _depths_numpy(q: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """``_depth`` of each point of ``q`` (..., 3) in its box: the kernel's running ``min``
    skips NaN and starts at 1e300, as ``fmin`` from 1e300 does (the same value; only the
    sign of a zero may differ, which no comparison or positive maximum sees)."""
    depth: FloatArray = np.fmin.reduce(np.fmin(q - lo, hi - q), axis=-1, initial=1e300)
    return depth


def polyline_penetration_m_numpy(pts: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    """``polyline_penetration_m`` without numba (small scenes): the slab clip over every
    (segment, box) pair at once, then the 60 ternary-search steps over the pairs left."""
    if pts.shape[0] < 2 or lo.shape[0] == 0:
        return 0.0
    a = pts[:-1]
    d = pts[1:] - a                                      # (s, 3): b - a, as the kernel
    flat = np.abs(d) < 1e-15
    a3, lo3, hi3 = a[:, None, :], lo[None, :, :], hi[None, :, :]
    # a flat axis outside the open slab rejects the pair (the kernel's break)
    ok = ~np.any(flat[:, None, :] & ((a3 <= lo3) | (a3 >= hi3)), axis=2)
    den = np.where(flat, 1.0, d)[:, None, :]           # flat axes: never used
    u0 = (lo3 - a3) / den
    u1 = (hi3 - a3) / den
    swap = u0 > u1
    u_near = np.where(swap, u1, u0)
    u_far = np.where(swap, u0, u1)
    t0 = np.zeros(ok.shape)
    t1 = np.ones(ok.shape)
    for ax in range(3):
        live = ~flat[:, None, ax]
        v = u_near[..., ax]
        t0 = np.where(live & (v > t0), v, t0)          # max(t0, u0)
        v = u_far[..., ax]
        t1 = np.where(live & (v < t1), v, t1)          # min(t1, u1)
    seg, box = np.nonzero(ok & ~(t1 <= t0))
    if seg.size == 0:
        return 0.0
    x0, x1 = t0[seg, box], t1[seg, box]
    pa, pd, plo, phi = a[seg], d[seg], lo[box], hi[box]
    pa2, pd2, plo2, phi2 = pa[:, None, :], pd[:, None, :], plo[:, None, :], phi[:, None, :]
    m = np.empty((seg.size, 2))                         # m1, m2 of each pair
    for _ in range(60):
        third = (x1 - x0) / 3.0
        np.add(x0, third, out=m[:, 0])
        np.subtract(x1, third, out=m[:, 1])
        f = _depths_numpy(pa2 + m[:, :, None] * pd2, plo2, phi2)
        left = f[:, 0] < f[:, 1]
        x0 = np.where(left, m[:, 0], x0)
        x1 = np.where(left, x1, m[:, 1])
    depth = _depths_numpy(pa + (0.5 * (x0 + x1))[:, None] * pd, plo, phi)
    # the kernel's running max from 0.0 keeps the largest depth above 0 (one value, whichever
    # pair reaches it first), else 0.0
    deepest = float(depth.max())
    return deepest if deepest > 0.0 else 0.0
