"""``view``: look at a point, or at the robot, and keep looking.

The verb chooses a viewpoint (``planners.viewpoint``, in the planner thread), then flies
there as ``goto`` does (a ``GotoRequested`` whose reason starts with "view", so the state
machine stays as it is). Every control tick ``Viewing.tick`` points the camera from the
position estimate at the target (``hal.camera.aim_at``), measures the camera error against
the pose the vehicle reports and checks the line of sight on the map; it chooses a new
viewpoint when the current one no longer sees the target, when the target drifted off the
standoff (the robot drives), when it will not see where a moving target is heading (its
velocity over the last second, ``LOOKAHEAD_S`` ahead: the new viewpoint is chosen to see
that too), or when, holding at the viewpoint, the line of sight stays broken for
``REACQUIRE_AFTER_S``. Arriving holds (the mission's ``on_complete: land`` is for
missions, not for a viewpoint).

A view ends with any command that takes the vehicle elsewhere (goto, pause, land, abort,
load, plan, start) and when the vehicle stops flying.
"""

from __future__ import annotations

import collections
import logging
import math
from dataclasses import dataclass
from functools import partial
from typing import Any, Protocol

from hal.camera import Camera, aim_at, camera_error_deg
from missiond.daemon import events as evt
from missiond.daemon.actions import VehicleActions
from missiond.daemon.events import Phase
from missiond.daemon.flight import Flight, Point, pt
from missiond.daemon.lifecycle import Tasks
from missiond.daemon.planning import Planner
from missiond.daemon.telemetry import Events
from planners.grid import CSpace
from planners.inflation import uav_space
from planners.viewpoint import ViewChoice, choose_viewpoint, line_of_sight

log = logging.getLogger("missiond.daemon")

ROBOT = "robot"
DEFAULT_STANDOFF_M = 1.5
# holding at the viewpoint, a line of sight broken this long is lost: choose again
REACQUIRE_AFTER_S = 1.0
# at most one new choice this often (a robot driving past a pillar must not flood the planner)
RECHOOSE_EVERY_S = 2.0
# the target may drift this fraction of the standoff off it before a new viewpoint is chosen
STANDOFF_TOLERANCE = 0.5
# a moving target is looked for this far ahead (seconds at its current velocity); slower
# than MOVING_M_S it stands still
LOOKAHEAD_S = 2.0
MOVING_M_S = 0.03
# viewpoints this much farther from obstacles than the planner's clearance are preferred
ROOM_M = 0.25
# commands after which the view is over: they send the vehicle elsewhere
_ENDS_VIEW = (evt.PauseRequested, evt.LandRequested, evt.AbortRequested, evt.MissionLoaded,
              evt.PlanRequested, evt.StartRequested)
VIEW_REASON = "view"


@dataclass(frozen=True, slots=True)
class ViewSpec:
    """What ``view`` was asked: a fixed point (metres) or the robot (``target_m`` None)."""

    target_m: Point | None
    standoff_m: float = DEFAULT_STANDOFF_M
    max_contacts: int | None = None

    @property
    def of(self) -> str:
        return ROBOT if self.target_m is None else "point"


class ViewHost(Protocol):
    """What the view acts on (the daemon)."""

    flight: Flight
    planner: Planner
    actions: VehicleActions
    events: Events
    tasks: Tasks

    def feed(self, event: evt.Event) -> tuple[evt.Effect, ...]: ...
    def tether_origin(self) -> Point: ...


