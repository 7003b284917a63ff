"""The flown path of a flight and the tether-aware return along it.

The path is the take-off point, then every waypoint the executor reached, in order, across
the mission's and goto plans, each with the contact stack the tether held there (the contact
history). A return (``planners.retrace``) flies it backwards to a straight tether above the
reel. Grown in the control tick; only the newly reached waypoints are converted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from missiond.daemon.flight import Point, pt
from missiond.daemon.journal import PlanRecord
from missiond.executor.core import ExecutorCore
from missiond.mission import Mission
from planners.plan import Plan
from planners.retrace import ReturnProblem

# a return only winds the tether in: it may use what is paid out now, plus this
RETURN_LENGTH_SLACK_M = 0.5


@dataclass(slots=True)
class _Segment:
    """The plan whose reached waypoints extend the flown path: those before ``reached`` (from
    the index it was installed at) are on it."""

    plan: Plan
    reached: int


class FlownPath:
    """The waypoints reached on this flight and their contact stacks (reel first)."""

    def __init__(self) -> None:
        self._points: list[Point] = []
        self._stacks: list[tuple[Point, ...]] = []
        self._segment: _Segment | None = None
        # how many points the journal holds (-1: journal even the empty path next time)
        self._journaled = 0

    def new_flight(self) -> None:
        """A take-off: the path starts empty and is journaled at the first tick."""
        self._points, self._stacks = [], []
        self._segment = None
        self._journaled = -1

    def add(self, p: Point, stack: tuple[Point, ...]) -> None:
        if self._points and self._points[-1] == p and self._stacks[-1] == stack:
            return  # a goto plan starts where the vehicle was
        self._points.append(p)
        self._stacks.append(stack)

    def start_at(self, position_m: Point, reel_m: Point) -> bool:
        """The flown path of a flight starts where the take-off ended, on a straight tether
        (the sim refuses a take-off otherwise): the retrace ends there, above the reel,
        rather than at the plan's first waypoint, from which no straight descent may exist.
        True when the point was added (journal it)."""
        if self._points:
            return False
        self.add(position_m, (reel_m,))
        self._journaled = len(self._points)
        return True

    def restore(self, rec: PlanRecord) -> None:
        """The journaled path of the flight a restart interrupted."""
        for p, st in zip(rec.waypoints_m, rec.contact_stacks, strict=False):
            self.add(p, st)
        self._journaled = len(self._points)

    def follow(self, plan: Plan, index: int) -> None:
        """``plan``'s waypoints reached from ``index`` on extend the path."""
        self._segment = _Segment(plan, index)

    def advance(self, core: ExecutorCore | None) -> bool:
        """Extend the path by the waypoints the executor reached since the last call. True
        when it grew (journal it)."""
        seg = self._segment
        if core is None or seg is None or seg.plan is not core.plan:
            return False
        if core.index <= seg.reached and self._journaled >= 0:
            return False  # nothing new reached: the common case, every tick
        plan = seg.plan
        for i in range(seg.reached, min(core.index, len(plan.waypoints_m))):
            self.add(pt(plan.waypoints_m[i]), tuple(pt(c) for c in plan.contact_stacks[i]))
        seg.reached = max(seg.reached, core.index)
        if len(self._points) == self._journaled:
            return False
        self._journaled = len(self._points)
        return True

    def path(self) -> tuple[np.ndarray, tuple[tuple[Point, ...], ...]]:
        """The waypoints reached, in order, and their contact stacks."""
        pts = np.asarray(self._points, dtype=np.float64).reshape(-1, 3)
        return pts, tuple(self._stacks)

    def record(self) -> PlanRecord:
        return PlanRecord(purpose="flown", waypoints_m=tuple(self._points),
                          contact_stacks=tuple(self._stacks))


def return_problem(mission: Mission, flown: FlownPath, *, paid_out_m: float | None,
                   position_m: Point, contacts_m: tuple[Point, ...]) -> ReturnProblem:
    """The tether-aware return from ``position_m`` (planners.retrace): the flown path
    backwards with its outbound stacks, then down to the reel. The tether limit is what is
    paid out now (plus slack) when that is more: a return only winds in. The reel is where
    it is now (``mission.tether_origin_m``): a ground robot may have driven it since the
    path was flown, so every flown stack starts there (the retrace is checked from it)."""
    pts, flown_stacks = flown.path()
    reel = mission.tether_origin_m
    stacks = tuple((reel, *st[1:]) for st in flown_stacks)
    return ReturnProblem(
        obstacles=mission.obstacles,
        tether_origin_m=mission.tether_origin_m,
        max_tether_length_m=max(mission.max_tether_length_m,
                                (paid_out_m or 0.0) + RETURN_LENGTH_SLACK_M),
        vehicle_radius_m=mission.vehicle_radius_m,
        flown_waypoints_m=pts,
        flown_stacks=stacks,
        position_m=position_m,
        contacts_m=contacts_m,
        waypoint_spacing_m=mission.planner.waypoint_spacing_m,
    )


__all__ = ["RETURN_LENGTH_SLACK_M", "FlownPath", "return_problem"]
