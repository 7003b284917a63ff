"""The mission state machine: a pure function ``step(state, event) -> (state, effects)``.

No clock, no I/O, no event loop: the daemon feeds events in (commands, planning results,
vehicle progress, failsafe detections) and carries out the effects it gets back, in order.

Phases::

    idle -> loaded -> planned -> taking_off -> executing <-> paused -> landing -> landed
                                                  |            |
                                  (any airborne phase) -> aborting -> landed
                                  (any airborne phase) -> failsafe -> landing | executing
                                                              failsafe -> returning -> landing
                                  (any airborne phase) -> returning -> landing  (a landing
                                                          with the tether wrapped retraces)
                                  (any airborne phase) -> failed -> loaded | planned

Failsafe actions (``FailsafeAct``; the strongest in force wins, land > return > hold): hold
enters ``failsafe``; land enters ``landing``; return holds in ``failsafe`` while the
tether-aware return is planned (``PlanPurpose.RETURN``), then flies it in ``returning`` and
lands when it completes. A return that cannot be planned leaves the vehicle holding with a
warning; the daemon then carries out the fault's fallback action.

Landing with a wrapped tether (``MissionState.contacts`` > 0, kept current by the daemon with
``ContactsChanged``): a land command, the end of the mission (``on_complete: land``) and a
failsafe landing first retrace the flown path to a straight tether (``returning``, planning
``PlanPurpose.RETURN`` with ``landing_requested`` set), then land. If no retrace can be
planned, a failsafe landing lands at once; otherwise the vehicle holds (``paused``: reeling in
around a contact drags the UAV into the obstacle) until ``land {"emergency": true}``, ``resume``
or ``goto``. Landing at once: ``LandRequested(emergency=True)``, the
``emergency_land`` cause, causes that leave nothing to fly the retrace with (stale or stuck
sensors, the vehicle link, no tether) and the fallback of a return that could not be planned
(``FailsafeAct(retrace=False)``).

A new map (``MapReplaced``, the ``map`` verb; the daemon has checked the flight against it and
gives its ``MapVerdict``): a planning job under way is started again on it (same purpose and
target). On the ground a plan that no longer clears it is dropped (``planned`` -> ``loaded``).
In flight (taking off, executing, paused), ``REPLAN`` holds (``paused``) and plans the goals
still ahead from the current position and contact stack (``PlanPurpose.REPLAN``); the plan
found is flown at once if the update interrupted the flight (a ``Replanned`` effect says so),
held otherwise; none found holds with the reason. ``HOLD`` (the tether or the vehicle as they
are disagree with the map) holds and reports. Either blocks ``resume`` of the old plan until a
new plan is installed or a map the plan clears arrives. While returning, landing or aborting
the new map serves the next plan; the action under way goes on, with a warning.

The reel moved (``ReelMoved``: the ground robot drove the tether's origin; the daemon has
checked the flight from the new origin and gives a ``MapVerdict``): on the ground a plan that
no longer holds is dropped; in flight ``REPLAN`` holds and replans the goals ahead
(``PlanPurpose.REPLAN``, ``replan_cause`` "reel"; flown at once with a ``Replanned`` effect,
none found holds with ``ReelUnsafe``), ``HOLD`` (the tether would exceed its length, or a
straight tether would be cut) holds with ``ReelUnsafe`` and blocks ``resume`` until a check
from a later origin is ``CLEAR``. Verdicts that change nothing yield no effects (the daemon
checks several times a second while the reel moves).

A collision (``Fault.COLLISION``, action ``FAIL``) is terminal: ``failed``, nothing is
landed (the vehicle takes no command); ``start`` is refused until a mission is loaded or
planned again.

Every phase change comes with an ``Announce`` effect carrying its reason; an illegal event
yields the unchanged state and a single ``Reject`` effect whose text says why. Events that are
merely stale (the result of a planning job that was cancelled) yield no effects at all.

Failsafe causes (``Fault``) accumulate in ``MissionState.failsafe_causes``; ``resume``
out of ``failsafe`` is legal only once every cause has cleared, so a vehicle never continues on
its own after a fault: it holds (or lands, per the failsafe config) and continues on command.
"""

