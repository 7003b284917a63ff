"""Plans and targets that did not come from missiond's planners, checked against the map
(``planners.plan_check``), and grids whose coordinates would overflow an integer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.errors import InputError
from planners.grid import Box, OccupancyGrid, box_voxel_range, grid_from_boxes
from planners.inflation import inflate, uav_space
from planners.plan import Plan, parse_legacy
from planners.plan_check import plan_problem, target_problem

LAB = Path(__file__).resolve().parents[1] / "data" / "fotokite-iros2018" / "waypoints"
SHAFT = Box((1.32, 1.32, 0.0), (1.65, 1.65, 2.97))
RADIUS_M = 0.2
REEL = (0.05, 0.05, 0.05)


def studio(*boxes: Box) -> OccupancyGrid:
    return grid_from_boxes(bounds_min_m=(0.0, 0.0, 0.0), bounds_max_m=(3.3, 3.3, 2.97),
                           resolution_m=(0.33, 0.33, 0.297), boxes=boxes or (SHAFT,),
                           name="studio")


def straight_plan(*points: tuple[float, float, float]) -> Plan:
    return Plan(waypoints_m=np.asarray(points, dtype=np.float64),
                contact_stacks=tuple((REEL,) for _ in points), goal_indices=(len(points) - 1,))


# ----------------------------------------------------------------- row 7: no overflow


def test_an_obstacle_reaching_1e19_m_is_clamped_to_the_map_not_lost() -> None:
    """Issue 14 row 7: ``max: [1.0e+19, ...]`` overflowed int64 and the wall vanished."""
    wall = Box((1.32, -1.0, -1.0), (1.65, 1.0e19, 1.0e19))
    g = studio(wall)
    assert g.occupied[4, :, :].all() and g.occupied.sum() == 10 * 10
    assert g.boxes[0].max_m[1] < 10.0  # kept clamped: every number derived from it is small
    lo, hi = box_voxel_range(wall, g.origin_m, g.resolution_m, g.shape)
    assert lo.tolist() == [4, 0, 0] and hi.tolist() == [5, 10, 10]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_obstacle_coordinate_is_refused_naming_the_field(bad: float) -> None:
    with pytest.raises(InputError, match=r"obstacles\[1\]\.box\.max"):
        studio(SHAFT, Box((0.0, 0.0, 0.0), (1.0, bad, 1.0)))
    with pytest.raises(InputError, match="finite"):
        box_voxel_range(Box((0.0, 0.0, 0.0), (bad, 1.0, 1.0)), np.zeros(3), np.ones(3),
                        (3, 3, 3))


def test_huge_points_and_radii_never_overflow_into_a_wrong_voxel() -> None:
    g = studio()
    for p in ([1e19, 1.0, 1.0], [-1e300, 1.0, 1.0], [math.nan, 1.0, 1.0]):
        assert g.is_occupied_at(p) and not g.contains(p)
    idx = g.world_to_voxel([[1e19, -1e19, 1.0]])
    assert idx[0, 0] >= g.shape[0] and idx[0, 1] < 0
    assert inflate(g, 1e19).occupied.all()  # at once, no (2n+1)^3 offset table
    for r in (math.nan, math.inf, -1.0):
        with pytest.raises(InputError, match="inflation radius"):
            inflate(g, r)
    with pytest.raises(InputError, match="bounds"):
        grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(1e19, 1, 1), resolution_m=0.1,
                        boxes=())
    with pytest.raises(InputError, match="bounds.max"):
        grid_from_boxes(bounds_min_m=(0, 0, 0), bounds_max_m=(math.inf, 1, 1),
                        resolution_m=0.1, boxes=())


hostile = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e19, -1e19, 1e300, -1e300, 5e-324, -5e-324, 0.0, 9.3e18, 2.0**63]),
    st.floats(min_value=-5.0, max_value=8.0),
)


@settings(max_examples=300, deadline=None)
@given(st.lists(hostile, min_size=6, max_size=6))
def test_hostile_boxes_never_vanish_silently_and_raise_only_input_errors(v: list[float]) -> None:
    pairs = [(a, b) if a <= b else (b, a) for a, b in zip(v[:3], v[3:], strict=True)]
    lo = tuple(p[0] for p in pairs)
    hi = tuple(p[1] for p in pairs)
    box = Box(lo, hi)  # type: ignore[arg-type]
    try:
        g = studio(box)
    except InputError:
        assert not all(map(math.isfinite, v))
        return
    assert all(map(math.isfinite, v))
    top = (3.3, 3.3, 2.97)
    res = (0.33, 0.33, 0.297)
    # how far (in voxels, least over the axes) the box overlaps the map's interior
    overlap = min((min(h, t) - max(low, 0.0)) / r
                  for low, h, t, r in zip(lo, hi, top, res, strict=True))
    if overlap < 0.0:  # disjoint from the map: nothing to cover (a flat box inside may
        # cover its voxel layer, as before; missions refuse it)
        assert not g.occupied.any()
    if overlap > 1e-5:  # it covers the voxels it overlaps (never vanishes), and no others
        assert g.occupied.any()
        centre = [(max(low, 0.0) + min(h, t)) / 2
                  for low, h, t in zip(lo, hi, top, strict=True)]
        assert g.occupied[g.voxel_of(centre)]
        outside = [np.nonzero(~((np.arange(n) + 1) * r > low) | ~(np.arange(n) * r < h))[0]
                   for n, low, h, r in zip(g.shape, lo, hi, res, strict=True)]
        for axis, cut in enumerate(outside):
            assert not np.take(g.occupied, cut, axis=axis).any()


# ------------------------------------------------------- row 11: plans from files


@pytest.mark.parametrize("name", ["raycasting.txt", "relaxation.txt", "two-contact-points.txt"])
def test_the_lab_plans_pass_the_check(name: str) -> None:
    from missiond.executor.runlog import parse_plan_text

    plan = parse_plan_text((LAB / name).read_text(), source=name)
    assert plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M, max_tether_length_m=8.0) is None


def test_a_waypoint_inside_the_shaft_is_refused_naming_it() -> None:
    plan = straight_plan((0.66, 2.8, 1.5), (1.5, 1.5, 1.5), (2.8, 0.66, 1.5))
    why = plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M)
    assert why is not None and why.startswith("waypoint 1 (1.50, 1.50, 1.50) m lies in occupied")


def test_a_waypoint_within_the_vehicle_radius_of_the_shaft_is_refused() -> None:
    plan = straight_plan((0.66, 2.8, 1.5), (1.25, 1.5, 1.5))
    why = plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M)
    assert why is not None and "waypoint 1 (1.25, 1.50, 1.50) m" in why and "radius" in why


def test_a_motion_through_the_shaft_is_refused_naming_both_waypoints() -> None:
    plan = straight_plan((0.66, 1.5, 1.5), (2.8, 1.5, 1.5))
    why = plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M)
    assert why is not None and why.startswith("waypoint 0 (0.66, 1.50, 1.50) m -> waypoint 1")


def test_a_tether_through_the_shaft_is_refused() -> None:
    # both waypoints free and the motion between them clear; the straight tether from the
    # reel crosses the shaft at the second
    plan = straight_plan((2.8, 2.2, 1.5), (2.8, 2.8, 1.5))
    why = plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M)
    assert why is not None and why.startswith("waypoint 1 (2.80, 2.80, 1.50) m: the tether")
    assert plan_problem(plan, studio(Box((0.0, 3.0, 2.9), (0.3, 3.3, 2.97))),
                        vehicle_radius_m=RADIUS_M) is None


def test_tether_length_and_malformed_plans_are_refused() -> None:
    plan = straight_plan((2.8, 0.66, 1.5))
    why = plan_problem(plan, studio(), vehicle_radius_m=RADIUS_M, max_tether_length_m=2.0)
    assert why is not None and why.startswith("waypoint 0") and "tether.max_length 2.00" in why
    short = Plan(waypoints_m=np.asarray([[2.8, 0.66, 1.5], [2.8, 0.9, 1.5]]),
                 contact_stacks=((REEL,),), goal_indices=(1,))
    assert "2 waypoints but 1 contact stacks" in str(
        plan_problem(short, studio(), vehicle_radius_m=RADIUS_M))
    nan = straight_plan((2.8, math.nan, 1.5))
    assert "finite" in str(plan_problem(nan, studio(), vehicle_radius_m=RADIUS_M))


def test_parse_legacy_round_trip_helper_is_available() -> None:
    # the CLI test edits a lab file in the legacy units; the parser reads those units
    w, tops = parse_legacy((LAB / "raycasting.txt").read_text(), source="raycasting.txt")
    assert w.shape[1] == 3 and tops.shape == w.shape


# ---------------------------------------------------- row 17: commanded targets


def test_goto_targets_next_to_a_wall_an_obstacle_or_the_reel_are_refused() -> None:
    g = studio()
    free = uav_space(g, RADIUS_M)
    check = lambda p: target_problem(free, p, reel_m=REEL, vehicle_radius_m=RADIUS_M,  # noqa: E731
                                     max_tether_length_m=8.0)
    why = check((0.01, 1.0, 1.0))  # 1 cm from the map's wall, issue 14 row 17
    assert why is not None and "0.01 m from the map's bounds" in why
    why = check((1.31, 1.5, 1.0))  # 1 cm from the shaft
    assert why is not None and "within the vehicle radius" in why
    why = check((1.5, 1.5, 1.0))
    assert why is not None and "in an obstacle" in why
    reel_map = uav_space(grid_from_boxes(bounds_min_m=(-2.0, -2.0, -2.0),
                                         bounds_max_m=(2.0, 2.0, 2.0), resolution_m=0.1,
                                         boxes=()), RADIUS_M)
    why = target_problem(reel_map, (0.05, 0.05, 0.1), reel_m=REEL, vehicle_radius_m=RADIUS_M)
    assert why is not None and "from the reel" in why
    assert "outside the map" in str(check((3.5, 1.0, 1.0)))
    assert "finite" in str(check((math.nan, 1.0, 1.0)))
    assert "beyond tether.max_length" in str(target_problem(
        free, (2.8, 2.8, 2.5), reel_m=REEL, vehicle_radius_m=RADIUS_M, max_tether_length_m=1.0))
    for ok in ((2.4, 2.6, 1.5), (2.4, 2.3, 1.2), (0.66, 2.805, 1.65)):  # daemon tests' targets
        assert check(ok) is None
