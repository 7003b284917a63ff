"""PRM: neighbour rules against brute force, every returned path re-checked independently,
and OMPL's statistical test (>= 97 of 100 seeds solve a fixed map)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.kinematics import polyline_length_m
from planners.knn import knn_earlier
from planners.prm import (
    build_roadmap,
    densify,
    query_path,
    shortcut,
)
from planners.validity import GridMotionValidator
from tests.planners.refs import segment_blocked_ref


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 400), k=st.integers(1, 12))
def test_neighbour_lists_equal_brute_force(seed, n, k) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, rng.uniform(0.01, 5, size=3), size=(n, 3))
    if n > 4:
        pts[n // 2] = pts[0]  # a duplicate
    early, early_d = knn_earlier(pts, k)
    for i in range(n):
        d = np.linalg.norm(pts - pts[i], axis=1)
        m = min(i, k)
        assert np.allclose(early_d[i, :m], np.sort(d[:i])[:m])
        assert np.allclose(d[early[i, :m]], early_d[i, :m]) and np.all(early[i, :m] < i)
        assert len(set(early[i, :m].tolist())) == m
        assert np.all(early[i, m:] == -1) and np.all(np.isinf(early_d[i, m:]))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([700, 3000]),
       clustered=st.booleans())
def test_earlier_lists_over_several_bucket_levels_equal_brute_force(seed, n, clustered) -> None:
    """Past 8k nodes the search runs in bucket levels that double; clustered points make
    the buckets uneven."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, [40, 40, 10], size=(n, 3))
    if clustered:
        pts[: n // 2] = rng.normal([5, 5, 2], 0.3, size=(n // 2, 3))
        rng.shuffle(pts)
    early, early_d = knn_earlier(pts, 10)
    for i in rng.choice(n, 200, replace=False):
        d = np.linalg.norm(pts[:i] - pts[i], axis=1)
        m = min(i, 10)
        assert np.allclose(early_d[i, :m], np.sort(d)[:m]), i


def _wall_map() -> OccupancyGrid:
    """A 3 x 3 x 1.5 m room at 0.1 m with a wall across it and a door at one end."""
    return grid_from_boxes(
        bounds_min_m=(0, 0, 0), bounds_max_m=(3, 3, 1.5), resolution_m=0.1,
        boxes=[Box((1.4, 0.0, 0.0), (1.6, 2.4, 1.5)), Box((0.5, 0.5, 0.0), (0.9, 0.9, 0.8))],
        name="wall",
    )


START = np.array([0.5, 1.5, 0.75])
GOAL = np.array([2.5, 1.5, 0.75])


def _recheck_path(g: OccupancyGrid, path: np.ndarray) -> None:
    """Every vertex in a free voxel and every segment clear, by the independent slab check."""
    top = np.asarray(g.shape) - 1
    for p in path:
        idx = tuple(np.minimum(g.world_to_voxel(p), top))
        assert bool(g.contains(p)) and not g.occupied[idx]
    for a, b in zip(path[:-1], path[1:], strict=True):
        ua = (a - g.origin_m) / g.resolution_m
        ub = (b - g.origin_m) / g.resolution_m
        assert not segment_blocked_ref(g.occupied, ua, ub), (a, b)


def test_the_roadmap_holds_exactly_the_valid_ompl_edges() -> None:
    """Each node joined to its k nearest earlier nodes where the motion is free (by the
    independent slab check); the graph, its weights and the components agree."""
    from scipy.sparse import csgraph

    g = _wall_map()
    v = GridMotionValidator(g)
    rm = build_roadmap(v, g.origin_m, g.max_m, 300, np.random.default_rng(1), k_nearest=5)
    edges = {tuple(e) for e in rm.edges.tolist()}
    assert all(a < b for a, b in edges) and len(edges) == len(rm.edges)
    early, _ = knn_earlier(rm.nodes_m, 5)
    candidates = {(int(j), i) for i in range(len(early)) for j in early[i] if j >= 0}
    assert edges <= candidates
    res = g.resolution_m
    for a, b in candidates:
        ua = (rm.nodes_m[a] - g.origin_m) / res
        ub = (rm.nodes_m[b] - g.origin_m) / res
        assert ((a, b) in edges) == (not segment_blocked_ref(g.occupied, ua, ub)), (a, b)
    dense = (rm.graph + rm.graph.T).toarray()
    for a, b in edges:
        assert dense[a, b] == pytest.approx(np.linalg.norm(rm.nodes_m[a] - rm.nodes_m[b]))
    assert np.count_nonzero(dense) == 2 * len(edges)
    count, labels = csgraph.connected_components(rm.graph, directed=False)
    # the same partition: label pairs (scipy's, ours) form a one-to-one map
    assert len(set(zip(labels.tolist(), rm.component.tolist(), strict=True))) == count
    assert len(set(rm.component.tolist())) == count


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 300), m=st.integers(0, 400))
def test_component_labels_are_scipys_partition(seed, n, m) -> None:
    from scipy import sparse
    from scipy.sparse import csgraph

    from planners.roadmap import connected_components

    rng = np.random.default_rng(seed)
    rows = rng.integers(0, n, m)
    cols = rng.integers(0, n, m)
    ours = connected_components(n, rows, cols)
    count, labels = csgraph.connected_components(
        sparse.coo_matrix((np.ones(m), (rows, cols)), shape=(n, n)), directed=False)
    assert len(set(zip(labels.tolist(), ours.tolist(), strict=True))) == count
    assert sorted(set(ours.tolist())) == list(range(count))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([40, 600]),
       shortcut_on=st.booleans())
