"""Exact tether-triangle geometry on a voxel grid for the contact planner (numba kernels).

Everything here works in *voxel coordinates* ``u = (p - origin) / resolution``: voxel
(i, j, k) is the unit cube [i, i+1] x [j, j+1] x [k, k+1]. The map from world metres is affine,
so planes, triangles, segment parameters and "farther along a ray" are preserved; only lengths
change, and no kernel here measures one.

Collision semantics are those of ``planners.collision``, whose walk ``segment_blocked`` is: a
segment is blocked when it crosses the interior of an occupied voxel or leaves the grid;
touching a face, edge or corner is allowed, but a segment running *along* a face or edge shared
only by occupied voxels is inside the obstacle. Tether segments between contacts on voxel edges
do run along grid planes, so this matters.

Two questions, one kernel each (with ``planners.collision.last_exit``: where a segment last
leaves an occupied voxel interior):

``sweep_first_block(occ, c, p, w)``
    The tether pivots at ``c`` while its far end moves along ``p -> w``: the first parameter
    t in [0, 1] from which the segment ``c -> p + t (w - p)`` is blocked (-1 when it never is),
    and where it first wraps. Exact: the blocked state of the moving segment can only change
    at *events* (a voxel edge of the occupied region crossing the triangle (c, p, w), a face
    plane through the pivot, or the far end crossing a grid plane), so testing one segment
    strictly between consecutive events decides the whole interval. Thin triangles need no
    sampling.

``is_obstacle_confined(occ, a, b, c)``
    The paper's ObstacleConfined: some occupied voxel is inside the triangle (a, b, c) in all
    three projections xy, yz, xz. "Inside" means the open square of the voxel's projection
    overlaps the closed projected triangle (exact 2-D separating-axis tests), so a voxel the
    triangle only touches at a vertex or along an edge (the obstacle a contact point rests on)
    is not confined, and a thin triangle crossing a voxel is.
"""

from __future__ import annotations

import numpy as np

from planners.collision import PLANE_EPS, last_exit, segment_blocked
from planners.grid import BoolArray, FloatArray, IntArray
from planners.jit import kernel

# segment-parameter gap below which two events are the same
EVENT_T_EPS = 1e-12
# voxel-coordinate margin by which a projected voxel must overlap a projected triangle to be
# confined: far below any real overlap, far above the round-off of a snapped contact point
CONFINE_EPS = 1e-7


@kernel(nogil=True)
def _edge_occupied(occ: BoolArray, ax: int, xa: float, ib: int, ic: int) -> bool:
    """Is the grid line along axis ``ax`` at (ib, ic) in the other two axes, near coordinate
    ``xa`` on ``ax``, an edge of some occupied voxel?"""
    n = occ.shape
    bx = (ax + 1) % 3
    cx = (ax + 2) % 3
    ka = int(np.floor(xa))
    lo_a = ka
    # floor(x + 0.5) is the nearest whole number wherever it is within PLANE_EPS of x (it
    # is the walk's test; np.round would compile numba's round-to-digits, 0.5 s)
    near = np.floor(xa + 0.5)
    if abs(xa - near) < PLANE_EPS:
        ka = int(near)
        lo_a = ka - 1
    for va in range(lo_a, ka + 1):
        if va < 0 or va >= n[ax]:
            continue
        for vb in range(ib - 1, ib + 1):
            if vb < 0 or vb >= n[bx]:
                continue
            for vc in range(ic - 1, ic + 1):
                if vc < 0 or vc >= n[cx]:
                    continue
                # (va, vb, vc) along (ax, ax + 1, ax + 2) as (i, j, k)
                if ax == 0:
                    hit = occ[va, vb, vc]
                elif ax == 1:
                    hit = occ[vc, va, vb]
                else:
                    hit = occ[vb, vc, va]
                if hit:
                    return True
    return False


