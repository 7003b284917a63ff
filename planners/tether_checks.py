"""Tether checks against the map: pure geometry, no clock, no I/O.

The daemon's failsafe monitor asks these questions of the occupancy grid (its ``goto`` guard
is ``planners.plan_check.target_problem``); the simulated-flight tests ask them of the
simulated world's true contacts. They live with the planners because they are map geometry,
not failsafe policy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from planners.grid import OccupancyGrid
from planners.plan import fmt_point


def stack_disagreement_m(
    estimated: Sequence[Sequence[float]], measured: Sequence[Sequence[float]]
) -> float:
    """How far the executor's contact stack is from another account of it (the simulated
    world's true contacts, a perception system's): the largest distance between paired
    contacts; a different number of contacts is infinitely far."""
    if len(estimated) != len(measured):
        return math.inf
    if not estimated:
        return 0.0
    a = np.asarray(estimated, dtype=np.float64)
    b = np.asarray(measured, dtype=np.float64)
    return float(np.max(np.linalg.norm(a - b, axis=1)))


def tether_penetration_m(
    obstacles: OccupancyGrid,
    contacts_m: Sequence[Sequence[float]],
    position_m: npt.ArrayLike,
    *,
    step_m: float | None = None,
) -> float:
    """Length of the tether chain reel -> contacts -> UAV that lies inside obstacles, sampled
    every ``step_m`` (default a quarter voxel). Zero for a consistent estimate; a contact that
    slipped (or one that formed unnoticed) makes the estimated tether cut through an obstacle.
    """
    chain = np.asarray([*contacts_m, np.asarray(position_m, dtype=np.float64)], dtype=np.float64)
    step = step_m if step_m is not None else float(np.min(obstacles.resolution_m)) / 4.0
    inside = 0.0
    g = obstacles
    shape = np.asarray(g.shape)
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        n = max(int(math.ceil(length / step)), 1)
        # midpoints of n equal pieces: endpoints on obstacle faces (contacts) do not count
        t = (np.arange(n) + 0.5) / n
        pts = a + (b - a) * t[:, None]
        idx = g.world_to_voxel(pts)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        occ = np.zeros(n, dtype=np.bool_)
        occ[ok] = g.occupied[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
        inside += float(occ.sum()) * length / n
    return inside


def surface_tolerance_m(obstacles: OccupancyGrid) -> float:
    """How far from an obstacle's voxels a contact may lie and still be on its surface: half
    the largest voxel side (a map of other voxels than the one planned on puts the surface up
    to that far from where the contact formed)."""
    return 0.5 * float(np.max(obstacles.resolution_m))


def contact_surface_problem(
    obstacles: OccupancyGrid,
    contacts_m: Sequence[Sequence[float]],
    *,
    tolerance_m: float | None = None,
) -> str | None:
    """Why a contact of the tether cannot be where it is in this map, or None. A contact is
    where the tether bends around an obstacle, so it lies on an obstacle's surface: within
    ``tolerance_m`` (default ``surface_tolerance_m``) on every axis of an occupied voxel and
    of a free one (outside the map counts as free: its bounds are no walls). ``contacts_m``
    excludes the reel; "contact 1" is the first wrap from the reel."""
    g = obstacles
    tol = surface_tolerance_m(g) if tolerance_m is None else tolerance_m
    shape = np.asarray(g.shape)
    for n, c in enumerate(contacts_m, start=1):
        q = np.asarray(c, dtype=np.float64)
        at = f"contact {n} {fmt_point(q.tolist())} m of the tether"
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            return f"contact {n}: expected 3 finite coordinates, got {q.tolist()}"
        lo = g.world_to_voxel(q - tol)
        hi = g.world_to_voxel(q + tol) + 1
        a, b = np.clip(lo, 0, shape), np.clip(hi, 0, shape)
        block = g.occupied[a[0]:b[0], a[1]:b[1], a[2]:b[2]]
        if not block.any():
            return (f"{at} lies on no obstacle of map '{g.name}' (none within {tol:.2f} m): the "
                    "obstacle it bends around is not in this map")
        beyond = bool(np.any(lo < 0) or np.any(hi > shape))
        if block.all() and not beyond:
            return (f"{at} lies inside an obstacle of map '{g.name}' (more than {tol:.2f} m "
                    "from free space)")
    return None


__all__ = ["contact_surface_problem", "stack_disagreement_m", "surface_tolerance_m",
           "tether_penetration_m"]
