"""A numba cache entry valid exactly while its package's sources are unchanged.

Numba stamps a cached kernel with a hash of its own source file only. A kernel inlines the
kernels it calls from other files of the package (``_motion_hits`` in ``validity.py`` links
``walk_hits`` from ``collision.py``), so after an upgrade that changes ``collision.py`` alone,
``validity.py``'s entries would still load, with the old walk compiled in. This locator
stamps each entry with a hash of every ``.py`` file of the kernel's directory and of
``planners/``: an upgrade recompiles what it changed, a reinstall of the same sources (new
file times, same bytes) reuses the whole cache. ``missiond.cli`` selects it through numba's
``NUMBA_CACHE_LOCATOR_CLASSES`` with the cache in ``NUMBA_CACHE_DIR``; reading the sources
(~150 kB, hashed once per directory and process) is the only I/O here.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path
from typing import Any

try:
    from numba.core.caching import UserProvidedCacheLocator
except ImportError:  # numba < 0.62 spells it privately (and ignores the locator setting)
    from numba.core.caching import (  # type: ignore[attr-defined, no-redef]
        _UserProvidedCacheLocator as UserProvidedCacheLocator,
    )

PLANNERS_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PLANNERS_DIR.parent


@functools.cache
def sources_digest(directory: Path) -> bytes:
    """SHA-256 over the names and bytes of the ``.py`` files of ``directory`` and of
    ``planners/`` (sorted, so the order of the file system does not matter)."""
    h = hashlib.sha256()
    for d in sorted({directory, PLANNERS_DIR}):
        for path in sorted(d.glob("*.py")):
            h.update(str(path.relative_to(PROJECT_DIR)).encode())
            h.update(path.read_bytes())
    return h.digest()


class PackageStampLocator(UserProvidedCacheLocator):
    """``NUMBA_CACHE_DIR`` entries of the kernels in ``planners/`` and ``hal/``, stamped with
    ``sources_digest`` of their directory."""

    def get_source_stamp(self) -> Any:
        return sources_digest(Path(self._py_file).resolve().parent)

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        path = Path(py_file).resolve()
        ours = any(path.is_relative_to(PROJECT_DIR / pkg) for pkg in ("planners", "hal"))
        if not ours or not os.path.exists(py_file):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[no-untyped-call]
