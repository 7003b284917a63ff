"""The bit-packed C-space (``planners.bits``, ``planners.grid.PackedGrid``) is the bool one:
the same voxels out of ``uav_space`` (made slab by slab from the boxes), the same answers
from every kernel and validator question, and the same plans. Each check is against the
bool grid, which the rest of the suite checks against exact geometry."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners import bits, inflation, raycast, validity
from planners.boxes import occupied_boxes
from planners.collision import last_exit, segment_blocked, walks_hit
from planners.grid import Box, OccupancyGrid, PackedGrid, grid_from_boxes
from planners.inflation import uav_space
from planners.raycast import straight_reachable, straight_reachable_bits
from planners.validity import GridMotionValidator, clearance_map
from tests.conftest import small_map_forms
from tests.planners.test_numpy_walk import pairs

SEEDS = st.integers(0, 2**32 - 1)


@contextmanager
def packed_cspace(slab_voxels: int | None = None) -> Iterator[None]:
    """Every C-space packed (and the kernels, not the numpy forms, for every map); with
    ``slab_voxels``, slabs that small (so a small map is made in many slabs)."""
    with pytest.MonkeyPatch.context() as mp, small_map_forms(False):
        mp.setattr(inflation, "PACKED_MIN_VOXELS", 1)
        if slab_voxels is not None:
            mp.setattr(bits, "SLAB_VOXELS", slab_voxels)
        yield


def random_grid(rng: np.random.Generator) -> np.ndarray:
    # nz on both sides of a 64-bit word, so rows span one, two or three words
    shape = (int(rng.integers(1, 9)), int(rng.integers(1, 9)), int(rng.integers(1, 150)))
    return np.ascontiguousarray(rng.random(shape) < rng.uniform(0.0, 0.7))


@settings(max_examples=120, deadline=None)
@given(seed=SEEDS, slab=st.sampled_from([1, 7, 64, 1 << 23]))
def test_packing_keeps_every_voxel(seed: int, slab: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_grid(rng)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bits, "SLAB_VOXELS", slab)
        b = bits.pack(occ)
        assert bits.grid_shape_of(b) == occ.shape
        assert np.array_equal(bits.unpack(b), occ)
        assert bits.count_occupied(b) == int(occ.sum())
        idx = tuple(rng.integers(0, n, size=50) for n in occ.shape)
        assert np.array_equal(bits.occupied_at(b, *idx), occ[idx])
        i, j, k = (int(v[0]) for v in idx)
        assert bits.voxel(b, i, j, k) == bool(occ[i, j, k])
        block = int(rng.integers(1, 6))
        assert np.array_equal(bits.coarse_any(b, block), bits.coarse_any(occ, block))
        g = PackedGrid(b, np.zeros(3), np.ones(3))
        lo = rng.integers(0, np.asarray(occ.shape))
        hi = lo + rng.integers(1, 5, size=3)
        assert np.array_equal(g.occupied_block(lo, hi),
                              occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]])
        assert np.array_equal(g.free_mask(), ~occ)
        assert np.array_equal(g.occupied, occ)


@st.composite
def box_maps(draw: st.DrawFn) -> tuple[OccupancyGrid, float]:
    """Pillars, slabs and partitions on anisotropic voxels, and a vehicle radius."""
    res = tuple(draw(st.sampled_from([0.05, 0.07, 0.1, 0.13])) for _ in range(3))
    size = tuple(draw(st.floats(0.5, 3.0)) for _ in range(3))
    boxes = []
    for _ in range(draw(st.integers(0, 6))):
        lo = [draw(st.floats(-0.3, s)) for s in size]
        ext = [draw(st.floats(0.02, s)) for s in size]
        boxes.append(Box(tuple(lo), tuple(a + e for a, e in zip(lo, ext, strict=True))))
    g = grid_from_boxes(bounds_min_m=(0.0, 0.0, 0.0), bounds_max_m=size, resolution_m=res,
                        boxes=boxes)
    return g, draw(st.floats(0.0, 0.6))


@settings(max_examples=60, deadline=None)
@given(case=box_maps(), slab=st.sampled_from([1, 50, 1 << 23]))
def test_the_packed_uav_space_is_the_bool_one(case: tuple[OccupancyGrid, float],
                                              slab: int) -> None:
    g, radius = case
    expected = uav_space(g, radius)
    assert isinstance(expected, OccupancyGrid)
    with packed_cspace(slab):
        packed = uav_space(g, radius)
        assert isinstance(packed, PackedGrid)
        assert np.array_equal(packed.occupied, expected.occupied)
        assert packed.occupied_count() == expected.occupied_count()
        # a map edited after rasterising (a voxel cleared) is inflated from its voxels
        if g.boxes and g.occupied.any():
            occ = g.occupied.copy()
            occ[tuple(np.argwhere(occ)[0])] = False
            edited = OccupancyGrid(occ, g.origin_m, g.resolution_m, boxes=g.boxes)
            want = uav_space(edited, radius).occupied
    if g.boxes and g.occupied.any():
        assert np.array_equal(want, uav_space(edited, radius).occupied)


@settings(max_examples=80, deadline=None)
@given(seed=SEEDS)
def test_the_walks_read_the_bits_as_the_bools(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_grid(rng)
    b = bits.pack(occ)
    a, c = pairs(rng, occ.shape, 120)
    assert np.array_equal(walks_hit(b, a, c), walks_hit(occ, a, c))
    for s in range(10):
        assert segment_blocked(b, a[s], c[s]) == segment_blocked(occ, a[s], c[s])
        assert last_exit(b, a[s], c[s]) == last_exit(occ, a[s], c[s])


@settings(max_examples=25, deadline=None)
@given(case=box_maps(), seed=SEEDS)
def test_the_validator_answers_the_same_on_bits(case: tuple[OccupancyGrid, float],
                                                seed: int) -> None:
    g, radius = case
    rng = np.random.default_rng(seed)
    with small_map_forms(False):
        boolean = uav_space(g, radius)
    with packed_cspace():
        packed = uav_space(g, radius)
        lo, hi = g.origin_m - 0.1, g.max_m + 0.1
        p = rng.uniform(lo, hi, size=(300, 3))
        q = rng.uniform(lo, hi, size=(300, 3))
        near = rng.random(300) < 0.5  # short motions: the free-box shortcut
        q[near] = p[near] + rng.normal(0.0, 0.1, size=(int(near.sum()), 3))
        neighbours = rng.integers(-1, 300, size=(300, 6))
        c_bool, cell_bool = clearance_map(boolean)
        c_bits, cell_bits = clearance_map(packed)
        assert np.array_equal(c_bool, c_bits) and np.array_equal(cell_bool, cell_bits)
        for shortcut in (True, False):
            vb = GridMotionValidator(boolean, clearance_shortcut=shortcut)
            vp = GridMotionValidator(packed, clearance_shortcut=shortcut)
            assert np.array_equal(vb.states_valid(p), vp.states_valid(p))
            assert np.array_equal(vb.motions_valid(p, q), vp.motions_valid(p, q))
            assert np.array_equal(vb.roadmap_motions_valid(p, neighbours),
                                  vp.roadmap_motions_valid(p, neighbours))
        with pytest.MonkeyPatch.context() as mp:  # the parallel roadmap kernel too
            mp.setattr(validity, "PARALLEL_MIN_MOTIONS", 0)
            mp.setattr(validity, "ROADMAP_PARALLEL_MIN_WORK", 0)
            vb = GridMotionValidator(boolean)
            vp = GridMotionValidator(packed)
            assert np.array_equal(vb.roadmap_motions_valid(p, neighbours),
                                  vp.roadmap_motions_valid(p, neighbours))


@pytest.mark.parametrize("name", ["studio-raycast", "studio-relaxation", "studio-two-contacts"])
def test_a_plan_on_a_packed_cspace_is_the_plan_on_bools(name: str) -> None:
    from missiond.mission import data_dir, load_mission, plan_mission
    from planners.reach import reachability

    mission = load_mission(data_dir() / f"{name}.yaml")
    with small_map_forms(False):
        want, want_reach = plan_mission(mission, seed=1), reachability(mission.problem())
    with packed_cspace():
        got, got_reach = plan_mission(mission, seed=1), reachability(mission.problem())
    assert want.plan is not None and got.plan is not None
    assert got.status is want.status and got_reach == want_reach
    assert np.array_equal(got.plan.waypoints_m, want.plan.waypoints_m)
    assert got.plan.contact_stacks == want.plan.contact_stacks
    assert got.stats == want.stats


@settings(max_examples=40, deadline=None)
@given(case=box_maps(), seed=SEEDS, method=st.sampled_from(["boxes", "walk"]),
       parallel=st.booleans())
def test_straight_reachability_on_bits_is_the_bool_answer(
        case: tuple[OccupancyGrid, float], seed: int, method: str, parallel: bool) -> None:
    g, radius = case
    rng = np.random.default_rng(seed)
    reel = rng.uniform(g.origin_m, g.max_m)
    length = float(rng.uniform(0.5, 4.0))
    with small_map_forms(False), pytest.MonkeyPatch.context() as mp:
        mp.setattr(raycast, "PARALLEL_MIN_VOXELS", 0 if parallel else 1 << 62)
        free = uav_space(g, radius).free_mask()
        want = straight_reachable(g, free, reel, length, method=method)
        with packed_cspace():
            got = straight_reachable_bits(g, bits.pack(free), reel, length, method=method)
    assert np.array_equal(bits.unpack(got), want)


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_the_box_decomposition_on_a_packed_scratch_is_the_same(seed: int) -> None:
    occ = random_grid(np.random.default_rng(seed))
    want = occupied_boxes(occ)
    with packed_cspace():
        got = occupied_boxes(occ)
    assert np.array_equal(got, want)
    assert bits.count_occupied(bits.pack(occ)) == int(
        np.sum(np.prod(want[:, 1::2] - want[:, 0::2], axis=1)))


def test_a_viewpoint_from_a_packed_uav_space_is_the_same() -> None:
    from planners.viewpoint import choose_viewpoint
    from tests.planners.test_viewpoint import PILLAR, RADIUS, REEL, room

    g, u = room([PILLAR])
    args = dict(standoff_m=1.5, position_m=(1.0, 0.6, 1.2), contacts_m=[REEL],
                vehicle_radius_m=RADIUS, max_tether_length_m=8.0)
    want = choose_viewpoint(g, u, (3.2, 3.2, 1.0), roomy=uav_space(g, RADIUS + 0.2), **args)
    with packed_cspace():
        pu, roomy = uav_space(g, RADIUS), uav_space(g, RADIUS + 0.2)
        assert isinstance(pu, PackedGrid) and isinstance(roomy, PackedGrid)
        got = choose_viewpoint(g, pu, (3.2, 3.2, 1.0), roomy=roomy, **args)
    assert want.viewpoint is not None and got == want


def test_packing_every_cspace_is_the_calling_threads_alone() -> None:
    """The warm-up packs its own plans' C-spaces; a C-space another thread asks for
    meanwhile (the daemon's ``inflated_map`` from a command's thread) stays bool."""
    import threading

    from missiond.mission import data_dir, load_mission

    g = load_mission(data_dir() / "studio-relaxation.yaml").obstacles
    other: list[object] = []
    with small_map_forms(False):
        inflation.pack_every_cspace(True)
        try:
            mine = uav_space(g, 0.2)
            t = threading.Thread(target=lambda: other.append(uav_space(g, 0.2)))
            t.start()
            t.join()
        finally:
            inflation.pack_every_cspace(False)
    assert isinstance(mine, PackedGrid) and isinstance(other[0], OccupancyGrid)
    assert np.array_equal(mine.occupied, other[0].occupied)


def test_a_small_packed_cspace_on_the_numpy_forms_is_walked_by_the_kernel() -> None:
    """A packed C-space that reaches a small map's numpy forms (made while the kernels were
    on) is answered by the kernel walk, not refused."""
    rng = np.random.default_rng(3)
    occ = random_grid(rng)
    a, b = pairs(rng, occ.shape, 50)
    from planners.collision import segments_hit

    with small_map_forms(True):
        got = segments_hit(bits.pack(occ), np.zeros(3), np.ones(3), a, b)
    assert np.array_equal(got, walks_hit(occ, a, b))


def test_a_grid_one_voxel_thick_is_never_packed() -> None:
    """Its stride-0 view would be C-contiguous: another kernel specialisation, unwarmed."""
    assert bits.pack(np.zeros((3, 4, 1), dtype=np.bool_)).flags["C_CONTIGUOUS"]
    assert not bits.pack(np.zeros((3, 4, 2), dtype=np.bool_)).flags["C_CONTIGUOUS"]
    assert not inflation.packs((4096, 4096, 1)) and inflation.packs((4096, 4096, 2))
