"""Reachable space of the contact planner: exact where the reel sees, within the documented
bound of the true geodesic elsewhere, never optimistic, monotone in the obstacles."""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missiond.mission import data_dir, load_mission
from planners.grid import Box, grid_from_boxes
from planners.inflation import inflate
from planners.raycast import straight_reachable
from planners.reach_contact import NEIGHBOUR_METRIC_RATIO, contact_reachable, tether_distance_m
from tests.conftest import small_map_forms


def _pillar(res: float = 0.25):  # type: ignore[no-untyped-def]
    return grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(10, 10, 4), resolution_m=res,
                           boxes=[Box((4, 4, 0), (6, 6, 4))])


def _crosses_square(p: np.ndarray, q: np.ndarray, lo: float, hi: float) -> bool:
    """2-D segment through the open square (lo, hi)^2 (slab method)."""
    d = q - p
    t0, t1 = 0.0, 1.0
    for ax in range(2):
        if abs(d[ax]) < 1e-15:
            if not (lo < p[ax] < hi):
                return False
            continue
        ta, tb = sorted(((lo - p[ax]) / d[ax], (hi - p[ax]) / d[ax]))
        t0, t1 = max(t0, ta), min(t1, tb)
        if t1 - t0 <= 1e-12:
            return False
    return True


def _geodesic_around_pillar(reel: np.ndarray, target: np.ndarray) -> float:
    """Exact shortest path around a full-height prism: the 2-D visibility-graph geodesic in
    xy (through the square's corners), unrolled with the height difference."""
    pts = [reel[:2], target[:2], *(np.asarray(c, float) for c in itertools.product((4, 6), (4, 6)))]
    best = {0: 0.0}
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if i == 1:
            return float(np.hypot(d, target[2] - reel[2]))
        if d > best.get(i, np.inf):
            continue
        for j in range(len(pts)):
            if j != i and not _crosses_square(pts[i], pts[j], 4.0, 6.0):
                nd = d + float(np.linalg.norm(pts[j] - pts[i]))
                if nd < best.get(j, np.inf):
                    best[j] = nd
                    heapq.heappush(heap, (nd, j))
    return np.inf


def test_distances_are_exact_in_view_and_within_the_bound_behind_the_pillar() -> None:
    grid = _pillar()
    reel = np.array([1.0, 5.1, 0.3])
    dist = tether_distance_m(grid, reel, 100.0)
    visible = straight_reachable(grid, ~grid.occupied, reel, 100.0)
    idx = np.argwhere(~grid.occupied)
    centres = grid.voxel_centre(idx)
    est = dist[tuple(idx.T)]
    exact = np.asarray([_geodesic_around_pillar(reel, c) for c in centres])
    vis = visible[tuple(idx.T)]
    np.testing.assert_allclose(est[vis], np.linalg.norm(centres[vis] - reel, axis=1))
    assert np.all(est >= exact - 1e-9)  # never optimistic
    diag = float(np.linalg.norm(grid.resolution_m))
    assert np.all(est <= NEIGHBOUR_METRIC_RATIO * exact + 2 * diag)
    hidden = ~vis
    assert hidden.sum() > 50
    rel = (est[hidden] - exact[hidden]) / exact[hidden]
    assert float(np.median(rel)) < 0.05


def test_the_kinked_tether_reaches_what_the_straight_one_cannot() -> None:
    grid = _pillar()
    uav_free = ~inflate(grid, 0.2).occupied
    reel = (1.0, 5.1, 0.3)
    straight = straight_reachable(grid, uav_free, reel, 30.0)
    contact = contact_reachable(grid, uav_free, reel, 30.0, (1.0, 1.0, 1.0))
    assert np.array_equal(contact, uav_free)
    assert straight.sum() < contact.sum()
    assert not np.any(straight & ~contact)


def test_a_short_tether_limits_the_reach_to_its_geodesic_length() -> None:
    grid = _pillar()
    uav_free = ~inflate(grid, 0.2).occupied
    reel = np.array([1.0, 5.1, 0.3])
    contact = contact_reachable(grid, uav_free, reel, 8.0, (1.0, 1.0, 1.0))
    idx = np.argwhere(uav_free)
    exact = np.asarray([_geodesic_around_pillar(reel, c) for c in grid.voxel_centre(idx)])
    got = contact[tuple(idx.T)]
    assert not np.any(got & (exact > 8.0 + 1e-9))
    assert np.all(got[exact <= 8.0 / NEIGHBOUR_METRIC_RATIO - 0.5])


