"""Exact segment-vs-grid collision: the Amanatides-Woo (1987) voxel walk and the segment
tests every planner asks (world metres or voxel coordinates, one or a batch).

Collision semantics: a segment collides when it passes through the *interior* of the
obstacles (the union of occupied voxels) or leaves the grid: through an occupied voxel's
interior, or along a face shared by two occupied voxels (an edge shared by four). Touching the
obstacles' surface (a face, edge or corner) is allowed (the tether may rest on it). The check
is symmetric by construction: both endpoint orders walk the same canonical direction.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import numpy.typing as npt

from planners.bits import Occupancy, grid_shape, is_packed, voxel, voxels
from planners.grid import BoolArray, FloatArray, IntArray, OccupancyGrid
from planners.jit import kernel, prange, small_map

# Interval length in segment parameter below which a traversal step is a mere touch.
_T_EPS = 1e-12
# Voxel-coordinate distance to a boundary plane below which a point lies on the plane.
PLANE_EPS = 1e-9
# A piece whose midpoint is provably farther than this from every plane skips the plane test
# (10x PLANE_EPS: room for the round-off of the stepped crossing parameters).
_FAST_MARGIN = 1e-8


@kernel(nogil=True)
def _first_crossing(u: float, d: float) -> tuple[float, float]:
    """Segment parameter of the first voxel boundary crossed from u along d, and the step."""
    if d > 0.0:
        return (np.floor(u) + 1.0 - u) / d, 1.0 / d
    if d < 0.0:
        return (np.ceil(u) - 1.0 - u) / d, -1.0 / d
    return np.inf, np.inf


@kernel(nogil=True)
def _inside_solid(occ: Occupancy, m0: float, m1: float, m2: float) -> bool:
    """True when every voxel around a point lying on voxel boundary planes is an occupied
    voxel of the grid (2 voxels on a face, 4 on an edge, 8 at a corner)."""
    n0, n1, n2 = grid_shape(occ)
    r0 = np.floor(m0 + 0.5)
    r1 = np.floor(m1 + 0.5)
    r2 = np.floor(m2 + 0.5)
    p0 = abs(m0 - r0) < PLANE_EPS
    p1 = abs(m1 - r1) < PLANE_EPS
    p2 = abs(m2 - r2) < PLANE_EPS
    i0 = int(r0) - 1 if p0 else int(np.floor(m0))
    j0 = int(r1) - 1 if p1 else int(np.floor(m1))
    k0 = int(r2) - 1 if p2 else int(np.floor(m2))
    i1 = i0 + 1 if p0 else i0
    j1 = j0 + 1 if p1 else j0
    k1 = k0 + 1 if p2 else k0
    if i0 < 0 or j0 < 0 or k0 < 0 or i1 >= n0 or j1 >= n1 or k1 >= n2:
        return False
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            for k in range(k0, k1 + 1):
                if not voxel(occ, i, j, k):
                    return False
    return True


@kernel(nogil=True)
def _piece_hits(occ: Occupancy, m0: float, m1: float, m2: float) -> bool:
    """Is the piece of a walk whose midpoint is m (voxel coordinates) blocked: inside an
    occupied voxel or outside the grid, or, on a boundary plane, outside the grid or inside the
    obstacle (``_inside_solid``)? The general test of every walk's piece."""
    n0, n1, n2 = grid_shape(occ)
    on_plane = (
        abs(m0 - np.floor(m0 + 0.5)) < PLANE_EPS
        or abs(m1 - np.floor(m1 + 0.5)) < PLANE_EPS
        or abs(m2 - np.floor(m2 + 0.5)) < PLANE_EPS
    )
    if not on_plane:
        i = int(np.floor(m0))
        j = int(np.floor(m1))
        k = int(np.floor(m2))
        if i < 0 or j < 0 or k < 0 or i >= n0 or j >= n1 or k >= n2:
            return True
        return voxel(occ, i, j, k)
    # on a boundary plane: outside the grid still counts, touching faces does not
    if m0 < -PLANE_EPS or m1 < -PLANE_EPS or m2 < -PLANE_EPS:
        return True
    if m0 > n0 + PLANE_EPS or m1 > n1 + PLANE_EPS or m2 > n2 + PLANE_EPS:
        return True
    # ... but a face shared by two occupied voxels (an edge shared by four) lies inside the
    # obstacle: sliding along it crosses its interior
    return _inside_solid(occ, m0, m1, m2)


