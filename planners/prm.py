"""Probabilistic roadmap (Kavraki et al. 1996) over a voxel configuration space: sampling,
building, querying and smoothing, and the multi-leg path (start -> goal 1 -> goal 2 ...) both
planners fly.

One object per question, as in OMPL: a ``planners.validity.MotionValidator`` answers "is this
state / this straight motion valid?" in batches, the roadmap (``planners.roadmap``) is built
once and queried many times, and shortcut smoothing keeps every segment valid. Randomness
comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import time

import numpy as np

from planners.grid import FloatArray, IntArray
from planners.knn import knn_earlier
from planners.plan import PlanningProblem, PlanStatus, StopFlag, fmt_point
from planners.roadmap import Roadmap, connected_components, csr_rows, search_to_goal
from planners.validity import MotionValidator, canonical_motions, motion_pieces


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
    """Sample ``samples`` valid states and try a straight motion from each node to its
    ``k_nearest`` nearest earlier nodes (OMPL's PRM rule, Kavraki et al. 1996: the roadmap
    OMPL grows, so paths compare like for like), validating all candidate motions in one
    batch; label the connected components. ``extra_nodes_m`` come first (indices 0..)."""
    nodes = sample_states(validator, lower_m, upper_m, samples, rng)
    if extra_nodes_m is not None and len(extra_nodes_m):
        nodes = np.concatenate([np.asarray(extra_nodes_m, dtype=np.float64), nodes])
    nodes = np.ascontiguousarray(nodes, dtype=np.float64)
    n = len(nodes)
    if n < 2:
        edges = np.empty((0, 2), dtype=np.int64)
        csr = (np.zeros(n + 1, dtype=np.int64), np.empty(0, dtype=np.int64), np.empty(0))
        return Roadmap(nodes, edges, csr, np.arange(n, dtype=np.int64))
    k = int(k_nearest)
    early, early_d = knn_earlier(nodes, k)
    valid = validator.roadmap_motions_valid(nodes, early)
    indptr, cols, rows, weights = csr_rows(early, early_d, valid)
    edges = np.stack([cols, rows], axis=1)
    return Roadmap(nodes, edges, (indptr, cols, weights), connected_components(n, rows, cols))


def connect_point(
    roadmap: Roadmap,
    validator: MotionValidator,
    point_m: FloatArray,
    k_nearest: int,
    tries: int | None = None,
) -> tuple[IntArray, FloatArray]:
    """Roadmap nodes a point connects to with a valid straight motion, and their distances
    (tried: the ``tries`` nearest nodes, by default ``3 * k_nearest``: more chances than a
    milestone's own k for a start or goal in a cramped corner)."""
    if len(roadmap.nodes_m) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0)
    k = min(max(k_nearest, 1) * 3 if tries is None else max(tries, 1), len(roadmap.nodes_m))
    dist, idx = roadmap.nearest(point_m, k)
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
    connect_tries: int | None = None,
) -> FloatArray | None:
    """Shortest roadmap path start -> goal (Dijkstra), or None when not connected. Start and
    goal join the roadmap as in ``connect_point`` (``connect_tries`` nearest nodes tried)."""
    start = np.asarray(start_m, dtype=np.float64)
    goal = np.asarray(goal_m, dtype=np.float64)
    if bool(validator.motions_valid(start[None], goal[None])[0]):
        return np.stack([start, goal])
    if len(roadmap.nodes_m) == 0:
        return None
    s_idx, s_d = connect_point(roadmap, validator, start, k_nearest, connect_tries)
    g_idx, g_d = connect_point(roadmap, validator, goal, k_nearest, connect_tries)
    if len(s_idx) == 0 or len(g_idx) == 0:
        return None
    if not np.isin(roadmap.component[s_idx], roadmap.component[g_idx]).any():
        return None  # start and goal join different components
    n = len(roadmap.nodes_m)
    goal_d = np.full(n, np.inf)
    np.minimum.at(goal_d, g_idx, np.maximum(g_d, 1e-12))
    length, last, pred = search_to_goal(
        roadmap, s_idx.astype(np.int64), np.maximum(s_d, 1e-12), goal_d)
    if not np.isfinite(length):
        return None
    order = [int(last)]
    while pred[order[-1]] >= 0:
        order.append(int(pred[order[-1]]))
    order.reverse()
    return np.concatenate([start[None], roadmap.nodes_m[order], goal[None]])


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
    vertex, its index in the output (so goals can be found again).

    Each segment is cut as ``planners.validity`` samples a motion's straight-tether fan
    (``canonical_motions``, ``motion_pieces``: from its lexicographically smaller end, in
    the same arithmetic), so a validator made with ``waypoint_spacing_m=step_m`` has walked
    the straight tether to every point put here, whichever way the segment is flown."""
    path = np.asarray(path_m, dtype=np.float64)
    if len(path) < 2:
        return path.copy(), np.arange(len(path), dtype=np.int64)
    lo, hi = canonical_motions(path[:-1], path[1:])
    pieces_of = motion_pieces(lo, hi, step_m)
    pieces = [path[:1]]
    vertex_index = [0]
    count = 1
    for s, (a, lo_s, hi_s) in enumerate(zip(path[:-1], lo, hi, strict=True)):
        n = int(pieces_of[s])
        if np.array_equal(lo_s, a):
            t = (np.arange(1, n + 1) / n)[:, None]
            pieces.append(lo_s + (hi_s - lo_s) * t)
        else:  # flown from its larger end: the same points, in reverse
            t = (np.arange(n - 1, -1, -1) / n)[:, None]
            pieces.append(lo_s + (hi_s - lo_s) * t)
        count += n
        vertex_index.append(count - 1)
    return np.concatenate(pieces), np.asarray(vertex_index, dtype=np.int64)


def multi_leg_path(
    validator: MotionValidator,
    problem: PlanningProblem,
    rng: np.random.Generator,
    should_stop: StopFlag,
    timings: dict[str, float],
) -> tuple[PlanStatus, str, FloatArray | None, list[int]]:
    """PRM build, one query per leg, shortcut smoothing, densification (shared by both
    planners). Returns the status, a detail, the dense path and the goal indices in it."""
    s = problem.settings
    g = problem.obstacles
    t = time.perf_counter()
    roadmap = build_roadmap(
        validator, g.origin_m, g.max_m, s.samples, rng, k_nearest=s.k_nearest
    )
    timings["prm_build_s"] = time.perf_counter() - t
    if should_stop():
        return PlanStatus.TIMEOUT, "stopped after building the roadmap", None, []
    t = time.perf_counter()
    vertices: list[FloatArray] = []
    points = [problem.start_m, *problem.goals_m]
    for leg, (a, b) in enumerate(zip(points[:-1], points[1:], strict=True)):
        path = query_path(
            roadmap, validator, np.asarray(a), np.asarray(b), k_nearest=s.k_nearest
        )
        if path is None:
            return (
                PlanStatus.UNREACHABLE,
                f"goal {leg + 1} {fmt_point(b)} m is not connected to {fmt_point(a)} m in the "
                f"roadmap ({len(roadmap.nodes_m)} nodes); raise planner.samples or check the map",
                None,
                [],
            )
        path = shortcut(path, validator, rng, attempts=s.smoothing_attempts)
        vertices.append(path if leg == 0 else path[1:])
        if should_stop():
            return PlanStatus.TIMEOUT, f"stopped while querying leg {leg + 1}", None, []
    timings["query_smooth_s"] = time.perf_counter() - t
    t = time.perf_counter()
    full = np.concatenate(vertices)
    # goal vertices are the leg ends: find them by leg sizes
    ends = np.cumsum([len(v) for v in vertices]) - 1
    dense, vertex_index = densify(full, s.waypoint_spacing_m)
    goal_idx = [int(vertex_index[e]) for e in ends]
    timings["densify_s"] = time.perf_counter() - t
    return PlanStatus.EXACT, "", dense, goal_idx
