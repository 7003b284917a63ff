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

Small maps (``SMALL_MAP_VOXELS``, the bundled studio has 1 000 voxels) need no compiler at
all: every segment question about one (states, motions, fans and reachability rays) is one
batch for ``planners.collision.walks_hit_numpy``, the contact walk asks its three questions in
numpy (``planners.confined_numpy.contact_questions``), the reachable space relaxes its distances in
numpy, and the roadmap's neighbour lists, graph and search are numpy
(``SMALL_ROADMAP_NODES``). Each numpy form gives its kernel's answer bit for bit (the tests
beside each), but for the reachable space's tether distances: numpy relaxes them to the
exact fixed point, which the kernels reach within their 1e-12 repair tolerance. The kernels
compile on the first map that needs them. Numba itself is imported
on the first call of a kernel, not when a module defining one is imported (``kernel``):
importing numba and loading its first cached kernel cost a fresh process ~0.7 s, more than a
whole plan of the studio.
"""

from __future__ import annotations

import functools
import sys
import threading
import types
from collections.abc import Callable
from typing import Any, TypeVar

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


F = TypeVar("F", bound=Callable[..., Any])

# ``prange`` in a kernel body: ``range`` until numba is imported, then ``numba.prange``
# (every kernel module's binding is replaced with it before any kernel compiles).
prange = range

# Packages whose modules may hold kernels or names bound to them.
_OUR_PACKAGES = ("planners", "hal", "missiond", "bench", "tests")


class LazyKernel:
    """A ``numba.njit(cache=True, ...)`` kernel whose dispatcher is made on first use.

    Numba resolves a kernel's callees from its module's globals when it compiles, so on the
    first use every lazy kernel gets its dispatcher at once and every module name bound to a
    lazy kernel (or to the ``prange`` placeholder) is rebound to the real thing
    (``_materialise``); from then on compiled code only ever sees dispatchers. Called from
    Python before that, or through a name bound elsewhere, it forwards to its dispatcher.
    """

    def __init__(self, py_func: Callable[..., Any], options: dict[str, Any]) -> None:
        self.py_func = py_func
        self.options = options
        self._dispatcher: Any = None
        functools.update_wrapper(self, py_func)
        _pending.append(self)

    @property
    def dispatcher(self) -> Any:
        if self._dispatcher is None:
            _materialise()
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return self.dispatcher(*args)

    def __getattr__(self, name: str) -> Any:  # signatures, stats, ... of the dispatcher
        if name.startswith("__") or name in ("py_func", "options", "_dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)


_pending: list[LazyKernel] = []
_numba: Any = None
# What must be registered with numba before any kernel compiles (``on_numba``).
_hooks: list[Callable[[Any], None]] = []
# Two threads may call their first kernels at once (the daemon's planner and control loop).
_materialise_lock = threading.Lock()


def numba_imported() -> bool:
    """True once a kernel has been called in this process (numba is imported then)."""
    return _numba is not None


def numba_module() -> Any:
    """numba, imported now if it was not (and every lazy kernel made ready to compile)."""
    if _numba is None:
        _materialise()
    return _numba


def _materialise() -> None:
    global _numba, prange
    import numba

    with _materialise_lock:  # ``kernel`` takes it too: no lazy kernel is made meanwhile
        if _numba is None:
            for hook in _hooks:
                hook(numba)
        made = {id(lazy): numba.njit(cache=True, **lazy.options)(lazy.py_func)
                for lazy in _pending if lazy._dispatcher is None}
        prange = numba.prange
        _rebind_everywhere(numba, made)
        # only now may another thread reach a dispatcher (``LazyKernel.dispatcher`` does not
        # wait for the lock once it is set): every name it compiles against is rebound, and
        # a kernel compiled against ``range`` would be cached as its serial form for good
        for lazy in _pending:
            if id(lazy) in made:
                lazy._dispatcher = made[id(lazy)]
        _pending.clear()
        _numba = numba


def _rebind_everywhere(numba: Any, made: dict[int, Any]) -> None:
    """Every module name bound to a lazy kernel or the ``prange`` placeholder, rebound."""
    for name, module in list(sys.modules.items()):
        if module is None or name.split(".", 1)[0] not in _OUR_PACKAGES:
            continue
        namespace = vars(module)
        for attr, value in list(namespace.items()):
            if isinstance(value, LazyKernel):
                real = made.get(id(value), value._dispatcher)
                if real is not None:
                    namespace[attr] = real
            elif value is range and attr == "prange":
                namespace[attr] = numba.prange


def on_numba(hook: Callable[[Any], None]) -> None:
    """Call ``hook(numba)`` before any kernel compiles (an ``overload`` the kernels use),
    now if numba is already imported."""
    with _materialise_lock:
        if _numba is not None:
            hook(_numba)
        else:
            _hooks.append(hook)


def kernel(**options: Any) -> Callable[[F], F]:
    """``numba.njit(cache=True, **options)``, made when first used (``LazyKernel``); once
    numba is imported, the dispatcher at once."""

    def wrap(py_func: F) -> F:
        with _materialise_lock:
            if _numba is not None:
                return _numba.njit(cache=True, **options)(py_func)  # type: ignore[no-any-return]
            return LazyKernel(py_func, options)  # type: ignore[return-value]

    return wrap


def serial_and_parallel(py_func: Callable[..., Any]) -> tuple[Any, Any]:
    """(serial, parallel) cached ``njit`` dispatchers of one ``prange`` body."""
    serial = kernel(nogil=True)(py_func)
    twin = types.FunctionType(py_func.__code__, py_func.__globals__,
                              py_func.__name__ + "_parallel", py_func.__defaults__,
                              py_func.__closure__)
    twin.__qualname__ = py_func.__qualname__ + "_parallel"
    twin.__module__ = py_func.__module__
    twin.__doc__ = py_func.__doc__
    twin.__annotations__ = dict(py_func.__annotations__)
    parallel = kernel(nogil=True, parallel=True)(twin)
    return serial, parallel


# A long-running process (the daemon) that has compiled the kernels anyway plans small maps
# with them too: the numpy forms save compiling, not time (a warm studio replan takes ~60 ms
# with them, ~13 ms with the kernels: the brute-force neighbour lists are n^2). Both forms
# give the same answer, so switching changes no plan, with one exception: the geodesic
# distances (``planners.reach_contact.geodesic_sweeps``: the reachable space and the view's
# flight distances) agree to ~1e-12, the kernels' repair tolerance, so a reach count at the
# tether's length or a tie between two viewpoints may come out either way.
_kernels_for_small = False


def use_kernels_for_small_maps(on: bool) -> None:
    """Plan small maps with the kernels (True) or the numpy forms (False, the default: what
    a fresh process wants). Set it only from the thread that plans, between plans."""
    global _kernels_for_small
    _kernels_for_small = bool(on)


def small_map(voxels: int) -> bool:
    """True when a map (or C-space) of ``voxels`` voxels takes the small-map forms."""
    return voxels <= SMALL_MAP_VOXELS and not _kernels_for_small


def small_roadmap(nodes: int) -> bool:
    """True when a roadmap of ``nodes`` nodes takes the numpy neighbour lists and search."""
    return nodes <= SMALL_ROADMAP_NODES and not _kernels_for_small


def threads_pay(work: float, min_work: float = PARALLEL_MIN_WORK) -> bool:
    """True when ``work`` (at least ``min_work``) is worth a parallel region on this
    process's numba threads."""
    return work >= min_work and num_threads() > 1


def num_threads() -> int:
    """numba's thread count for parallel kernels (imports numba)."""
    return int(numba_module().get_num_threads())
