"""Occupancy grid: box rasterisation on voxel boundaries, world <-> voxel, inflation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.inflation import inflate

# decimal resolutions, as a YAML file gives them
RESOLUTIONS = st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.297, 0.3, 0.33, 0.7, 0.123])


@settings(max_examples=150, deadline=None)
@given(
    res=st.tuples(RESOLUTIONS, RESOLUTIONS, RESOLUTIONS),
    shape=st.tuples(*[st.integers(3, 12)] * 3),
    data=st.data(),
)
def test_a_box_on_voxel_boundaries_occupies_exactly_those_voxels(res, shape, data) -> None:
    lo = [data.draw(st.integers(0, n - 1)) for n in shape]
    hi = [data.draw(st.integers(lo_ + 1, n)) for lo_, n in zip(lo, shape, strict=True)]
    origin = np.asarray([data.draw(st.sampled_from([0.0, -1.3, 2.7])) for _ in range(3)])
    r = np.asarray(res)
    # the metres a user writes: rounded to the micrometre, as in a YAML file
    bmin = tuple(float(np.round(o + i * q, 6)) for o, i, q in zip(origin, lo, r, strict=True))
    bmax = tuple(float(np.round(o + i * q, 6)) for o, i, q in zip(origin, hi, r, strict=True))
    top = tuple(float(np.round(o + n * q, 6)) for o, n, q in zip(origin, shape, r, strict=True))
    g = grid_from_boxes(bounds_min_m=origin, bounds_max_m=top, resolution_m=r,
                        boxes=[Box(bmin, bmax)])
    assert g.shape == tuple(shape)
    expected = np.zeros(shape, dtype=bool)
    expected[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = True
    assert np.array_equal(g.occupied, expected)


def test_a_box_inside_voxels_occupies_every_voxel_it_overlaps() -> None:
    g = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(1, 1, 1), resolution_m=0.1,
                        boxes=[Box((0.15, 0.2, 0.0), (0.31, 0.3, 0.05))])
    assert np.argwhere(g.occupied).tolist() == [[1, 2, 0], [2, 2, 0], [3, 2, 0]]


def test_world_to_voxel_and_back_lands_in_the_same_voxel() -> None:
    g = OccupancyGrid(np.zeros((4, 5, 6), dtype=bool), np.array([1.0, -2.0, 0.5]),
                      np.array([0.33, 0.33, 0.297]))
    idx = np.argwhere(~g.occupied)
    assert np.array_equal(g.world_to_voxel(g.voxel_centre(idx)), idx)
    assert bool(g.contains(g.max_m)) and not bool(g.contains(g.max_m + 1e-9))


def _inflate_brute(occ: np.ndarray, res: np.ndarray, radius: float) -> np.ndarray:
    """A voxel is UAV-blocked when its centre is within ``radius`` of some obstacle voxel
    cube (closed): distance from a point to a box, straight from the definition."""
    out = np.zeros_like(occ)
    cubes = np.argwhere(occ)
    for c in np.argwhere(np.ones_like(occ)):
        p = (c + 0.5) * res
        lo = cubes * res
        hi = lo + res
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        if len(cubes) and np.min(np.sqrt((gap * gap).sum(axis=1))) <= radius + 1e-12:
            out[tuple(c)] = True
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    res=st.tuples(RESOLUTIONS, RESOLUTIONS, RESOLUTIONS),
    radius=st.floats(0.0, 0.8),
)
def test_inflation_matches_the_distance_definition(seed, res, radius) -> None:
    """A voxel map: merged into boxes and grown (few boxes), or dilated voxel by voxel (the
    fallback for many): both the distance definition."""
    from planners import inflation as inflation_module

    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(2, 8, size=3))
    occ = rng.random(shape) < 0.08
    r = np.asarray(res)
    g = OccupancyGrid(occ, np.zeros(3), r)
    want = _inflate_brute(occ, r, radius) | occ
    assert np.array_equal(inflate(g, radius).occupied, want)
    limit = inflation_module.MAX_GROWN_BOXES
    try:
        inflation_module.MAX_GROWN_BOXES = -1  # every voxel map dilated
        assert np.array_equal(inflate(g, radius).occupied, want)
    finally:
        inflation_module.MAX_GROWN_BOXES = limit


def test_zero_radius_inflation_is_the_map_itself() -> None:
    occ = np.zeros((3, 3, 3), dtype=bool)
    occ[1, 1, 1] = True
    g = OccupancyGrid(occ, np.zeros(3), np.full(3, 0.1))
    assert np.array_equal(inflate(g, 0.0).occupied, occ)
