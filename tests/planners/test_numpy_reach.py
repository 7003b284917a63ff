"""The contact planner's reachable space on a small map, in numpy (``planners.reach_contact``):
the start's component is ``ndimage.label``'s exactly, the distances are the kernels' within
their repair tolerance, and the reachable voxels are the kernels' on random maps."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from planners.grid import OccupancyGrid
from planners.inflation import inflate
from planners.reach_contact import _component_numpy, contact_reachable, tether_distance_m
from tests.conftest import small_map_forms

SEEDS = st.integers(0, 2**32 - 1)


def random_room(rng: np.random.Generator) -> OccupancyGrid:
    shape = tuple(int(v) for v in rng.integers(3, 13, size=3))
    occ = np.ascontiguousarray(rng.random(shape) < rng.uniform(0.0, 0.35))
    res = rng.choice([0.1, 0.25, 0.297, 0.33], size=3).astype(float)
    return OccupancyGrid(occ, np.zeros(3), res)


@settings(max_examples=150, deadline=None)
@given(seed=SEEDS)
def test_the_grown_component_is_ndimage_labels(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(1, 12, size=3))
    free = rng.random(shape) < rng.uniform(0.2, 0.9)
    start = tuple(int(rng.integers(0, n)) for n in shape)
    free[start] = True
    labels, _ = ndimage.label(free, structure=np.ones((3, 3, 3), dtype=np.bool_))
    assert np.array_equal(_component_numpy(free, start), labels == labels[start])


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_small_map_distances_and_reach_are_the_kernels(seed: int) -> None:
    rng = np.random.default_rng(seed)
    g = random_room(rng)
    uav_free = ~inflate(g, float(rng.uniform(0.0, 0.2))).occupied
    reel = rng.uniform(0.0, 1.0, 3) * (g.max_m - g.origin_m)
    length = float(rng.uniform(0.5, 6.0))
    start = rng.uniform(0.0, 1.0, 3) * (g.max_m - g.origin_m)
    out = {}
    for small in (True, False):
        with small_map_forms(small):
            dist = tether_distance_m(g, reel, 1e9)  # every distance, before the cut
            reach = contact_reachable(g, uav_free, reel, length, start)
        out[small] = (dist, reach)
    (d_np, r_np), (d_k, r_k) = out[True], out[False]
    assert np.array_equal(np.isinf(d_np), np.isinf(d_k))
    finite = np.isfinite(d_k)
    np.testing.assert_allclose(d_np[finite], d_k[finite], rtol=0, atol=1e-9)
    assert np.all(d_np[finite] <= d_k[finite] + 1e-15)  # the exact fixed point: never longer
    # the reachable sets differ only where a distance is within the tolerance of the length
    near = np.abs(d_k - length) < 1e-9
    assert np.array_equal(r_np & ~near, r_k & ~near)


def test_the_studio_reach_in_numpy_is_the_kernels() -> None:
    from missiond.mission import data_dir, load_mission
    from planners.reach import reachability

    mission = load_mission(data_dir() / "studio-relaxation.yaml")
    answers = []
    for small in (True, False):
        with small_map_forms(small):
            answers.append(reachability(mission.problem()))
    assert answers[0] == answers[1]
    assert answers[0]["contact_reachable"] > answers[0]["straight_reachable"] > 0
