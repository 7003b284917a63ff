"""The straight-tether (ray-casting) planner on the paper's studio, re-checked independently."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planners.inflation import inflate
from planners.plan import PlanStatus, parse_plan_csv, plan_to_csv
from planners.straight import plan_raycast
from tests.planners.refs import segment_blocked_ref

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def problem():
    from missiond.mission import load_mission

    return load_mission(REPO / "configs" / "studio-raycast.yaml").problem()


def _u(g, p):
    return (np.asarray(p, dtype=float) - g.origin_m) / g.resolution_m


def test_every_waypoint_and_tether_of_a_studio_plan_is_valid(problem) -> None:
    result = plan_raycast(problem)
    assert result.status is PlanStatus.EXACT, result.detail
    plan = result.plan
    g = problem.obstacles
    inflated = inflate(g, problem.vehicle_radius_m)
    reel = np.asarray(problem.tether_origin_m)
    wps = plan.waypoints_m
    assert np.allclose(wps[0], problem.start_m)
    assert np.allclose(wps[plan.goal_indices[-1]], problem.goals_m[-1])
    top = np.asarray(g.shape) - 1
    for wp, stack in zip(wps, plan.contact_stacks, strict=True):
        assert stack == (tuple(reel),)  # straight tether: the reel is the only contact
        assert not inflated.occupied[tuple(np.minimum(g.world_to_voxel(wp), top))]
        assert np.linalg.norm(wp - reel) <= problem.max_tether_length_m
        assert not segment_blocked_ref(g.occupied, _u(g, reel), _u(g, wp))
    for a, b in zip(wps[:-1], wps[1:], strict=True):
        assert not segment_blocked_ref(inflated.occupied, _u(g, a), _u(g, b))
    # the 6-D file round-trips at millimetre precision
    back, cps = parse_plan_csv(plan_to_csv(plan))
    assert np.allclose(back, wps, atol=1e-3) and np.allclose(cps, reel, atol=1e-3)


def test_the_same_seed_gives_the_same_plan(problem) -> None:
    a, b = plan_raycast(problem), plan_raycast(problem)
    assert np.array_equal(a.plan.waypoints_m, b.plan.waypoints_m)


def test_a_start_inside_an_obstacle_is_invalid_start_naming_the_voxel(problem) -> None:
    result = plan_raycast(replace(problem, start_m=(1.5, 1.5, 1.0)))
    assert result.status is PlanStatus.INVALID_START
    assert "(1.50, 1.50, 1.00)" in result.detail and "voxel (4, 4, 3)" in result.detail


def test_a_goal_outside_the_map_is_invalid_goal(problem) -> None:
    result = plan_raycast(replace(problem, goals_m=((9.0, 1.0, 1.0),)))
    assert result.status is PlanStatus.INVALID_GOAL and "outside the map" in result.detail


def test_a_goal_behind_the_shaft_is_unreachable_for_a_straight_tether(problem) -> None:
    result = plan_raycast(replace(problem, goals_m=((2.8, 2.8, 1.0),)))
    assert result.status is PlanStatus.UNREACHABLE and "hidden from the reel" in result.detail


def test_a_goal_beyond_the_tether_is_unreachable(problem) -> None:
    result = plan_raycast(replace(problem, max_tether_length_m=1.0))
    assert result.status is PlanStatus.INVALID_START or result.status is PlanStatus.UNREACHABLE
    assert "tether.max_length" in result.detail


def test_a_stop_request_times_out(problem) -> None:
    assert plan_raycast(problem, should_stop=lambda: True).status is PlanStatus.TIMEOUT
