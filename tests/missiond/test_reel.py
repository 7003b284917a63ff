"""The reel moves, without the daemon: the state machine's answers to ``ReelMoved``, the
check from a new origin (the tether now, what remains of the plan), the robot's samples as
the wire parses and the daemon judges them, the executor re-solving from a moved origin, and
the reel path setting."""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.types import TetherReading
from missiond.daemon import events as evt
from missiond.daemon import statemachine as sm
from missiond.daemon.events import MapVerdict, MissionState, Phase, PlanPurpose
from missiond.daemon.reel import RECHECK_M, RECHECK_S, ReelChecks, ReelInput, reel_verdict
from missiond.daemon.remap import FlightNow
from missiond.executor.config import ExecutorConfig
from missiond.executor.core import ExecutorCore
from missiond.mission import Mission, load_mission_text, parse_reel_path
from missiond.wire.contract import MAX_REEL_PAYLOAD, ReelSample, parse_reel
from planners.errors import InputError
from planners.grid import Box, grid_from_boxes
from planners.inflation import uav_space
from planners.kinematics import tether_from_cartesian
from planners.plan import Plan

PLANNED = MissionState(Phase.PLANNED, has_mission=True, has_plan=True)
EXECUTING = replace(PLANNED, phase=Phase.EXECUTING)
PAUSED = replace(PLANNED, phase=Phase.PAUSED)
RETURNING = replace(PLANNED, phase=Phase.RETURNING)
REPLAN = evt.ReelMoved(MapVerdict.REPLAN, "waypoint 5: the tether crosses", "reel moved")
CLEAR = evt.ReelMoved(MapVerdict.CLEAR, "the plan holds", "reel moved")
HOLD = evt.ReelMoved(MapVerdict.HOLD, "a straight tether would be cut: ...", "reel moved")


def kinds(effects: tuple[evt.Effect, ...]) -> list[type]:
    return [type(e) for e in effects]


# ---------------------------------------------------------------- the state machine


def test_in_flight_a_plan_the_reel_broke_holds_replans_with_cause_reel_and_flies_on() -> None:
    st_, eff = sm.step(EXECUTING, REPLAN)
    assert st_.phase is Phase.PAUSED and st_.planning is PlanPurpose.REPLAN
    assert st_.replan_cause == "reel" and st_.replan_follows
    assert kinds(eff) == [evt.Announce, evt.Hold, evt.StartPlanning]
    r = sm.step(st_, evt.ResumeRequested())[1]
    assert kinds(r) == [evt.Reject] and "replanning after the reel moved" in r[0].reason  # type: ignore[union-attr]
    assert sm.step(st_, CLEAR) == (st_, ())  # checks wait while planning
    st_, eff = sm.step(st_, evt.PlanSucceeded(PlanPurpose.REPLAN, "9 waypoints in 0.1 s"))
    assert st_.phase is Phase.EXECUTING and st_.planning is None
    assert kinds(eff) == [evt.Announce, evt.InstallPlan, evt.Replanned, evt.FollowPlan]
    assert eff[2] == evt.Replanned("reel", "replanned after the reel moved: 9 waypoints in 0.1 s")
    # a new map afterwards replans with its own cause
    st_, _ = sm.step(st_, evt.MapReplaced(MapVerdict.REPLAN, "x"))
    st_, eff = sm.step(st_, evt.PlanSucceeded(PlanPurpose.REPLAN))
    assert isinstance(eff[2], evt.Replanned) and eff[2].cause == "map"


def test_no_plan_from_the_new_origin_holds_and_reports_reel_motion_unsafe() -> None:
    st_, _ = sm.step(EXECUTING, REPLAN)
    st_, eff = sm.step(st_, evt.PlanFailed(PlanPurpose.REPLAN, "UNREACHABLE: goal 1 hidden"))
    assert st_.phase is Phase.PAUSED and st_.reel_unsafe
    assert kinds(eff) == [evt.Warn, evt.ReelUnsafe]
    assert "goal 1 hidden" in eff[1].reason  # type: ignore[union-attr]
    assert kinds(sm.step(st_, evt.ResumeRequested())[1]) == [evt.Reject]
    # the reel drives back: the plan holds again, resume flies on
    st_, eff = sm.step(st_, CLEAR)
    assert not st_.reel_unsafe and st_.plan_blocked == "" and kinds(eff) == [evt.Info]
    assert sm.step(st_, evt.ResumeRequested())[0].phase is Phase.EXECUTING


