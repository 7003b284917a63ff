"""Reachable space of the contact planner: where a kinked tether can take the UAV.

A UAV-free voxel is reachable when (1) the UAV can fly there from the start (26-connected
through UAV-free voxels) and (2) the shortest obstacle-free tether from the reel to the voxel
centre (a taut string that may wrap obstacles: the geodesic distance in the free space of the
*original* map) is within the tether length. It is the model behind ``missiond reach``'s
``contact_fraction``; the paper reports 100 % of the free space for its studio.

Distance approximation, and its error
-------------------------------------
* Voxels whose centre the reel sees along a straight segment (the exact voxel walk of
  ``planners.raycast``) get the exact Euclidean distance.
* Every other free voxel gets a 26-neighbour Dijkstra distance through free voxels, seeded with
  those exact distances (multi-source from the visible voxels). Each 26-neighbour move joins two
  free voxel centres and at most touches the edges or corners of others, so every distance is
  the length of a real obstacle-free tether polyline: the estimate is never shorter than the
  true geodesic ``g`` (the model never claims a voxel the tether cannot reach).
* It is longer by at most the 26-neighbour metric's worst ratio, 1.1281 (direction
  (0.887, 0.367, 0.282)), on the part of the tether beyond its first wrap, plus about one voxel
  diagonal per wrap where the grid path cannot hug the obstacle edge:
  ``g <= estimate <= |reel - b1| + 1.1281 (g - |reel - b1|) + wraps * |resolution|``, with ``b1``
  the first wrap point. For the studio (3.3 m room, 8 m tether) the margin is never approached.
All loops are numba (the visibility kernel runs in parallel; Dijkstra is a binary heap over
flat indices), with no Python per voxel: grids of 16 M voxels are fine.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from scipy import ndimage

from planners.grid import BoolArray, FloatArray, IntArray, OccupancyGrid
from planners.raycast import straight_reachable

# the 26-neighbour metric's worst overestimate of a straight distance
NEIGHBOUR_METRIC_RATIO = 1.1281


@numba.njit(cache=True, nogil=True)
def _heap_push(
    keys: FloatArray, vals: IntArray, size: int, key: float, val: int
) -> int:
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        vals[parent], vals[i] = vals[i], vals[parent]
        i = parent
    return size + 1


@numba.njit(cache=True, nogil=True)
def _heap_pop(keys: FloatArray, vals: IntArray, size: int) -> int:
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        vals[child], vals[i] = vals[i], vals[child]
        i = child
    return size


@numba.njit(cache=True, nogil=True)
def geodesic_from_seeds(
    free: BoolArray, dist: FloatArray, res: FloatArray, max_length_m: float
) -> FloatArray:
    """26-neighbour Dijkstra through ``free`` voxels from every voxel with a finite ``dist``
    (updated in place and returned); nodes beyond ``max_length_m`` are not expanded."""
    n0, n1, n2 = free.shape
    s12 = n1 * n2
    flat = dist.ravel()
    ffree = free.ravel()
    offs = np.empty((26, 3), dtype=np.int64)
    wts = np.empty(26)
    m = 0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            for dk in range(-1, 2):
                if di == 0 and dj == 0 and dk == 0:
                    continue
                offs[m, 0] = di
                offs[m, 1] = dj
                offs[m, 2] = dk
                wts[m] = np.sqrt((di * res[0]) ** 2 + (dj * res[1]) ** 2 + (dk * res[2]) ** 2)
                m += 1
    # seeds: finite voxels next to a free voxel that is still unreached
    cap = 1024
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    size = 0
    for v in range(flat.size):
        d = flat[v]
        if not np.isfinite(d) or d > max_length_m:
            continue
        i = v // s12
        j = (v // n2) % n1
        k = v % n2
        border = False
        for e in range(26):
            a = i + offs[e, 0]
            b = j + offs[e, 1]
            c = k + offs[e, 2]
            if a < 0 or b < 0 or c < 0 or a >= n0 or b >= n1 or c >= n2:
                continue
            u = a * s12 + b * n2 + c
            if ffree[u] and not np.isfinite(flat[u]):
                border = True
                break
        if border:
            if size == cap:
                cap *= 2
                keys = np.concatenate((keys, np.empty(cap - keys.size)))
                vals = np.concatenate((vals, np.empty(cap - vals.size, dtype=np.int64)))
            size = _heap_push(keys, vals, size, d, v)
    while size > 0:
        d = keys[0]
        v = vals[0]
        size = _heap_pop(keys, vals, size)
        if d > flat[v]:
            continue  # stale entry
        i = v // s12
        j = (v // n2) % n1
        k = v % n2
        for e in range(26):
            a = i + offs[e, 0]
            b = j + offs[e, 1]
            c = k + offs[e, 2]
            if a < 0 or b < 0 or c < 0 or a >= n0 or b >= n1 or c >= n2:
                continue
            u = a * s12 + b * n2 + c
            if not ffree[u]:
                continue
            nd = d + wts[e]
            if nd < flat[u] and nd <= max_length_m:
                flat[u] = nd
                if size == cap:
                    cap *= 2
                    keys = np.concatenate((keys, np.empty(cap - keys.size)))
                    vals = np.concatenate((vals, np.empty(cap - vals.size, dtype=np.int64)))
                size = _heap_push(keys, vals, size, nd, u)
    return dist


def tether_distance_m(
    obstacles: OccupancyGrid, tether_origin_m: Sequence[float], max_tether_length_m: float
) -> FloatArray:
    """Estimated shortest obstacle-free tether length (m) from the reel to every voxel centre;
    inf for occupied voxels and beyond ``max_tether_length_m`` (module docstring: error)."""
    occ = obstacles.occupied
    free = np.ascontiguousarray(~occ)
    reel = np.asarray(tether_origin_m, dtype=np.float64)
    visible = straight_reachable(obstacles, free, reel, max_tether_length_m)
    centres = [
        obstacles.origin_m[ax] + (np.arange(obstacles.shape[ax]) + 0.5) * obstacles.resolution_m[ax]
        - reel[ax]
        for ax in range(3)
    ]
    euclid = np.sqrt(
        centres[0][:, None, None] ** 2 + centres[1][None, :, None] ** 2
        + centres[2][None, None, :] ** 2
    )
    dist = np.where(visible, euclid, np.inf)
    return geodesic_from_seeds(free, dist, obstacles.resolution_m, float(max_tether_length_m))


def contact_reachable(
    obstacles: OccupancyGrid,
    uav_free: BoolArray,
    tether_origin_m: Sequence[float],
    max_tether_length_m: float,
    start_m: Sequence[float],
) -> BoolArray:
    """UAV-free voxels connected to the start voxel (26-connectivity through ``uav_free``)
    whose shortest obstacle-free tether distance from the reel is within the tether length.

    ``uav_free`` is the complement of the inflated map (same shape as ``obstacles``). A start
    outside the map or not UAV-free reaches nothing.
    """
    free_uav = np.asarray(uav_free, dtype=np.bool_)
    out = np.zeros(obstacles.shape, dtype=np.bool_)
    start = np.asarray(start_m, dtype=np.float64)
    if not bool(obstacles.contains(start)):
        return out
    s_idx = tuple(int(v) for v in np.minimum(obstacles.world_to_voxel(start),
                                             np.asarray(obstacles.shape) - 1))
    if not free_uav[s_idx]:
        return out
    labels, _ = ndimage.label(free_uav, structure=np.ones((3, 3, 3), dtype=np.bool_))
    component = labels == labels[s_idx]
    dist = tether_distance_m(obstacles, tether_origin_m, max_tether_length_m)
    return np.asarray(component & (dist <= max_tether_length_m))
