"""The ground-truth checker against brute force and known answers.

``tests/truth.py`` is what proves the simulator keeps the UAV and its tether out of obstacles,
so it gets its own evidence: dense sampling bounds its exact answers from both sides, and
symmetries (reversal, translation, scaling) and closed-form cases pin the rest.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests import truth

SAMPLES = 2001  # points per segment in the brute-force checks

coord = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord)
size = st.floats(0.05, 4.0, allow_nan=False, allow_infinity=False)


@st.composite
def boxes(draw: st.DrawFn) -> truth.Box:
    lo = draw(point)
    s = draw(st.tuples(size, size, size))
    return (lo, (lo[0] + s[0], lo[1] + s[1], lo[2] + s[2]))


@st.composite
def points_near(draw: st.DrawFn, box: truth.Box) -> tuple[float, float, float]:
    """Points around a box (a quarter of them inside it), so segments often cross it."""
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    pad = 0.0 if draw(st.integers(0, 3)) == 0 else 1.5
    u = draw(st.tuples(*[st.floats(0.0, 1.0)] * 3))
    return tuple(float(v) for v in lo - pad + np.asarray(u) * (hi - lo + 2 * pad))


def brute_depth(pts: np.ndarray, box: truth.Box) -> np.ndarray:
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    return np.maximum(np.min(np.minimum(pts - lo, hi - pts), axis=1), 0.0)


def sample_segment(a, b, n: int = SAMPLES) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(a) + t * (np.asarray(b) - np.asarray(a))


def segment_case() -> st.SearchStrategy:
    return boxes().flatmap(lambda box: st.tuples(st.just(box), points_near(box),
                                                 points_near(box)))


# ---------------------------------------------------------------- segments


@settings(max_examples=300, deadline=None)
@given(segment_case())
def test_segment_penetration_is_bracketed_by_dense_sampling(case) -> None:
    box, a, b = case
    exact = truth.segment_box_penetration_m(a, b, box)
    sampled = float(brute_depth(sample_segment(a, b), box).max())
    step = math.dist(a, b) / (SAMPLES - 1)
    # depth is 1-Lipschitz, so between two samples it can rise by at most half a step
    assert sampled - 1e-12 <= exact <= sampled + step / 2 + 1e-12


@settings(max_examples=200, deadline=None)
@given(segment_case())
def test_segment_penetration_is_symmetric(case) -> None:
    box, a, b = case
    assert truth.segment_box_penetration_m(a, b, box) == pytest.approx(
        truth.segment_box_penetration_m(b, a, box), abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(segment_case(), point, st.floats(0.1, 10.0))
def test_segment_penetration_translates_and_scales(case, shift, scale) -> None:
    box, a, b = case
    base = truth.segment_box_penetration_m(a, b, box)
    v = np.asarray(shift)

    def moved(p):
        return tuple(np.asarray(p) * scale + v)

    moved_box = (moved(box[0]), moved(box[1]))
    got = truth.segment_box_penetration_m(moved(a), moved(b), moved_box)
    assert got == pytest.approx(base * scale, abs=1e-9 * (1 + scale * 10))


@settings(max_examples=200, deadline=None)
@given(boxes(), st.integers(0, 5), st.floats(0.0, 3.0), point, point)
def test_segments_beyond_a_face_plane_give_zero(box, face, gap, u, w) -> None:
    """Both ends on the outer side of one face's plane: the segment cannot enter."""
    axis, upper = face % 3, face >= 3
    a, b = list(u), list(w)
    for p in (a, b):
        p[axis] = box[1][axis] + gap + abs(p[axis]) if upper else box[0][axis] - gap - abs(
            p[axis])
    assert truth.segment_box_penetration_m(a, b, box) == 0.0
    assert truth.polyline_length_inside_m([a, b], [box]) == 0.0


