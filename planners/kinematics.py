"""Tether kinematics: Cartesian <-> tether coordinates with a contact stack (pure, no I/O).

Implements the reference paper's Motion Executor equations (eqs. "euclidean2polar",
"static_tether_length", "effective_controls", "desired_controls") in the project convention of
``hal.types``: world frame x, y horizontal, z up, and for a point p with top contact point c

* ``r_eff = |p - c|``
* ``elevation = asin((p_z - c_z) / r_eff)``
* ``azimuth = atan2(p_y - c_y, p_x - c_x)``
* ``tether_length = static_tether_length + r_eff`` where the static length is the polyline
  reel -> CP1 -> ... -> CPn.

The paper writes the same equations for a y-up frame, ``theta = asin(y / r)``,
``phi = atan2(x, z)``; with ``paper (x, y, z) = world (y, z, x)`` its phi *is* our azimuth.
The lab executor (``oredions/Fotokite``) used the same y-up frame but
``phi_lab = atan2(-(Z - cZ), X - cX)``, i.e. ``phi_lab = azimuth - pi/2``. Both conversions
live here, at the edge, and nowhere else.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float, float]

# Lab executor: metres per planner unit (one 0.33 m obstacle cell).
LAB_SCALE_M = 0.33
# Below this effective length the angles are undefined; report elevation +pi/2, azimuth 0.
_R_MIN_M = 1e-12


def as_point(p: npt.ArrayLike) -> Point:
    """A position (any sequence or array of three numbers) as a ``Point`` of floats."""
    a = np.asarray(p, dtype=np.float64)
    return (float(a[0]), float(a[1]), float(a[2]))


def wrap_angle_rad(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def wrap_angles_rad(a: npt.ArrayLike) -> FloatArray:
    """Vectorised ``wrap_angle_rad``."""
    w = np.remainder(np.asarray(a, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


# ---------------------------------------------------------------- the project convention


def tether_from_cartesian(
    p_m: npt.ArrayLike, contact_m: npt.ArrayLike, static_tether_length_m: npt.ArrayLike = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """World position(s) -> (tether_length_m, elevation_rad, azimuth_rad) relative to the top
    contact point(s). Broadcasts over leading axes; the last axis is (x, y, z)."""
    d = np.asarray(p_m, dtype=np.float64) - np.asarray(contact_m, dtype=np.float64)
    r_eff = np.sqrt(np.sum(d * d, axis=-1))
    # atan2(dz, horizontal) equals asin(dz / r_eff) and stays well conditioned near +-pi/2
    horizontal = np.hypot(d[..., 0], d[..., 1])
    defined = r_eff > _R_MIN_M
    elevation = np.where(defined, np.arctan2(d[..., 2], horizontal), np.pi / 2)
    azimuth = np.where(defined, np.arctan2(d[..., 1], d[..., 0]), 0.0)
    length = np.asarray(static_tether_length_m, dtype=np.float64) + r_eff
    return length, elevation, azimuth


def tether_from_cartesian_point(p_m: Sequence[float] | FloatArray,
                                contact_m: Sequence[float] | FloatArray,
                                static_tether_length_m: float = 0.0
                                ) -> tuple[float, float, float]:
    """``tether_from_cartesian`` of one point, in plain floats (a control step's cost is
    numpy's per-call overhead): the same operations in its order, so the same bits; the
    horizontal leg through ``np.hypot`` (``math.hypot`` rounds differently)."""
    px, py, pz = (float(v) for v in p_m)
    cx, cy, cz = (float(v) for v in contact_m)
    dx, dy, dz = px - cx, py - cy, pz - cz
    r_eff = math.sqrt(dx * dx + dy * dy + dz * dz)
    if r_eff > _R_MIN_M:
        horizontal = float(np.hypot(dx, dy))
        elevation, azimuth = math.atan2(dz, horizontal), math.atan2(dy, dx)
    else:
        elevation, azimuth = np.pi / 2, 0.0
    return float(static_tether_length_m) + r_eff, elevation, azimuth


def cartesian_from_tether(
    tether_length_m: npt.ArrayLike,
    elevation_rad: npt.ArrayLike,
    azimuth_rad: npt.ArrayLike,
    contact_m: npt.ArrayLike,
    static_tether_length_m: npt.ArrayLike = 0.0,
) -> FloatArray:
    """(tether_length_m, elevation_rad, azimuth_rad) relative to the top contact -> world
    position. ``tether_length_m`` includes the static length (paper: r = r_eff + r_sta)."""
    r_eff = np.asarray(tether_length_m, dtype=np.float64) - np.asarray(
        static_tether_length_m, dtype=np.float64
    )
    el = np.asarray(elevation_rad, dtype=np.float64)
    az = np.asarray(azimuth_rad, dtype=np.float64)
    ce = np.cos(el)
    d = np.stack([r_eff * ce * np.cos(az), r_eff * ce * np.sin(az), r_eff * np.sin(el)], axis=-1)
    return np.asarray(contact_m, dtype=np.float64) + d


def direction_from_angles(elevation_rad: float, azimuth_rad: float) -> FloatArray:
    """Unit vector from the contact towards the UAV for the given angles."""
    ce = math.cos(elevation_rad)
    return np.array(
        [ce * math.cos(azimuth_rad), ce * math.sin(azimuth_rad), math.sin(elevation_rad)]
    )


def polyline_length_m(points_m: Sequence[Sequence[float]] | FloatArray) -> float:
    """Length of the polyline through ``points_m`` (0 for fewer than two points)."""
    pts = np.asarray(points_m, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def static_tether_length_m(stack: Sequence[Sequence[float]] | FloatArray) -> float:
    """The paper's r_sta: length of the polyline reel -> CP1 -> ... -> CPn."""
    return polyline_length_m(stack)


# ---------------------------------------------------------------- the contact stack rule


class StackAction(enum.Enum):
    KEEP = "keep"
    PUSH = "push"
    POP = "pop"


def update_contact_stack(
    stack: tuple[Point, ...], contact_m: Sequence[float] | FloatArray, *, tolerance_m: float = 1e-3
) -> tuple[tuple[Point, ...], StackAction]:
    """The lab executor's ``updateContactPoints`` rule, with a tolerance instead of float
    equality: the current top changes nothing, the point second from the top pops the top
    (relaxation), any other point is pushed. ``stack`` is reel first and never empties."""
    if not stack:
        raise ValueError("contact stack must hold at least the reel")
    p = as_point(contact_m)
    if _dist(p, stack[-1]) <= tolerance_m:
        return stack, StackAction.KEEP
    if len(stack) >= 2 and _dist(p, stack[-2]) <= tolerance_m:
        return stack[:-1], StackAction.POP
    return (*stack, p), StackAction.PUSH


def _dist(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


# ---------------------------------------------------------------- edges: paper and lab frames


def paper_from_world(p_m: npt.ArrayLike) -> FloatArray:
    """World (x, y, z up) -> the paper's y-up frame (x_p, y_p, z_p) = (y, z, x)."""
    p = np.asarray(p_m, dtype=np.float64)
    return np.stack([p[..., 1], p[..., 2], p[..., 0]], axis=-1)


def world_from_paper(q: npt.ArrayLike) -> FloatArray:
    """Inverse of ``paper_from_world``."""
    q = np.asarray(q, dtype=np.float64)
    return np.stack([q[..., 2], q[..., 0], q[..., 1]], axis=-1)


def paper_tether_from_cartesian(
    q: npt.ArrayLike, contact_q: npt.ArrayLike, static_tether_length_m: float = 0.0
) -> tuple[float, float, float]:
    """The paper's equations verbatim, in its y-up frame: r = r_eff + r_sta,
    theta = asin(dy / r_eff), phi = atan2(dx, dz)."""
    d = np.asarray(q, dtype=np.float64) - np.asarray(contact_q, dtype=np.float64)
    r_eff = float(np.sqrt(np.sum(d * d)))
    return (
        r_eff + static_tether_length_m,
        math.asin(max(-1.0, min(1.0, float(d[1]) / r_eff))),
        math.atan2(float(d[0]), float(d[2])),
    )


# The lab executor's metres share the paper's y-up axes: lab (X, Y, Z) = world (y, z, x).
lab_from_world = paper_from_world
world_from_lab = world_from_paper


def azimuth_from_lab(phi_lab_rad: npt.ArrayLike) -> FloatArray:
    """Lab azimuth ``atan2(-(Z - cZ), X - cX)`` -> project azimuth ``atan2(dy, dx)``."""
    return wrap_angles_rad(np.asarray(phi_lab_rad, dtype=np.float64) + np.pi / 2)


def lab_azimuth_from_azimuth(azimuth_rad: npt.ArrayLike) -> FloatArray:
    """Project azimuth -> the lab executor's ``atan2(-(Z - cZ), X - cX)``."""
    return wrap_angles_rad(np.asarray(azimuth_rad, dtype=np.float64) - np.pi / 2)


def lab_tether_from_cartesian(
    p_lab: npt.ArrayLike, contact_lab: npt.ArrayLike, static_tether_length_m: float = 0.0
) -> tuple[float, float, float]:
    """The lab executor's formulas verbatim in its y-up metres: r = r_static + |p - c|,
    theta = asin(dY / |p - c|), phi = atan2(-(Z - cZ), X - cX)."""
    d = np.asarray(p_lab, dtype=np.float64) - np.asarray(contact_lab, dtype=np.float64)
    r_eff = float(np.sqrt(np.sum(d * d)))
    return (
        r_eff + static_tether_length_m,
        math.asin(max(-1.0, min(1.0, float(d[1]) / r_eff))),
        math.atan2(-float(d[2]), float(d[0])),
    )


def lab_from_planner_units(p_units: npt.ArrayLike, scale_m: float = LAB_SCALE_M) -> FloatArray:
    """The lab executor's mapping of a planner point (x, y, z) to its metres:
    ``(scale*y, scale*z, scale*x)``."""
    p = np.asarray(p_units, dtype=np.float64)
    return scale_m * np.stack([p[..., 1], p[..., 2], p[..., 0]], axis=-1)
