"""Ground-truth geometry on axis-aligned boxes, independent of the project's code.

The simulated world and the planners both work on voxel grids; this module checks recorded
flights against the exact boxes of the map instead, so that a bug shared by the grid code and
the simulator cannot hide itself. Pure numpy: it imports nothing from ``planners``, ``hal`` or
``missiond``.

Why the segment check is exact: inside a box the depth (distance to the boundary) is the
minimum of six affine face distances, so along a segment a + t (b - a) it is a concave
piecewise-linear function of t. Its maximum over t in [0, 1] lies at an end or where two face
lines cross; evaluating it at those (at most 17) candidates gives the exact maximum, and a
positive maximum is the penetration (a non-positive one means the segment never enters the
open interior). Slab clipping discards the pairs that cannot enter before any of that runs.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

Point = tuple[float, float, float]
Box = tuple[Point, Point]
FloatArray = npt.NDArray[np.float64]

TOLERANCE_M = 1e-9
# rows of a (segments x boxes) block: bounds the memory of the vectorised checks (~10^6 pairs)
_PAIRS_PER_BLOCK = 1_000_000
# pairs of the six face lines (x-lo, y-lo, z-lo, x-hi, y-hi, z-hi) whose crossings are candidates
_LINE_PAIRS = np.array([(j, k) for j in range(6) for k in range(j + 1, 6)], dtype=np.int64)


def boxes_array(boxes: Iterable[Box] | npt.ArrayLike) -> FloatArray:
    """Boxes as an (m, 2, 3) array of [min, max] corners (an empty map gives (0, 2, 3))."""
    arr = np.asarray(boxes if isinstance(boxes, np.ndarray)
                     else list(boxes),  # type: ignore[arg-type]
                     dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2, 3), dtype=np.float64)
    arr = arr.reshape(-1, 2, 3)
    if np.any(arr[:, 1] <= arr[:, 0]):
        raise ValueError("every box needs min < max on every axis")
    return arr


# ---------------------------------------------------------------- points and spheres


def point_box_distance_m(p: Sequence[float], box: Box) -> float:
    """Euclidean distance from a point to the closed box (0 on or inside it)."""
    b = boxes_array([box])
    return float(points_boxes_distance_m(np.asarray([p], dtype=np.float64), b)[0, 0])


def point_box_depth_m(p: Sequence[float], box: Box) -> float:
    """Distance from a point inside the box to its nearest face (0 on or outside it)."""
    q = np.asarray(p, dtype=np.float64)
    lo, hi = np.asarray(box[0], dtype=np.float64), np.asarray(box[1], dtype=np.float64)
    return float(max(0.0, np.min(np.minimum(q - lo, hi - q))))


def points_boxes_distance_m(points: npt.ArrayLike, boxes: Iterable[Box] | npt.ArrayLike
                            ) -> FloatArray:
    """(n, m) distances from n points to m closed boxes."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    b = boxes_array(boxes)
    gap = np.maximum(np.maximum(b[None, :, 0] - p[:, None], p[:, None] - b[None, :, 1]), 0.0)
    return np.sqrt(np.sum(gap * gap, axis=2))


