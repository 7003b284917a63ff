"""Bit-packed occupancy: one bit per voxel, for the grids a planner derives from a large map.

A 480 M-voxel map is 480 MB as a ``bool`` grid, and its UAV C-space another 480 MB; packed,
the C-space is 60 MB. Bit ``k & 63`` of word ``words[i, j, k >> 6]`` is voxel (i, j, k)
(rows padded with zero bits to whole 64-bit words); ``shape`` is the grid's true shape, so
a kernel's bounds checks are the ones it makes on a ``bool`` grid.

Kernels read a voxel with ``voxel(occ, i, j, k)`` (and ``grid_shape``, ``set_voxel``,
``clear_voxel``), which numba compiles to ``occ[i, j, k]`` for a ``bool`` grid and to the
bit operation for ``Bits`` (an ``overload`` each, told apart by the array's rank): one kernel
body, a specialisation per layout, the same answer. A kernel writing bits in parallel gives
each thread whole rows (a word is never shared). A small map (``planners.jit.SMALL_MAP_VOXELS``)
is packed only by the warm-up, with the kernels on (``planners.inflation.pack_every_cspace``):
the numpy forms read ``bool`` grids.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from planners.jit import on_numba

BoolArray = npt.NDArray[np.bool_]
WordArray = npt.NDArray[np.uint64]
IntArray = npt.NDArray[np.int64]

# Voxels a slab of work unpacks or packs at a time (a bool slab of 8 MB).
SLAB_VOXELS = 1 << 23


# A packed grid as the kernels take it: a read-only (nx, ny, words, nz) uint64 view of the
# (nx, ny, words) words whose last axis has stride 0, so the array's shape carries the true
# nz at no memory cost (a numba parallel kernel takes arrays, not structures).
Bits = npt.NDArray[np.uint64]

# What the walk kernels take: a bool grid or its bits.
Occupancy = BoolArray | Bits


def is_packed(occ: Occupancy) -> bool:
    return occ.ndim == 4


def bits_of(words: WordArray, nz: int) -> Bits:
    """The kernels' view of (nx, ny, words_per_row(nz)) words."""
    w = np.ascontiguousarray(words, dtype=np.uint64)
    view = np.lib.stride_tricks.as_strided(
        w, shape=(*w.shape, int(nz)), strides=(*w.strides, 0), writeable=False)
    return view


def zeros(shape: tuple[int, int, int]) -> Bits:
    """An empty packed grid the kernels may write (``set_voxel``, ``clear_voxel``)."""
    words = np.zeros((shape[0], shape[1], words_per_row(shape[2])), dtype=np.uint64)
    view = np.lib.stride_tricks.as_strided(
        words, shape=(*words.shape, int(shape[2])), strides=(*words.strides, 0),
        writeable=True)
    return view


def invert(bits: Bits) -> Bits:
    """The complement (padding bits kept zero)."""
    nx, ny, nz = grid_shape_of(bits)
    words = ~words_of(bits)
    tail = nz % 64
    if tail:
        words[:, :, -1] &= np.uint64((1 << tail) - 1)
    return bits_of(words, nz)


def words_of(bits: Occupancy) -> WordArray:
    """The (nx, ny, words) words of ``Bits``."""
    words: WordArray = bits[:, :, :, 0]  # type: ignore[assignment]
    return words


def grid_shape_of(occ: Occupancy) -> tuple[int, int, int]:
    """The grid's shape (nx, ny, nz) of a bool grid or ``Bits``."""
    s = occ.shape
    if is_packed(occ):
        return int(s[0]), int(s[1]), int(s[3])
    return int(s[0]), int(s[1]), int(s[2])


def voxels(occ: Occupancy) -> int:
    """Voxels of a bool grid or of ``Bits``."""
    n0, n1, n2 = grid_shape_of(occ)
    return n0 * n1 * n2