def test_an_unsafe_tether_holds_reports_once_and_blocks_resume() -> None:
    st_, eff = sm.step(EXECUTING, HOLD)
    assert st_.phase is Phase.PAUSED and st_.reel_unsafe
    assert kinds(eff) == [evt.Announce, evt.Hold, evt.Warn, evt.ReelUnsafe]
    again, eff = sm.step(st_, replace(HOLD, detail="a straight tether would be cut: more"))
    assert eff == () and again.plan_blocked.endswith("more")  # the robot still drives
    r = sm.step(again, evt.ResumeRequested())[1]
    assert kinds(r) == [evt.Reject] and "a straight tether would be cut" in r[0].reason  # type: ignore[union-attr]
    # the origin makes the tether safe but the plan ahead no longer holds: replan, fly on
    st_, eff = sm.step(again, REPLAN)
    assert st_.planning is PlanPurpose.REPLAN and st_.replan_follows
    st_, eff = sm.step(st_, evt.PlanSucceeded(PlanPurpose.REPLAN))
    assert st_.phase is Phase.EXECUTING and not st_.reel_unsafe


def test_verdicts_that_change_nothing_say_nothing() -> None:
    for state in (EXECUTING, PAUSED, RETURNING, PLANNED,
                  replace(PAUSED, planning=PlanPurpose.GOTO)):
        assert sm.step(state, CLEAR) == (state, ())
    for state in (RETURNING, replace(PLANNED, phase=Phase.LANDING)):
        assert sm.step(state, REPLAN) == (state, ())


def test_on_the_ground_a_plan_the_reel_broke_is_dropped() -> None:
    st_, eff = sm.step(PLANNED, REPLAN)
    assert st_.phase is Phase.LOADED and not st_.has_plan and "plan again" in st_.reason
    assert kinds(eff) == [evt.Announce]
    landed = replace(PLANNED, phase=Phase.LANDED)
    st_, eff = sm.step(landed, HOLD)
    assert not st_.has_plan and kinds(eff) == [evt.Warn]


# ---------------------------------------------------------------- the check

YARD_MAP = """
name: yard
resolution: [0.33, 0.33, 0.297]
bounds: {min: [0, 0, 0], max: [7.26, 5.28, 2.97]}
obstacles: [{box: {min: [3.3, 1.98, 0.0], max: [3.96, 2.97, 2.97]}}]
"""
YARD_MISSION = """
name: yard
map: yard.yaml
tether: {{origin: [3.1, 0.5, 0.05], max_length: {length}}}
vehicle: {{radius: 0.2}}
start: [1.5, 3.0, 1.2]
goals: [[1.5, 4.5, 1.2]]
"""


def yard(length: float = 9.0) -> Mission:
    d = tempfile.mkdtemp(prefix="yard-")
    (Path(d) / "yard.yaml").write_text(YARD_MAP)
    return load_mission_text(YARD_MISSION.format(length=length), d)


def north_plan(reel: tuple[float, float, float] = (3.1, 0.5, 0.05), n: int = 8) -> Plan:
    ys = np.linspace(3.0, 4.5, n)
    w = np.stack([np.full(n, 1.5), ys, np.full(n, 1.2)], axis=1)
    return Plan(waypoints_m=w, contact_stacks=((reel,),) * n, goal_indices=(n - 1,))


def test_a_reel_move_that_cuts_the_tether_ahead_replans_one_that_cuts_it_now_holds() -> None:
    m = yard()
    free = uav_space(m.obstacles, m.vehicle_radius_m)
    plan = north_plan()
    start = FlightNow(True, plan, PlanPurpose.MISSION, 1, (1.5, 3.0, 1.2), ((3.1, 0.5, 0.05),))
    assert reel_verdict(start, m, free)[0] is MapVerdict.CLEAR
    # east of the pillar: the straight tether to the vehicle on its way north is cut ahead
    east = replace(m, tether_origin_m=(5.5, 0.3, 0.05))
    verdict, why = reel_verdict(start, east, free)
    assert verdict is MapVerdict.REPLAN, why
    assert why.startswith("the plan no longer holds from the reel at (5.50, 0.30, 0.05) m: ")
    assert "crosses an obstacle of map" in why
    behind = FlightNow(True, plan, PlanPurpose.MISSION, 1, (1.5, 2.4, 1.2),
                       ((3.1, 0.5, 0.05),))
    verdict, why = reel_verdict(behind, replace(m, tether_origin_m=(5.5, 2.4, 0.05)), free)
    assert verdict is MapVerdict.HOLD and why.startswith("a straight tether would be cut")
    # too far: the tether would exceed its length
    short = yard(length=4.0)
    verdict, why = reel_verdict(start, replace(short, tether_origin_m=(7.0, 0.2, 0.05)), free)
    assert verdict is MapVerdict.HOLD and "would exceed its length" in why, why
    # on the ground only the plan is checked; a return is not rechecked
    ground = FlightNow(False, plan, PlanPurpose.MISSION, 0, None, ())
    assert reel_verdict(ground, east, free)[0] is MapVerdict.REPLAN
    back = replace(start, purpose=PlanPurpose.RETURN)
    assert reel_verdict(back, east, free)[0] is MapVerdict.CLEAR