from __future__ import annotations

from dataclasses import replace

from missiond.daemon.events import (
    AIRBORNE,
    ON_GROUND,
    AbortRequested,
    Announce,
    CancelPlanning,
    ContactsChanged,
    Effect,
    Event,
    FailsafeAct,
    FailsafeCleared,
    FailsafeOverridden,
    FailsafeTriggered,
    FollowPlan,
    GotoRequested,
    Hold,
    Info,
    InstallPlan,
    Land,
    Landed,
    LandRequested,
    MapReplaced,
    MapVerdict,
    MissionComplete,
    MissionLoaded,
    MissionState,
    PauseRequested,
    Phase,
    PlanFailed,
    PlanPurpose,
    PlanRequested,
    PlanSucceeded,
    ReelMoved,
    ReelUnsafe,
    Reject,
    Replanned,
    Restored,
    ResumeRequested,
    StartPlanning,
    StartRequested,
    Step,
    TakeOff,
    TakeOffDone,
    VehicleFailed,
    Warn,
)
from missiond.daemon.failsafe import Action, Fault

_FLYING = frozenset({Phase.TAKING_OFF, Phase.EXECUTING, Phase.PAUSED})
# causes with which a landing does not retrace first: an emergency, or nothing to fly the
# retrace with (the executor holds on stale or stuck sensors; no link; no tether to unwind)
LAND_AT_ONCE = frozenset({Fault.EMERGENCY_LAND, Fault.STALE_SENSORS,
                          Fault.STUCK_SENSORS, Fault.VEHICLE_LINK_LOST,
                          Fault.NO_TETHER})


# -------------------------------------------------------------------------------- step


