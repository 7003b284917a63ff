"""Exact segment checks and straight-tether reachability against independent references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from planners.collision import segment_is_free, segments_are_free
from planners.grid import OccupancyGrid
from planners.raycast import straight_reachable, straight_reachable_walk
from tests.planners.refs import sampled_hit, segment_blocked_ref

SEEDS = st.integers(0, 2**32 - 1)


def _random_grid(rng: np.random.Generator, max_side: int = 8) -> OccupancyGrid:
    shape = tuple(int(v) for v in rng.integers(1, max_side + 1, size=3))
    occ = rng.random(shape) < rng.uniform(0.0, 0.35)
    res = rng.choice([0.1, 0.25, 0.297, 0.33, 1.0], size=3)
    origin = rng.choice([0.0, -1.0, 2.5], size=3)
    return OccupancyGrid(occ, origin.astype(float), res.astype(float))


def _random_point_u(rng: np.random.Generator, shape: tuple[int, ...], kind: int) -> np.ndarray:
    """A point in voxel units: generic, on the 1/2 lattice (centres, faces, edges, corners),
    or a mix per axis; sometimes slightly outside the grid."""
    n = np.asarray(shape, dtype=float)
    u = rng.uniform(-0.2, 1.2, size=3) * n if rng.random() < 0.1 else rng.uniform(0, 1, 3) * n
    if kind == 1:
        u = np.round(u * 2.0) / 2.0
    elif kind == 2:
        u = np.where(rng.random(3) < 0.5, np.round(u * 2.0) / 2.0, u)
    return u


def _to_world(g: OccupancyGrid, u: np.ndarray) -> np.ndarray:
    return g.origin_m + u * g.resolution_m


@settings(max_examples=300, deadline=None)
@given(seed=SEEDS)
def test_segment_checks_are_symmetric(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng)
    kind = int(rng.integers(0, 3))
    a = _to_world(g, _random_point_u(rng, g.shape, kind))
    b = _to_world(g, _random_point_u(rng, g.shape, kind))
    assert segment_is_free(g, a, b) == segment_is_free(g, b, a)


@settings(max_examples=300, deadline=None)
@given(seed=SEEDS)
def test_segment_checks_equal_an_exact_slab_reference(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng)
    kind = int(rng.integers(0, 3))
    ua = _random_point_u(rng, g.shape, kind)
    ub = _random_point_u(rng, g.shape, kind)
    free = segment_is_free(g, _to_world(g, ua), _to_world(g, ub))
    assert free == (not segment_blocked_ref(g.occupied, ua, ub)), (ua.tolist(), ub.tolist())


@settings(max_examples=200, deadline=None)
@given(seed=SEEDS)
def test_dense_sampling_inside_an_obstacle_implies_the_walk_reports_a_hit(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng)
    ua = _random_point_u(rng, g.shape, 0)
    ub = _random_point_u(rng, g.shape, 0)
    free = segment_is_free(g, _to_world(g, ua), _to_world(g, ub))
    if sampled_hit(g.occupied, ua, ub):
        n = np.asarray(g.shape)
        outside = any(np.any(u < 0) or np.any(u > n) for u in (ua, ub))
        event("sampled hit: " + ("an end outside the grid" if outside else "inside an obstacle"))
        assert not free
        assert segment_blocked_ref(g.occupied, ua, ub)
    else:
        # no evidence either way from sampling (it misses thin clips): the exact reference
        # decides, and the walk must agree with it
        blocked = segment_blocked_ref(g.occupied, ua, ub)
        event("no sample inside: " + ("blocked (a clip)" if blocked else "free"))
        assert free == (not blocked), (ua.tolist(), ub.tolist())


def test_a_corner_clip_that_sampling_misses_is_a_hit() -> None:
    occ = np.zeros((3, 3, 1), dtype=bool)
    occ[1, 1, 0] = True
    g = OccupancyGrid(occ, np.zeros(3), np.ones(3))
    # the line x + y = 2 + 1e-5 cuts the corner (1, 1) of voxel (1, 1) by 1e-5 voxels
    a, b = np.array([0.5, 1.50001, 0.5]), np.array([1.50001, 0.5, 0.5])
    assert not sampled_hit(occ, a, b)
    assert segment_blocked_ref(occ, a, b)
    assert not segment_is_free(g, a, b)
    assert segment_is_free(g, a - (0, 2e-5, 0), b - (2e-5, 0, 0))  # just past the corner


def test_sliding_along_an_obstacle_surface_is_free_but_through_its_inside_is_not() -> None:
    occ = np.zeros((6, 6, 6), dtype=bool)
    occ[2:4, 2:4, 0:4] = True  # a 2 x 2 x 4 pillar
    g = OccupancyGrid(occ, np.zeros(3), np.ones(3))
    assert segment_is_free(g, (0.5, 2.0, 1.5), (5.5, 2.0, 1.5))  # along its outer face
    assert segment_is_free(g, (0.5, 2.0, 4.0), (5.5, 2.0, 4.0))  # along its top edge
    assert not segment_is_free(g, (0.5, 3.0, 1.5), (5.5, 3.0, 1.5))  # face inside the pillar
    assert not segment_is_free(g, (3.0, 3.0, 0.5), (3.0, 3.0, 5.5))  # edge inside the pillar
    assert not segment_is_free(g, (0.5, 0.5, 0.5), (6.5, 0.5, 0.5))  # leaves the grid


def test_batch_checks_equal_single_checks() -> None:
    rng = np.random.default_rng(3)
    g = _random_grid(rng, 10)
    a = _to_world(g, rng.uniform(0, 1, (500, 3)) * np.asarray(g.shape))
    b = _to_world(g, rng.uniform(0, 1, (500, 3)) * np.asarray(g.shape))
    batch = segments_are_free(g, a, b)
    assert batch.tolist() == [segment_is_free(g, p, q) for p, q in zip(a, b, strict=True)]


def _reach_brute(g: OccupancyGrid, free: np.ndarray, reel: np.ndarray, length: float):
    """One independent slab check per voxel centre."""
    out = np.zeros_like(free)
    ur = (reel - g.origin_m) / g.resolution_m
    for c in np.argwhere(free):
        centre = g.voxel_centre(c)
        if np.linalg.norm(centre - reel) > length:
            continue
        out[tuple(c)] = not segment_blocked_ref(g.occupied, ur, c + 0.5)
    return out


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_reachability_equals_a_brute_force_check_per_voxel(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng, 6)
    free = ~g.occupied & (rng.random(g.shape) < 0.9)
    reel = _to_world(g, _random_point_u(rng, g.shape, int(rng.integers(0, 3))))
    length = float(rng.uniform(0.2, 8.0))
    got = straight_reachable(g, free, reel, length)
    assert np.array_equal(got, _reach_brute(g, free, reel, length))


@settings(max_examples=150, deadline=None)
@given(seed=SEEDS)
def test_the_box_sweep_equals_the_walk_on_every_voxel(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng, 14)
    free = rng.random(g.shape) < 0.9
    reel = _to_world(g, _random_point_u(rng, g.shape, int(rng.integers(0, 3))))
    length = float(rng.uniform(0.2, 20.0))
    boxes = straight_reachable(g, free, reel, length, method="boxes")
    walk = straight_reachable_walk(g, free, reel, length)
    assert np.array_equal(boxes, walk)


def test_the_box_sweep_equals_the_walk_on_a_box_world_with_the_reel_on_voxel_lattices() -> None:
    from planners.grid import Box, grid_from_boxes

    rng = np.random.default_rng(7)
    boxes = []
    for _ in range(25):
        lo = rng.uniform(0, 5.5, size=3).round(1)
        boxes.append(Box(tuple(lo), tuple(lo + rng.uniform(0.1, 1.5, size=3).round(1))))
    g = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(6, 6, 3), resolution_m=0.1,
                        boxes=boxes)
    free = ~g.occupied
    for reel in ([3.05, 3.05, 0.05], [3.0, 3.0, 0.0], [0.0, 0.0, 0.0], [1.23, 4.56, 0.78]):
        got = straight_reachable(g, free, np.asarray(reel), 100.0, method="boxes")
        assert np.array_equal(got, straight_reachable_walk(g, free, np.asarray(reel), 100.0))


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_adding_an_obstacle_never_grows_the_reachable_set(seed) -> None:
    rng = np.random.default_rng(seed)
    g = _random_grid(rng, 10)
    free = ~g.occupied
    reel = _to_world(g, _random_point_u(rng, g.shape, 0))
    before = straight_reachable(g, free, reel, 50.0)
    occ = g.occupied.copy()
    lo = [int(rng.integers(0, n)) for n in g.shape]
    hi = [int(rng.integers(a + 1, n + 1)) for a, n in zip(lo, g.shape, strict=True)]
    occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = True
    after = straight_reachable(g.with_occupied(occ), free & ~occ, reel, 50.0)
    assert not np.any(after & ~before)


def test_a_reel_outside_the_grid_reaches_nothing() -> None:
    g = OccupancyGrid(np.zeros((4, 4, 4), dtype=bool), np.zeros(3), np.ones(3))
    got = straight_reachable(g, np.ones((4, 4, 4), dtype=bool), np.array([-1.0, 0, 0]), 99.0)
    assert not got.any()


def test_a_mismatched_uav_free_shape_is_misuse() -> None:
    g = OccupancyGrid(np.zeros((4, 4, 4), dtype=bool), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="shape"):
        straight_reachable(g, np.ones((4, 4, 3), dtype=bool), np.zeros(3), 1.0)