@pytest.mark.parametrize("side_m", [0.1, 0.33, 1.0, 2.5])
def test_segment_through_the_centre_of_a_cube_reaches_half_the_side(side_m) -> None:
    lo = (1.0, -2.0, 0.5)
    box = (lo, tuple(v + side_m for v in lo))
    c = np.asarray(lo) + side_m / 2
    for direction in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), (1, -2, 0.5)):
        d = np.asarray(direction, dtype=float)
        d *= 3 * side_m / np.linalg.norm(d)
        assert truth.segment_box_penetration_m(c - d, c + d, box) == pytest.approx(side_m / 2)
    # along an axis the inside length is the side
    a, b = c - (side_m, 0, 0), c + (side_m, 0, 0)
    assert truth.polyline_length_inside_m([a, b], [box]) == pytest.approx(side_m)


def test_known_cases() -> None:
    box = ((0.0, 0.0, 0.0), (2.0, 2.0, 2.0))
    # along a face, on an edge and touching a corner: never in the open interior
    assert truth.segment_box_penetration_m((-1, 0, 1), (3, 0, 1), box) == 0.0
    assert truth.segment_box_penetration_m((-1, 0, 0), (3, 0, 0), box) == 0.0
    assert truth.segment_box_penetration_m((-1, -1, -1), (0, 0, 0), box) == 0.0
    # half-way in from a face stops 0.5 m deep; a slab 0.2 m thin caps the depth at 0.1 m
    assert truth.segment_box_penetration_m((-1, 1, 1), (0.5, 1, 1), box) == pytest.approx(0.5)
    slab = ((0.0, 0.0, 1.0), (4.0, 4.0, 1.2))
    assert truth.segment_box_penetration_m((2, 2, 0), (2, 2, 3), slab) == pytest.approx(0.1)
    assert truth.polyline_length_inside_m([(2, 2, 0), (2, 2, 3)], [slab]) == pytest.approx(0.2)
    # a degenerate segment is a point
    assert truth.segment_box_penetration_m((0.5, 1, 1), (0.5, 1, 1), box) == pytest.approx(0.5)
    assert truth.segment_box_penetration_m((5, 5, 5), (5, 5, 5), box) == 0.0


