"""Where the real tether touches, estimated from what the sensors and the map say.

The executor's position estimate hangs off the top contact point, so it must know the contact
stack the tether really has, not the one the plan expected at a waypoint index. This tracker
follows the *estimated* string reel -> contacts -> UAV over the map's box edges, the way a
taut string behaves: between two estimates the free segment (top -> UAV) sweeps a triangle;
the first map edge crossing it is where the tether touched (pushed at the measured point on
that edge, so the contact's height comes from sensing, not from the plan); a contact is
released once the string has turned away from its edge by more than ``release_sin``
(hysteresis: no chatter while the tether runs straight past an edge). The plan is the prior:
it gives the stack to start from (``reset``) and the executor falls back to its stacks when
the map has no boxes (a voxel-only map has no edges to wrap on).

Vectorised over edges (numpy, pre-filtered by bounding box): the robot side is written apart
from the simulated world's tether (``hal.sim.tether``), which it must not share.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planners.grid import EDGES_PER_BOX
from planners.segments import nearest_segment_point

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float, float]
# Position of the UAV for a given contact stack (the executor's estimate from the reading).
_Estimator = Callable[[tuple[Point, ...]], FloatArray]

RELEASE_SIN = 0.01
_GUARD = 16


@dataclass(frozen=True, slots=True)
class TrackedContact:
    point_m: Point
    edge: int      # index into the map's edge list; -1: not on a known edge (held as given)
    sign: float    # sign of the string's turn around the edge when it formed


@dataclass(frozen=True, slots=True)
class StackChange:
    kind: str      # "push" | "pop"
    contact: TrackedContact


class ContactTracker:
    """The estimated contact stack over a map's box edges (``edges_m``: two (n, 3) arrays,
    as ``planners.grid.box_edges`` writes them: twelve per box, in turn)."""

    def __init__(self, reel_m: Point, edges_m: tuple[FloatArray, FloatArray],
                 *, release_sin: float = RELEASE_SIN, snap_m: float = 0.05) -> None:
        self.reel_m = reel_m
        self.e0 = np.asarray(edges_m[0], dtype=np.float64)
        self.e1 = np.asarray(edges_m[1], dtype=np.float64)
        d = self.e1 - self.e0
        n = np.linalg.norm(d, axis=1, keepdims=True)
        self.dir = d / np.where(n > 0.0, n, 1.0)
        # each edge's box: a crossing wraps the edge only when the string turns towards it
        boxes = _edge_boxes(self.e0, self.e1)
        self.box_lo: FloatArray | None = boxes[0] if boxes is not None else None
        self.box_hi: FloatArray | None = boxes[1] if boxes is not None else None
        self.lo = np.minimum(self.e0, self.e1)
        self.hi = np.maximum(self.e0, self.e1)
        # plain floats for the sweep of every step (numpy's per-call overhead dominates on a
        # few edges): per edge its start, end and bounding box
        self._rows = [(*a, *b, *lo, *hi) for a, b, lo, hi in
                      zip(self.e0.tolist(), self.e1.tolist(), self.lo.tolist(),
                          self.hi.tolist(), strict=True)]
        self.release_sin = release_sin
        self.snap_m = snap_m
        self.contacts: list[TrackedContact] = []
        # (stack, estimate) last computed by ``update``: the caller's estimate for free
        self.last_estimate_m: tuple[tuple[Point, ...], FloatArray] | None = None
        self._prior: dict[int, list[FloatArray]] = {}

    def set_prior(self, planned_contacts_m: list[Point]) -> None:
        """The plan's contact points, by the map edge each lies on: where the tether touches
        that edge when the UAV flies the planned path. A push on such an edge takes the
        planned point nearest the measured one (heights along an edge are what the sensors
        see least: a contact's height hardly changes the readings at the time it forms)."""
        self._prior = {}
        for cp in planned_contacts_m:
            k, q = self._nearest_edge(np.asarray(cp, dtype=np.float64))
            if k >= 0:
                self._prior.setdefault(k, []).append(q)

    # ------------------------------------------------------------ state

    def stack(self) -> tuple[Point, ...]:
        return (self.reel_m, *[c.point_m for c in self.contacts])

    def reset(self, stack: tuple[Point, ...], uav_m: FloatArray) -> None:
        """Start from a given stack (reel first), e.g. the plan's or a journal's: each contact
        is put on its nearest map edge when one is within ``snap_m``."""
        self.contacts = []
        pts = list(stack[1:])
        for i, cp in enumerate(pts):
            k, q = self._nearest_edge(np.asarray(cp, dtype=np.float64))
            prev = np.asarray(stack[i], dtype=np.float64)
            nxt = np.asarray(pts[i + 1], dtype=np.float64) if i + 1 < len(pts) else uav_m
            if k < 0:
                self.contacts.append(TrackedContact(cp, -1, 1.0))
                continue
            b = _bend(prev, q, nxt, self.dir[k])
            self.contacts.append(TrackedContact(_pt(q), k, 1.0 if b >= 0.0 else -1.0))

    def _nearest_edge(self, p: FloatArray) -> tuple[int, FloatArray]:
        near = nearest_segment_point(p, self.e0, self.e1, self.snap_m)
        return near if near is not None else (-1, p)

    # ------------------------------------------------------------ the step

    def update(self, p_prev_m: FloatArray, estimate: _Estimator) -> list[StackChange]:
        """Follow the string from the last estimate ``p_prev_m`` to the one ``estimate``
        gives for the current stack (it is called again after every change, since the
        estimate hangs off the top contact). Returns the changes, in order."""
        changes: list[StackChange] = []
        start = np.asarray(p_prev_m, dtype=np.float64)
        released = -1
        self.last_estimate_m = None
        for _ in range(_GUARD):
            p = estimate(self.stack())
            self.last_estimate_m = (self.stack(), p)
            top = np.asarray(self.stack()[-1], dtype=np.float64)
            skip = self.contacts[-1].edge if self.contacts else -1
            hit = self._first_crossing(top, start, p, skip, released)
            if hit is not None:
                k, t, q = hit
                sign = float(np.dot(np.cross(q - top, p - start), self.dir[k]))
                q = self._placed(k, q, start, estimate)
                if sign != 0.0:
                    c = TrackedContact(_pt(q), k, math.copysign(1.0, sign))
                    self.contacts.append(c)
                    changes.append(StackChange("push", c))
                    start = start + t * (p - start)
                    released = -1
                    continue
            if not self.contacts:
                break
            c = self.contacts[-1]
            if c.edge < 0:
                break
            below = np.asarray(self.stack()[-2], dtype=np.float64)
            cp = np.asarray(c.point_m, dtype=np.float64)
            if _bend(below, cp, p, self.dir[c.edge]) * c.sign > -self.release_sin:
                break
            # the estimate off the contact below must agree: its straight segment may not run
            # through the edge just released (a contact whose height the sensing got wrong
            # turns its bend early; released, it would be pushed straight back, re-anchoring
            # the estimate twice)
            off = estimate(self.stack()[:-1])
            below_edge = self.contacts[-2].edge if len(self.contacts) >= 2 else -1
            again = self._first_crossing(below, cp, off, below_edge, -1)
            if again is not None and again[0] == c.edge and again[1] > 1e-6:
                break
            self.contacts.pop()
            changes.append(StackChange("pop", c))
            # the string slides from (below, c, UAV) to (below, UAV): sweep from c
            start = cp
            released = c.edge
        return changes

    def _placed(self, k: int, q: FloatArray, p_ref: FloatArray, estimate: _Estimator
                ) -> FloatArray:
        prior = self._prior.get(k)
        if prior:
            return min(prior, key=lambda c: float(np.linalg.norm(c - q)))
        return self._refine(k, q, p_ref, estimate)

    def _refine(self, k: int, q0: FloatArray, p_ref: FloatArray, estimate: _Estimator
                ) -> FloatArray:
        """Where on edge k the new contact sits: the point that keeps the estimate continuous
        with ``p_ref``, the last estimate before the wrap. The crossing itself is found one
        reading late, when the estimate off the old top has already jumped (a short new span
        read through the whole old tether length amplifies its turn), so its height on the
        edge is unreliable; the geometry after the wrap is not."""
        e0, d = self.e0[k], self.e1[k] - self.e0[k]
        stack = self.stack()

        def cost(u: float) -> float:
            q = e0 + u * d
            p = estimate((*stack, _pt(q)))
            return float(np.sum((p - p_ref) ** 2))

        us = np.linspace(0.0, 1.0, 33)
        costs = [cost(float(u)) for u in us]
        j = int(np.argmin(costs))
        lo, hi = float(us[max(0, j - 1)]), float(us[min(len(us) - 1, j + 1)])
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(30):
            c1, c2 = hi - g * (hi - lo), lo + g * (hi - lo)
            if cost(c1) < cost(c2):
                hi = c2
            else:
                lo = c1
        u = 0.5 * (lo + hi)
        best = e0 + u * d
        # keep the crossing's point when the refined one explains the data no better
        return best if cost(u) <= cost(float(np.dot(q0 - e0, d) / max(float(np.dot(d, d)),
                                                                        1e-300))) else q0

    def _first_crossing(self, c: FloatArray, p0: FloatArray, p1: FloatArray, skip: int,
                        released: int) -> tuple[int, float, FloatArray] | None:
        """Earliest map edge crossing the triangle (c, p0, p1) swept by the segment from c,
        as (edge, sweep fraction, point on the edge)."""
        if len(self.e0) == 0:
            return None
        cx, cy, cz = _floats(c)
        p0x, p0y, p0z = _floats(p0)
        p1x, p1y, p1z = _floats(p1)
        # a handful of candidates: scalar Cramer's rule beats numpy's per-call overhead
        v1x, v1y, v1z = p0x - cx, p0y - cy, p0z - cz
        v2x, v2y, v2z = p1x - p0x, p1y - p0y, p1z - p0z
        best_k, best_t, best_u = -1, 2.0, 0.0
        rows = self._rows
        for k in self._near_edges(c, p0, p1):
            a0x, a0y, a0z, a1x, a1y, a1z = rows[k][:6]
            if k == skip:
                continue
            v3x, v3y, v3z = a0x - a1x, a0y - a1y, a0z - a1z
            rx, ry, rz = a0x - cx, a0y - cy, a0z - cz
            cx_, cy_, cz_ = (v2y * v3z - v2z * v3y, v2z * v3x - v2x * v3z, v2x * v3y - v2y * v3x)
            det = v1x * cx_ + v1y * cy_ + v1z * cz_
            if abs(det) < 1e-14:
                continue
            a = (rx * cx_ + ry * cy_ + rz * cz_) / det
            if not 1e-7 < a <= 1.0:
                continue
            b = (v1x * (ry * v3z - rz * v3y) + v1y * (rz * v3x - rx * v3z)
                 + v1z * (rx * v3y - ry * v3x)) / det
            u = (v1x * (v2y * rz - v2z * ry) + v1y * (v2z * rx - v2x * rz)
                 + v1z * (v2x * ry - v2y * rx)) / det
            if not (0.0 <= u <= 1.0 and 0.0 <= b <= a):
                continue
            t = b / a
            if k == released and t < 1e-6:
                continue
            if not self._wraps(k, c, u, p0, p1):
                continue
            if t < best_t:
                best_k, best_t, best_u = k, t, u
        if best_k < 0:
            return None
        q = self.e0[best_k] + best_u * (self.e1[best_k] - self.e0[best_k])
        return best_k, best_t, q

    def _near_edges(self, c: FloatArray, p0: FloatArray, p1: FloatArray) -> list[int]:
        """The edges whose bounding box meets the triangle's (c, p0, p1), widened by 1e-9 m,
        in order; none when a coordinate is NaN (numpy's minimum and maximum keep it, and no
        comparison with it holds)."""
        cx, cy, cz = _floats(c)
        p0x, p0y, p0z = _floats(p0)
        p1x, p1y, p1z = _floats(p1)
        if math.isnan(cx + cy + cz + p0x + p0y + p0z + p1x + p1y + p1z) and any(
                math.isnan(v) for v in (cx, cy, cz, p0x, p0y, p0z, p1x, p1y, p1z)):
            return []
        lox, loy, loz = (min(cx, p0x, p1x) - 1e-9, min(cy, p0y, p1y) - 1e-9,
                         min(cz, p0z, p1z) - 1e-9)
        hix, hiy, hiz = (max(cx, p0x, p1x) + 1e-9, max(cy, p0y, p1y) + 1e-9,
                         max(cz, p0z, p1z) + 1e-9)
        return [k for k, (*_, elx, ely, elz, ehx, ehy, ehz) in enumerate(self._rows)
                if ehx >= lox and ehy >= loy and ehz >= loz and elx <= hix and ely <= hiy
                and elz <= hiz]

    def _wraps(self, k: int, c: FloatArray, u: float, p0: FloatArray, p1: FloatArray
               ) -> bool:
        """Whether the string from ``c``, swept from ``p0`` to ``p1`` across edge ``k`` at
        fraction ``u`` along it, wraps the edge. Across the edge its box is a wedge between
        two faces (outward normals ``n1``, ``n2``); a taut string wraps it only reaching the
        edge clear of the box, past its silhouette (not heading into the wedge, as past an
        edge whose two faces it sees), and turning towards the wedge. An estimate leaving the
        box's shadow turns away from it; an edge on the box's far side is reached through
        it."""
        if self.box_lo is None or self.box_hi is None:
            return True
        lo, hi = self.box_lo[k], self.box_hi[k]
        q = self.e0[k] + u * (self.e1[k] - self.e0[k])
        if _enters(c, q, lo, hi):
            return False
        e = self.dir[k]
        axis = int(np.argmax(np.abs(e)))
        r = q - c
        wedge = np.zeros(3)  # into the box, between its two faces at the edge: -(n1 + n2)
        faces_seen = 0
        for o in range(3):
            if o == axis:
                continue
            n = 1.0 if abs(q[o] - hi[o]) < abs(q[o] - lo[o]) else -1.0  # the face's normal
            wedge[o] = -n
            if r[o] * n < 0.0:  # the string comes at this face from outside it
                faces_seen += 1
        if faces_seen == 2:
            return False  # it sees both faces: past the edge it heads into the box
        sweep = float(np.dot(np.cross(r, p1 - p0), e))
        towards = float(np.dot(np.cross(r, wedge), e))
        return sweep * towards > 0.0


def _edge_boxes(e0: FloatArray, e1: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Per edge, the (min, max) corners of its box (``box_edges``' layout: twelve edges per
    box, in turn); None when the edges are not in that layout (then every crossing counts)."""
    n = len(e0)
    if n == 0 or n % EDGES_PER_BOX:
        return None
    ends = np.concatenate((e0.reshape(-1, EDGES_PER_BOX, 3), e1.reshape(-1, EDGES_PER_BOX, 3)),
                          axis=1)
    lo = np.repeat(ends.min(axis=1), EDGES_PER_BOX, axis=0)
    hi = np.repeat(ends.max(axis=1), EDGES_PER_BOX, axis=0)
    return lo, hi


def _enters(a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray,
            inset_m: float = 1e-9) -> bool:
    """Does segment a-b pass through the box's interior (shrunk by ``inset_m``: a string on a
    face or an edge does not)? The slab test."""
    t0, t1 = 0.0, 1.0
    for i in range(3):
        lo_i, hi_i = float(lo[i]) + inset_m, float(hi[i]) - inset_m
        a_i, d_i = float(a[i]), float(b[i] - a[i])
        if abs(d_i) < 1e-15:
            if not lo_i < a_i < hi_i:
                return False
            continue
        u0, u1 = (lo_i - a_i) / d_i, (hi_i - a_i) / d_i
        t0, t1 = max(t0, min(u0, u1)), min(t1, max(u0, u1))
        if t0 >= t1:
            return False
    return True


def _bend(a: FloatArray, b: FloatArray, p: FloatArray, e: FloatArray) -> float:
    """Sine of the string's turn at b around edge direction e (0 when degenerate). In plain
    floats: numpy's ``cross`` and ``dot`` of 3-vectors, term by term in their order (the
    dot's sum from +0.0, as BLAS keeps it: a zero bend is +0.0)."""
    ax, ay, az = _floats(a)
    bx, by, bz = _floats(b)
    px, py, pz = _floats(p)
    ex, ey, ez = _floats(e)
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = px - bx, py - by, pz - bz
    den = math.sqrt((ux * ux + uy * uy + uz * uz) * (vx * vx + vy * vy + vz * vz))
    if den <= 1e-15:
        return 0.0
    return (0.0 + (uy * vz - uz * vy) * ex + (uz * vx - ux * vz) * ey
            + (ux * vy - uy * vx) * ez) / den


def _floats(v: FloatArray | Point) -> list[float]:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def _pt(q: FloatArray) -> Point:
    return (float(q[0]), float(q[1]), float(q[2]))
