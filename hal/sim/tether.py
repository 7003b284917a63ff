"""A physical tether for the simulated world: a taut string from the reel that wraps on obstacle
box edges and unwraps by its own geometry.

Written independently of the planners' contact code (``planners.contact``): the string only
knows the obstacle boxes. It never passes through a box, by construction: every change of the
string is a sweep, and the first box edge a sweep meets becomes a wrap point.

* UAV motion p0 -> p1: the free segment (top wrap point -> UAV) sweeps the triangle
  (top, p0, p1); the first edge crossing it is where the string first touches; the sweep goes
  on around the new wrap point (several edges can be met in one step, no limit but a guard).
  A segment moving with one end fixed outside every box can only start to cut a box through
  one of its edges (the other end is the UAV, whose body the world keeps out of the boxes).
* Release: a wrap point goes when the string bends the other way around its edge by more than
  ``RELEASE_SIN`` (hysteresis: the string leaves an edge only once it has really turned away,
  so a UAV hovering where the string is straight does not chatter). The string then slides
  from (prev, wrap, UAV) to (prev, UAV): that triangle is swept too, from prev.
* Slip: a wrap point moves along its edge only when the two triangles its neighbouring
  segments sweep meet no other edge and no bend flips; otherwise the slip step is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from hal.sim.geometry import small_scene
from planners.grid import EDGES_PER_BOX, Box, box_edges
from planners.jit import kernel
from planners.segments import nearest_segment_point

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float, float]

# Sweep parameter below which an edge crossing is the wrap we already sit on.
_A_EPS = 1e-7
_T_START = 1e-6


@kernel(nogil=True)
def _first_edge_crossing(
    c: FloatArray, p0: FloatArray, p1: FloatArray, e0: FloatArray, e1: FloatArray, skip: int,
    skip2: int, released: int,
) -> tuple[int, float, float]:
    """Earliest edge crossing the swept triangle (c, p0, p1).

    Solves ``a (p0 - c) + b (p1 - p0) - u (e1 - e0) = e0 - c`` for each edge; the edge point
    lies on the string at sweep fraction t = b / a when 0 < a <= 1, 0 <= b <= a, 0 <= u <= 1.
    ``skip`` and ``skip2`` are the edges the segment's fixed end sits on. Returns (edge index
    or -1, t, u)."""
    best = -1
    best_t = 2.0
    best_u = 0.0
    v1x, v1y, v1z = p0[0] - c[0], p0[1] - c[1], p0[2] - c[2]
    v2x, v2y, v2z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    for i in range(e0.shape[0]):
        if i == skip or i == skip2:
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


# ---------------------------------------------------------------- plain-float form (small scenes)
#
# The kernel's loop in plain Python floats, for a scene of a few boxes: numpy costs ~50 us a
# call on 12 edges whatever it finds, a Python loop a few microseconds once most edges are
# skipped unseen. An edge is skipped when its bounding box and the swept triangle's, widened
# by ``_BOX_MARGIN_M``, are apart on an axis. That is exact, not a heuristic: a crossing the
# kernel accepts is a point P = c + a v1 + b v2 with 0 <= b <= a <= 1 (a convex combination of
# c, p0, p1: in the triangle's box) and a point Q = e0 + u (e1 - e0), u in [0, 1] (in the
# edge's box), |P - Q| being the rounding residual of the kernel's Cramer solve; boxes apart by
# more than the margin would need a residual above it. For an edge along axis k (all of a box
# scene's) the solve is the 2 x 2 one across k, whose residual is at most ~3e-15 D^3 / |n_k|
# (D: the extent of the triangle's and the edges' boxes together, n = v1 x v2); the skip is
# only taken where |n_k| >= ``_SKIP_COND`` D^3 (+ a D^2 term for tiny scenes), which bounds
# the residual by ~3e-8 m, 30 times under the margin. A thinner triangle, any edge not along
# an axis and any non-finite input run the kernel's expressions on every edge.
_BOX_MARGIN_M = 1e-6
_SKIP_COND = 1e-7


@dataclass(frozen=True, slots=True)
class EdgeTable:
    """Edges as plain floats for ``first_edge_crossing_scalar``: per edge its start, the
    kernel's ``-(e1 - e0)``, its bounding box and its axis (0, 1, 2; -1 when it does not lie
    along one, which is never skipped), and the bounding box of them all."""

    rows: tuple[tuple[float, float, float, float, float, float, float, float, float, float,
                      float, float, int], ...]
    lo: Point
    hi: Point
    aligned: bool  # every edge lies along an axis (a box scene's do)


def edge_table(e0: FloatArray, e1: FloatArray) -> EdgeTable:
    """``EdgeTable`` of the edges ``e0[i] -> e1[i]`` ((n, 3) arrays)."""
    rows = []
    for s, e in zip(e0.tolist(), e1.tolist(), strict=True):
        d = [e[k] - s[k] for k in range(3)]
        along = [k for k in range(3) if d[k] != 0.0]
        axis = along[0] if len(along) == 1 else -1
        lo = [min(s[k], e[k]) for k in range(3)]
        hi = [max(s[k], e[k]) for k in range(3)]
        rows.append((s[0], s[1], s[2], -d[0], -d[1], -d[2], lo[0], lo[1], lo[2], hi[0], hi[1],
                     hi[2], axis))
    if not rows:
        return EdgeTable((), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True)
    lo_all = e0.min(axis=0).tolist(), e1.min(axis=0).tolist()
    hi_all = e0.max(axis=0).tolist(), e1.max(axis=0).tolist()
    lo_pt = tuple(min(a, b) for a, b in zip(*lo_all, strict=True))
    hi_pt = tuple(max(a, b) for a, b in zip(*hi_all, strict=True))
    return EdgeTable(tuple(rows), (lo_pt[0], lo_pt[1], lo_pt[2]), (hi_pt[0], hi_pt[1], hi_pt[2]),
                     all(r[12] >= 0 for r in rows))


def first_edge_crossing_scalar(
    c: FloatArray, p0: FloatArray, p1: FloatArray, table: EdgeTable, skip: int, skip2: int,
    released: int,
) -> tuple[int, float, float]:
    """``_first_edge_crossing`` in plain floats over ``table`` (``edge_table(e0, e1)``): the
    kernel's expressions in its order (the same bits) on every edge but those whose bounding
    box the swept triangle's misses (see above: they cannot cross)."""
    cx, cy, cz = c.tolist()
    p0x, p0y, p0z = p0.tolist()
    p1x, p1y, p1z = p1.tolist()
    v1x, v1y, v1z = p0x - cx, p0y - cy, p0z - cz
    v2x, v2y, v2z = p1x - p0x, p1y - p0y, p1z - p0z
    m = _BOX_MARGIN_M
    lox, loy, loz = min(cx, p0x, p1x) - m, min(cy, p0y, p1y) - m, min(cz, p0z, p1z) - m
    hix, hiy, hiz = max(cx, p0x, p1x) + m, max(cy, p0y, p1y) + m, max(cz, p0z, p1z) + m
    (alx, aly, alz), (ahx, ahy, ahz) = table.lo, table.hi
    extent = max(max(hix, ahx) - min(lox, alx), max(hiy, ahy) - min(loy, aly),
                 max(hiz, ahz) - min(loz, alz))
    cond = _SKIP_COND * extent * extent * extent + 1e-13 * extent * extent
    if math.isfinite(cond + cx + cy + cz + p0x + p0y + p0z + p1x + p1y + p1z):
        thick = (abs(v1y * v2z - v1z * v2y) >= cond, abs(v1z * v2x - v1x * v2z) >= cond,
                 abs(v1x * v2y - v1y * v2x) >= cond)
    else:
        thick = (False, False, False)
    if table.aligned and thick[0] and thick[1] and thick[2] and (
            hix < alx or lox > ahx or hiy < aly or loy > ahy or hiz < alz or loz > ahz):
        return -1, 2.0, 0.0  # clear of every edge's box: of the box around them all
    best = -1
    best_t = 2.0
    best_u = 0.0
    for i, (e0x, e0y, e0z, v3x, v3y, v3z, elx, ely, elz, ehx, ehy, ehz, axis) in enumerate(
            table.rows):
        if i == skip or i == skip2:
            continue
        if axis >= 0 and thick[axis] and (
                hix < elx or lox > ehx or hiy < ely or loy > ehy or hiz < elz or loz > ehz):
            continue
        rx, ry, rz = e0x - cx, e0y - cy, e0z - cz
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
        if i == released and t < _T_START:
            continue
        if t < best_t:
            best_t = t
            best = i
            best_u = u
    return best, best_t, best_u


