"""Nearest neighbours of roadmap nodes: per node its k nearest *earlier* nodes (OMPL's PRM
rule), from uniform-grid buckets, and a space-filling order of the nodes (numba kernels).
"""

from __future__ import annotations

import numpy as np

from planners import jit
from planners.grid import FloatArray, IntArray
from planners.jit import kernel, prange, serial_and_parallel, threads_pay


@kernel(nogil=True, inline="always")
def _gap(dc: int, offset: float, width: float) -> float:
    """Distance along one axis from a point (``offset`` into its cell) to the cell ``dc``
    cells away."""
    if dc > 0:
        return (dc - 1) * width + (width - offset)
    if dc < 0:
        return (-dc - 1) * width + offset
    return 0.0


@kernel(nogil=True, inline="always")
def _insert(
    bd: FloatArray, bj: IntArray, row: int, have: int, k: int, d: float, j: int
) -> int:
    """Insert (d, j) into row ``row`` of the ascending best-k lists; returns the new count."""
    if have == k and d >= bd[row, k - 1]:
        return have
    q = have if have < k else k - 1
    while q > 0 and bd[row, q - 1] > d:
        bd[row, q] = bd[row, q - 1]
        bj[row, q] = bj[row, q - 1]
        q -= 1
    bd[row, q] = d
    bj[row, q] = j
    return have + 1 if have < k else have


