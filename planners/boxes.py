"""Occupied voxels as boxes: the greedy decomposition the reachability sweep, the inflation
of a voxel-only map and the simulated world's faces and edges share.

A map rasterised from boxes keeps them; a robot's voxel map (``.npz``, ``.bt``) has none, and
its walls and furniture are still a few hundred boxes once the voxels are merged (a 16 M-voxel
office floor from its 227 boxes: 231, in 22 ms), so growing boxes beats dilating voxels.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import numpy.typing as npt

from planners.bits import (
    Occupancy,
    clear_voxel,
    grid_shape,
    grid_shape_of,
    pack_rows,
    slabs,
    voxel,
    zeros,
)
from planners.jit import kernel

BoolArray = npt.NDArray[np.bool_]


@kernel(nogil=True)
def _decompose_boxes(left: Occupancy) -> npt.NDArray[np.int32]:
    """Occupied voxels of ``left`` as disjoint voxel-aligned boxes (greedy: grow along k,
    then j, then i); rows are ``i0, i1, j0, j1, k0, k1`` half-open. Their union is exactly
    the occupancy ``left`` held; it is cleared as the boxes take it (a copy: bool, or
    writeable ``Bits``)."""
    n0, n1, n2 = grid_shape(left)
    cap = 256
    out = np.empty((cap, 6), dtype=np.int32)
    nb = 0
    for i in range(n0):
        for j in range(n1):
            any_left = False
            for k in range(n2):
                any_left |= voxel(left, i, j, k)
            if not any_left:
                continue
            for k in range(n2):
                if not voxel(left, i, j, k):
                    continue
                k1 = k + 1
                while k1 < n2 and voxel(left, i, j, k1):
                    k1 += 1
                j1 = j + 1
                while j1 < n1:
                    ok = True
                    for kk in range(k, k1):
                        ok &= voxel(left, i, j1, kk)
                    if not ok:
                        break
                    j1 += 1
                i1 = i + 1
                while i1 < n0:
                    ok = True
                    for jj in range(j, j1):
                        for kk in range(k, k1):
                            ok &= voxel(left, i1, jj, kk)
                    if not ok:
                        break
                    i1 += 1
                for ii in range(i, i1):
                    for jj in range(j, j1):
                        for kk in range(k, k1):
                            clear_voxel(left, ii, jj, kk)
                if nb == cap:
                    grown = np.empty((2 * cap, 6), dtype=np.int32)
                    for r in range(cap):  # a loop: a slice copy compiles numba's
                        for c in range(6):  # shape-error formatting (~3 s of a cold start)
                            grown[r, c] = out[r, c]
                    out = grown
                    cap *= 2
                out[nb, 0] = i
                out[nb, 1] = i1
                out[nb, 2] = j
                out[nb, 3] = j1
                out[nb, 4] = k
                out[nb, 5] = k1
                nb += 1
    return out[:nb].copy()


def _scratch(occ: BoolArray) -> Occupancy:
    """What ``_decompose_boxes`` clears as it goes: a copy of ``occ``, packed on a large map
    (1/8 B per voxel, ``planners.inflation.packs``)."""
    from planners.inflation import packs  # planners.inflation imports this module

    if not packs(occ.shape):
        return occ.copy()
    left = zeros((int(occ.shape[0]), int(occ.shape[1]), int(occ.shape[2])))
    for x0, x1 in slabs(grid_shape_of(left)):
        left[x0:x1, :, :, 0] = pack_rows(occ[x0:x1])
    return left


def occupied_boxes(occ: BoolArray, *, threads: int = 2) -> npt.NDArray[np.int32]:
    """``_decompose_boxes`` over ``threads`` slabs along i at once (the kernel releases the
    GIL); boxes are cut at slab borders, their union is still exactly ``occ``."""
    n0 = occ.shape[0]
    parts = max(1, min(threads, n0 // 16))
    if parts == 1 or occ.size < 1 << 20:
        return _decompose_boxes(_scratch(occ))
    cuts = np.linspace(0, n0, parts + 1).astype(np.int64)

    scratches = [_scratch(occ[cuts[s] : cuts[s + 1]]) for s in range(parts)]
    with ThreadPoolExecutor(parts) as pool:
        pieces = list(pool.map(_decompose_boxes, scratches))
    for s, piece in enumerate(pieces):
        piece[:, 0:2] += cuts[s]
    return np.concatenate(pieces)


