"""The reel moves: the ground robot's reel position (``missiond/<id>/reel``) becomes the
tether's origin, and the flight is checked from it (``events.ReelMoved``).

What happens, and where: the bus parses each sample on its Zenoh thread (bounded,
``wire.contract.parse_reel``) and hands the newest to the loop; ``ReelInput.accept`` judges it
there (inside the map, not stale, not from the future, not older than the last one) and the
daemon makes it the origin at once: ``Flight.reel_m`` for every plan from now on, and
``ExecutorCore.set_origin`` aloft (tether coordinates are about the top contact, so with a
straight tether the setpoint is re-solved from the new origin every tick; held aloft, the
vehicle is kept where the hold began: ``ExecutorCore.station_keep``). The check is rate
limited (``ReelChecks``: once the origin moved ``RECHECK_M`` from the one last checked, at most
every ``RECHECK_S``, one at a time, never while planning) and runs in the planner thread
(``reel_verdict``: the tether now from the new origin, then what remains of the plan with its
stacks starting there); the verdict is stepped like a new map's. Replanning after a reel
move answers within a second on the paper's studio (``bench/bench_reel.py``).

``ReelInput``, ``ReelChecks`` and the checks are plain values and functions;
``ReelFollower`` is the daemon's side of it on the loop, which the service wires.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hal.types import TetherReading
from hal.vehicle import Vehicle
from missiond.daemon import events as evt
from missiond.daemon.events import MapVerdict, Phase, PlanPurpose
from missiond.daemon.flight import Flight, Point, pt
from missiond.daemon.planning import Planner
from missiond.daemon.remap import FlightNow, flight_now, plan_ahead
from missiond.daemon.senses import Senses
from missiond.executor.core import ExecutorCore
from missiond.mission import Mission
from missiond.wire.contract import ReelSample
from missiond.wire.robot import ReelRobot, robot_endpoints
from planners.grid import CSpace, OccupancyGrid
from planners.kinematics import static_tether_length_m
from planners.plan import Plan, fmt_point
from planners.plan_check import plan_problem
from planners.tether_checks import surface_tolerance_m, tether_penetration_m

log = logging.getLogger("missiond.daemon")

# a sample older than this (Unix time, the daemon's clock) is stale; one further ahead than
# FUTURE_S comes from a clock that is off (robot and daemon keep NTP time)
STALE_S = 2.0
FUTURE_S = 0.5
# re-check the flight once the origin moved this far from the one last checked, at most
# every RECHECK_S: a few checks a second while the robot drives, none while it stands
RECHECK_M = 0.05
RECHECK_S = 0.25
# rates below this (m/s, rad/s) do not count as commanded motion (as the daemon's steering)
_MOTION_EPS = 0.02
# refused samples are logged at most this often (the robot may send 50 a second)
_LOG_EVERY_S = 5.0
# the reel's velocity (fed forward by the executor) comes from samples at least this far
# apart, smoothed; with no sample for VELOCITY_STALE_S it is taken as standing
_VELOCITY_MIN_DT_S = 0.02
_VELOCITY_SMOOTHING = 0.5
VELOCITY_STALE_S = 0.5


class ReelInput:
    """Judges the robot's samples on the loop: the newest good one is the origin."""

    def __init__(self) -> None:
        self.latest: ReelSample | None = None
        self.velocity_m_s: Point = (0.0, 0.0, 0.0)  # on the robot's clock
        self._base: ReelSample | None = None  # the sample the velocity is measured from
        self.accepted = 0
        self.refused = 0
        self.last_refusal = ""
        self._logged_at = -math.inf

    def accept(self, got: ReelSample | str, grid: OccupancyGrid | None,
               now_unix_s: float) -> Point | None:
        """The new origin ``got`` gives (None: refused, with the reason kept and logged at
        most every few seconds). ``got`` is a parsed sample or why parsing refused it."""
        why = got if isinstance(got, str) else self._problem(got, grid, now_unix_s)
        if why is not None:
            self.refused += 1
            self.last_refusal = why
            now = time.monotonic()
            if now - self._logged_at >= _LOG_EVERY_S:
                self._logged_at = now
                log.warning("%s (%d refused so far)", why, self.refused)
            return None
        assert isinstance(got, ReelSample)
        self.latest = got
        self.accepted += 1
        base = self._base
        if base is None or got.t_unix_s - base.t_unix_s > VELOCITY_STALE_S:
            self._base, self.velocity_m_s = got, (0.0, 0.0, 0.0)
        elif got.t_unix_s - base.t_unix_s >= _VELOCITY_MIN_DT_S:
            dt = got.t_unix_s - base.t_unix_s
            a = _VELOCITY_SMOOTHING
            self.velocity_m_s = tuple(  # type: ignore[assignment]
                (1.0 - a) * v + a * (p - q) / dt
                for v, p, q in zip(self.velocity_m_s, got.position_m, base.position_m,
                                   strict=True))
            self._base = got
        return got.position_m

    def velocity_now(self, now_unix_s: float) -> Point:
        """The reel's velocity (m/s), zero once the newest sample is ``VELOCITY_STALE_S``
        old (the robot stopped, or stopped talking)."""
        s = self.latest
        if s is None or now_unix_s - s.t_unix_s > VELOCITY_STALE_S:
            return (0.0, 0.0, 0.0)
        return self.velocity_m_s

    def _problem(self, s: ReelSample, grid: OccupancyGrid | None,
                 now_unix_s: float) -> str | None:
        age = now_unix_s - s.t_unix_s
        if age > STALE_S:
            return f"reel: t: {s.t_unix_s:.3f} is {age:.1f} s old (stale beyond {STALE_S:g} s)"
        if age < -FUTURE_S:
            return (f"reel: t: {s.t_unix_s:.3f} is {-age:.1f} s in the future (clocks off by "
                    f"more than {FUTURE_S:g} s?)")
        if self.latest is not None and s.t_unix_s < self.latest.t_unix_s:
            return (f"reel: t: {s.t_unix_s:.3f} is older than the last sample "
                    f"({self.latest.t_unix_s:.3f}); out of order, dropped")
        if grid is not None and not bool(grid.contains(np.asarray(s.position_m))):
            return (f"reel: position: {fmt_point(s.position_m)} m lies outside map "
                    f"'{grid.name}' {fmt_point(grid.origin_m.tolist())}-"
                    f"{fmt_point(grid.max_m.tolist())}")
        return None

    def status(self, now_unix_s: float) -> dict[str, object]:
        s = self.latest
        return {"position": list(s.position_m) if s else None,
                "age_s": round(now_unix_s - s.t_unix_s, 3) if s else None,
                "velocity": list(self.velocity_now(now_unix_s)),
                "accepted": self.accepted, "refused": self.refused,
                "last_refusal": self.last_refusal or None}


