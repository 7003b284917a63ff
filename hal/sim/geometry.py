"""Exact geometry of the world's obstacle boxes for the simulator's own physics checks: the UAV
sphere against the boxes, and how deep the tether polyline reaches into them.

Compiled (numba, cached) because it runs every physics step. The tests check the simulator
with an implementation of their own (``tests/truth.py``), not with this one.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planners.grid import Box
from planners.jit import kernel

FloatArray = npt.NDArray[np.float64]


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