class Viewing:
    """The view under way (``spec`` None: none) and what telemetry reports of it."""

    def __init__(self) -> None:
        self.spec: ViewSpec | None = None
        self.viewpoint_m: Point | None = None
        self.target_m: Point | None = None
        self.line_of_sight: bool | None = None
        self.camera_error_deg: float | None = None
        self._lost_since_s: float | None = None
        self._last_choice_s = -math.inf
        self._choosing = False
        self._track: collections.deque[tuple[float, Point]] = collections.deque(maxlen=64)
        self.ahead_m: Point | None = None  # where a moving target is heading
        self._ahead_seen = True  # the viewpoint was chosen seeing ahead (else: none did)
        self._roomy: tuple[object, CSpace] | None = None  # per mission
        self.failed_m: list[Point] = []  # viewpoints no flight was planned to (this view)

    @property
    def active(self) -> bool:
        return self.spec is not None

    def target_now(self, host: ViewHost, spec: ViewSpec) -> Point:
        """The fixed point, or where the robot (the reel) is now."""
        return spec.target_m if spec.target_m is not None else pt(host.tether_origin())

    async def choose(self, host: ViewHost, spec: ViewSpec) -> ViewChoice:
        """A viewpoint for ``spec`` from the current position and contact stack (the
        planner thread: after the job running there, if any)."""
        f = host.flight
        mission = f.mission
        if mission is None:
            return ViewChoice(None, "no mission loaded (the map is needed)")
        target = self.target_now(host, spec)
        ahead = [self.ahead_m] if self.ahead_m is not None else []
        uav_free = await host.planner.call(partial(host.planner.inflated_map, mission))
        if self._roomy is None or self._roomy[0] is not mission:
            roomy = await host.planner.call(partial(
                uav_space, mission.obstacles, mission.vehicle_radius_m + ROOM_M))
            self._roomy = (mission, roomy)
        choice: ViewChoice = await host.planner.call(partial(
            choose_viewpoint, mission.obstacles, uav_free, target, standoff_m=spec.standoff_m,
            position_m=f.position(), contacts_m=f.contacts(),
            vehicle_radius_m=mission.vehicle_radius_m,
            max_tether_length_m=mission.max_tether_length_m, max_contacts=spec.max_contacts,
            allow_new_contact=mission.planner.kind == "contact", ahead_m=ahead,
            roomy=self._roomy[1], avoid_m=self.failed_m))
        vp = choice.viewpoint
        self._ahead_seen = vp is None or all(
            line_of_sight(mission.obstacles, vp.point_m, q) for q in ahead)
        return choice

    def begin(self, spec: ViewSpec, viewpoint_m: Point, now_s: float) -> None:
        if spec.target_m != (self.spec.target_m if self.spec else None):
            self._track.clear()  # another target: its motion is not the old one's
            self.failed_m.clear()
        self.spec, self.viewpoint_m = spec, viewpoint_m
        self._lost_since_s = None
        self._last_choice_s = now_s

    def end(self, host: ViewHost, why: str) -> None:
        if self.spec is None:
            return
        log.info("view: ended: %s", why)
        host.events.publish({"kind": "view", "action": "ended", "detail": why})
        self.spec = self.viewpoint_m = self.target_m = self.ahead_m = None
        self.line_of_sight = self.camera_error_deg = None
        self._track.clear()
        self.failed_m.clear()

    def on_event(self, host: ViewHost, event: evt.Event) -> None:
        """Called with every event fed to the state machine: the commands that end a view."""
        if self.spec is None:
            return
        if (isinstance(event, evt.PlanFailed) and event.purpose is evt.PlanPurpose.GOTO
                and self.viewpoint_m is not None):
            self.failed_m.append(self.viewpoint_m)  # choose another next time
        elif isinstance(event, evt.GotoRequested) and not event.reason.startswith(VIEW_REASON):
            self.end(host, event.reason)
        elif isinstance(event, _ENDS_VIEW):
            self.end(host, event.reason)

    async def tick(self, host: ViewHost, now_s: float) -> None:
        """One control tick of the view: point the camera, check the line of sight, choose
        again when it is lost (module docstring)."""
        spec = self.spec
        f = host.flight
        if spec is None:
            return
        phase = f.state.phase
        if not f.airborne or phase in (Phase.LANDING, Phase.ABORTING, Phase.FAILED):
            self.end(host, f"the vehicle is {phase.value}")
            return
        mission = f.mission
        if mission is None:
            return
        target = self.target_now(host, spec)
        self.target_m = target
        self.ahead_m = self._heading_to(now_s, target)
        pos = f.position_or_none()
        if pos is None:
            self.line_of_sight = None
            return
        seen = line_of_sight(mission.obstacles, pos, target)
        self.line_of_sight = seen
        vehicle = f.vehicle
        if isinstance(vehicle, Camera):
            await host.actions.call("aim_camera", vehicle.aim_camera(aim_at(pos, target)))
            pose = vehicle.camera_pose()
            self.camera_error_deg = (camera_error_deg(pose, pos, target)
                                     if pose is not None else None)
        if seen:
            self._lost_since_s = None
        elif self._lost_since_s is None:
            self._lost_since_s = now_s
        why = self._rechoose_problem(host, target, now_s)
        if why is not None:
            self._choosing = True
            self._last_choice_s = now_s
            host.tasks.spawn(self._rechoose(host, spec, why), "view-choose")

    def _heading_to(self, now_s: float, target: Point) -> Point | None:
        """Where the target will be ``LOOKAHEAD_S`` on at its velocity over the last second
        (None: it stands still)."""
        track = self._track
        track.append((now_s, target))
        while len(track) > 2 and now_s - track[0][0] > 1.0:
            track.popleft()
        t0, p0 = track[0]
        dt = now_s - t0
        if dt < 0.2:
            return None
        v = [(b - a) / dt for a, b in zip(p0, target, strict=True)]
        if math.hypot(*v) < MOVING_M_S:
            return None
        return pt([p + LOOKAHEAD_S * vi for p, vi in zip(target, v, strict=True)])

    def _rechoose_problem(self, host: ViewHost, target: Point, now_s: float) -> str | None:
        """Why a new viewpoint is needed now, or None (none needed, or not now)."""
        st = host.flight.state
        vp, spec = self.viewpoint_m, self.spec
        if (vp is None or spec is None or self._choosing or st.failsafe_causes
                or st.planning is not None
                or st.phase not in (Phase.EXECUTING, Phase.PAUSED)
                or now_s - self._last_choice_s < RECHOOSE_EVERY_S):
            return None
        mission = host.flight.mission
        if mission is not None and not line_of_sight(mission.obstacles, vp, target):
            return "the viewpoint no longer sees the target"
        ahead = self.ahead_m
        if (ahead is not None and self._ahead_seen and mission is not None
                and not line_of_sight(mission.obstacles, vp, ahead)):
            return "the viewpoint will not see where the target is heading"
        drift = abs(math.dist(vp, target) - spec.standoff_m)
        if drift > STANDOFF_TOLERANCE * spec.standoff_m:
            return f"the target is {drift:.2f} m off the standoff"
        lost = self._lost_since_s
        if st.phase is Phase.PAUSED and lost is not None and now_s - lost >= REACQUIRE_AFTER_S:
            return f"line of sight lost for {now_s - lost:.1f} s"
        return None

    async def _rechoose(self, host: ViewHost, spec: ViewSpec, why: str) -> None:
        try:
            choice = await self.choose(host, spec)
            if self.spec is not spec:
                return  # the view ended meanwhile
            vp = choice.viewpoint
            if vp is None:
                host.events.warning(f"view: {why}; {choice.detail}; holding, trying again")
                return
            refused = [e for e in host.feed(evt.GotoRequested(
                vp.point_m, f"{VIEW_REASON}: {why}")) if isinstance(e, evt.Reject)]
            if refused:
                host.events.warning(f"view: {why}; goto refused: {refused[0].reason}")
                return
            self.viewpoint_m = vp.point_m
            self._lost_since_s = None
            log.info("view: %s: new viewpoint %s (%s)", why, vp.point_m, choice.detail)
            host.events.publish({"kind": "view", "action": "rechosen", "detail": why,
                                 "viewpoint": list(vp.point_m), "contacts": vp.contacts})
        except Exception as exc:  # a view must not take the daemon down
            log.exception("view: choosing again failed")
            host.events.warning(f"view: choosing a viewpoint failed: {exc}")
        finally:
            self._choosing = False

    def telemetry(self) -> dict[str, Any] | None:
        """Telemetry's ``view`` (None: not viewing)."""
        spec = self.spec
        if spec is None:
            return None
        err = self.camera_error_deg
        return {
            "target": list(self.target_m or spec.target_m or ()) or None,
            "heading_to": list(self.ahead_m) if self.ahead_m is not None else None,
            "of": spec.of,
            "standoff_m": spec.standoff_m,
            "viewpoint": list(self.viewpoint_m) if self.viewpoint_m is not None else None,
            "line_of_sight": self.line_of_sight,
            "camera_error_deg": round(err, 2) if err is not None else None,
        }


__all__ = ["DEFAULT_STANDOFF_M", "REACQUIRE_AFTER_S", "RECHOOSE_EVERY_S", "ROBOT",
           "STANDOFF_TOLERANCE", "VIEW_REASON", "ViewHost", "ViewSpec", "Viewing"]