def test_roadmap_motions_answer_as_one_motion_at_a_time(seed, n, shortcut_on) -> None:
    """The batch over neighbour lists (spatial order, two threads from 4096 motions) equals
    ``motions_valid`` pair by pair, -1 entries invalid."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(s) for s in rng.integers(4, 30, size=3))
    occ = rng.random(shape) < rng.uniform(0.0, 0.1)
    g = OccupancyGrid(occ, rng.uniform(-1, 1, 3), rng.choice([0.1, 0.297, 0.33], 3))
    v = GridMotionValidator(g, clearance_shortcut=shortcut_on)
    nodes = g.origin_m + rng.uniform(0, 1, (n, 3)) * (g.max_m - g.origin_m)
    early, _ = knn_earlier(nodes, 10)
    valid = v.roadmap_motions_valid(nodes, early)
    rows, slots = np.nonzero(early >= 0)
    one = v.motions_valid(nodes[rows], nodes[early[rows, slots]])
    assert np.array_equal(valid[rows, slots], one)
    assert not valid[early < 0].any()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_states_are_valid_inside_the_closed_bounds_in_free_voxels(seed) -> None:
    rng = np.random.default_rng(seed)
    shape = tuple(int(s) for s in rng.integers(1, 12, size=3))
    occ = rng.random(shape) < 0.3
    g = OccupancyGrid(occ, rng.uniform(-1, 1, 3), rng.choice([0.1, 0.297, 0.33], 3))
    # points on voxel boundaries and on the bounds, and just outside
    u = rng.integers(-1, np.asarray(shape) + 2, size=(300, 3)) + rng.choice(
        [0.0, 0.5, 1e-12, -1e-12], size=(300, 3))
    p = g.origin_m + u * g.resolution_m
    top = np.asarray(g.shape) - 1
    expect = [bool(g.contains(q)) and not g.occupied[tuple(np.minimum(g.world_to_voxel(q), top))]
              for q in p]
    assert GridMotionValidator(g).states_valid(p).tolist() == expect


@pytest.mark.slow
def test_prm_solves_the_wall_map_in_at_least_97_of_100_seeds_every_path_rechecked() -> None:
    g = _wall_map()
    v = GridMotionValidator(g)
    solved = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        rm = build_roadmap(v, g.origin_m, g.max_m, 400, rng)
        path = query_path(rm, v, START, GOAL)
        if path is None:
            continue
        solved += 1
        assert np.array_equal(path[0], START) and np.array_equal(path[-1], GOAL)
        _recheck_path(g, path)
        smooth = shortcut(path, v, rng, attempts=50)
        assert polyline_length_m(smooth) <= polyline_length_m(path) + 1e-9
        _recheck_path(g, smooth)
    assert solved >= 97, f"solved {solved} of 100"


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_every_segment_of_a_prm_path_on_a_random_map_is_valid(seed) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((12, 12, 6)) < 0.15
    g = OccupancyGrid(occ, np.zeros(3), np.array([0.25, 0.25, 0.3]))
    free = np.argwhere(~occ)
    if len(free) < 2:
        return
    v = GridMotionValidator(g)
    a, b = g.voxel_centre(free[rng.choice(len(free), size=2, replace=False)])
    rm = build_roadmap(v, g.origin_m, g.max_m, 200, rng)
    path = query_path(rm, v, a, b)
    if path is not None:
        _recheck_path(g, path)
        _recheck_path(g, shortcut(path, v, rng, attempts=30))


def test_the_same_seed_builds_the_same_roadmap() -> None:
    g = _wall_map()
    v = GridMotionValidator(g)
    one = build_roadmap(v, g.origin_m, g.max_m, 200, np.random.default_rng(5))
    two = build_roadmap(v, g.origin_m, g.max_m, 200, np.random.default_rng(5))
    assert np.array_equal(one.nodes_m, two.nodes_m) and np.array_equal(one.edges, two.edges)


def test_densify_keeps_every_vertex_and_bounds_the_step() -> None:
    path = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0.25, 0]])
    dense, at = densify(path, 0.3)
    assert np.array_equal(dense[at], path)
    assert np.max(np.linalg.norm(np.diff(dense, axis=0), axis=1)) <= 0.3 + 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_shortcuts_answer_as_the_exact_walk(seed) -> None:
    from planners.collision import segments_hit_voxels

    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(1, 40, size=3))
    occ = rng.random(shape) < rng.uniform(0.0, rng.choice([0.03, 0.3]))
    g = OccupancyGrid(occ, rng.uniform(-1, 1, 3), rng.choice([0.1, 0.297, 0.33], 3))
    a = g.origin_m + rng.uniform(-0.05, 1.05, (500, 3)) * (g.max_m - g.origin_m)
    b = a + rng.normal(size=(500, 3)) * rng.uniform(0.01, 3.0)
    # some coordinates on voxel faces (and on the bounds): the short-motion box test and
    # the walk must agree there too
    for p in (a, b):
        snap = rng.random(p.shape) < 0.3
        on_face = g.origin_m + np.round((p - g.origin_m) / g.resolution_m) * g.resolution_m
        p[snap] = on_face[snap]
    walk = segments_hit_voxels(g.occupied, g.origin_m, g.resolution_m, a, b)
    assert np.array_equal(GridMotionValidator(g).motions_valid(a, b), ~walk)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([30, 150, 400]),
       k=st.integers(2, 10))
def test_the_query_is_scipys_shortest_path(seed, n, k) -> None:
    """``query_path`` (a compiled Dijkstra that stops at the goal) returns a path as short
    as scipy's Dijkstra over the roadmap plus the start's and goal's connections, or None
    exactly when scipy finds none; the path's nodes follow roadmap edges."""
    from scipy import sparse
    from scipy.sparse import csgraph

    from planners.prm import connect_point

    rng = np.random.default_rng(seed)
    g = _wall_map()
    v = GridMotionValidator(g)
    rm = build_roadmap(v, g.origin_m, g.max_m, n, rng, k_nearest=k)
    centres = g.voxel_centre(np.argwhere(~g.occupied))
    # on opposite sides of the wall, mostly: a straight motion rarely joins them
    left = centres[centres[:, 0] < 1.3]
    right = centres[centres[:, 0] > 1.7]
    a = left[rng.integers(len(left))]
    b = right[rng.integers(len(right))]
    path = query_path(rm, v, a, b, k_nearest=k)
    if bool(v.motions_valid(a[None], b[None])[0]):
        event("straight")
        assert path is not None and len(path) == 2
        return
    s_idx, s_d = connect_point(rm, v, a, k)
    g_idx, g_d = connect_point(rm, v, b, k)
    m = len(rm.nodes_m)
    rows = np.concatenate([rm.edges[:, 0], np.full(len(s_idx), m), np.full(len(g_idx), m + 1)])
    cols = np.concatenate([rm.edges[:, 1], s_idx, g_idx])
    w = np.concatenate([rm.graph[rm.edges[:, 1], rm.edges[:, 0]].A1, s_d, g_d])
    graph = sparse.coo_matrix((np.maximum(w, 1e-12), (rows, cols)), shape=(m + 2, m + 2))
    expect = csgraph.dijkstra(graph.tocsr(), directed=False, indices=m)[m + 1]
    if not np.isfinite(expect):
        event("no path")
        assert path is None
        return
    event("a path")
    assert path is not None
    assert polyline_length_m(path) == pytest.approx(expect, rel=1e-9, abs=1e-9)
    assert np.array_equal(path[0], a) and np.array_equal(path[-1], b)
    index = {tuple(p): i for i, p in enumerate(rm.nodes_m.tolist())}
    inner = [index[tuple(p)] for p in path[1:-1].tolist()]
    edges = {tuple(e) for e in rm.edges.tolist()}
    assert all((min(x, y), max(x, y)) in edges for x, y in zip(inner[:-1], inner[1:], strict=True))
