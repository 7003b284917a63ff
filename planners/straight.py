"""Reachable-space reduction by ray casting + PRM (the paper's straight-tether planner).

Pipeline: inflate the map by the vehicle radius, keep the UAV-free voxels the reel sees along
a straight tether within its length (``planners.raycast.straight_reachable``), then PRM in
that reduced space with motions that keep the whole sweep of the tether obstacle-free.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from planners.grid import (
    BOUNDS_MARGIN_M,
    CLEARANCE_MARGIN_M,
    FloatArray,
    OccupancyGrid,
    uav_space,
)
from planners.plan import (
    Plan,
    PlanningProblem,
    PlanResult,
    PlanStatus,
    Point,
    fmt_point,
)
from planners.prm import (
    GridMotionValidator,
    MotionValidator,
    build_roadmap,
    densify,
    path_length_m,
    query_path,
    shortcut,
)
from planners.raycast import segment_is_free, straight_reachable

StopFlag = Callable[[], bool]


def _never() -> bool:
    return False


def point_problem(
    name: str, p: Sequence[float], obstacles: OccupancyGrid, inflated: OccupancyGrid
) -> str | None:
    """Why a start or goal is invalid for the UAV (outside, in an obstacle or its inflation)."""
    q = np.asarray(p, dtype=np.float64)
    at = fmt_point(q.tolist())
    if not bool(obstacles.contains(q)):
        lo, hi = fmt_point(obstacles.origin_m.tolist()), fmt_point(obstacles.max_m.tolist())
        return f"{name} {at} m lies outside the map bounds {lo}-{hi}"
    top = np.asarray(obstacles.shape) - 1
    idx = tuple(int(v) for v in np.minimum(obstacles.world_to_voxel(q), top))
    if obstacles.occupied[idx]:
        return f"{name} {at} m lies in occupied voxel {idx} of map '{obstacles.name}'"
    if inflated.occupied[idx]:
        return (
            f"{name} {at} m lies in voxel {idx} of map '{obstacles.name}', "
            f"within the vehicle radius + {CLEARANCE_MARGIN_M:g} m of an obstacle or "
            f"{BOUNDS_MARGIN_M:g} m of the map's bounds"
        )
    return None


def inflate_and_check_points(
    problem: PlanningProblem, timings: dict[str, float]
) -> tuple[OccupancyGrid, PlanResult | None]:
    """The pipeline's first step, shared with ``planners.contact``: the map inflated by the
    vehicle radius (time in ``timings["inflate_s"]``) and, when the start or a goal is invalid
    for the UAV (``point_problem``), the INVALID_START / INVALID_GOAL result to return."""
    t = time.perf_counter()
    inflated = uav_space(problem.obstacles, problem.vehicle_radius_m)
    timings["inflate_s"] = time.perf_counter() - t
    points = [("start", problem.start_m, PlanStatus.INVALID_START)] + [
        (f"goal {i + 1}", q, PlanStatus.INVALID_GOAL) for i, q in enumerate(problem.goals_m)
    ]
    for name, p, status in points:
        why = point_problem(name, p, problem.obstacles, inflated)
        if why:
            return inflated, PlanResult(status, why, timings_s=timings)
    return inflated, None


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


def plan_raycast(problem: PlanningProblem, should_stop: StopFlag | None = None) -> PlanResult:
    """Plan with a straight tether: every waypoint and every motion between waypoints keeps
    the segment reel -> UAV free of the original obstacles and within the tether length."""
    stop = should_stop or _never
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    g = problem.obstacles
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    inflated, invalid = inflate_and_check_points(problem, timings)
    if invalid is not None:
        return invalid
    t = time.perf_counter()
    reach = straight_reachable(g, ~inflated.occupied, reel, problem.max_tether_length_m)
    timings["raycast_s"] = time.perf_counter() - t
    for name, p in [("start", problem.start_m)] + [
        (f"goal {i + 1}", q) for i, q in enumerate(problem.goals_m)
    ]:
        why = _tether_problem(name, p, problem)
        if why:
            status = PlanStatus.INVALID_START if name == "start" else PlanStatus.UNREACHABLE
            return PlanResult(status, why, timings_s=timings)
    cspace = g.with_occupied(~reach, name=f"{g.name}+reduced")
    validator = GridMotionValidator(cspace, fan_obstacles=g, fan_origin_m=reel)
    rng = np.random.default_rng(problem.settings.seed)
    status, detail, dense, goal_idx = multi_leg_path(validator, problem, rng, stop, timings)
    if dense is None:
        return PlanResult(status, detail, timings_s=timings)
    stack: tuple[Point, ...] = ((float(reel[0]), float(reel[1]), float(reel[2])),)
    plan = Plan(
        waypoints_m=dense,
        contact_stacks=tuple(stack for _ in range(len(dense))),
        goal_indices=tuple(goal_idx),
    )
    timings["total_s"] = time.perf_counter() - t_all
    stats = {
        "uav_free_voxels": int((~inflated.occupied).sum()),
        "straight_reachable_voxels": int(reach.sum()),
        "path_length_m": round(path_length_m(dense), 4),
    }
    return PlanResult(PlanStatus.EXACT, "", plan, timings_s=timings, stats=stats)


def _tether_problem(name: str, p: Sequence[float], problem: PlanningProblem) -> str | None:
    q = np.asarray(p, dtype=np.float64)
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    dist = float(np.linalg.norm(q - reel))
    if dist > problem.max_tether_length_m:
        return (
            f"{name} {fmt_point(p)} m is {dist:.2f} m from the reel, beyond tether.max_length "
            f"{problem.max_tether_length_m:.2f} m"
        )
    if not segment_is_free(problem.obstacles, reel, q):
        return (
            f"{name} {fmt_point(p)} m is hidden from the reel "
            f"{fmt_point(problem.tether_origin_m)} m by an obstacle: "
            "a straight tether cannot reach it (try planner.kind: contact)"
        )
    return None
