"""The mission state machine's vocabulary: the phases, the state, the events fed to
``missiond.daemon.statemachine.step`` and the effects it returns (frozen values, no logic).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from missiond.daemon.failsafe import Action, Fault


class Phase(enum.Enum):
    IDLE = "idle"
    LOADED = "loaded"
    PLANNED = "planned"
    TAKING_OFF = "taking_off"
    EXECUTING = "executing"
    PAUSED = "paused"
    LANDING = "landing"
    LANDED = "landed"
    ABORTING = "aborting"
    FAILSAFE = "failsafe"
    RETURNING = "returning"  # flying the tether-aware return plan; lands at its end
    FAILED = "failed"  # terminal (a collision): no command reaches the vehicle; load or plan


AIRBORNE = frozenset(
    {Phase.TAKING_OFF, Phase.EXECUTING, Phase.PAUSED, Phase.LANDING, Phase.ABORTING, Phase.FAILSAFE,
     Phase.RETURNING}
)
# where load and plan are legal (failed: the vehicle is wherever it hit, and done)
ON_GROUND = frozenset({Phase.IDLE, Phase.LOADED, Phase.PLANNED, Phase.LANDED, Phase.FAILED})


class PlanPurpose(enum.Enum):
    MISSION = "mission"  # the loaded mission's goals, from its start
    GOTO = "goto"        # a new target from the current position and contact stack
    RETURN = "return"    # the tether-aware return from the current position (a failsafe)
    # the goals the plan being flown had still to reach, from the current position and
    # contact stack: what remained of it no longer clears a new map (``MapReplaced``)
    REPLAN = "replan"


class MapVerdict(enum.Enum):
    """What a new map means for the flight (``missiond.daemon.remap`` decides it)."""

    CLEAR = "clear"    # what remains of the plan, and the tether now, clear the new map
    REPLAN = "replan"  # the remaining plan does not: replan it from here
    # the tether or the vehicle as they are now disagree with the new map (a contact on no
    # obstacle surface, the tether through an obstacle, the vehicle inside one): hold, report
    HOLD = "hold"


@dataclass(frozen=True, slots=True)
class MissionState:
    phase: Phase = Phase.IDLE
    has_mission: bool = False
    has_plan: bool = False
    planning: PlanPurpose | None = None
    failsafe_causes: frozenset[Fault] = frozenset()
    reason: str = "start-up"  # why the current phase was entered
    # contacts the tether wraps (the executor's stack beyond the reel; ContactsChanged)
    contacts: int = 0
    # a landing waits for the retrace to a straight tether (returning, or planning it)
    landing_requested: bool = False
    # the goto target being planned for (planned again when a new map arrives)
    planning_target: tuple[float, float, float] | None = None
    # a replan after a map update interrupted ``executing``: follow the new plan when found
    replan_follows: bool = False
    # why ``resume`` must not continue the plan being flown (a new map broke it and no new
    # plan was found, or the tether disagrees with the map); "" when it may
    plan_blocked: str = ""
    # what the replan under way (``PlanPurpose.REPLAN``) answers: "map" (a new map broke the
    # remaining plan) or "reel" (the reel moved and it no longer holds)
    replan_cause: str = "map"
    # holding because the reel's motion left no safe tether (``reel_motion_unsafe``)
    reel_unsafe: bool = False


# ------------------------------------------------------------------------------ events


@dataclass(frozen=True, slots=True)
class MissionLoaded:
    name: str
    reason: str = "mission loaded"


@dataclass(frozen=True, slots=True)
class PlanRequested:
    reason: str = "plan requested"


@dataclass(frozen=True, slots=True)
class PlanSucceeded:
    purpose: PlanPurpose
    detail: str = ""


@dataclass(frozen=True, slots=True)
class PlanFailed:
    purpose: PlanPurpose
    detail: str


@dataclass(frozen=True, slots=True)
class StartRequested:
    reason: str = "start requested"


@dataclass(frozen=True, slots=True)
class TakeOffDone:
    reason: str = "airborne on a taut tether"


@dataclass(frozen=True, slots=True)
class PauseRequested:
    reason: str = "pause requested"


@dataclass(frozen=True, slots=True)
class ResumeRequested:
    reason: str = "resume requested"


@dataclass(frozen=True, slots=True)
class GotoRequested:
    target_m: tuple[float, float, float]
    reason: str = "goto requested"


@dataclass(frozen=True, slots=True)
class MissionComplete:
    then_land: bool = True
    reason: str = "last waypoint reached"


@dataclass(frozen=True, slots=True)
class LandRequested:
    """Land; with the tether wrapped, retrace to a straight tether first unless
    ``emergency``."""

    reason: str = "land requested"
    emergency: bool = False


@dataclass(frozen=True, slots=True)
class ContactsChanged:
    """The executor's contact stack now holds ``contacts`` contacts beyond the reel."""

    contacts: int


@dataclass(frozen=True, slots=True)
class AbortRequested:
    reason: str = "abort requested"


@dataclass(frozen=True, slots=True)
class Landed:
    reason: str = "vehicle reports landed"


@dataclass(frozen=True, slots=True)
class VehicleFailed:
    """A vehicle command (take-off, land) raised; ``detail`` is the error text."""

    detail: str


@dataclass(frozen=True, slots=True)
class FailsafeTriggered:
    cause: Fault
    action: Action
    detail: str = ""


