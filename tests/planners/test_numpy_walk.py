"""The numpy forms of the voxel walk (``planners.collision.walks_hit_numpy``,
``last_exits_numpy``) give the compiled walk's answers bit for bit: on random grids, with
endpoints in and around the grid, on the voxel lattice, and segments running along faces
and edges, where the walk's plane rules decide."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.collision import last_exit, last_exits_numpy, walks_hit, walks_hit_numpy

SEEDS = st.integers(0, 2**32 - 1)


def random_occupancy(rng: np.random.Generator, max_side: int = 10) -> np.ndarray:
    shape = tuple(int(v) for v in rng.integers(1, max_side + 1, size=3))
    return np.ascontiguousarray(rng.random(shape) < rng.uniform(0.0, 0.6))


def random_endpoints(rng: np.random.Generator, shape: tuple[int, ...], n: int) -> np.ndarray:
    """Voxel-coordinate points in and just around the grid: a third on the half-lattice,
    a sixth sharing one or two coordinates with the point before (along planes and edges)."""
    u = rng.uniform(-0.2, 1.2, size=(n, 3)) * np.asarray(shape)
    lattice = rng.random(n) < 0.35
    u[lattice] = np.round(u[lattice] * 2.0) / 2.0
    return u


def pairs(rng: np.random.Generator, shape: tuple[int, ...], n: int) -> tuple[np.ndarray, ...]:
    a = random_endpoints(rng, shape, n)
    b = random_endpoints(rng, shape, n)
    # some segments along a grid plane or a grid line: copy whole coordinates across
    for ax in range(3):
        same = rng.random(n) < 0.25
        a[same, ax] = np.round(a[same, ax])
        b[same, ax] = a[same, ax]
    point = rng.random(n) < 0.03  # zero-length segments
    b[point] = a[point]
    return np.ascontiguousarray(a), np.ascontiguousarray(b)


@settings(max_examples=150, deadline=None)
@given(seed=SEEDS)
def test_the_numpy_walk_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_occupancy(rng)
    a, b = pairs(rng, occ.shape, 200)
    expected = walks_hit(occ, a, b)
    assert np.array_equal(walks_hit_numpy(occ, a, b), expected)
    # symmetric, as the kernel is
    assert np.array_equal(walks_hit_numpy(occ, b, a), expected)


@settings(max_examples=100, deadline=None)
@given(seed=SEEDS)
def test_the_numpy_last_exit_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_occupancy(rng)
    a, b = pairs(rng, occ.shape, 100)
    got = last_exits_numpy(occ, a, b)
    expected = np.array([last_exit(occ, a[s], b[s]) for s in range(len(a))])
    assert np.array_equal(got, expected)


def test_a_batch_and_its_rows_one_by_one_agree() -> None:
    """A walk's answer does not depend on the batch it is in (walks finish at different
    passes)."""
    rng = np.random.default_rng(7)
    occ = random_occupancy(rng, 12)
    a, b = pairs(rng, occ.shape, 300)
    batch = walks_hit_numpy(occ, a, b)
    single = np.array([walks_hit_numpy(occ, a[s], b[s])[0] for s in range(len(a))])
    assert np.array_equal(batch, single)
    assert 0 < batch.sum() < len(batch)  # both answers occur


def test_faces_between_occupied_voxels_block_and_lone_faces_do_not() -> None:
    occ = np.zeros((4, 4, 4), dtype=np.bool_)
    occ[1, 1, 1] = occ[2, 1, 1] = True
    # along the face x = 2 shared by the two occupied voxels: inside the obstacle
    inside = walks_hit_numpy(occ, np.array([2.0, 1.2, 1.5]), np.array([2.0, 1.8, 1.5]))
    # along the top face z = 2 of the pair: touching, allowed
    touch = walks_hit_numpy(occ, np.array([1.2, 1.5, 2.0]), np.array([2.8, 1.5, 2.0]))
    # leaving the grid
    out = walks_hit_numpy(occ, np.array([0.5, 0.5, 0.5]), np.array([-0.5, 0.5, 0.5]))
    assert inside[0] and not touch[0] and out[0]