def sphere_collides(centre: Sequence[float], radius_m: float, boxes: Iterable[Box],
                    bounds_min: Sequence[float], bounds_max: Sequence[float]) -> str | None:
    """None when the ball of ``radius_m`` around ``centre`` meets no box (distance >= radius)
    and lies inside the map bounds, else one line naming the box or bound and the numbers."""
    c = np.asarray(centre, dtype=np.float64)
    b = boxes_array(boxes)
    if len(b):
        dist = points_boxes_distance_m(c[None], b)[0]
        i = int(np.argmin(dist))
        if dist[i] < radius_m - TOLERANCE_M:
            return (f"sphere {_fmt(c)} r={radius_m:.3f} m is {dist[i]:.4f} m from box {i} "
                    f"{_fmt(b[i, 0])}-{_fmt(b[i, 1])} (needs >= {radius_m:.3f} m)")
    lo = np.asarray(bounds_min, dtype=np.float64)
    hi = np.asarray(bounds_max, dtype=np.float64)
    for axis, name in enumerate("xyz"):
        if c[axis] < lo[axis] + radius_m - TOLERANCE_M:
            return (f"sphere {_fmt(c)} r={radius_m:.3f} m leaves bounds.min on {name}: "
                    f"{c[axis]:.4f} - {radius_m:.3f} < {lo[axis]:.4f}")
        if c[axis] > hi[axis] - radius_m + TOLERANCE_M:
            return (f"sphere {_fmt(c)} r={radius_m:.3f} m leaves bounds.max on {name}: "
                    f"{c[axis]:.4f} + {radius_m:.3f} > {hi[axis]:.4f}")
    return None


def spheres_violate(centres: npt.ArrayLike, radius_m: float, boxes: Iterable[Box] | npt.ArrayLike,
                    bounds_min: Sequence[float], bounds_max: Sequence[float]
                    ) -> npt.NDArray[np.bool_]:
    """(n,) True where ``sphere_collides`` would give a reason (vectorised over n centres)."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    b = boxes_array(boxes)
    lo = np.asarray(bounds_min, dtype=np.float64)
    hi = np.asarray(bounds_max, dtype=np.float64)
    bad = np.any((c < lo + radius_m - TOLERANCE_M) | (c > hi - radius_m + TOLERANCE_M), axis=1)
    if len(b) == 0 or len(c) == 0:
        return bad
    step = max(1, _PAIRS_PER_BLOCK // len(b))
    for s in range(0, len(c), step):
        d = points_boxes_distance_m(c[s : s + step], b)
        bad[s : s + step] |= np.any(d < radius_m - TOLERANCE_M, axis=1)
    return bad


# ---------------------------------------------------------------- segments and polylines


def _slab_clip(a: FloatArray, d: FloatArray, lo: FloatArray, hi: FloatArray
               ) -> tuple[FloatArray, FloatArray]:
    """Parameter interval [t0, t1] within [0, 1] where a + t d lies in the open box
    (empty when t1 <= t0). Shapes broadcast: a, d (..., 3), lo, hi (..., 3)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ta = (lo - a) / d
        tb = (hi - a) / d
    moving = d != 0.0
    inside = (a > lo) & (a < hi)
    enter = np.where(moving, np.minimum(ta, tb), np.where(inside, -np.inf, np.inf))
    leave = np.where(moving, np.maximum(ta, tb), np.where(inside, np.inf, -np.inf))
    t0 = np.maximum(np.max(enter, axis=-1), 0.0)
    t1 = np.minimum(np.min(leave, axis=-1), 1.0)
    return t0, t1