def step(state: MissionState, event: Event) -> Step:  # noqa: C901 - one table, read top-down
    """Apply one event. Pure: the same (state, event) always gives the same result."""
    p = state.phase
    match event:
        case MissionLoaded(name=name, reason=reason):
            if p not in ON_GROUND:
                return _reject(state, f"cannot load a mission while {p.value}; land first")
            cancel: tuple[Effect, ...] = (CancelPlanning(),) if state.planning else ()
            new = replace(state, has_mission=True, has_plan=False, planning=None,
                          failsafe_causes=frozenset(), plan_blocked="", replan_follows=False,
                          reel_unsafe=False)
            return _go(new, Phase.LOADED, f"{reason}: {name}", cancel)

        case PlanRequested(reason=reason):
            if p not in ON_GROUND:
                return _reject(state, f"cannot plan the mission while {p.value}; use goto")
            if not state.has_mission:
                return _reject(state, "no mission loaded; send load first")
            if state.planning is not None:
                return _reject(state, f"planning ({state.planning.value}) already running")
            new = replace(state, planning=PlanPurpose.MISSION)
            return new, (StartPlanning(PlanPurpose.MISSION), Info(f"planning started: {reason}"))

        case PlanSucceeded(purpose=purpose, detail=detail):
            if state.planning is not purpose:
                return state, ()  # a cancelled job finishing late
            new = replace(state, planning=None, plan_blocked="", replan_follows=False)
            if purpose is PlanPurpose.REPLAN:
                cause = state.replan_cause
                text = _join(_REPLAN_WHY.get(cause, "replanned"), detail)
                new = replace(new, reel_unsafe=False)
                installed = (InstallPlan(purpose), Replanned(cause, text))
                if state.replan_follows and p is Phase.PAUSED:
                    return _go(new, Phase.EXECUTING, text, (*installed, FollowPlan()))
                text += "; holding, resume flies it"
                return replace(new, reason=text), (*installed, Info(text))
            if purpose is PlanPurpose.MISSION:
                new = replace(new, has_plan=True, failsafe_causes=frozenset())
                return _go(new, Phase.PLANNED, _join("plan ready", detail), (InstallPlan(purpose),))
            if purpose is PlanPurpose.RETURN:
                if p is Phase.RETURNING:  # the retrace before a landing: fly it now
                    text = (_join("retrace plan ready", detail)
                            + "; retracing the flown path, then landing")
                    return new, (Info(text), InstallPlan(purpose), FollowPlan())
                return _go(new, Phase.RETURNING, _join("return plan ready", detail)
                           + "; retracing the flown path", (InstallPlan(purpose), FollowPlan()))
            # goto: installed and followed at once (the hold during replanning ends here)
            effects: tuple[Effect, ...] = (InstallPlan(purpose), FollowPlan())
            return _go(new, Phase.EXECUTING, _join("goto plan ready", detail), effects)

        case PlanFailed(purpose=purpose, detail=detail):
            if state.planning is not purpose:
                return state, ()
            new = replace(state, planning=None)
            if purpose is PlanPurpose.REPLAN and state.replan_cause == "reel":
                text = f"replanning after the reel moved failed, holding: {detail}"
                new = replace(new, replan_follows=False, reason=text, reel_unsafe=True,
                              plan_blocked=f"the plan no longer holds from the reel's new "
                              f"position and none was found ({detail})")
                return new, (Warn(text), ReelUnsafe(f"no plan from the reel's new position: "
                                                    f"{detail}"))
            if purpose is PlanPurpose.REPLAN:
                text = f"replanning after the map update failed, holding: {detail}"
                new = replace(new, replan_follows=False, reason=text, plan_blocked=(
                    f"the plan does not clear the new map and none was found ({detail})"))
                return new, (Warn(text),)
            if purpose is PlanPurpose.GOTO:
                return new, (Warn(f"goto planning failed, holding: {detail}"),)
            if purpose is PlanPurpose.RETURN:
                if state.landing_requested and p is Phase.FAILSAFE:  # a failsafe landing
                    text = f"no retrace plan ({detail}); landing with the tether wrapped"
                    return _go(new, Phase.LANDING, text, (Warn(text), Land()))
                if state.landing_requested:  # reeling in around a contact drags the UAV in
                    text = (f"no retrace plan ({detail}); holding with the tether wrapped "
                            "(land {\"emergency\": true} lands as it is)")
                    return _go(new, Phase.PAUSED, text, (Warn(text), Hold()))
                return new, (Warn(f"return planning failed, holding: {detail}"),)
            return new, (Warn(f"planning failed: {detail}"),)

        case StartRequested(reason=reason):
            if p is Phase.FAILED:
                return _reject(state, f"cannot start: the mission failed ({_causes(state)}); "
                               "load or plan a mission first")
            if p in AIRBORNE:
                return _reject(state, f"cannot start: already flying ({p.value})")
            if state.planning is not None:
                return _reject(state, "cannot start: planning still running")
            if not state.has_plan:
                what = "no plan; send plan first" if state.has_mission else "no mission loaded"
                return _reject(state, f"cannot start: {what}")
            return _go(state, Phase.TAKING_OFF, reason, (TakeOff(),))

        case TakeOffDone(reason=reason):
            if p is not Phase.TAKING_OFF:
                return state, ()
            return _go(state, Phase.EXECUTING, reason, (FollowPlan(),))

        case PauseRequested(reason=reason):
            if p is Phase.RETURNING:
                return _reject(state, "cannot pause while returning; abort or land "
                               "{\"emergency\": true} stop it at once")
            if p is Phase.PAUSED:
                return _reject(state, "already paused")
            if p is not Phase.EXECUTING:
                return _reject(state, f"cannot pause while {p.value}")
            return _go(state, Phase.PAUSED, reason, (Hold(),))

        case ResumeRequested(reason=reason):
            if state.plan_blocked and p in (Phase.FAILSAFE, Phase.PAUSED):
                return _reject(state, f"cannot resume: {state.plan_blocked}; goto, land or "
                               "send a map the plan clears")
            if p is Phase.FAILSAFE:
                if state.failsafe_causes:
                    active = _names(state.failsafe_causes)
                    return _reject(state, f"cannot resume: failsafe still active ({active})")
                return _go(state, Phase.EXECUTING, reason, (FollowPlan(),))
            if p is not Phase.PAUSED:
                return _reject(state, f"cannot resume while {p.value}")
            if state.planning is PlanPurpose.GOTO:
                return _reject(state, "cannot resume: replanning for goto; it continues when done")
            if state.planning is PlanPurpose.REPLAN:
                why = "the reel moved" if state.replan_cause == "reel" else "a map update"
                return _reject(state, f"cannot resume: replanning after {why}; "
                               + ("it continues when done" if state.replan_follows
                                  else "resume once it is done"))
            return _go(state, Phase.EXECUTING, reason, (FollowPlan(),))

        case GotoRequested(target_m=target, reason=reason):
            if p not in (Phase.EXECUTING, Phase.PAUSED):
                return _reject(state, f"cannot goto while {p.value}; needs executing or paused")
            if state.failsafe_causes:
                return _reject(state, "cannot goto: failsafe active")
            cancel = (CancelPlanning(),) if state.planning else ()
            new = replace(state, planning=PlanPurpose.GOTO, planning_target=target,
                          replan_follows=False)
            effects = (*cancel, Hold(), StartPlanning(PlanPurpose.GOTO, target))
            if p is Phase.PAUSED:
                return new, (*effects, Info(f"{reason}: replanning to {_fmt(target)}"))
            return _go(new, Phase.PAUSED, f"{reason}: replanning to {_fmt(target)}", effects)

        case MissionComplete(then_land=then_land, reason=reason):
            if p is Phase.RETURNING:
                return _go(state, Phase.LANDING, "return complete: above the reel; landing",
                           (Land(),))
            if p is not Phase.EXECUTING:
                return state, ()
            if then_land:
                if state.contacts > 0:
                    return _retrace_then_land(state, reason)
                return _go(state, Phase.LANDING, reason, (Land(),))
            return _go(state, Phase.PAUSED, f"{reason}; holding", (Hold(),))

        case LandRequested(reason=reason, emergency=emergency):
            if p in (Phase.LANDING, Phase.ABORTING):
                return _reject(state, f"already {p.value}")
            if p is Phase.FAILED:
                return _reject(state, f"cannot land: the mission failed ({_causes(state)}); "
                               "the vehicle takes no command")
            if p not in AIRBORNE:
                return _reject(state, f"cannot land while {p.value}: not flying")
            if emergency:
                reason = f"{reason} (emergency: at once)"
            elif state.contacts > 0 and not state.failsafe_causes & LAND_AT_ONCE:
                if p is Phase.RETURNING:  # the return under way ends in a landing
                    more = "" if state.landing_requested else "; it ends in a landing"
                    return replace(state, landing_requested=True), (
                        Info(f"{reason}: retracing to a straight tether first{more} "
                             "(land {\"emergency\": true} lands at once)"),)
                return _retrace_then_land(state, reason)
            cancel = (CancelPlanning(),) if state.planning else ()
            return _go(replace(state, planning=None), Phase.LANDING, reason, (*cancel, Land()))

        case AbortRequested(reason=reason):
            if p in AIRBORNE:
                if p is Phase.ABORTING:
                    return _reject(state, "already aborting")
                cancel = (CancelPlanning(),) if state.planning else ()
                new = replace(state, planning=None)
                return _go(new, Phase.ABORTING, reason, (*cancel, Hold(), Land()))
            if state.planning is not None:
                return replace(state, planning=None), (CancelPlanning(), Info("planning aborted"))
            return _reject(state, f"nothing to abort while {p.value}")

        case Landed(reason=reason):
            if p not in AIRBORNE:
                return state, ()
            # the causes belong to the flight: on the ground a condition still present is a
            # warning again, and re-triggers once airborne
            new = replace(state, planning=None, failsafe_causes=frozenset(),
                          landing_requested=False, plan_blocked="", replan_follows=False,
                          reel_unsafe=False)
            cancel = (CancelPlanning(),) if state.planning else ()
            return _go(new, Phase.LANDED, reason, cancel)

        case VehicleFailed(detail=detail):
            if p not in AIRBORNE:
                return state, (Warn(f"vehicle error on the ground: {detail}"),)
            causes = state.failsafe_causes | {Fault.VEHICLE_ERROR}
            new = replace(state, failsafe_causes=causes)
            return _go(new, Phase.FAILSAFE, f"vehicle error: {detail}; holding", (Hold(),))

        case FailsafeTriggered(cause=cause) if cause in state.failsafe_causes:
            return state, ()  # already recorded; a FailsafeAct escalates it

        case (FailsafeTriggered(cause=cause, action=action, detail=detail)
              | FailsafeAct(cause=cause, action=action, detail=detail)):
            text = _join(cause.cause_name, detail)
            if action is Action.WARN or p not in AIRBORNE:
                return state, (Warn(f"failsafe condition ({action.value}): {text}"),)
            causes = state.failsafe_causes | {cause}
            retrace = (action is Action.LAND and state.contacts > 0
                       and not causes & LAND_AT_ONCE
                       and not (isinstance(event, FailsafeAct) and not event.retrace))
            return _act(replace(state, failsafe_causes=causes), action, text, retrace=retrace)

        case FailsafeOverridden(cause=cause, detail=detail):
            if cause not in state.failsafe_causes:
                return state, ()
            new = replace(state, failsafe_causes=state.failsafe_causes - {cause})
            text = f"operator override: {_join(cause.cause_name, detail)}"
            if p is not Phase.FAILSAFE or new.failsafe_causes:
                more = (f"; still active: {_names(new.failsafe_causes)}"
                        if new.failsafe_causes else "")
                return new, (Info(f"{text}{more}"),)
            cancel = (CancelPlanning(),) if state.planning else ()
            new = replace(new, planning=None)
            return _go(new, Phase.EXECUTING, f"{text}; continuing", (*cancel, FollowPlan()))

        case FailsafeCleared(cause=cause, detail=detail):
            if cause not in state.failsafe_causes:
                return state, ()
            new = replace(state, failsafe_causes=state.failsafe_causes - {cause})
            more = "; resume on command" if p is Phase.FAILSAFE and not new.failsafe_causes else ""
            if p is Phase.RETURNING:
                more = "; the return continues"
            return new, (Info(f"failsafe cleared: {_join(cause.cause_name, detail)}{more}"),)

        case Restored(phase=was, has_mission=has_mission, has_plan=has_plan, reason=reason):
            if p is not Phase.IDLE:
                return _reject(state, "restore is only legal at start-up")
            base = replace(state, has_mission=has_mission, has_plan=has_plan and has_mission)
            if was is Phase.FAILED:
                base = replace(base, failsafe_causes=frozenset({Fault.COLLISION}))
                return _go(base, Phase.FAILED, f"{reason}; load or plan a mission to continue",
                           ())
            if was in AIRBORNE:
                return _go(base, Phase.PAUSED, f"{reason}; holding, resume on command", (Hold(),))
            if base.has_plan:
                return _go(base, Phase.PLANNED, reason, ())
            if base.has_mission:
                return _go(base, Phase.LOADED, reason, ())
            return base, ()

        case ContactsChanged(contacts=n):
            return replace(state, contacts=max(0, n)), ()

        case MapReplaced(verdict=verdict, detail=detail, reason=reason):
            return _map_replaced(replace(state, replan_cause="map"), verdict, detail, reason)

        case ReelMoved(verdict=verdict, detail=detail, reason=reason):
            return _reel_moved(state, verdict, detail, reason)

    raise TypeError(f"step: not a mission event: {event!r}")


