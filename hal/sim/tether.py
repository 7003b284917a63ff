"""A physical tether for the simulated world: a taut string from the reel that wraps on obstacle
box edges and unwraps by its own geometry.

Written independently of the planners' contact code (``planners.contact``): the string only
knows the obstacle boxes. Each step the UAV moves from ``p0`` to ``p1``; the last free segment
(top wrap point -> UAV) sweeps the triangle (top, p0, p1). The first box edge that crosses that
triangle is where the string first touches, and a wrap point is inserted there. A wrap point is
removed when the string no longer bends around its edge: the sign of the turn
``((b - a) x (p - b)) . e`` at wrap point b (previous point a, edge direction e) flips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from planners.grid import Box

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float, float]

# Sweep parameter below which an edge crossing is the wrap we already sit on.
_A_EPS = 1e-7
_T_START = 1e-6


def box_edges(boxes: tuple[Box, ...] | list[Box]) -> tuple[FloatArray, FloatArray]:
    """The 12 edges of every box as two (n, 3) arrays of end points."""
    starts: list[list[float]] = []
    ends: list[list[float]] = []
    for b in boxes:
        lo, hi = b.min_m, b.max_m
        for axis in range(3):
            o1, o2 = [k for k in range(3) if k != axis]
            for v1 in (lo[o1], hi[o1]):
                for v2 in (lo[o2], hi[o2]):
                    s = [0.0, 0.0, 0.0]
                    s[o1], s[o2], s[axis] = v1, v2, lo[axis]
                    e = list(s)
                    e[axis] = hi[axis]
                    starts.append(s)
                    ends.append(e)
    if not starts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.asarray(starts, dtype=np.float64), np.asarray(ends, dtype=np.float64)


@numba.njit(cache=True, nogil=True)
def _first_edge_crossing(
    c: FloatArray, p0: FloatArray, p1: FloatArray, e0: FloatArray, e1: FloatArray, skip: int,
    released: int,
) -> tuple[int, float, float]:
    """Earliest edge crossing the swept triangle (c, p0, p1).

    Solves ``a (p0 - c) + b (p1 - p0) - u (e1 - e0) = e0 - c`` for each edge; the edge point
    lies on the string at sweep fraction t = b / a when 0 < a <= 1, 0 <= b <= a, 0 <= u <= 1.
    Returns (edge index or -1, t, u)."""
    best = -1
    best_t = 2.0
    best_u = 0.0
    v1x, v1y, v1z = p0[0] - c[0], p0[1] - c[1], p0[2] - c[2]
    v2x, v2y, v2z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    for i in range(e0.shape[0]):
        if i == skip:
            continue
        v3x, v3y, v3z = -(e1[i, 0] - e0[i, 0]), -(e1[i, 1] - e0[i, 1]), -(e1[i, 2] - e0[i, 2])
        rx, ry, rz = e0[i, 0] - c[0], e0[i, 1] - c[1], e0[i, 2] - c[2]
        det = (
            v1x * (v2y * v3z - v2z * v3y)
            - v2x * (v1y * v3z - v1z * v3y)
            + v3x * (v1y * v2z - v1z * v2y)
        )
        if abs(det) < 1e-14:
            continue
        a = (
            rx * (v2y * v3z - v2z * v3y)
            - v2x * (ry * v3z - rz * v3y)
            + v3x * (ry * v2z - rz * v2y)
        ) / det
        b = (
            v1x * (ry * v3z - rz * v3y)
            - rx * (v1y * v3z - v1z * v3y)
            + v3x * (v1y * rz - v1z * ry)
        ) / det
        u = (
            v1x * (v2y * rz - v2z * ry)
            - v2x * (v1y * rz - v1z * ry)
            + rx * (v1y * v2z - v1z * v2y)
        ) / det
        if a <= _A_EPS or a > 1.0 or u < 0.0 or u > 1.0 or b < 0.0 or b > a:
            continue
        t = b / a
        # a crossing at the very start of the sweep on the edge just released is the string
        # leaving it, not meeting it
        if i == released and t < _T_START:
            continue
        if t < best_t:
            best_t = t
            best = i
            best_u = u
    return best, best_t, best_u


@dataclass(slots=True)
class WrapPoint:
    """A point where the string bends around a box edge."""

    point_m: FloatArray
    edge_index: int
    sign: float          # sign of the turn around the edge when it formed
    formed_m: FloatArray  # where it first touched (slip is measured from here)


class PhysicalTether:
    """The string reel -> wrap points -> UAV. Mutable; owned by ``SimWorld``."""

    def __init__(
        self, reel_m: Point, boxes: tuple[Box, ...] | list[Box], uav_m: npt.ArrayLike
    ) -> None:
        self.reel_m = np.asarray(reel_m, dtype=np.float64)
        self.edge_start_m, self.edge_end_m = box_edges(boxes)
        d = self.edge_end_m - self.edge_start_m
        n = np.linalg.norm(d, axis=1, keepdims=True) if len(d) else np.ones((0, 1))
        self._edge_dir = d / np.where(n > 0.0, n, 1.0)
        self._edge_len = n[:, 0] if len(d) else np.zeros(0)
        self._static_m = 0.0
        self.wraps: list[WrapPoint] = []
        self.uav_m = np.asarray(uav_m, dtype=np.float64).copy()
        self.formed = 0
        self.relaxed = 0
        self._released = -1  # edge released in the previous step

    # ------------------------------------------------------------ geometry queries

    def points(self) -> list[FloatArray]:
        """Reel, wrap points (the true contact stack, reel first)."""
        return [self.reel_m, *[w.point_m for w in self.wraps]]

    def top_m(self) -> FloatArray:
        return self.wraps[-1].point_m if self.wraps else self.reel_m

    def static_length_m(self) -> float:
        return self._static_m

    def _update_static(self) -> None:
        pts = self.points()
        self._static_m = float(sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:],
                                                                    strict=True)))

    def length_m(self) -> float:
        return self.static_length_m() + float(np.linalg.norm(self.uav_m - self.top_m()))

    def edge_direction(self, index: int) -> FloatArray:
        return np.asarray(self._edge_dir[index], dtype=np.float64)

    # ------------------------------------------------------------ motion

    def move_uav(self, p1_m: FloatArray) -> None:
        """Move the UAV end to ``p1_m``: unwrap where the turn sign flipped, then wrap on the
        first edges the free segment sweeps across."""
        p0 = self.uav_m
        p1 = np.array(p1_m, dtype=np.float64)  # own copy: callers may reuse theirs
        unwrapped = False
        formed0, relaxed0 = self.formed, self.relaxed
        released = self._released
        self._released = -1
        while self.wraps:
            w = self.wraps[-1]
            prev = self.wraps[-2].point_m if len(self.wraps) >= 2 else self.reel_m
            if _turn(prev, w.point_m, p1, self._edge_dir[w.edge_index]) * w.sign > 0.0:
                break
            self._released = self.wraps.pop().edge_index
            self.relaxed += 1
            unwrapped = True
        start = p0
        for _ in range(4):  # several edges can be met within one step
            # the step that unwrapped swept back across the released edge: no new wrap in it
            if len(self.edge_start_m) == 0 or unwrapped:
                break
            top = self.top_m()
            skip = self.wraps[-1].edge_index if self.wraps else -1
            idx, t, u = _first_edge_crossing(
                top, start, p1, self.edge_start_m, self.edge_end_m, skip, released
            )
            if idx < 0:
                break
            q = self.edge_start_m[idx] + u * (self.edge_end_m[idx] - self.edge_start_m[idx])
            e = self.edge_direction(idx)
            sign = float(np.dot(np.cross(q - top, p1 - start), e))
            if sign == 0.0:
                break
            self.wraps.append(
                WrapPoint(point_m=q.copy(), edge_index=idx, sign=math.copysign(1.0, sign),
                          formed_m=q.copy())
            )
            self.formed += 1
            start = start + t * (p1 - start)
        self.uav_m = p1
        if self.formed != formed0 or self.relaxed != relaxed0:
            self._update_static()

    def slip(self, rng: np.random.Generator, step_std_m: float, max_slip_m: float) -> None:
        """Contact-point slip: each wrap point random-walks along its edge, bounded, and stays
        on the edge segment."""
        if step_std_m <= 0.0 or not self.wraps:
            return
        for w in self.wraps:
            k = w.edge_index
            e = self._edge_dir[k]
            f = w.formed_m
            s = (float((w.point_m[0] - f[0]) * e[0] + (w.point_m[1] - f[1]) * e[1]
                       + (w.point_m[2] - f[2]) * e[2]) + float(rng.normal(0.0, step_std_m)))
            s = max(-max_slip_m, min(max_slip_m, s))
            a = self.edge_start_m[k]
            u = float((f[0] - a[0]) * e[0] + (f[1] - a[1]) * e[1] + (f[2] - a[2]) * e[2]) + s
            u = max(0.0, min(float(self._edge_len[k]), u))
            w.point_m = a + u * e
        self._update_static()


def _turn(a: FloatArray, b: FloatArray, p: FloatArray, e: FloatArray) -> float:
    """((b - a) x (p - b)) . e: the sign of the string's turn around edge direction e at b."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    return float((uy * vz - uz * vy) * e[0] + (uz * vx - ux * vz) * e[1]
                 + (ux * vy - uy * vx) * e[2])
