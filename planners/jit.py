"""One kernel body compiled twice: on one thread and with ``parallel=True``.

A parallel kernel costs seconds of compile time more than its serial form (the parfor pass,
the gufunc, the threading layer), and a small map gains nothing from threads. So each
``prange`` kernel comes as a pair from one Python body: the serial form (``prange`` runs as
``range``) for small inputs, the parallel one only where the work pays for the threads.
The bodies are one piece of code, so the two give the same answer (the loops write disjoint
outputs; no reduction runs across threads). Numba names a cache entry after the function's
qualified name, not its flags, so the parallel twin is a copy of the function under its own
name and each form has its own cache entry: a small map compiles and loads the serial one only.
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


def threads_pay(work: float, min_work: float = PARALLEL_MIN_WORK) -> bool:
    """True when ``work`` (at least ``min_work``) is worth a parallel region on this
    process's numba threads."""
    return work >= min_work and numba.get_num_threads() > 1
