"""The problem check both planners run before they plan (OMPL checks a problem's start and
goal states the same way before solving): the map inflated by the vehicle radius, then the
start and every goal, in order, as UAV states (inside the map, clear of the obstacles and
their inflation) and as tether states (the planner's own rule: can its tether hold the UAV
there?). The first problem found is the result to return.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from planners.grid import CSpace, OccupancyGrid
from planners.inflation import BOUNDS_MARGIN_M, CLEARANCE_MARGIN_M, uav_space
from planners.kinematics import Point
from planners.plan import PlanningProblem, PlanResult, PlanStatus, fmt_point

# Why a planner's tether cannot hold the UAV at a named point of a problem (the name is
# "start" or "goal 2"), or None.
TetherCheck = Callable[[PlanningProblem, str, Point], str | None]


def point_problem(
    name: str, p: Sequence[float], obstacles: OccupancyGrid, inflated: CSpace
) -> str | None:
    """Why a start or goal is invalid for the UAV (outside, in an obstacle or its inflation)."""
    q = np.asarray(p, dtype=np.float64)
    at = fmt_point(q.tolist())
    if not bool(obstacles.contains(q)):
        lo, hi = fmt_point(obstacles.origin_m.tolist()), fmt_point(obstacles.max_m.tolist())
        return f"{name} {at} m lies outside the map bounds {lo}-{hi}"
    idx = obstacles.voxel_of(q)
    if obstacles.occupied[idx]:
        return f"{name} {at} m lies in occupied voxel {idx} of map '{obstacles.name}'"
    if inflated.voxel_occupied(idx):
        return (
            f"{name} {at} m lies in voxel {idx} of map '{obstacles.name}', "
            f"within the vehicle radius + {CLEARANCE_MARGIN_M:g} m of an obstacle or "
            f"{BOUNDS_MARGIN_M:g} m of the map's bounds"
        )
    return None


def beyond_tether(problem: PlanningProblem, name: str, p: Point) -> str | None:
    """Why a point lies farther from the reel than the tether is long, or None (no tether,
    straight or kinked, reaches it then): the ``TetherCheck`` of the contact planner's goals."""
    q = np.asarray(p, dtype=np.float64)
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    dist = float(np.linalg.norm(q - reel))
    if dist > problem.max_tether_length_m:
        return (
            f"{name} {fmt_point(p)} m is {dist:.2f} m from the reel, beyond tether.max_length "
            f"{problem.max_tether_length_m:.2f} m"
        )
    return None


def check_problem(
    problem: PlanningProblem,
    timings: dict[str, float],
    *,
    start_tether: TetherCheck,
    goal_tether: TetherCheck = beyond_tether,
) -> tuple[CSpace, PlanResult | None]:
    """The map inflated for the UAV (``uav_space``; time in ``timings["inflate_s"]``) and the
    result to return when the problem is invalid, else None: INVALID_START / INVALID_GOAL for
    a start or goal the UAV cannot be at (``point_problem``), INVALID_START when
    ``start_tether`` rejects the start, UNREACHABLE when ``goal_tether`` rejects a goal."""
    t = time.perf_counter()
    inflated = uav_space(problem.obstacles, problem.vehicle_radius_m)
    timings["inflate_s"] = time.perf_counter() - t
    goals = [(f"goal {i + 1}", q) for i, q in enumerate(problem.goals_m)]
    points = [("start", problem.start_m, PlanStatus.INVALID_START)] + [
        (name, q, PlanStatus.INVALID_GOAL) for name, q in goals
    ]
    for name, p, status in points:
        why = point_problem(name, p, problem.obstacles, inflated)
        if why:
            return inflated, PlanResult(status, why, timings_s=timings)
    why = start_tether(problem, "start", problem.start_m)
    if why:
        return inflated, PlanResult(PlanStatus.INVALID_START, why, timings_s=timings)
    for name, q in goals:
        why = goal_tether(problem, name, q)
        if why:
            return inflated, PlanResult(PlanStatus.UNREACHABLE, why, timings_s=timings)
    return inflated, None
