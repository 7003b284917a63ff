"""3-D occupancy grid with per-axis (anisotropic) voxels, box rasterisation and UAV inflation.

World frame: metres, x/y horizontal, z up. Voxel (i, j, k) spans
``origin + (i, j, k) * resolution`` to ``origin + (i + 1, j + 1, k + 1) * resolution``;
its centre is at ``origin + (index + 0.5) * resolution``.
"""

from __future__ import annotations

import hashlib
import math
import threading
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planners.bits import (
    Bits,
    bits_of,
    count_occupied,
    grid_shape_of,
    occupied_at,
    pack,
    pack_rows,
    slabs,
    unpack,
    unpack_rows,
    voxel,
    words_of,
    words_per_row,
)
from planners.boxes import occupied_boxes
from planners.errors import InputError
from planners.jit import small_map

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

# Voxel-coordinate tolerance: a box face within this many voxels of a voxel boundary counts as
# lying on it, so that a box given as 0.3 m on a 0.1 m grid occupies exactly three voxels even
# though 0.3 / 0.1 = 2.9999999999999996 in binary floating point.
BOUNDARY_EPS_VOXELS = 1e-6
# Most voxels along one axis a grid may have: far beyond any map that fits in memory, small
# enough that every voxel index and every product of them stays inside int64.
MAX_VOXELS_PER_AXIS = 1 << 24


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box obstacle in world metres (``min < max`` on every axis)."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]


