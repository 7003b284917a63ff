"""The paper's reachable-space reduction by ray casting from the tether reel: the UAV-free
voxels whose centre the reel sees along a straight tether within its length.

Sight lines use the exact voxel walk of ``planners.collision`` (touching an obstacle's surface
is allowed; crossing its interior or leaving the grid is not).
"""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt

from planners.bits import (
    Bits,
    Occupancy,
    count_occupied,
    grid_shape_of,
    is_packed,
    set_voxel,
    voxel,
    zeros,
)
from planners.boxes import occupied_boxes
from planners.collision import walk_hits, walks_hit_numpy
from planners.grid import BoolArray, FloatArray, OccupancyGrid
from planners.jit import kernel, num_threads, prange, serial_and_parallel, small_map, threads_pay

# Box faces are moved by this many voxels to get a set of rays surely clear of a box (grown
# box) and one surely blocked by it (shrunk box); rays in between are walked exactly. It is far
# above the float error of the interval arithmetic (~1e-13 voxels) and the walk's own
# tolerances (1e-9), and far below anything geometric (the smallest box is one voxel).
_BOX_MARGIN = 1e-6
# Angular bins of the candidate-box index around the reel (per column, only the boxes whose
# angular span from the reel covers the column's bin are tested).
_ANGLE_BINS = 2048
# Maps smaller than this are swept on one thread: starting a parallel region costs more there.
PARALLEL_MIN_VOXELS = 1 << 20
# Voxel-walk step cost relative to one candidate (box, column) interval test, for choosing
# between the box sweep and the plain walk (measured on the warehouse, order of magnitude).
_WALK_STEP_COST = 0.15


