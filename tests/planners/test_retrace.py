"""Tether-aware return (planners.retrace): properties on random plans from the contact and
straight planners, and the studio's one-contact mission."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, note, settings
from hypothesis import strategies as st

from planners.collision import segment_is_free
from planners.contact import plan_contact
from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.inflation import inflate
from planners.kinematics import Point
from planners.plan import Plan, PlannerSettings, PlanningProblem, PlanStatus
from planners.retrace import ReturnProblem, check_plan, flown_path, plan_return, stacks_equal
from planners.straight import plan_raycast

REPO = Path(__file__).resolve().parents[2]
REEL = (0.1, 0.1, 0.05)
START = (0.1, 0.1, 0.6)  # straight above the reel: the take-off point
BOUNDS = ((0.0, 0.0, 0.0), (3.0, 3.0, 2.0))
RES = 0.25
RADIUS = 0.15
MAX_LENGTH = 8.0


def _independent_check(plan: Plan, grid: OccupancyGrid, max_len: float) -> None:
    """Re-check every tether segment one by one (not through check_plan's batch)."""
    for i, (wp, stack) in enumerate(zip(plan.waypoints_m, plan.contact_stacks, strict=True)):
        chain = [np.asarray(c) for c in stack] + [wp]
        assert np.allclose(chain[0], REEL, atol=1e-3), i
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            assert segment_is_free(grid, a, b), (i, a, b)
        length = sum(float(np.linalg.norm(b - a)) for a, b in zip(chain[:-1], chain[1:],
                                                                   strict=True))
        assert length <= max_len + 1e-6, (i, length)


def _check_plan_rejects_broken_copies(plan: Plan, grid: OccupancyGrid, reel: Point = REEL,
                                      max_len: float = MAX_LENGTH) -> int:
    """check_plan accepts the (independently checked) plan and names what is wrong with a
    copy that breaks one invariant: a tether just too short, a stack that does not start at
    the reel, a straight tether to a waypoint the reel does not see (returns how many such
    waypoints were tried: at most 3)."""
    assert check_plan(plan, grid, reel, max_len) is None
    longest = float(plan.tether_lengths_m().max())
    why = check_plan(plan, grid, reel, longest - 1e-3)
    assert why is not None and "beyond tether.max_length" in why, why

    def with_stack(i: int, stack: tuple) -> Plan:
        stacks = list(plan.contact_stacks)
        stacks[i] = stack
        return replace(plan, contact_stacks=tuple(stacks))

    last = len(plan.waypoints_m) - 1
    off_reel = (reel[0] + 0.01, reel[1], reel[2])
    why = check_plan(with_stack(last, (off_reel, *plan.contact_stacks[last][1:])), grid, reel,
                     max_len)
    assert why is not None and why.startswith(f"waypoint {last} ") and "not at the reel" in why
    hidden = [i for i, wp in enumerate(plan.waypoints_m)
              if len(plan.contact_stacks[i]) >= 2 and not segment_is_free(grid, reel, wp)]
    for i in hidden[:3]:
        why = check_plan(with_stack(i, (reel,)), grid, reel, max_len)
        assert why is not None and why.startswith(f"waypoint {i} "), why
        assert "crosses an obstacle" in why, why
    return len(hidden[:3])


def _dedup(stacks: list[tuple]) -> list[tuple]:
    out: list[tuple] = []
    for s in stacks:
        if not out or not stacks_equal(out[-1], s):
            out.append(s)
    return out


@st.composite
def scenes(draw: st.DrawFn) -> tuple[OccupancyGrid, tuple[tuple[float, float, float], ...], int]:
    """1-3 boxes on the voxel lattice, clear of the reel's column; 1-2 goals; a seed."""
    boxes = []
    for _ in range(draw(st.integers(1, 3))):
        i0 = draw(st.integers(2, 9))
        j0 = draw(st.integers(2, 9))
        di, dj = draw(st.integers(1, 3)), draw(st.integers(1, 3))
        k1 = draw(st.integers(2, 8))
        boxes.append(Box((i0 * RES, j0 * RES, 0.0),
                         (min(i0 + di, 12) * RES, min(j0 + dj, 12) * RES, k1 * RES)))
    grid = grid_from_boxes(bounds_min_m=BOUNDS[0], bounds_max_m=BOUNDS[1], resolution_m=RES,
                           boxes=boxes, name="random")
    coord = st.floats(0.3, 2.7)
    goals = tuple(
        (draw(coord), draw(coord), draw(st.floats(0.4, 1.7)))
        for _ in range(draw(st.integers(1, 2)))
    )
    return grid, goals, draw(st.integers(0, 2**16))


@st.composite
def shadowed_scenes(
    draw: st.DrawFn,
) -> tuple[OccupancyGrid, tuple[tuple[float, float, float], ...], int]:
    """A full-height pillar across the diagonal and a goal in its shadow: the tether must
    wrap at least one pillar edge (contact planner)."""
    i0, j0 = draw(st.integers(3, 5)), draw(st.integers(3, 5))
    di, dj = draw(st.integers(2, 3)), draw(st.integers(2, 3))
    pillar = Box((i0 * RES, j0 * RES, 0.0), ((i0 + di) * RES, (j0 + dj) * RES, BOUNDS[1][2]))
    grid = grid_from_boxes(bounds_min_m=BOUNDS[0], bounds_max_m=BOUNDS[1], resolution_m=RES,
                           boxes=[pillar], name="pillar")
    goal = (draw(st.floats(2.5, 2.8)), draw(st.floats(2.5, 2.8)), draw(st.floats(0.4, 1.7)))
    return grid, (goal,), draw(st.integers(0, 2**16))


def _plan(grid: OccupancyGrid, goals, seed: int, kind: str):
    problem = PlanningProblem(
        obstacles=grid, tether_origin_m=REEL, max_tether_length_m=MAX_LENGTH,
        vehicle_radius_m=RADIUS, start_m=START, goals_m=goals,
        settings=PlannerSettings(kind=kind, samples=150, seed=seed),
    )
    return (plan_contact if kind == "contact" else plan_raycast)(problem)


def _return_problem(grid: OccupancyGrid, plan: Plan, cut: int, toward: float) -> ReturnProblem:
    wps = plan.waypoints_m
    nxt_i = min(cut + 1, len(wps) - 1)
    nxt = wps[nxt_i]
    # somewhere on the leg after the last reached waypoint, with the tether as it is there:
    # the reached waypoint's stack, or the next one's when a contact formed on the way
    pos = wps[cut] + toward * (nxt - wps[cut])
    stack = plan.contact_stacks[cut]
    if not segment_is_free(grid, stack[-1], pos):
        stack = plan.contact_stacks[nxt_i]
        # (two edges wrapped within one 0.1 m step: no stack of the plan fits here)
        assume(segment_is_free(grid, stack[-1], pos))
    return ReturnProblem(
        obstacles=grid, tether_origin_m=REEL, max_tether_length_m=MAX_LENGTH,
        vehicle_radius_m=RADIUS, flown_waypoints_m=wps[: cut + 1],
        flown_stacks=plan.contact_stacks[: cut + 1],
        position_m=(float(pos[0]), float(pos[1]), float(pos[2])),
        contacts_m=stack,
    )


PROPERTY_SETTINGS = settings(
    max_examples=25, deadline=None,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)


# Found by the property below (raycast): a motion's straight-tether fan, sampled every half
# voxel, missed a 5 cm sliver behind the corner of the second box, and the path was
# densified (every 0.1 m) into a waypoint in that sliver: the outbound plan had a waypoint
# the reel did not see, and the return retracing it refused its own plan.
_CORNER_SLIVER_SCENE = (
    grid_from_boxes(
        bounds_min_m=BOUNDS[0], bounds_max_m=BOUNDS[1], resolution_m=RES, name="random",
        boxes=[Box((0.5, 1.0, 0.0), (0.75, 1.25, 0.5)), Box((1.0, 0.5, 0.0), (1.25, 0.75, 0.75))],
    ),
    ((2.625, 0.625, 1.65625), (1.0, 2.0, 1.0)),
    117,
)


@pytest.mark.parametrize("kind", ["contact", "raycast"])
@PROPERTY_SETTINGS
@given(scene=st.one_of(scenes(), shadowed_scenes()), cut_frac=st.floats(0.0, 1.0),
       toward=st.floats(0.0, 0.5))
@example(scene=_CORNER_SLIVER_SCENE, cut_frac=1.0, toward=0.0)
def test_return_retraces_with_outbound_stacks_and_lands_above_the_reel(
    kind: str, scene, cut_frac: float, toward: float
) -> None:
    grid, goals, seed = scene
    result = _plan(grid, goals, seed, kind)
    assume(result.ok)
    plan = result.plan
    assert plan is not None
    # the outbound plan is itself valid: what the return retraces is a checked tether
    assert check_plan(plan, grid, REEL, MAX_LENGTH) is None
    cut = int(round(cut_frac * (len(plan.waypoints_m) - 1)))
    rp = _return_problem(grid, plan, cut, toward)
    ret = plan_return(rp)
    note(f"{ret.status} {ret.detail}")
    assert ret.status is PlanStatus.EXACT, ret.detail
    rplan = ret.plan
    assert rplan is not None
    home, landing = rplan.goal_indices
    assert landing == len(rplan.waypoints_m) - 1

    # every tether segment obstacle-free and the chain within the tether, re-checked
    # independently (plan_return already refuses a plan check_plan rejects, so check_plan
    # passing its own output says nothing: its verdicts are tested on broken copies below)
    _independent_check(rplan, grid, MAX_LENGTH)
    _check_plan_rejects_broken_copies(rplan, grid)

    # the retraced part holds the flown waypoints in reverse, each with its outbound stack
    flown = plan.waypoints_m[: cut + 1][::-1]
    flown_stacks = plan.contact_stacks[: cut + 1][::-1]
    seg = rplan.waypoints_m[home - len(flown) + 1 : home + 1]
    seg_stacks = rplan.contact_stacks[home - len(flown) + 1 : home + 1]
    assert np.allclose(seg, flown)
    assert all(stacks_equal(a, b) for a, b in zip(seg_stacks, flown_stacks, strict=True))

    # contacts relax in the reverse order of the way out: the distinct stacks met on the
    # return, read backwards, are those met on the way out
    # (plus the current stack, when a contact formed after the last reached waypoint)
    assert _dedup(list(rplan.contact_stacks[: home + 1]))[::-1] == _dedup(
        [*plan.contact_stacks[: cut + 1], rp.contacts_m]
    )

    # it ends on the reel's straight tether at the landing point above the reel
    assert stacks_equal(rplan.contact_stacks[-1], (REEL,))
    assert np.allclose(rplan.waypoints_m[-1], (REEL[0], REEL[1], REEL[2] + 0.3))
    # the landing legs stay in UAV-free space
    inflated = inflate(grid, RADIUS)
    for p in rplan.waypoints_m[home:]:
        assert not inflated.is_occupied_at(p)


@PROPERTY_SETTINGS
@given(scene=shadowed_scenes(), cut_frac=st.floats(0.0, 1.0),
       slip=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)))
