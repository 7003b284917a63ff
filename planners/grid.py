"""3-D occupancy grid with per-axis (anisotropic) voxels, box rasterisation and UAV inflation.

World frame: metres, x/y horizontal, z up. Voxel (i, j, k) spans
``origin + (i, j, k) * resolution`` to ``origin + (i + 1, j + 1, k + 1) * resolution``;
its centre is at ``origin + (index + 0.5) * resolution``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

# Voxel-coordinate tolerance: a box face within this many voxels of a voxel boundary counts as
# lying on it, so that a box given as 0.3 m on a 0.1 m grid occupies exactly three voxels even
# though 0.3 / 0.1 = 2.9999999999999996 in binary floating point.
BOUNDARY_EPS_VOXELS = 1e-6


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box obstacle in world metres (``min < max`` on every axis)."""

    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]


@dataclass(frozen=True, slots=True, eq=False)
class OccupancyGrid:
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
        return np.floor(u).astype(np.int64)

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
        grid's upper bound belongs to the last voxel."""
        top = np.asarray(self.shape) - 1
        i, j, k = (int(v) for v in np.minimum(self.world_to_voxel(point_m), top))
        return (i, j, k)

    def is_occupied_at(self, point_m: npt.ArrayLike) -> bool:
        """Occupancy of the voxel containing the point; outside the grid counts as occupied."""
        p = np.asarray(point_m, dtype=np.float64)
        if not bool(self.contains(p)):
            return True
        return bool(self.occupied[self.voxel_of(p)])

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


def box_voxel_range(
    box: Box, origin_m: FloatArray, resolution_m: FloatArray, shape: tuple[int, int, int]
) -> tuple[IntArray, IntArray]:
    """Half-open voxel index range [lo, hi) of the voxels whose interior the box overlaps.

    Faces within ``BOUNDARY_EPS_VOXELS`` of a voxel boundary snap to it, so a box aligned with
    voxel boundaries occupies exactly those voxels despite floating-point round-off.
    """
    u_min = (np.asarray(box.min_m) - origin_m) / resolution_m
    u_max = (np.asarray(box.max_m) - origin_m) / resolution_m
    lo = np.floor(u_min + BOUNDARY_EPS_VOXELS).astype(np.int64)
    hi = np.ceil(u_max - BOUNDARY_EPS_VOXELS).astype(np.int64)
    dims = np.asarray(shape, dtype=np.int64)
    return np.clip(lo, 0, dims), np.clip(hi, 0, dims)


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
    """Rasterise boxes into a grid covering the bounds (rounded to whole voxels)."""
    origin = np.asarray(bounds_min_m, dtype=np.float64)
    res = np.broadcast_to(np.asarray(resolution_m, dtype=np.float64), (3,)).copy()
    extent = (np.asarray(bounds_max_m, dtype=np.float64) - origin) / res
    shape_arr = np.maximum(np.ceil(extent - BOUNDARY_EPS_VOXELS).astype(np.int64), 1)
    shape = (int(shape_arr[0]), int(shape_arr[1]), int(shape_arr[2]))
    occupied = _rasterise([box_voxel_range(box, origin, res, shape) for box in boxes], shape)
    return OccupancyGrid(
        occupied=occupied, origin_m=origin, resolution_m=res, name=name, boxes=tuple(boxes)
    )


def inflation_offsets(resolution_m: FloatArray, radius_m: float, *,
                      whole_voxel: bool = False) -> IntArray:
    """Voxel offsets k whose cube is within ``radius_m`` of a voxel centre (closed ball), or,
    with ``whole_voxel``, of any point of the voxel's cube.

    The distance from a voxel centre to the cube of the voxel at offset k is
    ``|max(|k| - 1/2, 0) * resolution|`` per axis, exactly, for anisotropic voxels too; from
    cube to cube it is ``|max(|k| - 1, 0) * resolution|``.
    """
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
    if radius_m <= 0.0:
        return grid.with_occupied(grid.occupied.copy(), name=name)
    boxes = offset_boxes(inflation_offsets(grid.resolution_m, radius_m,
                                           whole_voxel=whole_voxel))
    shape = grid.shape
    out = np.zeros(shape, dtype=np.bool_)
    if grid.boxes:
        dims = np.asarray(shape, dtype=np.int64)
        ranges = [box_voxel_range(b, grid.origin_m, grid.resolution_m, shape) for b in grid.boxes]
        if np.array_equal(_rasterise(ranges, shape), grid.occupied):
            for lo, hi in ranges:
                if np.any(hi <= lo):
                    continue
                for a, b, h in boxes:
                    g = np.asarray((a, b, h), dtype=np.int64)
                    l2 = np.maximum(lo - g, 0)
                    h2 = np.minimum(hi + g, dims)
                    out[l2[0] : h2[0], l2[1] : h2[1], l2[2] : h2[2]] = True
            return grid.with_occupied(out, name=name)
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


def box_edges(boxes: tuple[Box, ...] | list[Box]) -> tuple[FloatArray, FloatArray]:
    """The 12 edges of every box as two (n, 3) arrays of end points."""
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


def uav_space(grid: OccupancyGrid, vehicle_radius_m: float) -> OccupancyGrid:
    """Where the planners may put the UAV centre: a voxel is free only when *every* point of
    it keeps ``vehicle_radius_m + CLEARANCE_MARGIN_M`` from every obstacle voxel (so anywhere
    on a path through free voxels the body clears the obstacles by the margin, not just at
    voxel centres), and its centre lies ``BOUNDS_MARGIN_M`` inside the map."""
    return keep_off_map_edges(inflate(grid, vehicle_radius_m + CLEARANCE_MARGIN_M,
                                      whole_voxel=True))


def keep_off_map_edges(inflated: OccupancyGrid, margin_m: float = BOUNDS_MARGIN_M
                       ) -> OccupancyGrid:
    """``inflated`` with every voxel whose centre lies within ``margin_m`` of the map's
    bounds occupied too (slice writes, O(surface))."""
    occ = inflated.occupied.copy()
    for axis in range(3):
        n = int(np.ceil(margin_m / float(inflated.resolution_m[axis]) - 0.5))
        n = max(0, min(n, occ.shape[axis]))
        if n == 0:
            continue
        lo: list[slice] = [slice(None)] * 3
        hi: list[slice] = [slice(None)] * 3
        lo[axis] = slice(0, n)
        hi[axis] = slice(occ.shape[axis] - n, occ.shape[axis])
        occ[tuple(lo)] = True
        occ[tuple(hi)] = True
    return inflated.with_occupied(occ, name=inflated.name)