def test_checks_are_due_only_after_the_origin_moved_and_not_too_often() -> None:
    c = ReelChecks(checked_m=(0.0, 0.0, 0.0))
    assert not c.due((0.0, RECHECK_M * 0.9, 0.0), 10.0)
    assert c.due((0.0, RECHECK_M * 1.1, 0.0), 10.0)
    c.start((0.0, RECHECK_M * 1.1, 0.0), 10.0)
    assert not c.due((0.0, 1.0, 0.0), 10.0)  # one at a time
    c.running = False
    assert not c.due((0.0, 1.0, 0.0), 10.0 + RECHECK_S * 0.5)
    assert c.due((0.0, 1.0, 0.0), 10.0 + RECHECK_S * 1.1)
    assert not c.due(None, 100.0)


# ---------------------------------------------------------------- the samples


def test_a_good_sample_parses_and_bad_ones_are_refused_in_one_line_naming_the_field() -> None:
    s = parse_reel(json.dumps({"position": [1, 2.5, 0.05], "t": 1700000000.5}).encode())
    assert s == ReelSample((1.0, 2.5, 0.05), 1700000000.5)
    for payload, words in (
        (b"{", "reel: payload is not JSON"),
        (b"[]", "must be a JSON object, got list"),
        (b'{"position": [1, 2, 3]}', "reel: t: expected a finite Unix time"),
        (b'{"position": [1, 2], "t": 1}', "reel: position: expected [x, y, z]"),
        (b'{"position": [1, 2, NaN], "t": 1}', "reel: position"),
        (b'{"position": [1, 2, 1e999], "t": 1}', "reel: position"),
        (b'{"position": [1, 2, true], "t": 1}', "reel: position"),
        (b'{"position": [1, 2, 3], "t": Infinity}', "reel: t"),
        (b'{"position": [1, 2, 3], "t": "now"}', "reel: t"),
        (b'{"position": [1, 2, 3], "t": 1, "frame": "map"}', "unknown field 'frame'"),
        (b" " * (MAX_REEL_PAYLOAD + 1), "above the limit"),
        (b"[" * 300 + b"]" * 300, "reel: payload"),
    ):
        with pytest.raises(ValueError) as err:
            parse_reel(payload)
        assert words in str(err.value) and "\n" not in str(err.value), (payload[:40], err)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600))
def test_any_payload_parses_or_is_refused_with_a_value_error(data: bytes) -> None:
    try:
        s = parse_reel(data)
    except ValueError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("reel: ")
    else:
        assert all(math.isfinite(v) for v in (*s.position_m, s.t_unix_s))


def test_the_daemon_refuses_samples_outside_the_map_stale_early_or_out_of_order() -> None:
    grid = yard().obstacles
    r = ReelInput()
    now = 1_700_000_000.0
    assert r.accept(ReelSample((1.0, 1.0, 0.05), now - 0.1), grid, now) == (1.0, 1.0, 0.05)
    for sample, words in (
        (ReelSample((9.0, 1.0, 0.05), now), "outside map 'yard'"),
        (ReelSample((1.0, 1.0, 0.05), now - 10.0), "10.0 s old"),
        (ReelSample((1.0, 1.0, 0.05), now + 10.0), "in the future"),
        (ReelSample((1.0, 1.0, 0.05), now - 0.5), "out of order"),
    ):
        assert r.accept(sample, grid, now) is None
        assert words in r.last_refusal, r.last_refusal
    assert r.accept("reel: payload is not JSON", grid, now) is None
    assert r.accepted == 1 and r.refused == 5 and r.latest is not None
    assert r.latest.position_m == (1.0, 1.0, 0.05)


