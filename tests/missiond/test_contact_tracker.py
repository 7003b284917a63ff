"""The executor's contact tracker against the simulated world's physical string.

The tracker (``missiond.executor.contacts``) follows an *estimated* string over the map's box
edges; ``hal.sim.tether.PhysicalTether`` is the world's string, written apart from it. Here
the tracker is fed what ideal sensors on the physical string read (the tether length and the
free span's direction) and its stack is judged against the physical one, and every string it
believes in is checked against the box with an exact slab test written here.

The regression: an estimate that lags the real string (a pop seen late, a stalled loop) can lie
in a box's *shadow* (its straight segment through the box) while the real string runs straight
past the edge. Moving on, the estimate leaves the shadow across the edge: the string turns
away from the box there, which no taut string wraps. The tracker used to push a contact on
that crossing with the sense of the turn it saw (away from the box) and then never released
it, since the release waits for the turn to reverse; the estimate hung off a contact the real
tether did not touch and the return flight of ``test_failsafe_daemon`` left the map.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.sim.tether import PhysicalTether
from missiond.executor.contacts import ContactTracker
from planners.grid import Box, box_edges

FloatArray = np.ndarray
REEL = (0.05, 0.05, 0.05)
SHAFT = Box((1.32, 1.32, 0.0), (1.65, 1.65, 2.97))  # the studio's shaft
CORNER_XY = (1.32, 1.65)                           # the edge the studio's tether wraps


def static_m(stack: tuple[tuple[float, float, float], ...]) -> float:
    return sum(math.dist(a, b) for a, b in zip(stack[:-1], stack[1:], strict=True))


def sensed(length_m: float, direction: FloatArray):  # noqa: ANN201 - a test helper
    """The estimator ideal sensors give: the free span's direction read off the top contact
    of whatever stack the tracker believes, the length that is left of the tether."""
    def estimate(stack: tuple[tuple[float, float, float], ...]) -> FloatArray:
        return np.asarray(stack[-1], dtype=np.float64) + (length_m - static_m(stack)) * direction
    return estimate


def reading_of(string: PhysicalTether):  # noqa: ANN201 - a test helper
    pts = string.polyline_m()
    span = pts[-1] - pts[-2]
    return sensed(string.length_m(), span / np.linalg.norm(span))


def segment_enters_box(a: FloatArray, b: FloatArray, box: Box, inset_m: float = 1e-6) -> bool:
    """Exact slab test: does segment a-b pass through the box's interior (shrunk by
    ``inset_m``, so a string lying on a face or an edge does not count)?"""
    lo = np.asarray(box.min_m) + inset_m
    hi = np.asarray(box.max_m) - inset_m
    t0, t1 = 0.0, 1.0
    d = b - a
    for i in range(3):
        if abs(d[i]) < 1e-15:
            if not lo[i] < a[i] < hi[i]:
                return False
            continue
        u0, u1 = (lo[i] - a[i]) / d[i], (hi[i] - a[i]) / d[i]
        t0, t1 = max(t0, min(u0, u1)), min(t1, max(u0, u1))
        if t0 >= t1:
            return False
    return True


def tracker() -> ContactTracker:
    return ContactTracker(REEL, box_edges((SHAFT,)))


def fly(string: PhysicalTether, tr: ContactTracker, path: list[FloatArray]) -> list[int]:
    """Move the physical string's UAV along ``path``, the tracker following its readings;
    the tracker's depth after each step."""
    est = tr.stack()
    prev = string.uav_m.copy()
    depths = []
    for p in path:
        string.move_uav(p)
        tr.update(prev, reading_of(string))
        est = tr.stack()
        last = tr.last_estimate_m
        prev = last[1] if last is not None and last[0] == est else reading_of(string)(est)
        depths.append(len(tr.contacts))
    return depths


def line(a: tuple[float, float, float], b: tuple[float, float, float], n: int) -> list[FloatArray]:
    pa, pb = np.asarray(a), np.asarray(b)
    return [pa + (pb - pa) * (k / n) for k in range(1, n + 1)]


def test_a_string_swept_behind_the_shaft_wraps_its_edge_and_is_released_coming_back() -> None:
    # east of the reel's line of sight past the corner the shaft is in the way: the string wraps
    free, behind = (2.3, 3.2, 2.0), (2.7, 2.7, 2.0)
    string = PhysicalTether(REEL, (SHAFT,), np.asarray(free))
    tr = tracker()
    tr.reset((REEL,), string.uav_m)
    fly(string, tr, line(free, behind, 40))
    assert len(string.wraps) == 1 and len(tr.contacts) == 1
    assert np.allclose(tr.contacts[0].point_m[:2], CORNER_XY)
    assert np.allclose(string.wraps[0].point_m[:2], CORNER_XY)
    depths = fly(string, tr, line(behind, free, 40))
    assert not string.wraps and depths[-1] == 0


