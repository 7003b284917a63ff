"""Reachable-space reduction by ray casting + PRM (the paper's straight-tether planner).

Pipeline: inflate the map by the vehicle radius, keep the UAV-free voxels the reel sees along
a straight tether within its length (``planners.raycast.straight_reachable``), then PRM in
that reduced space with motions that keep the whole sweep of the tether obstacle-free.
"""

from __future__ import annotations

import time

import numpy as np

from planners.bits import count_occupied, invert
from planners.collision import segment_is_free
from planners.grid import CSpace, FloatArray, OccupancyGrid, PackedGrid
from planners.kinematics import Point, as_point, polyline_length_m
from planners.plan import (
    Plan,
    PlanningProblem,
    PlanResult,
    PlanStatus,
    StopFlag,
    fmt_point,
    never_stop,
)
from planners.prm import multi_leg_path
from planners.problem_check import beyond_tether, check_problem
from planners.raycast import straight_reachable, straight_reachable_bits
from planners.validity import GridMotionValidator


def plan_raycast(problem: PlanningProblem, should_stop: StopFlag | None = None) -> PlanResult:
    """Plan with a straight tether: every waypoint and every motion between waypoints keeps
    the segment reel -> UAV free of the original obstacles and within the tether length."""
    stop = should_stop or never_stop
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    g = problem.obstacles
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    inflated, invalid = check_problem(
        problem, timings, start_tether=straight_tether_problem,
        goal_tether=straight_tether_problem,
    )
    if invalid is not None:
        return invalid
    t = time.perf_counter()
    cspace, reachable_voxels = reduced_space(g, inflated, reel, problem.max_tether_length_m)
    timings["raycast_s"] = time.perf_counter() - t
    # the fan of every motion walks the straight tether to each waypoint the path will be
    # densified into (and more, half a voxel apart): no waypoint falls between two rays
    validator = GridMotionValidator(cspace, fan_obstacles=g, fan_origin_m=reel,
                                    waypoint_spacing_m=problem.settings.waypoint_spacing_m)
    rng = np.random.default_rng(problem.settings.seed)
    status, detail, dense, goal_idx = multi_leg_path(validator, problem, rng, stop, timings)
    if dense is None:
        return PlanResult(status, detail, timings_s=timings)
    stack: tuple[Point, ...] = (as_point(reel),)
    plan = Plan(
        waypoints_m=dense,
        contact_stacks=tuple(stack for _ in range(len(dense))),
        goal_indices=tuple(goal_idx),
    )
    timings["total_s"] = time.perf_counter() - t_all
    stats = {
        "uav_free_voxels": inflated.voxel_count - inflated.occupied_count(),
        "straight_reachable_voxels": reachable_voxels,
        "path_length_m": round(polyline_length_m(dense), 4),
    }
    return PlanResult(PlanStatus.EXACT, "", plan, timings_s=timings, stats=stats)


def reduced_space(g: OccupancyGrid, uav_space: CSpace, reel: FloatArray, max_tether_m: float
                  ) -> tuple[CSpace, int]:
    """The PRM's C-space, occupied wherever the UAV may not be or the straight tether does
    not reach (``straight_reachable``), and how many voxels it reaches. Packed when the
    UAV's C-space is (``PackedGrid``): the free space, the reach and the result at 1/8 B per
    voxel each."""
    name = f"{g.name}+reduced"
    if isinstance(uav_space, PackedGrid):
        reach_bits = straight_reachable_bits(g, invert(uav_space.bits), reel, max_tether_m)
        reduced = PackedGrid(invert(reach_bits), g.origin_m, g.resolution_m, name)
        return reduced, count_occupied(reach_bits)
    reach = straight_reachable(g, uav_space.free_mask(), reel, max_tether_m)
    return g.with_occupied(~reach, name=name), int(np.count_nonzero(reach))


def straight_tether_problem(problem: PlanningProblem, name: str, p: Point) -> str | None:
    """Why a straight tether cannot hold the UAV at a point (too far from the reel, or hidden
    from it by an obstacle), or None: the straight planner's ``TetherCheck``."""
    why = beyond_tether(problem, name, p)
    if why:
        return why
    q = np.asarray(p, dtype=np.float64)
    reel = np.asarray(problem.tether_origin_m, dtype=np.float64)
    if not segment_is_free(problem.obstacles, reel, q):
        return (
            f"{name} {fmt_point(p)} m is hidden from the reel "
            f"{fmt_point(problem.tether_origin_m)} m by an obstacle: "
            "a straight tether cannot reach it (try planner.kind: contact)"
        )
    return None
