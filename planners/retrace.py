"""Tether-aware return: retrace the flown path backwards, then land at the reel.

An autopilot's return-to-launch flies straight home; a tether kinked around obstacles would
be dragged across them, or snag. The return here unwinds the tether the way it was wound:

1. from the current position (with the current contact stack) back to the last waypoint
   actually reached;
2. through every reached waypoint in reverse order, each with the contact stack it had on the
   way out, so contacts relax in the reverse of the order they formed (the stack is LIFO:
   the last contact formed is the first relaxed; a contact relaxed on the way out re-forms on
   the way back, as the same tether geometry is swept in reverse);
3. from the first reached waypoint (normally the take-off point, tether straight from the
   reel) to a landing point above the reel, directly when that motion keeps the UAV and the
   straight tether's sweep obstacle-free, otherwise first across at the same height and then
   straight down.

The result is checked like any plan (``check_plan``): at every waypoint each tether segment
reel -> CP1 -> ... -> CPn -> UAV crosses no occupied voxel interior of the original map
(``planners.collision.segment_is_free`` semantics: touching a face is allowed) and the chain is
no longer than the tether. Planning outcomes are values: a ``PlanResult`` whose status says
why a return is impossible (the current stack disagrees with the flown path: a contact
slipped; no clear landing approach; the tether too short), never an exception for bad
geometry. Pure: no clock, no I/O, no randomness.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.collision import segments_are_free
from planners.grid import CSpace, FloatArray, OccupancyGrid
from planners.inflation import uav_space
from planners.kinematics import Point, as_point, polyline_length_m, static_tether_length_m
from planners.plan import Plan, PlanResult, PlanStatus, StopFlag, fmt_point, never_stop
from planners.prm import densify
from planners.validity import GridMotionValidator

Stack = tuple[Point, ...]

# contact points (and the reel) compare equal within this distance
STACK_TOLERANCE_M = 1e-3
# a chain this much longer than the tether still passes (float round-off of the planners)
LENGTH_TOLERANCE_M = 1e-6


@dataclass(frozen=True, slots=True)
class ReturnProblem:
    """What a tether-aware return needs (world metres, z up).

    ``flown_waypoints_m`` (n, 3) are the waypoints actually reached, in the order reached;
    ``flown_stacks[i]`` is the contact stack (reel first, top is current) the tether had at
    ``flown_waypoints_m[i]``. ``position_m`` and ``contacts_m`` are the current UAV position
    and contact stack (reel first). The landing point is ``tether_origin_m`` raised by
    ``landing_height_m`` unless ``landing_point_m`` names one.
    """

    obstacles: OccupancyGrid
    tether_origin_m: Point
    max_tether_length_m: float
    vehicle_radius_m: float
    flown_waypoints_m: FloatArray
    flown_stacks: tuple[Stack, ...]
    position_m: Point
    contacts_m: Stack
    landing_height_m: float = 0.3
    landing_point_m: Point | None = None
    waypoint_spacing_m: float = 0.1

    @property
    def landing_m(self) -> Point:
        if self.landing_point_m is not None:
            return self.landing_point_m
        r = self.tether_origin_m
        return (r[0], r[1], r[2] + self.landing_height_m)


def stacks_equal(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]],
                 tolerance_m: float = STACK_TOLERANCE_M) -> bool:
    if len(a) != len(b):
        return False
    return all(
        float(np.linalg.norm(np.asarray(p) - np.asarray(q))) <= tolerance_m
        for p, q in zip(a, b, strict=True)
    )


def is_prefix(short: Sequence[Sequence[float]], long: Sequence[Sequence[float]],
              tolerance_m: float = STACK_TOLERANCE_M) -> bool:
    """True when ``short`` is ``long`` with zero or more contacts removed from the top."""
    return len(short) <= len(long) and stacks_equal(short, long[: len(short)], tolerance_m)


def check_plan(
    plan: Plan,
    obstacles: OccupancyGrid,
    tether_origin_m: Sequence[float],
    max_tether_length_m: float,
) -> str | None:
    """Why a plan is unsafe for the tether, or None: at every waypoint the stack starts at
    the reel, every segment reel -> contacts -> UAV is obstacle-free, and the chain fits."""
    reel = np.asarray(tether_origin_m, dtype=np.float64)
    a_list: list[FloatArray] = []
    b_list: list[FloatArray] = []
    owner: list[tuple[int, int]] = []
    for i, (wp, stack) in enumerate(zip(plan.waypoints_m, plan.contact_stacks, strict=True)):
        if not stack or float(np.linalg.norm(np.asarray(stack[0]) - reel)) > STACK_TOLERANCE_M:
            first = fmt_point(stack[0]) if stack else "nothing"
            return (f"waypoint {i} {fmt_point(wp)} m: its contact stack starts at {first} m, "
                    f"not at the reel {fmt_point(as_point(reel))} m")
        chain = np.asarray([*stack, wp], dtype=np.float64)
        length = static_tether_length_m(chain)
        if length > max_tether_length_m + LENGTH_TOLERANCE_M:
            return (f"waypoint {i} {fmt_point(wp)} m: the tether needs {length:.2f} m, beyond "
                    f"tether.max_length {max_tether_length_m:.2f} m")
        for s in range(len(chain) - 1):
            a_list.append(chain[s])
            b_list.append(chain[s + 1])
            owner.append((i, s))
    if not a_list:
        return None
    free = segments_are_free(obstacles, np.asarray(a_list), np.asarray(b_list))
    bad = np.flatnonzero(~free)
    if len(bad):
        k = int(bad[0])
        i, s = owner[k]
        return (f"waypoint {i} {fmt_point(plan.waypoints_m[i])} m: tether segment {s} "
                f"{fmt_point(as_point(a_list[k]))}-{fmt_point(as_point(b_list[k]))} m crosses an "
                f"obstacle of map '{obstacles.name}'")
    return None


def plan_return(problem: ReturnProblem, should_stop: StopFlag | None = None) -> PlanResult:
    """The return plan (module docstring), or why there is none.

    EXACT: ``plan.goal_indices`` are (index of the first reached waypoint, index of the
    landing point); ``contacts_relaxed`` / ``contacts_formed`` count pops and pushes along it.
    INVALID_START: the current contact stack is not the last reached waypoint's stack with
    contacts added or removed at the top (a contact slipped: the flown path no longer
    describes the tether), or a stack does not start at the reel. UNREACHABLE: no clear
    approach to the landing point, or the checked plan breaks a tether invariant (the detail
    names the waypoint). TIMEOUT: ``should_stop`` returned True.
    """
    stop = should_stop or never_stop
    t0 = time.perf_counter()
    g = problem.obstacles
    reel = as_point(problem.tether_origin_m)
    flown = np.asarray(problem.flown_waypoints_m, dtype=np.float64).reshape(-1, 3)
    stacks = tuple(tuple(as_point(c) for c in st) for st in problem.flown_stacks)
    if len(stacks) != len(flown):
        raise ValueError(
            f"flown_stacks has {len(stacks)} stacks for {len(flown)} flown waypoints"
        )
    current = as_point(problem.position_m)
    cur_stack: Stack = tuple(as_point(c) for c in problem.contacts_m) or (reel,)
    if not stacks_equal(cur_stack[:1], (reel,)):
        return PlanResult(
            PlanStatus.INVALID_START,
            f"the current contact stack starts at {fmt_point(cur_stack[0])} m, not at the "
            f"reel {fmt_point(reel)} m",
        )
    if len(flown) == 0:
        # nothing reached yet: the tether is as it was at take-off
        flown = np.asarray([current], dtype=np.float64)
        stacks = (cur_stack,)
    last_stack = stacks[-1]
    if not (is_prefix(last_stack, cur_stack) or is_prefix(cur_stack, last_stack)):
        return PlanResult(
            PlanStatus.INVALID_START,
            "contact slip: the current contact stack "
            f"[{_fmt_stack(cur_stack)}] is not the stack at the last reached waypoint "
            f"{len(flown) - 1} [{_fmt_stack(last_stack)}] with contacts added or relaxed on "
            "top; the flown path no longer describes the tether",
        )
    if not stacks_equal(stacks[0], (reel,)):
        return PlanResult(
            PlanStatus.UNREACHABLE,
            f"the flown path starts at {fmt_point(flown[0])} m with contacts "
            f"[{_fmt_stack(stacks[0][1:])}] (a mission resumed mid-flight): retracing ends "
            "there, not above the reel",
        )

    spacing = problem.waypoint_spacing_m
    points: list[Point] = [current]
    point_stacks: list[Stack] = [cur_stack]
    # 1. back to the last reached waypoint, densified; keep the current stack while its last
    #    segment stays free, then take the waypoint's own (outbound) stack
    leg, _ = densify(np.asarray([current, as_point(flown[-1])]), spacing)
    use_current = True
    for p in leg[1:-1]:
        if use_current and not bool(
            segments_are_free(g, np.asarray([cur_stack[-1]]), np.asarray([p]))[0]
        ):
            use_current = False
        points.append(as_point(p))
        point_stacks.append(cur_stack if use_current else last_stack)
    # 2. every reached waypoint in reverse, with its outbound stack
    for wp, st in zip(flown[::-1], stacks[::-1], strict=True):
        points.append(as_point(wp))
        point_stacks.append(st)
    home_index = len(points) - 1
    if stop():
        return PlanResult(PlanStatus.TIMEOUT, "stopped after retracing the flown path")

    # 3. land: the straight tether's sweep and the UAV must stay clear
    inflated = uav_space(g, problem.vehicle_radius_m)
    # (its fan walks the straight tether to every landing waypoint densified below)
    validator = GridMotionValidator(inflated, fan_obstacles=g,
                                    fan_origin_m=np.asarray(reel, dtype=np.float64),
                                    waypoint_spacing_m=spacing)
    home = as_point(flown[0])
    landing = problem.landing_m
    why = _landing_problem(landing, g, inflated, reel)
    if why:
        return PlanResult(PlanStatus.UNREACHABLE, why)
    approach = _landing_approach(validator, home, landing)
    if approach is None:
        return PlanResult(
            PlanStatus.UNREACHABLE,
            f"no clear descent from the first reached waypoint {fmt_point(home)} m to the "
            f"landing point {fmt_point(landing)} m above the reel (straight, or across then "
            "down): the UAV or its straight tether would cross an obstacle",
        )
    for a, b in zip(approach[:-1], approach[1:], strict=True):
        dense, _ = densify(np.asarray([a, b]), spacing)
        for p in dense[1:]:
            points.append(as_point(p))
            point_stacks.append((reel,))

    waypoints, final_stacks, home_index = _dedupe(points, point_stacks, home_index)
    formed, relaxed = _count_changes(final_stacks)
    plan = Plan(
        waypoints_m=waypoints,
        contact_stacks=final_stacks,
        goal_indices=(home_index, len(waypoints) - 1),
        contacts_formed=formed,
        contacts_relaxed=relaxed,
    )
    why = check_plan(plan, g, reel, problem.max_tether_length_m)
    if why:
        return PlanResult(PlanStatus.UNREACHABLE, f"return plan: {why}")
    stats = {
        "path_length_m": round(polyline_length_m(waypoints), 4),
        "retraced_waypoints": int(len(flown)),
        "max_contact_depth": plan.max_contact_depth(),
        "max_tether_length_m": round(float(plan.tether_lengths_m().max()), 4),
        "landing_m": list(landing),
    }
    return PlanResult(PlanStatus.EXACT, "", plan,
                      timings_s={"total_s": time.perf_counter() - t0}, stats=stats)


def _landing_problem(
    landing: Point, g: OccupancyGrid, inflated: CSpace, reel: Point
) -> str | None:
    q = np.asarray(landing, dtype=np.float64)
    if not bool(g.contains(q)):
        return (f"landing point {fmt_point(landing)} m lies outside the map bounds "
                f"{fmt_point(as_point(g.origin_m))}-{fmt_point(as_point(g.max_m))}")
    idx = g.voxel_of(q)
    if inflated.voxel_occupied(idx):
        return (f"landing point {fmt_point(landing)} m above the reel lies within the vehicle "
                f"radius of an obstacle (voxel {idx} of map '{g.name}')")
    if not bool(segments_are_free(g, np.asarray([reel]), np.asarray([landing]))[0]):
        return f"landing point {fmt_point(landing)} m: the reel does not see it"
    return None


def _landing_approach(
    validator: GridMotionValidator, home: Point, landing: Point
) -> list[Point] | None:
    """home -> landing directly, else home -> above the landing point -> landing."""
    h, lnd = np.asarray(home), np.asarray(landing)
    if float(np.linalg.norm(h - lnd)) < 1e-9:
        return [home]
    if bool(validator.motions_valid(h[None], lnd[None])[0]):
        return [home, landing]
    above = (landing[0], landing[1], home[2])
    a = np.asarray(above)
    if not bool(validator.states_valid(a[None])[0]):
        return None
    if bool(validator.motions_valid(np.stack([h, a]), np.stack([a, lnd])).all()):
        return [home, above, landing]
    return None


def _dedupe(
    points: list[Point], stacks: list[Stack], home_index: int
) -> tuple[FloatArray, tuple[Stack, ...], int]:
    """Drop a waypoint identical to the one before it with the same stack (e.g. the current
    position when the UAV sits exactly on the last reached waypoint)."""
    out_p: list[Point] = []
    out_s: list[Stack] = []
    new_home = 0
    for i, (p, st) in enumerate(zip(points, stacks, strict=True)):
        if out_p and _same_point(out_p[-1], p) and stacks_equal(out_s[-1], st):
            if i == home_index:
                new_home = len(out_p) - 1
            continue
        if i == home_index:
            new_home = len(out_p)
        out_p.append(p)
        out_s.append(st)
    return np.asarray(out_p, dtype=np.float64), tuple(out_s), new_home


def _same_point(a: Point, b: Point) -> bool:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b))) <= 1e-9


def _count_changes(stacks: Sequence[Stack]) -> tuple[int, int]:
    formed = relaxed = 0
    for a, b in zip(stacks[:-1], stacks[1:], strict=True):
        if stacks_equal(a, b):
            continue
        common = 0
        while common < min(len(a), len(b)) and stacks_equal(a[common:common + 1],
                                                             b[common:common + 1]):
            common += 1
        relaxed += len(a) - common
        formed += len(b) - common
    return formed, relaxed


def _fmt_stack(stack: Sequence[Sequence[float]]) -> str:
    return ", ".join(fmt_point(c) for c in stack)


def flown_path(segments: Sequence[tuple[Plan, int]]) -> tuple[FloatArray, tuple[Stack, ...]]:
    """The flown path across plans: ``segments`` are (plan, waypoints reached in it) in the
    order flown, e.g. the mission plan up to a ``goto`` and then the goto plan. Returns the
    reached waypoints (n, 3) and their stacks, ready for ``ReturnProblem``. A goto plan starts
    where the vehicle was, so nothing is lost at the joins; a repeated point is kept once."""
    points: list[FloatArray] = []
    stacks: list[Stack] = []
    for plan, reached in segments:
        n = max(0, min(int(reached), len(plan.waypoints_m)))
        for wp, st in zip(plan.waypoints_m[:n], plan.contact_stacks[:n], strict=True):
            p = np.asarray(wp, dtype=np.float64)
            stack = tuple(as_point(c) for c in st)
            if points and float(np.linalg.norm(points[-1] - p)) <= 1e-9 and stacks_equal(
                stacks[-1], stack
            ):
                continue
            points.append(p)
            stacks.append(stack)
    arr = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return arr, tuple(stacks)


__all__ = ["ReturnProblem", "check_plan", "flown_path", "is_prefix", "plan_return",
           "stacks_equal"]