@kernel(nogil=True)
def sweep_events(
    occ: BoolArray, c: FloatArray, p: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Events of the sweep of segment c -> p + t (w - p): (t values, wrap candidates).

    ``cand`` rows are (t, u, x, y, z): a point on an occupied-voxel edge inside the triangle at
    ray parameter u from the pivot; events without a point (face planes through the pivot, the
    far end crossing a grid plane, t = 0 and 1) have u = -1.
    """
    # element by element: an array expression or .max() compiles numba's ufunc and
    # reduction machinery (~1 s of a cold start here)
    e1 = np.empty(3)
    e2 = np.empty(3)
    for ax in range(3):
        e1[ax] = p[ax] - c[ax]
        e2[ax] = w[ax] - c[ax]
    nrm = np.empty(3)
    nrm[0] = e1[1] * e2[2] - e1[2] * e2[1]
    nrm[1] = e1[2] * e2[0] - e1[0] * e2[2]
    nrm[2] = e1[0] * e2[1] - e1[1] * e2[0]
    scale = max(max(abs(e1[0]), abs(e1[1]), abs(e1[2])),
                max(abs(e2[0]), abs(e2[1]), abs(e2[2])), 1e-300)
    # bound the number of events to size the buffers
    cap = 8
    for ax in range(3):
        cap += int(abs(w[ax] - p[ax])) + 2
        bx = (ax + 1) % 3
        cx = (ax + 2) % 3
        lo_b = np.ceil(min(c[bx], p[bx], w[bx]) - 1e-9)
        hi_b = np.floor(max(c[bx], p[bx], w[bx]) + 1e-9)
        lo_c = np.ceil(min(c[cx], p[cx], w[cx]) - 1e-9)
        hi_c = np.floor(max(c[cx], p[cx], w[cx]) + 1e-9)
        if hi_b >= lo_b and hi_c >= lo_c:
            cap += int((hi_b - lo_b + 1) * (hi_c - lo_c + 1))
    ts = np.empty(cap)
    cand = np.empty((cap, 5))
    nt = 0
    nc = 0
    ts[nt] = 0.0
    nt += 1
    ts[nt] = 1.0
    nt += 1
    for ax in range(3):
        dpw = w[ax] - p[ax]
        # face plane through the pivot (the pivot's own obstacle turns the segment into it)
        if abs(dpw) > 1e-15:
            t = (c[ax] - p[ax]) / dpw
            if 0.0 < t < 1.0:
                ts[nt] = t
                nt += 1
            # the far end crossing grid planes
            lo = np.floor(min(p[ax], w[ax])) + 1.0
            hi = np.ceil(max(p[ax], w[ax])) - 1.0
            v = lo
            while v <= hi:
                t = (v - p[ax]) / dpw
                if 0.0 < t < 1.0:
                    ts[nt] = t
                    nt += 1
                v += 1.0
    for ax in range(3):
        # grid lines along ax crossing the triangle's plane inside the triangle
        if abs(nrm[ax]) <= 1e-12 * scale * scale:
            continue  # plane parallel to ax: such edges miss it or lie in it
        bx = (ax + 1) % 3
        cx = (ax + 2) % 3
        det = e1[bx] * e2[cx] - e1[cx] * e2[bx]
        lo_b = int(np.ceil(min(c[bx], p[bx], w[bx]) - 1e-9))
        hi_b = int(np.floor(max(c[bx], p[bx], w[bx]) + 1e-9))
        lo_c = int(np.ceil(min(c[cx], p[cx], w[cx]) - 1e-9))
        hi_c = int(np.floor(max(c[cx], p[cx], w[cx]) + 1e-9))
        for ib in range(lo_b, hi_b + 1):
            xb = ib - c[bx]
            for ic in range(lo_c, hi_c + 1):
                xc = ic - c[cx]
                al = (xb * e2[cx] - xc * e2[bx]) / det
                be = (e1[bx] * xc - e1[cx] * xb) / det
                tol = 1e-12
                if al < -tol or be < -tol or al + be > 1.0 + tol:
                    continue
                s = al + be
                if s <= 1e-12:
                    continue  # the pivot itself
                xa = c[ax] + al * e1[ax] + be * e2[ax]
                if not _edge_occupied(occ, ax, xa, ib, ic):
                    continue
                t = min(max(be / s, 0.0), 1.0)
                ts[nt] = t
                nt += 1
                cand[nc, 0] = t
                cand[nc, 1] = s
                cand[nc, 2 + ax] = xa
                cand[nc, 2 + bx] = float(ib)
                cand[nc, 2 + cx] = float(ic)
                nc += 1
    return ts[:nt], cand[:nc]


@kernel(nogil=True, inline="always")
def _before(a: float, b: float) -> bool:
    """numpy's sort order: ascending, NaN last."""
    return a < b or (b != b and a == a)


@kernel(nogil=True)
def _sorted(x: FloatArray) -> FloatArray:
    """A sorted copy of ``x`` in ``np.sort``'s order, by heapsort: ``np.sort`` compiles
    numba's generic quicksort, ~3 s of a cold start for this one call."""
    a = x.copy()
    n = a.shape[0]
    for top in range(n // 2 - 1, -1, -1):
        _sift_down(a, top, n)
    for end in range(n - 1, 0, -1):
        a[0], a[end] = a[end], a[0]
        _sift_down(a, 0, end)
    return a


@kernel(nogil=True, inline="always")
def _sift_down(a: FloatArray, root: int, n: int) -> None:
    while True:
        child = 2 * root + 1
        if child >= n:
            return
        if child + 1 < n and _before(a[child], a[child + 1]):
            child += 1
        if not _before(a[root], a[child]):
            return
        a[root], a[child] = a[child], a[root]
        root = child


@kernel(nogil=True)
def sweep_first_block(
    occ: BoolArray, c: FloatArray, p: FloatArray, w: FloatArray
) -> tuple[float, FloatArray]:
    """First t at which the sweep of c -> p + t (w - p) becomes blocked, and the wrap point.

    Returns (-1, nan) when every segment of the sweep is free (the triangle (c, p, w) crosses
    no occupied interior), (t, x) otherwise, where x is the point of the obstacle's boundary on
    the segment at t that the tether wraps: the farthest point from the pivot where the
    obstacle blocking the segment just after t touches it. x lies exactly on an occupied-voxel
    edge (two coordinates are whole numbers). If the segment at t = 0 is already blocked the
    sweep's precondition is broken and (0, nan) is returned.
    """
    ts, cand = sweep_events(occ, c, p, w)
    ts = _sorted(ts)
    d = np.empty(3)
    for ax in range(3):
        d[ax] = w[ax] - p[ax]
    q = np.empty(3)
    n = ts.shape[0]
    i = 0
    t_lo = 0.0
    while i < n - 1:
        t_lo = ts[i]
        j = i + 1
        while j < n and ts[j] - t_lo <= EVENT_T_EPS:
            j += 1
        if j >= n:
            break
        t_hi = ts[j]
        tm = 0.5 * (t_lo + t_hi)
        for ax in range(3):
            q[ax] = p[ax] + tm * d[ax]
        if segment_blocked(occ, c, q):
            return t_lo, _wrap_point(occ, c, p, d, t_lo, t_hi, cand)
        i = j
    return -1.0, _nan3()


@kernel(nogil=True, inline="always")
def _nan3() -> FloatArray:
    """(nan, nan, nan), without ``np.full`` (its overload compiles per call site)."""
    out = np.empty(3)
    for ax in range(3):
        out[ax] = np.nan
    return out


@kernel(nogil=True)
def _wrap_point(
    occ: BoolArray, c: FloatArray, p: FloatArray, d: FloatArray,
    t_lo: float, t_hi: float, cand: FloatArray,
) -> FloatArray:
    # Just after t_lo the segment enters the wrapping obstacle; where it last leaves it tends
    # to the farthest touch point of that obstacle as the step shrinks. The wrap point is the
    # event candidate on the ray at t_lo nearest to that exit.
    q = np.empty(3)
    step = min(1e-6, 0.5 * (t_hi - t_lo))
    u_exit = -1.0
    for _ in range(8):
        for ax in range(3):
            q[ax] = p[ax] + (t_lo + step) * d[ax]
        u_exit = last_exit(occ, c, q)
        if u_exit >= 0.0:
            break
        step *= 4.0
    best = -1
    best_gap = np.inf
    tol = 1e-9 + 1e-6 * abs(t_lo)
    for r in range(cand.shape[0]):
        if abs(cand[r, 0] - t_lo) > tol:
            continue
        gap = abs(cand[r, 1] - u_exit)
        if gap < best_gap:
            best_gap = gap
            best = r
    out = _nan3()
    if best >= 0:
        out[0] = cand[best, 2]
        out[1] = cand[best, 3]
        out[2] = cand[best, 4]
    return out


# ---------------------------------------------------------------- ObstacleConfined


@kernel(nogil=True)
def _square_meets_triangle(
    x0: float, y0: float, x1: float, y1: float,
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
    eps: float,
) -> bool:
    """Does the open square (x0, x1) x (y0, y1), shrunk by eps, meet the closed triangle
    (possibly degenerate: a segment or a point)? Separating-axis test: the square's two axes
    and the triangle's edge normals."""
    x0 += eps
    y0 += eps
    x1 -= eps
    y1 -= eps
    if max(ax, bx, cx) <= x0 or min(ax, bx, cx) >= x1:
        return False
    if max(ay, by, cy) <= y0 or min(ay, by, cy) >= y1:
        return False
    vx = (ax, bx, cx)
    vy = (ay, by, cy)
    for e in range(3):
        px = vx[e]
        py = vy[e]
        qx = vx[(e + 1) % 3]
        qy = vy[(e + 1) % 3]
        nx = -(qy - py)
        ny = qx - px
        if nx == 0.0 and ny == 0.0:
            continue
        # triangle's extent along the normal
        tmin = np.inf
        tmax = -np.inf
        for v in range(3):
            s = nx * vx[v] + ny * vy[v]
            tmin = min(tmin, s)
            tmax = max(tmax, s)
        smin = np.inf
        smax = -np.inf
        for sx in (x0, x1):
            for sy in (y0, y1):
                s = nx * sx + ny * sy
                smin = min(smin, s)
                smax = max(smax, s)
        if smax <= tmin or smin >= tmax:
            return False
    return True


@kernel(nogil=True, inline="always")
def _k_intervals(
    ax: int, lo: IntArray, hi: IntArray, n2: int,
    a: FloatArray, b: FloatArray, c: FloatArray, eps: float,
) -> tuple[IntArray, IntArray]:
    """For each column u in [lo[ax], hi[ax]) of axis ``ax`` (0: x, 1: y), the k interval
    [k_lo, k_hi] whose squares of the (ax, z) projection meet the projected triangle
    (k_lo = n2, k_hi = -1 when none)."""
    k_lo = np.empty(hi[ax] - lo[ax], dtype=np.int64)
    k_hi = np.empty(hi[ax] - lo[ax], dtype=np.int64)
    for uu in range(hi[ax] - lo[ax]):
        k_lo[uu] = n2
        k_hi[uu] = -1
    for u in range(lo[ax], hi[ax]):
        for k in range(lo[2], hi[2]):
            if _square_meets_triangle(
                u, k, u + 1, k + 1, a[ax], a[2], b[ax], b[2], c[ax], c[2], eps
            ):
                uu = u - lo[ax]
                k_lo[uu] = min(k_lo[uu], k)
                k_hi[uu] = max(k_hi[uu], k)
    return k_lo, k_hi


@kernel(nogil=True)
def is_obstacle_confined(occ: BoolArray, a: FloatArray, b: FloatArray, c: FloatArray) -> bool:
    """The paper's ObstacleConfined(a, b, c) over occupied voxels (see module docstring).

    Candidates are the voxels of the triangle's bounding box whose yz and xz projections meet
    the triangle's (one k interval per column, convex sets); a column is scanned only when its
    xy square meets the triangle too, and the scan stops at the first occupied voxel. The work
    is about the number of voxels near the triangle, not its bounding box.
    """
    n0, n1, n2 = occ.shape
    eps = CONFINE_EPS
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    n = (n0, n1, n2)
    for ax in range(3):
        mn = min(a[ax], b[ax], c[ax])
        mx = max(a[ax], b[ax], c[ax])
        lo[ax] = max(int(np.floor(mn + eps)), 0)
        hi[ax] = min(int(np.ceil(mx - eps)), n[ax])  # exclusive
        if hi[ax] <= lo[ax]:
            return False
    # per-column k ranges from the yz and xz projections (convex: each is one interval)
    kz_lo_j, kz_hi_j = _k_intervals(1, lo, hi, n2, a, b, c, eps)
    kz_lo_i, kz_hi_i = _k_intervals(0, lo, hi, n2, a, b, c, eps)
    for i in range(lo[0], hi[0]):
        ii = i - lo[0]
        if kz_hi_i[ii] < 0:
            continue
        for j in range(lo[1], hi[1]):
            jj = j - lo[1]
            k0 = max(kz_lo_i[ii], kz_lo_j[jj])
            k1 = min(kz_hi_i[ii], kz_hi_j[jj])
            if k1 < k0:
                continue
            if not _square_meets_triangle(
                i, j, i + 1, j + 1, a[0], a[1], b[0], b[1], c[0], c[1], eps
            ):
                continue
            for k in range(k0, k1 + 1):
                if occ[i, j, k]:
                    return True
    return False
