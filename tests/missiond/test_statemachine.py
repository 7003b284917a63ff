"""Step tables for the mission state machine: pure, no event loop, no daemon."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missiond.daemon import events as evt
from missiond.daemon import statemachine as sm
from missiond.daemon.events import MissionState, Phase, PlanPurpose
from missiond.daemon.failsafe import Action as FA
from missiond.daemon.failsafe import Fault as FC

GROUND_LOST = FC.GROUND_ROBOT_LINK_LOST  # the cause ground_link_lost

IDLE = MissionState()
LOADED = MissionState(Phase.LOADED, has_mission=True)
PLANNED = MissionState(Phase.PLANNED, has_mission=True, has_plan=True)
TAKING_OFF = replace(PLANNED, phase=Phase.TAKING_OFF)
EXECUTING = replace(PLANNED, phase=Phase.EXECUTING)
PAUSED = replace(PLANNED, phase=Phase.PAUSED)
LANDING = replace(PLANNED, phase=Phase.LANDING)
LANDED = replace(PLANNED, phase=Phase.LANDED)
ABORTING = replace(PLANNED, phase=Phase.ABORTING)
FAILSAFE = replace(PLANNED, phase=Phase.FAILSAFE, failsafe_causes=frozenset({FC.STALE_SENSORS}))
REPLANNING = replace(PAUSED, planning=PlanPurpose.GOTO)
TARGET = (1.0, 2.0, 3.0)


def kinds(effects: tuple[evt.Effect, ...]) -> list[type]:
    return [type(e) for e in effects]


# (state, event, expected phase, expected effect types after the Announce)
LEGAL = [
    (IDLE, evt.MissionLoaded("studio"), Phase.LOADED, []),
    (PLANNED, evt.MissionLoaded("other"), Phase.LOADED, []),
    (LANDED, evt.MissionLoaded("other"), Phase.LOADED, []),
    (PLANNED, evt.StartRequested(), Phase.TAKING_OFF, [evt.TakeOff]),
    (LANDED, evt.StartRequested(), Phase.TAKING_OFF, [evt.TakeOff]),
    (TAKING_OFF, evt.TakeOffDone(), Phase.EXECUTING, [evt.FollowPlan]),
    (EXECUTING, evt.PauseRequested(), Phase.PAUSED, [evt.Hold]),
    (PAUSED, evt.ResumeRequested(), Phase.EXECUTING, [evt.FollowPlan]),
    (EXECUTING, evt.GotoRequested(TARGET), Phase.PAUSED, [evt.Hold, evt.StartPlanning]),
    (EXECUTING, evt.MissionComplete(then_land=True), Phase.LANDING, [evt.Land]),
    (EXECUTING, evt.MissionComplete(then_land=False), Phase.PAUSED, [evt.Hold]),
    (EXECUTING, evt.LandRequested(), Phase.LANDING, [evt.Land]),
    (PAUSED, evt.LandRequested(), Phase.LANDING, [evt.Land]),
    (TAKING_OFF, evt.LandRequested(), Phase.LANDING, [evt.Land]),
    (FAILSAFE, evt.LandRequested(), Phase.LANDING, [evt.Land]),
    (LANDING, evt.Landed(), Phase.LANDED, []),
    (ABORTING, evt.Landed(), Phase.LANDED, []),
    (FAILSAFE, evt.Landed(), Phase.LANDED, []),
    (EXECUTING, evt.AbortRequested(), Phase.ABORTING, [evt.Hold, evt.Land]),
    (PAUSED, evt.AbortRequested(), Phase.ABORTING, [evt.Hold, evt.Land]),
    (LANDING, evt.AbortRequested(), Phase.ABORTING, [evt.Hold, evt.Land]),
    (EXECUTING, evt.FailsafeTriggered(FC.STALE_SENSORS, FA.HOLD), Phase.FAILSAFE, [evt.Hold]),
    (PAUSED, evt.FailsafeTriggered(GROUND_LOST, FA.HOLD), Phase.FAILSAFE, [evt.Hold]),
    (EXECUTING, evt.FailsafeTriggered(FC.TETHER_OVER_LENGTH, FA.LAND), Phase.LANDING, [evt.Land]),
    (TAKING_OFF, evt.VehicleFailed("timeout"), Phase.FAILSAFE, [evt.Hold]),
    (REPLANNING, evt.PlanSucceeded(PlanPurpose.GOTO), Phase.EXECUTING,
     [evt.InstallPlan, evt.FollowPlan]),
    (replace(LOADED, planning=PlanPurpose.MISSION), evt.PlanSucceeded(PlanPurpose.MISSION),
     Phase.PLANNED, [evt.InstallPlan]),
    (IDLE, evt.Restored(Phase.EXECUTING, True, True), Phase.PAUSED, [evt.Hold]),
    (IDLE, evt.Restored(Phase.PLANNED, True, True), Phase.PLANNED, []),
    (IDLE, evt.Restored(Phase.LOADED, True, False), Phase.LOADED, []),
]


@pytest.mark.parametrize(("state", "event", "phase", "effects"), LEGAL)
def test_legal_transition_announces_itself_then_carries_out_its_effects(
    state: MissionState, event: evt.Event, phase: Phase, effects: list[type]
) -> None:
    new, out = sm.step(state, event)
    assert new.phase is phase
    assert isinstance(out[0], evt.Announce)
    assert (out[0].from_phase, out[0].to_phase) == (state.phase, phase)
    assert out[0].reason and new.reason == out[0].reason
    assert kinds(out[1:]) == effects


# (state, event, words the rejection must contain)
ILLEGAL = [
    (IDLE, evt.PlanRequested(), "no mission"),
    (IDLE, evt.StartRequested(), "no mission"),
    (LOADED, evt.StartRequested(), "no plan"),
    (EXECUTING, evt.StartRequested(), "already flying"),
    (PAUSED, evt.StartRequested(), "already flying"),
    (EXECUTING, evt.MissionLoaded("x"), "land first"),
    (EXECUTING, evt.PlanRequested(), "use goto"),
    (PAUSED, evt.PauseRequested(), "already paused"),
    (PLANNED, evt.PauseRequested(), "cannot pause"),
    (EXECUTING, evt.ResumeRequested(), "cannot resume"),
    (FAILSAFE, evt.ResumeRequested(), "stale_sensors"),
    (REPLANNING, evt.ResumeRequested(), "replanning"),
    (PLANNED, evt.GotoRequested(TARGET), "cannot goto"),
    (LANDED, evt.GotoRequested(TARGET), "cannot goto"),
    (PLANNED, evt.LandRequested(), "not flying"),
    (LANDING, evt.LandRequested(), "already landing"),
    (ABORTING, evt.AbortRequested(), "already aborting"),
    (IDLE, evt.AbortRequested(), "nothing to abort"),
    (replace(LOADED, planning=PlanPurpose.MISSION), evt.PlanRequested(), "already running"),
    (replace(LOADED, planning=PlanPurpose.MISSION, has_plan=True), evt.StartRequested(),
     "planning still running"),
    (PLANNED, evt.Restored(Phase.PLANNED, True, True), "start-up"),
]


@pytest.mark.parametrize(("state", "event", "words"), ILLEGAL)
def test_illegal_event_leaves_state_unchanged_and_says_why(
    state: MissionState, event: evt.Event, words: str
) -> None:
    new, out = sm.step(state, event)
    assert new == state
    assert len(out) == 1 and isinstance(out[0], evt.Reject)
    assert words in out[0].reason


def test_plan_request_starts_a_planning_job_without_changing_phase() -> None:
    new, out = sm.step(LOADED, evt.PlanRequested())
    assert new.phase is Phase.LOADED and new.planning is PlanPurpose.MISSION
    assert evt.StartPlanning(PlanPurpose.MISSION) in out


def test_failed_mission_plan_warns_and_stays_loaded() -> None:
    s = replace(LOADED, planning=PlanPurpose.MISSION)
    new, out = sm.step(s, evt.PlanFailed(PlanPurpose.MISSION, "goal in obstacle"))
    assert new.phase is Phase.LOADED and new.planning is None and not new.has_plan
    assert kinds(out) == [evt.Warn] and "goal in obstacle" in out[0].text  # type: ignore[union-attr]


def test_failed_goto_plan_keeps_holding() -> None:
    new, out = sm.step(REPLANNING, evt.PlanFailed(PlanPurpose.GOTO, "unreachable"))
    assert new.phase is Phase.PAUSED and new.planning is None
    assert kinds(out) == [evt.Warn]


def test_result_of_a_cancelled_planning_job_is_ignored() -> None:
    assert sm.step(PLANNED, evt.PlanSucceeded(PlanPurpose.GOTO)) == (PLANNED, ())
    assert sm.step(LANDING, evt.PlanFailed(PlanPurpose.GOTO, "x")) == (LANDING, ())


def test_goto_while_paused_replans_without_a_second_transition() -> None:
    new, out = sm.step(PAUSED, evt.GotoRequested(TARGET))
    assert new.phase is Phase.PAUSED and new.planning is PlanPurpose.GOTO
    assert evt.StartPlanning(PlanPurpose.GOTO, TARGET) in out
    assert not any(isinstance(e, evt.Announce) for e in out)


def test_second_goto_cancels_the_first_replanning() -> None:
    new, out = sm.step(REPLANNING, evt.GotoRequested((4.0, 5.0, 6.0)))
    assert kinds(out)[:3] == [evt.CancelPlanning, evt.Hold, evt.StartPlanning]
    assert new.planning is PlanPurpose.GOTO


def test_landing_cancels_replanning() -> None:
    new, out = sm.step(REPLANNING, evt.LandRequested())
    assert new.phase is Phase.LANDING and new.planning is None
    assert evt.CancelPlanning() in out


def test_failsafe_holds_until_cleared_then_resumes_only_on_command() -> None:
    s, _ = sm.step(EXECUTING, evt.FailsafeTriggered(GROUND_LOST, FA.HOLD, "token gone"))
    assert s.phase is Phase.FAILSAFE
    s, out = sm.step(s, evt.FailsafeCleared(GROUND_LOST))
    assert s.phase is Phase.FAILSAFE and not s.failsafe_causes
    assert isinstance(out[0], evt.Info) and "resume on command" in out[0].text
    s, out = sm.step(s, evt.ResumeRequested())
    assert s.phase is Phase.EXECUTING and evt.FollowPlan() in out


def test_repeated_failsafe_detection_is_reported_once() -> None:
    trig = evt.FailsafeTriggered(FC.STALE_SENSORS, FA.HOLD)
    assert sm.step(FAILSAFE, trig) == (FAILSAFE, ())


def test_failsafe_on_the_ground_or_with_warn_action_only_warns() -> None:
    for state, action in ((PLANNED, FA.HOLD), (EXECUTING, FA.WARN)):
        new, out = sm.step(state, evt.FailsafeTriggered(GROUND_LOST, action))
        assert new.phase is state.phase
        assert kinds(out) == [evt.Warn]


def test_failsafe_while_landing_keeps_landing() -> None:
    new, out = sm.step(LANDING, evt.FailsafeTriggered(FC.STALE_SENSORS, FA.HOLD))
    assert new.phase is Phase.LANDING and kinds(out) == [evt.Warn]


def test_loading_a_new_mission_drops_the_old_plan() -> None:
    new, _ = sm.step(PLANNED, evt.MissionLoaded("b"))
    assert new.has_mission and not new.has_plan


def test_a_full_mission_runs_idle_to_landed() -> None:
    s = IDLE
    seq: list[evt.Event] = [
        evt.MissionLoaded("studio"), evt.PlanRequested(), evt.PlanSucceeded(PlanPurpose.MISSION),
        evt.StartRequested(), evt.TakeOffDone(), evt.PauseRequested(), evt.ResumeRequested(),
        evt.GotoRequested(TARGET), evt.PlanSucceeded(PlanPurpose.GOTO), evt.MissionComplete(),
        evt.Landed(),
    ]
    phases = []
    for ev in seq:
        s, out = sm.step(s, ev)
        assert not any(isinstance(e, evt.Reject) for e in out), (ev, out)
        phases.append(s.phase.value)
    assert phases == [
        "loaded", "loaded", "planned", "taking_off", "executing", "paused", "executing",
        "paused", "executing", "landing", "landed",
    ]


def test_step_rejects_things_that_are_not_events() -> None:
    with pytest.raises(TypeError, match="not a mission event"):
        sm.step(IDLE, "start")  # type: ignore[arg-type]


EVENTS = st.sampled_from([
    evt.MissionLoaded("m"), evt.PlanRequested(), evt.PlanSucceeded(PlanPurpose.MISSION),
    evt.PlanSucceeded(PlanPurpose.GOTO), evt.PlanFailed(PlanPurpose.MISSION, "x"),
    evt.PlanFailed(PlanPurpose.GOTO, "x"), evt.StartRequested(), evt.TakeOffDone(),
    evt.PauseRequested(), evt.ResumeRequested(), evt.GotoRequested(TARGET), evt.MissionComplete(),
    evt.MissionComplete(then_land=False), evt.LandRequested(), evt.AbortRequested(), evt.Landed(),
    evt.VehicleFailed("x"), evt.FailsafeTriggered(FC.STALE_SENSORS, FA.HOLD),
    evt.FailsafeTriggered(FC.VEHICLE_LINK_LOST, FA.LAND), evt.FailsafeCleared(FC.STALE_SENSORS),
    evt.FailsafeCleared(FC.VEHICLE_LINK_LOST),
])

# every phase change the machine may make; anything else is a bug
ALLOWED = {
    ("idle", "loaded"), ("loaded", "loaded"), ("planned", "loaded"), ("landed", "loaded"),
    ("loaded", "planned"), ("planned", "planned"), ("landed", "planned"),
    ("planned", "taking_off"), ("landed", "taking_off"),
    ("taking_off", "executing"), ("executing", "paused"), ("paused", "executing"),
    ("paused", "paused"), ("failsafe", "executing"), ("executing", "landing"),
    ("paused", "landing"), ("taking_off", "landing"), ("failsafe", "landing"),
    ("landing", "landed"), ("aborting", "landed"), ("failsafe", "landed"),
    ("taking_off", "landed"), ("executing", "landed"), ("paused", "landed"),
    ("taking_off", "aborting"), ("executing", "aborting"), ("paused", "aborting"),
    ("landing", "aborting"), ("failsafe", "aborting"),
    ("taking_off", "failsafe"), ("executing", "failsafe"), ("paused", "failsafe"),
    ("landing", "failsafe"), ("aborting", "failsafe"), ("failsafe", "failsafe"),
}


def walk(events: list[evt.Event], allowed: set[tuple[str, str]]) -> Iterator[
    tuple[MissionState, MissionState, tuple[evt.Effect, ...]]
]:
    """Step from IDLE through ``events``, checking each step: a phase change is announced
    once, every announced transition is in ``allowed``, a rejection changes nothing, and
    executing has a plan. Yields (before, after, effects) for further checks."""
    s = IDLE
    for ev in events:
        new, out = sm.step(s, ev)
        announces = [e for e in out if isinstance(e, evt.Announce)]
        if new.phase is not s.phase:
            assert len(announces) == 1
        for a in announces:
            assert (a.from_phase.value, a.to_phase.value) in allowed
        if any(isinstance(e, evt.Reject) for e in out):
            assert new == s and len(out) == 1
        if new.phase in (Phase.EXECUTING,):
            assert new.has_plan
        yield s, new, out
        s = new


@settings(max_examples=300, deadline=None)
@given(st.lists(EVENTS, max_size=40))
def test_any_event_sequence_makes_only_allowed_transitions_each_announced(
    events: list[evt.Event],
) -> None:
    for _ in walk(events, ALLOWED):  # the checks are walk's
        pass


# ------------------------------------------------------------------ failsafe actions, return

RETURN_PLANNING = replace(FAILSAFE, planning=PlanPurpose.RETURN)
RETURNING = replace(PLANNED, phase=Phase.RETURNING,
                    failsafe_causes=frozenset({GROUND_LOST}))

# (state, event, expected phase, expected planning, expected effect types in order)
ACTIONS = [
    (EXECUTING, evt.FailsafeAct(FC.LOW_BATTERY, FA.RETURN), Phase.FAILSAFE, PlanPurpose.RETURN,
     [evt.Announce, evt.Hold, evt.StartPlanning]),
    (FAILSAFE, evt.FailsafeAct(FC.STALE_SENSORS, FA.RETURN), Phase.FAILSAFE, PlanPurpose.RETURN,
     [evt.Hold, evt.StartPlanning, evt.Info]),
    (REPLANNING, evt.FailsafeAct(GROUND_LOST, FA.RETURN), Phase.FAILSAFE,
     PlanPurpose.RETURN, [evt.Announce, evt.CancelPlanning, evt.Hold, evt.StartPlanning]),
    (FAILSAFE, evt.FailsafeAct(FC.STALE_SENSORS, FA.LAND), Phase.LANDING, None,
     [evt.Announce, evt.Land]),
    (RETURN_PLANNING, evt.FailsafeAct(FC.EMERGENCY_LAND, FA.LAND), Phase.LANDING, None,
     [evt.Announce, evt.CancelPlanning, evt.Land]),
    (RETURNING, evt.FailsafeAct(FC.NO_TETHER, FA.LAND), Phase.LANDING, None,
     [evt.Announce, evt.Land]),
    # weaker than what is in force: noted, nothing changes
    (RETURNING, evt.FailsafeAct(FC.CONTACT_SLIP, FA.HOLD), Phase.RETURNING, None, [evt.Warn]),
    (RETURNING, evt.FailsafeTriggered(FC.STALE_SENSORS, FA.HOLD), Phase.RETURNING, None,
     [evt.Warn]),
    (RETURN_PLANNING, evt.FailsafeAct(FC.LOW_BATTERY, FA.RETURN), Phase.FAILSAFE,
     PlanPurpose.RETURN, [evt.Warn]),
    (LANDING, evt.FailsafeAct(FC.LOW_BATTERY, FA.RETURN), Phase.LANDING, None, [evt.Warn]),
    (PLANNED, evt.FailsafeAct(FC.LOW_BATTERY, FA.RETURN), Phase.PLANNED, None, [evt.Warn]),
    # the return plan: flown in returning, landing at its end
    (RETURN_PLANNING, evt.PlanSucceeded(PlanPurpose.RETURN), Phase.RETURNING, None,
     [evt.Announce, evt.InstallPlan, evt.FollowPlan]),
    (RETURN_PLANNING, evt.PlanFailed(PlanPurpose.RETURN, "contact slip"), Phase.FAILSAFE, None,
     [evt.Warn]),
    (RETURNING, evt.MissionComplete(then_land=False), Phase.LANDING, None,
     [evt.Announce, evt.Land]),
    (RETURNING, evt.LandRequested(), Phase.LANDING, None, [evt.Announce, evt.Land]),
    (RETURNING, evt.Landed(), Phase.LANDED, None, [evt.Announce]),
    (RETURNING, evt.FailsafeCleared(GROUND_LOST), Phase.RETURNING, None, [evt.Info]),
    # operator override: suppressing the last cause continues the mission at once
    (FAILSAFE, evt.FailsafeOverridden(FC.STALE_SENSORS), Phase.EXECUTING, None,
     [evt.Announce, evt.FollowPlan]),
    (RETURN_PLANNING, evt.FailsafeOverridden(FC.STALE_SENSORS), Phase.EXECUTING, None,
     [evt.Announce, evt.CancelPlanning, evt.FollowPlan]),
    (replace(FAILSAFE, failsafe_causes=frozenset({FC.STALE_SENSORS, FC.LOW_BATTERY})),
     evt.FailsafeOverridden(FC.STALE_SENSORS), Phase.FAILSAFE, None, [evt.Info]),
    (RETURNING, evt.FailsafeOverridden(GROUND_LOST), Phase.RETURNING, None, [evt.Info]),
    (FAILSAFE, evt.FailsafeOverridden(FC.LOW_BATTERY), Phase.FAILSAFE, None, []),
]


@pytest.mark.parametrize(("state", "event", "phase", "planning", "effects"), ACTIONS)
def test_failsafe_actions_take_the_strongest_and_a_return_ends_in_a_landing(
    state: MissionState, event: evt.Event, phase: Phase, planning: PlanPurpose | None,
    effects: list[type],
) -> None:
    new, out = sm.step(state, event)
    assert new.phase is phase and new.planning is planning
    assert kinds(out) == effects
    if isinstance(event, evt.FailsafeAct) and state.phase in evt.AIRBORNE:
        assert event.cause in new.failsafe_causes


@pytest.mark.parametrize(("event", "words"), [
    (evt.PauseRequested(), "cannot pause while returning"),
    (evt.ResumeRequested(), "cannot resume while returning"),
    (evt.GotoRequested(TARGET), "cannot goto while returning"),
    (evt.StartRequested(), "already flying"),
])
def test_commands_that_would_leave_the_return_are_refused(event: evt.Event, words: str) -> None:
    new, out = sm.step(RETURNING, event)
    assert new == RETURNING and kinds(out) == [evt.Reject]
    assert words in out[0].reason  # type: ignore[union-attr]


def test_landing_clears_the_causes_of_the_flight() -> None:
    new, _ = sm.step(FAILSAFE, evt.Landed())
    assert new.phase is Phase.LANDED and not new.failsafe_causes


RETURN_EVENTS = st.sampled_from([
    evt.FailsafeAct(FC.LOW_BATTERY, FA.RETURN), evt.FailsafeAct(FC.STALE_SENSORS, FA.LAND),
    evt.FailsafeAct(FC.CONTACT_SLIP, FA.HOLD), evt.PlanSucceeded(PlanPurpose.RETURN),
    evt.PlanFailed(PlanPurpose.RETURN, "x"), evt.FailsafeOverridden(FC.LOW_BATTERY),
    evt.FailsafeCleared(FC.LOW_BATTERY), evt.FailsafeTriggered(GROUND_LOST, FA.RETURN),
])
RETURN_ALLOWED = ALLOWED | {
    ("failsafe", "returning"), ("returning", "landing"), ("returning", "landed"),
    ("returning", "aborting"), ("returning", "failsafe"),
}


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(EVENTS, RETURN_EVENTS), max_size=40))
def test_event_sequences_with_returns_make_only_allowed_transitions(
    events: list[evt.Event],
) -> None:
    # the checks of every step (walk), and the return's own
    for s, new, out in walk(events, RETURN_ALLOWED):
        if new.phase is Phase.RETURNING:
            assert s.phase in (Phase.FAILSAFE, Phase.RETURNING)
        if evt.StartPlanning(PlanPurpose.RETURN) in out:
            assert new.phase is Phase.FAILSAFE and new.planning is PlanPurpose.RETURN


# ------------------------------------------------- landing with a wrapped tether, collision

WRAPPED = replace(EXECUTING, contacts=1)
WRAPPED_PAUSED = replace(PAUSED, contacts=2)
RETRACING = replace(PLANNED, phase=Phase.RETURNING, contacts=1, planning=PlanPurpose.RETURN,
                    landing_requested=True)
FAILED = replace(PLANNED, phase=Phase.FAILED, failsafe_causes=frozenset({FC.COLLISION}))
COLLIDED = evt.FailsafeAct(FC.COLLISION, FA.FAIL, "collision at t=1.00 s: the UAV left the map")

# (state, event, expected phase, expected planning, expected landing_requested, effect types)
WRAPPED_LANDINGS = [
    # a land command, the mission's end and a failsafe land first retrace the tether
    (WRAPPED, evt.LandRequested(), Phase.RETURNING, PlanPurpose.RETURN, True,
     [evt.Announce, evt.Hold, evt.StartPlanning]),
    (WRAPPED_PAUSED, evt.LandRequested(), Phase.RETURNING, PlanPurpose.RETURN, True,
     [evt.Announce, evt.Hold, evt.StartPlanning]),
    (replace(REPLANNING, contacts=1), evt.LandRequested(), Phase.RETURNING, PlanPurpose.RETURN,
     True, [evt.Announce, evt.CancelPlanning, evt.Hold, evt.StartPlanning]),
    (WRAPPED, evt.MissionComplete(then_land=True), Phase.RETURNING, PlanPurpose.RETURN, True,
     [evt.Announce, evt.Hold, evt.StartPlanning]),
    (WRAPPED, evt.FailsafeAct(GROUND_LOST, FA.LAND), Phase.FAILSAFE, PlanPurpose.RETURN,
     True, [evt.Announce, evt.Hold, evt.StartPlanning]),
    (replace(FAILSAFE, contacts=1, failsafe_causes=frozenset({FC.CONTACT_SLIP})),
     evt.FailsafeAct(FC.LOW_BATTERY, FA.LAND), Phase.FAILSAFE, PlanPurpose.RETURN, True,
     [evt.Hold, evt.StartPlanning, evt.Info]),
    # the retrace's plan: flown at once, still returning; its end lands
    (RETRACING, evt.PlanSucceeded(PlanPurpose.RETURN, "9 waypoints"), Phase.RETURNING, None, True,
     [evt.Info, evt.InstallPlan, evt.FollowPlan]),
    (replace(RETRACING, planning=None), evt.MissionComplete(), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    # no retrace plan: hold (reeling in around the contact would drag the UAV into it) ...
    (RETRACING, evt.PlanFailed(PlanPurpose.RETURN, "INVALID_START: contact slip"),
     Phase.PAUSED, None, False, [evt.Announce, evt.Warn, evt.Hold]),
    # ... unless a failsafe asked for the landing: it lands as it is
    (replace(RETRACING, phase=Phase.FAILSAFE, failsafe_causes=frozenset({GROUND_LOST})),
     evt.PlanFailed(PlanPurpose.RETURN, "UNREACHABLE: no clear descent"), Phase.LANDING, None,
     False, [evt.Announce, evt.Warn, evt.Land]),
    # a land while the return is under way: it ends in a landing anyway
    (replace(RETURNING, contacts=1), evt.LandRequested(), Phase.RETURNING, None, True, [evt.Info]),
    (replace(RETRACING, planning=None), evt.LandRequested(), Phase.RETURNING, None, True,
     [evt.Info]),
    # a land requested during a failsafe return: the return ends in a landing
    (replace(RETURN_PLANNING, contacts=1, failsafe_causes=frozenset({GROUND_LOST})),
     evt.FailsafeAct(FC.LOW_BATTERY, FA.LAND), Phase.FAILSAFE, PlanPurpose.RETURN, True,
     [evt.Warn]),
    # ... unless a cause in force leaves nothing to fly it with: land at once
    (replace(RETURN_PLANNING, contacts=1), evt.FailsafeAct(FC.LOW_BATTERY, FA.LAND),
     Phase.LANDING, None, False, [evt.Announce, evt.CancelPlanning, evt.Land]),
    # at once: emergency, the emergency_land cause, nothing to fly the retrace with, the
    # fallback of a return that could not be planned, and a straight tether
    (WRAPPED, evt.LandRequested(emergency=True), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    (RETRACING, evt.LandRequested(emergency=True), Phase.LANDING, None, False,
     [evt.Announce, evt.CancelPlanning, evt.Land]),
    (WRAPPED, evt.FailsafeAct(FC.EMERGENCY_LAND, FA.LAND), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    (WRAPPED, evt.FailsafeAct(FC.STALE_SENSORS, FA.LAND), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    (WRAPPED, evt.FailsafeAct(FC.NO_TETHER, FA.LAND), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    (replace(FAILSAFE, contacts=1), evt.LandRequested(), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),  # stale sensors: the executor could not fly the retrace
    (replace(WRAPPED, phase=Phase.FAILSAFE, failsafe_causes=frozenset({GROUND_LOST})),
     evt.FailsafeAct(GROUND_LOST, FA.LAND, "no return plan", retrace=False),
     Phase.LANDING, None, False, [evt.Announce, evt.Land]),
    (replace(RETURNING, contacts=1), evt.FailsafeAct(FC.NO_TETHER, FA.LAND), Phase.LANDING,
     None, False, [evt.Announce, evt.Land]),
    (EXECUTING, evt.LandRequested(), Phase.LANDING, None, False, [evt.Announce, evt.Land]),
    (EXECUTING, evt.MissionComplete(then_land=True), Phase.LANDING, None, False,
     [evt.Announce, evt.Land]),
    (WRAPPED, evt.MissionComplete(then_land=False), Phase.PAUSED, None, False,
     [evt.Announce, evt.Hold]),
]


@pytest.mark.parametrize(("state", "event", "phase", "planning", "landing", "effects"),
                         WRAPPED_LANDINGS)
def test_a_landing_with_the_tether_wrapped_retraces_first_unless_it_must_land_at_once(
    state: MissionState, event: evt.Event, phase: Phase, planning: PlanPurpose | None,
    landing: bool, effects: list[type],
) -> None:
    new, out = sm.step(state, event)
    assert (new.phase, new.planning, new.landing_requested) == (phase, planning, landing)
    assert kinds(out) == effects
    if evt.StartPlanning(PlanPurpose.RETURN) in out and new.phase is Phase.RETURNING:
        assert "retracing to a straight tether first, then landing" in new.reason


def test_a_wrapped_landing_runs_retrace_then_land_then_landed() -> None:
    s = WRAPPED
    phases = []
    for ev in (evt.LandRequested("land command"), evt.PlanSucceeded(PlanPurpose.RETURN),
               evt.ContactsChanged(0), evt.MissionComplete(), evt.Landed()):
        s, out = sm.step(s, ev)
        assert not any(isinstance(e, evt.Reject) for e in out), (ev, out)
        phases.append(s.phase.value)
    assert phases == ["returning", "returning", "returning", "landing", "landed"]
    assert not s.landing_requested and s.contacts == 0


def test_emergency_land_is_named_in_the_reason() -> None:
    new, out = sm.step(WRAPPED, evt.LandRequested("land command", emergency=True))
    assert new.reason == "land command (emergency: at once)"


def test_contacts_changed_only_updates_the_count() -> None:
    new, out = sm.step(EXECUTING, evt.ContactsChanged(2))
    assert out == () and new == replace(EXECUTING, contacts=2)


COLLISIONS = [TAKING_OFF, EXECUTING, PAUSED, FAILSAFE, LANDING, ABORTING, RETURNING,
              RETURN_PLANNING, RETRACING, REPLANNING]


@pytest.mark.parametrize("state", COLLISIONS, ids=[s.phase.value + (f"-{s.planning.value}"
                                                   if s.planning else "") for s in COLLISIONS])
def test_a_collision_fails_the_mission_from_any_airborne_phase_without_a_landing(
    state: MissionState,
) -> None:
    new, out = sm.step(state, COLLIDED)
    assert new.phase is Phase.FAILED and new.planning is None
    assert FC.COLLISION in new.failsafe_causes and not new.landing_requested
    assert not any(isinstance(e, evt.Land | evt.TakeOff | evt.StartPlanning) for e in out)
    assert kinds(out)[0] is evt.Announce and evt.Hold() in out
    assert (evt.CancelPlanning() in out) is (state.planning is not None)
    assert "the mission failed" in new.reason and "left the map" in new.reason
    assert sm.in_force(new) is None


@pytest.mark.parametrize(("event", "words"), [
    (evt.StartRequested(), "cannot start: the mission failed (collision); load or plan"),
    (evt.LandRequested(), "cannot land: the mission failed (collision)"),
    (evt.LandRequested(emergency=True), "the vehicle takes no command"),
    (evt.ResumeRequested(), "cannot resume while failed"),
    (evt.PauseRequested(), "cannot pause while failed"),
    (evt.GotoRequested(TARGET), "cannot goto while failed"),
    (evt.AbortRequested(), "nothing to abort while failed"),
])
def test_a_failed_mission_refuses_flight_commands(event: evt.Event, words: str) -> None:
    new, out = sm.step(FAILED, event)
    assert new == FAILED and kinds(out) == [evt.Reject]
    assert words in out[0].reason  # type: ignore[union-attr]


def test_a_failed_mission_ignores_vehicle_events_and_further_faults() -> None:
    for ev in (evt.Landed(), evt.TakeOffDone(), evt.MissionComplete(), COLLIDED,
               evt.FailsafeAct(FC.LOW_BATTERY, FA.LAND)):
        new, out = sm.step(FAILED, ev)
        assert new == FAILED
        assert all(isinstance(e, evt.Warn) for e in out), (ev, out)


def test_after_a_collision_a_new_plan_or_mission_makes_start_legal_again() -> None:
    s, out = sm.step(FAILED, evt.PlanRequested("plan command"))
    assert s.phase is Phase.FAILED and s.planning is PlanPurpose.MISSION
    s, out = sm.step(s, evt.PlanSucceeded(PlanPurpose.MISSION, "12 waypoints"))
    assert s.phase is Phase.PLANNED and not s.failsafe_causes
    s, out = sm.step(s, evt.StartRequested())
    assert s.phase is Phase.TAKING_OFF and evt.TakeOff() in out
    s, _ = sm.step(FAILED, evt.MissionLoaded("other"))
    assert s.phase is Phase.LOADED and not s.failsafe_causes and not s.has_plan
    # a failed plan leaves the mission failed
    s, _ = sm.step(replace(FAILED, planning=PlanPurpose.MISSION),
                   evt.PlanFailed(PlanPurpose.MISSION, "x"))
    assert s.phase is Phase.FAILED and kinds(sm.step(s, evt.StartRequested())[1]) == [evt.Reject]


def test_a_failed_mission_is_restored_failed() -> None:
    new, out = sm.step(IDLE, evt.Restored(Phase.FAILED, True, True))
    assert new.phase is Phase.FAILED and new.failsafe_causes == {FC.COLLISION}
    assert kinds(out) == [evt.Announce]


HONEST_EVENTS = st.sampled_from([
    evt.ContactsChanged(0), evt.ContactsChanged(1), evt.LandRequested(emergency=True), COLLIDED,
    evt.FailsafeAct(GROUND_LOST, FA.LAND), evt.FailsafeAct(FC.EMERGENCY_LAND, FA.LAND),
    evt.FailsafeAct(FC.LOW_BATTERY, FA.LAND, retrace=False),
    evt.PlanSucceeded(PlanPurpose.RETURN), evt.PlanFailed(PlanPurpose.RETURN, "x"),
])
HONEST_ALLOWED = RETURN_ALLOWED | {
    ("executing", "returning"), ("paused", "returning"), ("taking_off", "returning"),
    ("returning", "paused"),
    ("failed", "loaded"), ("failed", "planned"),
} | {(p.value, "failed") for p in evt.AIRBORNE}


@settings(max_examples=400, deadline=None)
@given(st.lists(st.one_of(EVENTS, RETURN_EVENTS, HONEST_EVENTS), max_size=50))
def test_event_sequences_with_wrapped_landings_and_collisions_stay_honest(
    events: list[evt.Event],
) -> None:
    # walk's checks, and: a failed mission commands nothing until a mission or plan replaces
    # it; a landing with a wrapped tether goes through the retrace unless it may not
    for ev, (s, new, out) in zip(events, walk(events, HONEST_ALLOWED), strict=True):
        if s.phase is Phase.FAILED:
            assert not any(isinstance(e, evt.Land | evt.TakeOff | evt.FollowPlan) for e in out)
            assert new.phase in (Phase.FAILED, Phase.LOADED, Phase.PLANNED)
        if new.phase is Phase.FAILED and s.phase is not Phase.FAILED:
            assert FC.COLLISION in new.failsafe_causes and isinstance(ev, evt.FailsafeAct)
        if new.landing_requested:
            assert new.phase in (Phase.RETURNING, Phase.FAILSAFE)
        if evt.Land() in out and s.contacts > 0 and s.phase in (Phase.EXECUTING, Phase.PAUSED):
            at_once = (isinstance(ev, evt.AbortRequested)
                       or (isinstance(ev, evt.LandRequested) and ev.emergency)
                       or (isinstance(ev, evt.FailsafeAct | evt.FailsafeTriggered)
                           and (ev.cause in sm.LAND_AT_ONCE
                                or (isinstance(ev, evt.FailsafeAct) and not ev.retrace))))
            assert at_once, (s, ev)