def in_force(state: MissionState) -> Action | None:
    """The failsafe action the phase carries out (None: none), for strongest-wins."""
    p = state.phase
    if p in (Phase.LANDING, Phase.ABORTING):
        return Action.LAND
    if p is Phase.RETURNING or (p is Phase.FAILSAFE and state.planning is PlanPurpose.RETURN):
        return Action.RETURN
    if p is Phase.FAILSAFE:
        return Action.HOLD
    return None


def _act(state: MissionState, action: Action, text: str, *,
         retrace: bool = False) -> Step:
    """Carry out a failsafe action (airborne, causes already updated), strongest wins.
    ``retrace``: a land that first retraces the wrapped tether (ranks as a return)."""
    p = state.phase
    current = in_force(state)
    rank = (Action.RETURN if retrace else action).rank
    if current is not None and rank <= current.rank:
        what = "landing" if current is Action.LAND else f"{current.value} in force"
        if p is Phase.ABORTING:
            what = "aborting"
        if retrace and current is Action.RETURN:
            what = "the return under way ends in a landing"
            state = replace(state, landing_requested=True)
        return state, (Warn(f"failsafe condition while {p.value}: {text} ({what})"),)
    cancel: tuple[Effect, ...] = (CancelPlanning(),) if state.planning else ()
    new = replace(state, planning=None)
    if action is Action.FAIL:
        return _go(new, Phase.FAILED, f"failsafe {text}; the mission failed: the vehicle takes "
                   "no command (no landing attempted); load or plan a mission to continue",
                   (*cancel, Hold()))
    if action is Action.LAND and not retrace:
        return _go(new, Phase.LANDING, f"failsafe {text}; landing", (*cancel, Land()))
    if action is Action.RETURN or retrace:
        new = replace(new, planning=PlanPurpose.RETURN, landing_requested=retrace)
        effects = (*cancel, Hold(), StartPlanning(PlanPurpose.RETURN))
        reason = (f"failsafe {text}; holding, planning the retrace to a straight tether "
                  f"({_contacts(state)}) before landing" if retrace
                  else f"failsafe {text}; holding, planning the tether-aware return")
        if p is Phase.FAILSAFE:
            return replace(new, reason=reason), (*effects, Info(reason))
        return _go(new, Phase.FAILSAFE, reason, effects)
    return _go(new, Phase.FAILSAFE, f"failsafe {text}; holding", (*cancel, Hold()))


