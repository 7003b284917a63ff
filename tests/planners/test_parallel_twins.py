"""Small maps run the serial twin of each parallel kernel (``planners.jit``): both forms give
the same answer, on inputs on both sides of each size threshold (the thresholds are moved so
that each input runs each form)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners import knn, raycast, validity
from planners.grid import OccupancyGrid
from planners.knn import knn_earlier
from planners.raycast import straight_reachable_walk
from planners.validity import GridMotionValidator
from tests.conftest import small_map_forms


@contextmanager
def forced(parallel: bool) -> Iterator[None]:
    """Every size threshold at 0 (parallel) or out of reach (serial)."""
    at = 0 if parallel else 1 << 62
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(knn, "PARALLEL_MIN_NODES", at)
        mp.setattr(validity, "PARALLEL_MIN_MOTIONS", at)
        mp.setattr(validity, "ROADMAP_PARALLEL_MIN_WORK", at)
        mp.setattr(raycast, "PARALLEL_MIN_VOXELS", at)
        mp.setattr(validity, "FAN_PARALLEL_MIN_WORK", at)
        # the modules' own binding of ``jit.threads_pay`` (its default threshold is bound)
        mp.setattr(knn, "threads_pay", _threads_pay_at(at))
        mp.setattr(validity, "threads_pay", _threads_pay_at(at))
        mp.setattr(raycast, "threads_pay", _threads_pay_at(at))
        yield


def _threads_pay_at(at: int) -> Callable[..., bool]:
    def threads_pay(work: float, min_work: float = 0) -> bool:
        return bool(at == 0 or work >= at)
    return threads_pay


def both(fn: Callable[[], Any]) -> tuple[Any, Any]:
    """``fn``'s answer from the serial and from the parallel kernels (never the small-map
    numpy forms: these maps are small)."""
    with small_map_forms(False), forced(parallel=False):
        serial = fn()
    with small_map_forms(False), forced(parallel=True):
        parallel = fn()
    return serial, parallel


def random_grid(seed: int, shape: tuple[int, int, int], fill: float) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < fill
    return OccupancyGrid(occ, np.zeros(3), np.full(3, 0.1))


@pytest.mark.parametrize("n", [0, 1, 40, 700, 5000])
def test_knn_earlier_serial_equals_parallel(n: int) -> None:
    nodes = np.random.default_rng(n).random((n, 3)) * 4.0
    (i_s, d_s), (i_p, d_p) = both(lambda: knn_earlier(nodes, 10))
    assert np.array_equal(i_s, i_p) and np.array_equal(d_s, d_p)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 300), k=st.integers(1, 12), seed=st.integers(0, 2**31))
def test_knn_earlier_serial_equals_parallel_any(n: int, k: int, seed: int) -> None:
    nodes = np.random.default_rng(seed).random((n, 3))
    (i_s, d_s), (i_p, d_p) = both(lambda: knn_earlier(nodes, k))
    assert np.array_equal(i_s, i_p) and np.array_equal(d_s, d_p)


@pytest.mark.parametrize("shape", [(10, 10, 10), (40, 30, 20)])
def test_roadmap_motions_serial_equals_parallel(shape: tuple[int, int, int]) -> None:
    grid = random_grid(1, shape, 0.05)
    rng = np.random.default_rng(2)
    nodes = rng.random((600, 3)) * np.asarray(shape) * 0.1
    neighbours, _ = knn_earlier(nodes, 10)
    v = GridMotionValidator(grid)
    s, p = both(lambda: v.roadmap_motions_valid(nodes, neighbours))
    assert np.array_equal(s, p)


@pytest.mark.parametrize("shape", [(10, 10, 10), (30, 24, 20)])
def test_reachable_walk_serial_equals_parallel(shape: tuple[int, int, int]) -> None:
    grid = random_grid(3, shape, 0.08)
    free = ~grid.occupied
    s, p = both(lambda: straight_reachable_walk(grid, free, (0.05, 0.05, 0.05), 3.0))
    assert np.array_equal(s, p)


@pytest.mark.parametrize("shape", [(10, 10, 10), (30, 24, 20)])
def test_fan_serial_equals_parallel(shape: tuple[int, int, int]) -> None:
    grid = random_grid(4, shape, 0.04)
    rng = np.random.default_rng(5)
    a = rng.random((300, 3)) * np.asarray(shape) * 0.1
    b = a + rng.normal(0.0, 0.3, size=a.shape)
    v = GridMotionValidator(grid, fan_obstacles=grid,
                            fan_origin_m=np.asarray((0.05, 0.05, 0.05)),
                            waypoint_spacing_m=0.1)
    s, p = both(lambda: v.motions_valid(a, b))
    assert np.array_equal(s, p) and s.any() and not s.all()