# Release when the string bends back around its edge by more than this (sine of the angle).
RELEASE_SIN = 0.01
_SWEEP_GUARD = 64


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
        self._set_edges(boxes)
        self._static_m = 0.0
        self.wraps: list[WrapPoint] = []
        self.uav_m = np.asarray(uav_m, dtype=np.float64).copy()
        self.formed = 0
        self.relaxed = 0
        self.slips_refused = 0
        self.guard_hits = 0  # sweeps cut short by the guard (should stay 0)
        self._released = -1  # edge released in the previous step
        self._released_reel = -1  # the same at the reel end (``move_reel``)

    def _set_edges(self, boxes: tuple[Box, ...] | list[Box], before: bool | None = None) -> None:
        self.edge_start_m, self.edge_end_m = box_edges(boxes)
        # the plain-float crossing for small scenes (no numba in a fresh process), decided here
        self._small = small_scene(len(self.edge_start_m) // EDGES_PER_BOX, before=before)
        self._table: EdgeTable | None = None  # made when the plain-float form first runs
        d = self.edge_end_m - self.edge_start_m
        n = np.linalg.norm(d, axis=1, keepdims=True) if len(d) else np.ones((0, 1))
        self._edge_dir = d / np.where(n > 0.0, n, 1.0)
        self._edge_len = n[:, 0] if len(d) else np.zeros(0)

    def replace_boxes(self, boxes: tuple[Box, ...] | list[Box], *, snap_m: float = 1e-6
                      ) -> int:
        """The obstacles change (a map update at run time): the string wraps on the new
        boxes' edges from now on. A wrap stays where an edge of the new boxes passes through
        its point (within ``snap_m``); one with none is released, as what it bent around is
        gone. Returns the number released."""
        self._set_edges(boxes, before=self._small)
        kept: list[WrapPoint] = []
        for w in self.wraps:
            near = nearest_segment_point(w.point_m, self.edge_start_m, self.edge_end_m, snap_m)
            if near is not None:
                kept.append(replace(w, edge_index=near[0]))
        released = len(self.wraps) - len(kept)
        self.wraps = kept
        self.relaxed += released
        self._released = -1
        self._update_static()
        return released

    # ------------------------------------------------------------ geometry queries

    def points(self) -> list[FloatArray]:
        """Reel, wrap points (the true contact stack, reel first)."""
        return [self.reel_m, *[w.point_m for w in self.wraps]]

    def polyline_m(self) -> FloatArray:
        """The whole string, reel -> wraps -> UAV, as an (n, 3) array."""
        return np.asarray([*self.points(), self.uav_m], dtype=np.float64)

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

    def _below(self, n: int) -> FloatArray:
        """The point before wrap n on the string (the reel for the first)."""
        return self.wraps[n - 1].point_m if n >= 1 else self.reel_m

    def _edge_of(self, n: int) -> int:
        return self.wraps[n].edge_index if 0 <= n < len(self.wraps) else -1

    # ------------------------------------------------------------ motion

    def move_uav(self, p1_m: FloatArray) -> None:
        """Move the UAV end to ``p1_m``: sweep the free segment (wrapping on the edges it
        meets), then release the top wraps the string has turned away from (each release
        swept as well)."""
        p1 = np.array(p1_m, dtype=np.float64)  # own copy: callers may reuse theirs
        formed0, relaxed0 = self.formed, self.relaxed
        released = self._released
        self._released = -1
        self._sweep(self.uav_m, p1, released)
        self.uav_m = p1
        while self.wraps:
            n = len(self.wraps) - 1
            w = self.wraps[n]
            prev = self._below(n)
            if _bend(prev, w.point_m, p1, self._edge_dir[w.edge_index]) * w.sign > -RELEASE_SIN:
                break
            self.wraps.pop()
            self.relaxed += 1
            self._released = w.edge_index
            # the string slides from (prev, w, UAV) to (prev, UAV): the far end of the segment
            # from prev moves from w to the UAV
            self._sweep(w.point_m, p1, w.edge_index)
        if self.formed != formed0 or self.relaxed != relaxed0:
            self._update_static()

    def move_reel(self, r1_m: npt.ArrayLike) -> None:
        """Move the reel end to ``r1_m`` (a ground robot drives it), the UAV where it is: the
        first segment (reel -> first wrap, or the UAV) sweeps, wrapping on the edges it meets
        (new wraps at the bottom of the stack), and the bottom wraps the string has turned
        away from are released, each release swept. The same string seen from the other end:
        ``move_uav`` on the reversed string (a turn's sign flips with the direction)."""
        rev = self._reversed(self.uav_m, self.reel_m, self._released_reel)
        rev.move_uav(np.asarray(r1_m, dtype=np.float64))
        self.reel_m = rev.uav_m
        self.wraps = [replace(w, sign=-w.sign) for w in reversed(rev.wraps)]
        self.formed += rev.formed
        self.relaxed += rev.relaxed
        self.guard_hits += rev.guard_hits
        self._released_reel = rev._released
        self._update_static()

    def _reversed(self, reel_m: FloatArray, uav_m: FloatArray, released: int
                  ) -> PhysicalTether:
        rev = PhysicalTether.__new__(PhysicalTether)
        rev.reel_m = np.asarray(reel_m, dtype=np.float64).copy()
        rev.edge_start_m, rev.edge_end_m = self.edge_start_m, self.edge_end_m
        rev._edge_dir, rev._edge_len = self._edge_dir, self._edge_len
        rev._small, rev._table = self._small, self._table
        rev.wraps = [replace(w, sign=-w.sign) for w in reversed(self.wraps)]
        rev.uav_m = np.asarray(uav_m, dtype=np.float64).copy()
        rev.formed = rev.relaxed = rev.slips_refused = rev.guard_hits = 0
        rev._released = released
        rev._released_reel = -1
        rev._static_m = 0.0
        rev._update_static()
        return rev

    def _crossing(self, c: FloatArray, p0: FloatArray, p1: FloatArray, skip: int, skip2: int,
                  released: int) -> tuple[int, float, float]:
        """The first edge the triangle (c, p0, p1) sweeps across (``_first_edge_crossing``),
        in plain floats in a small scene (no numba in a fresh process), else the kernel."""
        if self._small:
            if self._table is None:
                self._table = edge_table(self.edge_start_m, self.edge_end_m)
            return first_edge_crossing_scalar(c, p0, p1, self._table, skip, skip2, released)
        return _first_edge_crossing(c, p0, p1, self.edge_start_m, self.edge_end_m, skip, skip2,
                                    released)

    def _sweep(self, start_m: FloatArray, end_m: FloatArray, released: int) -> None:
        """The free segment's far end moves from ``start_m`` to ``end_m`` (the top fixed):
        push a wrap at each edge it meets, in sweep order."""
        if len(self.edge_start_m) == 0:
            return
        start = start_m
        for _ in range(_SWEEP_GUARD):
            top = self.top_m()
            n = len(self.wraps) - 1
            # the top's own edge passes through the fixed end; every other edge counts
            idx, t, u = self._crossing(top, start, end_m, self._edge_of(n), -1, released)
            if idx < 0:
                return
            q = self.edge_start_m[idx] + u * (self.edge_end_m[idx] - self.edge_start_m[idx])
            e = self._edge_dir[idx]
            sign = float(np.dot(np.cross(q - top, end_m - start), e))
            if sign == 0.0:
                return
            self.wraps.append(
                WrapPoint(point_m=q.copy(), edge_index=idx, sign=math.copysign(1.0, sign),
                          formed_m=q.copy())
            )
            self.formed += 1
            released = -1
            start = start + t * (end_m - start)
        self.guard_hits += 1

    def restore(self, contacts_m: list[Point] | tuple[Point, ...], *, snap_m: float = 0.05
                ) -> int:
        """Wrap the string on the given contact points (reel excluded, in order), as a tether
        already wrapped when the simulation starts (a daemon restarted mid-flight). Each goes
        on its nearest box edge within ``snap_m``; the bend there sets its sign. Returns the
        number restored (it stops at the first point with no edge near)."""
        self.wraps = []
        for i, cp in enumerate(contacts_m):
            p = np.asarray(cp, dtype=np.float64)
            near = nearest_segment_point(p, self.edge_start_m, self.edge_end_m, snap_m)
            if near is None:
                break
            k, q = near
            prev = self.top_m()
            nxt = (np.asarray(contacts_m[i + 1], dtype=np.float64) if i + 1 < len(contacts_m)
                   else self.uav_m)
            b = _bend(prev, q, nxt, self._edge_dir[k])
            self.wraps.append(WrapPoint(point_m=q.copy(), edge_index=k,
                                        sign=1.0 if b >= 0.0 else -1.0, formed_m=q.copy()))
        self._update_static()
        return len(self.wraps)

    def slip(self, rng: np.random.Generator, step_std_m: float, max_slip_m: float) -> None:
        """Contact-point slip: each wrap point random-walks along its edge, bounded, and stays
        on the edge segment. A step is refused when a neighbouring segment would sweep across
        another edge or a bend would flip (the string cannot slide through an obstacle)."""
        if step_std_m <= 0.0 or not self.wraps:
            return
        moved = False
        for n, w in enumerate(self.wraps):
            k = w.edge_index
            e = self._edge_dir[k]
            f = w.formed_m
            s = (float((w.point_m[0] - f[0]) * e[0] + (w.point_m[1] - f[1]) * e[1]
                       + (w.point_m[2] - f[2]) * e[2]) + float(rng.normal(0.0, step_std_m)))
            s = max(-max_slip_m, min(max_slip_m, s))
            a = self.edge_start_m[k]
            u = float((f[0] - a[0]) * e[0] + (f[1] - a[1]) * e[1] + (f[2] - a[2]) * e[2]) + s
            u = max(0.0, min(float(self._edge_len[k]), u))
            new = a + u * e
            if self._slip_allowed(n, new):
                w.point_m = new
                moved = True
            else:
                self.slips_refused += 1
        if moved:
            self._update_static()

    def _slip_allowed(self, n: int, new_m: FloatArray) -> bool:
        w = self.wraps[n]
        old = w.point_m
        prev = self._below(n)
        nxt = self.wraps[n + 1].point_m if n + 1 < len(self.wraps) else self.uav_m
        for anchor, other in ((prev, n - 1), (nxt, n + 1)):
            idx, _, _ = self._crossing(anchor, old, new_m, w.edge_index, self._edge_of(other),
                                       -1)
            if idx >= 0:
                return False
        # no bend may flip: this wrap's, and the neighbours' whose segments move
        if _bend(prev, new_m, nxt, self._edge_dir[w.edge_index]) * w.sign <= 0.0:
            return False
        if n >= 1:
            b = self.wraps[n - 1]
            if _bend(self._below(n - 1), b.point_m, new_m,
                     self._edge_dir[b.edge_index]) * b.sign <= 0.0:
                return False
        if n + 1 < len(self.wraps):
            c = self.wraps[n + 1]
            after = self.wraps[n + 2].point_m if n + 2 < len(self.wraps) else self.uav_m
            if _bend(new_m, c.point_m, after, self._edge_dir[c.edge_index]) * c.sign <= 0.0:
                return False
        return True


def _bend(a: FloatArray, b: FloatArray, p: FloatArray, e: FloatArray) -> float:
    """Sine of the string's turn at b around edge direction e: ((b - a) x (p - b)) . e
    over the two lengths (0 when either segment is degenerate)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = p[0] - b[0], p[1] - b[1], p[2] - b[2]
    den = math.sqrt((ux * ux + uy * uy + uz * uz) * (vx * vx + vy * vy + vz * vz))
    if den <= 1e-15:
        return 0.0
    return float((uy * vz - uz * vy) * e[0] + (uz * vx - ux * vz) * e[1]
                 + (ux * vy - uy * vx) * e[2]) / den