def words_per_row(nz: int) -> int:
    return -(-int(nz) // 64)


def pack_rows(occ: BoolArray) -> WordArray:
    """(nx, ny, nz) bool -> (nx, ny, words_per_row(nz)) uint64."""
    nx, ny, nz = occ.shape
    nw = words_per_row(nz)
    if nz != nw * 64:
        padded = np.zeros((nx, ny, nw * 64), dtype=np.bool_)
        padded[:, :, :nz] = occ
        occ = padded
    packed = np.packbits(occ, axis=2, bitorder="little")
    return np.ascontiguousarray(packed).view(np.dtype("<u8")).astype(np.uint64, copy=False)


def unpack_rows(words: WordArray, nz: int) -> BoolArray:
    """The inverse of ``pack_rows`` (a slab of rows)."""
    as_bytes = np.ascontiguousarray(words.astype(np.dtype("<u8"), copy=False)).view(np.uint8)
    out = np.unpackbits(as_bytes, axis=2, count=nz, bitorder="little")
    return out.view(np.bool_)


def slabs(shape: tuple[int, int, int]) -> Iterator[tuple[int, int]]:
    """[x0, x1) slabs of about ``SLAB_VOXELS`` voxels covering the first axis."""
    per_x = max(1, int(shape[1]) * int(shape[2]))
    step = max(1, SLAB_VOXELS // per_x)
    for x0 in range(0, int(shape[0]), step):
        yield x0, min(int(shape[0]), x0 + step)


def pack(occ: BoolArray) -> Bits:
    """A bool grid packed, a slab at a time (no grid-sized temporary)."""
    shape = (int(occ.shape[0]), int(occ.shape[1]), int(occ.shape[2]))
    words = np.empty((shape[0], shape[1], words_per_row(shape[2])), dtype=np.uint64)
    for x0, x1 in slabs(shape):
        words[x0:x1] = pack_rows(occ[x0:x1])
    return bits_of(words, shape[2])


def unpack(bits: Bits) -> BoolArray:
    """The whole grid as ``bool`` (1 B per voxel: for what has no packed form)."""
    shape = grid_shape_of(bits)
    out = np.empty(shape, dtype=np.bool_)
    for x0, x1 in slabs(shape):
        out[x0:x1] = unpack_rows(words_of(bits)[x0:x1], shape[2])
    return out


def occupied_at(occ: Occupancy, i: npt.ArrayLike, j: npt.ArrayLike, k: npt.ArrayLike
                ) -> BoolArray:
    """``occ[i, j, k]`` (of the unpacked grid), for index arrays inside it."""
    if not is_packed(occ):
        hit: BoolArray = occ[i, j, k]  # type: ignore[index, assignment]
        return hit
    ii, jj, kk = (np.asarray(v, dtype=np.int64) for v in (i, j, k))
    word = words_of(occ)[ii, jj, kk >> 6]
    out: BoolArray = ((word >> (kk & 63).astype(np.uint64)) & np.uint64(1)).astype(np.bool_)
    return out


def coarse_any(occ: Occupancy, block: int) -> BoolArray:
    """Is any voxel of each block x block x block block occupied (blocks at multiples of
    ``block``, the last ones cut by the grid)? A slab of whole blocks at a time for ``Bits``."""
    if not is_packed(occ):
        coarse = cast(BoolArray, occ)  # one axis at a time (no padded copy of the grid)
        for axis in range(3):
            coarse = np.logical_or.reduceat(coarse, np.arange(0, occ.shape[axis], block),
                                            axis=axis)
        return coarse
    nx, ny, nz = grid_shape_of(occ)
    step = max(1, SLAB_VOXELS // max(1, ny * nz * block)) * block
    parts = []
    for x0 in range(0, nx, step):
        part = coarse_any(unpack_rows(words_of(occ)[x0:x0 + step], nz), block)
        parts.append(part)
    return np.concatenate(parts, axis=0)


_POPCOUNT8 = np.array([bin(v).count("1") for v in range(256)], dtype=np.uint8)


def count_occupied(bits: Bits) -> int:
    """Occupied voxels (the padding bits are zero)."""
    total = 0
    for x0, x1 in slabs(grid_shape_of(bits)):
        as_bytes = np.ascontiguousarray(words_of(bits)[x0:x1]).view(np.uint8)
        total += int(_POPCOUNT8[as_bytes].sum(dtype=np.int64))
    return total


def voxel(occ: Any, i: int, j: int, k: int) -> bool:
    """Is voxel (i, j, k) occupied, in a ``bool`` grid or ``Bits`` (in kernels: compiled to
    the read of that layout; from Python: the same answer)."""
    if is_packed(occ):
        return bool((int(occ[i, j, k >> 6, 0]) >> (k & 63)) & 1)
    return bool(occ[i, j, k])


def set_voxel(out: Any, i: int, j: int, k: int) -> None:
    """Mark voxel (i, j, k) of a ``bool`` grid or writeable ``Bits`` (``zeros``)."""
    if is_packed(out):
        out[i, j, k >> 6, 0] |= np.uint64(1 << (k & 63))
    else:
        out[i, j, k] = True


def clear_voxel(out: Any, i: int, j: int, k: int) -> None:
    """Clear voxel (i, j, k) of a ``bool`` grid or writeable ``Bits``."""
    if is_packed(out):
        out[i, j, k >> 6, 0] &= ~np.uint64(1 << (k & 63))
    else:
        out[i, j, k] = False


def grid_shape(occ: Any) -> tuple[int, int, int]:
    """``grid_shape_of`` for kernels (compiled per layout)."""
    return grid_shape_of(occ)


def _install(numba: Any) -> None:
    from numba.extending import overload

    @overload(voxel, inline="always")
    def _voxel(occ: Any, i: Any, j: Any, k: Any) -> Any:
        if occ.ndim == 3:
            def read_bool(occ: Any, i: Any, j: Any, k: Any) -> Any:
                return occ[i, j, k]
            return read_bool

        def read_bit(occ: Any, i: Any, j: Any, k: Any) -> Any:
            w = occ[i, j, k >> 6, 0]
            return (w >> np.uint64(k & 63)) & np.uint64(1) != np.uint64(0)
        return read_bit

    @overload(set_voxel, inline="always")
    def _set_voxel(out: Any, i: Any, j: Any, k: Any) -> Any:
        if out.ndim == 3:
            def set_bool(out: Any, i: Any, j: Any, k: Any) -> None:
                out[i, j, k] = True
            return set_bool

        def set_bit(out: Any, i: Any, j: Any, k: Any) -> None:
            out[i, j, k >> 6, 0] |= np.uint64(1) << np.uint64(k & 63)
        return set_bit

    @overload(clear_voxel, inline="always")
    def _clear_voxel(out: Any, i: Any, j: Any, k: Any) -> Any:
        if out.ndim == 3:
            def clear_bool(out: Any, i: Any, j: Any, k: Any) -> None:
                out[i, j, k] = False
            return clear_bool

        def clear_bit(out: Any, i: Any, j: Any, k: Any) -> None:
            out[i, j, k >> 6, 0] &= ~(np.uint64(1) << np.uint64(k & 63))
        return clear_bit

    @overload(grid_shape, inline="always")
    def _grid_shape(occ: Any) -> Any:
        if occ.ndim == 3:
            def shape3(occ: Any) -> Any:
                return occ.shape
            return shape3

        def shape4(occ: Any) -> Any:
            s = occ.shape
            return (s[0], s[1], s[3])
        return shape4


if sys.byteorder != "little":  # pragma: no cover - every target of this project is little-endian
    raise ImportError("planners.bits packs words little-endian; this machine is big-endian")

on_numba(_install)
