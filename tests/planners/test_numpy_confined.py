"""The numpy forms of the contact planner's two questions (``planners.confined_numpy``:
``sweep_first_block_numpy``, ``is_obstacle_confined_numpy``) give the kernels' answers bit
for bit, on random grids and triangles whose corners often sit where the planner puts them:
on voxel edges (two whole coordinates) and on the lattice."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.confined import is_obstacle_confined, sweep_events, sweep_first_block
from planners.confined_numpy import (
    is_obstacle_confined_numpy,
    sweep_events_numpy,
    sweep_first_block_numpy,
)

SEEDS = st.integers(0, 2**32 - 1)


def random_occupancy(rng: np.random.Generator) -> np.ndarray:
    shape = tuple(int(v) for v in rng.integers(2, 11, size=3))
    return np.ascontiguousarray(rng.random(shape) < rng.uniform(0.0, 0.4))


def corner(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """A voxel-coordinate point in the grid: free, on a voxel edge, or on the lattice."""
    u = rng.uniform(0.0, 1.0, size=3) * np.asarray(shape)
    kind = rng.integers(0, 3)
    if kind == 1:  # on a voxel edge: two whole coordinates
        axes = rng.choice(3, size=2, replace=False)
        u[axes] = np.round(u[axes])
    elif kind == 2:
        u = np.round(u * 2.0) / 2.0
    return u


@settings(max_examples=200, deadline=None)
@given(seed=SEEDS)
def test_the_numpy_sweep_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_occupancy(rng)
    c, p, w = (corner(rng, occ.shape) for _ in range(3))
    t, x = sweep_first_block(occ, c, p, w)
    t_np, x_np = sweep_first_block_numpy(occ, c, p, w)
    assert t_np == t
    assert np.array_equal(x_np, x, equal_nan=True)
    ts, cand = sweep_events(occ, c, p, w)
    ts_np, cand_np = sweep_events_numpy(occ, c, p, w)
    assert np.array_equal(np.sort(ts_np), np.sort(ts))
    assert np.array_equal(cand_np, cand)


@settings(max_examples=200, deadline=None)
@given(seed=SEEDS)
def test_the_numpy_confinement_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occ = random_occupancy(rng)
    a, b, c = (corner(rng, occ.shape) for _ in range(3))
    if rng.random() < 0.2:  # thin triangles: two corners close together
        b = a + rng.normal(0.0, 1e-3, size=3)
    assert is_obstacle_confined_numpy(occ, a, b, c) == is_obstacle_confined(occ, a, b, c)


def test_both_answers_of_each_question_occur() -> None:
    """The random cases above are not all one answer."""
    rng = np.random.default_rng(3)
    sweeps = set()
    confined = set()
    for _ in range(300):
        occ = random_occupancy(rng)
        c, p, w = (corner(rng, occ.shape) for _ in range(3))
        sweeps.add(sweep_first_block_numpy(occ, c, p, w)[0] >= 0.0)
        confined.add(is_obstacle_confined_numpy(occ, c, p, w))
    assert sweeps == {True, False}
    assert confined == {True, False}