@dataclass(slots=True)
class ReelChecks:
    """When to check the flight from the origin (``RECHECK_M``, ``RECHECK_S``, one at a
    time); ``checks`` counts them. Loop only."""

    checked_m: Point | None = None
    checked_at_s: float = -math.inf
    running: bool = False
    checks: int = 0

    def due(self, origin_m: Point | None, now_s: float) -> bool:
        if origin_m is None or self.running or now_s - self.checked_at_s < RECHECK_S:
            return False
        if self.checked_m is None:
            self.checked_m = origin_m  # the first origin is the one the plan started from
            return False
        return math.dist(origin_m, self.checked_m) > RECHECK_M

    def start(self, origin_m: Point, now_s: float) -> None:
        self.checked_m, self.checked_at_s, self.running = origin_m, now_s, True
        self.checks += 1


def at_origin(plan: Plan, origin_m: Point) -> Plan:
    """``plan`` with every contact stack starting at ``origin_m`` (the reel moved; the
    contacts beyond it are where the obstacles are, they do not move)."""
    return Plan(waypoints_m=plan.waypoints_m,
                contact_stacks=tuple((origin_m, *st[1:]) for st in plan.contact_stacks),
                goal_indices=plan.goal_indices)


def reel_tether_problem(now: FlightNow, mission: Mission) -> str | None:
    """Why the tether as it is now, run from ``mission``'s (new) origin through the contacts
    to the vehicle, is unsafe: longer than tether.max_length, or a straight segment of it cut
    by an obstacle (beyond the surface tolerance). None on the ground or when it is fine."""
    if not now.airborne or now.position_m is None:
        return None
    grid = mission.obstacles
    origin = mission.tether_origin_m
    stack = (origin, *now.contacts_m[1:])
    need = static_tether_length_m([*stack, now.position_m])
    if need > mission.max_tether_length_m:
        return (f"the tether would exceed its length: {need:.2f} m from the reel at "
                f"{fmt_point(origin)} m through {len(stack) - 1} contact(s) to the vehicle at "
                f"{fmt_point(now.position_m)} m, beyond tether.max_length "
                f"{mission.max_tether_length_m:.2f} m")
    inside = tether_penetration_m(grid, stack, now.position_m)
    if inside > surface_tolerance_m(grid):
        to = (f"contact {fmt_point(stack[1])} m" if len(stack) > 1
              else f"the vehicle at {fmt_point(now.position_m)} m")
        return (f"a straight tether would be cut: from the reel at {fmt_point(origin)} m to "
                f"{to} it runs {inside:.2f} m through obstacles of map '{grid.name}'")
    return None


