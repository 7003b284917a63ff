"""The simulated world's plain-float forms (small scenes, no numba in a fresh process) give
its kernels' answers bit for bit: ``sphere_hit_scalar``, ``polyline_penetration_m_scalar`` and
``first_edge_crossing_scalar`` on random boxes, with boxes sharing faces and edges, thin and
flat boxes, points on faces, edges and corners, segments along the axes and of zero length;
the crossing's bounding-box skip never changes an answer, on sweeps that reach an edge, stop a
hair short of it or end on it; and the world takes the plain-float forms on a small scene, the
kernels on a large one."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hal.sim.geometry as geometry_mod
import hal.sim.tether as tether_mod
import hal.sim.world as world_mod
from hal.sim.geometry import (
    SMALL_SCENE_BOXES,
    boxes_array,
    polyline_penetration_m,
    polyline_penetration_m_scalar,
    sphere_hit,
    sphere_hit_scalar,
)
from hal.sim.tether import _first_edge_crossing, edge_table, first_edge_crossing_scalar
from hal.sim.world import SimConfig, SimWorld
from hal.types import TetherSetpoint
from planners.grid import Box, box_edges

SEEDS = st.integers(0, 2**32 - 1)
EXAMPLES = settings(max_examples=150, deadline=None)


def bits(x: float) -> bytes:
    """The float's 8 bytes: ``==`` would take -0.0 for 0.0."""
    return struct.pack("<d", x)


def random_boxes(rng: np.random.Generator, max_boxes: int = 8) -> list[Box]:
    """Boxes on a coarse lattice (faces shared, edges shared, boxes stacked with the same
    extents: duplicate edges) or anywhere, some thin or flat (zero extent on an axis)."""
    boxes: list[Box] = []
    for _ in range(int(rng.integers(0, max_boxes + 1))):
        kind = rng.random()
        if kind < 0.4:
            lo = np.round(rng.uniform(0.0, 3.0, 3) * 2.0) / 2.0
            hi = lo + rng.integers(1, 3, 3) * 0.5
        else:
            lo = rng.uniform(0.0, 3.0, 3)
            hi = lo + rng.uniform(0.0, 1.5, 3)
        if rng.random() < 0.15:  # thin: one extent tiny or zero
            ax = int(rng.integers(3))
            hi[ax] = lo[ax] + (0.0 if rng.random() < 0.5 else 1e-9)
        if boxes and rng.random() < 0.3:  # on the previous box: shares a face
            prev = boxes[-1]
            ax = int(rng.integers(3))
            lo, hi = np.asarray(prev.min_m), np.asarray(prev.max_m)
            size = hi[ax] - lo[ax]
            lo, hi = lo.copy(), hi.copy()
            lo[ax], hi[ax] = hi[ax], hi[ax] + (size if size > 0.0 else 0.5)
        boxes.append(Box((float(lo[0]), float(lo[1]), float(lo[2])),
                         (float(hi[0]), float(hi[1]), float(hi[2]))))
    return boxes


def random_points(rng: np.random.Generator, boxes: list[Box], n: int) -> np.ndarray:
    """Points around the boxes; many with coordinates copied from box faces (on a face, an
    edge, a corner, or in a face's plane outside the box)."""
    p = rng.uniform(-0.5, 4.5, size=(n, 3))
    if boxes:
        for k in range(n):
            if rng.random() < 0.6:
                b = boxes[int(rng.integers(len(boxes)))]
                for ax in range(3):
                    if rng.random() < 0.5:
                        p[k, ax] = (b.min_m, b.max_m)[int(rng.integers(2))][ax]
                    elif rng.random() < 0.5:
                        p[k, ax] = rng.uniform(b.min_m[ax], b.max_m[ax])
    return p