# ---------------------------------------------------------------- the executor


def reading_for(p: np.ndarray, top: tuple[float, float, float], t: float) -> TetherReading:
    length, el, az = tether_from_cartesian(p, top, 0.0)
    return TetherReading(t, float(length), float(el), float(az))


def test_the_executor_re_solves_a_straight_tether_from_the_moved_origin() -> None:
    plan = north_plan()
    cfg = replace(ExecutorConfig(), sag_compensation=False)
    core = ExecutorCore(plan, cfg)
    p = np.array([1.5, 3.0, 1.2])
    core.update(reading_for(p, (3.1, 0.5, 0.05), 0.0), 0.0)
    assert np.allclose(core.estimate_m, p, atol=1e-6)
    # the reel drove 1 m west and the vehicle rode along (same tether coordinates)
    core.set_origin((2.1, 0.5, 0.05))
    assert core.stack == ((2.1, 0.5, 0.05),)
    cmd = core.update(reading_for(p, (3.1, 0.5, 0.05), 0.1), 0.1)
    assert np.allclose(core.estimate_m, p + [-1.0, 0.0, 0.0], atol=1e-6)
    assert cmd.setpoint is not None and cmd.setpoint.contact_points[0] == (2.1, 0.5, 0.05)
    # holding a world point: the command steers back east (azimuth towards +x from the reel)
    keep = core.station_keep(reading_for(p, (3.1, 0.5, 0.05), 0.2), 0.2, (1.5, 3.0, 1.2))
    assert not keep.hold and keep.setpoint is not None
    _, _, az_target = tether_from_cartesian(np.array([1.5, 3.0, 1.2]), (2.1, 0.5, 0.05), 0.0)
    assert keep.setpoint.azimuth_rad == pytest.approx(float(az_target))
    assert keep.rates.azimuth_rate_rad_s < 0.0  # turning clockwise, back towards +x


def test_the_reel_path_setting_is_checked_point_by_point() -> None:
    m = yard()
    ok = parse_reel_path([{"t": 5, "position": [3.1, 0.5, 0.05]},
                          {"t": 20.0, "position": [0.1, 0.5, 0.05]}], "reel_path", m.obstacles)
    assert ok == ((5.0, 3.1, 0.5, 0.05), (20.0, 0.1, 0.5, 0.05))
    for value, words in (
        ([], "expected a list of 1 to"),
        ([{"t": 1}], "reel_path[0]: expected {t: seconds"),
        ([{"t": 2, "position": [1, 1, 0]}, {"t": 1, "position": [1, 1, 0]}], "reel_path[1].t"),
        ([{"t": 1, "position": [1, 1]}], "reel_path[0].position: expected [x, y, z]"),
        ([{"t": 1, "position": [30, 1, 0]}], "lies outside map 'yard' or in an obstacle"),
        ([{"t": 1, "position": [3.5, 2.5, 0.5]}], "lies outside map 'yard' or in an obstacle"),
    ):
        with pytest.raises(InputError) as err:
            parse_reel_path(value, "reel_path", m.obstacles)
        assert words in str(err.value), (value, err)
    # in a mission: the sim's trajectory unless the vehicle settings name one
    d = tempfile.mkdtemp(prefix="yard-")
    (Path(d) / "yard.yaml").write_text(YARD_MAP)
    text = YARD_MISSION.format(length=9.0)
    m = load_mission_text(text + "reel_path: [{t: 3, position: [1, 1, 0.05]}]\n", d)
    assert m.reel_path == ((3.0, 1.0, 1.0, 0.05),)
    with pytest.raises(InputError) as err:
        load_mission_text(text + "reel_path: [{t: 3, position: [1, 1]}]\n", d)
    assert str(err.value).startswith("<mission>:8: reel_path[0].position: expected"), err


def test_the_uav_free_space_is_shared_by_a_mission_whose_reel_moved() -> None:
    # ``inflated_map`` is keyed by the map: a mission whose reel moved shares it
    from missiond.daemon.planning import Planner

    m = yard()
    p = Planner(0)
    try:
        a = p.inflated_map(m)
        assert p.inflated_map(replace(m, tether_origin_m=(1.0, 1.0, 0.05))) is a
        other = replace(m, obstacles=grid_from_boxes(
            bounds_min_m=(0, 0, 0), bounds_max_m=(7.26, 5.28, 2.97),
            resolution_m=(0.33, 0.33, 0.297), boxes=[Box((1, 1, 0), (2, 2, 1))], name="o"))
        assert p.inflated_map(other) is not a
    finally:
        p.close()


