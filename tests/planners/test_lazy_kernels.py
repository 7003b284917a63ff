"""Numba is imported on a kernel's first call (``planners.jit.kernel``), and from then on
every module's name for a kernel is its dispatcher, so kernels calling kernels compile; two
threads making their first calls at once both get answers. Fresh interpreters, since the
test process has long imported numba."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO

FIRST_CALL = """
import sys
import numpy as np
import planners.confined, planners.contact, planners.raycast, planners.validity
assert 'numba' not in sys.modules, 'importing the planners imported numba'
from planners import collision, confined, jit
assert isinstance(collision.segment_blocked, jit.LazyKernel)
occ = np.zeros((4, 4, 4), dtype=np.bool_)
occ[2, 2, 2] = True
a, b = np.array([0.5, 0.5, 0.5]), np.array([3.5, 3.5, 3.5])
assert collision.segment_blocked(occ, a, b)           # a kernel calling a kernel (walk_hits)
assert not collision.segment_blocked(occ, a, np.array([0.5, 3.5, 0.5]))
assert 'numba' in sys.modules
for module in (collision, confined):
    for name in ('segment_blocked', 'walk_hits', 'sweep_first_block'):
        value = getattr(module, name, None)
        assert value is None or not isinstance(value, jit.LazyKernel), (module, name)
assert collision.prange is not range                  # numba.prange in kernel bodies
pivot = np.array([0.5, 2.5, 2.5])
t, x = confined.sweep_first_block(occ, pivot, np.array([3.5, 0.5, 2.5]), np.array([3.5, 3.5, 2.5]))
assert t >= 0.0 and np.isfinite(x).all(), (t, x)      # the sweep meets the voxel
print('ok')
"""

THREADS = """
import threading
import numpy as np
from planners import collision, confined
occ = np.zeros((6, 6, 6), dtype=np.bool_)
occ[3, 3, :] = True
a, b = np.array([0.5, 3.5, 3.5]), np.array([5.5, 3.5, 3.5])
results = {}
def ask(name, fn):
    results[name] = fn()
threads = [
    threading.Thread(target=ask, args=('walk', lambda: bool(collision.segment_blocked(occ, a, b)))),
    threading.Thread(target=ask, args=('confined', lambda: bool(confined.is_obstacle_confined(
        occ, a, b, np.array([3.5, 0.5, 3.5]))))),
]
for t in threads: t.start()
for t in threads: t.join()
assert results == {'walk': True, 'confined': True}, results
print('ok')
"""


def run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_numba_comes_with_the_first_kernel_call_and_every_name_is_rebound() -> None:
    r = run(FIRST_CALL)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_two_threads_making_their_first_kernel_calls_at_once() -> None:
    r = run(THREADS)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
