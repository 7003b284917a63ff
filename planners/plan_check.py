"""Checks of geometry that did not come from missiond's own planners: a plan read from a file,
the journal or a command, and a commanded target (``goto``), against the map.

A planner's plan is valid by construction; a plan from elsewhere is not, so before it is flown
its every waypoint must lie in the UAV-free space (``planners.inflation.uav_space``: the obstacles
inflated by the vehicle radius + ``CLEARANCE_MARGIN_M``), every motion between two waypoints
must stay in it (the motion validator), and at every waypoint the tether, reel -> contacts ->
UAV, must cross no obstacle. Each function returns a one-line reason naming the waypoint (or
the target) and its point, or None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from planners.collision import segments_are_free
from planners.grid import CSpace, FloatArray, OccupancyGrid
from planners.inflation import CLEARANCE_MARGIN_M, uav_space
from planners.plan import Plan, fmt_point
from planners.problem_check import point_problem
from planners.validity import GridMotionValidator


def plan_problem(
    plan: Plan,
    obstacles: OccupancyGrid,
    *,
    vehicle_radius_m: float,
    max_tether_length_m: float = math.inf,
    uav_free: CSpace | None = None,
    first_index: int = 0,
) -> str | None:
    """Why ``plan`` cannot be flown in ``obstacles``, or None.

    ``first_index`` numbers the waypoints in the reason: ``plan`` is what remains of a plan
    whose waypoint ``first_index`` is its first (a new map's check while flying).

    ``uav_free`` is ``uav_space(obstacles, vehicle_radius_m)`` when the caller has it cached
    (the daemon, per mission); else it is computed here. The tether at a waypoint may also be
    the chain of a neighbouring waypoint's stack: a file's contact is pushed or popped at a
    waypoint, the real one forms between two (the lab's plans push one waypoint late)."""
    w = np.asarray(plan.waypoints_m, dtype=np.float64)
    stacks = plan.contact_stacks
    if w.ndim != 2 or w.shape[1:] != (3,) or len(w) == 0:
        return f"plan: expected waypoints as (n >= 1, 3) metres, got shape {list(w.shape)}"
    if len(stacks) != len(w):
        return (f"plan: {len(w)} waypoints but {len(stacks)} contact stacks (one per waypoint "
                "expected)")
    n0 = first_index
    for i, p in enumerate(w):
        if not np.all(np.isfinite(p)):
            return f"waypoint {i + n0}: expected finite coordinates, got {p.tolist()}"
        if not stacks[i] or not all(len(c) == 3 and all(map(math.isfinite, c))
                                    for c in stacks[i]):
            return (f"waypoint {i + n0} {fmt_point(p)} m: contact stack must hold the reel "
                    f"and finite points, got {[list(c) for c in stacks[i]]}")
    free = uav_free if uav_free is not None else uav_space(obstacles, vehicle_radius_m)
    for i, p in enumerate(w):
        why = point_problem(f"waypoint {i + n0}", p, obstacles, free)
        if why:
            return why
    if len(w) > 1:
        ok = GridMotionValidator(cspace=free, clearance_shortcut=False).motions_valid(
            w[:-1], w[1:])
        if not ok.all():
            i = int(np.argmin(ok))
            return (f"waypoint {i + n0} {fmt_point(w[i])} m -> waypoint {i + n0 + 1} "
                    f"{fmt_point(w[i + 1])} m: the motion crosses an obstacle of map "
                    f"'{obstacles.name}' or comes within the vehicle radius + "
                    f"{CLEARANCE_MARGIN_M:g} m of one")
    return _tether_problem(w, stacks, obstacles, max_tether_length_m, n0)


def _chains_clear(w: FloatArray, stacks: Sequence[Sequence[Sequence[float]]],
                  obstacles: OccupancyGrid) -> npt.NDArray[np.bool_]:
    """Per waypoint: does the chain stack[i] -> waypoint i cross no obstacle voxel?"""
    a: list[Sequence[float]] = []
    b: list[Sequence[float]] = []
    owner: list[int] = []
    for i, (p, stack) in enumerate(zip(w, stacks, strict=True)):
        chain = [*stack, p]
        for s, e in zip(chain[:-1], chain[1:], strict=True):
            a.append(s)
            b.append(e)
            owner.append(i)
    clear = np.ones(len(w), dtype=np.bool_)
    if a:
        free = segments_are_free(obstacles, np.asarray(a), np.asarray(b))
        np.logical_and.at(clear, np.asarray(owner), free)
    return clear


def _tether_problem(w: FloatArray, stacks: Sequence[Sequence[Sequence[float]]],
                    obstacles: OccupancyGrid, max_tether_length_m: float,
                    n0: int = 0) -> str | None:
    """The first waypoint whose tether crosses an obstacle (with its own stack and both
    neighbours') or is longer than ``max_tether_length_m``."""
    clear = _chains_clear(w, stacks, obstacles)
    for i in np.nonzero(~clear)[0].tolist():
        others = [j for j in (i - 1, i + 1) if 0 <= j < len(w) and stacks[j] != stacks[i]]
        if others and _chains_clear(w[[i] * len(others)], [stacks[j] for j in others],
                                    obstacles).any():
            continue
        top = stacks[i][-1]
        return (f"waypoint {i + n0} {fmt_point(w[i])} m: the tether from the reel "
                f"{fmt_point(stacks[i][0])} m through {len(stacks[i]) - 1} contact(s) (top "
                f"{fmt_point(top)} m) crosses an obstacle of map '{obstacles.name}'")
    if math.isfinite(max_tether_length_m):
        for i, (p, stack) in enumerate(zip(w, stacks, strict=True)):
            chain = [*stack, p]
            need = sum(math.dist(s, e) for s, e in zip(chain[:-1], chain[1:], strict=True))
            if need > max_tether_length_m + 1e-9:
                return (f"waypoint {i + n0} {fmt_point(p)} m needs {need:.2f} m of tether, beyond "
                        f"tether.max_length {max_tether_length_m:.2f} m")
    return None


def target_problem(
    uav_free: CSpace,
    target_m: Sequence[float],
    *,
    reel_m: Sequence[float],
    vehicle_radius_m: float,
    max_tether_length_m: float = math.inf,
) -> str | None:
    """Why a commanded target (``goto``) is no place for the UAV, or None.

    ``uav_free`` is ``uav_space(map, vehicle_radius_m)`` (cache it per mission). The target
    must be 3 finite coordinates; inside the map, keeping the vehicle radius +
    ``CLEARANCE_MARGIN_M`` from its bounds (the map's walls, floor and ceiling count as
    obstacles); in a UAV-free voxel; at least that far from the reel (the tether's origin,
    where the vehicle would land on the reel); and no farther from the reel than the tether
    reaches taut and straight (a lower bound: the planner checks the length along contacts)."""
    q = np.asarray(target_m, dtype=np.float64).reshape(-1)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        return f"target: expected 3 finite coordinates in metres, got {q.tolist()}"
    g = uav_free
    at = fmt_point(q.tolist())
    keep = vehicle_radius_m + CLEARANCE_MARGIN_M
    lo, hi = g.origin_m, g.max_m
    if not bool(g.contains(q)):
        return (f"target {at} m lies outside the map bounds {fmt_point(lo.tolist())}-"
                f"{fmt_point(hi.tolist())} m of map '{g.name}'")
    wall = float(min(np.min(q - lo), np.min(hi - q)))
    if wall < keep:
        return (f"target {at} m is {wall:.2f} m from the map's bounds (walls, floor, "
                f"ceiling) of map '{g.name}', within the vehicle radius + "
                f"{CLEARANCE_MARGIN_M:g} m = {keep:.2f} m")
    idx = g.voxel_of(q)
    if g.voxel_occupied(idx):
        return (f"target {at} m lies in voxel {idx} of map '{g.name}', in an obstacle or "
                f"within the vehicle radius + {CLEARANCE_MARGIN_M:g} m of one")
    reel = np.asarray(reel_m, dtype=np.float64)
    reach = float(np.linalg.norm(q - reel))
    if reach < keep:
        return (f"target {at} m is {reach:.2f} m from the reel {fmt_point(reel.tolist())} m, "
                f"within the vehicle radius + {CLEARANCE_MARGIN_M:g} m = {keep:.2f} m")
    if reach > max_tether_length_m:
        return (f"target {at} m is {reach:.2f} m from the reel, beyond tether.max_length "
                f"{max_tether_length_m:.2f} m")
    return None
