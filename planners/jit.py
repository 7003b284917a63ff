"""What a map of a given size compiles: one kernel body on one thread or with
``parallel=True``, and the numpy forms small maps use instead of most kernels.

A parallel kernel costs seconds of compile time more than its serial form (the parfor pass,
the gufunc, the threading layer), and a small map gains nothing from threads. So each
``prange`` kernel comes as a pair from one Python body: the serial form (``prange`` runs as
``range``) for small inputs, the parallel one only where the work pays for the threads.
The bodies are one piece of code, so the two give the same answer (the loops write disjoint
outputs; no reduction runs across threads). Numba names a cache entry after the function's
qualified name, not its flags, so the parallel twin is a copy of the function under its own
name and each form has its own cache entry: a small map compiles and loads the serial one only.

Small maps (``SMALL_MAP_VOXELS``, the bundled studio has 1 000 voxels) go further: every
segment question is one batch for ``planners.collision.walks_hit`` (states, motions, fans and
reachability rays as endpoint arrays built in numpy), and the roadmap's neighbour lists, graph
and search are numpy (``SMALL_ROADMAP_NODES``). A first plan there compiles a handful of
kernels instead of forty; the box sweep, the clearance shortcuts, the bucketed neighbour
search and their parallel forms compile on the first map that needs them. Each numpy form
gives its kernel's answer, bit for bit (``tests/planners/test_small_maps.py``).
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

import numba

# Work (voxel-walk steps, node visits, ...) below which one thread is as fast as two: a
# parallel region costs ~10 us to start and, on a busy 2-core machine, can wait milliseconds
# for its second thread. Both sides of it give the same answer.
PARALLEL_MIN_WORK = 1 << 20
# Maps of at most this many voxels take the small-map forms (module docstring); the numpy
# batches hold about 70 B per UAV-free voxel (reachability rays), 4.5 MB at this size.
SMALL_MAP_VOXELS = 1 << 16
# Roadmaps of at most this many nodes get numpy neighbour lists (brute force: n^2 distances,
# 8 MB and ~40 ms at 1 000 nodes) and a numpy graph search.
SMALL_ROADMAP_NODES = 1500


def serial_and_parallel(py_func: Callable[..., Any]) -> tuple[Any, Any]:
    """(serial, parallel) cached ``njit`` dispatchers of one ``prange`` body."""
    serial = numba.njit(cache=True, nogil=True)(py_func)
    twin = types.FunctionType(py_func.__code__, py_func.__globals__,
                              py_func.__name__ + "_parallel", py_func.__defaults__,
                              py_func.__closure__)
    twin.__qualname__ = py_func.__qualname__ + "_parallel"
    twin.__module__ = py_func.__module__
    twin.__doc__ = py_func.__doc__
    twin.__annotations__ = dict(py_func.__annotations__)
    parallel = numba.njit(cache=True, nogil=True, parallel=True)(twin)
    return serial, parallel


def small_map(voxels: int) -> bool:
    """True when a map (or C-space) of ``voxels`` voxels takes the small-map forms."""
    return voxels <= SMALL_MAP_VOXELS


def small_roadmap(nodes: int) -> bool:
    """True when a roadmap of ``nodes`` nodes takes the numpy neighbour lists and search."""
    return nodes <= SMALL_ROADMAP_NODES


def threads_pay(work: float, min_work: float = PARALLEL_MIN_WORK) -> bool:
    """True when ``work`` (at least ``min_work``) is worth a parallel region on this
    process's numba threads."""
    return work >= min_work and numba.get_num_threads() > 1
