"""OctoMap ``.bt`` maps as ``OccupancyGrid`` (the octomap-python binding, ``import octomap``).

The grid's voxels are the tree's finest cells (``res``), its bounds the tree's bounding box
over every known leaf (free or occupied, snapped to the cell lattice through the leaves'
keys, so exactly), and every occupied leaf fills the cells it spans at its own size (a pruned
leaf of depth 14 fills 4 x 4 x 4 cells). Unknown space inside the bounds is free: a ``.bt``
keeps only the maximum-likelihood occupied/free leaves its writer inserted. The grid has no
boxes (a voxel-only map, as a dense ``.npz``).

Why a child process: the binding's reader is C++ that holds the GIL while it parses (0.27 s
for a 2 MB tree, measured beside a 1 ms ticker), which would stall the daemon's control loop
from any thread; and a reader of untrusted binary data is safer where a crash or a runaway
allocation ends one short-lived process (``RLIMIT_AS``, ``RLIMIT_CPU``, a timeout) and not
the daemon. The parent reads the file bounded (``missiond.safefile``), checks its text header
itself (so no message shows what the file holds), and reads the child's answer, a dense
``.npz``, with the same bounded reader as any ``.npz`` map. Run as ``python -m
missiond.btmap`` the module is that child: ``.bt`` bytes on stdin, the ``.npz`` on stdout, a
one-line reason on stderr and exit status 2 when the tree is refused.
"""

from __future__ import annotations

import io
import math
import os
import re
import subprocess
import sys
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from missiond.limits import (
    BT_PARSE_CPU_S,
    BT_PARSE_MEMORY_BYTES,
    BT_PARSE_TIMEOUT_S,
    MAX_BT_FILE_BYTES,
    MAX_BT_HEADER_BYTES,
    check_voxels,
)
from missiond.safefile import read_bounded
from planners.errors import InputError

BT_MAGIC = b"# Octomap OcTree binary file"
# OctoMap's cell keys at its fixed depth 16: key 32768 is the cell whose lower corner is 0 m
TREE_MAX_KEY = 32768
TREE_DEPTH = 16
_ERROR_TAG = "missiond-bt-error: "
_HEADER_LINE = re.compile(rb"^(id|size|res) (\S+)$")


def read_bt(path: str, allowed_dirs: Sequence[str | os.PathLike[str]] | None = None) -> bytes:
    """The bytes of a ``.bt`` file, opened once and bounded (``MAX_BT_FILE_BYTES``)."""
    return read_bounded(path, "map", MAX_BT_FILE_BYTES, allowed_dirs)


def bt_to_npz(data: bytes, source: str) -> bytes:
    """The dense ``.npz`` of the ``.bt`` bytes ``data`` (``source`` leads messages): the
    header checked here, the tree parsed in a child process. Any thread; ``InputError``."""
    check_bt_header(data, source)
    return _run_child(data, source)


def check_bt_header(data: bytes, source: str) -> float:
    """The resolution (m) of an OctoMap binary file's header, or ``InputError``: the first line
    is OctoMap's own, then comments, ``id OcTree``, ``size N``, ``res R`` and ``data``."""
    if len(data) > MAX_BT_FILE_BYTES:
        raise InputError(f"{source}: .bt map of {len(data)} bytes is above the limit "
                         f"{MAX_BT_FILE_BYTES} bytes")
    if not data.startswith(BT_MAGIC):
        raise InputError(f"{source}: not an OctoMap binary tree (.bt): the first line is not "
                         f"'{BT_MAGIC.decode()}'")
    end = data.find(b"\ndata\n", 0, MAX_BT_HEADER_BYTES)
    if end < 0:
        raise InputError(f"{source}: .bt header: no 'data' line within the first "
                         f"{MAX_BT_HEADER_BYTES} bytes")
    fields: dict[bytes, bytes] = {}
    for line in data[:end].split(b"\n")[1:]:
        if line.startswith(b"#") or not line.strip():
            continue
        m = _HEADER_LINE.match(line.rstrip(b"\r"))
        if m is None:
            raise InputError(f"{source}: .bt header: expected 'id', 'size' or 'res' lines "
                             "before 'data'")
        fields[m.group(1)] = m.group(2)
    if fields.get(b"id") != b"OcTree":
        raise InputError(f"{source}: .bt header: id: expected OcTree (a ColorOcTree or other "
                         "tree type is not read)")
    try:
        size = int(fields.get(b"size", b""))
        res = float(fields.get(b"res", b""))
    except ValueError:
        raise InputError(f"{source}: .bt header: size and res: expected a node count and a "
                         "resolution in metres") from None
    if size < 0 or size > 8 * len(data):  # 2 bytes per inner node describe 8 children
        raise InputError(f"{source}: .bt header: size: a node count the {len(data)}-byte "
                         "file cannot hold")
    if not (math.isfinite(res) and res > 0):
        raise InputError(f"{source}: .bt header: res: expected a resolution > 0 m")
    return res