def test_the_retrace_after_a_reel_move_starts_every_flown_stack_at_the_reel_as_it_is() -> None:
    from missiond.daemon.flown import FlownPath, return_problem
    from missiond.daemon.journal import PlanRecord
    from planners.retrace import plan_return

    m = yard()
    old = (3.1, 0.5, 0.05)
    flown = FlownPath()
    flown.add((3.2, 0.7, 0.8), (old,))
    flown.restore(PlanRecord("flown", ((2.0, 2.0, 1.2), (1.5, 3.0, 1.2)), ((old,), (old,))))
    moved = replace(m, tether_origin_m=(2.1, 0.5, 0.05))
    problem = return_problem(moved, flown, paid_out_m=3.0, position_m=(1.5, 3.2, 1.2),
                             contacts_m=((2.1, 0.5, 0.05),))
    assert all(st[0] == (2.1, 0.5, 0.05) for st in problem.flown_stacks)
    res = plan_return(problem)
    assert res.ok and res.plan is not None, res.detail
    assert all(st[0] == (2.1, 0.5, 0.05) for st in res.plan.contact_stacks)


def _north_flight(follow_reel: bool, feed_forward: bool = True) -> tuple[bool, float]:
    """North, south and north again in the yard's simulated world while its reel drives
    west at 0.25 m/s;
    ``follow_reel``: the executor takes the reel's position as the origin every step (what
    the daemon does with the robot's samples). (completed, max true cross-track m)."""
    from hal.sim.world import SimConfig, SimWorld
    from missiond.executor.path import cross_track_m
    from missiond.executor.simulated import FlightSample, fly_simulated

    m = yard()
    leg = north_plan(n=26).waypoints_m
    w = np.concatenate([leg, leg[::-1][1:], leg[1:]])  # north, south, north again: 4.5 m
    reel = ((3.1, 0.5, 0.05),)
    plan = Plan(waypoints_m=w, contact_stacks=(reel,) * len(w), goal_indices=(len(w) - 1,))
    world = SimWorld(m.obstacles, config=SimConfig(
        tether_origin_m=(3.1, 0.5, 0.05), start_m=(1.5, 3.0, 1.2), vehicle_radius_m=0.2,
        reel_path=((12.0, 0.1, 0.5, 0.05),)), seed=3)
    world.start_reel_path()
    core = ExecutorCore(plan, ExecutorConfig())
    worst = 0.0

    def on_sample(s: FlightSample) -> None:
        nonlocal worst
        worst = max(worst, cross_track_m(world.uav_m, plan.waypoints_m))
        if follow_reel:
            reel = tuple(float(v) for v in world.reel_m)
            moving = 0.0 < world.t_s < 12.0  # the robot knows how fast it drives
            core.set_origin(reel, (-0.25, 0.0, 0.0) if moving and feed_forward  # type: ignore[arg-type]
                            else (0.0, 0.0, 0.0))

    res = fly_simulated(world, core, max_duration_s=60.0, sample_every=1, on_sample=on_sample)
    if res.completed:
        assert float(world.reel_m[0]) < 1.6, world.reel_m  # it drove 1.5 m or more meanwhile
    return res.completed and not world.collided, worst


def test_a_straight_tether_flight_stays_on_its_path_while_the_reel_drives() -> None:
    completed, worst = _north_flight(follow_reel=True)
    assert completed and worst < 0.3, worst
    # the same flight with the origin left where it was: the vehicle is carried off its path
    completed, worst = _north_flight(follow_reel=False)
    assert not completed or worst > 0.5, worst


def test_the_reel_velocity_comes_from_the_samples_and_stops_with_them() -> None:
    grid = yard().obstacles
    r = ReelInput()
    now = 1_700_000_000.0
    for k in range(20):  # 20 Hz, 0.2 m/s along -x
        r.accept(ReelSample((3.0 - 0.01 * k, 0.5, 0.05), now + 0.05 * k), grid, now + 0.05 * k)
    vx, vy, vz = r.velocity_now(now + 0.95)
    assert vx == pytest.approx(-0.2, rel=1e-3) and vy == vz == 0.0
    assert r.velocity_now(now + 2.0) == (0.0, 0.0, 0.0)  # no sample for 1 s: standing
    assert r.status(now + 0.95)["velocity"] == [vx, vy, vz]