def random_polyline(rng: np.random.Generator, boxes: list[Box]) -> np.ndarray:
    """2-6 points; some inside a box (the tether reaching in) or on its surface (a wrap on
    an edge, a string ending at a face), some segments along an axis
    (coordinates copied from the point before), in a face's plane or a hair off it (below
    and above the kernel's flat threshold), or of zero length."""
    n = int(rng.integers(1, 7))
    pts = random_points(rng, boxes, n)
    for k in range(n):
        r = rng.random()
        b = boxes[int(rng.integers(len(boxes)))] if boxes else None
        if b is not None and r < 0.3:
            pts[k] = rng.uniform(b.min_m, b.max_m)
        elif b is not None and r < 0.5:  # on its surface: a face, an edge or a corner
            pts[k] = rng.uniform(b.min_m, b.max_m)
            on = rng.permutation(3)[: int(rng.integers(1, 4))]
            pts[k, on] = np.where(rng.random(on.size) < 0.5, np.asarray(b.min_m)[on],
                                  np.asarray(b.max_m)[on])
        if k == 0:
            continue
        r = rng.random()
        if r < 0.1:
            pts[k] = pts[k - 1]
        elif r < 0.2:
            pts[k] = pts[k - 1]
            pts[k, int(rng.integers(3))] += rng.choice([-1.0, 1.0]) * hair(rng)
        elif b is not None and r < 0.4:  # along a face's plane, or a hair off it
            ax = int(rng.integers(3))
            pts[k - 1, ax] = (b.min_m, b.max_m)[int(rng.integers(2))][ax]
            pts[k, ax] = pts[k - 1, ax] + (0.0 if rng.random() < 0.3 else
                                           rng.choice([-1.0, 1.0]) * hair(rng))
        elif r < 0.6:
            keep = rng.random(3) < 0.5
            pts[k, keep] = pts[k - 1, keep]
    return pts


def hair(rng: np.random.Generator) -> float:
    """A length about the kernels' thresholds (1e-15 for a flat axis, 1e-14 for a flat
    determinant): 1e-17 to 1e-13."""
    return float(10.0 ** rng.uniform(-17.0, -13.0))


