"""``planners.kernel_cache``: a cached kernel loads while its package's sources are unchanged
(whatever their file times, as after a reinstall) and compiles again when any of them changes
(an upgrade of a file whose kernels it inlines)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from missiond.cli import KERNEL_CACHE_LOCATORS

REPO = Path(__file__).resolve().parents[2]
# one small kernel that inlines another file's (collision.segment_blocked -> walk_hits)
PROBE = """
import numpy as np
from planners.confined import is_obstacle_confined
occ = np.zeros((2, 2, 2), dtype=np.bool_)
is_obstacle_confined(occ, np.zeros(3) + 0.5, np.ones(3) + 0.5, np.asarray([1.5, 0.5, 0.5]))
print(is_obstacle_confined.stats.cache_hits.most_common(1) != [])
"""


def _hit(tree: Path, cache: Path) -> bool:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache),
               NUMBA_CACHE_LOCATOR_CLASSES=KERNEL_CACHE_LOCATORS)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=tree, check=True,
                         capture_output=True, text=True)
    return out.stdout.strip() == "True"


def test_a_cached_kernel_reloads_until_its_package_changes(tmp_path: Path) -> None:
    tree = tmp_path / "tree"
    shutil.copytree(REPO / "planners", tree / "planners",
                    ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    assert not _hit(tree, cache)  # compiled
    assert _hit(tree, cache)  # loaded
    for f in (tree / "planners").glob("*.py"):
        os.utime(f, (1, 1))  # reinstalled: same bytes, new times
    assert _hit(tree, cache)
    collision = tree / "planners" / "collision.py"
    collision.write_text(collision.read_text() + "\n# upgraded\n")
    assert not _hit(tree, cache)  # confined.py unchanged, but what it inlines changed