def test_a_slipped_contact_is_refused_not_retraced(scene, cut_frac: float, slip) -> None:
    grid, goals, seed = scene
    result = _plan(grid, goals, seed, "contact")
    assume(result.ok and result.plan is not None and result.plan.max_contact_depth() >= 1)
    plan = result.plan
    deep = [i for i, s in enumerate(plan.contact_stacks) if len(s) >= 2]
    cut = deep[int(round(cut_frac * (len(deep) - 1)))]
    assume(float(np.linalg.norm(slip)) > 0.01)
    stack = plan.contact_stacks[cut]
    top = tuple(float(v) for v in np.asarray(stack[-1]) + np.asarray(slip))
    rp = replace(_return_problem(grid, plan, cut, 0.0), contacts_m=(*stack[:-1], top))
    ret = plan_return(rp)
    assert ret.status is PlanStatus.INVALID_START
    assert "contact slip" in ret.detail


@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(scene=scenes(), cut_frac=st.floats(0.0, 1.0))
def test_return_planning_is_deterministic(scene, cut_frac: float) -> None:
    grid, goals, seed = scene
    result = _plan(grid, goals, seed, "contact")
    assume(result.ok and result.plan is not None)
    cut = int(round(cut_frac * (len(result.plan.waypoints_m) - 1)))
    a = plan_return(_return_problem(grid, result.plan, cut, 0.25))
    b = plan_return(_return_problem(grid, result.plan, cut, 0.25))
    assert a.status is b.status and a.detail == b.detail
    assert (a.plan is None) == (b.plan is None)
    assert (a.plan is None) == (a.status is not PlanStatus.EXACT), a.detail
    if a.plan is not None and b.plan is not None:
        assert np.array_equal(a.plan.waypoints_m, b.plan.waypoints_m)
        assert a.plan.contact_stacks == b.plan.contact_stacks


