"""Exact segment-vs-grid collision (Amanatides-Woo 1987 voxel traversal) and the paper's
reachable-space reduction by ray casting from the tether reel.

Collision semantics: a segment collides when it passes through the *interior* of an occupied
voxel or leaves the grid. Touching a face, edge or corner is allowed (the tether may rest on an
obstacle surface). The check is symmetric by construction: both endpoint orders walk the same
canonical direction.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from planners.grid import BoolArray, FloatArray, OccupancyGrid

# Interval length in segment parameter below which a traversal step is a mere touch.
_T_EPS = 1e-12
# Voxel-coordinate distance to a boundary plane below which a point lies on the plane.
_PLANE_EPS = 1e-9


@numba.njit(cache=True, nogil=True)
def _walk_hits(
    occ: BoolArray,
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
    n0, n1, n2 = occ.shape
    u = (ua0, ua1, ua2)
    d = (ub0 - ua0, ub1 - ua1, ub2 - ua2)
    t_next = np.empty(3)
    t_delta = np.empty(3)
    for ax in range(3):
        if d[ax] > 0.0:
            nb = np.floor(u[ax]) + 1.0
            t_next[ax] = (nb - u[ax]) / d[ax]
            t_delta[ax] = 1.0 / d[ax]
        elif d[ax] < 0.0:
            nb = np.ceil(u[ax]) - 1.0
            t_next[ax] = (nb - u[ax]) / d[ax]
            t_delta[ax] = -1.0 / d[ax]
        else:
            t_next[ax] = np.inf
            t_delta[ax] = np.inf
    t = 0.0
    while t < 1.0:
        t1 = min(t_next[0], t_next[1], t_next[2], 1.0)
        if t1 - t > _T_EPS:
            tm = 0.5 * (t + t1)
            m0 = ua0 + d[0] * tm
            m1 = ua1 + d[1] * tm
            m2 = ua2 + d[2] * tm
            on_plane = (
                abs(m0 - np.round(m0)) < _PLANE_EPS
                or abs(m1 - np.round(m1)) < _PLANE_EPS
                or abs(m2 - np.round(m2)) < _PLANE_EPS
            )
            if not on_plane:
                i = int(np.floor(m0))
                j = int(np.floor(m1))
                k = int(np.floor(m2))
                if i < 0 or j < 0 or k < 0 or i >= n0 or j >= n1 or k >= n2:
                    return True
                if occ[i, j, k]:
                    return True
            else:
                # on a boundary plane: outside the grid still counts, touching faces does not
                if m0 < -_PLANE_EPS or m1 < -_PLANE_EPS or m2 < -_PLANE_EPS:
                    return True
                if m0 > n0 + _PLANE_EPS or m1 > n1 + _PLANE_EPS or m2 > n2 + _PLANE_EPS:
                    return True
        t = t1
        for ax in range(3):
            while t_next[ax] <= t1 + _T_EPS:
                t_next[ax] += t_delta[ax]
    return False


@numba.njit(cache=True, nogil=True)
def segment_hits_voxels(
    occ: BoolArray, origin: FloatArray, res: FloatArray, a: FloatArray, b: FloatArray
) -> bool:
    """World-metre segment a-b against the grid (see module docstring for semantics)."""
    return _walk_hits(
        occ,
        (a[0] - origin[0]) / res[0], (a[1] - origin[1]) / res[1], (a[2] - origin[2]) / res[2],
        (b[0] - origin[0]) / res[0], (b[1] - origin[1]) / res[1], (b[2] - origin[2]) / res[2],
    )


@numba.njit(cache=True, parallel=True, nogil=True)
def segments_hit_voxels(
    occ: BoolArray, origin: FloatArray, res: FloatArray, a: FloatArray, b: FloatArray
) -> BoolArray:
    """Batch form: ``a`` and ``b`` are (n, 3) world-metre endpoints; True where blocked."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for s in numba.prange(n):
        out[s] = segment_hits_voxels(occ, origin, res, a[s], b[s])
    return out


def segment_is_free(grid: OccupancyGrid, a_m: npt.ArrayLike, b_m: npt.ArrayLike) -> bool:
    """True when the straight segment a-b crosses no occupied voxel interior."""
    a = np.ascontiguousarray(a_m, dtype=np.float64)
    b = np.ascontiguousarray(b_m, dtype=np.float64)
    return not bool(segment_hits_voxels(grid.occupied, grid.origin_m, grid.resolution_m, a, b))


def segments_are_free(
    grid: OccupancyGrid, a_m: npt.ArrayLike, b_m: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """Vectorised ``segment_is_free`` over (n, 3) endpoint arrays."""
    a = np.ascontiguousarray(np.atleast_2d(a_m), dtype=np.float64)
    b = np.ascontiguousarray(np.atleast_2d(b_m), dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    a = np.ascontiguousarray(a)
    b = np.ascontiguousarray(b)
    return ~segments_hit_voxels(grid.occupied, grid.origin_m, grid.resolution_m, a, b)


@numba.njit(cache=True, parallel=True, nogil=True)
def _reachable_kernel(
    occ: BoolArray,
    uav_free: BoolArray,
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    max_length_m: float,
) -> BoolArray:
    n0, n1, n2 = occ.shape
    out = np.zeros((n0, n1, n2), dtype=np.bool_)
    ur0 = (reel[0] - origin[0]) / res[0]
    ur1 = (reel[1] - origin[1]) / res[1]
    ur2 = (reel[2] - origin[2]) / res[2]
    max2 = max_length_m * max_length_m
    for i in numba.prange(n0):
        for j in range(n1):
            for k in range(n2):
                if not uav_free[i, j, k]:
                    continue
                dx = (i + 0.5) * res[0] + origin[0] - reel[0]
                dy = (j + 0.5) * res[1] + origin[1] - reel[1]
                dz = (k + 0.5) * res[2] + origin[2] - reel[2]
                if dx * dx + dy * dy + dz * dz > max2:
                    continue
                if not _walk_hits(occ, ur0, ur1, ur2, i + 0.5, j + 0.5, k + 0.5):
                    out[i, j, k] = True
    return out


def straight_reachable(
    obstacles: OccupancyGrid,
    uav_free: BoolArray,
    tether_origin_m: npt.ArrayLike,
    max_tether_length_m: float,
) -> BoolArray:
    """The paper's reduced reachable space: UAV-free voxels whose centre the reel sees along a
    straight tether (no obstacle interior crossed) within the tether length."""
    reel = np.ascontiguousarray(tether_origin_m, dtype=np.float64)
    return _reachable_kernel(
        obstacles.occupied,
        np.ascontiguousarray(uav_free),
        obstacles.origin_m,
        obstacles.resolution_m,
        reel,
        float(max_tether_length_m),
    )