@kernel(nogil=True)
def walk_hits(
    occ: Occupancy,
    ua0: float, ua1: float, ua2: float,
    ub0: float, ub1: float, ub2: float,
) -> bool:
    """True when the segment between two points in voxel coordinates enters an occupied
    voxel's interior or leaves the grid interior. Endpoints are canonicalised first."""
    # canonical order: lexicographically smaller endpoint first, for exact symmetry
    swap = False
    if ub0 < ua0:
        swap = True
    elif ub0 == ua0:
        if ub1 < ua1:
            swap = True
        elif ub1 == ua1 and ub2 < ua2:
            swap = True
    if swap:
        ua0, ub0 = ub0, ua0
        ua1, ub1 = ub1, ua1
        ua2, ub2 = ub2, ua2
    n0, n1, n2 = grid_shape(occ)
    d0 = ub0 - ua0
    d1 = ub1 - ua1
    d2 = ub2 - ua2
    # scalars rather than small arrays: no heap allocation per walk (same arithmetic)
    tn0, td0 = _first_crossing(ua0, d0)
    tn1, td1 = _first_crossing(ua1, d1)
    tn2, td2 = _first_crossing(ua2, d2)
    # The voxel of each piece is tracked by stepping (Amanatides-Woo) and used directly when
    # the piece's midpoint is provably > 1e-8 voxels from every boundary plane (half its
    # parameter length times |d| per axis; an axis with d = 0 keeps its coordinate); the
    # midpoint and plane tests of the general case are computed only otherwise, so the
    # answer is the same as computing them for every piece.
    s0 = 1 if d0 > 0.0 else -1
    s1 = 1 if d1 > 0.0 else -1
    s2 = 1 if d2 > 0.0 else -1
    i = int(np.floor(ua0)) if d0 >= 0.0 else int(np.ceil(ua0)) - 1
    j = int(np.floor(ua1)) if d1 >= 0.0 else int(np.ceil(ua1)) - 1
    k = int(np.floor(ua2)) if d2 >= 0.0 else int(np.ceil(ua2)) - 1
    a0 = abs(d0)
    a1 = abs(d1)
    a2 = abs(d2)
    # an axis the segment does not move along is off every plane once and for all, or never
    off0 = d0 != 0.0 or abs(ua0 - np.floor(ua0 + 0.5)) >= PLANE_EPS
    off1 = d1 != 0.0 or abs(ua1 - np.floor(ua1 + 0.5)) >= PLANE_EPS
    off2 = d2 != 0.0 or abs(ua2 - np.floor(ua2 + 0.5)) >= PLANE_EPS
    t = 0.0
    while t < 1.0:
        t1 = min(tn0, tn1, tn2, 1.0)
        if t1 - t > _T_EPS:
            h = 0.5 * (t1 - t)
            clear_of_planes = (
                h > 2.0 * _T_EPS
                and off0 and off1 and off2
                and (d0 == 0.0 or a0 * h > _FAST_MARGIN)
                and (d1 == 0.0 or a1 * h > _FAST_MARGIN)
                and (d2 == 0.0 or a2 * h > _FAST_MARGIN)
            )
            if clear_of_planes:
                if i < 0 or j < 0 or k < 0 or i >= n0 or j >= n1 or k >= n2:
                    return True
                if voxel(occ, i, j, k):
                    return True
            else:
                tm = 0.5 * (t + t1)
                if _piece_hits(occ, ua0 + d0 * tm, ua1 + d1 * tm, ua2 + d2 * tm):
                    return True
        t = t1
        while tn0 <= t1 + _T_EPS:
            tn0 += td0
            i += s0
        while tn1 <= t1 + _T_EPS:
            tn1 += td1
            j += s1
        while tn2 <= t1 + _T_EPS:
            tn2 += td2
            k += s2
    return False


@kernel(nogil=True)
def segment_hits_voxels(
    occ: Occupancy, origin: FloatArray, res: FloatArray, a: FloatArray, b: FloatArray
) -> bool:
    """World-metre segment a-b against the grid (see module docstring for semantics)."""
    return walk_hits(
        occ,
        (a[0] - origin[0]) / res[0], (a[1] - origin[1]) / res[1], (a[2] - origin[2]) / res[2],
        (b[0] - origin[0]) / res[0], (b[1] - origin[1]) / res[1], (b[2] - origin[2]) / res[2],
    )