def test_an_estimate_leaving_the_shadow_across_the_edge_pushes_nothing() -> None:
    """The regression (module docstring): the real string is straight (the UAV north-west of
    the corner's line); the last estimate lags in the shaft's shadow. Across the edge the turn
    is away from the shaft: no contact, and flying on west the estimate stays the truth."""
    uav = (2.2, 3.1, 2.16)
    lagging = np.asarray((2.48, 2.93, 2.15))      # straight from the reel: through the shaft
    assert segment_enters_box(np.asarray(REEL), lagging, SHAFT)
    string = PhysicalTether(REEL, (SHAFT,), np.asarray(uav))
    assert not string.wraps
    tr = tracker()
    tr.reset((REEL,), lagging)
    assert tr.update(lagging, reading_of(string)) == []
    assert tr.stack() == (REEL,)
    depths = fly(string, tr, line(uav, (0.3, 3.0, 1.95), 60))
    assert depths == [0] * 60
    estimate = reading_of(string)(tr.stack())
    assert np.allclose(estimate, string.uav_m, atol=1e-9)


box_sides = st.floats(0.2, 1.5)
coords = st.floats(-3.0, 3.0)


@settings(max_examples=300, deadline=None)
@given(lo=st.tuples(coords, coords, st.just(0.0)),
       size=st.tuples(box_sides, box_sides, box_sides),
       p0=st.tuples(coords, coords, st.floats(0.3, 3.0)),
       p1=st.tuples(coords, coords, st.floats(0.3, 3.0)))
def test_leaving_a_box_shadow_never_pushes_and_entering_it_wraps_towards_the_box(
    lo: tuple[float, float, float], size: tuple[float, float, float],
    p0: tuple[float, float, float], p1: tuple[float, float, float],
) -> None:
    """Any box on the floor, a reel outside it, a sweep of the straight string from p0 to
    p1: out of the shadow (reel-p0 through the box, reel-p1 clear) the tracker ends on the
    straight string it senses, no contact kept; into it (reel-p0 clear, reel-p1 through),
    following the physical string there in small steps, it has as many contacts as the
    string has wraps where it wraps one edge, and its string reel -> contact -> estimate
    runs clear of the box (the slab test here, not the tracker's own geometry)."""
    # off the lattice hypothesis likes: a string through a box's corner exactly is degenerate
    x0, y0 = lo[0] + 0.01234, lo[1] + 0.04321
    box = Box((x0, y0, 0.0), (x0 + size[0], y0 + size[1], size[2] + 0.0117))
    reel = np.asarray((x0 - 0.7071, y0 - 0.6180, 0.05))
    a, b = np.asarray(p0), np.asarray(p1)
    planes = np.asarray((box.min_m, box.max_m))
    if any(np.all((planes[0] - 0.05 <= q) & (q <= planes[1] + 0.05)) for q in (a, b)):
        return  # a UAV is never inside (or touching) a box
    if any(np.any(np.abs(planes - q) < 0.02) for q in (a, b)):
        return  # level with a face: a string grazing a face is degenerate either way
    grown = Box(tuple(planes[0] - 0.05), tuple(planes[1] + 0.05))
    if segment_enters_box(a, b, grown):
        return  # the UAV flies round boxes, not through them
    in_a, in_b = segment_enters_box(reel, a, box), segment_enters_box(reel, b, box)
    tr = ContactTracker(tuple(reel), box_edges((box,)))
    tr.reset((tuple(reel),), a)
    length = float(np.linalg.norm(b - reel))
    if in_a and not in_b:
        estimate = sensed(length, (b - reel) / length)
        tr.update(a, estimate)
        assert len(tr.contacts) == 0, tr.contacts
        assert np.allclose(estimate(tr.stack()), b)
    elif in_b and not in_a:
        string = PhysicalTether(tuple(reel), (box,), a)
        fly(string, tr, line(tuple(a), tuple(b), 50))
        assert tr.contacts, ("the string wrapped the box, the tracker saw nothing",
                             string.wraps)
        if len(string.wraps) > 1:
            return  # over a corner: the world wraps both its edges, the tracker the corner
        assert len(tr.contacts) == 1, (tr.contacts, string.wraps)
        pts = [np.asarray(p) for p in tr.stack()]
        pts.append(reading_of(string)(tr.stack()))
        for s0, s1 in zip(pts[:-1], pts[1:], strict=True):
            assert not segment_enters_box(s0, s1, box, inset_m=1e-3), (pts, box)
