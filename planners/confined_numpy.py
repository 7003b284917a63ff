"""The contact planner's geometric questions in numpy, for small maps, and the choice of form.

``planners.confined``'s kernels (``sweep_first_block``, ``is_obstacle_confined``) with their
arithmetic in their order, vectorised over events, candidate points and voxels
(``planners.collision.walks_hit_numpy`` walks the segments), so a small map's contact plan
needs no compiler; the answers are the kernels' bit for bit
(``tests/planners/test_numpy_confined.py``). ``contact_questions`` gives the contact walk
the kernels or these forms by map size (``planners.jit.small_map``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from planners.collision import (
    PLANE_EPS,
    last_exits_numpy,
    segment_blocked,
    walks_hit,
    walks_hit_numpy,
)
from planners.confined import (
    CONFINE_EPS,
    EVENT_T_EPS,
    is_obstacle_confined,
    sweep_first_block,
)
from planners.grid import BoolArray, FloatArray, IntArray
from planners.jit import small_map


def _edges_occupied(
    occ: BoolArray, ax: int, xa: FloatArray, ib: IntArray, ic: IntArray
) -> BoolArray:
    """``_edge_occupied`` of each candidate (``xa``, ``ib``, ``ic`` one per row)."""
    shape = occ.shape
    bx = (ax + 1) % 3
    cx = (ax + 2) % 3
    near = np.floor(xa + 0.5)
    on = np.abs(xa - near) < PLANE_EPS
    ka = np.where(on, near, np.floor(xa)).astype(np.int64)
    lo_a = np.where(on, ka - 1, ka)
    out = np.zeros(xa.shape, dtype=np.bool_)
    for va in (lo_a, ka):
        for vb in (ib - 1, ib):
            for vc in (ic - 1, ic):
                inside = (
                    (va >= 0) & (va < shape[ax]) & (vb >= 0) & (vb < shape[bx])
                    & (vc >= 0) & (vc < shape[cx])
                )
                at = [np.where(inside, va, 0), np.where(inside, vb, 0), np.where(inside, vc, 0)]
                ijk = (at[(3 - ax) % 3], at[(4 - ax) % 3], at[(5 - ax) % 3])
                out |= inside & occ[ijk]
    return out


def sweep_events_numpy(
    occ: BoolArray, c: FloatArray, p: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``sweep_events`` in numpy: (t values, candidate rows (t, u, x, y, z)); the
    candidates in the kernel's order, the t values in any order."""
    e1 = p - c
    e2 = w - c
    nrm = np.array([
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ])
    scale = max(max(abs(e1[0]), abs(e1[1]), abs(e1[2])),
                max(abs(e2[0]), abs(e2[1]), abs(e2[2])), 1e-300)
    ts: list[FloatArray] = [np.array([0.0, 1.0])]
    cands: list[FloatArray] = []
    for ax in range(3):
        dpw = w[ax] - p[ax]
        if abs(dpw) > 1e-15:
            planes = np.arange(np.floor(min(p[ax], w[ax])) + 1.0, np.ceil(max(p[ax], w[ax])))
            t = np.concatenate(([(c[ax] - p[ax]) / dpw], (planes - p[ax]) / dpw))
            ts.append(t[(t > 0.0) & (t < 1.0)])
    for ax in range(3):
        if abs(nrm[ax]) <= 1e-12 * scale * scale:
            continue
        bx = (ax + 1) % 3
        cx = (ax + 2) % 3
        det = e1[bx] * e2[cx] - e1[cx] * e2[bx]
        lo_b = int(np.ceil(min(c[bx], p[bx], w[bx]) - 1e-9))
        hi_b = int(np.floor(max(c[bx], p[bx], w[bx]) + 1e-9))
        lo_c = int(np.ceil(min(c[cx], p[cx], w[cx]) - 1e-9))
        hi_c = int(np.floor(max(c[cx], p[cx], w[cx]) + 1e-9))
        if hi_b < lo_b or hi_c < lo_c:
            continue
        grid_b, grid_c = np.meshgrid(np.arange(lo_b, hi_b + 1), np.arange(lo_c, hi_c + 1),
                                     indexing="ij")
        ib = grid_b.ravel()
        ic = grid_c.ravel()
        xb = ib - c[bx]
        xc = ic - c[cx]
        al = (xb * e2[cx] - xc * e2[bx]) / det
        be = (e1[bx] * xc - e1[cx] * xb) / det
        tol = 1e-12
        s = al + be
        keep = (al >= -tol) & (be >= -tol) & (s <= 1.0 + tol) & (s > 1e-12)
        ib, ic, al, be, s = ib[keep], ic[keep], al[keep], be[keep], s[keep]
        xa = c[ax] + al * e1[ax] + be * e2[ax]
        edge = _edges_occupied(occ, ax, xa, ib, ic)
        if not edge.any():
            continue
        s = s[edge]
        t = np.minimum(np.maximum(be[edge] / s, 0.0), 1.0)
        rows = np.empty((t.size, 5))
        rows[:, 0] = t
        rows[:, 1] = s
        rows[:, 2 + ax] = xa[edge]
        rows[:, 2 + bx] = ib[edge]
        rows[:, 2 + cx] = ic[edge]
        ts.append(t)
        cands.append(rows)
    cand = np.concatenate(cands) if cands else np.empty((0, 5))
    return np.concatenate(ts), cand


