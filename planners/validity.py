"""State and motion validity over a voxel configuration space (OMPL's StateValidityChecker
and MotionValidator in one object): planners only ever ask a validator.

A ``MotionValidator`` answers "is this state / this straight motion valid?" in batches (so
Python never runs per voxel or per edge); ``GridMotionValidator`` answers from an occupancy
grid with the exact voxel walk of ``planners.collision``, after cheaper proofs of freedom
(a free bounding box, clearance balls) that give the walk's answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from planners.bits import Occupancy, coarse_any, grid_shape, grid_shape_of, occupied_at, voxel
from planners.collision import segments_hit, walk_hits, walks_hit_numpy
from planners.grid import BoolArray, CSpace, FloatArray, IntArray, OccupancyGrid
from planners.jit import kernel, num_threads, prange, serial_and_parallel, small_map, threads_pay
from planners.knn import spatial_order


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
    planner), checked with a fan of exact rays spaced at most ``fan_step_m`` apart (half a
    voxel by default). With ``waypoint_spacing_m`` set, the rays of a motion include every
    point ``planners.prm.densify`` puts on it at that spacing (either way along it): a plan
    densified from checked motions has only waypoints whose straight tether was walked, not
    waypoints that fall between two rays of the fan.

    A short motion whose voxel bounding box is free, or a motion covered by a chain of
    clearance balls (lower bounds on the distance to the nearest occupied voxel, from a
    distance transform of a coarsened ``cspace`` made on first use), is free without a walk;
    the answer is the walk's either way. With ``clearance_shortcut=False`` no clearance map
    is made (it costs ~95 ms on a 16 M-voxel map, more than one contact plan's whole roadmap
    there): motions are walked (a roadmap's after the box test). On a small map
    (``planners.jit.SMALL_MAP_VOXELS``) every motion and fan ray is walked, in batches for
    ``planners.collision.walks_hit``: there the shortcuts save microseconds and their kernels
    cost seconds of compiling."""

    cspace: CSpace
    fan_obstacles: OccupancyGrid | None = None
    fan_origin_m: FloatArray | None = None
    fan_step_m: float = 0.0
    waypoint_spacing_m: float = 0.0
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
        ok = states_free(g.kernel_occupancy(), g.origin_m, g.resolution_m, g.max_m, p)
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
        occ = g.kernel_occupancy()
        if self.clearance_shortcut and not small_map(g.voxel_count):
            clear, cells_per_m = self._shortcut_map()
            ok = ~_motions_hit(occ, g.origin_m, g.resolution_m, clear, cells_per_m,
                               g.max_m, a, b)
        else:  # the plain walk (one thread for the small batches that come here)
            ok = ~segments_hit(occ, g.origin_m, g.resolution_m, a, b)
        if self.fan_obstacles is not None and self.fan_origin_m is not None and ok.any():
            ok &= self._fan_clear(a, b)
        return np.asarray(ok)

    def roadmap_motions_valid(
        self, nodes_m: FloatArray, neighbours: IntArray
    ) -> npt.NDArray[np.bool_]:
        nodes = np.ascontiguousarray(nodes_m, dtype=np.float64)
        g = self.cspace
        if small_map(g.voxel_count):
            valid = self._roadmap_walks_clear(nodes, neighbours)
        else:
            valid = self._roadmap_motions_clear(nodes, neighbours)
        if self.fan_obstacles is not None and self.fan_origin_m is not None and valid.any():
            rows, slots = np.nonzero(valid)
            a = np.ascontiguousarray(nodes[rows])
            b = np.ascontiguousarray(nodes[neighbours[rows, slots]])
            valid[rows, slots] = self._fan_clear(a, b)
        return valid

    def _roadmap_walks_clear(self, nodes: FloatArray, neighbours: IntArray) -> BoolArray:
        """The roadmap's motions in the C-space, each walked (one batch; a small map)."""
        rows, slots = np.nonzero(neighbours >= 0)
        g = self.cspace
        hit = segments_hit(g.kernel_occupancy(), g.origin_m, g.resolution_m,
                           np.ascontiguousarray(nodes[rows]),
                           np.ascontiguousarray(nodes[neighbours[rows, slots]]))
        valid = np.zeros(neighbours.shape, dtype=np.bool_)
        valid[rows, slots] = ~hit
        return valid

    def _roadmap_motions_clear(self, nodes: FloatArray, neighbours: IntArray) -> BoolArray:
        """The roadmap's motions in the C-space, shortcuts first (``_roadmap_runs``), on
        every thread when there are enough of them."""
        g = self.cspace
        clear, cells_per_m = self._shortcut_map()
        order = spatial_order(nodes)
        # the work: motions times the walk length in voxels a motion takes at most (about)
        walk_voxels = float(np.cbrt(g.voxel_count))
        parallel = neighbours.size >= PARALLEL_MIN_MOTIONS and threads_pay(
            neighbours.size * walk_voxels, ROADMAP_PARALLEL_MIN_WORK)
        hit = np.ones(neighbours.shape, dtype=np.bool_)
        args = (g.kernel_occupancy(), g.origin_m, g.resolution_m, clear, cells_per_m, g.max_m,
                nodes, np.ascontiguousarray(neighbours, dtype=np.int64), order, hit)
        if parallel:
            _roadmap_runs_parallel(*args, num_threads())
        else:
            _roadmap_runs(*args, 0, 1)
        out: BoolArray = ~hit
        return out

    def _fan_clear(self, a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
        assert self.fan_obstacles is not None and self.fan_origin_m is not None
        fo = self.fan_obstacles
        step = self.fan_step_m if self.fan_step_m > 0 else float(np.min(fo.resolution_m)) / 2
        spacing, per_spacing = step, 1
        if self.waypoint_spacing_m > 0:
            # every waypoint ``planners.prm.densify`` puts on the motion is one of the rays
            spacing = self.waypoint_spacing_m
            per_spacing = max(int(np.ceil(spacing / step)), 1)
        reel = np.ascontiguousarray(self.fan_origin_m, dtype=np.float64)
        args = (fo.occupied, fo.origin_m, fo.resolution_m, reel, a, b, spacing, per_spacing)
        if small_map(fo.occupied.size):
            return ~fan_rays_blocked(*args)
        # the work: the rays (``motion_pieces`` + 1 per motion, times per_spacing) times a
        # walk's length in voxels, about
        length_m = float(np.sum(np.sqrt(np.sum((b - a) ** 2, axis=1))))
        rays = (length_m / spacing + 2 * len(a)) * per_spacing
        parallel = threads_pay(rays * float(np.cbrt(fo.occupied.size)), FAN_PARALLEL_MIN_WORK)
        blocked: BoolArray = (_fan_blocked_parallel if parallel else _fan_blocked)(*args)
        return ~blocked


def states_free(
    occ: Occupancy, origin: FloatArray, res: FloatArray, top: FloatArray, p: FloatArray,
) -> BoolArray:
    """True where a point lies inside the closed bounds [origin, top] in a free voxel (a
    point on an upper bound belongs to the last voxel), as ``OccupancyGrid.contains`` and
    ``world_to_voxel`` say."""
    inside = np.all((origin <= p) & (p <= top), axis=1)
    out = np.zeros(p.shape[0], dtype=np.bool_)
    u = np.floor((p[inside] - origin) / res).astype(np.int64)
    idx = np.clip(u, 0, np.asarray(grid_shape_of(occ), dtype=np.int64) - 1)
    out[inside] = ~occupied_at(occ, idx[:, 0], idx[:, 1], idx[:, 2])
    return out


# The coarse clearance map has at most about this many cells (its distance transform is made
# once per validator: ~10 ms at this size).
CLEARANCE_MAX_CELLS = 300_000


def clearance_map(grid: CSpace) -> tuple[FloatArray, FloatArray]:
    """Lower bounds on the distance (m) from any point of a coarse cell to the nearest
    occupied voxel, and the coarse cell size (m). Cells are blocks of b x b x b voxels, b the
    smallest that keeps the map under ``CLEARANCE_MAX_CELLS`` cells; a point in cell c is at
    least EDT(c) - (cell diagonal) from any occupied voxel, EDT(c) being the distance from
    c's centre to the nearest occupied cell's centre."""
    from scipy import ndimage  # a small map never makes one: its import stays off that path

    b = max(1, int(np.ceil((grid.voxel_count / CLEARANCE_MAX_CELLS) ** (1.0 / 3.0))))
    shape = tuple(-(-int(n) // b) for n in grid.shape)
    coarse = coarse_any(grid.kernel_occupancy(), b)
    cell_m = np.asarray(grid.resolution_m, dtype=np.float64) * b
    if not coarse.any():
        return np.full(shape, np.inf), cell_m
    edt = ndimage.distance_transform_edt(~coarse, sampling=cell_m)
    diag = float(np.sqrt(np.sum(cell_m * cell_m)))
    clear = np.asarray(edt, dtype=np.float64) - diag * (1.0 + 1e-6)
    return np.ascontiguousarray(clear), cell_m


@kernel(nogil=True, inline="always")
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
    return float(clear[i, j, k])


# A motion whose voxel bounding box holds at most this many voxels, all free, is free
# without a walk (measured: 27 beats 8 and 64 on the bench scenes; a PRM motion there spans
# 1-12 voxels).
SHORT_MOTION_BOX_VOXELS = 27


@kernel(nogil=True)
def _motion_hits(
    occ: Occupancy,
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
    n0, n1, n2 = grid_shape(occ)
    if (i0 >= 0 and j0 >= 0 and k0 >= 0 and i1 < n0 and j1 < n1
            and k1 < n2 and box_voxels <= SHORT_MOTION_BOX_VOXELS):
        free = True
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                for k in range(k0, k1 + 1):
                    free = free and not voxel(occ, i, j, k)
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
    return walk_hits(occ, ua0, ua1, ua2, ub0, ub1, ub2)


@kernel(nogil=True)
def _motions_hit(
    occ: Occupancy,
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


@kernel(nogil=True)
def _roadmap_runs(
    occ: Occupancy, origin: FloatArray, res: FloatArray, clear: FloatArray,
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


@kernel(nogil=True, parallel=True)
def _roadmap_runs_parallel(
    occ: Occupancy, origin: FloatArray, res: FloatArray, clear: FloatArray,
    cells_per_m: FloatArray, top: FloatArray, nodes: FloatArray, neighbours: IntArray,
    order: IntArray, hit: npt.NDArray[np.bool_], threads: int,
) -> None:
    """``_roadmap_runs`` over every run, the runs dealt out to threads in turn (clutter is
    not spread evenly, so halves of the map would not balance)."""
    for t in prange(threads):
        _roadmap_runs(occ, origin, res, clear, cells_per_m, top, nodes, neighbours, order, hit,
                      t, threads)


# Fan work (rays times walk voxels, about) from which the fans run on every thread.
FAN_PARALLEL_MIN_WORK = 1 << 26

# Nodes a thread takes at a time in ``_roadmap_runs_parallel``: enough for the walks to stay
# in nearby voxels, few enough to balance threads on uneven clutter.
ROADMAP_CHUNK = 64

# From this many roadmap motions the batch is checked on every thread: on an idle 2-core
# machine two threads check 20k-100k roadmap motions 1.7-2.4x faster than one. Under heavy
# load from other processes a parallel region can cost more than it saves (measured 1.5-2.5x
# slower earlier), so small roadmaps stay on one thread.
PARALLEL_MIN_MOTIONS = 4096
# ... and when their walks are long enough: on the 10 x 10 x 10 studio a roadmap's motions
# take about a millisecond on one thread, so the parallel kernel is not even compiled there.
ROADMAP_PARALLEL_MIN_WORK = 1 << 18


def _fan_blocked_kernel(
    occ: npt.NDArray[np.bool_],
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    a: FloatArray,
    b: FloatArray,
    spacing_m: float,
    per_spacing: int,
) -> npt.NDArray[np.bool_]:
    """True where some point of motion a-b is hidden from the reel (exact walk reel ->
    point). The points: both ends and the points cutting the motion, walked from its
    lexicographically smaller end (``canonical_motions``), into ``per_spacing`` times
    ``motion_pieces`` equal pieces."""
    n = a.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    ur0 = (reel[0] - origin[0]) / res[0]
    ur1 = (reel[1] - origin[1]) / res[1]
    ur2 = (reel[2] - origin[2]) / res[2]
    for s in prange(n):  # each motion's answer is its own: threads share nothing
        lo0, lo1, lo2 = a[s, 0], a[s, 1], a[s, 2]
        hi0, hi1, hi2 = b[s, 0], b[s, 1], b[s, 2]
        if (hi0 < lo0 or (hi0 == lo0 and (hi1 < lo1 or (hi1 == lo1 and hi2 < lo2)))):
            lo0, hi0 = hi0, lo0
            lo1, hi1 = hi1, lo1
            lo2, hi2 = hi2, lo2
        d0 = hi0 - lo0
        d1 = hi1 - lo1
        d2 = hi2 - lo2
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        count = max(int(np.ceil(length / spacing_m)), 1) * per_spacing
        for q in range(count + 1):
            f = q / count
            u0 = (lo0 + d0 * f - origin[0]) / res[0]
            u1 = (lo1 + d1 * f - origin[1]) / res[1]
            u2 = (lo2 + d2 * f - origin[2]) / res[2]
            if walk_hits(occ, ur0, ur1, ur2, u0, u1, u2):
                out[s] = True
                break
    return out


# A query's batches take the serial form; a straight-tether roadmap's (every candidate edge,
# each a fan of walks from the reel) the parallel one where the walks pay for the threads:
# 480 M voxels, 10 000 nodes: ~28 s of fans on one thread.
_fan_blocked, _fan_blocked_parallel = serial_and_parallel(_fan_blocked_kernel)


def canonical_motions(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each motion's endpoints with the lexicographically smaller one first (the order
    ``planners.collision.walk_hits`` walks in): a motion and its reverse are sampled at the
    same points, so a path flown either way along a checked motion meets only checked
    points."""
    swap = (b[:, 0] < a[:, 0]) | (
        (b[:, 0] == a[:, 0]) & ((b[:, 1] < a[:, 1]) | ((b[:, 1] == a[:, 1]) & (b[:, 2] < a[:, 2])))
    )
    lo = np.where(swap[:, None], b, a)
    hi = np.where(swap[:, None], a, b)
    return lo, hi


def motion_pieces(lo: FloatArray, hi: FloatArray, spacing_m: float) -> npt.NDArray[np.int64]:
    """How many equal pieces of at most ``spacing_m`` each canonical motion lo-hi is cut
    into (at least one), in the arithmetic of ``_fan_blocked``."""
    d = hi - lo
    length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    return np.maximum(np.ceil(length / spacing_m).astype(np.int64), 1)


def fan_rays_blocked(
    occ: BoolArray, origin: FloatArray, res: FloatArray, reel: FloatArray,
    a: FloatArray, b: FloatArray, spacing_m: float, per_spacing: int,
) -> BoolArray:
    """``_fan_blocked``'s answer with its rays put to ``walks_hit_numpy`` as one batch: the same
    points of each motion and the same reel -> point walks, in the same arithmetic (a small
    map)."""
    lo, hi = canonical_motions(a, b)
    d = hi - lo
    count = motion_pieces(lo, hi, spacing_m) * per_spacing
    motion = np.repeat(np.arange(len(a)), count + 1)
    first = np.cumsum(count + 1) - (count + 1)
    q = np.arange(len(motion)) - first[motion]
    f = (q / count[motion])[:, None]
    ub = np.ascontiguousarray((lo[motion] + d[motion] * f - origin) / res)
    ua = np.ascontiguousarray(np.broadcast_to((reel - origin) / res, ub.shape))
    hit = walks_hit_numpy(occ, ua, ub)
    out = np.zeros(len(a), dtype=np.bool_)
    out[motion[hit]] = True
    return out