def reel_verdict(now: FlightNow, mission: Mission, uav_free: CSpace
                 ) -> tuple[MapVerdict, str]:
    """What the origin ``mission.tether_origin_m`` means for the flight: ``HOLD`` when the
    tether as it is now would be unsafe from it (``reel_tether_problem``), ``REPLAN`` when
    what remains of the plan, its stacks starting there, fails ``plan_check.plan_problem``
    (from the waypoint before the one being flown to), else ``CLEAR``; with the reason. A
    return retraces the flown path and is not rechecked. Planner thread."""
    origin = mission.tether_origin_m
    why = reel_tether_problem(now, mission)
    if why is not None:
        return MapVerdict.HOLD, why
    plan = now.plan
    if plan is None:
        return MapVerdict.CLEAR, "no plan to check"
    if now.purpose is PlanPurpose.RETURN:
        return MapVerdict.CLEAR, "the return retraces the flown path (not rechecked)"
    n = len(plan.waypoints_m)
    first, ahead = plan_ahead(now, plan)
    rest = at_origin(ahead, origin)
    why = plan_problem(rest, mission.obstacles, vehicle_radius_m=mission.vehicle_radius_m,
                       max_tether_length_m=mission.max_tether_length_m, uav_free=uav_free,
                       first_index=first)
    what, s = (f"the plan's waypoints {first}-{n - 1}", "") if first else ("the plan", "s")
    where = f"the reel at {fmt_point(origin)} m"
    if why is not None:
        return MapVerdict.REPLAN, f"{what} no longer hold{s} from {where}: {why}"
    return MapVerdict.CLEAR, f"{what} hold{s} from {where}"


# ---------------------------------------------------------------- the daemon's side (loop)

def vehicle_time_scale(vehicle: object) -> float:
    """Seconds of the vehicle's world per wall-clock second: the in-process simulated
    vehicle's ``time_scale``, a Fotokite driver's ``time_scale`` setting (a simulated ground
    station's ``--time-scale``, which ``missiond run --time-scale`` sets too), 1 for any
    other (hardware). The ground robot's reel velocity is per Unix second; fed forward
    unscaled to a world that runs X times faster it is X times too fast, and the vehicle is
    carried the other way (against the reel's motion)."""
    scale = getattr(vehicle, "time_scale", None)
    if isinstance(scale, int | float) and not isinstance(scale, bool) and math.isfinite(
            scale) and scale > 0:
        return float(scale)
    return 1.0


Feed = Callable[[evt.Event], tuple[evt.Effect, ...]]
Spawn = Callable[[Coroutine[Any, Any, Any], str], "asyncio.Task[Any]"]
VehicleCall = Callable[[str, Coroutine[Any, Any, None]], Coroutine[Any, Any, None]]


