"""The simulated world's own catenary: what the sensors see of a span whose ends are known.

Forward direction only (the world knows where the UAV is): given the chord from the span's
lower end to the UAV (horizontal D, vertical Z), the tether weight w per metre and the
tension T0 the reel holds at the lower end, find the catenary through both ends,
``z = a cosh((x - c) / a) + k`` with a = H / w, whose lower-end tension ``H cosh(c / a)`` is
T0 (bisection on H), and return its arc length (what the encoder pays out) and the tangent
elevation at the UAV end (what the Fotokite's angle sensor reads). Written apart from the
executor's inverse (``planners.catenary``) so that each checks the other.
"""

from __future__ import annotations

import math


def _shape(d: float, z: float, h: float, w: float) -> tuple[float, float, float, float]:
    """(arc length, tangent slope at the UAV end, tension at the lower end, tangent slope at
    the lower end) for horizontal tension h."""
    a = h / w
    half = d / (2.0 * a)
    m = math.asinh(z / (2.0 * a * math.sinh(half)))
    arc = 2.0 * a * math.cosh(m) * math.sinh(half)
    slope_end = math.sinh(m + half)
    t_low = h * math.cosh(m - half)
    return arc, slope_end, t_low, math.sinh(m - half)


def span_seen(d_m: float, z_m: float, weight_n_per_m: float, tension_n: float
              ) -> tuple[float, float, float]:
    """(arc length m, tangent elevation at the UAV end, at the lower end; rad, both in the
    direction lower end -> UAV) of the span with chord (d_m >= 0, z_m)."""
    chord = math.hypot(d_m, z_m)
    # a weightless (or nearly: sag below rounding) span is its chord
    if (weight_n_per_m * chord <= 1e-6 * tension_n or tension_n <= 0.0
            or d_m < 1e-6 * max(chord, 1e-9)):
        el = math.atan2(z_m, d_m)
        return chord, el, el
    w = weight_n_per_m
    # Newton on the taut branch from the straight string's horizontal tension (a few steps
    # where the span is taut, the common case); the bracketing search below otherwise
    h = tension_n * d_m / chord
    for _ in range(12):
        if not h > d_m * w / 700.0:
            break
        _, _, t0, _ = _shape(d_m, z_m, h, w)
        dh = 1e-7 * h
        _, _, t1, _ = _shape(d_m, z_m, h + dh, w)
        slope = (t1 - t0) / dh
        if not slope > 0.0:
            break
        step = (t0 - tension_n) / slope
        h -= step
        if abs(step) < 1e-11 * h and h > 0.0:
            arc, s_end, _, s_low = _shape(d_m, z_m, h, w)
            return arc, math.atan(s_end), math.atan(s_low)
    # T0(h) is U-shaped: a slack heavy span (small h) hangs deep and pulls hard at its ends
    # too. The reel holds the taut branch: the root above the minimum (golden section), or the
    # minimum itself when T0 is too weak for the span
    lo = max(d_m * w / 700.0, 1e-9)   # keeps cosh finite
    hi = max(tension_n, lo * 2.0)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    for _ in range(60):
        c1, c2 = b - g * (b - a), a + g * (b - a)
        if _shape(d_m, z_m, c1, w)[2] < _shape(d_m, z_m, c2, w)[2]:
            b = c2
        else:
            a = c1
        if b - a < 1e-9 * b:
            break
    h_min = 0.5 * (a + b)
    if _shape(d_m, z_m, h_min, w)[2] >= tension_n:
        arc, slope, _, slope_low = _shape(d_m, z_m, h_min, w)
        return arc, math.atan(slope), math.atan(slope_low)
    lo, hi = h_min, hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _shape(d_m, z_m, mid, w)[2] > tension_n:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-10 * hi:
            break
    arc, slope, _, slope_low = _shape(d_m, z_m, 0.5 * (lo + hi), w)
    return arc, math.atan(slope), math.atan(slope_low)