def _max_depth_on_interval(a: FloatArray, d: FloatArray, lo: FloatArray, hi: FloatArray,
                           t0: FloatArray, t1: FloatArray) -> FloatArray:
    """Exact max over t in [t0, t1] of the depth of a + t d in the box, for k pairs (k, 3)."""
    alpha = np.concatenate([a - lo, hi - a], axis=1)          # (k, 6) face distances at t=0
    beta = np.concatenate([d, -d], axis=1)                    # (k, 6) their slopes
    j, k = _LINE_PAIRS[:, 0], _LINE_PAIRS[:, 1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cross = (alpha[:, k] - alpha[:, j]) / (beta[:, j] - beta[:, k])   # (k, 15)
    cross = np.where(np.isfinite(cross), cross, t0[:, None])
    cand = np.concatenate([t0[:, None], t1[:, None], cross], axis=1)      # (k, 17)
    # a crossing outside the interval is replaced by its nearest end, which is also a candidate
    cand = np.clip(cand, t0[:, None], t1[:, None])
    depth = np.min(alpha[:, None, :] + beta[:, None, :] * cand[:, :, None], axis=2)
    return np.maximum(np.max(depth, axis=1), 0.0)


def _pairs(a: FloatArray, b: FloatArray, boxes: FloatArray, want_depth: bool
           ) -> tuple[FloatArray, FloatArray]:
    """(n,) max penetration and (n,) summed inside length of n segments over all boxes."""
    n = len(a)
    depth = np.zeros(n, dtype=np.float64)
    inside = np.zeros(n, dtype=np.float64)
    if n == 0 or len(boxes) == 0:
        return depth, inside
    d = b - a
    seg_lo, seg_hi = np.minimum(a, b), np.maximum(a, b)
    lo_all, hi_all = boxes[:, 0], boxes[:, 1]
    step = max(1, _PAIRS_PER_BLOCK // len(boxes))
    for s in range(0, n, step):
        sl = slice(s, s + step)
        # cheap pre-filter: the segment's bounding box must overlap the open box
        near = np.all((seg_lo[sl, None] < hi_all[None]) & (seg_hi[sl, None] > lo_all[None]),
                      axis=2)
        si, bi = np.nonzero(near)
        if len(si) == 0:
            continue
        si = si + s
        t0, t1 = _slab_clip(a[si], d[si], lo_all[bi], hi_all[bi])
        hit = t1 > t0
        if not np.any(hit):
            continue
        si, bi, t0, t1 = si[hit], bi[hit], t0[hit], t1[hit]
        np.add.at(inside, si, (t1 - t0) * np.linalg.norm(d[si], axis=1))
        if want_depth:
            pen = _max_depth_on_interval(a[si], d[si], lo_all[bi], hi_all[bi], t0, t1)
            np.maximum.at(depth, si, pen)
    return depth, inside


def segments_penetration_m(a: npt.ArrayLike, b: npt.ArrayLike,
                           boxes: Iterable[Box] | npt.ArrayLike) -> FloatArray:
    """(n,) exact max depth reached inside any box by each segment a[i]-b[i]."""
    pa = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    pb = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    return _pairs(pa, pb, boxes_array(boxes), want_depth=True)[0]


def segments_length_inside_m(a: npt.ArrayLike, b: npt.ArrayLike,
                             boxes: Iterable[Box] | npt.ArrayLike) -> FloatArray:
    """(n,) length of each segment inside box interiors (summed over boxes; overlapping boxes
    count twice, which only matters for reporting)."""
    pa = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    pb = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    return _pairs(pa, pb, boxes_array(boxes), want_depth=False)[1]


def segment_box_penetration_m(a: Sequence[float], b: Sequence[float], box: Box) -> float:
    """Exact max depth (distance to the box boundary) of any point of segment a-b inside the
    box; 0 when the segment does not enter the open interior."""
    return float(segments_penetration_m([a], [b], [box])[0])


def _polyline_segments(points: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p[:-1], p[1:]


def polyline_penetration_m(points: npt.ArrayLike, boxes: Iterable[Box] | npt.ArrayLike) -> float:
    """Max penetration of a polyline (e.g. reel -> wraps -> UAV) into any box."""
    a, b = _polyline_segments(points)
    pen = segments_penetration_m(a, b, boxes)
    return float(pen.max()) if len(pen) else 0.0


def polyline_length_inside_m(points: npt.ArrayLike, boxes: Iterable[Box] | npt.ArrayLike
                             ) -> float:
    """Total length of a polyline inside box interiors, for reporting how bad a breach is."""
    a, b = _polyline_segments(points)
    return float(segments_length_inside_m(a, b, boxes).sum())


# ---------------------------------------------------------------- run logs


def parse_true_contacts(cell: str) -> list[Point]:
    """The run log's ``true_contacts`` cell: ``"x y z|x y z|..."``, empty when straight."""
    out: list[Point] = []
    text = (cell or "").strip()
    if not text:
        return out
    for part in text.split("|"):
        vals = [float(v) for v in part.split()]
        if len(vals) != 3:
            raise ValueError(f"true_contacts: expected 'x y z', got '{part}'")
        out.append((vals[0], vals[1], vals[2]))
    return out


def check_run_log(csv_text: str, boxes: Iterable[Box] | npt.ArrayLike,
                  bounds_min: Sequence[float], bounds_max: Sequence[float],
                  radius_m: float, reel_m: Sequence[float], *,
                  tether_tolerance_m: float = 1e-6) -> dict[str, object]:
    """Check every recorded sample: the tether polyline reel -> true_contacts -> UAV must not
    enter a box, and the UAV sphere must stay clear of boxes and inside the bounds.

    Returns ``rows``, ``max_tether_penetration_m``, ``sphere_violations`` (rows),
    ``first_violation`` (one line, or None; a tether counts when deeper than
    ``tether_tolerance_m``), ``collision_rows`` (rows with ``collision`` 1), and for reports
    ``max_tether_length_inside_m`` and ``max_tether_length_m`` (the polyline's length).
    """
    b = boxes_array(boxes)
    reel = np.asarray(reel_m, dtype=np.float64).reshape(3)
    reader = csv.DictReader(io.StringIO(csv_text))
    times: list[float] = []
    uav: list[Point] = []
    seg_a: list[FloatArray] = []
    seg_b: list[FloatArray] = []
    seg_row: list[int] = []
    collisions = 0
    for row in reader:
        if not row.get("t_s", "").strip():
            continue
        i = len(times)
        times.append(float(row["t_s"]))
        p = (float(row["true_x"]), float(row["true_y"]), float(row["true_z"]))
        uav.append(p)
        chain = np.asarray([reel, *parse_true_contacts(row.get("true_contacts", "")), p])
        seg_a.append(chain[:-1])
        seg_b.append(chain[1:])
        seg_row.extend([i] * (len(chain) - 1))
        if (row.get("collision") or "0").strip() not in ("", "0"):
            collisions += 1
    n = len(times)
    result: dict[str, object] = {
        "rows": n, "max_tether_penetration_m": 0.0, "sphere_violations": 0,
        "first_violation": None, "collision_rows": collisions,
        "max_tether_length_inside_m": 0.0, "max_tether_length_m": 0.0,
    }
    if n == 0:
        return result
    a = np.concatenate(seg_a)
    bb = np.concatenate(seg_b)
    rows = np.asarray(seg_row, dtype=np.int64)
    pen_seg, inside_seg = _pairs(a, bb, b, want_depth=True)
    pen = np.zeros(n)
    np.maximum.at(pen, rows, pen_seg)
    inside = np.zeros(n)
    np.add.at(inside, rows, inside_seg)
    length = np.zeros(n)
    np.add.at(length, rows, np.linalg.norm(bb - a, axis=1))
    bad_sphere = spheres_violate(np.asarray(uav), radius_m, b, bounds_min, bounds_max)
    result["max_tether_penetration_m"] = float(pen.max())
    result["max_tether_length_inside_m"] = float(inside.max())
    result["max_tether_length_m"] = float(length.max())
    result["sphere_violations"] = int(bad_sphere.sum())
    bad_tether = pen > tether_tolerance_m
    first = np.flatnonzero(bad_sphere | bad_tether)
    if len(first):
        i = int(first[0])
        if bad_sphere[i]:
            why = sphere_collides(uav[i], radius_m, b,  # type: ignore[arg-type]
                                  bounds_min, bounds_max)
            result["first_violation"] = f"row {i + 1} t={times[i]:.3f} s: {why}"
        else:
            result["first_violation"] = (
                f"row {i + 1} t={times[i]:.3f} s: tether enters an obstacle {pen[i]:.4f} m deep "
                f"({inside[i]:.4f} m of it inside), UAV at {_fmt(uav[i])}")
    return result


def _fmt(p: Sequence[float] | FloatArray) -> str:
    return "(" + ", ".join(f"{float(v):.3f}" for v in p) + ")"
