"""Reachable space of the contact planner: where a kinked tether can take the UAV.

A UAV-free voxel is reachable when (1) the UAV can fly there from the start (26-connected
through UAV-free voxels) and (2) the shortest obstacle-free tether from the reel to the voxel
centre (a taut string that may wrap obstacles: the geodesic distance in the free space of the
*original* map) is within the tether length. It is the model behind ``missiond reach``'s
``contact_fraction``; the paper reports 100 % of the free space for its studio.

Distance approximation, and its error
-------------------------------------
* Voxels whose centre the reel sees along a straight segment (the exact voxel walk of
  ``planners.collision``) get the exact Euclidean distance.
* Every other free voxel gets its shortest-path distance in the 26-neighbour graph of free
  voxels, seeded with those exact distances (multi-source from the visible voxels); computed
  exactly by fast sweeping plus a checked repair (``geodesic_sweeps``). Each 26-neighbour
  move joins two free voxel centres and at most touches the edges or corners of others, so
  every distance is the length of a real obstacle-free tether polyline: the estimate is never
  shorter than the true geodesic ``g`` (the model never claims a voxel the tether cannot
  reach).
* It is longer by at most the 26-neighbour metric's worst ratio, 1.1281 (direction
  (0.887, 0.367, 0.282)), on the part of the tether beyond its first wrap, plus about one voxel
  diagonal per wrap where the grid path cannot hug the obstacle edge:
  ``g <= estimate <= |reel - b1| + 1.1281 (g - |reel - b1|) + wraps * |resolution|``, with ``b1``
  the first wrap point. Measured behind a full-height pillar against the exact geodesic
  (``tests/planners/test_contact_reach.py``), hidden voxels at 0.1 m: median +2.1 %, 95th
  percentile +5.9 %, worst +7.3 % (0.7 m on a 10 m room); never below the exact value. For the
  studio (3.3 m room, 8 m tether) the margin is never approached.
All loops are numba (the visibility kernel runs in parallel; the shortest paths use fast
sweeping to an exactly checked fixpoint), with no Python per voxel: grids of 16 M voxels are fine.
A small map (``planners.jit.small_map``) solves the same equations in numpy, a pass over
all voxels at a time, and grows the start's component by dilation: no compiler, no scipy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.grid import BoolArray, FloatArray, IntArray, OccupancyGrid
from planners.jit import kernel, prange, small_map
from planners.raycast import straight_reachable

# the 26-neighbour metric's worst overestimate of a straight distance
NEIGHBOUR_METRIC_RATIO = 1.1281


def _offsets(res: FloatArray, shape: tuple[int, int, int]) -> tuple[IntArray, FloatArray]:
    """Flat offsets (in a grid padded by one voxel) and lengths of the 26 neighbour moves,
    ordered so that for sweep direction index s the first 13 of row s are 'behind'."""
    s2 = shape[2] + 2
    s12 = (shape[1] + 2) * s2
    offs = np.empty((8, 13), dtype=np.int64)
    wts = np.empty((8, 13))
    for s, (sx, sy, sz) in enumerate(_DIRS):
        m = 0
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                for c in (-1, 0, 1):
                    if a == -sx or (a == 0 and (b == -sy or (b == 0 and c == -sz))):
                        offs[s, m] = a * s12 + b * s2 + c
                        wts[s, m] = float(np.linalg.norm(np.asarray((a, b, c)) * res))
                        m += 1
    return offs, wts


_DIRS = [(sx, sy, sz) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)]


@kernel(nogil=True)
def _sweep(
    flat: FloatArray, todo: BoolArray, shape: IntArray, offs: IntArray, wts: FloatArray,
    sx: int, sy: int, sz: int,
) -> bool:
    """One Gauss-Seidel raster sweep in direction (sx, sy, sz) over a grid padded by one
    voxel of inf (no bounds checks): each ``todo`` voxel takes the best of its 13 neighbours
    already visited in this sweep. True when anything changed."""
    n0, n1, n2 = shape[0], shape[1], shape[2]
    s2 = n2 + 2
    s12 = (n1 + 2) * s2
    changed = False
    for ii in range(n0):
        i = 1 + (ii if sx > 0 else n0 - 1 - ii)
        for jj in range(n1):
            j = 1 + (jj if sy > 0 else n1 - 1 - jj)
            base = i * s12 + j * s2
            for kk in range(n2):
                v = base + 1 + (kk if sz > 0 else n2 - 1 - kk)
                if not todo[v]:
                    continue
                best = flat[v]
                for e in range(13):
                    cand = flat[v + offs[e]] + wts[e]
                    if cand < best:
                        best = cand
                if best < flat[v]:
                    flat[v] = best
                    changed = True
    return changed


@kernel(parallel=True)
def _violators(
    flat: FloatArray, todo: BoolArray, shape: IntArray, offs: IntArray, wts: FloatArray
) -> IntArray:
    """Flat indices of ``todo`` voxels a neighbour still improves (Bellman's equations
    violated); ``offs``/``wts`` rows 0 and 7 together hold all 26 moves."""
    n0, n1, n2 = shape[0], shape[1], shape[2]
    s2 = n2 + 2
    s12 = (n1 + 2) * s2
    counts = np.zeros(n0, dtype=np.int64)
    for phase in range(2):
        if phase == 1:
            starts = np.zeros(n0 + 1, dtype=np.int64)
            starts[1:] = np.cumsum(counts)
            out = np.empty(starts[n0], dtype=np.int64)
        for ii in prange(n0):
            i = ii + 1
            m = 0
            for j in range(1, n1 + 1):
                base = i * s12 + j * s2
                for k in range(1, n2 + 1):
                    v = base + k
                    if not todo[v]:
                        continue
                    d = flat[v] - 1e-12
                    bad = False
                    for r in (0, 7):
                        for e in range(13):
                            if flat[v + offs[r, e]] + wts[r, e] < d:
                                bad = True
                    if bad:
                        if phase == 1:
                            out[starts[ii] + m] = v
                        m += 1
            counts[ii] = m
    return out


@kernel(nogil=True)
def _repair(
    flat: FloatArray, todo: BoolArray, offs: IntArray, wts: FloatArray, seeds: IntArray
) -> int:
    """Label-correcting shortest paths (FIFO Bellman-Ford) from the violating voxels until
    no neighbour improves any voxel. Returns the number of voxel updates."""
    size = flat.size
    queued = np.zeros(size, dtype=np.bool_)
    cap = max(1024, 4 * seeds.size)
    queue = np.empty(cap, dtype=np.int64)
    head = 0
    count = 0
    for v in seeds:
        queue[count % cap] = v
        count += 1
        queued[v] = True
    updates = 0
    while head < count:
        v = queue[head % cap]
        head += 1
        queued[v] = False
        best = flat[v]
        for r in (0, 7):
            for e in range(13):
                cand = flat[v + offs[r, e]] + wts[r, e]
                if cand < best:
                    best = cand
        if best < flat[v]:
            flat[v] = best
            updates += 1
        d = flat[v]
        for r in (0, 7):
            for e in range(13):
                u = v + offs[r, e]
                if todo[u] and d + wts[r, e] < flat[u] - 1e-12 and not queued[u]:
                    if count - head == cap:  # full: grow, keeping FIFO order
                        bigger = np.empty(2 * cap, dtype=np.int64)
                        for q in range(head, count):
                            bigger[q - head] = queue[q % cap]
                        count -= head
                        head = 0
                        queue = bigger
                        cap *= 2
                    queue[count % cap] = u
                    count += 1
                    queued[u] = True
    return updates


def geodesic_sweeps(
    dist: FloatArray, todo: BoolArray, res: FloatArray
) -> tuple[FloatArray, int]:
    """Shortest 26-neighbour paths: one cycle of eight Gauss-Seidel raster sweeps over the
    ``todo`` voxels (the others keep their values: seeds, or inf for obstacles), which
    streams through memory and settles nearly every voxel, then a parallel check of Bellman's
    equations and label-correcting repair from the few voxels that violate them. The result
    equals the graph's shortest-path distances exactly (every value is the length of a real
    path, and no neighbour improves any). A priority queue alone visits voxels in wavefront
    order, tens of cache misses per voxel on a 16 M-voxel grid (~4x slower here).
    Returns the distances and the number of voxels the repair updated."""
    shape = np.asarray(dist.shape, dtype=np.int64)
    flat = np.pad(dist, 1, constant_values=np.inf).ravel()
    ftodo = np.pad(todo, 1, constant_values=False).ravel()
    offs, wts = _offsets(res, (int(shape[0]), int(shape[1]), int(shape[2])))
    if small_map(dist.size):
        updates = _relax_numpy(flat, ftodo, offs, wts)
        out = flat.reshape(tuple(int(v) + 2 for v in shape))[1:-1, 1:-1, 1:-1]
        return np.ascontiguousarray(out), updates
    for s, (sx, sy, sz) in enumerate(_DIRS):
        _sweep(flat, ftodo, shape, offs[s], wts[s], sx, sy, sz)
    # parallel even on small maps: measured, its serial form compiles 0.7 s slower
    seeds = _violators(flat, ftodo, shape, offs, wts)
    updates = int(_repair(flat, ftodo, offs, wts, seeds)) if seeds.size else 0
    out = flat.reshape(tuple(int(v) + 2 for v in shape))[1:-1, 1:-1, 1:-1]
    return np.ascontiguousarray(out), updates


def _relax_numpy(flat: FloatArray, todo: BoolArray, offs: IntArray, wts: FloatArray) -> int:
    """Bellman's equations solved in numpy (a small map): every ``todo`` voxel takes the best
    of its 26 neighbours, all at once, until none improves any. The fixed point is the
    graph's shortest-path distances; the kernels reach it within their repair tolerance
    (1e-12 per voxel). Returns the number of voxel updates."""
    cells = np.flatnonzero(todo)
    moves = [(int(offs[r, e]), float(wts[r, e])) for r in (0, 7) for e in range(13)]
    updates = 0
    while cells.size:
        best = flat[cells]
        for off, w in moves:
            np.minimum(best, flat[cells + off] + w, out=best)
        better = best < flat[cells]
        if not better.any():
            break
        flat[cells[better]] = best[better]
        updates += int(better.sum())
    return updates


def _component_numpy(free: BoolArray, start: tuple[int, ...]) -> BoolArray:
    """The 26-connected component of ``free`` holding ``start``, grown a voxel ring at a
    time (a small map; ``ndimage.label``'s component otherwise)."""
    comp = np.zeros(free.shape, dtype=np.bool_)
    comp[start] = True
    while True:
        grown = comp.copy()
        for ax in range(3):  # the 3 x 3 x 3 cube is three 3-voxel lines
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[ax] = slice(None, -1)
            hi[ax] = slice(1, None)
            step = grown.copy()
            step[tuple(lo)] |= grown[tuple(hi)]
            step[tuple(hi)] |= grown[tuple(lo)]
            grown = step
        grown &= free
        if np.array_equal(grown, comp):
            return comp
        comp = grown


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
    todo = np.ascontiguousarray(free & ~visible)
    dist, _ = geodesic_sweeps(dist, todo, obstacles.resolution_m)
    return np.where(dist <= max_tether_length_m, dist, np.inf)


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
    s_idx = obstacles.voxel_of(start)
    if not free_uav[s_idx]:
        return out
    if small_map(free_uav.size):
        component = _component_numpy(free_uav, s_idx)
    else:
        from scipy import ndimage

        labels, _ = ndimage.label(free_uav, structure=np.ones((3, 3, 3), dtype=np.bool_))
        component = labels == labels[s_idx]
    dist = tether_distance_m(obstacles, tether_origin_m, max_tether_length_m)
    return np.asarray(component & (dist <= max_tether_length_m))
