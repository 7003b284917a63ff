"""``ExecutorCore``: the executor's logic, pure and synchronous.

``update(reading, now_s) -> ExecutorCommand`` holds all of it: the reading filter (hold on
stale / stuck / spiking sensors, ``sensing``), the position estimate and the contact stack
(``estimate``), waypoint sequencing with the acceptance radius and the per-waypoint timeout,
the point to steer at (``path``) and the control law with rate clamps (``control``). The shells
that drive it are in ``loop`` (``Steering``, ``run_executor``) and ``simulated``.

Frames: world metres, z up; tether coordinates as in ``hal.types``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hal.types import TetherRates, TetherReading, TetherSetpoint
from missiond.executor.config import ExecutorConfig
from missiond.executor.control import ControlLaw
from missiond.executor.estimate import StackEvent, TetherEstimate
from missiond.executor.path import PathTracker, cross_track_m
from missiond.executor.sensing import ReadingFilter, health_names, health_text
from planners.kinematics import (
    Point,
    tether_from_cartesian,
    tether_from_cartesian_point,
    wrap_angle_rad,
)
from planners.plan import Plan

FloatArray = npt.NDArray[np.float64]


class ExecutorState(enum.Enum):
    FLYING = "flying"
    HOLDING = "holding"
    COMPLETED = "completed"
    ABORTED = "aborted"


@dataclass(frozen=True, slots=True)
class ExecutorEvent:
    t_s: float
    kind: str  # waypoint | push | pop | hold | resume | completed | timeout | rejected
    detail: str = ""
    waypoint_index: int = -1


@dataclass(frozen=True, slots=True)
class ExecutorCommand:
    """What to send: the tether-coordinate target and the PID rate command; ``hold`` means
    stop where you are (rates are zero then)."""

    setpoint: TetherSetpoint | None
    rates: TetherRates
    hold: bool
    events: tuple[ExecutorEvent, ...] = ()


@dataclass(frozen=True, slots=True)
class ExecutorSnapshot:
    """Telemetry view; ``to_dict`` gives the JSON the daemon publishes."""

    t_s: float
    state: str
    waypoint_index: int
    waypoint_count: int
    position_m: tuple[float, float, float]
    setpoint: dict[str, float]
    reading: dict[str, float]
    contacts: tuple[Point, ...]
    static_length_m: float
    cross_track_m: float
    health: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "state": self.state,
            "waypoint_index": self.waypoint_index,
            "waypoint_count": self.waypoint_count,
            "position": list(self.position_m),
            "setpoint": dict(self.setpoint),
            "reading": dict(self.reading),
            "contacts": [list(c) for c in self.contacts],
            "static_length": self.static_length_m,
            "cross_track": self.cross_track_m,
            "health": list(self.health),
        }


class ExecutorCore:
    """The executor's logic, pure and synchronous (no clock, no I/O): the caller passes the
    newest reading (or None) and the time. One instance flies one plan.

    Each step: filter the reading; estimate the position from it and the contact stack the
    tether really has (``contacts`` over the map's edges, or the plan's stacks when the map
    has none), with the span's sag compensated; sequence waypoints with the acceptance
    radius; steer, by the control law on the tether coordinates about the top contact, at a
    point on the planned path ahead of the estimate (or at the waypoint)."""

    def __init__(
        self,
        plan: Plan,
        config: ExecutorConfig | None = None,
        *,
        edges_m: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        self.config = cfg = config or ExecutorConfig()
        if len(plan.waypoints_m) == 0:
            raise ValueError("ExecutorCore(plan): the plan has no waypoints")
        self.plan = plan
        self.waypoints = np.asarray(plan.waypoints_m, dtype=np.float64)
        self.path = PathTracker(self.waypoints, cfg)
        self.sensing = ReadingFilter(cfg)
        self.tether = TetherEstimate(plan, cfg, edges_m)
        self.law = ControlLaw(cfg)
        self.index = 0
        self.state = ExecutorState.FLYING
        # the target in tether coordinates (length, elevation, azimuth about the top contact)
        self.setpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.events: list[ExecutorEvent] = []
        self.reached: list[tuple[int, float]] = []  # (waypoint index, time) as reached
        self.skipped = 0
        self._waypoint_since: float | None = None
        self._last_update: float | None = None
        self.origin_velocity_m_s = np.zeros(3)  # the reel's, while a robot drives it
        self._stack_events(self.tether.follow_plan(0), 0.0, 0, [])

    # ------------------------------------------------------------ the estimate's views

    @property
    def stack(self) -> tuple[Point, ...]:
        """The contact stack the executor flies on (reel first)."""
        return self.tether.stack

    @property
    def static_length_m(self) -> float:
        return self.tether.static_length_m

    @property
    def pushes(self) -> int:
        return self.tether.pushes

    @property
    def pops(self) -> int:
        return self.tether.pops

    @property
    def estimate_m(self) -> FloatArray:
        """The position estimate (the reel before the first reading)."""
        return self.tether.position_m

    # ------------------------------------------------------------ public controls

    def resume_at(self, index: int, stack: tuple[Point, ...] | None = None) -> None:
        """Start (or restart) at waypoint ``index`` with the given actual contact stack
        (reel first; default: the plan's stack there). For journal restores and goto."""
        i = min(max(0, int(index)), len(self.waypoints) - 1)
        self.index = i
        self.path.restart_at(i)
        if i > 0 and not self.reached:  # resumed on the path: the waypoints before are behind
            self.reached.append((i - 1, math.nan))
        self.tether.restart_at(i, stack, self.waypoints[i])
        self._waypoint_since = None
        self.state = ExecutorState.FLYING
        self.law.reset_axes()

    def observe(self, reading: TetherReading) -> None:
        """Update the position estimate from a reading without flying (telemetry while the
        mission is not executing)."""
        self.sensing.last_reading = reading
        self.tether.position_m = self.tether.estimate_position(reading)

    def estimate_position(self, reading: TetherReading,
                          stack: tuple[Point, ...] | None = None) -> FloatArray:
        """Position from the reading on ``stack`` (default: the current one)."""
        return self.tether.estimate_position(reading, stack)

    # ------------------------------------------------------------ the step

    def update(self, reading: TetherReading | None, now_s: float) -> ExecutorCommand:
        """One control step. ``reading`` is the newest sample (the same one may be passed
        again; its time stamp decides staleness)."""
        cfg = self.config
        events: list[ExecutorEvent] = []
        dt = 0.0 if self._last_update is None else max(0.0, now_s - self._last_update)
        self._last_update = now_s
        if self._waypoint_since is None:
            self._waypoint_since = now_s
            if not self._skip_low_waypoints(now_s, events):
                return self._hold_command(events)
        if self.state in (ExecutorState.COMPLETED, ExecutorState.ABORTED):
            return self._hold_command(events)
        good = self.sensing.accept(reading, now_s, self.law.commanding)
        if good is None:
            if self.state is not ExecutorState.HOLDING:
                self.state = ExecutorState.HOLDING
                events.append(ExecutorEvent(now_s, "hold", health_text(self.sensing.health),
                                            self.index))
            # the timeout clock does not run while holding on bad sensing
            self._waypoint_since += dt
            self.law.reset_axes()
            return self._hold_command(events)
        if self.state is ExecutorState.HOLDING:
            self.state = ExecutorState.FLYING
            events.append(ExecutorEvent(now_s, "resume", "", self.index))
        if self.sensing.frozen_longer_than(cfg.frozen_hold_s, now_s):
            self._waypoint_since += dt
            return self._hold_command(events)
        self._stack_events(self.tether.update(good), now_s, self.index, events)
        position = self.tether.position_m
        if self._sequence(position, now_s, events):
            return self._hold_command(events)
        target_m = self.path.steer_point(self.index, bool(self.reached))
        return self._steer(target_m, good, dt, events)

    def set_origin(self, origin_m: Point,
                   velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """The tether's origin (the reel, map frame, metres) moved to ``origin_m``, moving at
        ``velocity_m_s`` (world m/s; zero: standing): the stack starts there from now on.
        Tether coordinates are about the top contact, so with a straight tether the next step
        re-solves the setpoint from the new origin (and the estimate hangs off it), and the
        origin's velocity is fed forward (the vehicle is carried along with it); with contacts
        only the static length changes."""
        self.tether.set_origin(origin_m)
        self.origin_velocity_m_s = np.asarray(velocity_m_s, dtype=np.float64)

    def station_keep(self, reading: TetherReading | None, now_s: float,
                     target_m: Point) -> ExecutorCommand:
        """Hold the UAV at the world point ``target_m`` while the origin moves (a hold aloft
        with the reel driving: a tethered vehicle holding its tether coordinates would ride
        along with the reel). The control law of ``update`` on the tether coordinates about
        the top contact, re-solved every step; no sequencing, no waypoint timeout; a bad
        reading holds."""
        events: list[ExecutorEvent] = []
        dt = 0.0 if self._last_update is None else max(0.0, now_s - self._last_update)
        self._last_update = now_s
        good = self.sensing.accept(reading, now_s, self.law.commanding)
        if good is None:
            self.law.reset_axes()
            return self._hold_command(events)
        self._stack_events(self.tether.update(good), now_s, self.index, events)
        return self._steer(np.asarray(target_m, dtype=np.float64), good, dt, events)

    def _steer(self, target_m: FloatArray, good: TetherReading, dt: float,
               events: list[ExecutorEvent]) -> ExecutorCommand:
        """The command towards the world point ``target_m`` from the accepted reading."""
        cfg = self.config
        position = self.tether.position_m
        top = self.stack[-1]
        static_m = self.static_length_m
        target = tether_from_cartesian_point(target_m, top, static_m)
        self.setpoint = target
        # the estimate in the same tether coordinates (chord about the top contact)
        rel = position - np.asarray(top, dtype=np.float64)
        r_m = float(np.linalg.norm(rel)) + static_m
        el_m = math.atan2(float(rel[2]), math.hypot(float(rel[0]), float(rel[1])))
        e_az = wrap_angle_rad(target[2] - good.azimuth_rad)
        rates = self.law.rates(
            errors=(target[0] - r_m, target[1] - el_m, e_az), measured=(r_m, el_m),
            target_az_rad=target[2], rel_m=rel, target_m=target_m, position_m=position,
            dt=dt if dt > 0.0 else 1.0 / cfg.control_rate_hz,
            # a straight tether's top is the reel: its motion carries the vehicle along
            top_velocity_m_s=(self.origin_velocity_m_s if len(self.stack) == 1
                              and self.origin_velocity_m_s.any() else None))
        self.events.extend(events)
        sp = TetherSetpoint(  # in the sensors' terms (arc length, sensed angle)
            tether_length_m=target[0] + (good.tether_length_m - r_m),
            elevation_rad=target[1] + (good.elevation_rad - el_m),
            azimuth_rad=target[2],
            static_tether_length_m=static_m,
            contact_points=self.stack,
        )
        return ExecutorCommand(sp, TetherRates(*rates), False, tuple(events))

    def _sequence(self, position: FloatArray, now_s: float,
                  events: list[ExecutorEvent]) -> bool:
        """Advance through every waypoint already inside the acceptance ball (and, following
        the path, every one the estimate's progress has left behind); True when the flight
        ended (completed, or the waypoint timed out): hold."""
        cfg = self.config
        assert self._waypoint_since is not None
        self.path.advance(position, bool(self.reached))
        last = len(self.waypoints) - 1
        while True:
            radius = cfg.final_acceptance_radius_m if self.index == last else (
                cfg.acceptance_radius_m
            )
            dist = float(np.linalg.norm(position - self.waypoints[self.index]))
            if dist > radius and not self.path.passed(self.index, radius):
                break
            self.reached.append((self.index, now_s))
            if self.index == last:
                self.state = ExecutorState.COMPLETED
                events.append(ExecutorEvent(now_s, "completed", "", self.index))
                return True
            self.index += 1
            self._waypoint_since = now_s
            self._stack_events(self.tether.follow_plan(self.index), now_s, self.index, events)
            if not self._skip_low_waypoints(now_s, events):
                return True
        timeout_s = cfg.thresholds.waypoint_timeout_s
        if now_s - self._waypoint_since > timeout_s:
            self.state = ExecutorState.ABORTED
            events.append(ExecutorEvent(now_s, "timeout",
                                        f"waypoint {self.index} not reached in {timeout_s} s",
                                        self.index))
            return True
        return False

    def _stack_events(self, changes: list[StackEvent], now_s: float, index: int,
                      events: list[ExecutorEvent]) -> None:
        """Report the estimate's stack changes; each restarts the control law (new top
        contact, new tether coordinates)."""
        for kind, detail in changes:
            events.append(ExecutorEvent(now_s, kind, detail, index))
            self.law.reset()

    def _skip_low_waypoints(self, now: float, events: list[ExecutorEvent]) -> bool:
        """Skip waypoints below ``min_target_elevation_rad`` about their planned contact (the
        stack still follows each one's contact, as in the lab's executor). False when that
        skipped the last one: the plan is done."""
        floor = self.config.min_target_elevation_rad
        if floor is None:
            return True
        last = len(self.waypoints) - 1
        while True:
            _, el, _ = tether_from_cartesian(self.waypoints[self.index],
                                             self.tether.planned_tops[self.index], 0.0)
            if float(el) >= floor:
                return True
            self.skipped += 1
            if self.index == last:
                self.state = ExecutorState.COMPLETED
                events.append(ExecutorEvent(now, "completed", "last waypoints skipped (too low)",
                                            self.index))
                return False
            self.index += 1
            self._stack_events(self.tether.follow_plan(self.index), now, self.index, events)

    def _hold_command(self, events: list[ExecutorEvent]) -> ExecutorCommand:
        self.law.last_rates = (0.0, 0.0, 0.0)
        self.events.extend(events)
        return ExecutorCommand(None, TetherRates(0.0, 0.0, 0.0), True, tuple(events))

    # ------------------------------------------------------------ telemetry

    def cross_track_m(self, p: FloatArray) -> float:
        """Distance from a point to the planned path polyline."""
        return cross_track_m(p, self.waypoints)

    @property
    def position_m(self) -> tuple[float, float, float] | None:
        """The position estimate, or None before the first reading with a finite length.

        Cheap (no cross-track search): the daemon reads it several times per control tick.
        """
        r = self.sensing.last_reading
        if r is None or not math.isfinite(r.tether_length_m):
            return None
        p = self.tether.position_m
        return (float(p[0]), float(p[1]), float(p[2]))

    def snapshot(self) -> ExecutorSnapshot:
        r = self.sensing.last_reading
        p = self.tether.position_m
        return ExecutorSnapshot(
            t_s=self._last_update if self._last_update is not None else 0.0,
            state=self.state.value,
            waypoint_index=self.index,
            waypoint_count=len(self.waypoints),
            position_m=(float(p[0]), float(p[1]), float(p[2])),
            setpoint={"r": self.setpoint[0], "elevation": self.setpoint[1],
                      "azimuth": self.setpoint[2]},
            reading=(
                {"r": r.tether_length_m, "elevation": r.elevation_rad, "azimuth": r.azimuth_rad}
                if r is not None else {"r": math.nan, "elevation": math.nan, "azimuth": math.nan}
            ),
            contacts=self.stack,
            static_length_m=self.static_length_m,
            cross_track_m=self.cross_track_m(p),
            health=health_names(self.sensing.health),
        )

    @property
    def done(self) -> bool:
        return self.state in (ExecutorState.COMPLETED, ExecutorState.ABORTED)
