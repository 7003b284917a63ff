"""The free tether span as a catenary, seen from the vehicle: where the UAV is, given what the
sensors give (the span's arc length from the reel encoder and the tether's tangent angle where
the Fotokite senses it, at the UAV end), the tether's weight per metre and the tension the
reel holds at the lower end of the span (reel or top contact).

Exact at every length (no small-sag approximation): with horizontal tension H, weight w and
the vertical tension V(s) = V0 + w s growing along the arc, the span is
``x(s) = H/w [asinh(V/H)]``, ``z(s) = H/w [sqrt(1 + (V/H)^2)]``, and the tension at the UAV
end is ``T_u = T0 + w Z`` (Z the height gained). Given the end angle and T0, a fixed point on
Z converges in a few steps (contraction ``w s / T``).

Pure (no I/O); the simulated world computes the forward direction (chord -> arc length and
end angle) with code of its own (``hal.sim.catenary``), so the two check each other.
"""

from __future__ import annotations

import math

# Nominal tether of a Fotokite-Pro-class vehicle: a thin conductive tether of about 5 g/m held by
# the reel at about 3 N. These are assumptions of this project (the paper and the lab's data
# give no figure); they put the uncompensated sag error at the studio's 3-4 m of free tether
# near the paper's 0.4 m acceptance radius (its "best localization accuracy achievable").
NOMINAL_WEIGHT_N_PER_M = 0.05
NOMINAL_TENSION_N = 3.0


def _straight(arc_m: float, elevation_rad: float, weight_n_per_m: float, tension_n: float
              ) -> tuple[float, float] | None:
    """The chord when the span is as good as straight (no arc, nearly weightless, vertical, or
    no tension to model), else None."""
    if arc_m <= 0.0:
        return 0.0, 0.0
    ce, se = math.cos(elevation_rad), math.sin(elevation_rad)
    if weight_n_per_m * arc_m <= 1e-6 * tension_n or tension_n <= 0.0 or abs(ce) < 1e-9:
        return arc_m * ce, arc_m * se
    return None


def _catenary_chord(h: float, v_0: float, v_u: float, w: float) -> tuple[float, float]:
    """(horizontal, vertical) chord of a catenary span with horizontal tension ``h``, vertical
    tension ``v_0`` at its lower end and ``v_u`` at its upper end, weight ``w`` per metre."""
    return (h / w * (math.asinh(v_u / h) - math.asinh(v_0 / h)),
            (math.hypot(h, v_u) - math.hypot(h, v_0)) / w)


def chord_from_span(
    arc_m: float, end_elevation_rad: float, weight_n_per_m: float, tension_n: float
) -> tuple[float, float]:
    """(horizontal, vertical) chord from the span's lower end to the UAV, metres, for an arc
    of ``arc_m`` whose tangent at the UAV end rises at ``end_elevation_rad``; ``tension_n`` is
    the tension at the lower end. Zero weight gives the straight chord."""
    straight = _straight(arc_m, end_elevation_rad, weight_n_per_m, tension_n)
    if straight is not None:
        return straight
    ce, se = math.cos(end_elevation_rad), math.sin(end_elevation_rad)
    w = weight_n_per_m
    z = arc_m * se
    d = arc_m * ce
    for _ in range(30):
        t_u = max(tension_n + w * z, 1e-6)
        h = t_u * ce
        v_u = t_u * se
        v_0 = v_u - w * arc_m
        d_new, z_new = _catenary_chord(h, v_0, v_u, w)
        # converged to rounding: (hypot - hypot) / w carries about eps * T / w of noise, so a
        # fixed absolute bound is never met by light tethers
        tol = 1e-9 * (1.0 + arc_m)
        if abs(z_new - z) < tol and abs(d_new - d) < tol:
            return d_new, z_new
        d, z = d_new, z_new
    # no fixed point: a span too heavy for the tension to hold taut; the straight chord is the
    # bounded answer (the reel check keeps plans far from this)
    return arc_m * ce, arc_m * se


def sag_excess_m(chord_m: float, weight_n_per_m: float, tension_n: float) -> float:
    """How much longer than its chord a span is at most (horizontal span, the worst case):
    the parabolic excess ``w^2 D^3 / (24 H^2)`` with H = T, doubled as a margin. For the reel
    check before take-off, not for estimation."""
    if weight_n_per_m <= 0.0 or tension_n <= 0.0:
        return 0.0
    return 2.0 * weight_n_per_m**2 * chord_m**3 / (24.0 * tension_n**2)


def chord_from_span_lower(
    arc_m: float, low_elevation_rad: float, weight_n_per_m: float, tension_n: float
) -> tuple[float, float]:
    """As ``chord_from_span`` for an angle sensed at the span's lower end (reel or contact),
    where the tension is known: closed form."""
    straight = _straight(arc_m, low_elevation_rad, weight_n_per_m, tension_n)
    if straight is not None:
        return straight
    ce, se = math.cos(low_elevation_rad), math.sin(low_elevation_rad)
    w = weight_n_per_m
    h = tension_n * ce
    v_0 = tension_n * se
    v_u = v_0 + w * arc_m
    return _catenary_chord(h, v_0, v_u, w)