# ------------------------------------------------------------------ the studio mission


@pytest.fixture(scope="module")
def studio():
    from missiond.mission import load_mission, plan_mission

    mission = load_mission(REPO / "configs" / "studio-relaxation.yaml")
    result = plan_mission(mission)
    assert result.ok, result.detail
    return mission, result.plan


def _studio_return(mission, plan: Plan, cut: int, **kw) -> ReturnProblem:
    wp = plan.waypoints_m[cut]
    return ReturnProblem(
        obstacles=mission.obstacles, tether_origin_m=mission.tether_origin_m,
        max_tether_length_m=mission.max_tether_length_m,
        vehicle_radius_m=mission.vehicle_radius_m, flown_waypoints_m=plan.waypoints_m[: cut + 1],
        flown_stacks=plan.contact_stacks[: cut + 1],
        position_m=(float(wp[0]), float(wp[1]), float(wp[2])),
        contacts_m=plan.contact_stacks[cut], **kw,
    )


def test_studio_return_from_behind_the_shaft_relaxes_its_contact_then_lands(studio) -> None:
    mission, plan = studio
    cut = max(range(len(plan.contact_stacks)), key=lambda i: len(plan.contact_stacks[i]))
    assert len(plan.contact_stacks[cut]) == 2  # one contact on a shaft edge
    ret = plan_return(_studio_return(mission, plan, cut))
    assert ret.ok, ret.detail
    rp = ret.plan
    assert rp.contacts_relaxed == 1 and rp.contacts_formed == 0
    assert rp.contact_stacks[0] == plan.contact_stacks[cut]
    assert stacks_equal(rp.contact_stacks[-1], (mission.tether_origin_m,))
    reel = np.asarray(mission.tether_origin_m)
    assert np.allclose(rp.waypoints_m[-1], reel + (0, 0, 0.3))
    _independent_check_mission(rp, mission)
    # behind the shaft the reel does not see the UAV: a straight tether there is refused
    assert _check_plan_rejects_broken_copies(rp, mission.obstacles, mission.tether_origin_m,
                                             mission.max_tether_length_m) > 0


