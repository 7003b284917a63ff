"""Contact point(s) planning and relaxation: Algorithm 1 of the reference paper (Xiao, Dufek,
Suhail and Murphy, "Motion Planning for a UAV with a Straight or Kinked Tether"), with
physically placed contacts and an optional taut-string relaxation.

Pipeline (the paper's, shared with ``planners.straight``): inflate the map by the vehicle
radius, PRM (Kavraki et al. 1996) in the UAV-free voxels, query and shortcut a path through
every goal in order, densify it to ``settings.waypoint_spacing_m``, then walk the waypoints
with a stack of contact points (``contact_points``: reel first, top is current) initialised
with the tether origin, or with ``problem.initial_contacts_m`` when replanning mid-flight.

At each waypoint WP, with ``current_contact`` the top of the stack and ``last_contact`` the one
below it (``relaxation="paper"``, Algorithm 1 lines 7-29):

* relax (pop, at most one per waypoint) when ``CheckCollision(last_contact, WP)`` finds the
  segment free and ``ObstacleConfined(current_contact, last_contact, WP)`` is false: no
  occupied voxel of the *original* map lies inside the triangle in all three projections xy,
  yz, xz (``planners.confined.is_obstacle_confined``, exact for thin triangles);
* otherwise, when ``CheckCollision(current_contact, WP)`` finds the segment blocked, push new
  contacts (contact planning).

Where a contact goes (beyond the paper, which does not say): where the tether first touches an
obstacle as the UAV moves from the previous waypoint to this one. The segment from the current
contact to the UAV sweeps the triangle (current contact, previous WP, WP); the first blocked
position of the sweep is found exactly (``planners.confined.sweep_first_block``) and the
contact is the point of the blocking obstacle's boundary the segment touches there, farthest
from the pivot: a point on an edge of the occupied region, never a voxel centre. The sweep
then continues around the new contact, so one step that wraps several edges pushes them all.

``relaxation="taut"`` (beyond the paper, measured in ``bench/bench_contact.py``): after the
pushes, pop while the tether can be shortened without crossing an obstacle: the top contact
goes when the triangle (last contact, current contact, WP) crosses no occupied interior, so
sliding the tether straight keeps its homotopy class (a taut string that only loses vertices).

Invariants of every returned plan, for every waypoint: each segment reel -> CP1 -> ... -> CPn
-> UAV crosses no occupied voxel interior of the original map (touching allowed), and the chain
is no longer than ``max_tether_length_m`` (otherwise the result is UNREACHABLE and says where).

Obstacles are the occupied voxels of ``problem.obstacles``; for a map rasterised from boxes
aligned with the voxel grid, their surfaces are the boxes' faces. Tether segments use the
collision rule of ``planners.collision`` (a segment running along a face shared by two occupied
voxels is inside the obstacle), through ``planners.confined.segment_blocked``.

Measured (``bench/bench_contact.py``): on the bundled studio missions (20 seeds each), 30
random missions on a cluttered studio and the warehouse, the two rules give the same stacks.
Every contact the paper keeps there is physically needed: its triangle (last contact, current
contact, WP) crosses the obstacle, so the tether could not slide off it. That includes the
lab's two-contact flight, where the goal is in straight view of the reel (its Fig. 6c):
``tests/planners/test_contact_replay.py`` walks the lab's waypoints, and both rules keep both
contacts. The rules part only where an obstacle lies inside all three projections of a free
triangle (``test_paper_rule_keeps_a_confined_contact_that_taut_relaxes``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planners.collision import segment_is_free
from planners.confined_numpy import ContactQuestions, contact_questions
from planners.grid import BoolArray, FloatArray, OccupancyGrid
from planners.kinematics import Point, as_point, polyline_length_m, static_tether_length_m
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
from planners.problem_check import check_problem
from planners.validity import GridMotionValidator

RELAXATIONS = ("paper", "taut")
# a single waypoint step wrapping more edges than this is treated as a placement failure
MAX_WRAPS_PER_STEP = 64
# how often the walk polls should_stop (waypoints)
_STOP_POLL = 256


# ---------------------------------------------------------------- the contact walk


@dataclass(slots=True)
class ContactWalk:
    """Per-waypoint contact stacks of a walk (world metres, reel first) and its counters."""

    stacks: list[tuple[Point, ...]] = field(default_factory=list)
    formed: int = 0
    relaxed: int = 0
    failure: str = ""
    failed_at: int = -1
    confined_checks: int = 0
    sweeps: int = 0


# Waypoints ahead whose sight from a tether point ``_Sight`` walks in one batch.
_SIGHT_WINDOW = 32


class _Sight:
    """Whether the straight tether from a point to each waypoint ahead is blocked, asked a
    window of waypoints at a time: one batch of walks where the walk asks one per waypoint
    (the same walks, so the same answers; a window of a numpy batch costs what one walk
    does). The point is a stack entry, known by identity: a pushed contact is a new one."""

    def __init__(self, ask: ContactQuestions, occ: BoolArray, wps_u: FloatArray) -> None:
        self._ask = ask
        self._occ = occ
        self._wps = wps_u
        self._point: FloatArray | None = None
        self._lo = self._hi = 0
        self._blocked = np.zeros(0, dtype=np.bool_)

    def blocked(self, point: FloatArray, n: int) -> bool:
        """``ask.blocked(occ, point, wps_u[n])``."""
        if point is not self._point or not self._lo <= n < self._hi:
            self._point = point
            self._lo, self._hi = n, min(n + _SIGHT_WINDOW, len(self._wps))
            self._blocked = self._ask.blocked_from(self._occ, point, self._wps[n:self._hi])
        return bool(self._blocked[n - self._lo])


def walk_contacts(
    obstacles: OccupancyGrid,
    waypoints_m: FloatArray,
    initial_stack_m: Sequence[Sequence[float]],
    *,
    relaxation: str = "paper",
    should_stop: StopFlag | None = None,
) -> ContactWalk:
    """Algorithm 1's loop over the waypoints (lines 4-29) with physical contact placement.

    ``initial_stack_m`` is the stack at the first waypoint (reel first); its top must see the
    first waypoint, and each waypoint must be reachable from the one before along a straight
    free motion (the densified PRM path is). The walk stops early with ``failure`` set when a
    contact cannot be placed (it never should; the message says where) or when
    ``should_stop`` returns True.
    """
    if relaxation not in RELAXATIONS:
        raise ValueError(f"relaxation: expected one of {RELAXATIONS}, got '{relaxation}'")
    stop = should_stop or never_stop
    occ = obstacles.occupied
    origin = obstacles.origin_m
    res = obstacles.resolution_m
    ask = contact_questions(occ)
    wps_u = np.ascontiguousarray((np.asarray(waypoints_m, dtype=np.float64) - origin) / res)
    stack_u: list[FloatArray] = [
        np.ascontiguousarray((np.asarray(c, dtype=np.float64) - origin) / res)
        for c in initial_stack_m
    ]
    stack_w: list[Point] = [as_point(c) for c in initial_stack_m]
    top_sight = _Sight(ask, occ, wps_u)  # from the top contact
    below_sight = _Sight(ask, occ, wps_u)  # from the one below it
    walk = ContactWalk()
    current: tuple[Point, ...] = tuple(stack_w)
    prev: FloatArray | None = None
    for n in range(len(wps_u)):
        w = wps_u[n]
        if n % _STOP_POLL == 0 and n and stop():
            walk.failure = f"stopped at waypoint {n} of {len(wps_u)}"
            walk.failed_at = n
            return walk
        changed = False
        if prev is not None:
            relaxed_now = False
            if relaxation == "paper" and len(stack_u) > 1:
                cur, last = stack_u[-1], stack_u[-2]
                if not below_sight.blocked(last, n):
                    walk.confined_checks += 1
                    if not ask.confined(occ, cur, last, w):
                        stack_u.pop()
                        stack_w.pop()
                        walk.relaxed += 1
                        relaxed_now = changed = True
            if not relaxed_now and top_sight.blocked(stack_u[-1], n):
                why = _wrap(ask, occ, origin, res, stack_u, stack_w, prev, w, walk)
                if why:
                    walk.failure = f"waypoint {n} {fmt_point(as_point(waypoints_m[n]))} m: {why}"
                    walk.failed_at = n
                    return walk
                changed = True
            if relaxation == "taut":
                while len(stack_u) > 1:
                    cur, last = stack_u[-1], stack_u[-2]
                    if ask.blocked(occ, last, w):
                        break
                    walk.sweeps += 1
                    t, _ = ask.sweep(occ, last, cur, w)
                    if t >= 0.0:
                        break
                    stack_u.pop()
                    stack_w.pop()
                    walk.relaxed += 1
                    changed = True
        if changed:
            current = tuple(stack_w)
        walk.stacks.append(current)
        prev = w
    return walk


def _wrap(
    ask: ContactQuestions,
    occ: BoolArray,
    origin: FloatArray,
    res: FloatArray,
    stack_u: list[FloatArray],
    stack_w: list[Point],
    prev: FloatArray,
    w: FloatArray,
    walk: ContactWalk,
) -> str:
    """Push every contact the tether forms while its far end moves prev -> w (voxel coords).
    Precondition: the top contact sees ``prev``. Returns '' or why it failed."""
    a = prev
    for _ in range(MAX_WRAPS_PER_STEP):
        pivot = stack_u[-1]
        walk.sweeps += 1
        t, x = ask.sweep(occ, pivot, a, w)
        if t < 0.0:
            return ""  # the sweep is free: the pivot sees w after all
        if not np.all(np.isfinite(x)):
            return f"no wrap point found sweeping from contact {fmt_point(stack_w[-1])} m"
        a_new = a + t * (w - a)
        if np.max(np.abs(x - pivot)) < 1e-9 or ask.blocked(occ, pivot, x) or (
            ask.blocked(occ, x, a_new)
        ):
            return (
                f"wrap point {fmt_point(as_point(origin + x * res))} m from contact "
                f"{fmt_point(stack_w[-1])} m is not a valid tether vertex"
            )
        stack_u.append(x)
        stack_w.append(as_point(origin + x * res))
        walk.formed += 1
        if not ask.blocked(occ, x, w):
            return ""
        a = a_new
    return f"more than {MAX_WRAPS_PER_STEP} contacts needed in one step"


# ---------------------------------------------------------------- the planner


def _initial_stack(problem: PlanningProblem) -> list[Point]:
    """Reel, then ``problem.initial_contacts_m`` (which may or may not repeat the reel)."""
    reel = as_point(problem.tether_origin_m)
    given = [as_point(c) for c in problem.initial_contacts_m]
    if given and np.linalg.norm(np.asarray(given[0]) - np.asarray(reel)) <= 1e-6:
        given = given[1:]
    return [reel, *given]


def contact_tether_problem(problem: PlanningProblem, name: str, p: Point) -> str | None:
    """Why the tether, resting on ``problem.initial_contacts_m``, cannot hold the UAV at a
    point, or None: the reel outside the map, a segment of the chain reel -> contacts -> point
    crossing an obstacle, or the chain longer than the tether. The contact planner's start
    ``TetherCheck``."""
    g = problem.obstacles
    stack = _initial_stack(problem)
    reel = np.asarray(stack[0])
    if not bool(g.contains(reel)):
        return f"tether origin {fmt_point(stack[0])} m lies outside the map '{g.name}'"
    pts = [*stack, as_point(p)]
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if not segment_is_free(g, a, b):
            what = name if b is pts[-1] else "contact"
            return (
                f"the tether from {fmt_point(a)} m to the {what} {fmt_point(b)} m crosses an "
                f"obstacle of map '{g.name}'; give the contacts the tether rests on at the start "
                "(initial contacts)"
            )
    length = static_tether_length_m([*stack, p])
    if length > problem.max_tether_length_m:
        return (
            f"{name} {fmt_point(p)} m needs {length:.2f} m of tether, beyond "
            f"tether.max_length {problem.max_tether_length_m:.2f} m"
        )
    return None


def plan_contact(problem: PlanningProblem, should_stop: StopFlag | None = None) -> PlanResult:
    """Plan with a tether that may touch obstacles and kink (Algorithm 1; module docstring).

    Returns a PlanResult: EXACT with per-waypoint contact stacks, INVALID_START /
    INVALID_GOAL for points outside the map, in an obstacle or its inflation (or a start whose
    tether chain crosses an obstacle), UNREACHABLE when the roadmap does not connect a goal or
    the tether is too short (the detail names the waypoint), TIMEOUT when ``should_stop``
    returns True. Pure: no I/O; randomness from ``settings.seed`` only. CPU-bound: run it in a
    worker thread.
    """
    stop = should_stop or never_stop
    s = problem.settings
    if s.relaxation not in RELAXATIONS:
        raise ValueError(f"relaxation: expected one of {RELAXATIONS}, got '{s.relaxation}'")
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    g = problem.obstacles
    inflated, invalid = check_problem(problem, timings, start_tether=contact_tether_problem)
    if invalid is not None:
        return invalid
    stack0 = _initial_stack(problem)
    max_len = problem.max_tether_length_m
    # walk every motion: on large maps the clearance map costs more than it saves in one plan
    validator = GridMotionValidator(inflated, clearance_shortcut=False)
    rng = np.random.default_rng(s.seed)
    status, detail, dense, goal_idx = multi_leg_path(validator, problem, rng, stop, timings)
    if dense is None:
        return PlanResult(status, detail, timings_s=timings)
    if stop():
        return PlanResult(PlanStatus.TIMEOUT, "stopped before the contact walk", timings_s=timings)
    t = time.perf_counter()
    walk = walk_contacts(g, dense, stack0, relaxation=s.relaxation, should_stop=stop)
    timings["contacts_s"] = time.perf_counter() - t
    if walk.failure:
        status = PlanStatus.TIMEOUT if walk.failure.startswith("stopped") else (
            PlanStatus.UNREACHABLE
        )
        return PlanResult(status, f"contact walk: {walk.failure}", timings_s=timings)
    lengths = np.asarray(
        [static_tether_length_m([*st, wp]) for st, wp in zip(walk.stacks, dense, strict=True)]
    )
    over = np.flatnonzero(lengths > max_len + 1e-9)
    if len(over):
        n = int(over[0])
        leg = int(np.searchsorted(np.asarray(goal_idx), n))
        stack = walk.stacks[n]
        via = " -> ".join(fmt_point(c) for c in stack[1:]) or "none"
        return PlanResult(
            PlanStatus.UNREACHABLE,
            f"goal {leg + 1} {fmt_point(problem.goals_m[leg])} m: at waypoint {n} "
            f"{fmt_point(as_point(dense[n]))} m the tether needs {lengths[n]:.2f} m "
            f"(contacts {via}), beyond tether.max_length {max_len:.2f} m",
            timings_s=timings,
        )
    plan = Plan(
        waypoints_m=dense,
        contact_stacks=tuple(walk.stacks),
        goal_indices=tuple(goal_idx),
        contacts_formed=walk.formed,
        contacts_relaxed=walk.relaxed,
    )
    timings["total_s"] = time.perf_counter() - t_all
    stats = {
        "uav_free_voxels": inflated.voxel_count - inflated.occupied_count(),
        "path_length_m": round(polyline_length_m(dense), 4),
        "relaxation": s.relaxation,
        "max_contact_depth": plan.max_contact_depth(),
        "max_tether_length_m": round(float(lengths.max()), 4),
        "final_tether_length_m": round(float(lengths[-1]), 4),
        "confined_checks": walk.confined_checks,
        "sweeps": walk.sweeps,
    }
    return PlanResult(PlanStatus.EXACT, "", plan, timings_s=timings, stats=stats)