@kernel(nogil=True)
def _knn_buckets(
    nodes: FloatArray, count: int, per_cell: float
) -> tuple[FloatArray, FloatArray, IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """Uniform-grid buckets of about ``per_cell`` of the first ``count`` nodes: per node its
    cell, per cell its nodes (ascending index) as a CSR ``start`` / ``items``, and their
    coordinates ``xyz`` in that order (a cell's nodes are read from consecutive memory)."""
    lo = np.empty(3)
    hi = np.empty(3)
    for ax in range(3):
        lo[ax] = nodes[:count, ax].min()
        hi[ax] = nodes[:count, ax].max()
    ext = np.maximum(hi - lo, 1e-9)
    side = (ext[0] * ext[1] * ext[2] / max(count / per_cell, 1.0)) ** (1.0 / 3.0)
    g = np.empty(3, dtype=np.int64)
    for ax in range(3):
        g[ax] = max(1, min(int(ext[ax] / side), 1 << 10))
    cell_w = ext / g
    cell = np.empty((count, 3), dtype=np.int64)
    cid = np.empty(count, dtype=np.int64)
    for i in range(count):
        for ax in range(3):
            c = int((nodes[i, ax] - lo[ax]) / cell_w[ax])
            cell[i, ax] = min(max(c, 0), g[ax] - 1)
        cid[i] = (cell[i, 0] * g[1] + cell[i, 1]) * g[2] + cell[i, 2]
    n_cells = g[0] * g[1] * g[2]
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(count):
        start[cid[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(count, dtype=np.int64)
    for i in range(count):  # in index order, so each cell lists its nodes ascending
        items[fill[cid[i]]] = i
        fill[cid[i]] += 1
    xyz = np.empty((count, 3))
    for m in range(count):
        xyz[m, 0] = nodes[items[m], 0]
        xyz[m, 1] = nodes[items[m], 1]
        xyz[m, 2] = nodes[items[m], 2]
    return lo, cell_w, g, cell, start, items, xyz


@kernel(nogil=True)
def _earlier_node(
    i: int, nodes: FloatArray, k: int,
    lo: FloatArray, cell_w: FloatArray, g: IntArray, cell: IntArray, start: IntArray,
    items: IntArray, xyz: FloatArray, early: IntArray, early_d: FloatArray,
) -> None:
    """Row i of ``_knn_earlier`` from buckets holding node i: ring by ring around i's cell,
    skipping cells farther than the current k-th distance and, in each cell, the nodes from
    i on (a cell lists its nodes ascending), until no cell outside the ring can be nearer."""
    k_early = min(k, i)
    have = 0
    px = nodes[i, 0]
    py = nodes[i, 1]
    pz = nodes[i, 2]
    cx = cell[i, 0]
    cy = cell[i, 1]
    cz = cell[i, 2]
    ox = px - (lo[0] + cx * cell_w[0])
    oy = py - (lo[1] + cy * cell_w[1])
    oz = pz - (lo[2] + cz * cell_w[2])
    gmax = max(g[0], max(g[1], g[2]))
    for r in range(gmax + 1):
        for ix in range(max(cx - r, 0), min(cx + r, g[0] - 1) + 1):
            gx = _gap(ix - cx, ox, cell_w[0])
            for iy in range(max(cy - r, 0), min(cy + r, g[1] - 1) + 1):
                gy = _gap(iy - cy, oy, cell_w[1])
                edge = abs(ix - cx) == r or abs(iy - cy) == r
                step = 1 if (edge or r == 0) else 2 * r
                for iz in range(cz - r, cz + r + 1, step):
                    if iz < 0 or iz >= g[2]:
                        continue
                    gz = _gap(iz - cz, oz, cell_w[2])
                    if have == k_early and gx * gx + gy * gy + gz * gz >= early_d[i, k - 1]:
                        continue
                    cc = (ix * g[1] + iy) * g[2] + iz
                    for m in range(start[cc], start[cc + 1]):
                        j = items[m]
                        if j >= i:
                            break
                        ex = xyz[m, 0] - px
                        ey = xyz[m, 1] - py
                        ez = xyz[m, 2] - pz
                        have = _insert(early_d, early, i, have, k, ex * ex + ey * ey + ez * ez, j)
        # every cell outside the ring's cube is at least this far from node i
        reach = min(
            min(ox + r * cell_w[0], (r + 1) * cell_w[0] - ox),
            min(oy + r * cell_w[1], (r + 1) * cell_w[1] - oy),
            min(oz + r * cell_w[2], (r + 1) * cell_w[2] - oz),
        )
        if have == k_early and early_d[i, k - 1] <= reach * reach:
            break


def _knn_earlier(nodes: FloatArray, k: int, per_cell: float = 3.0) -> tuple[IntArray, FloatArray]:
    """Per node i its ``k`` nearest nodes among 0..i-1, nearest first, rows padded with
    -1 / inf (OMPL's PRM rule: a new milestone connects to its k nearest earlier ones).

    The first 8k rows by brute force; then rows i in [s, 2s) are searched in buckets of
    the first 2s nodes (s doubling), so at least half of what a bucket holds is earlier
    than i and a search reads a few cells, however early i is. The rows of a level are
    shared among threads."""
    n = nodes.shape[0]
    early = np.full((n, k), -1, dtype=np.int64)
    early_d = np.full((n, k), np.inf)
    if n < 2 or k < 1:
        return early, early_d
    brute = min(8 * k + 1, n)
    for i in range(1, brute):
        have = 0
        for j in range(i):
            ex = nodes[j, 0] - nodes[i, 0]
            ey = nodes[j, 1] - nodes[i, 1]
            ez = nodes[j, 2] - nodes[i, 2]
            have = _insert(early_d, early, i, have, k, ex * ex + ey * ey + ez * ez, j)
    first = brute
    while first < n:
        last = min(2 * first, n)
        lo, cell_w, g, cell, start, items, xyz = _knn_buckets(nodes, last, per_cell)
        for i in prange(first, last):
            _earlier_node(i, nodes, k, lo, cell_w, g, cell, start, items, xyz, early, early_d)
        first = last
    for i in range(n):
        for q in range(k):
            early_d[i, q] = np.sqrt(early_d[i, q])
    return early, early_d


_knn_earlier_serial, _knn_earlier_parallel = serial_and_parallel(_knn_earlier)

# From this many nodes the rows of a level are searched on every thread (below, a level's
# rows take well under a millisecond on one).
PARALLEL_MIN_NODES = 4096


def knn_earlier(nodes_m: FloatArray, k: int) -> tuple[IntArray, FloatArray]:
    """(n, k) indices (-1 padded) and distances of each node's k nearest earlier nodes;
    by brute force in numpy for a small roadmap (``planners.jit.SMALL_ROADMAP_NODES``)."""
    nodes = np.ascontiguousarray(nodes_m, dtype=np.float64)
    if jit.small_roadmap(len(nodes)):
        return knn_earlier_brute(nodes, int(k))
    kernel = (_knn_earlier_parallel if threads_pay(len(nodes), PARALLEL_MIN_NODES)
              else _knn_earlier_serial)
    early: IntArray
    early_d: FloatArray
    early, early_d = kernel(nodes, int(k))
    return early, early_d


def knn_earlier_brute(nodes: FloatArray, k: int) -> tuple[IntArray, FloatArray]:
    """``_knn_earlier``'s lists from all n^2 squared distances (numpy): the same distances
    in the same arithmetic, nearest first, an equal distance to the lower index first (as
    the kernel orders a duplicate node; distinct nodes at exactly equal distances are the
    only case where its bucket order could differ)."""
    n = len(nodes)
    early = np.full((n, k), -1, dtype=np.int64)
    early_d = np.full((n, k), np.inf)
    if n < 2 or k < 1:
        return early, early_d
    x, y, z = nodes[:, 0], nodes[:, 1], nodes[:, 2]
    # ex * ex + ey * ey + ez * ez in that order, in place: two n x n arrays, not six
    d2 = np.subtract(x[None, :], x[:, None])
    d2 *= d2
    e = np.subtract(y[None, :], y[:, None])
    e *= e
    d2 += e
    np.subtract(z[None, :], z[:, None], out=e)
    e *= e
    d2 += e
    np.copyto(d2, np.inf, where=~np.tri(n, k=-1, dtype=np.bool_))  # only earlier nodes
    m = min(k, n - 1)
    kth = np.partition(d2, m - 1, axis=1)[:, m - 1]
    rows, cols = np.nonzero(d2 <= kth[:, None])  # the m nearest, and any tied with the m-th
    vals = d2[rows, cols]
    order = np.lexsort((cols, vals, rows))
    rows, cols, vals = rows[order], cols[order], vals[order]
    rank = np.arange(len(rows)) - np.searchsorted(rows, np.arange(n))[rows]
    keep = (rank < m) & np.isfinite(vals)
    early[rows[keep], rank[keep]] = cols[keep]
    early_d[rows[keep], rank[keep]] = np.sqrt(vals[keep])
    return early, early_d


def spatial_order(nodes: FloatArray, per_cell: float = 3.0) -> IntArray:
    """A permutation of the nodes cell by cell of a uniform grid (cells in raster order)."""
    order: IntArray = _knn_buckets(nodes, len(nodes), per_cell)[5]
    return order