def _independent_check_mission(plan: Plan, mission) -> None:
    for wp, stack in zip(plan.waypoints_m, plan.contact_stacks, strict=True):
        chain = [np.asarray(c) for c in stack] + [wp]
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            assert segment_is_free(mission.obstacles, a, b)


def test_studio_return_after_the_relaxation_rewraps_and_unwraps_the_contact(studio) -> None:
    mission, plan = studio
    cut = len(plan.waypoints_m) - 1  # the whole mission flown: the contact formed and relaxed
    ret = plan_return(_studio_return(mission, plan, cut))
    assert ret.ok, ret.detail
    assert ret.plan.contacts_formed == 1 and ret.plan.contacts_relaxed == 1


def test_landing_point_inside_an_obstacle_is_unreachable_with_a_reason(studio) -> None:
    mission, plan = studio
    ret = plan_return(_studio_return(mission, plan, 10, landing_point_m=(1.5, 1.5, 1.0)))
    assert ret.status is PlanStatus.UNREACHABLE
    assert "landing point (1.50, 1.50, 1.00) m" in ret.detail


def test_flown_path_starting_with_contacts_cannot_return_to_the_reel(studio) -> None:
    mission, plan = studio
    deep = [i for i, s in enumerate(plan.contact_stacks) if len(s) == 2]
    first, last = deep[0], deep[-1]
    rp = _studio_return(mission, plan, last)
    rp = replace(rp, flown_waypoints_m=plan.waypoints_m[first : last + 1],
                 flown_stacks=plan.contact_stacks[first : last + 1])
    ret = plan_return(rp)
    assert ret.status is PlanStatus.UNREACHABLE
    assert "starts at" in ret.detail and "with contacts" in ret.detail


