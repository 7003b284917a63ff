"""3-D occupancy grid with per-axis (anisotropic) voxels, packed (one bit per voxel) or not,
box rasterisation and box edges. The UAV's configuration space made from a grid (inflation,
margins): ``planners.inflation``.

World frame: metres, x/y horizontal, z up. Voxel (i, j, k) spans
``origin + (i, j, k) * resolution`` to ``origin + (i + 1, j + 1, k + 1) * resolution``;
its centre is at ``origin + (index + 0.5) * resolution``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planners.bits import (
    Bits,
    count_occupied,
    grid_shape_of,
    occupied_at,
    slabs,
    unpack,
    unpack_rows,
    voxel,
    words_of,
)
from planners.boxes import occupied_boxes
from planners.errors import InputError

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


def slabs_equal(a: BoolArray, b: BoolArray, slab_voxels: int = 1 << 22) -> bool:
    """``np.array_equal`` one slab of the first axis at a time (no grid-sized temporary)."""
    if a.shape != b.shape:
        return False
    step = max(1, slab_voxels // max(1, a[0].size))
    return all(np.array_equal(a[i : i + step], b[i : i + step]) for i in range(0, len(a), step))


def rasterise_ranges(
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
    occupied = rasterise_ranges([box_voxel_range(box, origin, res, shape) for box in kept], shape)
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