def random_edges(rng: np.random.Generator, boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """The boxes' edges, and at times edges at any angle (the crossing takes any segments;
    on axis-aligned edges most products vanish and the order of the sums cannot show)."""
    e0, e1 = box_edges(boxes)
    if rng.random() < 0.5:
        m = int(rng.integers(1, 12))
        f0 = rng.uniform(-0.5, 4.5, size=(m, 3))
        f1 = f0 + rng.normal(0.0, 1.0, size=(m, 3))
        along = rng.random((m, 3)) < 0.2             # some in an axis plane or along one
        f1[along] = f0[along]
        point = rng.random(m) < 0.1                  # zero length
        f1[point] = f0[point]
        e0, e1 = np.concatenate([e0, f0]), np.concatenate([e1, f1])
        order = rng.permutation(len(e0))
        e0, e1 = e0[order], e1[order]
    return np.ascontiguousarray(e0), np.ascontiguousarray(e1)


def rows(lo: np.ndarray, hi: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """The boxes as the world's plain-float forms take them (``_SimMap.rows``)."""
    return tuple(tuple(a) + tuple(b) for a, b in zip(lo.tolist(), hi.tolist(), strict=True))


def test_the_plain_float_forms_answer_an_empty_scene_as_the_kernels() -> None:
    lo, hi = boxes_array([])
    e0, e1 = box_edges([])
    p = np.array([1.0, 2.0, 3.0])
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    assert sphere_hit_scalar(p, 0.2, rows(lo, hi)) == sphere_hit(p, 0.2, lo, hi) == -1
    assert (polyline_penetration_m_scalar(pts, rows(lo, hi))
            == polyline_penetration_m(pts, lo, hi))
    assert bits(polyline_penetration_m_scalar(pts, rows(lo, hi))) == bits(0.0)
    args = (np.zeros(3), p, p + 1.0, e0, e1, -1, -1, -1)
    assert (first_edge_crossing_scalar(np.zeros(3), p, p + 1.0, edge_table(e0, e1), -1, -1, -1)
            == _first_edge_crossing(*args) == (-1, 2.0, 0.0))
    one = np.array([[1.0, 1.0, 1.0]])
    assert polyline_penetration_m_scalar(one, rows(one, one + 1.0)) == 0.0


def grazing_points(rng: np.random.Generator, boxes: list[Box], r: float, n: int
                   ) -> np.ndarray:
    """Points about where a ball of radius r starts to reach into a box (the kernel's
    threshold, r^2 - 1e-12, from a corner, an edge or a face): the last bits of the
    squared distance decide."""
    if not boxes:
        return np.zeros((0, 3))
    out = np.empty((n, 3))
    for k in range(n):
        b = boxes[int(rng.integers(len(boxes)))]
        lo, hi = np.asarray(b.min_m), np.asarray(b.max_m)
        side = rng.integers(-1, 2, size=3)        # below, within or above on each axis
        if not side.any():
            side[int(rng.integers(3))] = 1
        corner = np.where(side < 0, lo, np.where(side > 0, hi, rng.uniform(lo, hi)))
        u = np.abs(rng.normal(size=3)) * side
        u /= np.linalg.norm(u)
        dist = float(rng.choice([np.sqrt(r * r - 1e-12), r, np.sqrt(r * r + 1e-12)]))
        out[k] = corner + dist * u
    return out


@EXAMPLES
@given(seed=SEEDS)
def test_sphere_hit_scalar_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    boxes = random_boxes(rng)
    lo, hi = boxes_array(boxes)
    for p in random_points(rng, boxes, 12):
        for r in (0.0, 0.2, float(rng.uniform(0.0, 1.0)), float(rng.choice([0.25, 0.5]))):
            assert sphere_hit_scalar(p, r, rows(lo, hi)) == sphere_hit(p, r, lo, hi), (p, r)
    r = float(rng.uniform(0.05, 1.0))
    for p in grazing_points(rng, boxes, r, 24):
        assert sphere_hit_scalar(p, r, rows(lo, hi)) == sphere_hit(p, r, lo, hi), (p, r)


@EXAMPLES
@given(seed=SEEDS)
def test_polyline_penetration_scalar_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    boxes = random_boxes(rng)
    lo, hi = boxes_array(boxes)
    for _ in range(12):
        pts = random_polyline(rng, boxes)
        want = polyline_penetration_m(pts, lo, hi)
        assert bits(polyline_penetration_m_scalar(pts, rows(lo, hi))) == bits(want), pts


def crossing_case(rng: np.random.Generator, e0: np.ndarray, e1: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int, int]:
    """A swept triangle (c, p0, p1) and the skips: often aimed through a point of an edge (a
    hit unless the edge lies in the plane), with c or p0 on an edge at times, degenerate
    triangles, and sweeps along the axes."""
    n = e0.shape[0]
    c, p0, p1 = rng.uniform(-0.5, 4.5, size=(3, 3))
    skip = skip2 = released = -1
    if n and rng.random() < 0.7:
        k = int(rng.integers(n))
        q = e0[k] + float(rng.choice([0.0, 0.5, 1.0, rng.random()])) * (e1[k] - e0[k])
        mid = c + float(rng.uniform(1.0, 3.0)) * (q - c)
        off = rng.normal(0.0, 0.5, 3)
        p0, p1 = mid + off, mid - off
    if n and rng.random() < 0.3:  # the fixed end on an edge (the wrap it sits on)
        skip = int(rng.integers(n))
        c = e0[skip] + float(rng.random()) * (e1[skip] - e0[skip])
    if n and rng.random() < 0.3:  # the sweep starts on an edge just released
        released = int(rng.integers(n))
        p0 = e0[released] + float(rng.random()) * (e1[released] - e0[released])
    r = rng.random()
    if r < 0.1:
        p1 = p0.copy()                      # no motion
    elif r < 0.2:
        p0 = c.copy()                       # degenerate triangle
    elif r < 0.4:
        keep = rng.random(3) < 0.67         # a sweep along one or two axes
        p1[keep] = p0[keep]
    elif r < 0.55:
        p1 = p0 + rng.normal(0.0, 1.0, 3) * hair(rng) * 10.0  # about the flat determinant
    elif n and r < 0.7:                     # the sweep ends on an edge (t = 1)
        k = int(rng.integers(n))
        p1 = e0[k] + float(rng.choice([0.0, 0.5, rng.random()])) * (e1[k] - e0[k])
    if n and rng.random() < 0.3:
        skip2 = int(rng.integers(-1, n + 2))  # past the end: skips nothing
    return c, p0, p1, skip, skip2, released


@EXAMPLES
@given(seed=SEEDS)
def test_first_edge_crossing_scalar_is_the_kernel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    e0, e1 = random_edges(rng, random_boxes(rng))
    table = edge_table(e0, e1)
    for _ in range(20):
        c, p0, p1, skip, skip2, released = crossing_case(rng, e0, e1)
        args = (c, p0, p1, e0, e1, skip, skip2, released)
        i, t, u = first_edge_crossing_scalar(c, p0, p1, table, skip, skip2, released)
        ki, kt, ku = _first_edge_crossing(*args)
        assert (i, bits(t), bits(u)) == (ki, bits(kt), bits(ku)), args


def near_edge_case(rng: np.random.Generator, e0: np.ndarray, e1: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sweep about an edge's bounding box: the far end passes a point of the edge (at an
    end, the middle or anywhere) by an offset about the skip's margin (1e-6 m) along an axis
    or a random direction: past it (a crossing), onto it, or a hair to a micrometre short of
    it (the boxes a rounding apart, a margin apart or just beyond it)."""
    k = int(rng.integers(e0.shape[0]))
    q = e0[k] + float(rng.choice([0.0, 1.0, 0.5, rng.random()])) * (e1[k] - e0[k])
    c = q + rng.normal(0.0, 1.5, 3)
    if rng.random() < 0.3:  # the fixed end level with the edge on an axis
        ax = int(rng.integers(3))
        c[ax] = q[ax]
    side = rng.normal(0.0, 1.0, 3)
    if rng.random() < 0.5:
        side = np.zeros(3)
        side[int(rng.integers(3))] = rng.choice([-1.0, 1.0])
    side /= np.linalg.norm(side)
    off = float(rng.choice([-1e-3, -2e-6, -1e-6, -5e-7, -hair(rng), 0.0, hair(rng), 5e-7,
                            1e-6, 2e-6, 1e-3]))
    end = q + off * side
    start = end - rng.normal(0.0, 0.05, 3) * float(rng.choice([1.0, 10.0, 1e-3]))
    if rng.random() < 0.2:  # the sweep along an axis
        ax = int(rng.integers(3))
        start = end.copy()
        start[ax] -= float(rng.normal(0.0, 0.1))
    if rng.random() < 0.5:
        start, end = end, start
    return c, start, end


@settings(max_examples=300, deadline=None)
@given(seed=SEEDS)
def test_the_crossings_bounding_box_skip_never_changes_an_answer(seed: int) -> None:
    """The skip (an edge whose bounding box the swept triangle's misses by more than 1e-6 m)
    against the kernel, which runs every edge: sweeps reaching, ending on and stopping just
    short of the edges of box scenes, and of scenes with edges at any angle (never skipped)."""
    rng = np.random.default_rng(seed)
    boxes = random_boxes(rng) or [Box((1.0, 1.0, 0.0), (1.5, 1.5, 3.0))]
    e0, e1 = random_edges(rng, boxes)
    table = edge_table(e0, e1)
    for _ in range(20):
        c, p0, p1 = near_edge_case(rng, e0, e1)
        skip = int(rng.integers(-1, e0.shape[0])) if rng.random() < 0.2 else -1
        args = (c, p0, p1, e0, e1, skip, -1, -1)
        i, t, u = first_edge_crossing_scalar(c, p0, p1, table, skip, -1, -1)
        ki, kt, ku = _first_edge_crossing(*args)
        assert (i, bits(t), bits(u)) == (ki, bits(kt), bits(ku)), args


def test_the_near_edge_sweeps_cross_and_miss() -> None:
    """The sweeps above meet edges and miss them, often with the boxes within a few
    micrometres of each other: the property compares more than -1 with -1, and the
    skip's margin is where the cases are."""
    crossed = clear = close = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        boxes = random_boxes(rng) or [Box((1.0, 1.0, 0.0), (1.5, 1.5, 3.0))]
        e0, e1 = random_edges(rng, boxes)
        c, p0, p1 = near_edge_case(rng, e0, e1)
        if _first_edge_crossing(c, p0, p1, e0, e1, -1, -1, -1)[0] >= 0:
            crossed += 1
            continue
        clear += 1
        lo, hi = np.minimum.reduce([c, p0, p1]), np.maximum.reduce([c, p0, p1])
        gap = np.max(np.maximum(np.minimum(e0, e1) - hi, lo - np.maximum(e0, e1)), axis=1)
        close += int(np.any((gap > 0.0) & (gap < 1e-5)))
    assert crossed > 60 and clear > 60 and close > 30, (crossed, clear, close)


def test_the_properties_see_both_answers() -> None:
    """The generators give hits and misses, penetrations and none, crossings and none (and
    the first of tied crossings): the properties above compare more than -1 with -1."""
    hits = misses = deep = shallow = crossed = clear = ties = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        boxes = random_boxes(rng)
        lo, hi = boxes_array(boxes)
        for p in random_points(rng, boxes, 12):
            if sphere_hit(p, 0.2, lo, hi) >= 0:
                hits += 1
            else:
                misses += 1
        if polyline_penetration_m(random_polyline(rng, boxes), lo, hi) > 0.0:
            deep += 1
        else:
            shallow += 1
        e0, e1 = random_edges(rng, boxes)
        c, p0, p1, skip, skip2, released = crossing_case(rng, e0, e1)
        i, _, _ = _first_edge_crossing(c, p0, p1, e0, e1, skip, skip2, released)
        if i < 0:
            clear += 1
            continue
        crossed += 1
        same = np.all((e0 == e0[i]) & (e1 == e1[i]), axis=1)
        ties += int(np.count_nonzero(same) > 1)
    total = 300 * 12
    assert 0.1 * total < hits < 0.9 * total, hits
    assert deep > 30 and shallow > 30, (deep, shallow)
    assert crossed > 60 and clear > 30, (crossed, clear)
    assert ties > 5, ties


def refuse(*args: object) -> None:
    raise AssertionError("the wrong form ran for the scene's size")


def fly_around(w: SimWorld, duration_s: float = 4.0) -> None:
    """Fly past the shaft: the tether wraps on its edge (sweeps, slips, the sphere and the
    penetration checks all run)."""
    w.command_setpoint(TetherSetpoint(3.5, 0.3, -1.2))
    w.step(duration_s)


SHAFT = Box((1.0, 1.0, 0.0), (1.5, 1.5, 3.0))
FAR = tuple(Box((10.0 + i, 10.0, 0.0), (10.5 + i, 10.5, 0.5)) for i in range(SMALL_SCENE_BOXES))
START = SimConfig(tether_origin_m=(0.0, 2.0, 0.5), start_m=(2.5, 2.0, 1.5))


def test_a_small_scene_never_runs_a_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    """In a process that has not loaded numba (a fresh ``missiond fly``), and through a
    map update that keeps the scene small."""
    monkeypatch.setattr(geometry_mod, "numba_imported", lambda: False)
    monkeypatch.setattr(world_mod, "sphere_hit", refuse)
    monkeypatch.setattr(world_mod, "polyline_penetration_m", refuse)
    monkeypatch.setattr(tether_mod, "_first_edge_crossing", refuse)
    w = SimWorld(boxes=(SHAFT,), config=START, seed=1)
    fly_around(w)
    assert w.tether.formed >= 1 and w.readings_taken > 0
    w.tether.move_reel((0.0, 1.5, 0.5))  # the reel's end sweeps too
    w.replace_map(None, boxes=(SHAFT, *FAR[: SMALL_SCENE_BOXES - 1]))  # as large as small is
    fly_around(w, 0.5)
    w.tether.move_reel((0.0, 2.0, 0.5))


def test_a_scene_made_large_runs_the_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    w = SimWorld(boxes=(SHAFT,), config=START, seed=1)
    w.replace_map(None, boxes=(SHAFT, *FAR))
    monkeypatch.setattr(world_mod, "sphere_hit_scalar", refuse)
    monkeypatch.setattr(world_mod, "polyline_penetration_m_scalar", refuse)
    monkeypatch.setattr(tether_mod, "first_edge_crossing_scalar", refuse)
    fly_around(w)
    assert w.tether.formed >= 1 and w.readings_taken > 0


def test_a_process_with_numba_flies_small_scenes_on_the_kernels_and_never_switches(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(geometry_mod, "numba_imported", lambda: True)
    w = SimWorld(boxes=(SHAFT,), config=START, seed=1)
    assert not w.map.small and not w.tether._small
    monkeypatch.setattr(geometry_mod, "numba_imported", lambda: False)
    w.replace_map(None, boxes=(SHAFT, *FAR[:3]))
    assert not w.map.small and not w.tether._small  # kept: no switch in mid-run
    fresh = SimWorld(boxes=(SHAFT,), config=START, seed=1)
    monkeypatch.setattr(geometry_mod, "numba_imported", lambda: True)
    fresh.replace_map(None, boxes=(SHAFT, *FAR[:3]))
    assert fresh.map.small and fresh.tether._small  # the plain-float forms kept, numba or not


def test_a_flight_is_the_same_whichever_forms_ran() -> None:
    flights = []
    for small in (True, False):
        w = SimWorld(boxes=(SHAFT, Box((0.5, 0.0, 0.0), (1.0, 0.5, 1.0))), config=START,
                     seed=3)
        w.map.small = w.tether._small = small
        w.command_setpoint(TetherSetpoint(3.5, 0.3, -1.2))
        readings = w.step(4.0)
        w.command_setpoint(TetherSetpoint(3.0, 0.5, 0.0))
        readings += w.step(4.0)
        flights.append((readings, w.tether.polyline_m().tolist(), w.tether.formed,
                        w.tether.relaxed, w.tether.slips_refused, w.max_tether_penetration_m))
    assert flights[0][2] >= 1 and flights[0][3] >= 1  # wrapped and released
    assert flights[0] == flights[1]
