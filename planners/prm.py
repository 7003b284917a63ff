"""Probabilistic roadmap (Kavraki et al. 1996) over a voxel configuration space.

One object per question, as in OMPL: a ``MotionValidator`` answers "is this state / this
straight motion valid?" in batches (so Python never runs per voxel or per edge), the roadmap
is built once and queried many times, and shortcut smoothing keeps every segment valid.
Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numba
import numpy as np
import numpy.typing as npt
from scipy import ndimage, sparse
from scipy.spatial import cKDTree

from planners.grid import FloatArray, IntArray, OccupancyGrid
from planners.raycast import (
    _walk_hits,
    segments_hit,
)

StopFlag = Callable[[], bool]


class MotionValidator(Protocol):
    """Batch validity of states and straight motions in world metres."""

    def states_valid(self, points_m: FloatArray) -> npt.NDArray[np.bool_]: ...

    def motions_valid(self, a_m: FloatArray, b_m: FloatArray) -> npt.NDArray[np.bool_]: ...

    def roadmap_motions_valid(
        self, nodes_m: FloatArray, neighbours: IntArray
    ) -> npt.NDArray[np.bool_]:
        """(n, k): is the motion from node i to node ``neighbours[i, q]`` valid (False where
        the index is -1)? A roadmap's candidate edges in one batch, without (m, 3) copies of
        their endpoints."""
        ...


@dataclass(frozen=True, slots=True)
class GridMotionValidator:
    """States are valid in free voxels of ``cspace``; motions when the exact voxel walk crosses
    no occupied voxel interior of ``cspace``. Optionally every state along a motion must also
    see ``fan_origin_m`` through ``fan_obstacles`` (the straight-tether sweep of the ray-casting
    planner), checked with a fan of exact rays spaced ``fan_step_m`` apart.

    A short motion whose voxel bounding box is free, or a motion covered by a chain of
    clearance balls (lower bounds on the distance to the nearest occupied voxel, from a
    distance transform of a coarsened ``cspace`` made on first use), is free without a walk;
    the answer is the walk's either way. With ``clearance_shortcut=False`` no clearance map
    is made (it costs ~95 ms on a 16 M-voxel map, more than one contact plan's whole roadmap
    there): motions are walked (a roadmap's after the box test)."""

    cspace: OccupancyGrid
    fan_obstacles: OccupancyGrid | None = None
    fan_origin_m: FloatArray | None = None
    fan_step_m: float = 0.0
    clearance_shortcut: bool = True
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def clearance(self) -> tuple[FloatArray, FloatArray]:
        """(clearance per coarse cell in metres, coarse cell size in metres), cached."""
        if "clear" not in self._cache:
            self._cache["clear"] = clearance_map(self.cspace)
        out: tuple[FloatArray, FloatArray] = self._cache["clear"]
        return out

    def states_valid(self, points_m: FloatArray) -> npt.NDArray[np.bool_]:
        p = np.ascontiguousarray(np.atleast_2d(points_m), dtype=np.float64)
        g = self.cspace
        ok = _states_free(g.occupied, g.origin_m, g.resolution_m, g.max_m, p)
        if self.fan_obstacles is not None and self.fan_origin_m is not None and ok.any():
            fo = self.fan_obstacles
            reel = np.broadcast_to(self.fan_origin_m, p.shape).copy()
            blocked = segments_hit(
                fo.occupied, fo.origin_m, fo.resolution_m, np.ascontiguousarray(reel),
                np.ascontiguousarray(p),
            )
            ok &= ~blocked
        return np.asarray(ok)

    def _shortcut_map(self) -> tuple[FloatArray, FloatArray]:
        """(clearance map, its cells per metre) for ``_motion_hits``: without the shortcut a
        single cell of clearance 0, so every ball test fails."""
        if self.clearance_shortcut:
            clear, cell_m = self.clearance()
            return clear, 1.0 / cell_m
        g = self.cspace
        return np.zeros((1, 1, 1)), 1.0 / (g.max_m - g.origin_m)

    def motions_valid(self, a_m: FloatArray, b_m: FloatArray) -> npt.NDArray[np.bool_]:
        a = np.ascontiguousarray(np.atleast_2d(a_m), dtype=np.float64)
        b = np.ascontiguousarray(np.atleast_2d(b_m), dtype=np.float64)
        g = self.cspace
        if self.clearance_shortcut:
            clear, cells_per_m = self._shortcut_map()
            ok = ~_motions_hit(g.occupied, g.origin_m, g.resolution_m, clear, cells_per_m,
                               g.max_m, a, b)
        else:  # the plain walk (one thread for the small batches that come here)
            ok = ~segments_hit(g.occupied, g.origin_m, g.resolution_m, a, b)
        if self.fan_obstacles is not None and self.fan_origin_m is not None and ok.any():
            ok &= self._fan_clear(a, b)
        return np.asarray(ok)

    def roadmap_motions_valid(
        self, nodes_m: FloatArray, neighbours: IntArray
    ) -> npt.NDArray[np.bool_]:
        nodes = np.ascontiguousarray(nodes_m, dtype=np.float64)
        g = self.cspace
        clear, cells_per_m = self._shortcut_map()
        order = _spatial_order(nodes)
        parallel = neighbours.size >= PARALLEL_MIN_MOTIONS and numba.get_num_threads() > 1
        hit = np.ones(neighbours.shape, dtype=np.bool_)
        args = (g.occupied, g.origin_m, g.resolution_m, clear, cells_per_m, g.max_m, nodes,
                np.ascontiguousarray(neighbours, dtype=np.int64), order, hit)
        if parallel:
            _roadmap_runs_parallel(*args, numba.get_num_threads())
        else:
            _roadmap_runs(*args, 0, 1)
        valid = ~hit
        if self.fan_obstacles is not None and self.fan_origin_m is not None and valid.any():
            rows, slots = np.nonzero(valid)
            a = np.ascontiguousarray(nodes[rows])
            b = np.ascontiguousarray(nodes[neighbours[rows, slots]])
            valid[rows, slots] = self._fan_clear(a, b)
        return valid

    def _fan_clear(self, a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
        assert self.fan_obstacles is not None and self.fan_origin_m is not None
        fo = self.fan_obstacles
        step = self.fan_step_m if self.fan_step_m > 0 else float(np.min(fo.resolution_m)) / 2
        reel = np.ascontiguousarray(self.fan_origin_m, dtype=np.float64)
        return ~_fan_blocked(fo.occupied, fo.origin_m, fo.resolution_m, reel, a, b, step)


@numba.njit(cache=True, nogil=True)
def _states_free(
    occ: npt.NDArray[np.bool_], origin: FloatArray, res: FloatArray, top: FloatArray,
    p: FloatArray,
) -> npt.NDArray[np.bool_]:
    """True where a point lies inside the closed bounds [origin, top] in a free voxel (a
    point on an upper bound belongs to the last voxel), as ``OccupancyGrid.contains`` and
    ``world_to_voxel`` say."""
    out = np.zeros(p.shape[0], dtype=np.bool_)
    for s in range(p.shape[0]):
        inside = True
        for ax in range(3):
            if not (origin[ax] <= p[s, ax] <= top[ax]):
                inside = False
        if inside:
            i = min(int(np.floor((p[s, 0] - origin[0]) / res[0])), occ.shape[0] - 1)
            j = min(int(np.floor((p[s, 1] - origin[1]) / res[1])), occ.shape[1] - 1)
            k = min(int(np.floor((p[s, 2] - origin[2]) / res[2])), occ.shape[2] - 1)
            out[s] = not occ[max(i, 0), max(j, 0), max(k, 0)]
    return out


# The coarse clearance map has at most about this many cells (its distance transform is made
# once per validator: ~10 ms at this size).
CLEARANCE_MAX_CELLS = 300_000


def clearance_map(grid: OccupancyGrid) -> tuple[FloatArray, FloatArray]:
    """Lower bounds on the distance (m) from any point of a coarse cell to the nearest
    occupied voxel, and the coarse cell size (m). Cells are blocks of b x b x b voxels, b the
    smallest that keeps the map under ``CLEARANCE_MAX_CELLS`` cells; a point in cell c is at
    least EDT(c) - (cell diagonal) from any occupied voxel, EDT(c) being the distance from
    c's centre to the nearest occupied cell's centre."""
    occ = grid.occupied
    b = max(1, int(np.ceil((occ.size / CLEARANCE_MAX_CELLS) ** (1.0 / 3.0))))
    shape = tuple(-(-int(n) // b) for n in occ.shape)
    padded = np.zeros(tuple(n * b for n in shape), dtype=np.bool_)
    padded[: occ.shape[0], : occ.shape[1], : occ.shape[2]] = occ
    coarse = padded.reshape(shape[0], b, shape[1], b, shape[2], b).any(axis=(1, 3, 5))
    cell_m = np.asarray(grid.resolution_m, dtype=np.float64) * b
    if not coarse.any():
        return np.full(shape, np.inf), cell_m
    edt = ndimage.distance_transform_edt(~coarse, sampling=cell_m)
    diag = float(np.sqrt(np.sum(cell_m * cell_m)))
    clear = np.asarray(edt, dtype=np.float64) - diag * (1.0 + 1e-6)
    return np.ascontiguousarray(clear), cell_m


@numba.njit(cache=True, nogil=True, inline="always")
def _clearance_at(
    clear: FloatArray, cells_per_m: FloatArray, origin: FloatArray, top: FloatArray,
    p0: float, p1: float, p2: float,
) -> float:
    """Clearance (m) at a point; 0 outside the grid (so the caller walks). A point within
    round-off of a cell boundary may be given the neighbour's value: the bounds keep a
    margin (``clearance_map``) far above that."""
    if not (origin[0] <= p0 <= top[0] and origin[1] <= p1 <= top[1]
            and origin[2] <= p2 <= top[2]):
        return 0.0
    i = min(int((p0 - origin[0]) * cells_per_m[0]), clear.shape[0] - 1)
    j = min(int((p1 - origin[1]) * cells_per_m[1]), clear.shape[1] - 1)
    k = min(int((p2 - origin[2]) * cells_per_m[2]), clear.shape[2] - 1)
    return clear[i, j, k]


# A motion whose voxel bounding box holds at most this many voxels, all free, is free
# without a walk (measured: 27 beats 8 and 64 on the bench scenes; a PRM motion there spans
# 1-12 voxels).
SHORT_MOTION_BOX_VOXELS = 27


@numba.njit(cache=True, nogil=True)
def _motion_hits(
    occ: npt.NDArray[np.bool_],
    origin: FloatArray,
    res: FloatArray,
    clear: FloatArray,
    cells_per_m: FloatArray,
    top: FloatArray,
    a0: float, a1: float, a2: float,
    b0: float, b1: float, b2: float,
) -> bool:
    """One segment of ``_motions_hit`` (scalars: an array view per motion costs a reference
    count that two threads fight over). With both ends in the grid, a motion covered by the
    clearance balls around a and b is free; so is a short motion whose voxel bounding box is
    free (every voxel interior it enters is in that box); then sphere tracing from a, then
    the walk."""
    d0 = b0 - a0
    d1 = b1 - a1
    d2 = b2 - a2
    length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    # the balls below prove a motion clear of occupied voxels; leaving the grid is a hit too
    both_inside = (origin[0] <= b0 <= top[0] and origin[1] <= b1 <= top[1]
                   and origin[2] <= b2 <= top[2] and origin[0] <= a0 <= top[0]
                   and origin[1] <= a1 <= top[1] and origin[2] <= a2 <= top[2])
    c = 0.0
    c_b = 0.0
    if both_inside:
        c = _clearance_at(clear, cells_per_m, origin, top, a0, a1, a2)
        if c > length:
            return False
        # the obstacle-free balls around a and b together cover the motion
        c_b = _clearance_at(clear, cells_per_m, origin, top, b0, b1, b2)
        if max(c, 0.0) + max(c_b, 0.0) > length:
            return False
    ua0 = (a0 - origin[0]) / res[0]
    ua1 = (a1 - origin[1]) / res[1]
    ua2 = (a2 - origin[2]) / res[2]
    ub0 = (b0 - origin[0]) / res[0]
    ub1 = (b1 - origin[1]) / res[1]
    ub2 = (b2 - origin[2]) / res[2]
    i0 = int(np.floor(min(ua0, ub0)))
    j0 = int(np.floor(min(ua1, ub1)))
    k0 = int(np.floor(min(ua2, ub2)))
    i1 = int(np.floor(max(ua0, ub0)))
    j1 = int(np.floor(max(ua1, ub1)))
    k1 = int(np.floor(max(ua2, ub2)))
    box_voxels = (i1 - i0 + 1) * (j1 - j0 + 1) * (k1 - k0 + 1)
    if (i0 >= 0 and j0 >= 0 and k0 >= 0 and i1 < occ.shape[0] and j1 < occ.shape[1]
            and k1 < occ.shape[2] and box_voxels <= SHORT_MOTION_BOX_VOXELS):
        free = True
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    free = free and not occ[i, j, k]
        if free:
            return False
    min_step = 0.5 * min(res[0], min(res[1], res[2]))
    if c >= min_step and c_b > 0.0:
        t = c  # distance travelled from a
        for _ in range(63):
            f = t / length
            c = _clearance_at(clear, cells_per_m, origin, top,
                              a0 + d0 * f, a1 + d1 * f, a2 + d2 * f)
            if c > length - t:
                return False
            if c < min_step:
                break
            t += c
    return _walk_hits(occ, ua0, ua1, ua2, ub0, ub1, ub2)


@numba.njit(cache=True, nogil=True)
def _motions_hit(
    occ: npt.NDArray[np.bool_],
    origin: FloatArray,
    res: FloatArray,
    clear: FloatArray,
    cells_per_m: FloatArray,
    top: FloatArray,
    a: FloatArray,
    b: FloatArray,
) -> npt.NDArray[np.bool_]:
    """True where the straight motion a[s]-b[s] is blocked: ``segments_hit_voxels``'s answer,
    with ``_motion_hits``'s shortcuts first. Serial: these batches are a query's connections
    and shortcut attempts (a roadmap's motions go through ``_roadmap_runs``)."""
    n = a.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for s in range(n):
        out[s] = _motion_hits(occ, origin, res, clear, cells_per_m, top,
                              a[s, 0], a[s, 1], a[s, 2], b[s, 0], b[s, 1], b[s, 2])
    return out


@numba.njit(cache=True, nogil=True)
def _roadmap_runs(
    occ: npt.NDArray[np.bool_], origin: FloatArray, res: FloatArray, clear: FloatArray,
    cells_per_m: FloatArray, top: FloatArray, nodes: FloatArray, neighbours: IntArray,
    order: IntArray, hit: npt.NDArray[np.bool_], first_run: int, every: int,
) -> None:
    """Fill ``hit[i, q]`` (is the motion node i -> node neighbours[i, q] blocked?) for the
    nodes of runs first_run, first_run + every, ... of ``ROADMAP_CHUNK`` consecutive nodes
    of ``order`` (space-filling: consecutive walks read nearby voxels); each motion as in
    ``_motions_hit``. Entries with index -1 are left as they are."""
    n, k = neighbours.shape
    runs = (n + ROADMAP_CHUNK - 1) // ROADMAP_CHUNK
    for run in range(first_run, runs, every):
        for p in range(run * ROADMAP_CHUNK, min((run + 1) * ROADMAP_CHUNK, n)):
            i = order[p]
            for q in range(k):
                j = neighbours[i, q]
                if j >= 0:
                    hit[i, q] = _motion_hits(occ, origin, res, clear, cells_per_m, top,
                                             nodes[i, 0], nodes[i, 1], nodes[i, 2],
                                             nodes[j, 0], nodes[j, 1], nodes[j, 2])


@numba.njit(cache=True, nogil=True, parallel=True)
def _roadmap_runs_parallel(
    occ: npt.NDArray[np.bool_], origin: FloatArray, res: FloatArray, clear: FloatArray,
    cells_per_m: FloatArray, top: FloatArray, nodes: FloatArray, neighbours: IntArray,
    order: IntArray, hit: npt.NDArray[np.bool_], threads: int,
) -> None:
    """``_roadmap_runs`` over every run, the runs dealt out to threads in turn (clutter is
    not spread evenly, so halves of the map would not balance)."""
    for t in numba.prange(threads):
        _roadmap_runs(occ, origin, res, clear, cells_per_m, top, nodes, neighbours, order, hit,
                      t, threads)


# Nodes a thread takes at a time in ``_roadmap_runs_parallel``: enough for the walks to stay
# in nearby voxels, few enough to balance threads on uneven clutter.
ROADMAP_CHUNK = 64

# From this many roadmap motions the batch is checked on every thread: on an idle 2-core
# machine two threads check 20k-100k roadmap motions 1.7-2.4x faster than one. Under heavy
# load from other processes a parallel region can cost more than it saves (measured 1.5-2.5x
# slower earlier), so small roadmaps stay on one thread.
PARALLEL_MIN_MOTIONS = 4096


@numba.njit(cache=True, nogil=True)
def _fan_blocked(
    occ: npt.NDArray[np.bool_],
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    a: FloatArray,
    b: FloatArray,
    step_m: float,
) -> npt.NDArray[np.bool_]:
    """True where some point of motion a-b (both ends included, at most ``step_m`` apart)
    is hidden from the reel (exact walk reel -> point)."""
    n = a.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    ur0 = (reel[0] - origin[0]) / res[0]
    ur1 = (reel[1] - origin[1]) / res[1]
    ur2 = (reel[2] - origin[2]) / res[2]
    for s in range(n):  # serial: batches are small and the plan path starts no threads
        d0 = b[s, 0] - a[s, 0]
        d1 = b[s, 1] - a[s, 1]
        d2 = b[s, 2] - a[s, 2]
        count = max(int(np.ceil(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / step_m)), 1)
        for q in range(count + 1):
            f = q / count
            u0 = (a[s, 0] + d0 * f - origin[0]) / res[0]
            u1 = (a[s, 1] + d1 * f - origin[1]) / res[1]
            u2 = (a[s, 2] + d2 * f - origin[2]) / res[2]
            if _walk_hits(occ, ur0, ur1, ur2, u0, u1, u2):
                out[s] = True
                break
    return out


@dataclass(frozen=True, slots=True)
class Roadmap:
    """Nodes (n, 3) in world metres and an undirected weighted graph over them."""

    nodes_m: FloatArray
    edges: IntArray  # (m, 2), i < j
    graph: sparse.csr_matrix
    component: IntArray  # connected-component label per node
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def nearest_tree(self) -> cKDTree:
        """A k-d tree over the nodes, made on the first query and kept (a multi-leg plan
        queries one roadmap once per leg)."""
        if "tree" not in self._cache:
            self._cache["tree"] = cKDTree(self.nodes_m)
        out: cKDTree = self._cache["tree"]
        return out

    def adjacency(self) -> tuple[IntArray, IntArray, FloatArray]:
        """Both directions of every edge as CSR (indptr, indices, weights), made on the
        first query and kept."""
        if "adjacency" not in self._cache:
            g = self.graph.tocsr()
            self._cache["adjacency"] = _symmetric_csr(
                len(self.nodes_m), g.indptr.astype(np.int64), g.indices.astype(np.int64),
                g.data.astype(np.float64))
        out: tuple[IntArray, IntArray, FloatArray] = self._cache["adjacency"]
        return out


@numba.njit(cache=True, nogil=True)
def _symmetric_csr(
    n: int, indptr: IntArray, indices: IntArray, data: FloatArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """CSR of a graph stored one direction per edge, with every edge in both directions."""
    degree = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            degree[i + 1] += 1
            degree[indices[e] + 1] += 1
    for i in range(n):
        degree[i + 1] += degree[i]
    fill = degree[:-1].copy()
    out_idx = np.empty(degree[n], dtype=np.int64)
    out_w = np.empty(degree[n])
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            out_idx[fill[i]] = j
            out_w[fill[i]] = data[e]
            fill[i] += 1
            out_idx[fill[j]] = i
            out_w[fill[j]] = data[e]
            fill[j] += 1
    return degree, out_idx, out_w


@numba.njit(cache=True, nogil=True, inline="always")
def _heap_swap(heap: IntArray, pos: IntArray, a: int, b: int) -> None:
    va = heap[a]
    vb = heap[b]
    heap[a] = vb
    heap[b] = va
    pos[vb] = a
    pos[va] = b


@numba.njit(cache=True, nogil=True)
def _dijkstra_to_goal(
    indptr: IntArray, indices: IntArray, weights: FloatArray,
    start_nodes: IntArray, start_d: FloatArray, goal_d: FloatArray,
) -> tuple[float, int, IntArray]:
    """Shortest path from a start joined to ``start_nodes`` (at ``start_d``) to a goal joined
    to every node v with a finite ``goal_d[v]``: (length, last roadmap node, predecessors;
    -1 marks a node reached from the start). Stops once no shorter path can exist. An
    indexed binary heap (memory O(n)); compiled without the GIL, so a daemon's control loop
    keeps running while a large roadmap is searched."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    heap = np.empty(n, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)  # -1 never queued, -2 settled
    size = 0
    best = np.inf
    best_v = -1
    for s in range(start_nodes.shape[0]):
        v = start_nodes[s]
        if start_d[s] >= dist[v]:
            continue
        dist[v] = start_d[s]
        if pos[v] == -1:
            heap[size] = v
            pos[v] = size
            size += 1
        i = pos[v]
        while i > 0 and dist[heap[(i - 1) // 2]] > dist[heap[i]]:
            _heap_swap(heap, pos, i, (i - 1) // 2)
            i = (i - 1) // 2
    while size > 0:
        u = heap[0]
        du = dist[u]
        if du >= best:
            break
        size -= 1
        pos[u] = -2
        if size > 0:
            heap[0] = heap[size]
            pos[heap[0]] = 0
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and dist[heap[c + 1]] < dist[heap[c]]:
                    c += 1
                if dist[heap[c]] >= dist[heap[i]]:
                    break
                _heap_swap(heap, pos, i, c)
                i = c
        if du + goal_d[u] < best:
            best = du + goal_d[u]
            best_v = u
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = du + weights[e]
            if pos[v] == -2 or nd >= dist[v]:
                continue
            dist[v] = nd
            pred[v] = u
            if pos[v] == -1:
                heap[size] = v
                pos[v] = size
                size += 1
            i = pos[v]
            while i > 0 and dist[heap[(i - 1) // 2]] > dist[heap[i]]:
                _heap_swap(heap, pos, i, (i - 1) // 2)
                i = (i - 1) // 2
    return best, best_v, pred


@numba.njit(cache=True, nogil=True, inline="always")
def _gap(dc: int, offset: float, width: float) -> float:
    """Distance along one axis from a point (``offset`` into its cell) to the cell ``dc``
    cells away."""
    if dc > 0:
        return (dc - 1) * width + (width - offset)
    if dc < 0:
        return (-dc - 1) * width + offset
    return 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _insert(
    bd: FloatArray, bj: IntArray, row: int, have: int, k: int, d: float, j: int
) -> int:
    """Insert (d, j) into row ``row`` of the ascending best-k lists; returns the new count."""
    if have == k and d >= bd[row, k - 1]:
        return have
    q = have if have < k else k - 1
    while q > 0 and bd[row, q - 1] > d:
        bd[row, q] = bd[row, q - 1]
        bj[row, q] = bj[row, q - 1]
        q -= 1
    bd[row, q] = d
    bj[row, q] = j
    return have + 1 if have < k else have


@numba.njit(cache=True, nogil=True)
def _knn_buckets(
    nodes: FloatArray, count: int, per_cell: float
) -> tuple[FloatArray, FloatArray, IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """Uniform-grid buckets of about ``per_cell`` of the first ``count`` nodes: per node its
    cell, per cell its nodes (ascending index) as a CSR ``start`` / ``items``, and their
    coordinates ``xyz`` in that order (a cell's nodes are read from consecutive memory)."""
    lo = np.empty(3)
    hi = np.empty(3)
    for ax in range(3):
        lo[ax] = nodes[:count, ax].min()
        hi[ax] = nodes[:count, ax].max()
    ext = np.maximum(hi - lo, 1e-9)
    side = (ext[0] * ext[1] * ext[2] / max(count / per_cell, 1.0)) ** (1.0 / 3.0)
    g = np.empty(3, dtype=np.int64)
    for ax in range(3):
        g[ax] = max(1, min(int(ext[ax] / side), 1 << 10))
    cell_w = ext / g
    cell = np.empty((count, 3), dtype=np.int64)
    cid = np.empty(count, dtype=np.int64)
    for i in range(count):
        for ax in range(3):
            c = int((nodes[i, ax] - lo[ax]) / cell_w[ax])
            cell[i, ax] = min(max(c, 0), g[ax] - 1)
        cid[i] = (cell[i, 0] * g[1] + cell[i, 1]) * g[2] + cell[i, 2]
    n_cells = g[0] * g[1] * g[2]
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(count):
        start[cid[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(count, dtype=np.int64)
    for i in range(count):  # in index order, so each cell lists its nodes ascending
        items[fill[cid[i]]] = i
        fill[cid[i]] += 1
    xyz = np.empty((count, 3))
    for m in range(count):
        xyz[m, 0] = nodes[items[m], 0]
        xyz[m, 1] = nodes[items[m], 1]
        xyz[m, 2] = nodes[items[m], 2]
    return lo, cell_w, g, cell, start, items, xyz


@numba.njit(cache=True, nogil=True)
def _earlier_node(
    i: int, nodes: FloatArray, k: int,
    lo: FloatArray, cell_w: FloatArray, g: IntArray, cell: IntArray, start: IntArray,
    items: IntArray, xyz: FloatArray, early: IntArray, early_d: FloatArray,
) -> None:
    """Row i of ``_knn_earlier`` from buckets holding node i: ring by ring around i's cell,
    skipping cells farther than the current k-th distance and, in each cell, the nodes from
    i on (a cell lists its nodes ascending), until no cell outside the ring can be nearer."""
    k_early = min(k, i)
    have = 0
    px = nodes[i, 0]
    py = nodes[i, 1]
    pz = nodes[i, 2]
    cx = cell[i, 0]
    cy = cell[i, 1]
    cz = cell[i, 2]
    ox = px - (lo[0] + cx * cell_w[0])
    oy = py - (lo[1] + cy * cell_w[1])
    oz = pz - (lo[2] + cz * cell_w[2])
    gmax = max(g[0], max(g[1], g[2]))
    for r in range(gmax + 1):
        for ix in range(max(cx - r, 0), min(cx + r, g[0] - 1) + 1):
            gx = _gap(ix - cx, ox, cell_w[0])
            for iy in range(max(cy - r, 0), min(cy + r, g[1] - 1) + 1):
                gy = _gap(iy - cy, oy, cell_w[1])
                edge = abs(ix - cx) == r or abs(iy - cy) == r
                step = 1 if (edge or r == 0) else 2 * r
                for iz in range(cz - r, cz + r + 1, step):
                    if iz < 0 or iz >= g[2]:
                        continue
                    gz = _gap(iz - cz, oz, cell_w[2])
                    if have == k_early and gx * gx + gy * gy + gz * gz >= early_d[i, k - 1]:
                        continue
                    cc = (ix * g[1] + iy) * g[2] + iz
                    for m in range(start[cc], start[cc + 1]):
                        j = items[m]
                        if j >= i:
                            break
                        ex = xyz[m, 0] - px
                        ey = xyz[m, 1] - py
                        ez = xyz[m, 2] - pz
                        have = _insert(early_d, early, i, have, k, ex * ex + ey * ey + ez * ez, j)
        # every cell outside the ring's cube is at least this far from node i
        reach = min(
            min(ox + r * cell_w[0], (r + 1) * cell_w[0] - ox),
            min(oy + r * cell_w[1], (r + 1) * cell_w[1] - oy),
            min(oz + r * cell_w[2], (r + 1) * cell_w[2] - oz),
        )
        if have == k_early and early_d[i, k - 1] <= reach * reach:
            break


@numba.njit(cache=True, nogil=True, parallel=True)
def _knn_earlier(nodes: FloatArray, k: int, per_cell: float = 3.0) -> tuple[IntArray, FloatArray]:
    """Per node i its ``k`` nearest nodes among 0..i-1, nearest first, rows padded with
    -1 / inf (OMPL's PRM rule: a new milestone connects to its k nearest earlier ones).

    The first 8k rows by brute force; then rows i in [s, 2s) are searched in buckets of
    the first 2s nodes (s doubling), so at least half of what a bucket holds is earlier
    than i and a search reads a few cells, however early i is. The rows of a level are
    shared among threads."""
    n = nodes.shape[0]
    early = np.full((n, k), -1, dtype=np.int64)
    early_d = np.full((n, k), np.inf)
    if n < 2 or k < 1:
        return early, early_d
    brute = min(8 * k + 1, n)
    for i in range(1, brute):
        have = 0
        for j in range(i):
            ex = nodes[j, 0] - nodes[i, 0]
            ey = nodes[j, 1] - nodes[i, 1]
            ez = nodes[j, 2] - nodes[i, 2]
            have = _insert(early_d, early, i, have, k, ex * ex + ey * ey + ez * ez, j)
    first = brute
    while first < n:
        last = min(2 * first, n)
        lo, cell_w, g, cell, start, items, xyz = _knn_buckets(nodes, last, per_cell)
        for i in numba.prange(first, last):
            _earlier_node(i, nodes, k, lo, cell_w, g, cell, start, items, xyz, early, early_d)
        first = last
    for i in range(n):
        for q in range(k):
            early_d[i, q] = np.sqrt(early_d[i, q])
    return early, early_d


def knn_earlier(nodes_m: FloatArray, k: int) -> tuple[IntArray, FloatArray]:
    """(n, k) indices (-1 padded) and distances of each node's k nearest earlier nodes."""
    return _knn_earlier(np.ascontiguousarray(nodes_m, dtype=np.float64), int(k))


def _spatial_order(nodes: FloatArray, per_cell: float = 3.0) -> IntArray:
    """A permutation of the nodes cell by cell of a uniform grid (cells in raster order)."""
    order: IntArray = _knn_buckets(nodes, len(nodes), per_cell)[5]
    return order


@numba.njit(cache=True, nogil=True)
def _csr_rows(
    neighbours: IntArray, dist: FloatArray, valid: npt.NDArray[np.bool_]
) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """The valid entries of the neighbour lists as a CSR graph, row i holding node i's
    edges: (indptr, column, row, weight) with weights floored at 1e-12 (csgraph reads an
    explicit zero as no edge)."""
    n, k = neighbours.shape
    indptr = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for q in range(k):
            if valid[i, q]:
                c += 1
        indptr[i + 1] = indptr[i] + c
    m = indptr[n]
    cols = np.empty(m, dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    weights = np.empty(m)
    w = 0
    for i in range(n):
        for q in range(k):
            if valid[i, q]:
                cols[w] = neighbours[i, q]
                rows[w] = i
                weights[w] = max(dist[i, q], 1e-12)
                w += 1
    return indptr, cols, rows, weights


@numba.njit(cache=True, nogil=True)
def _components(n: int, rows: IntArray, cols: IntArray) -> IntArray:
    """Connected-component labels 0, 1, ... in order of each component's first node
    (union-find with path halving)."""
    parent = np.arange(n)
    for e in range(rows.shape[0]):
        x = rows[e]
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        y = cols[e]
        while parent[y] != y:
            parent[y] = parent[parent[y]]
            y = parent[y]
        if x != y:
            if x < y:
                parent[y] = x
            else:
                parent[x] = y
    labels = np.empty(n, dtype=np.int64)
    count = 0
    for v in range(n):
        x = v
        while parent[x] != x:
            x = parent[x]
        if x == v:
            labels[v] = count
            count += 1
        else:
            labels[v] = labels[x]
    return labels


def sample_states(
    validator: MotionValidator,
    lower_m: FloatArray,
    upper_m: FloatArray,
    count: int,
    rng: np.random.Generator,
    *,
    max_batches: int = 50,
) -> FloatArray:
    """Up to ``count`` valid states drawn uniformly in the box [lower, upper] by rejection."""
    kept: list[FloatArray] = []
    have = 0
    batch = max(count, 64)
    for _ in range(max_batches):
        pts = rng.uniform(lower_m, upper_m, size=(batch, 3))
        good = pts[validator.states_valid(pts)]
        kept.append(good)
        have += len(good)
        if have >= count:
            break
        accept = max(have / (batch * len(kept)), 0.01)
        batch = int(min(max((count - have) / accept * 1.2, 64), 4 * count + 64))
    out = np.concatenate(kept) if kept else np.empty((0, 3))
    return out[:count]


def build_roadmap(
    validator: MotionValidator,
    lower_m: FloatArray,
    upper_m: FloatArray,
    samples: int,
    rng: np.random.Generator,
    *,
    k_nearest: int = 10,
    extra_nodes_m: FloatArray | None = None,
) -> Roadmap:
    """Sample ``samples`` valid states and try a straight motion from each node to its
    ``k_nearest`` nearest earlier nodes (OMPL's PRM rule, Kavraki et al. 1996: the roadmap
    OMPL grows, so paths compare like for like), validating all candidate motions in one
    batch; label the connected components. ``extra_nodes_m`` come first (indices 0..)."""
    nodes = sample_states(validator, lower_m, upper_m, samples, rng)
    if extra_nodes_m is not None and len(extra_nodes_m):
        nodes = np.concatenate([np.asarray(extra_nodes_m, dtype=np.float64), nodes])
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    n = len(nodes)
    if n < 2:
        edges = np.empty((0, 2), dtype=np.int64)
        graph = sparse.csr_matrix((n, n))
        return Roadmap(nodes, edges, graph, np.arange(n, dtype=np.int64))
    k = int(k_nearest)
    early, early_d = _knn_earlier(nodes, k)
    valid = validator.roadmap_motions_valid(nodes, early)
    indptr, cols, rows, weights = _csr_rows(early, early_d, valid)
    graph = sparse.csr_matrix((weights, cols, indptr), shape=(n, n))
    edges = np.stack([cols, rows], axis=1)
    return Roadmap(nodes, edges, graph, _components(n, rows, cols))


def connect_point(
    roadmap: Roadmap,
    validator: MotionValidator,
    point_m: FloatArray,
    k_nearest: int,
    tries: int | None = None,
) -> tuple[IntArray, FloatArray]:
    """Roadmap nodes a point connects to with a valid straight motion, and their distances
    (tried: the ``tries`` nearest nodes, by default ``3 * k_nearest``: more chances than a
    milestone's own k for a start or goal in a cramped corner)."""
    if len(roadmap.nodes_m) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    k = min(max(k_nearest, 1) * 3 if tries is None else max(tries, 1), len(roadmap.nodes_m))
    dist, idx = roadmap.nearest_tree().query(point_m, k=k)
    idx = np.atleast_1d(idx).astype(np.int64)
    dist = np.atleast_1d(dist)
    a = np.broadcast_to(point_m, (len(idx), 3))
    ok = validator.motions_valid(a, roadmap.nodes_m[idx])
    return idx[ok], dist[ok]


def query_path(
    roadmap: Roadmap,
    validator: MotionValidator,
    start_m: FloatArray,
    goal_m: FloatArray,
    *,
    k_nearest: int = 10,
    connect_tries: int | None = None,
) -> FloatArray | None:
    """Shortest roadmap path start -> goal (Dijkstra), or None when not connected. Start and
    goal join the roadmap as in ``connect_point`` (``connect_tries`` nearest nodes tried)."""
    start = np.asarray(start_m, dtype=np.float64)
    goal = np.asarray(goal_m, dtype=np.float64)
    if bool(validator.motions_valid(start[None], goal[None])[0]):
        return np.stack([start, goal])
    if len(roadmap.nodes_m) == 0:
        return None
    s_idx, s_d = connect_point(roadmap, validator, start, k_nearest, connect_tries)
    g_idx, g_d = connect_point(roadmap, validator, goal, k_nearest, connect_tries)
    if len(s_idx) == 0 or len(g_idx) == 0:
        return None
    if not np.isin(roadmap.component[s_idx], roadmap.component[g_idx]).any():
        return None  # start and goal join different components
    n = len(roadmap.nodes_m)
    goal_d = np.full(n, np.inf)
    np.minimum.at(goal_d, g_idx, np.maximum(g_d, 1e-12))
    indptr, indices, weights = roadmap.adjacency()
    length, last, pred = _dijkstra_to_goal(
        indptr, indices, weights, s_idx.astype(np.int64), np.maximum(s_d, 1e-12), goal_d)
    if not np.isfinite(length):
        return None
    order = [int(last)]
    while pred[order[-1]] >= 0:
        order.append(int(pred[order[-1]]))
    order.reverse()
    return np.concatenate([start[None], roadmap.nodes_m[order], goal[None]])


def shortcut(
    path_m: FloatArray,
    validator: MotionValidator,
    rng: np.random.Generator,
    *,
    attempts: int = 200,
) -> FloatArray:
    """Random shortcut smoothing: replace a sub-path by a straight motion when it is valid.
    Endpoints never move, so every goal stays on the path."""
    path = np.asarray(path_m, dtype=np.float64)
    for _ in range(attempts):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if bool(validator.motions_valid(path[i][None], path[j][None])[0]):
            path = np.concatenate([path[: i + 1], path[j:]])
    # deterministic final pass: greedy skip-ahead from each vertex
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1:
            if bool(validator.motions_valid(path[i][None], path[j][None])[0]):
                break
            j -= 1
        out.append(path[j])
        i = j
    return np.asarray(out)


def densify(path_m: FloatArray, step_m: float) -> tuple[FloatArray, IntArray]:
    """Insert points so no step exceeds ``step_m``; returns the points and, for each input
    vertex, its index in the output (so goals can be found again)."""
    path = np.asarray(path_m, dtype=np.float64)
    if len(path) < 2:
        return path.copy(), np.arange(len(path), dtype=np.int64)
    pieces = [path[:1]]
    vertex_index = [0]
    count = 1
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        t = (np.arange(1, n + 1) / n)[:, None]
        pieces.append(a + (b - a) * t)
        count += n
        vertex_index.append(count - 1)
    return np.concatenate(pieces), np.asarray(vertex_index, dtype=np.int64)


def path_length_m(path_m: FloatArray) -> float:
    p = np.asarray(path_m, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
