"""The daemon's planner: one worker thread, one job at a time, cancellable, answered on the loop.

A job plans the mission, a goto, the goals still ahead after a map update or the tether-aware
return (``PlanPurpose``) with the planners; the thread polls the job's stop flag, so a
cancelled job ends early and its late result is dropped. The inflated map (the UAV-free
voxels) is cached per mission (a new map is a new ``Mission``). ``Planner.call`` runs other
map work (a new map's checks) in the same thread, so it never competes with a plan for the
one core the control loop leaves.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numba
import numpy as np

from missiond.daemon.events import PlanPurpose
from missiond.daemon.flight import Flight, Point, pt, usable
from missiond.daemon.flown import FlownPath, return_problem
from missiond.mission import Mission, plan_mission
from missiond.wire.contract import error, ok
from planners.errors import InputError
from planners.grid import CSpace, OccupancyGrid
from planners.inflation import uav_space
from planners.plan import Plan, PlanResult, PlanStatus, fmt_point
from planners.plan_check import plan_problem
from planners.retrace import plan_return

log = logging.getLogger("missiond.daemon")


@dataclass(slots=True)
class PlanJob:
    id: int
    purpose: PlanPurpose
    stop: threading.Event
    done: asyncio.Event = field(default_factory=asyncio.Event)
    result: PlanResult | None = None
    refusal: str | None = None  # a plan that was found but fails a check (map, tether)
    seconds: float = 0.0  # how long it planned
    mission: Mission | None = None  # what it plans for (the map its plan is checked against)


FitCheck = Callable[[Plan], "str | None"]


class Planner:
    """Runs planning jobs in the planner thread (module docstring). Event loop only, except
    ``inflated_map`` (any thread)."""

    def __init__(self, seed: int | None) -> None:
        self._seed = seed
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="missiond-planner",
                                          initializer=leave_a_core_to_the_loop)
        self.job: PlanJob | None = None  # the job running now (None: none, or cancelled)
        self._seq = 0
        # finished plans waiting for the state machine's InstallPlan
        self.finished: dict[PlanPurpose, Plan] = {}
        self._inflated: tuple[tuple[OccupancyGrid, float], CSpace] | None = None

    def job_for(self, purpose: PlanPurpose, target: Point | None, flight: Flight,
                flown: FlownPath) -> tuple[PlanJob, Callable[[], PlanResult]]:
        """A new job (cancelling the running one) and what the planner thread runs for it."""
        mission = flight.mission_at_origin()  # every plan starts from the reel as it is now
        if mission is None:  # the state machine only plans with a mission loaded
            raise RuntimeError(f"planning {purpose.value} without a mission")
        self.cancel()
        self._seq += 1
        job = PlanJob(self._seq, purpose, threading.Event(), mission=mission)
        self.job = job
        kwargs: dict[str, Any] = {"seed": self._seed, "should_stop": job.stop.is_set}
        if purpose in (PlanPurpose.GOTO, PlanPurpose.REPLAN):
            if purpose is PlanPurpose.REPLAN:
                goals = remaining_goals(flight.plan, flight.core.index if flight.core else 0)
                if not goals:
                    raise RuntimeError("replanning without a plan")
            elif target is None:
                raise RuntimeError("planning goto without a target")
            else:
                goals = (target,)
            kwargs.update(start_m=flight.position(), goals_m=goals,
                          initial_contacts_m=flight.contacts())
            core = flight.core
            fallback = pt(core.waypoints[core.index]) if core is not None else None
            return job, partial(plan_goto, mission, kwargs, fallback,
                                partial(self.inflated_map, mission))
        if purpose is PlanPurpose.RETURN:
            reading = flight.connected().latest()
            paid_out = reading.tether_length_m if reading is not None and usable(reading) else None
            problem = return_problem(mission, flown, paid_out_m=paid_out,
                                     position_m=flight.position(), contacts_m=flight.contacts())
            return job, partial(plan_return, problem, job.stop.is_set)
        return job, partial(plan_mission, mission, **kwargs)

    async def run(self, job: PlanJob, fn: Callable[[], PlanResult], fits: FitCheck) -> bool:
        """Plan in the thread; a found plan (not a return: it only winds in) must pass the
        map check (``flyable_problem``, in the thread too) and ``fits``. True when ``job`` is
        still the current one (its result is to be acted on)."""
        loop = asyncio.get_running_loop()
        t0 = time.monotonic()
        try:
            result = await loop.run_in_executor(self._thread, fn)
        except InputError as exc:
            result = PlanResult(PlanStatus.UNREACHABLE, f"bad planning input: {exc}")
        except Exception as exc:  # a planner bug must not take the daemon down
            log.exception("planning: job %d (%s) crashed", job.id, job.purpose.value)
            result = PlanResult(PlanStatus.UNREACHABLE, f"planner crashed: {exc}")
        if result.ok and result.plan is not None and job.purpose is not PlanPurpose.RETURN:
            why = await loop.run_in_executor(self._thread, partial(
                self._flyable_problem, result.plan, job))
            job.refusal = f"refused: {why}" if why is not None else fits(result.plan)
        job.result = result
        job.seconds = time.monotonic() - t0
        job.done.set()
        if self.job is not job:
            log.info("planning: job %d finished after cancellation; dropped", job.id)
            return False
        self.job = None
        return True

    async def run_in_thread(self, fn: Callable[[], object]) -> None:
        """Run ``fn`` in the planner thread (the kernel warm-up: queued like a job, so a
        job submitted meanwhile waits for it to end)."""
        await asyncio.get_running_loop().run_in_executor(self._thread, fn)

    def _flyable_problem(self, plan: Plan, job: PlanJob) -> str | None:
        """``flyable_problem`` against the job's mission (the planner thread: the inflated map
        may be computed here)."""
        if job.mission is None:
            return None
        return flyable_problem(plan, job.mission, job.purpose, self.inflated_map(job.mission))

    async def call(self, fn: Callable[[], Any]) -> Any:
        """``fn()`` in the planner thread (after the job running there, if any), awaited."""
        return await asyncio.get_running_loop().run_in_executor(self._thread, fn)

    def cancel(self) -> None:
        job = self.job
        if job is not None:
            job.stop.set()
            self.job = None
            log.info("planning: job %d cancelled", job.id)

    def take(self, purpose: PlanPurpose) -> Plan:
        """The finished plan of ``purpose``, for installing."""
        plan = self.finished.pop(purpose, None)
        if plan is None:
            raise RuntimeError(f"no finished {purpose.value} plan to install")
        return plan

    async def reply(self, verb: str, wait_s: float, reason: Callable[[], str],
                    **extra: Any) -> dict[str, Any]:
        """The reply to ``plan`` / ``goto``: the result if the job ends within ``wait_s``,
        else ``planning: true`` with the job id."""
        job = self.job
        if job is None:  # finished synchronously, which cannot happen, or cancelled
            return ok(reason=reason(), planning=False, **extra)
        try:
            async with asyncio.timeout(wait_s):
                await job.done.wait()
        except TimeoutError:
            return ok(reason=reason(), planning=True, job=job.id, **extra)
        res = job.result
        if job.refusal is not None:
            return error(f"{verb}: {job.refusal}", planning=False, **extra)
        if res is None or not res.ok:
            detail = f"{res.status.value}: {res.detail}" if res is not None else "no result"
            return error(f"{verb}: planning failed: {detail}", planning=False, **extra)
        n = len(res.plan.waypoints_m) if res.plan is not None else 0
        return ok(reason=reason(), planning=False, waypoint_count=n, **extra)

    def inflated_map(self, mission: Mission) -> CSpace:
        """The UAV-free voxels of the mission's map (``planners.inflation.uav_space``: obstacles
        inflated by the vehicle radius and the clearance margin, the map's walls counted as
        obstacles), computed once per mission. Any thread (the tuple swap is atomic)."""
        cached = self._inflated
        # keyed by the map and the radius: a mission whose reel moved is the same space
        key = (mission.obstacles, mission.vehicle_radius_m)
        if cached is not None and cached[0][0] is key[0] and cached[0][1] == key[1]:
            return cached[1]
        grid = uav_space(mission.obstacles, mission.vehicle_radius_m)
        self._inflated = (key, grid)
        return grid

    def close(self) -> None:
        """Drop the queued jobs; a running one finishes in its thread."""
        self._thread.shutdown(wait=False, cancel_futures=True)


def plan_goto(mission: Mission, kwargs: dict[str, Any], fallback_m: Point | None,
              inflated: Callable[[], CSpace]) -> PlanResult:
    """Plan a goto from the current position. A position estimate outside the map (near the
    reel in a corner the estimate can lie up to 0.8 m past a wall) is replaced by the nearest
    UAV-free voxel centre to it clamped into the map, and the result's detail says so. If the
    start is still refused (a gust or sensor noise put the estimate inside the vehicle-radius
    margin of an obstacle), plan from the waypoint being flown to instead: it is valid by
    construction, holds the same contact stack, and is at most one waypoint spacing away.
    Runs in the planner thread."""
    start = kwargs["start_m"]
    note = ""
    if not bool(mission.obstacles.contains(np.asarray(start, dtype=np.float64))):
        free = nearest_free_point(inflated(), start)
        if free is not None:
            note = (f"from the nearest free point {fmt_point(free)} m inside the map (the "
                    f"position estimate {fmt_point(start)} m lies outside it)")
            kwargs = {**kwargs, "start_m": free}
    result = plan_mission(mission, **kwargs)
    if note:
        result = replace(result, detail=join_detail(result.detail, note))
    if result.status is not PlanStatus.INVALID_START or fallback_m is None:
        return result
    retry = plan_mission(mission, **{**kwargs, "start_m": fallback_m})
    if retry.ok:
        return replace(retry, detail=join_detail(
            retry.detail, f"from the current waypoint {fmt_point(fallback_m)} m "
            f"({result.detail})"))
    return result


def flyable_problem(plan: Plan, mission: Mission, purpose: PlanPurpose,
                    uav_free: CSpace | None = None) -> str | None:
    """Why the daemon must not fly ``plan`` in ``mission``'s map (``plan_check.plan_problem``:
    every waypoint and motion in the UAV-free space ``uav_free``, the tether clear of
    obstacles and within tether.max_length), or None. A plan from the planner passes by
    construction; the check is for one that did not (a journal's, a planner bug's). A return
    winds in along the flown path and is not checked; a goto's (or a replan's) first waypoint
    is where the vehicle is (a gust may have put it inside the margin) and is not checked
    either.
    ``uav_free``: the cached ``Planner.inflated_map(mission)``; None builds it (a restore)."""
    if purpose is PlanPurpose.RETURN:
        return None
    if purpose in (PlanPurpose.GOTO, PlanPurpose.REPLAN) and len(plan.waypoints_m) > 1:
        plan = Plan(waypoints_m=plan.waypoints_m[1:], contact_stacks=plan.contact_stacks[1:],
                    goal_indices=tuple(max(0, i - 1) for i in plan.goal_indices))
    return plan_problem(plan, mission.obstacles, vehicle_radius_m=mission.vehicle_radius_m,
                        max_tether_length_m=mission.max_tether_length_m, uav_free=uav_free)


def remaining_goals(plan: Plan | None, index: int) -> tuple[Point, ...]:
    """The goals ``plan`` has still to reach when the executor flies to waypoint ``index``:
    its goal waypoints from ``index`` on (its last waypoint when it names none ahead)."""
    if plan is None or len(plan.waypoints_m) == 0:
        return ()
    ahead = [i for i in plan.goal_indices if index <= i < len(plan.waypoints_m)]
    if not ahead:
        ahead = [len(plan.waypoints_m) - 1]
    return tuple(pt(plan.waypoints_m[i]) for i in sorted(set(ahead)))


def planner_threads(cores: int) -> int:
    """Threads the daemon's planner may use: every core but one, which stays with the
    control loop (a 2-core ground station plans on one thread while it flies)."""
    return max(1, cores - 1)


def leave_a_core_to_the_loop() -> None:
    """Initializer of the planning thread: numba's thread count is per calling thread, so
    this bounds the planner's parallel kernels and leaves the rest of the process alone."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    numba.set_num_threads(min(numba.get_num_threads(), planner_threads(cores or 1)))