class ReelFollower:
    """The moving reel in the daemon (module docstring): takes the robot's samples, keeps
    the executor on the current origin, starts the checks and holds the vehicle where a hold
    began while the reel moves. Event loop only; ``feed`` steps the state machine, ``spawn``
    starts a task of the daemon's, ``call`` awaits one vehicle command."""

    def __init__(self, flight: Flight, planner: Planner, feed: Feed, spawn: Spawn,
                 call: VehicleCall, senses: Senses) -> None:
        self.flight = flight
        self.planner = planner
        self._feed, self._spawn, self._call, self._senses = feed, spawn, call, senses
        self.input = ReelInput()
        self.checks = ReelChecks()

    def sample(self, got: ReelSample | str) -> None:
        """The robot's newest sample (or why the bus refused it): a good one is the
        tether's origin at once."""
        f = self.flight
        grid = f.mission.obstacles if f.mission is not None else None
        origin = self.input.accept(got, grid, time.time())
        if origin is None:
            return
        if f.reel_m is None:
            log.info("reel: first position from the ground robot: %s m", fmt_point(origin))
        f.reel_m = origin
        if f.core is not None:
            f.core.set_origin(origin, self.velocity())

    def velocity(self) -> Point:
        """The reel's velocity in the vehicle's time: the robot's (Unix) seconds, over the
        vehicle's ``time_scale`` (``vehicle_time_scale``: a simulated world runs that much
        faster, and the rates the vehicle takes are per second of its own time)."""
        v = self.input.velocity_now(time.time())
        scale = vehicle_time_scale(self.flight.vehicle)
        return (v[0] / scale, v[1] / scale, v[2] / scale)

    def start_there(self, core: ExecutorCore) -> None:
        """A new executor core starts from the robot's reel (its plan may be older)."""
        if self.flight.reel_m is not None:
            core.set_origin(self.flight.reel_m, self.velocity())

    def tick(self, now_s: float) -> None:
        """Each control tick: a velocity whose samples stopped is no longer fed forward;
        a check of the flight from the origin starts when due (``ReelChecks``: on the
        ground, executing or paused, never while planning)."""
        f, checks = self.flight, self.checks
        core = f.core
        if (core is not None and f.reel_m is not None and core.origin_velocity_m_s.any()
                and not any(self.input.velocity_now(time.time()))):  # the robot went quiet
            core.set_origin(f.reel_m)
        st = f.state
        if f.mission is None or f.reel_m is None or st.planning is not None or not (
                st.phase in evt.ON_GROUND or st.phase in (Phase.EXECUTING, Phase.PAUSED)):
            return
        if checks.checked_m is None:
            checks.checked_m = pt(f.mission.tether_origin_m)
        if not checks.due(f.reel_m, now_s):
            return
        checks.start(f.reel_m, now_s)
        self._spawn(self._check(f.reel_m), "reel-check")

    async def _check(self, origin: Point) -> None:
        f, planner = self.flight, self.planner
        try:
            base, mission = f.mission, f.mission_at_origin()
            if base is None or mission is None:
                return
            now = flight_now(f)
            try:
                verdict, detail = await planner.call(
                    lambda: reel_verdict(now, mission, planner.inflated_map(mission)))
            except Exception as exc:  # a bug must not leave the flight unchecked
                log.exception("reel: checking the flight from %s failed", fmt_point(origin))
                verdict = MapVerdict.HOLD if now.airborne else MapVerdict.REPLAN
                detail = f"the flight could not be checked from the reel's new position ({exc})"
            if f.mission is not base:
                return  # a load or a map came first; its own checks stand
            log_fn = log.debug if verdict is MapVerdict.CLEAR else log.info
            log_fn("reel: at %s m: %s: %s", fmt_point(origin), verdict.value, detail)
            self._feed(evt.ReelMoved(verdict, detail, f"reel moved to {fmt_point(origin)} m"))
            st = f.state
            if st.phase in evt.ON_GROUND and not st.has_plan:  # the plan it broke goes
                f.plan = f.mission_plan = None
                f.core = None
                planner.finished.pop(PlanPurpose.MISSION, None)
        finally:
            self.checks.running = False

    async def station_keep(self, core: ExecutorCore, reading: TetherReading,
                           vehicle: Vehicle) -> bool:
        """Held aloft (paused) with a ground robot on the reel: steer the vehicle to where
        the hold began (``ExecutorCore.station_keep``; a tethered vehicle holding its tether
        coordinates rides along with a reel that moves, and drifts with the gusts). False
        when there is nothing to keep (no robot: the vehicle's own hold stands)."""
        f = self.flight
        point = f.hold_point_m
        if f.state.phase is not Phase.PAUSED or point is None or f.reel_m is None:
            return False
        cmd = core.station_keep(reading, vehicle.clock(), point)
        if not cmd.hold:
            r = cmd.rates
            self._senses.commanding = max(abs(r.length_rate_m_s), abs(r.elevation_rate_rad_s),
                                          abs(r.azimuth_rate_rad_s)) > _MOTION_EPS
            await self._call("steer", vehicle.steer(cmd.rates, cmd.setpoint))
        return True

    def status(self, now_unix_s: float) -> dict[str, object]:
        return {**self.input.status(now_unix_s), "checks": self.checks.checks}


__all__ = ["FUTURE_S", "RECHECK_M", "RECHECK_S", "STALE_S", "VELOCITY_STALE_S",
           "ReelChecks", "ReelFollower", "ReelInput", "at_origin", "reel_tether_problem",
           "reel_verdict", "vehicle_time_scale"]


def scripted_robot(vehicle_id: str, listen: Sequence[str], connect: Sequence[str],
                   vehicle: Callable[[], Vehicle | None]) -> ReelRobot | None:
    """With the in-process simulated vehicle and a ``reel_path``: its scripted ground robot,
    a peer of its own that puts the simulated reel on ``missiond/<id>/reel`` (the daemon
    learns of the motion only from the wire, as from a real robot); else None."""
    world = getattr(vehicle(), "world", None)  # the simulator's ground truth, sim only
    if world is None or not world.config.reel_path:
        return None

    def position() -> Point | None:
        w = getattr(vehicle(), "world", None)
        return pt(w.reel_m) if w is not None else None

    robot = ReelRobot(vehicle_id, position, connect=robot_endpoints(listen, connect))
    log.info("reel: the simulated ground robot drives a reel_path of %d waypoint(s)",
             len(world.config.reel_path))
    return robot