def _map_replaced(state: MissionState, verdict: MapVerdict, detail: str, reason: str) -> Step:
    """A new map (module docstring): replan what planned on the old one, drop a ground plan
    it breaks, hold or replan in flight."""
    p = state.phase
    text = _join(reason, detail)
    flying = p in _FLYING
    if verdict is MapVerdict.HOLD and flying:
        cancel: tuple[Effect, ...] = (CancelPlanning(),) if state.planning else ()
        text += "; holding (goto, land, or a map the tether agrees with)"
        new = replace(state, planning=None, replan_follows=False, plan_blocked=detail)
        effects = (*cancel, Hold(), Warn(text))
        if p is Phase.PAUSED:
            return replace(new, reason=text), effects
        return _go(new, Phase.PAUSED, text, effects)
    if state.planning is not None:  # it plans on the old map: again on the new one
        purpose = state.planning
        target = state.planning_target if purpose is PlanPurpose.GOTO else None
        return state, (CancelPlanning(), StartPlanning(purpose, target),
                       Info(f"{text}; planning ({purpose.value}) again on the new map"))
    if p in ON_GROUND:
        if verdict is not MapVerdict.CLEAR and state.has_plan:
            new = replace(state, has_plan=False)
            text = f"{reason}: the plan no longer clears the new map ({detail}); plan again"
            if p is Phase.PLANNED:
                return _go(new, Phase.LOADED, text, ())
            return new, (Warn(text),)
        return state, (Info(text),)
    if not flying:  # returning, landing, aborting, failsafe: the action under way goes on
        blocked = detail if verdict is not MapVerdict.CLEAR else ""
        new = replace(state, plan_blocked=blocked)
        if verdict is MapVerdict.CLEAR:
            return new, (Info(text),)
        return new, (Warn(f"{text}; while {p.value} the action under way goes on, the new "
                          "map serves the next plan"),)
    if verdict is MapVerdict.REPLAN:
        text += "; holding, replanning the goals ahead from here"
        new = replace(state, planning=PlanPurpose.REPLAN, plan_blocked="",
                      replan_follows=p is not Phase.PAUSED)
        effects = (Hold(), StartPlanning(PlanPurpose.REPLAN))
        if p is Phase.PAUSED:
            return replace(new, reason=text), (*effects, Info(text))
        return _go(new, Phase.PAUSED, text, effects)
    return replace(state, plan_blocked=""), (Info(text),)