def _run_child(data: bytes, source: str) -> bytes:
    """The child's ``.npz`` answer for ``data`` (module docstring), or ``InputError``."""
    argv = [sys.executable, "-m", "missiond.btmap"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    try:
        done = subprocess.run(argv, input=data, capture_output=True, timeout=BT_PARSE_TIMEOUT_S,
                              env=env, check=False)
    except subprocess.TimeoutExpired:
        raise InputError(f"{source}: the .bt map was not read within {BT_PARSE_TIMEOUT_S:g} s"
                         ) from None
    except OSError as exc:
        raise InputError(f"{source}: cannot start the .bt reader ({exc.strerror})") from None
    if done.returncode == 0:
        return done.stdout
    lines = done.stderr.decode("utf-8", "replace").splitlines()
    why = next((ln[len(_ERROR_TAG):] for ln in reversed(lines) if ln.startswith(_ERROR_TAG)),
               None)
    if why is not None:
        raise InputError(f"{source}: {why}")
    if done.returncode < 0:
        raise InputError(f"{source}: the .bt reader ended on signal {-done.returncode} (a "
                         "corrupt tree, or one beyond its memory or CPU budget)")
    if any("MemoryError" in ln or "bad_alloc" in ln for ln in lines):
        raise InputError(f"{source}: the .bt tree is beyond the reader's memory budget "
                         f"({BT_PARSE_MEMORY_BYTES >> 20} MiB)")
    raise InputError(f"{source}: the .bt reader failed (exit status {done.returncode})")


# ---------------------------------------------------------------- the child's side


def octree_grid_arrays(tree: object) -> dict[str, npt.NDArray[np.generic]]:
    """The dense ``.npz`` arrays (``occupancy``, ``origin``, ``resolution``) of an
    ``octomap.OcTree`` (module docstring); ``InputError`` for an empty tree or one whose dense
    grid is above ``MAX_VOXELS``."""
    res = float(tree.getResolution())  # type: ignore[attr-defined]
    if not (math.isfinite(res) and res > 0):
        raise InputError(f"resolution: expected > 0 m, got {res}")
    if tree.getNumLeafNodes() == 0:  # type: ignore[attr-defined]
        raise InputError("the tree holds no known space (no leaves)")
    # a first refusal from the tree's own (single-precision) bounds, before the leaves are
    # walked: the exact bounds below differ from these by less than a cell
    lo_m = np.asarray(tree.getMetricMin(), dtype=np.float64)  # type: ignore[attr-defined]
    hi_m = np.asarray(tree.getMetricMax(), dtype=np.float64)  # type: ignore[attr-defined]
    approx = np.maximum(np.round((hi_m - lo_m) / res), 1.0)
    check_voxels(float(np.prod(approx)), "the tree's bounding box",
                 f"{np.round(hi_m - lo_m, 3).tolist()} m at {res:g} m")
    lows: list[tuple[int, int, int]] = []
    sizes: list[int] = []
    occupied: list[bool] = []
    for leaf in tree.begin_leafs():  # type: ignore[attr-defined]
        cells = 1 << (TREE_DEPTH - int(leaf.getDepth()))
        key = leaf.getKey()
        half = cells >> 1  # a leaf's key is its centre cell's: lower corner + half its size
        lows.append((int(key[0]) - half, int(key[1]) - half, int(key[2]) - half))
        sizes.append(cells)
        occupied.append(bool(tree.isNodeOccupied(leaf)))  # type: ignore[attr-defined]
    low = np.asarray(lows, dtype=np.int64).reshape(-1, 3)
    size = np.asarray(sizes, dtype=np.int64)
    occ = np.asarray(occupied, dtype=np.bool_)
    key_lo = low.min(axis=0)
    key_hi = (low + size[:, None]).max(axis=0)
    shape = key_hi - key_lo
    check_voxels(float(np.prod(shape.astype(np.float64))), "the tree's bounding box",
                 f"shape {tuple(int(n) for n in shape)} at {res:g} m")
    grid = np.zeros(tuple(int(n) for n in shape), dtype=np.bool_)
    for cells in np.unique(size[occ]).tolist():
        corners = low[occ & (size == cells)] - key_lo
        if cells <= 4:  # fancy indexing for the small leaves (most of a scan's)
            r = np.arange(cells)
            off = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
            idx = (corners[:, None, :] + off[None, :, :]).reshape(-1, 3)
            grid[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        else:  # few: each covers at least 512 cells
            for i, j, k in corners.tolist():
                grid[i:i + cells, j:j + cells, k:k + cells] = True
    origin = (key_lo - TREE_MAX_KEY).astype(np.float64) * res
    return {"occupancy": grid, "origin": origin, "resolution": np.full(3, res)}


def _limit_child() -> None:
    """The child's budget: its address space and CPU time (Linux; elsewhere the parent's
    timeout alone)."""
    try:
        import resource
    except ImportError:
        return
    for kind, most in ((resource.RLIMIT_AS, BT_PARSE_MEMORY_BYTES),
                       (resource.RLIMIT_CPU, BT_PARSE_CPU_S)):
        soft, hard = resource.getrlimit(kind)
        cap = most if hard == resource.RLIM_INFINITY else min(most, hard)
        resource.setrlimit(kind, (cap, hard))


def _child_main() -> int:
    _limit_child()
    data = sys.stdin.buffer.read(MAX_BT_FILE_BYTES + 1)
    try:
        if len(data) > MAX_BT_FILE_BYTES:
            raise InputError(f".bt map above the limit {MAX_BT_FILE_BYTES} bytes")
        import octomap

        tree = octomap.OcTree(0.1)
        if not tree.readBinary(data):  # a stream when the bytes start with BT_MAGIC
            raise InputError("the OctoMap reader refused the tree data (truncated, corrupt, "
                             "or a node count that does not match the header)")
        arrays = octree_grid_arrays(tree)
    except InputError as exc:
        sys.stderr.write(f"{_ERROR_TAG}{exc}\n")
        return 2
    except MemoryError:
        sys.stderr.write(f"{_ERROR_TAG}the .bt tree is beyond the reader's memory budget "
                         f"({BT_PARSE_MEMORY_BYTES >> 20} MiB)\n")
        return 2
    out = io.BytesIO()
    np.savez(out, **arrays)  # type: ignore[arg-type]
    sys.stdout.buffer.write(out.getvalue())
    sys.stdout.buffer.flush()
    return 0

if __name__ == "__main__":
    raise SystemExit(_child_main())
