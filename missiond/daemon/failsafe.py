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

Detection (thresholds from ``FailsafePolicy``, the stale, stuck and waypoint limits from its
``thresholds``; ``now_s`` is the clock of the readings)::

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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from hal.types import Health, TetherReading
from missiond.thresholds import DEFAULT_THRESHOLDS, FlightThresholds
from planners.errors import InputError


class Fault(enum.Enum):
    """Why the mission is in failsafe: the one vocabulary of the failsafe monitor, the mission
    state machine (``MissionState.failsafe_causes``) and the config.

    ``value`` is the fault's name in ``failsafe.policy.actions`` and in the monitor's
    decisions (the ``fault`` of a failsafe event); ``cause_name`` its name among the mission
    state's causes (telemetry ``failsafe`` and ``health``, transition reasons). They differ
    for one fault only: ``ground_robot_link_lost`` is the cause ``ground_link_lost``."""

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
    # the journal could not be written: a restart would not know where the vehicle is
    JOURNAL_WRITE_FAILED = "journal_write_failed"
    # a vehicle command (take-off, land) raised: the state machine's own cause, not monitored
    VEHICLE_ERROR = "vehicle_error"

    @property
    def cause_name(self) -> str:
        return _CAUSE_NAMES.get(self, self.value)

    @classmethod
    def named(cls, name: str) -> Fault | None:
        """The monitored fault called ``name`` (its ``value`` or its ``cause_name``), or None."""
        return _BY_NAME.get(name)


class Action(enum.Enum):
    """What a failsafe does: the monitor's decisions, the state machine's ``FailsafeAct``, the
    config's ``failsafe.policy.actions``, ``on_sigterm`` and ``on_complete``."""

    HOLD = "hold"
    RETURN = "return"  # tether-aware: planners.retrace.plan_return, then land at the reel
    LAND = "land"
    FAIL = "fail"      # terminal (collision only): nothing can be commanded; the mission fails
    WARN = "warn"      # report only, keep flying (a fault condition on the ground)

    @property
    def rank(self) -> int:
        """Strongest wins: land > return > hold (fail above all; warn below all)."""
        return _RANK[self]


_RANK = {Action.WARN: -1, Action.HOLD: 0, Action.RETURN: 1, Action.LAND: 2, Action.FAIL: 3}
_CAUSE_NAMES = {Fault.GROUND_ROBOT_LINK_LOST: "ground_link_lost"}
# faults whose action is fixed: not in the config, never overridden
TERMINAL_FAULTS = frozenset({Fault.COLLISION})
# what the monitor detects, in the order it reports them
MONITORED_FAULTS = tuple(f for f in Fault if f is not Fault.VEHICLE_ERROR)
_BY_NAME = {f.value: f for f in MONITORED_FAULTS} | {f.cause_name: f for f in MONITORED_FAULTS}
# what ``override`` accepts as a fault: each monitored fault's value or cause name
FAULT_NAMES = frozenset(_BY_NAME)
# what the config (failsafe.policy.actions) may name
ACTIONS = tuple(a.value for a in (Action.HOLD, Action.RETURN, Action.LAND))
FAULTS = tuple(f.value for f in MONITORED_FAULTS if f not in TERMINAL_FAULTS)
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
#  - journal write failed: a crash now would restore a stale state (on the ground while the
#    vehicle is aloft); hold and report, never keep flying blind; the operator lands, or
#    resumes once the journal writes again;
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
    Fault.JOURNAL_WRITE_FAILED: FaultPolicy(Action.HOLD, 0.0, Action.HOLD),
}


@dataclass(frozen=True, slots=True)
class FailsafePolicy:
    """Detection thresholds (seconds, metres) and one ``FaultPolicy`` per fault."""

    faults: Mapping[Fault, FaultPolicy] = field(
        default_factory=lambda: dict(DEFAULT_FAULT_POLICIES)
    )
    # stale, stuck and waypoint-timeout limits, shared with the executor
    thresholds: FlightThresholds = DEFAULT_THRESHOLDS
    tether_margin_m: float = 0.2
    contact_slip_m: float = 0.5

    def policy(self, fault: Fault) -> FaultPolicy:
        if fault in TERMINAL_FAULTS:
            return DEFAULT_FAULT_POLICIES[fault]
        return self.faults.get(fault, DEFAULT_FAULT_POLICIES[fault])


@dataclass(frozen=True, slots=True)
class Observation:
    """What the daemon knows at one instant. Times on the readings' clock (seconds).

    ``reading`` is the newest ``TetherReading`` (None before the first); ``commanding_motion``
    is True while the executor sends non-zero rates (stuck values only count then);
    ``contact_disagreement_m`` is ``stack_disagreement_m`` or ``tether_penetration_m``
    (``planners.tether_checks``; or the larger of both), computed by the daemon;
    ``waypoint_index`` with ``executing`` drives the waypoint clock (it only runs while
    executing, not while paused or holding);
    ``collision`` is the vehicle's own sentence for a collision (a command it refused with
    reason "collision"), None when it has reported none (a COLLISION flag on the reading
    counts as well); ``journal_error`` says why the journal on disk is behind (a write
    failed), None while it keeps up.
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
    journal_error: str | None = None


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
        for fault in MONITORED_FAULTS:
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
        elif now_s - r.t_s > pol.thresholds.stale_after_s:
            found[Fault.STALE_SENSORS] = (f"newest tether reading is {now_s - r.t_s:.2f} s old "
                                          f"(limit {pol.thresholds.stale_after_s:g} s)")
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
        if obs.journal_error is not None:
            found[Fault.JOURNAL_WRITE_FAILED] = obs.journal_error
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
        if frozen >= self.policy.thresholds.stuck_after_s:
            return (f"tether readings frozen for {frozen:.2f} s while commanded to move "
                    f"(limit {self.policy.thresholds.stuck_after_s:g} s)")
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
        limit_s = self.policy.thresholds.waypoint_timeout_s
        if obs.waypoint_index >= 0 and self._waypoint_clock_s > limit_s:
            return (f"waypoint {obs.waypoint_index} not reached in {limit_s:g} s of flight")
        return None


__all__ = [
    "ACTIONS", "COLLISION_DETAIL", "DEFAULT_FAULT_POLICIES", "FAULTS", "FAULT_NAMES",
    "MONITORED_FAULTS", "TERMINAL_FAULTS", "Action", "Decision", "DecisionKind",
    "FailsafeMonitor", "FailsafePolicy", "Fault", "FaultPolicy", "Observation",
]