_REPLAN_WHY = {"map": "replanned after the map update", "reel": "replanned after the reel moved"}


def _reel_moved(state: MissionState, verdict: MapVerdict, detail: str, reason: str) -> Step:
    """The reel moved (module docstring): on the ground a plan that no longer holds from the
    new origin is dropped; in flight ``REPLAN`` holds and replans the goals ahead from the
    current position and contact stack (flown at once when it interrupted the flight),
    ``HOLD`` holds and reports ``reel_motion_unsafe``; a ``CLEAR`` lifts a hold the reel
    caused (``resume`` flies on). Checks come several times a second while the reel moves:
    a verdict that changes nothing says nothing. While planning, or returning, landing,
    aborting or in failsafe the action under way goes on (the next plan starts from the new
    origin)."""
    p = state.phase
    text = _join(reason, detail)
    if state.planning is not None:
        return state, ()
    if p in ON_GROUND:
        if verdict is not MapVerdict.CLEAR and state.has_plan:
            new = replace(state, has_plan=False)
            text = (f"{reason}: the plan no longer holds from the reel's new position "
                    f"({detail}); plan again")
            if p is Phase.PLANNED:
                return _go(new, Phase.LOADED, text, ())
            return new, (Warn(text),)
        return state, ()
    if p not in _FLYING:
        return state, ()
    if verdict is MapVerdict.CLEAR:
        if state.reel_unsafe:
            text = f"{text}; the tether is safe again, resume flies on"
            return replace(state, reel_unsafe=False, plan_blocked="", reason=text), (Info(text),)
        return state, ()
    if verdict is MapVerdict.HOLD:
        if state.reel_unsafe and p is Phase.PAUSED:
            return replace(state, plan_blocked=detail), ()
        text += "; holding (goto, land, or drive the reel back)"
        new = replace(state, replan_follows=False, plan_blocked=detail, reel_unsafe=True)
        effects: tuple[Effect, ...] = (Hold(), Warn(text), ReelUnsafe(detail))
        if p is Phase.PAUSED:
            return replace(new, reason=text), effects
        return _go(new, Phase.PAUSED, text, effects)
    text += "; holding, replanning the goals ahead from here"
    new = replace(state, planning=PlanPurpose.REPLAN, plan_blocked="", replan_cause="reel",
                  replan_follows=p is not Phase.PAUSED or state.reel_unsafe)
    effects = (Hold(), StartPlanning(PlanPurpose.REPLAN))
    if p is Phase.PAUSED:
        return replace(new, reason=text), (*effects, Info(text))
    return _go(new, Phase.PAUSED, text, effects)