@dataclass(frozen=True, slots=True)
class FailsafeCleared:
    cause: Fault
    detail: str = ""


@dataclass(frozen=True, slots=True)
class FailsafeAct:
    """Carry out ``action`` for ``cause`` now (the failsafe delay is over, or the operator
    chose it); the cause is recorded if it was not. Weaker than what is in force: noted only."""

    cause: Fault
    action: Action
    detail: str = ""
    # a land may first retrace a wrapped tether; False: land at once (the fallback of a
    # return that could not be planned)
    retrace: bool = True


@dataclass(frozen=True, slots=True)
class FailsafeOverridden:
    """The operator suppressed ``cause`` for this episode: it no longer blocks ``resume``; in
    ``failsafe`` with no other cause the mission continues at once."""

    cause: Fault
    detail: str = ""


@dataclass(frozen=True, slots=True)
class MapReplaced:
    """The mission's occupancy map was replaced (the ``map`` verb; the daemon has swapped it
    and checked the flight against it): ``verdict`` and its one-line ``detail``."""

    verdict: MapVerdict
    detail: str = ""
    reason: str = "map update"


@dataclass(frozen=True, slots=True)
class ReelMoved:
    """The tether's origin moved (the ground robot drove the reel) and the daemon checked
    the flight from the new origin (``missiond.daemon.reel``): ``verdict`` (the map verdict's
    three answers: the plan holds, replan it, or the tether as it is now is unsafe) and its
    one-line ``detail``."""

    verdict: MapVerdict
    detail: str = ""
    reason: str = "reel moved"


@dataclass(frozen=True, slots=True)
class Restored:
    """Start-up from a journal written by an earlier run of the daemon.

    The daemon installs the journaled plan and contact stack before stepping this event.
    """

    phase: Phase
    has_mission: bool
    has_plan: bool
    reason: str = "restored from journal"


Event = (
    MissionLoaded | PlanRequested | PlanSucceeded | PlanFailed | StartRequested | TakeOffDone
    | PauseRequested | ResumeRequested | GotoRequested | MissionComplete | LandRequested
    | AbortRequested | Landed | VehicleFailed | FailsafeTriggered | FailsafeCleared | FailsafeAct
    | FailsafeOverridden | Restored | ContactsChanged | MapReplaced | ReelMoved
)

# ----------------------------------------------------------------------------- effects


@dataclass(frozen=True, slots=True)
class Announce:
    """Publish a transition on ``missiond/<id>/events``."""

    from_phase: Phase
    to_phase: Phase
    reason: str


@dataclass(frozen=True, slots=True)
class Warn:
    """Publish a warning (no phase change) on ``missiond/<id>/events``."""

    text: str


@dataclass(frozen=True, slots=True)
class Info:
    """Publish a notice (no phase change, nothing wrong) on ``missiond/<id>/events``."""

    text: str


@dataclass(frozen=True, slots=True)
class Reject:
    """The event is illegal in this state; the command gets ``ok: false`` with this text."""

    reason: str


@dataclass(frozen=True, slots=True)
class StartPlanning:
    purpose: PlanPurpose
    target_m: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class CancelPlanning:
    pass


@dataclass(frozen=True, slots=True)
class TakeOff:
    pass


@dataclass(frozen=True, slots=True)
class InstallPlan:
    """Make the finished plan of ``purpose`` the one the executor follows."""

    purpose: PlanPurpose


@dataclass(frozen=True, slots=True)
class FollowPlan:
    """Sequence waypoints of the current plan (start, or continue after a hold)."""


@dataclass(frozen=True, slots=True)
class Hold:
    pass


@dataclass(frozen=True, slots=True)
class Replanned:
    """Publish a ``replanned`` event: a new plan replaced the one being flown, for ``cause``
    (``map``: a new map broke the remaining plan; ``reel``: the reel moved and it no longer
    held)."""

    cause: str
    detail: str


@dataclass(frozen=True, slots=True)
class ReelUnsafe:
    """Publish a ``reel_motion_unsafe`` event: the reel moved and no plan keeps the tether
    safe (it would exceed its length, or a straight tether would be cut); holding."""

    reason: str


@dataclass(frozen=True, slots=True)
class Land:
    pass


Effect = (
    Announce | Warn | Info | Reject | StartPlanning | CancelPlanning | TakeOff | InstallPlan
    | FollowPlan | Hold | Land | Replanned | ReelUnsafe
)

Step = tuple[MissionState, tuple[Effect, ...]]


__all__ = [
    "AIRBORNE", "ON_GROUND", "AbortRequested", "Announce", "CancelPlanning", "ContactsChanged",
    "Effect", "Event", "FailsafeAct", "FailsafeCleared", "FailsafeOverridden", "FailsafeTriggered",
    "FollowPlan", "GotoRequested", "Hold", "Info", "InstallPlan", "Land", "LandRequested",
    "Landed", "MapReplaced", "MapVerdict", "MissionComplete", "MissionLoaded", "MissionState",
    "PauseRequested", "Phase", "PlanFailed", "PlanPurpose", "PlanRequested", "PlanSucceeded",
    "ReelMoved", "ReelUnsafe", "Reject", "Replanned", "Restored", "ResumeRequested",
    "StartPlanning", "StartRequested", "Step", "TakeOff", "TakeOffDone", "VehicleFailed", "Warn",
]