@kernel(parallel=True, nogil=True)
def segments_hit_voxels(
    occ: Occupancy, origin: FloatArray, res: FloatArray, a: FloatArray, b: FloatArray
) -> BoolArray:
    """Batch form: ``a`` and ``b`` are (n, 3) world-metre endpoints; True where blocked."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for s in prange(n):
        out[s] = segment_hits_voxels(occ, origin, res, a[s], b[s])
    return out


@kernel(nogil=True)
def walks_hit(occ: Occupancy, ua: FloatArray, ub: FloatArray) -> BoolArray:
    """``walk_hits`` of each row of ``ua`` and ``ub`` ((n, 3) endpoints in voxel
    coordinates), on one thread; True where blocked. The one walk kernel a small map needs:
    every segment question about one (states, motions, fans, reachability) is put to it as
    a batch of endpoints computed in numpy (``planners.jit.SMALL_MAP_VOXELS``)."""
    n = ua.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for s in range(n):
        out[s] = walk_hits(occ, ua[s, 0], ua[s, 1], ua[s, 2], ub[s, 0], ub[s, 1], ub[s, 2])
    return out


def to_voxel(points_m: FloatArray, origin: FloatArray, res: FloatArray) -> FloatArray:
    """World metres to voxel coordinates, ``(p - origin) / res`` per axis: the arithmetic
    of ``segment_hits_voxels``, so a batch converted here walks the same segments."""
    return np.ascontiguousarray((points_m - origin) / res)


# Below this many segments one thread is as fast as two: a parallel region costs ~10 us and,
# on a busy 2-core machine, can wait milliseconds for its second thread.
PARALLEL_MIN_SEGMENTS = 20_000


def segments_hit(
    occ: Occupancy, origin: FloatArray, res: FloatArray, a: FloatArray, b: FloatArray
) -> BoolArray:
    """``segments_hit_voxels``, run on one thread (``walks_hit``) for small batches, in
    numpy on a small map (``planners.jit.small_map``)."""
    if small_map(voxels(occ)) and not is_packed(occ):  # the numpy forms read bool grids
        return walks_hit_numpy(cast(BoolArray, occ), to_voxel(a, origin, res),
                               to_voxel(b, origin, res))
    if a.shape[0] < PARALLEL_MIN_SEGMENTS:
        return walks_hit(occ, to_voxel(a, origin, res), to_voxel(b, origin, res))
    return segments_hit_voxels(occ, origin, res, a, b)


def segment_is_free(grid: OccupancyGrid, a_m: npt.ArrayLike, b_m: npt.ArrayLike) -> bool:
    """True when the straight segment a-b crosses no occupied voxel interior."""
    a = np.asarray(a_m, dtype=np.float64).reshape(1, 3)
    b = np.asarray(b_m, dtype=np.float64).reshape(1, 3)
    return not bool(segments_hit(grid.occupied, grid.origin_m, grid.resolution_m, a, b)[0])


def segments_are_free(
    grid: OccupancyGrid, a_m: npt.ArrayLike, b_m: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """Vectorised ``segment_is_free`` over (n, 3) endpoint arrays."""
    a = np.ascontiguousarray(np.atleast_2d(a_m), dtype=np.float64)
    b = np.ascontiguousarray(np.atleast_2d(b_m), dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    a = np.ascontiguousarray(a)
    b = np.ascontiguousarray(b)
    return ~segments_hit(grid.occupied, grid.origin_m, grid.resolution_m, a, b)



# ------------------------------------------- segments in voxel coordinates (contact planner)


@kernel(nogil=True)
def segment_blocked(occ: Occupancy, a: FloatArray, b: FloatArray) -> bool:
    """True when the voxel-coordinate segment a-b crosses an occupied voxel interior or leaves
    the grid: the exact walk (endpoints canonicalised for symmetry)."""
    return walk_hits(occ, a[0], a[1], a[2], b[0], b[1], b[2])


@kernel(nogil=True)
def last_exit(occ: Occupancy, a: FloatArray, b: FloatArray) -> float:
    """Largest parameter t in [0, 1] at which a + t (b - a) leaves an occupied interior (or the
    grid); -1 when the segment is free. Same pieces and rule as ``segment_blocked``
    (``_piece_hits``), walked in the given direction to the end."""
    d0 = b[0] - a[0]
    d1 = b[1] - a[1]
    d2 = b[2] - a[2]
    tn0, td0 = _first_crossing(a[0], d0)
    tn1, td1 = _first_crossing(a[1], d1)
    tn2, td2 = _first_crossing(a[2], d2)
    t = 0.0
    out = -1.0
    while t < 1.0:
        t1 = min(tn0, tn1, tn2, 1.0)
        if t1 - t > _T_EPS:
            tm = 0.5 * (t + t1)
            if _piece_hits(occ, a[0] + d0 * tm, a[1] + d1 * tm, a[2] + d2 * tm):
                out = t1
        t = t1
        while tn0 <= t1 + _T_EPS:
            tn0 += td0
        while tn1 <= t1 + _T_EPS:
            tn1 += td1
        while tn2 <= t1 + _T_EPS:
            tn2 += td2
    return out


# ------------------------------------------------ numpy forms (small maps: no numba at all)
#
# The walk above, batch-vectorised: every array holds one value per segment, and each pass of
# the loop is one step of every walk still going, with the kernel's arithmetic in the
# kernel's order (IEEE operations element by element give the scalar results), so the
# answers are the kernel's bit for bit (``tests/planners/test_numpy_walk.py``). A pass costs
# ~40 numpy calls whatever the batch, so this is for small maps (a walk there is a few dozen
# steps): a fresh process plans the studio without importing numba.


def _first_crossings(u: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``_first_crossing`` of each element."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # IEEE, as the kernel
        up = (np.floor(u) + 1.0 - u) / d
        down = (np.ceil(u) - 1.0 - u) / d
        step = 1.0 / d
    tn = np.where(d > 0.0, up, np.where(d < 0.0, down, np.inf))
    td = np.where(d > 0.0, step, np.where(d < 0.0, -step, np.inf))
    return tn, td


def _occupied_at(occ: BoolArray, i: IntArray, j: IntArray, k: IntArray) -> BoolArray:
    """occ[i, j, k] where the index is in the grid, True (blocked) where it is not."""
    n0, n1, n2 = occ.shape
    inside = (i >= 0) & (j >= 0) & (k >= 0) & (i < n0) & (j < n1) & (k < n2)
    flat = np.where(inside, (i * n1 + j) * n2 + k, 0)
    hit: BoolArray = occ.reshape(-1)[flat]
    return np.asarray(~inside | hit, dtype=np.bool_)


def _pieces_hit(occ: BoolArray, m0: FloatArray, m1: FloatArray, m2: FloatArray) -> BoolArray:
    """``_piece_hits`` of each midpoint."""
    n0, n1, n2 = occ.shape
    r0 = np.floor(m0 + 0.5)
    r1 = np.floor(m1 + 0.5)
    r2 = np.floor(m2 + 0.5)
    p0 = np.abs(m0 - r0) < PLANE_EPS
    p1 = np.abs(m1 - r1) < PLANE_EPS
    p2 = np.abs(m2 - r2) < PLANE_EPS
    on_plane = p0 | p1 | p2
    # off every plane: the voxel the midpoint is in
    f0 = np.floor(m0).astype(np.int64)
    f1 = np.floor(m1).astype(np.int64)
    f2 = np.floor(m2).astype(np.int64)
    hit_off = _occupied_at(occ, f0, f1, f2)
    # on a plane: outside the grid, or every voxel around the point occupied (_inside_solid)
    outside = (
        (m0 < -PLANE_EPS) | (m1 < -PLANE_EPS) | (m2 < -PLANE_EPS)
        | (m0 > n0 + PLANE_EPS) | (m1 > n1 + PLANE_EPS) | (m2 > n2 + PLANE_EPS)
    )
    i0 = np.where(p0, r0.astype(np.int64) - 1, f0)
    j0 = np.where(p1, r1.astype(np.int64) - 1, f1)
    k0 = np.where(p2, r2.astype(np.int64) - 1, f2)
    i1 = i0 + p0
    j1 = j0 + p1
    k1 = k0 + p2
    solid = (i0 >= 0) & (j0 >= 0) & (k0 >= 0) & (i1 < n0) & (j1 < n1) & (k1 < n2)
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                solid &= _occupied_at(occ, i0 + di * p0, j0 + dj * p1, k0 + dk * p2)
    return np.where(on_plane, outside | solid, hit_off)


def walks_hit_numpy(occ: BoolArray, ua: FloatArray, ub: FloatArray) -> BoolArray:
    """``walks_hit`` in numpy: (n, 3) voxel-coordinate endpoints, True where blocked."""
    ua = np.asarray(ua, dtype=np.float64).reshape(-1, 3)
    ub = np.asarray(ub, dtype=np.float64).reshape(-1, 3)
    # canonical order: lexicographically smaller endpoint first
    swap = (ub[:, 0] < ua[:, 0]) | (
        (ub[:, 0] == ua[:, 0])
        & ((ub[:, 1] < ua[:, 1]) | ((ub[:, 1] == ua[:, 1]) & (ub[:, 2] < ua[:, 2])))
    )
    # one 1-D array per axis and per quantity, holding only the walks still going
    a = [np.where(swap, ub[:, ax], ua[:, ax]) for ax in range(3)]
    d = [np.where(swap, ua[:, ax], ub[:, ax]) - a[ax] for ax in range(3)]
    crossings = [_first_crossings(a[ax], d[ax]) for ax in range(3)]
    tn = [first for first, _ in crossings]
    td = [every for _, every in crossings]
    step = [np.where(d[ax] > 0.0, 1, -1) for ax in range(3)]
    idx = [
        np.where(d[ax] >= 0.0, np.floor(a[ax]), np.ceil(a[ax]) - 1.0).astype(np.int64)
        for ax in range(3)
    ]
    still: list[BoolArray] = [d[ax] == 0.0 for ax in range(3)]
    mag: list[FloatArray] = [np.abs(d[ax]) for ax in range(3)]
    off_all = (
        (~still[0] | (np.abs(a[0] - np.floor(a[0] + 0.5)) >= PLANE_EPS))
        & (~still[1] | (np.abs(a[1] - np.floor(a[1] + 0.5)) >= PLANE_EPS))
        & (~still[2] | (np.abs(a[2] - np.floor(a[2] + 0.5)) >= PLANE_EPS))
    )
    rows = np.arange(len(ua))
    out = np.zeros(len(ua), dtype=np.bool_)
    t = np.zeros(len(ua))
    while rows.size:
        t1 = np.minimum(np.minimum(np.minimum(tn[0], tn[1]), tn[2]), 1.0)
        piece = t1 - t > _T_EPS
        h = 0.5 * (t1 - t)
        clear = (h > 2.0 * _T_EPS) & off_all
        for ax in range(3):
            clear &= still[ax] | (mag[ax] * h > _FAST_MARGIN)
        hit = _occupied_at(occ, idx[0], idx[1], idx[2])
        general = piece & ~clear
        if general.any():
            g = np.flatnonzero(general)
            tm = 0.5 * (t[g] + t1[g])
            hit[g] = _pieces_hit(
                occ, a[0][g] + d[0][g] * tm, a[1][g] + d[1][g] * tm, a[2][g] + d[2][g] * tm
            )
        hit &= piece
        out[rows[hit]] = True
        limit = t1 + _T_EPS
        for ax in range(3):
            sub = np.flatnonzero(tn[ax] <= limit)
            while sub.size:
                tn[ax][sub] += td[ax][sub]
                idx[ax][sub] += step[ax][sub]
                sub = sub[tn[ax][sub] <= limit[sub]]
        t = t1
        going = ~hit & (t1 < 1.0)
        if not going.all():
            rows = rows[going]
            t = t[going]
            off_all = off_all[going]
            per_axis: list[list[Any]] = [a, d, tn, td, step, idx, still, mag]
            for arrays in per_axis:
                for ax in range(3):
                    arrays[ax] = arrays[ax][going]
    return out


def last_exits_numpy(occ: BoolArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """``last_exit`` of each row of (n, 3) voxel-coordinate endpoints, in numpy."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    d = b - a
    tn = np.empty_like(d)
    td = np.empty_like(d)
    for ax in range(3):
        tn[:, ax], td[:, ax] = _first_crossings(a[:, ax], d[:, ax])
    out = np.full(len(a), -1.0)
    t = np.zeros(len(a))
    go = np.flatnonzero(t < 1.0)
    while go.size:
        tg = t[go]
        tng = tn[go]
        t1 = np.minimum(np.minimum(np.minimum(tng[:, 0], tng[:, 1]), tng[:, 2]), 1.0)
        piece = t1 - tg > _T_EPS
        tm = 0.5 * (tg + t1)
        m = a[go] + d[go] * tm[:, None]
        hit = piece & _pieces_hit(occ, m[:, 0], m[:, 1], m[:, 2])
        out[go[hit]] = t1[hit]
        t[go] = t1
        limit = t1 + _T_EPS
        for ax in range(3):
            move = tn[go, ax] <= limit
            while move.any():
                sel = go[move]
                tn[sel, ax] += td[sel, ax]
                move = tn[go, ax] <= limit
        go = go[t1 < 1.0]
    return out