def sweep_first_block_numpy(
    occ: BoolArray, c: FloatArray, p: FloatArray, w: FloatArray
) -> tuple[float, FloatArray]:
    """``sweep_first_block`` in numpy: every interval between events is tested in one batch
    of walks, and the first blocked one answers."""
    ts, cand = sweep_events_numpy(occ, c, p, w)
    ts = np.sort(ts)
    d = w - p
    n = ts.shape[0]
    # the kernel's intervals: each starts at an event and ends at the first event more than
    # EVENT_T_EPS after it (events closer than that are one); searchsorted finds the end, and
    # the kernel's own test (a difference, not a sum) settles the last ulp
    guess = np.searchsorted(ts, ts + EVENT_T_EPS, side="right")
    lows: list[int] = []
    highs: list[int] = []
    i = 0
    while i < n - 1:
        j = max(int(guess[i]), i + 1)
        while j > i + 1 and ts[j - 1] - ts[i] > EVENT_T_EPS:
            j -= 1
        while j < n and ts[j] - ts[i] <= EVENT_T_EPS:
            j += 1
        if j >= n:
            break
        lows.append(i)
        highs.append(j)
        i = j
    if not lows:
        return -1.0, np.full(3, np.nan)
    t_lo = ts[np.asarray(lows)]
    t_hi = ts[np.asarray(highs)]
    tm = 0.5 * (t_lo + t_hi)
    q = p + tm[:, None] * d
    blocked = walks_hit_numpy(occ, np.broadcast_to(c, q.shape), q)
    if not blocked.any():
        return -1.0, np.full(3, np.nan)
    first = int(np.argmax(blocked))
    return float(t_lo[first]), _wrap_point_numpy(
        occ, c, p, d, float(t_lo[first]), float(t_hi[first]), cand
    )


def _wrap_point_numpy(
    occ: BoolArray, c: FloatArray, p: FloatArray, d: FloatArray,
    t_lo: float, t_hi: float, cand: FloatArray,
) -> FloatArray:
    """``_wrap_point``: its eight widening steps walked in one batch."""
    steps = [min(1e-6, 0.5 * (t_hi - t_lo))]
    for _ in range(7):
        steps.append(steps[-1] * 4.0)
    q = p + (t_lo + np.asarray(steps))[:, None] * d
    exits = last_exits_numpy(occ, np.broadcast_to(c, q.shape), q)
    found = np.flatnonzero(exits >= 0.0)
    u_exit = float(exits[found[0]]) if found.size else float(exits[-1])
    tol = 1e-9 + 1e-6 * abs(t_lo)
    near = np.flatnonzero(np.abs(cand[:, 0] - t_lo) <= tol)
    out = np.full(3, np.nan)
    if near.size:
        gaps = np.abs(cand[near, 1] - u_exit)
        out[:] = cand[near[int(np.argmin(gaps))], 2:5]
    return out


