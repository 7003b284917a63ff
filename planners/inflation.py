"""The UAV's configuration space: the map inflated by the vehicle radius (``inflate``,
``uav_space``) and the margins the planners keep from obstacles and from the map's bounds.

A map rasterised from boxes is inflated by growing its boxes (Minkowski sums of boxes are
boxes); a voxel map by merging its voxels into boxes first, or by separable dilation when
they are too many. From ``PACKED_MIN_VOXELS`` voxels ``uav_space`` returns the C-space
packed, one bit per voxel (``planners.grid.PackedGrid``), made a slab at a time.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import numpy.typing as npt

from planners.bits import bits_of, pack, pack_rows, slabs, words_per_row
from planners.boxes import occupied_boxes
from planners.errors import InputError
from planners.grid import (
    BoolArray,
    CSpace,
    FloatArray,
    IntArray,
    OccupancyGrid,
    PackedGrid,
    box_voxel_range,
    rasterise_ranges,
    slabs_equal,
)
from planners.jit import small_map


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


def _grown_ranges(lo: IntArray, hi: IntArray, offsets: list[tuple[int, int, int]],
                  dims: IntArray) -> tuple[IntArray, IntArray]:
    """Every non-empty voxel range [lo, hi) grown by each offset box and cut to the grid
    (Minkowski sums of boxes are boxes), as (m, 3) arrays of index ranges."""
    lo = np.asarray(lo, dtype=np.int64).reshape(-1, 3)
    hi = np.asarray(hi, dtype=np.int64).reshape(-1, 3)
    solid = np.all(hi > lo, axis=1)
    g = np.asarray(offsets, dtype=np.int64).reshape(-1, 3)
    glo = np.maximum(lo[solid][:, None, :] - g[None, :, :], 0).reshape(-1, 3)
    ghi = np.minimum(hi[solid][:, None, :] + g[None, :, :], dims).reshape(-1, 3)
    return glo, ghi


def _write_ranges(out: BoolArray, x0: int, lo: IntArray, hi: IntArray) -> BoolArray:
    """Set the voxel ranges [lo, hi) that meet the slab ``out`` (first axis from ``x0``: 0
    for a whole grid); returns ``out``."""
    x1 = x0 + out.shape[0]
    meet = (lo[:, 0] < x1) & (hi[:, 0] > x0) & np.all(hi > lo, axis=1)
    for (a0, a1, a2), (b0, b1, b2) in zip(lo[meet].tolist(), hi[meet].tolist(), strict=True):
        out[max(a0, x0) - x0 : min(b0, x1) - x0, a1:b1, a2:b2] = True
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
        out = rasterise_ranges(ranges, shape)
        if slabs_equal(out, grid.occupied):
            grown = _grown_ranges(np.asarray([r[0] for r in ranges]),
                                  np.asarray([r[1] for r in ranges]), boxes, dims)
            return grid.with_occupied(_write_ranges(out, 0, *grown), name=name)
        out[...] = False  # the map was edited after rasterising: dilate its voxels
    else:
        # a voxel map (a robot's .npz or .bt): its voxels merged into boxes (compiled, exact
        # union) are grown the same way while they are few; dilated voxel by voxel otherwise
        cells = occupied_boxes(grid.occupied)
        if len(cells) <= MAX_GROWN_BOXES:
            c = cells.astype(np.int64)
            grown = _grown_ranges(c[:, 0::2], c[:, 1::2], boxes, dims)
            return grid.with_occupied(_write_ranges(grid.occupied.copy(), 0, *grown),
                                      name=name)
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
    bits (``inflate``'s box path and ``_occupy_map_edges``, per slab: no grid-sized bool
    temporary). None when the map is not its boxes (edited since) or has none: the caller
    inflates the voxels and packs them."""
    if not grid.boxes or not math.isfinite(radius_m):
        return None
    diagonal_m = float(np.linalg.norm(grid.max_m - grid.origin_m))
    if not 0.0 < radius_m < diagonal_m:
        return None
    shape = grid.shape
    dims = np.asarray(shape, dtype=np.int64)
    offsets = offset_boxes(inflation_offsets(grid.resolution_m, radius_m, whole_voxel=True))
    ranges = [box_voxel_range(b, grid.origin_m, grid.resolution_m, shape) for b in grid.boxes]
    lo = np.asarray([r[0] for r in ranges], dtype=np.int64).reshape(-1, 3)
    hi = np.asarray([r[1] for r in ranges], dtype=np.int64).reshape(-1, 3)
    glo, ghi = _grown_ranges(lo, hi, offsets, dims)
    words = np.empty((shape[0], shape[1], words_per_row(shape[2])), dtype=np.uint64)
    for x0, x1 in slabs(shape):
        out = _write_ranges(np.zeros((x1 - x0, shape[1], shape[2]), dtype=np.bool_), x0, lo, hi)
        if not np.array_equal(out, grid.occupied[x0:x1]):
            return None
        _write_ranges(out, x0, glo, ghi)
        _occupy_map_edges(out, grid.resolution_m, BOUNDS_MARGIN_M, shape=shape, x0=x0)
        words[x0:x1] = pack_rows(out)
    return PackedGrid(bits_of(words, shape[2]), grid.origin_m, grid.resolution_m,
                      f"{grid.name}+inflated")


def keep_off_map_edges(inflated: OccupancyGrid, margin_m: float = BOUNDS_MARGIN_M
                       ) -> OccupancyGrid:
    """``inflated`` with every voxel whose centre lies within ``margin_m`` of the map's
    bounds occupied too (slice writes, O(surface))."""
    occ = inflated.occupied.copy()
    _occupy_map_edges(occ, inflated.resolution_m, margin_m)
    return inflated.with_occupied(occ, name=inflated.name)


def _occupy_map_edges(occ: BoolArray, resolution_m: FloatArray, margin_m: float, *,
                      shape: tuple[int, int, int] | None = None, x0: int = 0) -> None:
    """Set, in place, every voxel whose centre lies within ``margin_m`` of the grid's bounds;
    ``occ`` the whole grid, or (``shape``, ``x0``) the slab of a grid of ``shape`` whose
    first row is row ``x0``."""
    full = occ.shape if shape is None else shape
    for axis in range(3):
        n = int(np.ceil(margin_m / float(resolution_m[axis]) - 0.5))
        n = max(0, min(n, int(full[axis])))
        if n == 0:
            continue
        off = x0 if axis == 0 else 0
        lo: list[slice] = [slice(None)] * 3
        hi: list[slice] = [slice(None)] * 3
        lo[axis] = slice(0, max(0, n - off))
        hi[axis] = slice(max(0, int(full[axis]) - n - off), None)
        occ[tuple(lo)] = True
        occ[tuple(hi)] = True