class _GridFrame:
    """Where a grid's voxels lie (origin, per-axis resolution, shape) and the questions that
    need nothing else; the occupancy layout is the subclass's."""

    __slots__ = ()
    origin_m: FloatArray
    resolution_m: FloatArray

    @property
    def shape(self) -> tuple[int, int, int]:
        raise NotImplementedError

    @property
    def voxel_count(self) -> int:
        n0, n1, n2 = self.shape
        return n0 * n1 * n2

    @property
    def max_m(self) -> FloatArray:
        """Upper corner of the grid in world metres."""
        return self.origin_m + self.resolution_m * np.asarray(self.shape, dtype=np.float64)

    def world_to_voxel(self, points_m: npt.ArrayLike) -> IntArray:
        """Voxel index of each point (floor); points on a boundary go to the upper voxel.

        Indices may be out of range for points outside the grid; see ``contains``.
        """
        p = np.asarray(points_m, dtype=np.float64)
        u = (p - self.origin_m) / self.resolution_m
        return _to_index(u, self.shape)

    def voxel_centre(self, index: npt.ArrayLike) -> FloatArray:
        """World position of voxel centres."""
        idx = np.asarray(index, dtype=np.float64)
        return self.origin_m + (idx + 0.5) * self.resolution_m

    def contains(self, points_m: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """True where a point lies inside the closed grid bounds."""
        p = np.asarray(points_m, dtype=np.float64)
        inside: npt.NDArray[np.bool_] = np.all((p >= self.origin_m) & (p <= self.max_m), axis=-1)
        return inside

    def voxel_of(self, point_m: npt.ArrayLike) -> tuple[int, int, int]:
        """Index of the voxel holding a point inside the grid (``contains``); a point on the
        grid's upper bound belongs to the last voxel (a point outside: the nearest voxel)."""
        top = np.asarray(self.shape) - 1
        i, j, k = (int(v) for v in np.clip(self.world_to_voxel(point_m), 0, top))
        return (i, j, k)

    def voxel_occupied(self, index: tuple[int, int, int]) -> bool:
        """Is the voxel at ``index`` (inside the grid) occupied?"""
        raise NotImplementedError

    def is_occupied_at(self, point_m: npt.ArrayLike) -> bool:
        """Occupancy of the voxel containing the point; outside the grid counts as occupied."""
        p = np.asarray(point_m, dtype=np.float64)
        if not bool(self.contains(p)):
            return True
        return self.voxel_occupied(self.voxel_of(p))


@dataclass(frozen=True, slots=True, eq=False)
class OccupancyGrid(_GridFrame):
    """A boolean occupancy grid; ``occupied[i, j, k]`` is True for an obstacle voxel.

    ``boxes`` keeps the obstacle boxes the grid was rasterised from, when known, so that
    geometry (contact points, tether wrapping) can use exact faces; voxel-only maps (dense
    ``.npz``) have ``boxes == ()`` and their occupied voxels are the obstacles.
    """

    occupied: BoolArray
    origin_m: FloatArray
    resolution_m: FloatArray
    name: str = "map"
    boxes: tuple[Box, ...] = ()

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.occupied.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    def voxel_occupied(self, index: tuple[int, int, int]) -> bool:
        return bool(self.occupied[index])

    def voxels_occupied(self, index: IntArray) -> BoolArray:
        """``occupied`` at each row of (n, 3) voxel indices inside the grid."""
        hit: BoolArray = self.occupied[index[:, 0], index[:, 1], index[:, 2]]
        return hit

    def kernel_occupancy(self) -> BoolArray:
        """The occupancy as the walk kernels take it (``planners.bits.voxel``)."""
        return self.occupied

    def occupied_block(self, lo: npt.ArrayLike, hi: npt.ArrayLike) -> BoolArray:
        """``occupied[lo0:hi0, lo1:hi1, lo2:hi2]`` (a view here, a copy when packed)."""
        a, b = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
        block: BoolArray = self.occupied[a[0]:b[0], a[1]:b[1], a[2]:b[2]]
        return block

    def occupied_count(self) -> int:
        return int(np.count_nonzero(self.occupied))

    def free_mask(self) -> BoolArray:
        """True where a voxel is free (a new ``bool`` grid)."""
        free: BoolArray = ~self.occupied
        return free

    def digest(self) -> str:
        """Content hash (sha256 over shape, origin, resolution and occupancy)."""
        h = hashlib.sha256()
        h.update(np.asarray(self.shape, dtype=np.int64).tobytes())
        h.update(self.origin_m.astype(np.float64).tobytes())
        h.update(self.resolution_m.astype(np.float64).tobytes())
        h.update(np.packbits(self.occupied).tobytes())
        return h.hexdigest()

    def with_occupied(self, occupied: BoolArray, *, name: str | None = None) -> OccupancyGrid:
        """A grid with the same geometry and another occupancy array (boxes dropped)."""
        return OccupancyGrid(
            occupied=occupied,
            origin_m=self.origin_m,
            resolution_m=self.resolution_m,
            name=name or self.name,
            boxes=(),
        )


@dataclass(frozen=True, slots=True, eq=False)
class PackedGrid(_GridFrame):
    """An occupancy of one bit per voxel (``planners.bits``): what ``uav_space`` makes of a
    large map (``PACKED_MIN_VOXELS``). The walk kernels and the validator read the bits;
    ``occupied`` unpacks the whole grid (1 B per voxel), for code that has no packed form."""

    bits: Bits
    origin_m: FloatArray
    resolution_m: FloatArray
    name: str = "map"

    @property
    def shape(self) -> tuple[int, int, int]:
        return grid_shape_of(self.bits)

    @property
    def occupied(self) -> BoolArray:
        return unpack(self.bits)

    def voxel_occupied(self, index: tuple[int, int, int]) -> bool:
        return voxel(self.bits, *index)

    def voxels_occupied(self, index: IntArray) -> BoolArray:
        return occupied_at(self.bits, index[:, 0], index[:, 1], index[:, 2])

    def kernel_occupancy(self) -> Bits:
        return self.bits

    def occupied_block(self, lo: npt.ArrayLike, hi: npt.ArrayLike) -> BoolArray:
        a, b = np.asarray(lo, dtype=np.int64), np.asarray(hi, dtype=np.int64)
        rows = unpack_rows(words_of(self.bits)[a[0]:b[0], a[1]:b[1]], self.shape[2])
        block: BoolArray = rows[:, :, a[2]:b[2]]
        return block

    def occupied_count(self) -> int:
        return count_occupied(self.bits)

    def free_mask(self) -> BoolArray:
        free = np.empty(self.shape, dtype=np.bool_)
        for x0, x1 in slabs(self.shape):
            free[x0:x1] = ~unpack_rows(words_of(self.bits)[x0:x1], self.shape[2])
        return free

    def with_occupied(self, occupied: BoolArray, *, name: str | None = None) -> OccupancyGrid:
        return OccupancyGrid(occupied=occupied, origin_m=self.origin_m,
                             resolution_m=self.resolution_m, name=name or self.name)


# A UAV C-space: packed for large maps (``uav_space``).
CSpace = OccupancyGrid | PackedGrid


def _to_index(u: FloatArray, shape: tuple[int, int, int], offset: float = 0.0,
              *, ceil: bool = False) -> IntArray:
    """Voxel coordinates ``u`` (+ ``offset``) rounded down (``ceil``: up) to int64 indices,
    clamped to [-1, shape + 1] *before* the conversion, so that a huge coordinate cannot
    overflow into a wrong index (an out-of-range index still says "outside"); NaN counts
    as outside (-1)."""
    lo = -1.0
    hi = np.asarray(shape, dtype=np.float64) + 1.0
    v = np.clip(np.nan_to_num(np.asarray(u, dtype=np.float64) + offset, nan=lo), lo, hi)
    r = np.ceil(v) if ceil else np.floor(v)
    return r.astype(np.int64)


def box_voxel_range(
    box: Box, origin_m: FloatArray, resolution_m: FloatArray, shape: tuple[int, int, int]
) -> tuple[IntArray, IntArray]:
    """Half-open voxel index range [lo, hi) of the voxels whose interior the box overlaps.

    Faces within ``BOUNDARY_EPS_VOXELS`` of a voxel boundary snap to it, so a box aligned with
    voxel boundaries occupies exactly those voxels despite floating-point round-off.
    """
    b_min = np.asarray(box.min_m, dtype=np.float64)
    b_max = np.asarray(box.max_m, dtype=np.float64)
    if not (np.all(np.isfinite(b_min)) and np.all(np.isfinite(b_max))):
        raise InputError(f"obstacle box: expected finite coordinates, got min "
                         f"{b_min.tolist()} max {b_max.tolist()}")
    u_min = (b_min - origin_m) / resolution_m
    u_max = (b_max - origin_m) / resolution_m
    lo = _to_index(u_min, shape, BOUNDARY_EPS_VOXELS)
    hi = _to_index(u_max, shape, -BOUNDARY_EPS_VOXELS, ceil=True)
    dims = np.asarray(shape, dtype=np.int64)
    return np.clip(lo, 0, dims), np.clip(hi, 0, dims)


def _slabs_equal(a: BoolArray, b: BoolArray, slab_voxels: int = 1 << 22) -> bool:
    """``np.array_equal`` one slab of the first axis at a time (no grid-sized temporary)."""
    if a.shape != b.shape:
        return False
    step = max(1, slab_voxels // max(1, a[0].size))
    return all(np.array_equal(a[i : i + step], b[i : i + step]) for i in range(0, len(a), step))


def _rasterise(
    ranges: list[tuple[IntArray, IntArray]], shape: tuple[int, int, int]
) -> BoolArray:
    """Occupancy with every half-open voxel range [lo, hi) set (``box_voxel_range``)."""
    occupied = np.zeros(shape, dtype=np.bool_)
    for lo, hi in ranges:
        occupied[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    return occupied


def grid_from_boxes(
    *,
    bounds_min_m: npt.ArrayLike,
    bounds_max_m: npt.ArrayLike,
    resolution_m: npt.ArrayLike,
    boxes: tuple[Box, ...] | list[Box],
    name: str = "map",
) -> OccupancyGrid:
    """Rasterise boxes into a grid covering the bounds (rounded to whole voxels).

    Every coordinate is checked before any integer conversion: non-finite bounds, resolution
    or box coordinates, a resolution <= 0 and more than ``MAX_VOXELS_PER_AXIS`` voxels on an
    axis are an ``InputError`` naming the field. A box reaching far beyond the map is kept
    clamped to the map grown by its own extent on every side (``clamp_box``): it covers the
    map up to the edge as before, and every number derived from it stays small."""
    origin = _finite_point("bounds.min", bounds_min_m)
    top = _finite_point("bounds.max", bounds_max_m)
    res = np.broadcast_to(np.asarray(resolution_m, dtype=np.float64), (3,)).copy()
    if not (np.all(np.isfinite(res)) and np.all(res > 0)):
        raise InputError(f"resolution: expected finite numbers > 0, got {res.tolist()}")
    extent = (top - origin) / res
    if not np.all(extent <= MAX_VOXELS_PER_AXIS):
        raise InputError(f"bounds: {origin.tolist()}-{top.tolist()} at resolution "
                         f"{res.tolist()} m is over {MAX_VOXELS_PER_AXIS} voxels on an axis")
    shape_arr = np.maximum(np.ceil(extent - BOUNDARY_EPS_VOXELS).astype(np.int64), 1)
    shape = (int(shape_arr[0]), int(shape_arr[1]), int(shape_arr[2]))
    grid_top = origin + res * shape_arr
    kept: list[Box] = []
    for i, box in enumerate(boxes):
        _finite_point(f"obstacles[{i}].box.min", box.min_m)
        _finite_point(f"obstacles[{i}].box.max", box.max_m)
        kept.append(clamp_box(box, origin, grid_top))
    occupied = _rasterise([box_voxel_range(box, origin, res, shape) for box in kept], shape)
    return OccupancyGrid(
        occupied=occupied, origin_m=origin, resolution_m=res, name=name, boxes=tuple(kept)
    )


def _finite_point(name: str, value: npt.ArrayLike) -> FloatArray:
    """``value`` as 3 finite floats, else an ``InputError`` naming ``name``."""
    p = np.asarray(value, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"{name}: expected 3 finite numbers in metres, got {p.tolist()}")
    return p


def clamp_box(box: Box, lo_m: FloatArray, hi_m: FloatArray) -> Box:
    """``box`` with its coordinates clamped to the map [lo_m, hi_m] grown by the map's extent
    on every side: a box within that reach is returned unchanged (the same object); a box
    reaching farther still covers the map up to its edge, with its faces and edges outside
    the map where neither the UAV nor the tether goes."""
    span = hi_m - lo_m
    b_min = np.asarray(box.min_m, dtype=np.float64)
    b_max = np.asarray(box.max_m, dtype=np.float64)
    c_min = np.clip(b_min, lo_m - span, hi_m + span)
    c_max = np.clip(b_max, lo_m - span, hi_m + span)
    if np.array_equal(c_min, b_min) and np.array_equal(c_max, b_max):
        return box
    return Box(_triple(c_min), _triple(c_max))


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def inflation_offsets(resolution_m: FloatArray, radius_m: float, *,
                      whole_voxel: bool = False) -> IntArray:
    """Voxel offsets k whose cube is within ``radius_m`` of a voxel centre (closed ball), or,
    with ``whole_voxel``, of any point of the voxel's cube.

    The distance from a voxel centre to the cube of the voxel at offset k is
    ``|max(|k| - 1/2, 0) * resolution|`` per axis, exactly, for anisotropic voxels too; from
    cube to cube it is ``|max(|k| - 1, 0) * resolution|``.
    """
    if not (math.isfinite(radius_m) and radius_m >= 0.0):
        raise InputError(f"inflation radius: expected a finite length >= 0 m, got {radius_m}")
    half = 1.0 if whole_voxel else 0.5
    reach = np.ceil(radius_m / resolution_m + half).astype(np.int64)
    axes = [np.arange(-int(n), int(n) + 1) for n in reach]
    kx, ky, kz = np.meshgrid(*axes, indexing="ij")
    ks = np.stack([kx.ravel(), ky.ravel(), kz.ravel()], axis=1)
    gap = np.maximum(np.abs(ks) - half, 0.0) * resolution_m
    dist = np.sqrt(np.sum(gap * gap, axis=1))
    within: IntArray = ks[dist <= radius_m + 1e-12]
    return within


def offset_boxes(offsets: IntArray) -> list[tuple[int, int, int]]:
    """Half-widths (a, b, h) of symmetric boxes whose union is the offset set of
    ``inflation_offsets`` (symmetric and monotone in |k| per axis, so the box
    [-a, a] x [-b, b] x [-h(a, b), h(a, b)] with h the column height at (a, b) lies inside it,
    and every offset lies in the box of its own |kx|, |ky|). Dominated boxes are dropped."""
    heights: dict[tuple[int, int], int] = {}
    for kx, ky, kz in np.abs(offsets):
        key = (int(kx), int(ky))
        heights[key] = max(heights.get(key, -1), int(kz))
    boxes = [(a, b, h) for (a, b), h in heights.items()]
    keep = [
        bx for bx in boxes
        if not any(o != bx and o[0] >= bx[0] and o[1] >= bx[1] and o[2] >= bx[2] for o in boxes)
    ]
    return sorted(keep)


# A voxel map merged into at most this many boxes is inflated by growing them (slice writes,
# a few per box and offset box), more by dilating its voxels (O(voxels) per pass).
MAX_GROWN_BOXES = 20_000


def _grow_boxes(out: BoolArray, ranges: list[tuple[IntArray, IntArray]],
                offsets: list[tuple[int, int, int]], dims: IntArray) -> BoolArray:
    """Set, in ``out``, every voxel of every box (voxel index ranges [lo, hi)) grown by each
    offset box (Minkowski sums of boxes are boxes); returns ``out``."""
    for lo, hi in ranges:
        if np.any(hi <= lo):
            continue
        for a, b, h in offsets:
            g = np.asarray((a, b, h), dtype=np.int64)
            l2 = np.maximum(lo - g, 0)
            h2 = np.minimum(hi + g, dims)
            out[l2[0] : h2[0], l2[1] : h2[1], l2[2] : h2[2]] = True
    return out


def inflate(grid: OccupancyGrid, radius_m: float, *, whole_voxel: bool = False
            ) -> OccupancyGrid:
    """The UAV configuration-space grid: a voxel is UAV-free only when its centre (with
    ``whole_voxel``: every point of it) is farther than ``radius_m`` from every obstacle voxel
    (the paper's "inflate original map").

    Equal to a binary dilation by the ball of ``inflation_offsets`` (tested against it and
    against the distance definition), 50-100x faster on large maps: the ball is a union of a
    few boxes (``offset_boxes``). A map rasterised from boxes is inflated by writing each
    obstacle box grown by each offset box (Minkowski sums of boxes are boxes): O(boxes) slice
    writes instead of a 3-D dilation. A voxel-only map is dilated box by box with separable 1-D
    maximum filters (O(voxels) per pass).
    """
    name = f"{grid.name}+inflated"
    if not (math.isfinite(radius_m) and radius_m >= 0.0):
        raise InputError(f"inflation radius: expected a finite length >= 0 m, got {radius_m}")
    if radius_m <= 0.0:
        return grid.with_occupied(grid.occupied.copy(), name=name)
    diagonal_m = float(np.linalg.norm(grid.max_m - grid.origin_m))
    if radius_m >= diagonal_m:  # every voxel is within the radius of every other one
        return grid.with_occupied(np.full(grid.shape, bool(grid.occupied.any())), name=name)
    boxes = offset_boxes(inflation_offsets(grid.resolution_m, radius_m,
                                           whole_voxel=whole_voxel))
    shape = grid.shape
    dims = np.asarray(shape, dtype=np.int64)
    if grid.boxes:
        ranges = [box_voxel_range(b, grid.origin_m, grid.resolution_m, shape) for b in grid.boxes]
        # the boxes rasterised straight into the output (every grown box holds its box), so
        # the check that they are still the map costs no second grid
        out = _rasterise(ranges, shape)
        if _slabs_equal(out, grid.occupied):
            return grid.with_occupied(_grow_boxes(out, ranges, boxes, dims), name=name)
        out[...] = False  # the map was edited after rasterising: dilate its voxels
    else:
        # a voxel map (a robot's .npz or .bt): its voxels merged into boxes (compiled, exact
        # union) are grown the same way while they are few; dilated voxel by voxel otherwise
        cells = occupied_boxes(grid.occupied)
        if len(cells) <= MAX_GROWN_BOXES:
            c = cells.astype(np.int64)
            ranges = [(c[r, 0::2], c[r, 1::2]) for r in range(len(c))]
            out = grid.occupied.copy()
            return grid.with_occupied(_grow_boxes(out, ranges, boxes, dims), name=name)
        out = np.zeros(shape, dtype=np.bool_)
    from scipy import ndimage  # 0.27 s to import; only maps that are not a union of boxes

    occ = grid.occupied.view(np.uint8)
    cache: dict[tuple[int, int], npt.NDArray[np.uint8]] = {}
    for a, b, h in boxes:
        xy = cache.get((a, b))
        if xy is None:
            xy = ndimage.maximum_filter1d(occ, 2 * a + 1, axis=0, mode="constant")
            xy = ndimage.maximum_filter1d(xy, 2 * b + 1, axis=1, mode="constant")
            cache[(a, b)] = xy
        out |= ndimage.maximum_filter1d(xy, 2 * h + 1, axis=2, mode="constant").astype(bool)
    return grid.with_occupied(out, name=name)


def voxel_boxes(grid: OccupancyGrid, max_boxes: int = 50_000) -> tuple[Box, ...] | None:
    """The occupied voxels of ``grid`` as disjoint boxes whose union is exactly them (the
    reachability sweep's greedy decomposition, ``occupied_boxes``: grow along z, then y, then
    x), for what needs faces and edges of a voxel-only map (the simulated world). None when
    more than ``max_boxes`` would be needed."""
    cells = occupied_boxes(grid.occupied)
    if len(cells) > max_boxes:
        return None
    res = np.asarray(grid.resolution_m, dtype=np.float64)
    origin = np.asarray(grid.origin_m, dtype=np.float64)
    lo = origin + res * cells[:, 0::2]
    hi = origin + res * cells[:, 1::2]
    return tuple(Box((float(a[0]), float(a[1]), float(a[2])),
                     (float(b[0]), float(b[1]), float(b[2])))
                 for a, b in zip(lo, hi, strict=True))


EDGES_PER_BOX = 12


def box_edges(boxes: tuple[Box, ...] | list[Box]) -> tuple[FloatArray, FloatArray]:
    """The 12 edges of every box as two (n, 3) arrays of end points: box ``i``'s are rows
    ``12 i`` to ``12 i + 11`` (``EDGES_PER_BOX``), so a reader can tell which side of an edge
    is solid (its box's middle is the mean of its edges' mid-points)."""
    starts: list[list[float]] = []
    ends: list[list[float]] = []
    for b in boxes:
        lo, hi = b.min_m, b.max_m
        for axis in range(3):
            o1, o2 = [k for k in range(3) if k != axis]
            for v1 in (lo[o1], hi[o1]):
                for v2 in (lo[o2], hi[o2]):
                    s = [0.0, 0.0, 0.0]
                    s[o1], s[o2], s[axis] = v1, v2, lo[axis]
                    e = list(s)
                    e[axis] = hi[axis]
                    starts.append(s)
                    ends.append(e)
    if not starts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64)


# Clearance kept beyond the vehicle radius by the planners: the flown path is never exactly the
# planned one (estimate error, corner rounding, gusts).
CLEARANCE_MARGIN_M = 0.1
# The UAV centre keeps this far inside the map's bounds (a ceiling or an outer wall is there in
# most maps). Small enough that the paper's studio, whose lab flights ran one 0.33 m cell from
# its walls, plans as before.
BOUNDS_MARGIN_M = 0.1


# Maps of at least this many voxels get a bit-packed C-space (``PackedGrid``): 1/8 B per
# voxel instead of 1 B (the 480 M-voxel floor's C-space is 60 MB, not 480 MB). Above
# ``planners.jit.SMALL_MAP_VOXELS``, whose numpy forms read bool grids.
PACKED_MIN_VOXELS = 1 << 23


# Per thread: the daemon asks for C-spaces from more than its planner thread
# (``Planner.inflated_map``), and only the warm-up's own plans are to be packed.
_packing = threading.local()


def pack_every_cspace(on: bool) -> None:
    """Pack every C-space the kernels read that this thread makes, small ones too (the
    warm-up compiles the packed forms on the studio: ``planners.warmup``); a map on the numpy
    forms stays bool."""
    _packing.every = bool(on)


def packs(shape: tuple[int, ...]) -> bool:
    """True when a C-space of this shape is packed (``PACKED_MIN_VOXELS``). A grid one voxel
    thick never is: numpy calls its stride-0 view C-contiguous, so its kernels would be
    another specialisation, compiled on first use (and it is small anyway)."""
    if len(shape) != 3 or int(shape[2]) < 2:
        return False
    voxels = int(shape[0]) * int(shape[1]) * int(shape[2])
    if voxels >= PACKED_MIN_VOXELS:
        return True
    return bool(getattr(_packing, "every", False)) and not small_map(voxels)


def uav_space(grid: OccupancyGrid, vehicle_radius_m: float) -> CSpace:
    """Where the planners may put the UAV centre: a voxel is free only when *every* point of
    it keeps ``vehicle_radius_m + CLEARANCE_MARGIN_M`` from every obstacle voxel (so anywhere
    on a path through free voxels the body clears the obstacles by the margin, not just at
    voxel centres), and its centre lies ``BOUNDS_MARGIN_M`` inside the map. Packed
    (``PackedGrid``) from ``PACKED_MIN_VOXELS`` voxels; the same voxels either way."""
    radius_m = vehicle_radius_m + CLEARANCE_MARGIN_M
    if packs(grid.shape):
        packed = _packed_box_space(grid, radius_m)
        if packed is not None:
            return packed
    inflated = inflate(grid, radius_m, whole_voxel=True)
    _occupy_map_edges(inflated.occupied, inflated.resolution_m, BOUNDS_MARGIN_M)  # inflate's own
    if packs(grid.shape):
        return PackedGrid(pack(inflated.occupied), grid.origin_m, grid.resolution_m,
                          inflated.name)
    return inflated


def _packed_box_space(grid: OccupancyGrid, radius_m: float) -> PackedGrid | None:
    """``uav_space`` of a map rasterised from boxes, made a slab at a time straight into
    bits (``inflate``'s box path and ``_occupy_map_edges`` per slab: no grid-sized bool
    temporary). None when the map is not its boxes (edited since) or has none: the caller
    inflates the voxels and packs them."""
    if not grid.boxes or not math.isfinite(radius_m):
        return None
    diagonal_m = float(np.linalg.norm(grid.max_m - grid.origin_m))
    if not 0.0 < radius_m < diagonal_m:
        return None
    shape = grid.shape
    dims = np.asarray(shape, dtype=np.int64)
    offsets = np.asarray(offset_boxes(inflation_offsets(grid.resolution_m, radius_m,
                                                        whole_voxel=True)), dtype=np.int64)
    ranges = [box_voxel_range(b, grid.origin_m, grid.resolution_m, shape) for b in grid.boxes]
    lo = np.asarray([r[0] for r in ranges], dtype=np.int64).reshape(-1, 3)
    hi = np.asarray([r[1] for r in ranges], dtype=np.int64).reshape(-1, 3)
    solid = np.all(hi > lo, axis=1)
    # every box grown by every offset box (``_grow_boxes``'s slices), as index ranges
    glo = np.maximum(lo[solid][:, None, :] - offsets[None, :, :], 0).reshape(-1, 3)
    ghi = np.minimum(hi[solid][:, None, :] + offsets[None, :, :], dims).reshape(-1, 3)
    edge = [max(0, min(int(np.ceil(BOUNDS_MARGIN_M / float(grid.resolution_m[a]) - 0.5)),
                       shape[a])) for a in range(3)]
    words = np.empty((shape[0], shape[1], words_per_row(shape[2])), dtype=np.uint64)
    for x0, x1 in slabs(shape):
        out = np.zeros((x1 - x0, shape[1], shape[2]), dtype=np.bool_)
        _write_ranges(out, x0, lo, hi)
        if not np.array_equal(out, grid.occupied[x0:x1]):
            return None
        _write_ranges(out, x0, glo, ghi)
        out[:, : edge[1]] = True
        out[:, shape[1] - edge[1]:] = True
        out[:, :, : edge[2]] = True
        out[:, :, shape[2] - edge[2]:] = True
        out[: max(0, min(x1, edge[0]) - x0)] = True
        out[max(0, shape[0] - edge[0] - x0):] = True
        words[x0:x1] = pack_rows(out)
    return PackedGrid(bits_of(words, shape[2]), grid.origin_m, grid.resolution_m,
                      f"{grid.name}+inflated")


def _write_ranges(out: BoolArray, x0: int, lo: IntArray, hi: IntArray) -> None:
    """Set the voxel ranges [lo, hi) that meet the slab ``out`` (first axis from ``x0``)."""
    x1 = x0 + out.shape[0]
    meet = (lo[:, 0] < x1) & (hi[:, 0] > x0) & np.all(hi > lo, axis=1)
    for (a0, a1, a2), (b0, b1, b2) in zip(lo[meet].tolist(), hi[meet].tolist(), strict=True):
        out[max(a0, x0) - x0 : min(b0, x1) - x0, a1:b1, a2:b2] = True


def keep_off_map_edges(inflated: OccupancyGrid, margin_m: float = BOUNDS_MARGIN_M
                       ) -> OccupancyGrid:
    """``inflated`` with every voxel whose centre lies within ``margin_m`` of the map's
    bounds occupied too (slice writes, O(surface))."""
    occ = inflated.occupied.copy()
    _occupy_map_edges(occ, inflated.resolution_m, margin_m)
    return inflated.with_occupied(occ, name=inflated.name)


def _occupy_map_edges(occ: BoolArray, resolution_m: FloatArray, margin_m: float) -> None:
    """Set, in place, every voxel whose centre lies within ``margin_m`` of the grid's bounds."""
    for axis in range(3):
        n = int(np.ceil(margin_m / float(resolution_m[axis]) - 0.5))
        n = max(0, min(n, occ.shape[axis]))
        if n == 0:
            continue
        lo: list[slice] = [slice(None)] * 3
        hi: list[slice] = [slice(None)] * 3
        lo[axis] = slice(0, n)
        hi[axis] = slice(occ.shape[axis] - n, occ.shape[axis])
        occ[tuple(lo)] = True
        occ[tuple(hi)] = True