@settings(max_examples=100, deadline=None)
@given(st.lists(boxes(), min_size=1, max_size=6), st.lists(point, min_size=2, max_size=6))
def test_batch_and_polyline_agree_with_single_segments(bxs, pts) -> None:
    a, b = np.asarray(pts[:-1]), np.asarray(pts[1:])
    batch = truth.segments_penetration_m(a, b, bxs)
    single = [max(truth.segment_box_penetration_m(p, q, bx) for bx in bxs)
              for p, q in zip(a, b, strict=True)]
    assert batch == pytest.approx(single, abs=1e-12)
    assert truth.polyline_penetration_m(pts, bxs) == pytest.approx(max(single), abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(segment_case())
def test_length_inside_matches_sampling(case) -> None:
    box, a, b = case
    pts = sample_segment(a, b)
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    # a segment lying on a face to within rounding is inside the open box or not by 1e-16,
    # which sampling cannot resolve: not a case for this comparison
    d = np.abs(np.asarray(b) - np.asarray(a))
    near_lo, near_hi = np.abs(np.asarray(a) - lo) < 1e-9, np.abs(np.asarray(a) - hi) < 1e-9
    on_face = (d < 1e-9) & (near_lo | near_hi)
    if np.any(on_face):
        return
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    length = math.dist(a, b)
    step = length / (SAMPLES - 1)
    # the clipped interval is one run of samples, off by at most a step at each end
    got = truth.polyline_length_inside_m([a, b], [box])
    assert abs(got - inside.sum() * step) <= 2 * step + 1e-12


def test_many_segments_against_hundreds_of_boxes_is_fast() -> None:
    """The run-log check's load: ~10^4 tether segments x 300 boxes in well under a second."""
    import time

    rng = np.random.default_rng(1)
    lo = rng.uniform(0, 20, (300, 3))
    bxs = np.stack([lo, lo + rng.uniform(0.1, 1.0, (300, 3))], axis=1)
    a = np.zeros((10_000, 3))
    b = rng.uniform(0, 20, (10_000, 3))
    t0 = time.perf_counter()
    pen = truth.segments_penetration_m(a, b, bxs)
    assert time.perf_counter() - t0 < 5.0
    # spot-check the batch against single calls
    for i in rng.choice(len(a), 20, replace=False):
        expect = max(truth.segment_box_penetration_m(a[i], b[i], (tuple(x[0]), tuple(x[1])))
                     for x in bxs)
        assert pen[i] == pytest.approx(expect, abs=1e-12)


# ---------------------------------------------------------------- points and spheres


@settings(max_examples=300, deadline=None)
@given(boxes().flatmap(lambda bx: st.tuples(st.just(bx), points_near(bx))),
       st.integers(0, 2**32 - 1))
def test_point_distance_and_depth_against_sampling(case, seed) -> None:
    box, p = case
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    q = np.asarray(p)
    dist = truth.point_box_distance_m(p, box)
    depth = truth.point_box_depth_m(p, box)
    inside_closed = bool(np.all((q >= lo) & (q <= hi)))
    assert (dist == 0.0) == inside_closed
    assert depth == 0.0 or dist == 0.0
    rng = np.random.default_rng(seed)
    # no point of the box is nearer than dist; the nearest point (clamp) is at dist
    in_box = lo + rng.uniform(0, 1, (500, 3)) * (hi - lo)
    assert np.min(np.linalg.norm(in_box - q, axis=1)) >= dist - 1e-12
    assert math.dist(np.clip(q, lo, hi), q) == pytest.approx(dist, abs=1e-12)
    if depth > 0.0:
        # the ball of radius depth stays inside; a slightly bigger one pokes out of a face
        dirs = rng.normal(size=(500, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        on = q + dirs * depth * (1 - 1e-9)
        assert np.all((on >= lo) & (on <= hi))
        axis_dirs = np.vstack([np.eye(3), -np.eye(3)]) * (depth + 1e-9)
        assert not np.all((q + axis_dirs >= lo) & (q + axis_dirs <= hi))


def test_sphere_collides_names_box_and_bound() -> None:
    bxs = [((0, 0, 0), (1, 1, 1)), ((3, 3, 0), (4, 4, 3))]
    lo, hi = (-2, -2, 0), (6, 6, 3)
    assert truth.sphere_collides((2, 2, 1.5), 0.2, bxs, lo, hi) is None
    # exactly touching is allowed (distance == radius)
    assert truth.sphere_collides((1.2, 0.5, 0.5), 0.2, bxs, lo, hi) is None
    why = truth.sphere_collides((1.1, 0.5, 0.5), 0.2, bxs, lo, hi)
    assert why is not None and "box 0" in why and "0.1000" in why
    why = truth.sphere_collides((3.5, 2.9, 1.0), 0.2, bxs, lo, hi)
    assert why is not None and "box 1" in why
    why = truth.sphere_collides((2, 2, 2.9), 0.2, bxs, lo, hi)
    assert why is not None and "bounds.max on z" in why
    why = truth.sphere_collides((-1.95, 2, 1), 0.2, bxs, lo, hi)
    assert why is not None and "bounds.min on x" in why
    assert truth.sphere_collides((2, 2, 0.2), 0.2, bxs, lo, hi) is None


@settings(max_examples=100, deadline=None)
@given(st.lists(boxes(), max_size=5), st.lists(point, min_size=1, max_size=20),
       st.floats(0.0, 1.0))
def test_vectorised_spheres_agree_with_sphere_collides(bxs, centres, radius) -> None:
    lo, hi = (-4.0, -4.0, -4.0), (4.0, 4.0, 4.0)
    got = truth.spheres_violate(centres, radius, bxs, lo, hi)
    expect = [truth.sphere_collides(c, radius, bxs, lo, hi) is not None for c in centres]
    assert got.tolist() == expect


# ---------------------------------------------------------------- run logs


def test_parse_true_contacts() -> None:
    assert truth.parse_true_contacts("") == []
    assert truth.parse_true_contacts("  ") == []
    assert truth.parse_true_contacts("1 2 3") == [(1.0, 2.0, 3.0)]
    assert truth.parse_true_contacts("1 2 3|-0.5 4e-1 6") == [(1.0, 2.0, 3.0), (-0.5, 0.4, 6.0)]
    with pytest.raises(ValueError, match="x y z"):
        truth.parse_true_contacts("1 2")


def _log(rows: list[tuple[float, tuple[float, float, float], str, int]]) -> str:
    head = "t_s,true_x,true_y,true_z,est_x,true_contacts,collision\n"
    body = "".join(f"{t},{p[0]},{p[1]},{p[2]},0,{c},{k}\n" for t, p, c, k in rows)
    return head + body


def test_check_run_log_finds_a_tether_through_a_pillar_and_accepts_a_wrap() -> None:
    pillar = ((1.0, 1.0, 0.0), (2.0, 2.0, 3.0))
    reel = (0.1, 0.1, 0.05)
    bounds = ((0.0, 0.0, 0.0), (4.0, 4.0, 3.0))
    ok_rows = [
        (0.0, (0.5, 0.5, 1.0), "", 0),
        # wrapped round the pillar's vertical edge at (2, 1): reel -> edge -> UAV behind it
        (0.1, (3.0, 3.0, 1.0), "2 1 0.5", 0),
        (0.2, (3.0, 3.0, 1.2), "2.0 1.0 0.5|2.0 2.0 1.0", 0),
    ]
    clean = truth.check_run_log(_log(ok_rows), [pillar], *bounds, 0.2, reel)
    assert clean["rows"] == 3
    assert clean["max_tether_penetration_m"] == 0.0
    assert clean["sphere_violations"] == 0 and clean["first_violation"] is None
    assert clean["collision_rows"] == 0
    # the same UAV position with the wrap missing: the straight tether cuts the pillar
    cut = ok_rows + [(0.3, (3.0, 3.0, 1.0), "", 0), (0.4, (1.5, 2.1, 1.0), "", 1)]
    bad = truth.check_run_log(_log(cut), [pillar], *bounds, 0.2, reel)
    expect = truth.polyline_penetration_m([reel, (3.0, 3.0, 1.0)], [pillar])
    assert expect > 0.4
    assert bad["max_tether_penetration_m"] == pytest.approx(expect)
    assert bad["first_violation"].startswith("row 4 t=0.300 s: tether enters")
    assert bad["sphere_violations"] == 1  # the last row's UAV is 0.1 m from the pillar
    assert bad["collision_rows"] == 1
    assert bad["max_tether_length_inside_m"] > 0.0


def test_check_run_log_reports_a_sphere_leaving_the_bounds_first() -> None:
    rows = [(0.0, (0.5, 0.5, 1.0), "", 0), (0.05, (0.5, 0.5, 2.9), "", 0)]
    out = truth.check_run_log(_log(rows), [], (0, 0, 0), (4, 4, 3), 0.2, (0.1, 0.1, 0.05))
    assert out["sphere_violations"] == 1
    assert "row 2" in out["first_violation"] and "bounds.max on z" in out["first_violation"]
    assert out["max_tether_length_m"] == pytest.approx(math.dist((0.1, 0.1, 0.05),
                                                                  (0.5, 0.5, 2.9)))


def test_check_run_log_empty() -> None:
    out = truth.check_run_log("t_s,true_x,true_y,true_z,true_contacts,collision\n", [],
                              (0, 0, 0), (1, 1, 1), 0.1, (0, 0, 0))
    assert out["rows"] == 0 and out["first_violation"] is None


def test_truth_imports_nothing_from_the_project() -> None:
    """Independence is the point: a shared bug cannot pass both sides."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(truth.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if m.split(".")[0] in ("planners", "hal", "missiond", "tests")]