def test_nothing_flown_yet_descends_from_where_the_uav_is(studio) -> None:
    mission, _ = studio
    reel = mission.tether_origin_m
    rp = ReturnProblem(
        obstacles=mission.obstacles, tether_origin_m=reel,
        max_tether_length_m=mission.max_tether_length_m,
        vehicle_radius_m=mission.vehicle_radius_m,
        flown_waypoints_m=np.zeros((0, 3)), flown_stacks=(),
        position_m=(0.6, 0.6, 1.0), contacts_m=(reel,),
    )
    ret = plan_return(rp)
    assert ret.ok, ret.detail
    assert np.allclose(ret.plan.waypoints_m[0], (0.6, 0.6, 1.0))
    assert np.allclose(ret.plan.waypoints_m[-1], (reel[0], reel[1], reel[2] + 0.3))


def test_flown_path_joins_a_mission_and_a_goto_plan(studio) -> None:
    mission, plan = studio
    deep = next(i for i, s in enumerate(plan.contact_stacks) if len(s) == 2)
    cut = deep + 5
    # a goto plan from where the vehicle was at waypoint `cut`, with the stack it had there
    here = plan.waypoints_m[cut]
    goto = Plan(waypoints_m=np.asarray([here, here + (0.0, 0.0, 0.1), here + (0.0, 0.0, 0.2)]),
                contact_stacks=(plan.contact_stacks[cut],) * 3, goal_indices=(2,))
    wps, stacks = flown_path([(plan, cut + 1), (goto, 3)])
    assert len(wps) == cut + 1 + 2  # the join point once
    assert np.allclose(wps[: cut + 1], plan.waypoints_m[: cut + 1])
    assert stacks[-1] == plan.contact_stacks[cut]
    rp = ReturnProblem(
        obstacles=mission.obstacles, tether_origin_m=mission.tether_origin_m,
        max_tether_length_m=mission.max_tether_length_m,
        vehicle_radius_m=mission.vehicle_radius_m, flown_waypoints_m=wps, flown_stacks=stacks,
        position_m=tuple(float(v) for v in wps[-1]), contacts_m=stacks[-1],
    )
    ret = plan_return(rp)
    assert ret.ok, ret.detail
    assert ret.plan.contacts_relaxed >= 1
    assert flown_path([(plan, 0)])[0].shape == (0, 3)


def test_straight_plan_past_a_box_corner_has_every_waypoint_in_the_reels_sight() -> None:
    """The outbound plan of the corner-sliver scene: every waypoint's straight tether is free
    (the raycast planner's fan walks the tether to each waypoint it densifies into), and so
    the full return retraces it."""
    grid, goals, seed = _CORNER_SLIVER_SCENE
    result = _plan(grid, goals, seed, "raycast")
    assert result.ok, result.detail
    assert check_plan(result.plan, grid, REEL, MAX_LENGTH) is None
    ret = plan_return(_return_problem(grid, result.plan, len(result.plan.waypoints_m) - 1, 0.0))
    assert ret.ok, ret.detail
