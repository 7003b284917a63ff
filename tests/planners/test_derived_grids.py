"""What the planners derive from the occupancy, made without grid-sized temporaries, equals
its plain definition on a generated building floor."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from bench.building import BUILDING_REEL_M, building
from planners.grid import OccupancyGrid
from planners.inflation import (
    BOUNDS_MARGIN_M,
    CLEARANCE_MARGIN_M,
    inflate,
    keep_off_map_edges,
    uav_space,
)
from planners.raycast import straight_reachable, straight_reachable_walk
from planners.validity import CLEARANCE_MAX_CELLS, clearance_map

RADIUS_M = 0.15


def _floor() -> OccupancyGrid:
    return building(0.25)  # 200 x 200 x 12


def test_uav_space_marks_the_edges_of_its_own_inflation() -> None:
    g = _floor()
    r = RADIUS_M + CLEARANCE_MARGIN_M
    want = keep_off_map_edges(inflate(g, r, whole_voxel=True), BOUNDS_MARGIN_M).occupied
    assert np.array_equal(uav_space(g, RADIUS_M).occupied, want)


def test_a_map_edited_after_rasterising_is_dilated_voxel_by_voxel() -> None:
    g = _floor()
    edited = g.occupied.copy()
    edited[50:53, 60:62, 3:5] = True
    with_boxes = OccupancyGrid(edited, g.origin_m, g.resolution_m, boxes=g.boxes)
    voxels_only = OccupancyGrid(edited.copy(), g.origin_m, g.resolution_m)
    assert np.array_equal(inflate(with_boxes, 0.3).occupied, inflate(voxels_only, 0.3).occupied)


def test_clearance_map_coarsens_as_a_padded_block_any() -> None:
    occ = uav_space(_floor(), RADIUS_M).occupied
    g = OccupancyGrid(occ, np.zeros(3), np.full(3, 0.25))
    clear, cell_m = clearance_map(g)
    b = max(1, int(np.ceil((occ.size / CLEARANCE_MAX_CELLS) ** (1.0 / 3.0))))
    shape = tuple(-(-n // b) for n in occ.shape)
    padded = np.zeros(tuple(n * b for n in shape), dtype=np.bool_)
    padded[: occ.shape[0], : occ.shape[1], : occ.shape[2]] = occ
    coarse = padded.reshape(shape[0], b, shape[1], b, shape[2], b).any(axis=(1, 3, 5))
    edt = ndimage.distance_transform_edt(~coarse, sampling=cell_m)
    diag = float(np.sqrt(np.sum(cell_m * cell_m)))
    assert b > 1 and np.array_equal(clear, edt - diag * (1.0 + 1e-6))


def test_straight_reachability_on_the_floor_is_the_walk() -> None:
    g = _floor()
    free = ~uav_space(g, RADIUS_M).occupied
    fast = straight_reachable(g, free, BUILDING_REEL_M, 80.0)
    assert fast.any() and np.array_equal(fast, straight_reachable_walk(g, free, BUILDING_REEL_M,
                                                                       80.0))