def test_only_the_start_s_connected_space_is_reachable() -> None:
    walls = [Box((0, 0, 0), (10, 10, 0.5)), Box((0, 0, 3.5), (10, 10, 4)),
             Box((5, 0, 0), (5.5, 10, 4))]  # a floor, a ceiling and a wall across the room
    grid = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(10, 10, 4), resolution_m=0.25,
                           boxes=walls)
    uav_free = ~inflate(grid, 0.2).occupied
    contact = contact_reachable(grid, uav_free, (1.0, 1.0, 1.0), 100.0, (2.0, 5.0, 2.0))
    x = grid.voxel_centre(np.argwhere(contact))[:, 0]
    assert contact.sum() > 0 and np.all(x < 5.0)
    assert not contact_reachable(grid, uav_free, (1.0, 1.0, 1.0), 100.0, (5.2, 5, 2)).any()


def test_the_studio_is_fully_reachable_with_a_kinked_tether() -> None:
    from planners.reach import reachability

    r = reachability(load_mission(data_dir() / "studio-relaxation.yaml").problem())
    assert r["contact_fraction"] == 1.0
    assert r["straight_fraction"] < 1.0


@settings(max_examples=15, deadline=None)
@given(
    boxes=st.lists(st.tuples(st.integers(1, 14), st.integers(1, 14), st.integers(0, 6),
                             st.integers(1, 4)), min_size=1, max_size=5),
    extra=st.tuples(st.integers(1, 14), st.integers(1, 14), st.integers(0, 6)),
    length=st.floats(1.0, 8.0),
)
def test_adding_an_obstacle_never_grows_the_reachable_space(boxes, extra, length) -> None:  # type: ignore[no-untyped-def]
    def grid_of(bs):  # type: ignore[no-untyped-def]
        return grid_from_boxes(
            bounds_min_m=(0, 0, 0), bounds_max_m=(4, 4, 2), resolution_m=0.25,
            boxes=[Box((i * 0.25, j * 0.25, k * 0.25), ((i + s) * 0.25, (j + s) * 0.25,
                                                         min(k + s, 8) * 0.25))
                   for i, j, k, s in bs],
        )

    reel, start = (0.1, 0.1, 0.1), (0.125, 3.875, 1.875)
    g1 = grid_of(boxes)
    g2 = grid_of([*boxes, (*extra, 2)])
    u1, u2 = ~inflate(g1, 0.1).occupied, ~inflate(g2, 0.1).occupied
    r1 = contact_reachable(g1, u1, reel, length, start)
    r2 = contact_reachable(g2, u2, reel, length, start)
    assert not np.any(r2 & ~r1)


@pytest.mark.parametrize("small", [True, False], ids=["numpy", "kernels"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), aniso=st.sampled_from([(0.1, 0.1, 0.1), (0.1, 0.2, 0.15)]))
def test_fast_sweeping_equals_dijkstra_on_the_26_neighbour_graph(  # type: ignore[no-untyped-def]
    small: bool, seed: int, aniso
) -> None:
    from scipy import sparse
    from scipy.sparse import csgraph

    from planners.reach_contact import geodesic_sweeps

    rng = np.random.default_rng(seed)
    shape = (9, 8, 7)
    free = rng.random(shape) > 0.35
    seeds = free & (rng.random(shape) > 0.9)
    dist = np.where(seeds, rng.uniform(0.0, 2.0, shape), np.inf)
    todo = free & ~seeds
    res = np.asarray(aniso)
    with small_map_forms(small):  # the small map's numpy form, or the kernels
        got, _ = geodesic_sweeps(dist.copy(), todo, res)
    n = free.size
    ids = np.arange(n).reshape(shape)
    rows, cols, wts = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=3):
        if off == (0, 0, 0):
            continue
        src = tuple(slice(max(-o, 0), s - max(o, 0)) for o, s in zip(off, shape, strict=True))
        dst = tuple(slice(max(o, 0), s - max(-o, 0)) for o, s in zip(off, shape, strict=True))
        ok = free[src] & todo[dst]
        rows.append(ids[src][ok])
        cols.append(ids[dst][ok])
        wts.append(np.full(ok.sum(), float(np.linalg.norm(np.asarray(off) * res))))
    sv = np.flatnonzero(seeds)
    rows.append(np.full(len(sv), n))
    cols.append(sv)
    wts.append(dist.ravel()[sv] + 1e-300)
    g = sparse.coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n + 1, n + 1)
    ).tocsr()
    want = csgraph.dijkstra(g, directed=True, indices=n)[:n].reshape(shape)
    want[~free] = np.inf
    np.testing.assert_allclose(np.where(free, got, np.inf), want, rtol=0, atol=1e-9)
