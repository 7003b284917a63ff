"""The roadmap graph: nodes and weighted edges, connected components, the nearest nodes of a
point and the compiled Dijkstra a query runs (numba kernels; no sampling or validity here).

A small roadmap (``planners.jit.SMALL_ROADMAP_NODES``) is searched in numpy: nearest nodes by
brute force, components by label propagation, shortest paths by Bellman-Ford relaxation to
the fixpoint. Each gives its kernel's answer (the same distances in the same arithmetic; with
positive weights the shortest-path fixpoint is unique), so only exactly equal distances (a
tie between two paths or two nodes) could be resolved differently.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from planners import jit
from planners.grid import FloatArray, IntArray
from planners.jit import kernel

if TYPE_CHECKING:
    from scipy import sparse
    from scipy.spatial import cKDTree

# One direction per edge, row i holding node i's edges: (indptr, column, weight).
Csr = tuple[IntArray, IntArray, FloatArray]


@dataclass(frozen=True, slots=True)
class Roadmap:
    """Nodes (n, 3) in world metres and an undirected weighted graph over them (its CSR
    arrays: scipy.sparse costs 0.4 s to import and a query does not need it)."""

    nodes_m: FloatArray
    edges: IntArray  # (m, 2), i < j
    csr: Csr
    component: IntArray  # connected-component label per node
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def graph(self) -> sparse.csr_matrix:
        """The graph as a scipy CSR matrix (for callers that want scipy's tools)."""
        from scipy import sparse

        n = len(self.nodes_m)
        indptr, indices, weights = self.csr
        return sparse.csr_matrix((weights, indices, indptr), shape=(n, n))

    def nearest_tree(self) -> cKDTree:
        """A k-d tree over the nodes, made on the first query and kept (a multi-leg plan
        queries one roadmap once per leg)."""
        if "tree" not in self._cache:
            from scipy.spatial import cKDTree  # 0.25 s to import; a small roadmap never does

            self._cache["tree"] = cKDTree(self.nodes_m)
        out: cKDTree = self._cache["tree"]
        return out

    def nearest(self, point_m: FloatArray, k: int) -> tuple[FloatArray, IntArray]:
        """(distances, indices) of the ``k`` nodes nearest to a point, nearest first: the
        k-d tree's answer (a small roadmap measures every node, in the tree's arithmetic)."""
        if not jit.small_roadmap(len(self.nodes_m)):
            dist, idx = self.nearest_tree().query(point_m, k=k)
            return np.atleast_1d(dist), np.atleast_1d(idx).astype(np.int64)
        e = self.nodes_m - np.asarray(point_m, dtype=np.float64)
        d = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
        idx = np.argsort(d, kind="stable")[:k].astype(np.int64)
        return d[idx], idx

    def adjacency(self) -> tuple[IntArray, IntArray, FloatArray]:
        """Both directions of every edge as CSR (indptr, indices, weights), made on the
        first query and kept."""
        if "adjacency" not in self._cache:
            indptr, indices, weights = self.csr
            self._cache["adjacency"] = _symmetric_csr(
                len(self.nodes_m), indptr.astype(np.int64), indices.astype(np.int64),
                weights.astype(np.float64))
        out: tuple[IntArray, IntArray, FloatArray] = self._cache["adjacency"]
        return out


@kernel(nogil=True)
def _symmetric_csr(
    n: int, indptr: IntArray, indices: IntArray, data: FloatArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """CSR of a graph stored one direction per edge, with every edge in both directions."""
    degree = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            degree[i + 1] += 1
            degree[indices[e] + 1] += 1
    for i in range(n):
        degree[i + 1] += degree[i]
    fill = degree[:-1].copy()
    out_idx = np.empty(degree[n], dtype=np.int64)
    out_w = np.empty(degree[n])
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            out_idx[fill[i]] = j
            out_w[fill[i]] = data[e]
            fill[i] += 1
            out_idx[fill[j]] = i
            out_w[fill[j]] = data[e]
            fill[j] += 1
    return degree, out_idx, out_w


@kernel(nogil=True, inline="always")
def _heap_swap(heap: IntArray, pos: IntArray, a: int, b: int) -> None:
    va = heap[a]
    vb = heap[b]
    heap[a] = vb
    heap[b] = va
    pos[vb] = a
    pos[va] = b


@kernel(nogil=True, inline="always")
def _queue(heap: IntArray, pos: IntArray, dist: FloatArray, v: int, size: int) -> int:
    """Queue node v in the indexed heap, or move it up after its distance dropped; returns the
    heap's new size."""
    if pos[v] == -1:
        heap[size] = v
        pos[v] = size
        size += 1
    i = pos[v]
    while i > 0 and dist[heap[(i - 1) // 2]] > dist[heap[i]]:
        _heap_swap(heap, pos, i, (i - 1) // 2)
        i = (i - 1) // 2
    return size


@kernel(nogil=True)
def dijkstra_to_goal(
    indptr: IntArray, indices: IntArray, weights: FloatArray,
    start_nodes: IntArray, start_d: FloatArray, goal_d: FloatArray,
) -> tuple[float, int, IntArray]:
    """Shortest path from a start joined to ``start_nodes`` (at ``start_d``) to a goal joined
    to every node v with a finite ``goal_d[v]``: (length, last roadmap node, predecessors;
    -1 marks a node reached from the start). Stops once no shorter path can exist. An
    indexed binary heap (memory O(n)); compiled without the GIL, so a daemon's control loop
    keeps running while a large roadmap is searched."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    heap = np.empty(n, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)  # -1 never queued, -2 settled
    size = 0
    best = np.inf
    best_v = -1
    for s in range(start_nodes.shape[0]):
        v = start_nodes[s]
        if start_d[s] >= dist[v]:
            continue
        dist[v] = start_d[s]
        size = _queue(heap, pos, dist, v, size)
    while size > 0:
        u = heap[0]
        du = dist[u]
        if du >= best:
            break
        size -= 1
        pos[u] = -2
        if size > 0:
            heap[0] = heap[size]
            pos[heap[0]] = 0
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and dist[heap[c + 1]] < dist[heap[c]]:
                    c += 1
                if dist[heap[c]] >= dist[heap[i]]:
                    break
                _heap_swap(heap, pos, i, c)
                i = c
        if du + goal_d[u] < best:
            best = du + goal_d[u]
            best_v = u
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = du + weights[e]
            if pos[v] == -2 or nd >= dist[v]:
                continue
            dist[v] = nd
            pred[v] = u
            size = _queue(heap, pos, dist, v, size)
    return best, best_v, pred


def search_to_goal(
    roadmap: Roadmap, start_nodes: IntArray, start_d: FloatArray, goal_d: FloatArray
) -> tuple[float, int, IntArray]:
    """``dijkstra_to_goal`` over the roadmap's edges (both directions); a small roadmap in
    numpy (``relax_to_goal``)."""
    if jit.small_roadmap(len(roadmap.nodes_m)):
        return relax_to_goal(roadmap, start_nodes, start_d, goal_d)
    indptr, indices, weights = roadmap.adjacency()
    length, last, pred = dijkstra_to_goal(indptr, indices, weights, start_nodes, start_d, goal_d)
    return float(length), int(last), pred


def relax_to_goal(
    roadmap: Roadmap, start_nodes: IntArray, start_d: FloatArray, goal_d: FloatArray
) -> tuple[float, int, IntArray]:
    """``dijkstra_to_goal``'s (length, last node, predecessors) by Bellman-Ford: every edge
    relaxed at once until no distance drops. The distances are Dijkstra's (the same sums; the
    fixpoint is unique for weights >= 1e-12); a node's predecessor is the neighbour its
    distance comes from (-1: it is a start node at its start distance)."""
    n = len(roadmap.nodes_m)
    indptr, indices, weights = roadmap.csr
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    cols = indices.astype(np.int64)
    src = np.concatenate([rows, cols])
    dst = np.concatenate([cols, rows])
    w = np.concatenate([weights, weights]).astype(np.float64)
    dist = np.full(n, np.inf)
    np.minimum.at(dist, start_nodes, start_d)
    seeded = dist.copy()
    while True:
        cand = dist[src] + w
        better = cand < dist[dst]
        if not better.any():
            break
        np.minimum.at(dist, dst[better], cand[better])
    pred = np.full(n, -1, dtype=np.int64)
    # the edges a distance comes from (a strictly nearer neighbour: no cycles even where a
    # weight is below the distance's rounding), then per node the one Dijkstra settles first
    e = np.flatnonzero((dist[src] + w == dist[dst]) & (dist[src] < dist[dst])
                       & (dist[dst] < seeded[dst]))
    e = e[np.lexsort((src[e], dist[src[e]], dst[e]))]
    first = np.unique(dst[e], return_index=True)[1]
    pred[dst[e[first]]] = src[e[first]]
    total = dist + goal_d
    last = int(np.argmin(total)) if n else -1
    if n == 0 or not np.isfinite(total[last]):
        return float("inf"), -1, pred
    return float(total[last]), last, pred


def csr_rows(
    neighbours: IntArray, dist: FloatArray, valid: npt.NDArray[np.bool_]
) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """The valid entries of the neighbour lists as a CSR graph, row i holding node i's
    edges: (indptr, column, row, weight) with weights floored at 1e-12 (csgraph reads an
    explicit zero as no edge)."""
    n = neighbours.shape[0]
    rows, slots = np.nonzero(valid)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.count_nonzero(valid, axis=1), out=indptr[1:])
    cols = neighbours[rows, slots].astype(np.int64)
    weights = np.maximum(dist[rows, slots], 1e-12)
    return indptr, cols, rows.astype(np.int64), weights


def connected_components(n: int, rows: IntArray, cols: IntArray) -> IntArray:
    """Connected-component labels 0, 1, ... in order of each component's first node; in
    numpy for a small roadmap (``components_by_labels``)."""
    if jit.small_roadmap(n):
        return components_by_labels(n, rows, cols)
    out: IntArray = _union_find_components(n, rows, cols)
    return out


def components_by_labels(n: int, rows: IntArray, cols: IntArray) -> IntArray:
    """``_union_find_components``'s labels by propagating the smallest node index along the
    edges (and through the labels themselves) until nothing changes; each component then
    carries its first node's index, numbered in that order."""
    label = np.arange(n, dtype=np.int64)
    while True:
        low = np.minimum(label[rows], label[cols])
        new = label.copy()
        np.minimum.at(new, rows, low)
        np.minimum.at(new, cols, low)
        new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    out: IntArray = np.unique(label, return_inverse=True)[1].astype(np.int64)
    return out


@kernel(nogil=True)
def _union_find_components(n: int, rows: IntArray, cols: IntArray) -> IntArray:
    """Connected-component labels 0, 1, ... in order of each component's first node
    (union-find with path halving)."""
    parent = np.arange(n)
    for e in range(rows.shape[0]):
        x = rows[e]
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        y = cols[e]
        while parent[y] != y:
            parent[y] = parent[parent[y]]
            y = parent[y]
        if x != y:
            if x < y:
                parent[y] = x
            else:
                parent[x] = y
    labels = np.empty(n, dtype=np.int64)
    count = 0
    for v in range(n):
        x = v
        while parent[x] != x:
            x = parent[x]
        if x == v:
            labels[v] = count
            count += 1
        else:
            labels[v] = labels[x]
    return labels