def nearest_free_point(inflated: CSpace, p: Point) -> Point | None:
    """The centre of the UAV-free voxel of ``inflated`` nearest to ``p`` clamped into the
    map bounds (None when no voxel is free). Searches boxes of growing half-width around the
    clamped voxel; once one holds a free voxel at distance d, a box of half-width d settles
    the nearest."""
    g = inflated
    shape = np.asarray(g.shape)
    q = np.clip(np.asarray(p, dtype=np.float64), g.origin_m, g.max_m)
    idx = np.minimum(g.world_to_voxel(q), shape - 1)
    res = np.asarray(g.resolution_m, dtype=np.float64)

    def best_in(half: int) -> tuple[float, Point] | None:
        lo = np.maximum(idx - half, 0)
        hi = np.minimum(idx + half + 1, shape)
        free = np.argwhere(~g.occupied_block(lo, hi)) + lo
        if len(free) == 0:
            return None
        centres = g.origin_m + (free + 0.5) * res
        d = np.linalg.norm(centres - q, axis=1)
        k = int(np.argmin(d))
        return float(d[k]), pt(centres[k])

    half = 0
    top = int(shape.max())
    while half <= top:
        found = best_in(half)
        if found is not None:
            reach = int(math.ceil(found[0] / float(res.min()))) + 1
            wider = best_in(max(half, reach))
            return wider[1] if wider is not None else found[1]
        half = max(1, half * 2)
    return None


def join_detail(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


__all__ = [
    "PlanJob",
    "Planner",
    "flyable_problem",
    "join_detail",
    "leave_a_core_to_the_loop",
    "nearest_free_point",
    "plan_goto",
    "planner_threads",
    "remaining_goals",
]