def _squares_meet_triangle(
    x0: FloatArray, y0: FloatArray, x1: FloatArray, y1: FloatArray,
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
    eps: float,
) -> BoolArray:
    """``_square_meets_triangle`` of each square against one triangle."""
    x0 = x0 + eps
    y0 = y0 + eps
    x1 = x1 - eps
    y1 = y1 - eps
    meet = ~((max(ax, bx, cx) <= x0) | (min(ax, bx, cx) >= x1))
    meet &= ~((max(ay, by, cy) <= y0) | (min(ay, by, cy) >= y1))
    vx = (ax, bx, cx)
    vy = (ay, by, cy)
    for e in range(3):
        px, py = vx[e], vy[e]
        qx, qy = vx[(e + 1) % 3], vy[(e + 1) % 3]
        nx = -(qy - py)
        ny = qx - px
        if nx == 0.0 and ny == 0.0:
            continue
        along = [nx * vx[v] + ny * vy[v] for v in range(3)]
        tmin = min(along)
        tmax = max(along)
        corners = [nx * sx + ny * sy for sx in (x0, x1) for sy in (y0, y1)]
        smin = np.minimum(np.minimum(corners[0], corners[1]), np.minimum(corners[2], corners[3]))
        smax = np.maximum(np.maximum(corners[0], corners[1]), np.maximum(corners[2], corners[3]))
        meet &= ~((smax <= tmin) | (smin >= tmax))
    return meet


def is_obstacle_confined_numpy(
    occ: BoolArray, a: FloatArray, b: FloatArray, c: FloatArray
) -> bool:
    """``is_obstacle_confined`` in numpy: the voxels of the triangle's bounding box whose
    three projected squares meet the projected triangle, tested at once."""
    eps = CONFINE_EPS
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for ax in range(3):
        lo[ax] = max(int(np.floor(min(a[ax], b[ax], c[ax]) + eps)), 0)
        hi[ax] = min(int(np.ceil(max(a[ax], b[ax], c[ax]) - eps)), occ.shape[ax])
        if hi[ax] <= lo[ax]:
            return False
    i, j, k = (np.arange(lo[ax], hi[ax]).astype(np.float64) for ax in range(3))

    def meets(u: FloatArray, v: FloatArray, ax0: int, ax1: int) -> BoolArray:
        uu, vv = np.meshgrid(u, v, indexing="ij")
        return _squares_meet_triangle(
            uu, vv, uu + 1.0, vv + 1.0,
            a[ax0], a[ax1], b[ax0], b[ax1], c[ax0], c[ax1], eps,
        )

    xz = meets(i, k, 0, 2)  # (i, k)
    yz = meets(j, k, 1, 2)  # (j, k)
    xy = meets(i, j, 0, 1)  # (i, j)
    candidate = xz[:, None, :] & yz[None, :, :] & xy[:, :, None]
    box = occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    return bool(np.any(candidate & box))


def segment_blocked_numpy(occ: BoolArray, a: FloatArray, b: FloatArray) -> bool:
    """``segment_blocked`` in numpy."""
    return bool(walks_hit_numpy(occ, a, b)[0])


def segments_blocked_from(occ: BoolArray, a: FloatArray, bs: FloatArray) -> BoolArray:
    """``segment_blocked`` from one point to each row of ``bs``, one batch for the kernel
    (``walks_hit`` walks each row as ``segment_blocked`` does)."""
    ua = np.ascontiguousarray(np.broadcast_to(a, bs.shape))
    out: BoolArray = walks_hit(occ, ua, np.ascontiguousarray(bs))
    return out


def segments_blocked_from_numpy(occ: BoolArray, a: FloatArray, bs: FloatArray) -> BoolArray:
    """``segments_blocked_from`` in numpy."""
    return walks_hit_numpy(occ, np.broadcast_to(a, bs.shape), bs)


class ContactQuestions(NamedTuple):
    """The contact walk's questions, as kernels or as their numpy forms."""

    blocked: Callable[[BoolArray, FloatArray, FloatArray], bool]
    confined: Callable[[BoolArray, FloatArray, FloatArray, FloatArray], bool]
    sweep: Callable[[BoolArray, FloatArray, FloatArray, FloatArray], tuple[float, FloatArray]]
    blocked_from: Callable[[BoolArray, FloatArray, FloatArray], BoolArray]


KERNEL_QUESTIONS = ContactQuestions(
    segment_blocked, is_obstacle_confined, sweep_first_block, segments_blocked_from
)
NUMPY_QUESTIONS = ContactQuestions(
    segment_blocked_numpy, is_obstacle_confined_numpy, sweep_first_block_numpy,
    segments_blocked_from_numpy,
)


def contact_questions(occ: BoolArray) -> ContactQuestions:
    """The forms for a map of this size: numpy on a small map (``planners.jit``), the
    kernels otherwise; the answers are the same."""
    return NUMPY_QUESTIONS if small_map(occ.size) else KERNEL_QUESTIONS
