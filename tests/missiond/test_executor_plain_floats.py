"""The executor's plain-float steps give the numpy expressions' answers bit for bit (a control
step's cost was numpy's per-call overhead on 3-vectors): the tether coordinates of one point,
the path tracker's progress and steering point, the contact tracker's bounding-box filter and
its bend; on random points, near the contact, on segments' ends, off a path's ends, with zero
segments and NaN."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from missiond.executor.config import ExecutorConfig
from missiond.executor.contacts import ContactTracker, _bend
from missiond.executor.path import PathTracker
from planners.grid import Box, box_edges
from planners.kinematics import tether_from_cartesian, tether_from_cartesian_point

SEEDS = st.integers(0, 2**32 - 1)
EXAMPLES = settings(max_examples=100, deadline=None)


def bits(x: float) -> bytes:
    return struct.pack("<d", float(x))


def point_near(rng: np.random.Generator, c: np.ndarray) -> np.ndarray:
    """Anywhere, or a hair to a millimetre from ``c``, or above it, or level with it."""
    r = rng.random()
    if r < 0.1:
        return c.copy()
    if r < 0.25:
        return c + rng.normal(0.0, 1.0, 3) * 10.0 ** rng.uniform(-14.0, -3.0)
    p = c + rng.normal(0.0, 3.0, 3)
    if r < 0.4:
        p[:2] = c[:2]
    elif r < 0.55:
        p[2] = c[2]
    return p


@EXAMPLES
@given(seed=SEEDS)
def test_tether_coordinates_of_one_point_are_the_vectorised_ones(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        c = rng.uniform(-5.0, 5.0, 3)
        p = point_near(rng, c)
        static = float(rng.choice([0.0, rng.uniform(0.0, 10.0)]))
        want = tether_from_cartesian(p, c, static)
        got = tether_from_cartesian_point(p, tuple(c.tolist()), static)
        assert [bits(v) for v in got] == [bits(v) for v in want], (p, c, static)
    nan = tether_from_cartesian_point((np.nan, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert np.isnan(nan[0]) and nan[1:] == (np.pi / 2, 0.0)
    assert bits(tether_from_cartesian(np.array([np.nan, 0.0, 0.0]), np.zeros(3))[1]) == bits(
        nan[1])


def random_path(rng: np.random.Generator) -> np.ndarray:
    """2-12 waypoints, some repeated (zero segments), some along an axis."""
    n = int(rng.integers(2, 13))
    wp = np.cumsum(rng.normal(0.0, 0.6, size=(n, 3)), axis=0) + 1.5
    for k in range(1, n):
        r = rng.random()
        if r < 0.15:
            wp[k] = wp[k - 1]
        elif r < 0.3:
            keep = rng.random(3) < 0.67
            wp[k, keep] = wp[k - 1, keep]
    return wp


def numpy_steer_point(t: PathTracker, index: int) -> np.ndarray:
    """``PathTracker.steer_point`` as numpy wrote it, following the path."""
    cfg = t.config
    arc = t.arc_m
    s = min(t.progress_m + cfg.lookahead_m, float(arc[-1]),
            float(arc[index]) + cfg.acceptance_radius_m)
    j = min(len(arc) - 2, max(0, int(np.searchsorted(arc, s, side="right")) - 1))
    seg = arc[j + 1] - arc[j]
    u = 0.0 if seg <= 0.0 else min(1.0, max(0.0, (s - arc[j]) / seg))
    w = t.waypoints_m
    return np.asarray(w[j] + u * (w[j + 1] - w[j]), dtype=np.float64)


@EXAMPLES
@given(seed=SEEDS)
def test_path_progress_and_steering_point_are_numpys(seed: int) -> None:
    rng = np.random.default_rng(seed)
    wp = random_path(rng)
    cfg = ExecutorConfig()
    floats, numpy = PathTracker(wp, cfg), PathTracker(wp, cfg)
    for _ in range(40):
        k = int(rng.integers(len(wp)))
        r = rng.random()
        if r < 0.3:
            p = wp[k].copy()                       # on a waypoint: a segment's end
        elif r < 0.8:
            p = wp[k] + rng.normal(0.0, 0.2, 3)    # about the path
        else:
            p = wp[0] + rng.normal(0.0, 3.0, 3)    # anywhere, past its ends too
        floats.advance(p, True)
        numpy._advance_numpy(p, numpy.progress_m)
        assert bits(floats.progress_m) == bits(numpy.progress_m), (wp, p)
        got, want = floats.steer_point(k, True), numpy_steer_point(numpy, k)
        assert [bits(v) for v in got] == [bits(v) for v in want], (wp, p, k)


def test_path_progress_on_a_nan_estimate_is_numpys() -> None:
    wp = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    a, b = PathTracker(wp, ExecutorConfig()), PathTracker(wp, ExecutorConfig())
    a.advance(np.array([np.nan, 0.0, 1.0]), True)
    b._advance_numpy(np.array([np.nan, 0.0, 1.0]), 0.0)
    assert bits(a.progress_m) == bits(b.progress_m)


def tracker(rng: np.random.Generator) -> ContactTracker:
    boxes = [Box((1.32, 1.32, 0.0), (1.65, 1.65, 2.97))]
    for _ in range(int(rng.integers(0, 3))):
        lo = rng.uniform(0.0, 3.0, 3)
        hi = lo + rng.uniform(0.0, 1.0, 3)
        boxes.append(Box(tuple(lo.tolist()), tuple(hi.tolist())))
    return ContactTracker((0.0033, 0.0033, 0.0033), box_edges(boxes))


@EXAMPLES
@given(seed=SEEDS)
def test_the_contact_trackers_edge_filter_and_bend_are_numpys(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = tracker(rng)
    for _ in range(20):
        k = int(rng.integers(len(t.e0)))
        q = t.e0[k] + float(rng.choice([0.0, 1.0, rng.random()])) * (t.e1[k] - t.e0[k])
        c = rng.uniform(-0.5, 3.5, 3)
        p0 = q + rng.normal(0.0, 0.5, 3) * float(rng.choice([1.0, 1e-3]))
        p1 = q + rng.choice([-1.0, 1.0]) * float(rng.choice([0.0, 1e-10, 1e-9, 2e-9, 0.1])) * (
            np.eye(3)[int(rng.integers(3))])
        if rng.random() < 0.05:
            p1[int(rng.integers(3))] = np.nan
        tri_lo = np.minimum(np.minimum(c, p0), p1) - 1e-9
        tri_hi = np.maximum(np.maximum(c, p0), p1) + 1e-9
        want = np.nonzero(np.all((t.hi >= tri_lo) & (t.lo <= tri_hi), axis=1))[0].tolist()
        assert t._near_edges(c, p0, p1) == want, (c, p0, p1)
        e = t.dir[k]
        u, v = q - c, p1 - q
        den = np.sqrt(float(np.dot(u, u)) * float(np.dot(v, v)))
        ref = 0.0 if den <= 1e-15 else float(np.dot(np.cross(u, v), e)) / den
        assert bits(_bend(c, q, p1, e)) == bits(ref), (c, q, p1, e)
