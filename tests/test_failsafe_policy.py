"""Failsafe policy (missiond.daemon.failsafe): every fault detected within its stated time and
ending in its configured action after its delay; overrides, clearing, priorities, the config
section, the command guard and the tether-disagreement measures. Pure: simulated time at 20 Hz."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from hal.types import Health, TetherReading
from missiond.config import parse_failsafe_policy
from missiond.daemon.failsafe import (
    DEFAULT_FAULT_POLICIES,
    Action,
    Decision,
    DecisionKind,
    FailsafeMonitor,
    FailsafePolicy,
    Fault,
    FaultPolicy,
    Observation,
)
from missiond.yamlio import load_yaml
from planners.errors import InputError
from planners.grid import Box, grid_from_boxes
from planners.inflation import inflate, uav_space
from planners.plan_check import target_problem
from planners.tether_checks import stack_disagreement_m, tether_penetration_m

DT = 0.05  # the daemon's 20 Hz control loop
ONSET = 2.0
MAX_LEN = 8.0


def reading(t: float, *, length: float = 3.0, el: float = 0.5, az: float = 0.2,
            health: Health = Health.OK) -> TetherReading:
    return TetherReading(t_s=t, tether_length_m=length, elevation_rad=el, azimuth_rad=az,
                         health=health)


def wobble(t: float) -> float:
    # values move a little every sample, as real sensors do while flying
    return 0.5 + 0.01 * math.sin(t * 7.0)


def healthy(t: float) -> Observation:
    return Observation(
        airborne=True, reading=reading(t, el=wobble(t)),
        commanding_motion=True, max_tether_length_m=MAX_LEN, executing=True,
        waypoint_index=int(t / 5.0),
    )


def stale(t: float) -> Observation:
    o = healthy(t)
    return replace(o, reading=reading(ONSET, el=o.reading.elevation_rad)) if t >= ONSET else o


def stuck(t: float) -> Observation:
    return replace(healthy(t), reading=reading(t, el=0.42)) if t >= ONSET else healthy(t)


def vehicle_link(t: float) -> Observation:
    return replace(healthy(t), vehicle_link_ok=t < ONSET)


def ground_link(t: float) -> Observation:
    return replace(healthy(t), ground_robot_alive=t < ONSET)


def over_length(t: float) -> Observation:
    # the reel pays out at 0.5 m/s from 7.9 m: above 8.0 + 0.2 margin after 0.6 s
    length = 7.9 + max(0.0, t - ONSET) * 0.5
    return replace(healthy(t), reading=reading(t, length=length, el=wobble(t)))


def slip(t: float) -> Observation:
    return replace(healthy(t), contact_disagreement_m=0.65 if t >= ONSET else 0.01)


def flag(h: Health) -> Callable[[float], Observation]:
    def obs(t: float) -> Observation:
        return replace(healthy(t), reading=reading(t, el=wobble(t),
                                                   health=h if t >= ONSET else Health.OK))
    return obs


def waypoint_stalls(t: float) -> Observation:
    return replace(healthy(t), waypoint_index=0 if t < ONSET else 1)


# (fault, observation stream, stated detection bound after onset, stated action, delay)
CASES = [
    (Fault.STALE_SENSORS, stale, 0.55, Action.LAND, 5.0),
    (Fault.STUCK_SENSORS, stuck, 1.55, Action.LAND, 5.0),
    (Fault.VEHICLE_LINK_LOST, vehicle_link, 0.05, Action.HOLD, 0.0),
    (Fault.GROUND_ROBOT_LINK_LOST, ground_link, 0.05, Action.RETURN, 5.0),
    (Fault.TETHER_OVER_LENGTH, over_length, 0.65, Action.RETURN, 0.0),
    (Fault.CONTACT_SLIP, slip, 0.05, Action.HOLD, 0.0),
    (Fault.LOW_BATTERY, flag(Health.LOW_BATTERY), 0.05, Action.RETURN, 0.0),
    (Fault.NO_TETHER, flag(Health.NO_TETHER), 0.05, Action.LAND, 1.0),
    (Fault.EMERGENCY_LAND, flag(Health.EMERGENCY_LAND), 0.05, Action.LAND, 0.0),
    (Fault.WAYPOINT_TIMEOUT, waypoint_stalls, 30.05, Action.RETURN, 5.0),
    (Fault.COLLISION, flag(Health.COLLISION), 0.05, Action.FAIL, 0.0),
]


def run(monitor: FailsafeMonitor, stream: Callable[[float], Observation], until_s: float,
        *, start_s: float = 0.0) -> list[Decision]:
    out: list[Decision] = []
    n = int(round((until_s - start_s) / DT))
    for i in range(n + 1):
        t = start_s + i * DT
        out.extend(monitor.update(stream(t), t))
    return out


def first(decisions: list[Decision], fault: Fault, kind: DecisionKind) -> Decision | None:
    return next((d for d in decisions if d.fault is fault and d.kind is kind), None)


@pytest.mark.parametrize(("fault", "stream", "detect_s", "action", "delay_s"), CASES,
                         ids=[c[0].value for c in CASES])
def test_each_fault_is_detected_in_time_and_ends_in_its_configured_action(
    fault: Fault, stream, detect_s: float, action: Action, delay_s: float
) -> None:
    assert DEFAULT_FAULT_POLICIES[fault].action is action
    assert DEFAULT_FAULT_POLICIES[fault].delay_s == delay_s
    monitor = FailsafeMonitor()
    decisions = run(monitor, stream, ONSET + detect_s + delay_s + 1.0)
    # nothing at all before the onset
    assert all(d.t_s >= ONSET for d in decisions), decisions
    # the only fault is the injected one
    assert {d.fault for d in decisions} == {fault}
    act = first(decisions, fault, DecisionKind.ACT)
    assert act is not None and act.action is action
    if delay_s > 0:
        det = first(decisions, fault, DecisionKind.DETECTED)
        assert det is not None
        assert det.t_s - ONSET <= detect_s + 1e-9
        assert act.t_s - det.t_s == pytest.approx(delay_s, abs=DT + 1e-9)
        assert f"{action.value} in {delay_s:g} s" in det.detail
    else:
        assert act.t_s - ONSET <= detect_s + 1e-9
    assert monitor.action_in_force() is action
    # a detection that is too early would be a false alarm: not before the threshold
    assert (det if delay_s > 0 else act).t_s - ONSET >= detect_s - 0.05 - 1e-9


def test_a_collision_is_terminal_carries_the_vehicles_sentence_and_cannot_be_overridden(
) -> None:
    sentence = "collision at t=3.10 s: the UAV body (radius 0.2 m) touches obstacle box 0"
    m = FailsafeMonitor()
    said = lambda t: replace(healthy(t), collision=sentence if t >= ONSET else None)  # noqa: E731
    decisions = run(m, said, ONSET + 1.0)
    assert [(d.fault, d.kind, d.action) for d in decisions] == [
        (Fault.COLLISION, DecisionKind.ACT, Action.FAIL)]
    assert decisions[0].detail == sentence and decisions[0].t_s == ONSET
    assert m.action_in_force() is Action.FAIL
    for action in (None, Action.LAND, Action.HOLD):
        with pytest.raises(InputError, match="'collision' is terminal"):
            m.override(Fault.COLLISION, ONSET + 1.0, action)
    # a policy that names the collision does not change it: nothing else can be carried out
    p = FailsafePolicy(faults={**DEFAULT_FAULT_POLICIES,
                               Fault.COLLISION: FaultPolicy(Action.LAND, 5.0)})
    assert p.policy(Fault.COLLISION) == FaultPolicy(Action.FAIL, 0.0, Action.FAIL)
    # the flag alone gives the generic sentence
    d = run(FailsafeMonitor(), flag(Health.COLLISION), ONSET)
    assert d[0].fault is Fault.COLLISION and "reports a collision" in d[0].detail


def test_a_reel_at_its_end_stop_is_no_fault_by_itself() -> None:
    assert run(FailsafeMonitor(), flag(Health.END_STOP), ONSET + 5.0) == []


def test_a_fault_that_clears_within_its_delay_only_holds() -> None:
    m = FailsafeMonitor()
    def blip(t: float) -> Observation:
        return replace(healthy(t), ground_robot_alive=not (ONSET <= t < ONSET + 2.0))
    decisions = run(m, blip, ONSET + 10.0)
    kinds = [d.kind for d in decisions]
    assert kinds == [DecisionKind.DETECTED, DecisionKind.CLEARED]
    assert m.action_in_force() is None


def test_operator_suppression_keeps_flying_until_the_fault_clears_then_rearms() -> None:
    m = FailsafeMonitor()
    run(m, ground_link, ONSET + 1.0)
    over = m.override(Fault.GROUND_ROBOT_LINK_LOST, ONSET + 1.0, None)
    assert over[0].kind is DecisionKind.OVERRIDDEN
    later = run(m, ground_link, ONSET + 20.0, start_s=ONSET + 1.05)
    assert first(later, Fault.GROUND_ROBOT_LINK_LOST, DecisionKind.ACT) is None
    assert m.action_in_force() is None
    # the link comes back, then goes again: the failsafe triggers afresh
    back = run(m, lambda t: replace(healthy(t), ground_robot_alive=True), 25.0,
               start_s=ONSET + 20.05)
    assert first(back, Fault.GROUND_ROBOT_LINK_LOST, DecisionKind.CLEARED) is not None
    lost = run(m, lambda t: replace(healthy(t), ground_robot_alive=False), 31.0, start_s=25.05)
    act = first(lost, Fault.GROUND_ROBOT_LINK_LOST, DecisionKind.ACT)
    assert act is not None and act.t_s == pytest.approx(30.05, abs=1e-6)


def test_operator_can_act_at_once_with_another_action() -> None:
    m = FailsafeMonitor()
    run(m, ground_link, ONSET + 1.0)
    d = m.override(Fault.GROUND_ROBOT_LINK_LOST, ONSET + 1.0, Action.LAND)
    assert d[0].kind is DecisionKind.ACT and d[0].action is Action.LAND
    later = run(m, ground_link, ONSET + 10.0, start_s=ONSET + 1.05)
    assert first(later, Fault.GROUND_ROBOT_LINK_LOST, DecisionKind.ACT) is None
    assert m.action_in_force() is Action.LAND


def test_overriding_an_inactive_fault_is_an_input_error_naming_it() -> None:
    m = FailsafeMonitor()
    with pytest.raises(InputError, match="override: fault: 'low_battery' is not active"):
        m.override(Fault.LOW_BATTERY, 0.0)


def test_the_strongest_action_wins_when_faults_overlap() -> None:
    m = FailsafeMonitor()
    def both(t: float) -> Observation:
        o = replace(healthy(t), contact_disagreement_m=0.7)  # hold
        if t < 1.0:
            return o
        return replace(o, reading=reading(t, el=wobble(t), health=Health.LOW_BATTERY))
    run(m, both, 0.5)
    assert m.action_in_force() is Action.HOLD
    run(m, both, 2.0, start_s=0.55)
    assert m.action_in_force() is Action.RETURN
    m.override(Fault.CONTACT_SLIP, 2.0, Action.LAND)
    assert m.action_in_force() is Action.LAND


def test_faults_on_the_ground_are_warned_once_and_never_acted_on() -> None:
    m = FailsafeMonitor()
    grounded = lambda t: replace(healthy(t), airborne=False,  # noqa: E731
                                 reading=reading(t, el=wobble(t), health=Health.LOW_BATTERY))
    decisions = run(m, grounded, 10.0)
    assert [(d.fault, d.kind) for d in decisions] == [(Fault.LOW_BATTERY, DecisionKind.WARN)]


def test_action_taken_is_not_undone_when_the_fault_clears() -> None:
    m = FailsafeMonitor()
    def short(t: float) -> Observation:
        h = Health.EMERGENCY_LAND if 1.0 <= t < 1.5 else Health.OK
        return replace(healthy(t), reading=reading(t, el=wobble(t), health=h))
    decisions = run(m, short, 3.0)
    assert [d.kind for d in decisions] == [DecisionKind.ACT, DecisionKind.CLEARED]
    assert "land continues" in decisions[1].detail


def test_waypoint_clock_stops_while_paused() -> None:
    m = FailsafeMonitor()
    def paused_half(t: float) -> Observation:
        return replace(healthy(t), waypoint_index=3, executing=int(t) % 2 == 0)
    decisions = run(m, paused_half, 59.0)
    assert first(decisions, Fault.WAYPOINT_TIMEOUT, DecisionKind.DETECTED) is None
    more = run(m, paused_half, 62.0, start_s=59.05)
    assert first(more, Fault.WAYPOINT_TIMEOUT, DecisionKind.DETECTED) is not None


def test_stuck_needs_fresh_samples_and_commanded_motion() -> None:
    m = FailsafeMonitor()
    idle = lambda t: replace(healthy(t), commanding_motion=False,  # noqa: E731
                             reading=reading(t, el=0.4))
    assert run(m, idle, 10.0) == []


def test_custom_policy_changes_actions_and_delays() -> None:
    faults = dict(DEFAULT_FAULT_POLICIES)
    faults[Fault.CONTACT_SLIP] = FaultPolicy(Action.LAND, 2.0)
    m = FailsafeMonitor(FailsafePolicy(faults=faults, contact_slip_m=0.8))
    assert run(m, slip, 10.0) == []  # 0.65 m is within the wider bound
    m = FailsafeMonitor(FailsafePolicy(faults=faults))
    decisions = run(m, slip, 10.0)
    act = first(decisions, Fault.CONTACT_SLIP, DecisionKind.ACT)
    assert act is not None and act.action is Action.LAND
    assert act.t_s == pytest.approx(ONSET + 2.0, abs=1e-6)


# ------------------------------------------------------------------- config section


def _parse(text: str):
    return parse_failsafe_policy(load_yaml(text, "missiond.yaml"), "missiond.yaml")


def test_policy_section_parses_short_and_long_forms() -> None:
    p = _parse(
        "delay_s: 3\n"
        "stale_after_s: 0.8\n"
        "actions:\n"
        "  ground_robot_link_lost: land\n"
        "  low_battery: {action: return, delay_s: 0, fallback: land}\n"
    )
    assert p.thresholds.stale_after_s == 0.8
    assert p.policy(Fault.GROUND_ROBOT_LINK_LOST) == FaultPolicy(Action.LAND, 3.0, Action.LAND)
    assert p.policy(Fault.LOW_BATTERY) == FaultPolicy(Action.RETURN, 0.0, Action.LAND)
    assert p.policy(Fault.STALE_SENSORS).delay_s == 3.0


@pytest.mark.parametrize(("text", "message"), [
    ("actions: {low_batery: land}\n", "missiond.yaml:1: failsafe.actions.low_batery: unknown key"),
    ("actions: {low_battery: fly}\n",
     "missiond.yaml:1: failsafe.actions.low_battery: unknown value 'fly'; expected one of hold, "
     "return, land"),
    ("actions:\n  no_tether: {action: land, delay_s: -1}\n",
     "missiond.yaml:2: failsafe.actions.no_tether.delay_s: must be >= 0"),
    ("actions:\n  no_tether: {action: land, fallback: return}\n",
     "failsafe.actions.no_tether.fallback: unknown value 'return'; expected one of hold, land"),
    ("stale_after_s: 0\n", "missiond.yaml:1: failsafe.stale_after_s: must be > 0"),
    ("stuck_after_s: fast\n", "failsafe.stuck_after_s: expected a number, got 'fast'"),
    ("[1, 2]\n", "missiond.yaml: failsafe: expected a mapping"),
    ("actions: {collision: land}\n",
     "missiond.yaml:1: failsafe.actions.collision: terminal (the mission fails, the vehicle takes "
     "no command after it); not configurable"),
    ("actions: {low_battery: fail}\n",
     "failsafe.actions.low_battery: unknown value 'fail'; expected one of hold, return, land"),
])
def test_policy_section_errors_name_file_line_and_field(text: str, message: str) -> None:
    with pytest.raises(InputError) as exc:
        _parse(text)
    assert message in str(exc.value)


# ------------------------------------------------------------------- command guard


@pytest.fixture(scope="module")
def room():
    g = grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(3, 3, 2), resolution_m=0.25,
                        boxes=[Box((1.0, 1.0, 0.0), (1.5, 1.5, 2.0))], name="room")
    return g, inflate(g, 0.2)


@pytest.mark.parametrize(("target", "message"), [
    ((3.5, 1.0, 1.0), "target (3.50, 1.00, 1.00) m lies outside the map bounds"),
    ((1.2, 1.2, 1.0), "of map 'room+inflated', in an obstacle"),
    ((0.9, 1.2, 1.0), "within the vehicle radius"),
    ((0.1, 1.2, 1.0), "0.10 m from the map's bounds"),
    ((float("nan"), 1.0, 1.0), "target: expected 3 finite coordinates"),
    ((2.6, 2.6, 1.6), "m from the reel, beyond tether.max_length 3.00 m"),
])
def test_command_guard_names_what_is_wrong_with_a_target(room, target, message) -> None:
    g, _ = room
    why = target_problem(uav_space(g, 0.2), target, reel_m=(0.1, 0.1, 0.05),
                         vehicle_radius_m=0.2, max_tether_length_m=3.0)
    assert why is not None and message in why


def test_command_guard_accepts_a_free_reachable_target(room) -> None:
    g, _ = room
    assert target_problem(uav_space(g, 0.2), (0.5, 2.5, 1.0), reel_m=(0.1, 0.1, 0.05),
                          vehicle_radius_m=0.2, max_tether_length_m=3.0) is None


# ------------------------------------------------------------ tether disagreement


def test_penetration_is_zero_for_a_consistent_stack_and_positive_after_a_slip(room) -> None:
    g, _ = room
    reel = (0.1, 0.1, 0.05)
    edge = (1.0, 1.5, 1.0)  # a vertical edge of the pillar
    uav = (1.6, 2.8, 1.0)   # behind the pillar, seen from the edge
    assert tether_penetration_m(g, [reel, edge], uav) == 0.0
    # the estimate lost the contact: a straight tether would cut through the pillar
    assert tether_penetration_m(g, [reel], (2.0, 2.0, 1.0)) > 0.3
    assert stack_disagreement_m([reel, edge], [reel, edge]) == 0.0
    moved = (1.0, 1.5, 1.4)
    assert stack_disagreement_m([reel, edge], [reel, moved]) == pytest.approx(0.4)
    assert stack_disagreement_m([reel, edge], [reel]) == math.inf
    assert np.isfinite(stack_disagreement_m([], []))
