"""Exact geometry of the world's obstacle boxes for the simulator's own physics checks: the UAV
sphere against the boxes, and how deep the tether polyline reaches into them.

Compiled (numba, cached) because it runs every physics step; small scenes
(``SMALL_SCENE_BOXES``) take plain-float forms that give the kernels' answers bit for bit, so a
fresh process flying one never imports numba. The tests check the simulator with an implementation
of their own (``tests/truth.py``), not with this one.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planners.grid import Box
from planners.jit import kernel, numba_imported

FloatArray = npt.NDArray[np.float64]

# Scenes of at most this many boxes may take the plain-float forms: those cost ~1 us a call on
# one box and ~12 us on 64 (the sphere; numpy forms cost ~15 us whatever the size), a kernel
# ~1 us, but loading numba costs a fresh process ~0.8 s, and small scenes (the bundled studio
# has one box) are what a fresh ``missiond fly`` meets.
SMALL_SCENE_BOXES = 64


def small_scene(n_boxes: int, *, before: bool | None = None) -> bool:
    """True when a scene of ``n_boxes`` boxes takes the plain-float forms: it is small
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


# ---------------------------------------------------------------- plain-float forms (small scenes)
#
# The kernels' code in plain Python floats: each value is the same IEEE operation on the same
# operands in the same order, so the answers are the same bits. On a few boxes a Python loop
# costs a microsecond or two where numpy's per-call overhead costs tens.


def sphere_hit_scalar(p: FloatArray, radius_m: float,
                      boxes: tuple[tuple[float, float, float, float, float, float], ...]) -> int:
    """``sphere_hit`` in plain floats (a scene of a few boxes: no numpy call overhead):
    ``boxes`` as (lo x, y, z, hi x, y, z) rows, the kernel's arithmetic in its order."""
    x, y, z = p.tolist()
    r2 = radius_m * radius_m
    for i, (lx, ly, lz, hx, hy, hz) in enumerate(boxes):
        d2 = 0.0
        if x < lx:
            g = lx - x
            d2 += g * g
        elif x > hx:
            g = x - hx
            d2 += g * g
        if y < ly:
            g = ly - y
            d2 += g * g
        elif y > hy:
            g = y - hy
            d2 += g * g
        if z < lz:
            g = lz - z
            d2 += g * g
        elif z > hz:
            g = z - hz
            d2 += g * g
        if d2 < r2 - 1e-12:
            return i
    return -1


def polyline_penetration_m_scalar(
        pts: FloatArray, boxes: tuple[tuple[float, float, float, float, float, float], ...]
) -> float:
    """``polyline_penetration_m`` in plain floats (a scene of a few boxes): ``boxes`` as
    (lo x, y, z, hi x, y, z) rows, the kernel's arithmetic in its order. A taut string only
    touches the boxes, so the slab clip rejects every pair and the search never runs."""
    best = 0.0
    rows = pts.tolist()
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        for box in boxes:
            lo, hi = box[:3], box[3:]
            t0, t1 = 0.0, 1.0
            ok = True
            for ax in range(3):
                d = b[ax] - a[ax]
                if abs(d) < 1e-15:
                    if a[ax] <= lo[ax] or a[ax] >= hi[ax]:
                        ok = False
                        break
                else:
                    u0 = (lo[ax] - a[ax]) / d
                    u1 = (hi[ax] - a[ax]) / d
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
                f1 = _depth_scalar([a[ax] + m1 * (b[ax] - a[ax]) for ax in range(3)], lo, hi)
                f2 = _depth_scalar([a[ax] + m2 * (b[ax] - a[ax]) for ax in range(3)], lo, hi)
                if f1 < f2:
                    x0 = m1
                else:
                    x1 = m2
            q = [a[ax] + 0.5 * (x0 + x1) * (b[ax] - a[ax]) for ax in range(3)]
            best = max(best, _depth_scalar(q, lo, hi))
    return best


def _depth_scalar(q: list[float], lo: tuple[float, ...], hi: tuple[float, ...]) -> float:
    d = 1e300
    for a in range(3):
        d = min(d, q[a] - lo[a], hi[a] - q[a])
    return d