def _retrace_then_land(state: MissionState, reason: str) -> Step:
    """A landing with the tether wrapped: hold and plan the retrace to a straight tether
    (``returning``); the landing follows at its end, or at once if none can be planned."""
    cancel: tuple[Effect, ...] = (CancelPlanning(),) if state.planning else ()
    new = replace(state, planning=PlanPurpose.RETURN, landing_requested=True)
    text = (f"{reason}; the tether is wrapped ({_contacts(state)}): retracing to a straight "
            "tether first, then landing")
    return _go(new, Phase.RETURNING, text, (*cancel, Hold(), StartPlanning(PlanPurpose.RETURN)))


def _contacts(state: MissionState) -> str:
    n = state.contacts
    return f"{n} contact{'s' if n != 1 else ''}"


def _causes(state: MissionState) -> str:
    return _names(state.failsafe_causes) or "no cause recorded"


def _names(causes: frozenset[Fault]) -> str:
    """The causes' names, sorted, comma-separated (as telemetry's ``failsafe`` lists them)."""
    return ", ".join(sorted(c.cause_name for c in causes))


def _go(state: MissionState, to: Phase, reason: str, effects: tuple[Effect, ...]) -> Step:
    new = replace(state, phase=to, reason=reason)
    if to not in (Phase.RETURNING, Phase.FAILSAFE):  # the landing waited for is over
        new = replace(new, landing_requested=False)
    return new, (Announce(state.phase, to, reason), *effects)


def _reject(state: MissionState, reason: str) -> Step:
    return state, (Reject(reason),)


def _join(head: str, detail: str) -> str:
    return f"{head}: {detail}" if detail else head


def _fmt(p: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


__all__ = ["LAND_AT_ONCE", "in_force", "step"]
