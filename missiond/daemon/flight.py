"""What is being flown: the mission state, the mission, its plans, the vehicle and the executor.

One ``Flight`` is shared by the daemon's parts (the command verbs, the planner glue, the
control tick, telemetry); each reads it and the daemon's service changes it. Event loop only.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from hal.types import Health, TetherReading
from hal.vehicle import Vehicle
from missiond.daemon.events import AIRBORNE, MissionState, PlanPurpose
from missiond.daemon.failsafe import Fault
from missiond.daemon.journal import MissionRecord, PlanRecord, Progress
from missiond.executor.core import ExecutorCore
from missiond.executor.loop import Steering
from missiond.mission import Mission
from planners.errors import InputError
from planners.kinematics import cartesian_from_tether, static_tether_length_m
from planners.plan import Plan

Point = tuple[float, float, float]


class Flight:
    """The shared state of one vehicle's mission (see the module docstring)."""

    def __init__(self) -> None:
        self.state = MissionState()
        self.mission: Mission | None = None
        self.mission_rec: MissionRecord | None = None
        self.vehicle: Vehicle | None = None
        self.plan: Plan | None = None
        self.plan_purpose: PlanPurpose | None = None
        # the mission's own plan: what ``start`` flies (a goto plan replaces ``plan`` only)
        self.mission_plan: Plan | None = None
        self.core: ExecutorCore | None = None
        # the one control step (``missiond.executor.loop``) on ``vehicle``; its core follows
        self.steering: Steering | None = None
        # the executor's waypoints are being sequenced (FollowPlan; a Hold ends it)
        self.following = False
        # the vehicle's sentence for a collision (terminal) until a mission is loaded/planned
        self.collision: str | None = None
        # whose fallback applies if a failsafe return cannot be planned
        self.return_fault = Fault.STALE_SENSORS
        # the progress last journaled (or restored): its contacts stand in while no core
        self.journaled = Progress()
        # the ground robot's latest reel position (map frame, metres; ``missiond/<id>/reel``):
        # the tether's origin when set, else the mission's
        self.reel_m: Point | None = None
        # where a hold aloft was entered: the vehicle is held there while a robot drives the
        # reel (``ExecutorCore.station_keep``)
        self.hold_point_m: Point | None = None

    def tether_origin(self) -> Point | None:
        """The tether's origin: the robot's latest reel position, else the mission's."""
        if self.reel_m is not None:
            return self.reel_m
        return self.mission.tether_origin_m if self.mission is not None else None

    def mission_at_origin(self) -> Mission | None:
        """The mission with the tether's current origin (what every plan starts from)."""
        m = self.mission
        if m is None or self.reel_m is None or tuple(m.tether_origin_m) == self.reel_m:
            return m
        return replace(m, tether_origin_m=self.reel_m)

    @property
    def airborne(self) -> bool:
        return self.state.phase in AIRBORNE

    def connected(self) -> Vehicle:
        """The vehicle; raises before ``connect``."""
        if self.vehicle is None:
            raise RuntimeError("vehicle not connected")
        return self.vehicle

    def reading(self) -> TetherReading | None:
        return self.vehicle.latest() if self.vehicle is not None else None

    def progress(self) -> Progress:
        """What the journal keeps of this flight (``progress.json``)."""
        core = self.core
        return Progress(
            phase=self.state.phase.value,
            waypoint_index=core.index if core else 0,
            waypoint_count=len(core.waypoints) if core else 0,
            contact_points=self.contacts(),
            position_m=self.position_or_none(),
            has_mission=self.state.has_mission,
            has_plan=self.state.has_plan,
        )

    def contacts(self) -> tuple[Point, ...]:
        """The contact stack, reel first: the executor's, else the journaled one, else the
        mission's reel."""
        if self.core is not None:
            return tuple(pt(c) for c in self.core.stack)
        if self.journaled.contact_points:  # its reel is newer than the mission's
            stack = self.journaled.contact_points
            return (self.reel_m, *stack[1:]) if self.reel_m is not None else stack
        origin = self.tether_origin()
        return (origin,) if origin is not None else ()

    def position_or_none(self) -> Point | None:
        """The UAV's position estimate (metres): the executor's, else from the newest usable
        reading about the last contact; None before any reading."""
        core = self.core
        reading = self.reading()
        if core is not None:
            pos = core.position_m  # None until the core has seen a reading
            if pos is not None:
                return pos
            if reading is None:
                return None
        if reading is None or not usable(reading):
            return None
        contacts = self.contacts()
        if not contacts:
            return None
        p = cartesian_from_tether(reading.tether_length_m, reading.elevation_rad,
                                  reading.azimuth_rad, contacts[-1],
                                  static_tether_length_m(contacts))
        return pt(p)

    def position(self) -> Point:
        p = self.position_or_none()
        if p is None:
            raise InputError("no position estimate yet (no tether reading)")
        return p

    def collided(self) -> bool:
        """The vehicle collided (its sentence, or the flag on its newest reading)."""
        reading = self.reading()
        return self.collision is not None or (
            reading is not None and bool(reading.health & Health.COLLISION))


def pt(p: Any) -> Point:
    return (float(p[0]), float(p[1]), float(p[2]))


def usable(r: TetherReading) -> bool:
    """All three tether values are finite."""
    return math.isfinite(r.tether_length_m) and math.isfinite(r.elevation_rad) and math.isfinite(
        r.azimuth_rad)


def plan_record(plan: Plan, purpose: PlanPurpose) -> PlanRecord:
    """What the journal keeps of a plan (``plan.json``)."""
    return PlanRecord(
        purpose=purpose.value,
        waypoints_m=tuple(pt(w) for w in plan.waypoints_m),
        contact_stacks=tuple(tuple(pt(c) for c in s) for s in plan.contact_stacks),
        goal_indices=tuple(int(i) for i in plan.goal_indices),
    )
