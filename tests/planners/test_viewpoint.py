"""The viewpoint chooser of ``view`` against independent geometry.

Every property is checked with exact segment-vs-box and point-vs-box geometry on the map's
own boxes (world metres, plain Python), never with the chooser's voxel walk: the viewpoint
sees the target past every box, keeps the vehicle radius from every box and wall, lies at
the standoff, and the tether reaches it with the contacts it claims. Boxes lie on the voxel
grid (0.25 m, exact in binary), so the map the chooser reads is exactly the boxes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.grid import Box, OccupancyGrid, grid_from_boxes
from planners.inflation import uav_space
from planners.viewpoint import PITCH_LIMITS_RAD, choose_viewpoint, line_of_sight

RES = 0.25
ROOM_MAX = (4.0, 4.0, 3.0)
REEL = (0.1, 0.1, 0.05)
RADIUS = 0.2


# a point closer than this to a face lies on it (the voxel walk's plane tolerance, 1e-9 voxel)
TOUCH_M = 1e-9


def seg_crosses_box(a: tuple[float, ...], b: tuple[float, ...], box: Box) -> bool:
    """Does the segment a-b run through the open box (shrunk by ``TOUCH_M``) for a positive
    length? (slab method)"""
    t0, t1 = 0.0, 1.0
    for ax in range(3):
        lo, hi = box.min_m[ax] + TOUCH_M, box.max_m[ax] - TOUCH_M
        d = b[ax] - a[ax]
        if d == 0.0:
            if not lo < a[ax] < hi:
                return False
            continue
        u, v = (lo - a[ax]) / d, (hi - a[ax]) / d
        t0, t1 = max(t0, min(u, v)), min(t1, max(u, v))
    return t1 - t0 > 1e-9


def dist_to_box(p: tuple[float, ...], box: Box) -> float:
    return math.sqrt(sum(max(box.min_m[i] - p[i], 0.0, p[i] - box.max_m[i]) ** 2
                         for i in range(3)))


def room(boxes: list[Box]) -> tuple[OccupancyGrid, OccupancyGrid]:
    g = grid_from_boxes(bounds_min_m=[0, 0, 0], bounds_max_m=list(ROOM_MAX),
                        resolution_m=[RES] * 3, boxes=boxes, name="room")
    return g, uav_space(g, RADIUS)


def boxes_strategy() -> st.SearchStrategy[list[Box]]:
    def box(i0: int, j0: int, k0: int, di: int, dj: int, dk: int) -> Box:
        lo = (i0 * RES, j0 * RES, k0 * RES)
        hi = (min(16, i0 + di) * RES, min(16, j0 + dj) * RES, min(12, k0 + dk) * RES)
        return Box(lo, hi)

    one = st.builds(box, st.integers(3, 13), st.integers(3, 13), st.integers(0, 6),
                    st.integers(1, 5), st.integers(1, 5), st.integers(1, 12))
    return st.lists(one, min_size=1, max_size=3)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes=boxes_strategy(),
       target=st.tuples(st.floats(0.3, 3.7), st.floats(0.3, 3.7), st.floats(0.1, 2.5)),
       standoff=st.floats(0.8, 2.0),
       start=st.tuples(st.floats(0.5, 3.5), st.floats(0.5, 3.5), st.floats(0.6, 2.4)))
def test_a_chosen_viewpoint_sees_the_target_clears_the_boxes_and_the_tether_reaches_it(
    boxes: list[Box], target: tuple[float, float, float], standoff: float,
    start: tuple[float, float, float],
) -> None:
    g, u = room(boxes)
    choice = choose_viewpoint(g, u, target, standoff_m=standoff, position_m=start,
                              contacts_m=[REEL], vehicle_radius_m=RADIUS,
                              max_tether_length_m=6.0)
    vp = choice.viewpoint
    if vp is None:
        assert choice.detail.startswith("no viewpoint") and "dropped" in choice.detail
        return
    p = vp.point_m
    assert math.dist(p, target) == pytest.approx(standoff, abs=1e-9)
    assert not any(seg_crosses_box(p, target, b) for b in boxes), (p, target, boxes)
    assert all(dist_to_box(p, b) >= RADIUS for b in boxes), (p, boxes)
    assert all(RADIUS <= p[i] <= ROOM_MAX[i] - RADIUS for i in range(3)), p
    # the tether is straight from the reel (the stack holds only the reel)
    assert vp.contacts == 0
    assert not any(seg_crosses_box(REEL, p, b) for b in boxes)
    assert math.dist(REEL, p) <= 6.0
    lo, hi = PITCH_LIMITS_RAD
    pitch = math.atan2(target[2] - p[2], math.hypot(target[0] - p[0], target[1] - p[1]))
    assert lo - 1e-9 <= pitch <= hi + 1e-9
    assert vp.flight_m >= math.dist(start, p) - 2 * math.sqrt(3) * RES  # a flight, not less


@settings(max_examples=40, deadline=None)
@given(boxes=boxes_strategy(),
       a=st.tuples(st.floats(0.0, 4.0), st.floats(0.0, 4.0), st.floats(0.0, 3.0)),
       b=st.tuples(st.floats(0.0, 4.0), st.floats(0.0, 4.0), st.floats(0.0, 3.0)))
def test_line_of_sight_is_the_exact_segment_box_test(
    boxes: list[Box], a: tuple[float, float, float], b: tuple[float, float, float],
) -> None:
    g, _ = room(boxes)
    blocked = any(seg_crosses_box(a, b, box) for box in boxes)
    # boxes sharing a face block along it too (their union's interior): only the free
    # answer must agree exactly
    if line_of_sight(g, a, b):
        assert not blocked, (a, b, boxes)
    elif not _touching(boxes):
        assert blocked, (a, b, boxes)


def _touching(boxes: list[Box]) -> bool:
    return any(i != j and all(x.min_m[k] <= y.max_m[k] and y.min_m[k] <= x.max_m[k]
                              for k in range(3))
               for i, x in enumerate(boxes) for j, y in enumerate(boxes))


PILLAR = Box((1.5, 1.5, 0.0), (2.5, 2.5, 3.0))


def test_a_target_behind_a_pillar_is_seen_from_round_the_side() -> None:
    g, u = room([PILLAR])
    target = (3.2, 3.2, 1.0)
    assert seg_crosses_box(REEL, target, PILLAR)  # the reel cannot see it
    choice = choose_viewpoint(g, u, target, standoff_m=1.5, position_m=(1.0, 0.6, 1.2),
                              contacts_m=[REEL], vehicle_radius_m=RADIUS,
                              max_tether_length_m=8.0)
    vp = choice.viewpoint
    assert vp is not None, choice.detail
    assert not seg_crosses_box(vp.point_m, target, PILLAR)
    assert not seg_crosses_box(REEL, vp.point_m, PILLAR) and vp.contacts == 0
    assert vp.robust


def test_fewer_contacts_win_over_a_shorter_flight_and_max_contacts_bounds_them() -> None:
    g, u = room([PILLAR])
    # the UAV is behind the pillar with the tether wrapped on its corner (2.5, 1.5)
    corner = (2.5, 1.5, 1.0)
    here = (3.4, 3.0, 1.0)
    common: dict[str, Any] = dict(standoff_m=1.0, position_m=here, vehicle_radius_m=RADIUS,
                  max_tether_length_m=8.0)
    # beside the pillar: the reel sees its -y side, the corner its +y side nearer the UAV
    target = (3.3, 2.0, 1.0)
    wrapped = choose_viewpoint(g, u, target, contacts_m=[REEL, corner], **common)
    vp = wrapped.viewpoint
    assert vp is not None, wrapped.detail
    assert vp.contacts == 0 and not seg_crosses_box(REEL, vp.point_m, PILLAR)
    # behind a wall the tether wraps round the end of: every viewpoint of a target there
    # needs that contact; with max_contacts 0 there is none
    wall = Box((1.5, 0.0, 0.0), (1.75, 3.0, 3.0))
    end = (1.75, 3.0, 1.0)
    g, u = room([wall])
    hidden = (3.0, 1.0, 1.0)
    common = dict(standoff_m=1.0, position_m=(2.5, 2.0, 1.0), vehicle_radius_m=RADIUS,
                  max_tether_length_m=8.0)
    kept = choose_viewpoint(g, u, hidden, contacts_m=[REEL, end], **common)
    assert kept.viewpoint is not None and kept.viewpoint.contacts == 1, kept.detail
    assert not seg_crosses_box(end, kept.viewpoint.point_m, wall)
    assert seg_crosses_box(REEL, kept.viewpoint.point_m, wall)
    none = choose_viewpoint(g, u, hidden, contacts_m=[REEL, end], max_contacts=0, **common)
    assert none.viewpoint is None and "max_contacts" in none.detail, none.detail
    # straight from the reel the tether reaches none of them; the contact planner may form one
    straight = choose_viewpoint(g, u, hidden, contacts_m=[REEL], **common)
    assert straight.viewpoint is None and "tether" in straight.detail, straight.detail
    formed = choose_viewpoint(g, u, hidden, contacts_m=[REEL], allow_new_contact=True, **common)
    assert formed.viewpoint is not None and formed.viewpoint.contacts == 1


def test_an_enclosed_target_has_no_viewpoint_and_says_why() -> None:
    # a closed hut, walls and lid 0.25 m thick round a 1 m cavity
    shell = [Box((1.25, 1.25, 0.0), (2.75, 1.5, 2.25)), Box((1.25, 2.5, 0.0), (2.75, 2.75, 2.25)),
             Box((1.25, 1.5, 0.0), (1.5, 2.5, 2.25)), Box((2.5, 1.5, 0.0), (2.75, 2.5, 2.25)),
             Box((1.5, 1.5, 2.0), (2.5, 2.5, 2.25))]
    g, u = room(shell)
    choice = choose_viewpoint(g, u, (2.0, 2.0, 1.0), standoff_m=1.5, position_m=(0.5, 0.5, 1.0),
                              contacts_m=[REEL], vehicle_radius_m=RADIUS,
                              max_tether_length_m=8.0)
    assert choice.viewpoint is None
    assert "line of sight" in choice.detail and "256 candidates at 1.5 m" in choice.detail


def test_the_choice_is_deterministic() -> None:
    g, u = room([PILLAR])
    args: dict[str, Any] = dict(standoff_m=1.5, position_m=(1.0, 0.6, 1.2), contacts_m=[REEL],
                vehicle_radius_m=RADIUS, max_tether_length_m=8.0)
    a = choose_viewpoint(g, u, (3.2, 3.2, 1.0), **args)
    b = choose_viewpoint(g, u, np.array([3.2, 3.2, 1.0]), **args)
    assert a == b


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes=boxes_strategy(), corner=st.integers(0, 7),
       target=st.tuples(st.floats(0.3, 3.7), st.floats(0.3, 3.7), st.floats(0.1, 2.5)),
       most=st.one_of(st.none(), st.integers(0, 1)), new=st.booleans())
def test_the_contacts_a_viewpoint_claims_are_a_stack_prefix_that_sees_it(
    boxes: list[Box], corner: int, target: tuple[float, float, float], most: int | None,
    new: bool,
) -> None:
    """With the tether wrapped on a corner of the first box: the claimed contacts ``k`` are
    the first ``k`` of the stack, and the last of them sees the viewpoint past every box
    within the tether length (exact geometry); never more than ``max_contacts``."""
    g, u = room(boxes)
    b = boxes[0]
    c = tuple((b.max_m if corner >> ax & 1 else b.min_m)[ax] for ax in range(3))
    stack = [REEL, c]
    choice = choose_viewpoint(g, u, target, standoff_m=1.2, position_m=(2.0, 0.5, 1.5),
                              contacts_m=stack, vehicle_radius_m=RADIUS,
                              max_tether_length_m=7.0, max_contacts=most,
                              allow_new_contact=new)
    vp = choice.viewpoint
    if vp is None:
        return
    assert most is None or vp.contacts <= most
    assert not any(seg_crosses_box(vp.point_m, target, x) for x in boxes)
    if vp.contacts <= 1:
        top = stack[vp.contacts]
        assert not any(seg_crosses_box(top, vp.point_m, x) for x in boxes), (top, vp)
        length = sum(math.dist(p, q) for p, q in zip(stack[:vp.contacts + 1],
                                                      stack[1:vp.contacts + 1], strict=False))
        assert length + math.dist(top, vp.point_m) <= 7.0 + 1e-9
        if vp.contacts == 1:  # the reel does not see it: the contact is needed
            assert any(seg_crosses_box(REEL, vp.point_m, x) for x in boxes) or (
                math.dist(REEL, vp.point_m) > 7.0)
    else:  # a new contact: only with the contact planner, and no stack prefix sees it
        assert new and vp.contacts == 2
        reach = (math.dist(REEL, vp.point_m), math.dist(REEL, c) + math.dist(c, vp.point_m))
        assert all(any(seg_crosses_box(top, vp.point_m, x) for x in boxes) or length > 7.0
                   for top, length in zip(stack, reach, strict=True))


def test_a_viewpoint_no_flight_reached_is_not_chosen_again() -> None:
    g, u = room([PILLAR])
    args: dict[str, Any] = dict(standoff_m=1.5, position_m=(1.0, 0.6, 1.2), contacts_m=[REEL],
                                vehicle_radius_m=RADIUS, max_tether_length_m=8.0)
    target = (3.2, 3.2, 1.0)
    first = choose_viewpoint(g, u, target, **args).viewpoint
    assert first is not None
    second = choose_viewpoint(g, u, target, avoid_m=[first.point_m], **args)
    assert second.viewpoint is not None and "a failed flight" in second.detail
    assert math.dist(first.point_m, second.viewpoint.point_m) > 0.3
    assert not seg_crosses_box(second.viewpoint.point_m, target, PILLAR)
    none = choose_viewpoint(g, u, target, avoid_m=[target], avoid_radius_m=2.0, **args)
    assert none.viewpoint is None and "by a failed flight" in none.detail
