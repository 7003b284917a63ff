"""Small maps and roadmaps take numpy forms (``planners.jit``): each
gives its kernel's answer bit for bit, on random inputs, and a whole plan is the same plan
whichever forms ran (the thresholds are moved so that each input runs each form)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse
from scipy.spatial import cKDTree

from planners.collision import segments_are_free
from planners.grid import OccupancyGrid
from planners.knn import _knn_earlier_serial, knn_earlier_brute
from planners.prm import densify
from planners.raycast import _reachable_rays, _reachable_walk_serial, straight_reachable
from planners.roadmap import (
    Roadmap,
    _union_find_components,
    components_by_labels,
    dijkstra_to_goal,
    relax_to_goal,
)
from planners.validity import GridMotionValidator, _fan_blocked, fan_rays_blocked, states_free
from tests.conftest import small_map_forms

REPO = Path(__file__).resolve().parents[2]
SEEDS = st.integers(0, 2**32 - 1)




def both(fn: Callable[[], Any]) -> tuple[Any, Any]:
    with small_map_forms(small=True):
        small = fn()
    with small_map_forms(small=False):
        kernels = fn()
    return small, kernels


def random_grid(rng: np.random.Generator, max_side: int = 12) -> OccupancyGrid:
    shape = tuple(int(v) for v in rng.integers(1, max_side + 1, size=3))
    occ = rng.random(shape) < rng.uniform(0.0, 0.3)
    res = rng.choice([0.1, 0.25, 0.297, 0.33, 1.0], size=3).astype(float)
    origin = rng.choice([0.0, -1.0, 2.5], size=3).astype(float)
    return OccupancyGrid(occ, origin, res)


def random_points(rng: np.random.Generator, g: OccupancyGrid, n: int) -> np.ndarray:
    """Points in and just around the map, a third of them on the voxel half-lattice."""
    u = rng.uniform(-0.1, 1.1, size=(n, 3)) * np.asarray(g.shape)
    lattice = rng.random(n) < 0.3
    u[lattice] = np.round(u[lattice] * 2.0) / 2.0
    return g.origin_m + u * g.resolution_m


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_reachability_rays_are_the_walk_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    free = np.ascontiguousarray(rng.random(g.shape) < 0.8)
    reel = random_points(rng, g, 1)[0]
    length = float(rng.uniform(0.1, 6.0))
    args = (g.occupied, free, g.origin_m, g.resolution_m, reel, length)
    walked = np.zeros(g.shape, dtype=np.bool_)
    _reachable_walk_serial(*args, walked)
    assert np.array_equal(_reachable_rays(*args), walked)


@settings(max_examples=30, deadline=None)
@given(seed=SEEDS)
def test_straight_reachable_on_a_small_map_is_the_box_sweep(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    free = ~g.occupied
    reel = g.origin_m + rng.uniform(0, 1, 3) * np.asarray(g.shape) * g.resolution_m
    small = straight_reachable(g, free, reel, 5.0)
    assert np.array_equal(small, straight_reachable(g, free, reel, 5.0, method="boxes"))


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_fan_rays_are_the_fan_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    a, b = random_points(rng, g, 40), random_points(rng, g, 40)
    reel = random_points(rng, g, 1)[0]
    step = float(rng.uniform(0.05, 0.6))
    args = (g.occupied, g.origin_m, g.resolution_m, reel, a, b, step, int(rng.integers(1, 4)))
    assert np.array_equal(fan_rays_blocked(*args), _fan_blocked(*args))


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, small=st.booleans())
def test_a_fan_checked_motion_densifies_into_waypoints_the_reel_sees(
    seed: int, small: bool
) -> None:
    """With ``waypoint_spacing_m``, a motion whose straight-tether fan is clear has every
    waypoint ``densify`` makes of it at that spacing, flown either way, in the reel's sight
    (exact walk), on both the numpy and the kernel form."""
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    reel = random_points(rng, g, 1)[0]
    spacing = float(rng.uniform(0.03, 0.5))
    v = GridMotionValidator(g, fan_obstacles=g, fan_origin_m=reel,
                            fan_step_m=float(rng.choice([0.0, 0.05, 0.2])),
                            waypoint_spacing_m=spacing)
    a, b = random_points(rng, g, 40), random_points(rng, g, 40)
    with small_map_forms(small=small):
        clear = v._fan_clear(a, b)
    for p, q in zip(a[clear], b[clear], strict=True):
        for path in (np.stack([p, q]), np.stack([q, p])):
            dense, _ = densify(path, spacing)
            assert segments_are_free(g, np.broadcast_to(reel, dense.shape), dense).all()


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_states_free_is_the_grid_lookup(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    p = random_points(rng, g, 200)
    ok = states_free(g.occupied, g.origin_m, g.resolution_m, g.max_m, p)
    inside = g.contains(p)
    idx = np.minimum(g.world_to_voxel(p[inside]), np.asarray(g.shape) - 1)
    assert np.array_equal(ok[~inside], np.zeros(int((~inside).sum()), dtype=bool))
    assert np.array_equal(ok[inside], ~g.occupied[idx[:, 0], idx[:, 1], idx[:, 2]])


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS, shortcut=st.booleans(), fan=st.booleans())
def test_a_validator_on_a_small_map_answers_as_its_kernels(
    seed: int, shortcut: bool, fan: bool
) -> None:
    rng = np.random.default_rng(seed)
    g = random_grid(rng)
    reel = random_points(rng, g, 1)[0] if fan else None
    v = GridMotionValidator(g, fan_obstacles=g if fan else None, fan_origin_m=reel,
                            clearance_shortcut=shortcut)
    nodes = random_points(rng, g, 120)
    neighbours = np.ascontiguousarray(
        np.where(rng.random((120, 6)) < 0.2, -1, rng.integers(0, 120, (120, 6))))
    a, b = random_points(rng, g, 50), random_points(rng, g, 50)
    s, k = both(lambda: (v.roadmap_motions_valid(nodes, neighbours), v.motions_valid(a, b),
                         v.states_valid(a)))
    for x, y in zip(s, k, strict=True):
        assert np.array_equal(x, y)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, n=st.integers(0, 400), k=st.integers(1, 12), duplicates=st.booleans())
def test_brute_force_neighbour_lists_are_the_kernels(
    seed: int, n: int, k: int, duplicates: bool
) -> None:
    rng = np.random.default_rng(seed)
    nodes = rng.uniform(0, rng.uniform(0.01, 5, size=3), size=(n, 3))
    if duplicates and n > 4:
        nodes[rng.integers(0, n, n // 4)] = nodes[rng.integers(0, n, n // 4)]
    (i_b, d_b), (i_k, d_k) = knn_earlier_brute(nodes, k), _knn_earlier_serial(nodes, k)
    assert np.array_equal(i_b, i_k) and np.array_equal(d_b, d_k)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, n=st.integers(1, 300), m=st.integers(0, 400))
def test_component_labels_by_propagation_are_union_finds(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(0, n, m), rng.integers(0, n, m)
    assert np.array_equal(components_by_labels(n, rows, cols),
                          _union_find_components(n, rows, cols))


def _random_roadmap(rng: np.random.Generator, n: int, m: int) -> Roadmap:
    nodes = rng.uniform(0, 3, size=(n, 3))
    i, j = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = i != j
    i, j = np.maximum(i[keep], j[keep]), np.minimum(i[keep], j[keep])
    pairs = np.unique(np.stack([i, j], axis=1), axis=0)
    w = np.maximum(np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1), 1e-12)
    g = sparse.csr_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    csr = (g.indptr.astype(np.int64), g.indices.astype(np.int64), g.data.astype(np.float64))
    return Roadmap(nodes, pairs[:, ::-1].copy(), csr, np.zeros(n, dtype=np.int64))


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, n=st.integers(1, 200), m=st.integers(0, 800))
def test_bellman_ford_search_is_dijkstras(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    rm = _random_roadmap(rng, n, m)
    s = rng.choice(n, min(n, int(rng.integers(1, 6))), replace=False).astype(np.int64)
    s_d = rng.uniform(1e-12, 1.0, len(s))
    goal_d = np.full(n, np.inf)
    g = rng.choice(n, min(n, int(rng.integers(1, 6))), replace=False)
    goal_d[g] = rng.uniform(1e-12, 1.0, len(g))
    length, last, pred = relax_to_goal(rm, s, s_d, goal_d)
    indptr, indices, weights = rm.adjacency()
    k_length, k_last, k_pred = dijkstra_to_goal(indptr, indices, weights, s, s_d, goal_d)
    assert length == k_length and last == k_last
    v = last  # the same path back to the start
    while v >= 0:
        assert pred[v] == k_pred[v]
        v = int(pred[v])


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS, n=st.integers(1, 500), k=st.integers(1, 40))
def test_nearest_nodes_by_brute_force_are_the_kd_trees(seed: int, n: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    rm = _random_roadmap(rng, n, 0)
    p = rng.uniform(-1, 4, 3)
    k = min(k, n)
    d, i = rm.nearest(p, k)
    td, ti = cKDTree(rm.nodes_m).query(p, k=k)
    assert np.array_equal(i, np.atleast_1d(ti)) and np.array_equal(d, np.atleast_1d(td))


@pytest.mark.parametrize("name", ["studio-raycast", "studio-relaxation"])
@pytest.mark.parametrize("seed", [0, 3])
def test_a_studio_plan_is_the_same_whichever_forms_ran(name: str, seed: int) -> None:
    from missiond.mission import load_mission, plan_mission
    from planners.reach import reachability

    mission = load_mission(REPO / "configs" / f"{name}.yaml")
    small, kernels = both(lambda: (plan_mission(mission, seed=seed),
                                   reachability(mission.problem())))
    (p_s, r_s), (p_k, r_k) = small, kernels
    assert p_s.status is p_k.status and r_s == r_k
    assert p_s.plan is not None and p_k.plan is not None
    assert np.array_equal(p_s.plan.waypoints_m, p_k.plan.waypoints_m)
    assert p_s.plan.contact_stacks == p_k.plan.contact_stacks
    assert p_s.stats == p_k.stats