@kernel(nogil=True)
def _angle_bins(
    boxes: npt.NDArray[np.int32], ur0: float, ur1: float, n_bins: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
    """CSR index angular bin -> boxes whose (slightly grown) footprint the reel sees in that
    direction; a footprint containing the reel goes into every bin."""
    nb = boxes.shape[0]
    width = 2.0 * np.pi / n_bins
    lo_bin = np.empty(nb, dtype=np.int64)
    hi_bin = np.empty(nb, dtype=np.int64)
    m = 1e-3
    for b in range(nb):
        x0 = boxes[b, 0] - m
        x1 = boxes[b, 1] + m
        y0 = boxes[b, 2] - m
        y1 = boxes[b, 3] + m
        if x0 <= ur0 <= x1 and y0 <= ur1 <= y1:
            lo_bin[b] = 0
            hi_bin[b] = n_bins - 1
            continue
        ac = np.arctan2(0.5 * (y0 + y1) - ur1, 0.5 * (x0 + x1) - ur0)
        rmin = np.inf
        rmax = -np.inf
        for cx in (x0, x1):
            for cy in (y0, y1):
                a = np.arctan2(cy - ur1, cx - ur0) - ac
                if a > np.pi:
                    a -= 2.0 * np.pi
                elif a < -np.pi:
                    a += 2.0 * np.pi
                rmin = min(rmin, a)
                rmax = max(rmax, a)
        lo_bin[b] = int(np.floor((ac + rmin + np.pi) / width)) - 1
        hi_bin[b] = int(np.floor((ac + rmax + np.pi) / width)) + 1
        if hi_bin[b] - lo_bin[b] >= n_bins:
            lo_bin[b] = 0
            hi_bin[b] = n_bins - 1
    counts = np.zeros(n_bins + 1, dtype=np.int64)
    for b in range(nb):
        for q in range(lo_bin[b], hi_bin[b] + 1):
            counts[(q % n_bins) + 1] += 1
    for q in range(n_bins):
        counts[q + 1] += counts[q]
    fill = counts[:-1].copy()
    members = np.empty(counts[n_bins], dtype=np.int32)
    for b in range(nb):
        for q in range(lo_bin[b], hi_bin[b] + 1):
            qq = q % n_bins
            members[fill[qq]] = b
            fill[qq] += 1
    return counts, members


@kernel(nogil=True, inline="always")
def _z_span(
    rx: float, ry: float, rz: float, dx: float, dy: float,
    x0: float, x1: float, y0: float, y1: float, z0: float, z1: float,
) -> tuple[bool, float, float]:
    """Open interval of target heights z at the column (rx + dx, ry + dy) whose segment from
    the reel (rx, ry, rz) crosses the open box; (False, ., .) when none does.

    The horizontal crossing (t0, t1) of the footprint does not depend on z; the height at t is
    rz + t (z - rz), so the set of blocked z is the image of (z0, z1) x (t0, t1) under
    z = rz + (h - rz) / t, an open interval with its ends at the rectangle's corners."""
    lo = 0.0
    hi = 1.0
    if dx == 0.0:
        if not (x0 < rx < x1):
            return False, 0.0, 0.0
    else:
        ta = (x0 - rx) / dx
        tb = (x1 - rx) / dx
        if ta > tb:
            ta, tb = tb, ta
        lo = max(lo, ta)
        hi = min(hi, tb)
    if dy == 0.0:
        if not (y0 < ry < y1):
            return False, 0.0, 0.0
    else:
        ta = (y0 - ry) / dy
        tb = (y1 - ry) / dy
        if ta > tb:
            ta, tb = tb, ta
        lo = max(lo, ta)
        hi = min(hi, tb)
    if lo >= hi:
        return False, 0.0, 0.0
    a = z0 - rz
    b = z1 - rz
    if lo <= 0.0:
        if a < 0.0 < b:
            return True, -np.inf, np.inf
        if a >= 0.0:
            return True, rz + a / hi, np.inf
        return True, -np.inf, rz + b / hi
    v0 = rz + a / lo
    v1 = rz + a / hi
    v2 = rz + b / lo
    v3 = rz + b / hi
    return True, min(min(v0, v1), min(v2, v3)), max(max(v0, v1), max(v2, v3))


@kernel(nogil=True, inline="always")
def _k_range(zmin: float, zmax: float, n2: int) -> tuple[int, int]:
    """Half-open range of k whose centre k + 0.5 lies in the open interval (zmin, zmax)."""
    lo = max(zmin - 0.5, -1.0)
    hi = min(zmax - 0.5, float(n2))
    k0 = int(np.floor(lo)) + 1
    k1 = int(np.ceil(hi))
    return max(k0, 0), min(k1, n2)


@kernel(nogil=True)
def _sweep_row(
    i: int,
    occ: BoolArray,
    uav_free: Occupancy,
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    max_length_m: float,
    boxes: npt.NDArray[np.int32],
    bin_start: npt.NDArray[np.int64],
    bin_members: npt.NDArray[np.int32],
    out: Occupancy,
) -> None:
    """Exact reachability column by column: every box's shadow on a column of voxel centres
    is one interval (``_z_span``); centres inside the shrunk box's interval are blocked,
    centres outside the grown box's interval are clear of it, and the few in between (rays
    that graze a box within ``_BOX_MARGIN``) get the exact walk, so the answer is the walk's."""
    n0, n1, n2 = occ.shape
    rx = (reel[0] - origin[0]) / res[0]
    ry = (reel[1] - origin[1]) / res[1]
    rz = (reel[2] - origin[2]) / res[2]
    max2 = max_length_m * max_length_m
    n_bins = bin_start.shape[0] - 1
    width = 2.0 * np.pi / n_bins
    e = _BOX_MARGIN
    state = np.empty(n2, dtype=np.int8)  # 0 clear, 1 walk, 2 blocked
    wx = (i + 0.5) * res[0] + origin[0] - reel[0]
    for j in range(n1):
        wy = (j + 0.5) * res[1] + origin[1] - reel[1]
        h2 = wx * wx + wy * wy
        if h2 > max2:
            continue
        any_free = False
        for k in range(n2):
            if voxel(uav_free, i, j, k):
                any_free = True
                break
        if not any_free:
            continue
        dx = i + 0.5 - rx
        dy = j + 0.5 - ry
        state[:] = 0
        q = int(np.floor((np.arctan2(dy, dx) + np.pi) / width)) % n_bins
        for m in range(bin_start[q], bin_start[q + 1]):
            b = bin_members[m]
            x0 = float(boxes[b, 0])
            x1 = float(boxes[b, 1])
            y0 = float(boxes[b, 2])
            y1 = float(boxes[b, 3])
            z0 = float(boxes[b, 4])
            z1 = float(boxes[b, 5])
            hit, zlo, zhi = _z_span(
                rx, ry, rz, dx, dy, x0 - e, x1 + e, y0 - e, y1 + e, z0 - e, z1 + e
            )
            if not hit:
                continue
            ka, kb = _k_range(zlo, zhi, n2)
            if ka >= kb:
                continue
            hit, slo, shi = _z_span(
                rx, ry, rz, dx, dy, x0 + e, x1 - e, y0 + e, y1 - e, z0 + e, z1 - e
            )
            sa, sb = ka, ka
            if hit:
                sa, sb = _k_range(slo, shi, n2)
                sa = max(sa, ka)
                sb = max(min(sb, kb), sa)
            for k in range(sa, sb):
                state[k] = 2
            for k in range(ka, sa):
                if state[k] == 0:
                    state[k] = 1
            for k in range(sb, kb):
                if state[k] == 0:
                    state[k] = 1
        for k in range(n2):
            if state[k] == 2 or not voxel(uav_free, i, j, k):
                continue
            wz = (k + 0.5) * res[2] + origin[2] - reel[2]
            if h2 + wz * wz > max2:
                continue
            if state[k] == 0 or not walk_hits(occ, rx, ry, rz, i + 0.5, j + 0.5, k + 0.5):
                set_voxel(out, i, j, k)


def _reachable_sweep_kernel(
    occ: BoolArray,
    uav_free: Occupancy,
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    max_length_m: float,
    boxes: npt.NDArray[np.int32],
    bin_start: npt.NDArray[np.int64],
    bin_members: npt.NDArray[np.int32],
    out: Occupancy,
) -> None:
    """The column sweep into ``out`` (all clear), rows of the grid shared among threads (on
    one in its serial form): a row's voxels (and words) are its thread's alone."""
    for i in prange(occ.shape[0]):
        _sweep_row(i, occ, uav_free, origin, res, reel, max_length_m, boxes, bin_start,
                   bin_members, out)


_reachable_sweep_serial, _reachable_sweep = serial_and_parallel(_reachable_sweep_kernel)


def _reachable_kernel(
    occ: BoolArray,
    uav_free: Occupancy,
    origin: FloatArray,
    res: FloatArray,
    reel: FloatArray,
    max_length_m: float,
    out: Occupancy,
) -> None:
    """Reference: one exact walk per UAV-free voxel within the tether length, into ``out``
    (all clear)."""
    n0, n1, n2 = occ.shape
    ur0 = (reel[0] - origin[0]) / res[0]
    ur1 = (reel[1] - origin[1]) / res[1]
    ur2 = (reel[2] - origin[2]) / res[2]
    max2 = max_length_m * max_length_m
    for i in prange(n0):
        for j in range(n1):
            for k in range(n2):
                if not voxel(uav_free, i, j, k):
                    continue
                dx = (i + 0.5) * res[0] + origin[0] - reel[0]
                dy = (j + 0.5) * res[1] + origin[1] - reel[1]
                dz = (k + 0.5) * res[2] + origin[2] - reel[2]
                if dx * dx + dy * dy + dz * dz > max2:
                    continue
                if not walk_hits(occ, ur0, ur1, ur2, i + 0.5, j + 0.5, k + 0.5):
                    set_voxel(out, i, j, k)


_reachable_walk_serial, _reachable_walk_parallel = serial_and_parallel(_reachable_kernel)


def _reachable_walk(
    occ: BoolArray, uav_free: Occupancy, origin: FloatArray, res: FloatArray,
    reel: FloatArray, max_length_m: float,
) -> Occupancy:
    """``_reachable_kernel`` on one thread where the walks (voxels times their length in
    voxels, about) are too few for threads to pay; on a small map, its rays in one batch.
    The answer in ``uav_free``'s layout (bool or ``Bits``)."""
    if small_map(occ.size) and not is_packed(uav_free):  # the numpy forms read bool grids
        return _reachable_rays(occ, cast(BoolArray, uav_free), origin, res, reel,
                               max_length_m)
    walks = occ.size * float(np.cbrt(occ.size))
    kernel = _reachable_walk_parallel if threads_pay(walks) else _reachable_walk_serial
    out = _empty_like(uav_free)
    kernel(occ, uav_free, origin, res, reel, max_length_m, out)
    return out


def _empty_like(uav_free: Occupancy) -> Occupancy:
    """An all-clear answer in ``uav_free``'s layout."""
    if is_packed(uav_free):
        return zeros(grid_shape_of(uav_free))
    return np.zeros(uav_free.shape, dtype=np.bool_)


def _reachable_rays(
    occ: BoolArray, uav_free: BoolArray, origin: FloatArray, res: FloatArray,
    reel: FloatArray, max_length_m: float,
) -> BoolArray:
    """``_reachable_kernel``'s answer from its rays put to ``walks_hit_numpy`` as one batch: the
    same voxels, the same length test and the same walk endpoints, in the same arithmetic."""
    i, j, k = np.nonzero(uav_free)
    dx = (i + 0.5) * res[0] + origin[0] - reel[0]
    dy = (j + 0.5) * res[1] + origin[1] - reel[1]
    dz = (k + 0.5) * res[2] + origin[2] - reel[2]
    near = ~(dx * dx + dy * dy + dz * dz > max_length_m * max_length_m)
    i, j, k = i[near], j[near], k[near]
    ur = (reel - origin) / res
    ua = np.ascontiguousarray(np.broadcast_to(ur, (len(i), 3)))
    ub = np.ascontiguousarray(np.stack([i + 0.5, j + 0.5, k + 0.5], axis=1))
    seen = ~walks_hit_numpy(occ, ua, ub)
    out = np.zeros(occ.shape, dtype=np.bool_)
    out[i[seen], j[seen], k[seen]] = True
    return out


def straight_reachable_walk(
    obstacles: OccupancyGrid,
    uav_free: BoolArray,
    tether_origin_m: npt.ArrayLike,
    max_tether_length_m: float,
) -> BoolArray:
    """``straight_reachable`` by one exact voxel walk per voxel (the brute-force reference)."""
    reel = np.ascontiguousarray(tether_origin_m, dtype=np.float64)
    out = _reachable_walk(
        np.ascontiguousarray(obstacles.occupied, dtype=np.bool_),
        np.ascontiguousarray(uav_free, dtype=np.bool_),
        np.ascontiguousarray(obstacles.origin_m, dtype=np.float64),
        np.ascontiguousarray(obstacles.resolution_m, dtype=np.float64),
        reel,
        float(max_tether_length_m),
    )
    return cast(BoolArray, out)


def straight_reachable(
    obstacles: OccupancyGrid,
    uav_free: BoolArray,
    tether_origin_m: npt.ArrayLike,
    max_tether_length_m: float,
    *,
    method: str = "auto",
) -> BoolArray:
    """The paper's reduced reachable space: UAV-free voxels whose centre the reel sees along a
    straight tether (no obstacle interior crossed) within the tether length (metres).

    Exact: equal, voxel for voxel, to one Amanatides-Woo walk per voxel
    (``straight_reachable_walk``). ``method="boxes"`` decomposes the obstacles into boxes and
    sweeps each column of voxels with one shadow interval per box, walking only rays that
    graze a box; ``"walk"`` walks every voxel; ``"auto"`` estimates both costs and picks one.
    A reel outside the grid always walks (every segment then leaves the grid: blocked).
    """
    free = np.ascontiguousarray(uav_free, dtype=np.bool_)
    out = _straight_reachable(obstacles, free, tether_origin_m, max_tether_length_m, method)
    return cast(BoolArray, out)


def straight_reachable_bits(
    obstacles: OccupancyGrid,
    uav_free: Bits,
    tether_origin_m: npt.ArrayLike,
    max_tether_length_m: float,
    *,
    method: str = "auto",
) -> Bits:
    """``straight_reachable`` with the UAV-free space and the answer packed
    (``planners.bits``): 1/8 B per voxel each, for a large map."""
    out = _straight_reachable(obstacles, uav_free, tether_origin_m, max_tether_length_m,
                              method)
    return cast(Bits, out)


def _straight_reachable(
    obstacles: OccupancyGrid, free: Occupancy, tether_origin_m: npt.ArrayLike,
    max_tether_length_m: float, method: str,
) -> Occupancy:
    occ = np.ascontiguousarray(obstacles.occupied, dtype=np.bool_)
    if grid_shape_of(free) != occ.shape:
        raise ValueError(f"uav_free has shape {grid_shape_of(free)}, the map {occ.shape}")
    origin = np.ascontiguousarray(obstacles.origin_m, dtype=np.float64)
    res = np.ascontiguousarray(obstacles.resolution_m, dtype=np.float64)
    reel = np.ascontiguousarray(tether_origin_m, dtype=np.float64)
    length = float(max_tether_length_m)
    u_reel = (reel - origin) / res
    inside = bool(np.all(u_reel >= 0.0) and np.all(u_reel <= np.asarray(occ.shape)))
    if method not in ("auto", "boxes", "walk"):
        raise ValueError(f"method: unknown '{method}'; expected auto, boxes or walk")
    if method == "walk" or not inside or (method == "auto" and small_map(occ.size)):
        return _reachable_walk(occ, free, origin, res, reel, length)
    boxes = occupied_boxes(occ, threads=num_threads())
    bin_start, members = _angle_bins(boxes, float(u_reel[0]), float(u_reel[1]), _ANGLE_BINS)
    if method == "auto":
        n0, n1, n2 = occ.shape
        columns_per_bin = n0 * n1 / _ANGLE_BINS
        sweep_cost = len(members) * columns_per_bin + occ.size * 0.05
        free_voxels = (count_occupied(cast(Bits, free)) if is_packed(free)
                       else int(np.count_nonzero(free)))
        walk_cost = free_voxels * (n0 + n1 + n2) / 3 * _WALK_STEP_COST
        if walk_cost < sweep_cost:
            return _reachable_walk(occ, free, origin, res, reel, length)
    sweep = _reachable_sweep_serial if occ.size < PARALLEL_MIN_VOXELS else _reachable_sweep
    out = _empty_like(free)
    sweep(occ, free, origin, res, reel, length, boxes, bin_start, members, out)
    return out
