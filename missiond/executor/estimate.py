"""Where the UAV is, and on which contacts its tether hangs: the executor's estimate."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from hal.types import TetherReading
from missiond.executor.config import ExecutorConfig
from missiond.executor.contacts import ContactTracker
from planners.catenary import chord_from_span, chord_from_span_lower
from planners.kinematics import Point, StackAction, static_tether_length_m, update_contact_stack
from planners.plan import Plan

FloatArray = npt.NDArray[np.float64]
StackEvent = tuple[str, str]  # ("push" | "pop", what happened)


class TetherEstimate:
    """The contact stack (reel first) the tether really has, its static length, and the
    position estimate hung off the top contact (paper eq. 2-4, the span's sag compensated).

    The stack follows sensing over the map's edges (``contacts.ContactTracker``) or, without
    edges or with ``contact_tracking`` off, the plan's stacks at the waypoint indices (the
    lab's rule)."""

    def __init__(self, plan: Plan, config: ExecutorConfig,
                 edges_m: tuple[FloatArray, FloatArray] | None) -> None:
        self.config = config
        self.plan = plan
        self.planned_tops = [stack[-1] for stack in plan.contact_stacks]
        self.reel: Point = plan.contact_stacks[0][0]
        self.stack: tuple[Point, ...] = (self.reel,)
        self.static_length_m = 0.0
        self.tracker: ContactTracker | None = None
        if config.contact_tracking and edges_m is not None and len(edges_m[0]) > 0:
            self.tracker = ContactTracker(self.reel, edges_m)
            self.tracker.set_prior(sorted({c for st in plan.contact_stacks for c in st[1:]}))
        self.position_m = np.asarray(self.reel, dtype=np.float64)
        self.has_estimate = False
        self.pushes = 0
        self.pops = 0
        self._planned_stack: tuple[Point, ...] = (self.reel,)

    def restart_at(self, index: int, stack: tuple[Point, ...] | None,
                   waypoint_m: FloatArray) -> None:
        """The actual stack at waypoint ``index`` (at ``waypoint_m``; default: the plan's
        stack); the estimate is recomputed from the next reading."""
        self._planned_stack = tuple(self.plan.contact_stacks[index])
        self.stack = tuple(stack) if stack is not None else tuple(
            self.plan.contact_stacks[index])
        if self.tracker is not None:
            self.tracker.reset(self.stack, waypoint_m)
            self.stack = self.tracker.stack()
        self.static_length_m = static_tether_length_m(self.stack)
        self.has_estimate = False

    def set_origin(self, origin_m: Point) -> None:
        """The reel moved (a ground robot drives it): the stack's first point, the plan's
        straight-tether tops, the tracker's string and the static length start from
        ``origin_m`` now; the next ``update`` hangs the estimate off the new stack."""
        self.reel = origin_m
        self.stack = (origin_m, *self.stack[1:])
        self._planned_stack = (origin_m, *self._planned_stack[1:])
        self.planned_tops = [origin_m if len(st) == 1 else st[-1]
                             for st in self.plan.contact_stacks]
        if self.tracker is not None:
            self.tracker.reel_m = origin_m
        self.static_length_m = static_tether_length_m(self.stack)

    def follow_plan(self, index: int) -> list[StackEvent]:
        """Without contact tracking: apply waypoint ``index``'s planned top contact to the
        stack (the lab's rule). The changes made, if any."""
        cp = self.planned_tops[index]
        new, action = update_contact_stack(
            self._planned_stack, cp, tolerance_m=self.config.contact_tolerance_m
        )
        if action is StackAction.KEEP:
            return []
        self._planned_stack = new
        if self.tracker is not None:
            return []
        if action is StackAction.PUSH and len(new) == 2 and _near(cp, self.reel):
            return []
        if action is StackAction.POP:
            return [self._set_stack(self.stack[:-1], "pop",
                                    f"relaxed to depth {len(self.stack) - 2}")]
        return [self._set_stack((*self.stack, cp), "push", "contact at " + fmt_point(cp))]

    def _set_stack(self, stack: tuple[Point, ...], kind: str, detail: str) -> StackEvent:
        self.stack = stack
        if kind == "pop":
            self.pops += 1
        else:
            self.pushes += 1
        self.static_length_m = static_tether_length_m(self.stack)
        return kind, detail

    def update(self, reading: TetherReading) -> list[StackEvent]:
        """The estimate from an accepted reading, after following the estimated tether from
        the last estimate over the map's edges (every push and pop re-anchors the estimate on
        the new top contact). The stack changes made, if any."""
        changes: list[StackEvent] = []
        tracked = None
        if self.tracker is not None and self.has_estimate:
            tracker = self.tracker
            for ch in tracker.update(self.position_m,
                                     lambda st: self.estimate_position(reading, st)):
                stack = tracker.stack()
                if ch.kind == "push":
                    detail = "contact at " + fmt_point(ch.contact.point_m)
                else:
                    detail = f"relaxed {fmt_point(ch.contact.point_m)} to depth {len(stack) - 1}"
                changes.append(self._set_stack(stack, ch.kind, detail))
            self.stack = tracker.stack()
            self.static_length_m = static_tether_length_m(self.stack)
            last = tracker.last_estimate_m
            tracked = last[1] if last is not None and last[0] == self.stack else None
        self.position_m = tracked if tracked is not None else self.estimate_position(reading)
        self.has_estimate = True
        return changes

    def _chord(self, reading: TetherReading, static_m: float) -> tuple[float, float]:
        """(horizontal, vertical) chord of the free span from the reading: the catenary
        inverse when sag compensation is on, the straight tether otherwise."""
        cfg = self.config
        span = max(0.0, reading.tether_length_m - static_m)
        el = reading.elevation_rad
        if cfg.sag_compensation:
            if cfg.angle_sensor_at_uav:
                return chord_from_span(span, el, cfg.tether_weight_n_per_m,
                                       cfg.tether_tension_n)
            return chord_from_span_lower(span, el, cfg.tether_weight_n_per_m,
                                         cfg.tether_tension_n)
        return span * math.cos(el), span * math.sin(el)

    def estimate_position(self, reading: TetherReading,
                          stack: tuple[Point, ...] | None = None) -> FloatArray:
        """Position from the reading, the stack top and the static length (paper eq. 2-4,
        with the span's sag compensated)."""
        st = self.stack if stack is None else stack
        static = self.static_length_m if stack is None else static_tether_length_m(st)
        d, z = self._chord(reading, static)
        az = reading.azimuth_rad
        top = st[-1]
        return np.array([top[0] + d * math.cos(az), top[1] + d * math.sin(az), top[2] + z])


def _near(a: Point, b: Point, tol: float = 1e-3) -> bool:
    return math.dist(a, b) <= tol


def fmt_point(p: Point) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"
