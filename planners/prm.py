"""Probabilistic roadmap (Kavraki et al. 1996) over a voxel configuration space.

One object per question, as in OMPL: a ``MotionValidator`` answers "is this state / this
straight motion valid?" in batches (so Python never runs per voxel or per edge), the roadmap
is built once and queried many times, and shortcut smoothing keeps every segment valid.
Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from planners.grid import FloatArray, IntArray, OccupancyGrid
from planners.raycast import segments_hit_voxels

StopFlag = Callable[[], bool]


class MotionValidator(Protocol):
    """Batch validity of states and straight motions in world metres."""

    def states_valid(self, points_m: FloatArray) -> npt.NDArray[np.bool_]: ...

    def motions_valid(self, a_m: FloatArray, b_m: FloatArray) -> npt.NDArray[np.bool_]: ...


@dataclass(frozen=True, slots=True)
class GridMotionValidator:
    """States are valid in free voxels of ``cspace``; motions when the exact voxel walk crosses
    no occupied voxel interior of ``cspace``. Optionally every state along a motion must also
    see ``fan_origin_m`` through ``fan_obstacles`` (the straight-tether sweep of the ray-casting
    planner), checked with a fan of exact rays spaced ``fan_step_m`` apart."""

    cspace: OccupancyGrid
    fan_obstacles: OccupancyGrid | None = None
    fan_origin_m: FloatArray | None = None
    fan_step_m: float = 0.0

    def states_valid(self, points_m: FloatArray) -> npt.NDArray[np.bool_]:
        p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
        g = self.cspace
        inside = g.contains(p)
        idx = np.clip(g.world_to_voxel(p), 0, np.asarray(g.shape) - 1)
        ok = inside & ~g.occupied[idx[:, 0], idx[:, 1], idx[:, 2]]
        if self.fan_obstacles is not None and self.fan_origin_m is not None and ok.any():
            fo = self.fan_obstacles
            reel = np.broadcast_to(self.fan_origin_m, p.shape).copy()
            blocked = segments_hit_voxels(
                fo.occupied, fo.origin_m, fo.resolution_m, np.ascontiguousarray(reel),
                np.ascontiguousarray(p),
            )
            ok &= ~blocked
        return np.asarray(ok)

    def motions_valid(self, a_m: FloatArray, b_m: FloatArray) -> npt.NDArray[np.bool_]:
        a = np.ascontiguousarray(np.atleast_2d(a_m), dtype=np.float64)
        b = np.ascontiguousarray(np.atleast_2d(b_m), dtype=np.float64)
        g = self.cspace
        ok = ~segments_hit_voxels(g.occupied, g.origin_m, g.resolution_m, a, b)
        if self.fan_obstacles is not None and self.fan_origin_m is not None and ok.any():
            ok &= self._fan_clear(a, b)
        return np.asarray(ok)

    def _fan_clear(self, a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
        assert self.fan_obstacles is not None and self.fan_origin_m is not None
        fo = self.fan_obstacles
        step = self.fan_step_m if self.fan_step_m > 0 else float(np.min(fo.resolution_m)) / 2
        lengths = np.linalg.norm(b - a, axis=1)
        counts = np.maximum(np.ceil(lengths / step).astype(np.int64), 1)
        seg_of = np.repeat(np.arange(len(a)), counts + 1)
        offsets = np.concatenate([np.arange(c + 1) / c for c in counts])
        pts = a[seg_of] + (b[seg_of] - a[seg_of]) * offsets[:, None]
        reel = np.ascontiguousarray(np.broadcast_to(self.fan_origin_m, pts.shape))
        blocked = segments_hit_voxels(
            fo.occupied, fo.origin_m, fo.resolution_m, reel, np.ascontiguousarray(pts)
        )
        bad = np.zeros(len(a), dtype=np.bool_)
        np.logical_or.at(bad, seg_of, blocked)
        return ~bad


@dataclass(frozen=True, slots=True)
class Roadmap:
    """Nodes (n, 3) in world metres and an undirected weighted graph over them."""

    nodes_m: FloatArray
    edges: IntArray  # (m, 2), i < j
    graph: sparse.csr_matrix
    component: IntArray  # connected-component label per node


def sample_states(
    validator: MotionValidator,
    lower_m: FloatArray,
    upper_m: FloatArray,
    count: int,
    rng: np.random.Generator,
    *,
    max_batches: int = 50,
) -> FloatArray:
    """Up to ``count`` valid states drawn uniformly in the box [lower, upper] by rejection."""
    kept: list[FloatArray] = []
    have = 0
    batch = max(count, 64)
    for _ in range(max_batches):
        pts = rng.uniform(lower_m, upper_m, size=(batch, 3))
        good = pts[validator.states_valid(pts)]
        kept.append(good)
        have += len(good)
        if have >= count:
            break
        accept = max(have / (batch * len(kept)), 0.01)
        batch = int(min(max((count - have) / accept * 1.2, 64), 4 * count + 64))
    out = np.concatenate(kept) if kept else np.empty((0, 3))
    return out[:count]


def build_roadmap(
    validator: MotionValidator,
    lower_m: FloatArray,
    upper_m: FloatArray,
    samples: int,
    rng: np.random.Generator,
    *,
    k_nearest: int = 10,
    extra_nodes_m: FloatArray | None = None,
) -> Roadmap:
    """Sample ``samples`` valid states, connect each to its ``k_nearest`` neighbours with valid
    straight motions (validated in one batch), and label connected components."""
    nodes = sample_states(validator, lower_m, upper_m, samples, rng)
    if extra_nodes_m is not None and len(extra_nodes_m):
        nodes = np.concatenate([np.asarray(extra_nodes_m, dtype=np.float64), nodes])
    n = len(nodes)
    if n < 2:
        edges = np.empty((0, 2), dtype=np.int64)
        graph = sparse.csr_matrix((n, n))
        return Roadmap(nodes, edges, graph, np.arange(n, dtype=np.int64))
    k = min(k_nearest + 1, n)
    _, nbr = cKDTree(nodes).query(nodes, k=k)
    i = np.repeat(np.arange(n), k - 1)
    j = nbr[:, 1:].ravel()
    pairs = np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1)
    pairs = np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)
    ok = validator.motions_valid(nodes[pairs[:, 0]], nodes[pairs[:, 1]])
    edges = pairs[ok].astype(np.int64)
    graph = _graph(nodes, edges, n)
    _, labels = csgraph.connected_components(graph, directed=False)
    return Roadmap(nodes, edges, graph, labels.astype(np.int64))


def _graph(nodes: FloatArray, edges: IntArray, n: int) -> sparse.csr_matrix:
    w = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    w = np.maximum(w, 1e-12)  # csgraph treats explicit zeros as missing edges
    return sparse.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()


def connect_point(
    roadmap: Roadmap, validator: MotionValidator, point_m: FloatArray, k_nearest: int
) -> tuple[IntArray, FloatArray]:
    """Roadmap nodes a point connects to with a valid straight motion, and their distances."""
    if len(roadmap.nodes_m) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    k = min(max(k_nearest, 1) * 3, len(roadmap.nodes_m))
    dist, idx = cKDTree(roadmap.nodes_m).query(point_m, k=k)
    idx = np.atleast_1d(idx).astype(np.int64)
    dist = np.atleast_1d(dist)
    a = np.broadcast_to(point_m, (len(idx), 3))
    ok = validator.motions_valid(a, roadmap.nodes_m[idx])
    return idx[ok], dist[ok]


def query_path(
    roadmap: Roadmap,
    validator: MotionValidator,
    start_m: FloatArray,
    goal_m: FloatArray,
    *,
    k_nearest: int = 10,
) -> FloatArray | None:
    """Shortest roadmap path start -> goal (Dijkstra), or None when not connected."""
    start = np.asarray(start_m, dtype=np.float64)
    goal = np.asarray(goal_m, dtype=np.float64)
    if bool(validator.motions_valid(start[None], goal[None])[0]):
        return np.stack([start, goal])
    s_idx, s_d = connect_point(roadmap, validator, start, k_nearest)
    g_idx, g_d = connect_point(roadmap, validator, goal, k_nearest)
    if len(s_idx) == 0 or len(g_idx) == 0:
        return None
    n = len(roadmap.nodes_m)
    s_node, g_node = n, n + 1
    extra_r = np.concatenate([np.full(len(s_idx), s_node), np.full(len(g_idx), g_node)])
    extra_c = np.concatenate([s_idx, g_idx])
    extra_w = np.maximum(np.concatenate([s_d, g_d]), 1e-12)
    base = roadmap.graph.tocoo()
    rows = np.concatenate([base.row, extra_r])
    cols = np.concatenate([base.col, extra_c])
    wts = np.concatenate([base.data, extra_w])
    graph = sparse.coo_matrix((wts, (rows, cols)), shape=(n + 2, n + 2)).tocsr()
    dist, pred = csgraph.dijkstra(
        graph, directed=False, indices=s_node, return_predecessors=True
    )
    if not np.isfinite(dist[g_node]):
        return None
    order = [g_node]
    while order[-1] != s_node:
        order.append(int(pred[order[-1]]))
    order.reverse()
    nodes = np.concatenate([roadmap.nodes_m, start[None], goal[None]])
    return np.asarray(nodes[order])


def shortcut(
    path_m: FloatArray,
    validator: MotionValidator,
    rng: np.random.Generator,
    *,
    attempts: int = 200,
) -> FloatArray:
    """Random shortcut smoothing: replace a sub-path by a straight motion when it is valid.
    Endpoints never move, so every goal stays on the path."""
    path = np.asarray(path_m, dtype=np.float64)
    for _ in range(attempts):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if bool(validator.motions_valid(path[i][None], path[j][None])[0]):
            path = np.concatenate([path[: i + 1], path[j:]])
    # deterministic final pass: greedy skip-ahead from each vertex
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1:
            if bool(validator.motions_valid(path[i][None], path[j][None])[0]):
                break
            j -= 1
        out.append(path[j])
        i = j
    return np.asarray(out)


def densify(path_m: FloatArray, step_m: float) -> tuple[FloatArray, IntArray]:
    """Insert points so no step exceeds ``step_m``; returns the points and, for each input
    vertex, its index in the output (so goals can be found again)."""
    path = np.asarray(path_m, dtype=np.float64)
    if len(path) < 2:
        return path.copy(), np.arange(len(path), dtype=np.int64)
    pieces = [path[:1]]
    vertex_index = [0]
    count = 1
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        t = (np.arange(1, n + 1) / n)[:, None]
        pieces.append(a + (b - a) * t)
        count += n
        vertex_index.append(count - 1)
    return np.concatenate(pieces), np.asarray(vertex_index, dtype=np.int64)


def path_length_m(path_m: FloatArray) -> float:
    p = np.asarray(path_m, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0
