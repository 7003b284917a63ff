"""Failsafe policy: which fault leads to which action, after what delay, with operator override.

Pure: no clock, no I/O. The daemon builds an ``Observation`` every control step from what it
already has (the newest ``TetherReading``, the executor's state, the vehicle link, the ground
robot's liveliness token) and calls ``FailsafeMonitor.update(observation, now_s)``; it carries
out the ``Decision`` values it gets back, in order.

Semantics, as autopilots do it (PX4 ``COM_FAIL_ACT_T``): when a fault is *detected* the vehicle
holds at once, and the configured action (hold, tether-aware return, land) follows once the
fault has lasted ``delay_s``. During the delay the operator may override: suppress the fault
for this episode (keep flying, the operator takes responsibility) or act at once with another
action. A fault that clears before its delay ends is reported cleared and nothing else
happens; the mission state machine then waits for ``resume``. An action already taken is not
undone when its fault clears. With several faults active the strongest action wins
(land > return > hold).

Detection (thresholds from ``FailsafePolicy``; ``now_s`` is the clock of the readings)::

    stale_sensors          newest reading older than stale_after_s, or none at all
    stuck_sensors          (length, elevation, azimuth) unchanged for stuck_after_s while the
                           executor commands motion, with fresh time stamps
    vehicle_link_lost      the HAL reports the link down (or a reading flags LINK_LOST)
    ground_robot_link_lost the ground robot's liveliness token is gone (Zenoh lease)
    tether_over_length     reel length above max_tether_length + tether_margin_m
    contact_slip           estimated and geometric tether disagree by more than contact_slip_m
    low_battery, no_tether, emergency_land   the ground station's flags on the reading
    waypoint_timeout       the same waypoint for waypoint_timeout_s while executing
    collision              a reading flags COLLISION, or the vehicle refused a command with
                           reason "collision" (``Observation.collision``): terminal

A collision is not configurable and cannot be overridden: its action is ``fail`` (the
vehicle takes no command any more, so no landing can be attempted; the mission fails).

Faults are only acted on while airborne; on the ground a condition is reported once as a
warning decision (``DecisionKind.WARN``) so that ``start`` can refuse it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from hal.types import Health, TetherReading
from missiond.yamlio import Fields
from planners.errors import InputError
from planners.grid import OccupancyGrid


class Fault(enum.Enum):
    STALE_SENSORS = "stale_sensors"
    STUCK_SENSORS = "stuck_sensors"
    VEHICLE_LINK_LOST = "vehicle_link_lost"
    GROUND_ROBOT_LINK_LOST = "ground_robot_link_lost"
    TETHER_OVER_LENGTH = "tether_over_length"
    CONTACT_SLIP = "contact_slip"
    LOW_BATTERY = "low_battery"
    NO_TETHER = "no_tether"
    EMERGENCY_LAND = "emergency_land"
    WAYPOINT_TIMEOUT = "waypoint_timeout"
    COLLISION = "collision"  # terminal: the vehicle touched an obstacle or left the map


class Action(enum.Enum):
    HOLD = "hold"
    RETURN = "return"  # tether-aware: planners.retrace.plan_return, then land at the reel
    LAND = "land"
    FAIL = "fail"      # terminal (collision only): nothing can be commanded; the mission fails

    @property
    def rank(self) -> int:
        return _RANK[self]


_RANK = {Action.HOLD: 0, Action.RETURN: 1, Action.LAND: 2, Action.FAIL: 3}
# faults whose action is fixed: not in the config, never overridden
TERMINAL_FAULTS = frozenset({Fault.COLLISION})
# what the config (failsafe.policy.actions) may name
ACTIONS = tuple(a.value for a in Action if a is not Action.FAIL)
FAULTS = tuple(f.value for f in Fault if f not in TERMINAL_FAULTS)
COLLISION_DETAIL = "the vehicle reports a collision (it touched an obstacle or left the map)"


@dataclass(frozen=True, slots=True)
class FaultPolicy:
    """``action`` after the fault has lasted ``delay_s`` (holding meanwhile); ``fallback``
    when the action is ``return`` and no return plan exists."""

    action: Action
    delay_s: float = 0.0
    fallback: Action = Action.HOLD


# Defaults and why:
#  - sensors gone or frozen: hold (the executor cannot fly blind), give them 5 s to recover,
#    then land (the ground station reels in; no tether angles needed);
#  - vehicle link lost: nothing missiond sends arrives; hold is recorded, the vehicle's own
#    link-loss behaviour (autopilot / ground station) is the backstop;
#  - ground robot gone: nobody can command; after 5 s unwind the tether and land at the reel;
#  - tether over length: shorten it at once by retracing; land if no return plan;
#  - contact slip: the flown path no longer describes the tether, so retracing it is unsafe;
#    hold for the operator;
#  - low battery: return now (retracing is the shortest safe way home), land if impossible;
#  - no tether detected: the vehicle is loose; land after 1 s (a flickering sensor);
#  - emergency land: land now;
#  - waypoint timeout: hold 5 s for the operator (wind, a snag), then return;
#  - collision: terminal (not configurable): the mission fails, nothing is commanded.
DEFAULT_FAULT_POLICIES: Mapping[Fault, FaultPolicy] = {
    Fault.STALE_SENSORS: FaultPolicy(Action.LAND, 5.0),
    Fault.STUCK_SENSORS: FaultPolicy(Action.LAND, 5.0),
    Fault.VEHICLE_LINK_LOST: FaultPolicy(Action.HOLD, 0.0),
    Fault.GROUND_ROBOT_LINK_LOST: FaultPolicy(Action.RETURN, 5.0, Action.LAND),
    Fault.TETHER_OVER_LENGTH: FaultPolicy(Action.RETURN, 0.0, Action.LAND),
    Fault.CONTACT_SLIP: FaultPolicy(Action.HOLD, 0.0),
    Fault.LOW_BATTERY: FaultPolicy(Action.RETURN, 0.0, Action.LAND),
    Fault.NO_TETHER: FaultPolicy(Action.LAND, 1.0, Action.LAND),
    Fault.EMERGENCY_LAND: FaultPolicy(Action.LAND, 0.0, Action.LAND),
    Fault.WAYPOINT_TIMEOUT: FaultPolicy(Action.RETURN, 5.0, Action.HOLD),
    Fault.COLLISION: FaultPolicy(Action.FAIL, 0.0, Action.FAIL),
}


@dataclass(frozen=True, slots=True)
class FailsafePolicy:
    """Detection thresholds (seconds, metres) and one ``FaultPolicy`` per fault."""

    faults: Mapping[Fault, FaultPolicy] = field(
        default_factory=lambda: dict(DEFAULT_FAULT_POLICIES)
    )
    stale_after_s: float = 0.5
    stuck_after_s: float = 1.5
    tether_margin_m: float = 0.2
    contact_slip_m: float = 0.5
    waypoint_timeout_s: float = 30.0

    def policy(self, fault: Fault) -> FaultPolicy:
        if fault in TERMINAL_FAULTS:
            return DEFAULT_FAULT_POLICIES[fault]
        return self.faults.get(fault, DEFAULT_FAULT_POLICIES[fault])


@dataclass(frozen=True, slots=True)
class Observation:
    """What the daemon knows at one instant. Times on the readings' clock (seconds).

    ``reading`` is the newest ``TetherReading`` (None before the first); ``commanding_motion``
    is True while the executor sends non-zero rates (stuck values only count then);
    ``contact_disagreement_m`` is ``stack_disagreement_m`` or ``tether_penetration_m`` (or the
    larger of both), computed by the daemon; ``waypoint_index`` with ``executing`` drives the
    waypoint clock (it only runs while executing, not while paused or holding);
    ``collision`` is the vehicle's own sentence for a collision (a command it refused with
    reason "collision"), None when it has reported none (a COLLISION flag on the reading
    counts as well).
    """

    airborne: bool
    reading: TetherReading | None = None
    commanding_motion: bool = False
    vehicle_link_ok: bool = True
    ground_robot_alive: bool = True
    max_tether_length_m: float = math.inf
    contact_disagreement_m: float = 0.0
    executing: bool = False
    waypoint_index: int = -1
    collision: str | None = None


class DecisionKind(enum.Enum):
    DETECTED = "detected"      # fault began: hold now, ``action`` follows after the delay
    ACT = "act"                # carry out ``action`` now
    CLEARED = "cleared"        # the fault condition ended
    OVERRIDDEN = "overridden"  # the operator suppressed the fault for this episode
    WARN = "warn"              # fault condition on the ground: report, refuse to start


@dataclass(frozen=True, slots=True)
class Decision:
    fault: Fault
    kind: DecisionKind
    action: Action
    t_s: float
    detail: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"fault": self.fault.value, "decision": self.kind.value,
                "action": self.action.value, "t": self.t_s, "detail": self.detail}


@dataclass(slots=True)
class _Episode:
    since_s: float
    detail: str
    acted: bool = False
    suppressed: bool = False
    action: Action | None = None  # what was carried out (ACT)


class FailsafeMonitor:
    """Fault detection, delays and overrides (module docstring). Not thread-safe: call from
    the event loop only. Deterministic: the same observations at the same times give the same
    decisions."""

    def __init__(self, policy: FailsafePolicy | None = None) -> None:
        self.policy = policy or FailsafePolicy()
        self._episodes: dict[Fault, _Episode] = {}
        self._warned: set[Fault] = set()
        self._stuck_values: tuple[float, float, float] | None = None
        self._stuck_since_s: float | None = None
        self._stuck_first_t: float | None = None
        self._waypoint: int | None = None
        self._waypoint_clock_s = 0.0
        self._last_now_s: float | None = None

    # ------------------------------------------------------------------ queries

    @property
    def active(self) -> dict[Fault, str]:
        """Faults whose condition holds now, with their detail."""
        return {f: e.detail for f, e in self._episodes.items()}

    def action_in_force(self) -> Action | None:
        """The strongest action carried out and not superseded (None when flying normally);
        a detected fault still in its delay counts as hold."""
        best: Action | None = None
        for e in self._episodes.values():
            if e.suppressed:
                continue
            a = e.action if e.acted and e.action is not None else Action.HOLD
            if best is None or a.rank > best.rank:
                best = a
        return best

    # --------------------------------------------------------------- operator

    def override(self, fault: Fault, now_s: float, action: Action | None = None) -> list[Decision]:
        """The operator's choice for an active fault: ``None`` suppresses it until it clears
        (a new occurrence triggers again); an action is carried out at once instead of the
        configured one. Raises ``InputError`` when the fault is not active."""
        if fault in TERMINAL_FAULTS:
            raise InputError(f"override: fault: '{fault.value}' is terminal (the vehicle takes "
                             "no command after it); nothing to override")
        e = self._episodes.get(fault)
        if e is None:
            active = ", ".join(f.value for f in self._episodes) or "none"
            raise InputError(f"override: fault: '{fault.value}' is not active (active: {active})")
        if action is None:
            e.suppressed = True
            return [Decision(fault, DecisionKind.OVERRIDDEN, Action.HOLD, now_s,
                             "operator override: suppressed until the fault clears")]
        e.suppressed = False
        e.acted = True
        e.action = action
        return [Decision(fault, DecisionKind.ACT, action, now_s,
                         f"operator override: {action.value} ({e.detail})")]

    # -------------------------------------------------------------- the step

    def update(self, obs: Observation, now_s: float) -> list[Decision]:
        """Detect, time and decide. Returns the decisions to carry out now, in order."""
        dt = 0.0 if self._last_now_s is None else max(0.0, now_s - self._last_now_s)
        self._last_now_s = now_s
        conditions = self._conditions(obs, now_s, dt)
        out: list[Decision] = []
        for fault in Fault:
            detail = conditions.get(fault)
            e = self._episodes.get(fault)
            if detail is None:
                self._warned.discard(fault)
                if e is not None:
                    del self._episodes[fault]
                    after = f"; {e.action.value} continues" if e.acted and e.action else ""
                    out.append(Decision(fault, DecisionKind.CLEARED,
                                        e.action or Action.HOLD, now_s,
                                        f"cleared after {now_s - e.since_s:.2f} s{after}"))
                continue
            if not obs.airborne:
                if e is not None:  # landed with the fault still present: the episode ends
                    del self._episodes[fault]
                if fault not in self._warned:
                    self._warned.add(fault)
                    out.append(Decision(fault, DecisionKind.WARN, Action.HOLD, now_s, detail))
                continue
            p = self.policy.policy(fault)
            if e is None:
                e = self._episodes[fault] = _Episode(since_s=now_s, detail=detail)
                if p.delay_s > 0.0:
                    out.append(Decision(fault, DecisionKind.DETECTED, p.action, now_s,
                                        f"{detail}; holding, {p.action.value} in "
                                        f"{p.delay_s:g} s unless overridden"))
            e.detail = detail
            if not e.acted and not e.suppressed and now_s - e.since_s >= p.delay_s - 1e-9:
                e.acted = True
                e.action = p.action
                out.append(Decision(fault, DecisionKind.ACT, p.action, now_s, detail))
        return out

    # -------------------------------------------------------------- detection

    def _conditions(self, obs: Observation, now_s: float, dt: float) -> dict[Fault, str]:
        pol = self.policy
        found: dict[Fault, str] = {}
        r = obs.reading
        if r is None:
            found[Fault.STALE_SENSORS] = "no tether reading yet"
        elif now_s - r.t_s > pol.stale_after_s:
            found[Fault.STALE_SENSORS] = (f"newest tether reading is {now_s - r.t_s:.2f} s old "
                                          f"(limit {pol.stale_after_s:g} s)")
        stuck = self._stuck(r, obs.commanding_motion, now_s)
        if stuck is not None:
            found[Fault.STUCK_SENSORS] = stuck
        link_flag = r is not None and bool(r.health & Health.LINK_LOST)
        if not obs.vehicle_link_ok or link_flag:
            found[Fault.VEHICLE_LINK_LOST] = "vehicle link down"
        if not obs.ground_robot_alive:
            found[Fault.GROUND_ROBOT_LINK_LOST] = "ground robot's liveliness token is gone"
        if r is not None and r.tether_length_m > obs.max_tether_length_m + pol.tether_margin_m:
            found[Fault.TETHER_OVER_LENGTH] = (
                f"reel length {r.tether_length_m:.2f} m exceeds tether.max_length "
                f"{obs.max_tether_length_m:.2f} m + margin {pol.tether_margin_m:g} m"
            )
        if obs.contact_disagreement_m > pol.contact_slip_m:
            found[Fault.CONTACT_SLIP] = (
                f"estimated and geometric tether disagree by {obs.contact_disagreement_m:.2f} m "
                f"(bound {pol.contact_slip_m:g} m)"
            )
        if r is not None:
            for flag, fault, text in (
                (Health.LOW_BATTERY, Fault.LOW_BATTERY, "ground station reports low battery"),
                (Health.NO_TETHER, Fault.NO_TETHER, "ground station detects no tether"),
                (Health.EMERGENCY_LAND, Fault.EMERGENCY_LAND,
                 "ground station requests an emergency landing"),
            ):
                if r.health & flag:
                    found[fault] = text
        timeout = self._waypoint_timeout(obs, dt)
        if timeout is not None:
            found[Fault.WAYPOINT_TIMEOUT] = timeout
        if obs.collision is not None:
            found[Fault.COLLISION] = obs.collision
        elif r is not None and r.health & Health.COLLISION:
            found[Fault.COLLISION] = COLLISION_DETAIL
        return found

    def _stuck(self, r: TetherReading | None, commanding: bool, now_s: float) -> str | None:
        if r is None:
            self._stuck_values = None
            return None
        if r.health & Health.STUCK:
            return "sensor reports stuck values"
        values = (r.tether_length_m, r.elevation_rad, r.azimuth_rad)
        if values != self._stuck_values:
            # the frozen-values clock starts at the last change
            self._stuck_values = values
            self._stuck_since_s = now_s
            self._stuck_first_t = r.t_s
            return None
        if not commanding and Fault.STUCK_SENSORS not in self._episodes:
            # unchanged values mean nothing while nothing moves; once detected, the fault
            # stays until the values change (the hold it causes stops the commanded motion)
            self._stuck_since_s = now_s
            return None
        if self._stuck_first_t is not None and r.t_s <= self._stuck_first_t:
            return None  # no newer sample at all: that is staleness, not a stuck sensor
        frozen = now_s - (self._stuck_since_s if self._stuck_since_s is not None else now_s)
        if frozen >= self.policy.stuck_after_s:
            return (f"tether readings frozen for {frozen:.2f} s while commanded to move "
                    f"(limit {self.policy.stuck_after_s:g} s)")
        return None

    def _waypoint_timeout(self, obs: Observation, dt: float) -> str | None:
        if obs.waypoint_index != self._waypoint:
            self._waypoint = obs.waypoint_index
            self._waypoint_clock_s = 0.0
            return None
        if obs.executing:
            self._waypoint_clock_s += dt
        elif Fault.WAYPOINT_TIMEOUT not in self._episodes:
            return None
        if obs.waypoint_index >= 0 and self._waypoint_clock_s > self.policy.waypoint_timeout_s:
            return (f"waypoint {obs.waypoint_index} not reached in "
                    f"{self.policy.waypoint_timeout_s:g} s of flight")
        return None


# ----------------------------------------------------------------- tether disagreement


def stack_disagreement_m(
    estimated: Sequence[Sequence[float]], measured: Sequence[Sequence[float]]
) -> float:
    """How far the executor's contact stack is from another account of it (the simulated
    world's true contacts, a perception system's): the largest distance between paired
    contacts; a different number of contacts is infinitely far."""
    if len(estimated) != len(measured):
        return math.inf
    if not estimated:
        return 0.0
    a = np.asarray(estimated, dtype=np.float64)
    b = np.asarray(measured, dtype=np.float64)
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def tether_penetration_m(
    obstacles: OccupancyGrid,
    contacts_m: Sequence[Sequence[float]],
    position_m: npt.ArrayLike,
    *,
    step_m: float | None = None,
) -> float:
    """Length of the tether chain reel -> contacts -> UAV that lies inside obstacles, sampled
    every ``step_m`` (default a quarter voxel). Zero for a consistent estimate; a contact that
    slipped (or one that formed unnoticed) makes the estimated tether cut through an obstacle.
    """
    chain = np.asarray([*contacts_m, np.asarray(position_m, dtype=np.float64)], dtype=np.float64)
    step = step_m if step_m is not None else float(np.min(obstacles.resolution_m)) / 4.0
    inside = 0.0
    g = obstacles
    shape = np.asarray(g.shape)
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        n = max(int(math.ceil(length / step)), 1)
        # midpoints of n equal pieces: endpoints on obstacle faces (contacts) do not count
        t = (np.arange(n) + 0.5) / n
        pts = a + (b - a) * t[:, None]
        idx = g.world_to_voxel(pts)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        occ = np.zeros(n, dtype=np.bool_)
        occ[ok] = g.occupied[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        inside += float(occ.sum()) * length / n
    return inside


# ------------------------------------------------------------------- command guard


def target_problem(
    obstacles: OccupancyGrid,
    target_m: Sequence[float],
    *,
    tether_origin_m: Sequence[float],
    max_tether_length_m: float,
    inflated: OccupancyGrid | None = None,
) -> str | None:
    """Why a commanded target (``goto``) is unsafe before any planning, or None.

    Checks, each with its own message: finite coordinates; inside the map bounds; not in an
    obstacle; not within the vehicle radius of one (``inflated``: the map inflated by the
    vehicle radius, e.g. ``planners.grid.inflate``; cache it per mission); no farther from the
    reel than the tether reaches even taut and straight (a lower bound: the planner checks the
    length along the contacts it needs)."""
    q = np.asarray(target_m, dtype=np.float64).reshape(-1)
    if q.shape != (3,) or not np.all(np.isfinite(q)):
        return f"target: expected 3 finite coordinates in metres, got {list(target_m)!r}"
    g = obstacles
    pt = f"({q[0]:.2f}, {q[1]:.2f}, {q[2]:.2f}) m"
    if not bool(g.contains(q)):
        lo, hi = g.origin_m, g.max_m
        return (f"target {pt} lies outside the map bounds ({lo[0]:.2f}, {lo[1]:.2f}, "
                f"{lo[2]:.2f})-({hi[0]:.2f}, {hi[1]:.2f}, {hi[2]:.2f}) m of map '{g.name}'")
    idx = tuple(int(v) for v in np.minimum(g.world_to_voxel(q), np.asarray(g.shape) - 1))
    if g.occupied[idx]:
        return f"target {pt} lies inside an obstacle (voxel {idx} of map '{g.name}')"
    if inflated is not None and inflated.occupied[idx]:
        return (f"target {pt} lies within the vehicle radius of an obstacle (voxel {idx} of map "
                f"'{g.name}')")
    reach = float(np.linalg.norm(q - np.asarray(tether_origin_m, dtype=np.float64)))
    if reach > max_tether_length_m:
        return (f"target {pt} is {reach:.2f} m from the reel, beyond tether.max_length "
                f"{max_tether_length_m:.2f} m")
    return None


# ----------------------------------------------------------------------- config


def parse_failsafe_policy(data: Any, source: str, prefix: str = "failsafe.",
                          line: int = 0) -> FailsafePolicy:
    """A ``FailsafePolicy`` from a YAML mapping (as loaded by ``missiond.yamlio``)::

        stale_after_s: 0.5
        stuck_after_s: 1.5
        tether_margin_m: 0.2
        contact_slip_m: 0.5
        waypoint_timeout_s: 30
        delay_s: 5                       # default delay for faults that name no delay
        actions:
          ground_robot_link_lost: return            # action only
          low_battery: {action: return, delay_s: 0, fallback: land}

    Errors are ``InputError`` naming the file, line and dotted field."""
    f = Fields(data, source, prefix, line)
    f.reject_unknown(("stale_after_s", "stuck_after_s", "tether_margin_m", "contact_slip_m",
                      "waypoint_timeout_s", "delay_s", "actions"))
    d = FailsafePolicy()
    default_delay = f.number("delay_s", None, nonneg=True) if f.has("delay_s") else None
    faults = dict(DEFAULT_FAULT_POLICIES)
    acts = f.sub("actions", {})
    for name in (t.value for t in TERMINAL_FAULTS):
        if acts.has(name):
            raise acts.fail(name, "terminal (the mission fails, the vehicle takes no command "
                            "after it); not configurable")
    acts.reject_unknown(FAULTS)
    for name in FAULTS:
        if not acts.has(name):
            if default_delay is not None:
                faults[Fault(name)] = replace(faults[Fault(name)], delay_s=default_delay)
            continue
        base = faults[Fault(name)]
        raw = acts.raw(name)
        if isinstance(raw, str):
            action = Action(acts.string(name, choices=ACTIONS))
            delay = default_delay if default_delay is not None else base.delay_s
            faults[Fault(name)] = FaultPolicy(action, delay, base.fallback)
            continue
        sub = acts.sub(name)
        sub.reject_unknown(("action", "delay_s", "fallback"))
        action = Action(sub.string("action", base.action.value, choices=ACTIONS))
        delay = sub.number("delay_s", default_delay if default_delay is not None
                           else base.delay_s, nonneg=True)
        fallback = Action(sub.string("fallback", base.fallback.value,
                                     choices=("hold", "land")))
        faults[Fault(name)] = FaultPolicy(action, delay, fallback)
    return FailsafePolicy(
        faults=faults,
        stale_after_s=f.number("stale_after_s", d.stale_after_s, positive=True),
        stuck_after_s=f.number("stuck_after_s", d.stuck_after_s, positive=True),
        tether_margin_m=f.number("tether_margin_m", d.tether_margin_m, nonneg=True),
        contact_slip_m=f.number("contact_slip_m", d.contact_slip_m, positive=True),
        waypoint_timeout_s=f.number("waypoint_timeout_s", d.waypoint_timeout_s, positive=True),
    )


__all__ = [
    "ACTIONS", "COLLISION_DETAIL", "DEFAULT_FAULT_POLICIES", "FAULTS", "TERMINAL_FAULTS",
    "Action", "Decision", "DecisionKind", "FailsafeMonitor", "FailsafePolicy", "Fault",
    "FaultPolicy", "Observation", "parse_failsafe_policy", "stack_disagreement_m",
    "target_problem", "tether_penetration_m",
]
